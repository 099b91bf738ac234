#pragma once
// Marching-cubes case table generated from a rule, not typed in: for each of the 256 inside/outside corner
// patterns of a cube, the closed loops of cut edges that separate the inside corners.
//
// Rule: on each cube face, taken counter-clockwise about its outward normal, every maximal run of inside
// corners gives one segment, from the cut edge entering the run to the cut edge leaving it. On an ambiguous
// face (two diagonal inside corners) this separates the inside corners (6-connected inside, 26-connected
// outside), and since the rule depends on the face alone, the two cubes that share a face cut it alike. The
// segments chain into loops oriented so that the right-hand normal points from inside to outside.
#include <array>
#include <cstdint>
#include <vector>

namespace osteomap::internal {

// Corner c has offset (c & 1, (c >> 1) & 1, (c >> 2) & 1). Edge e joins kEdgeCorners[e][0] → [1].
inline constexpr std::array<std::array<int, 2>, 12> kEdgeCorners = {{
    {0, 1},
    {2, 3},
    {4, 5},
    {6, 7},  // along x
    {0, 2},
    {1, 3},
    {4, 6},
    {5, 7},  // along y
    {0, 4},
    {1, 5},
    {2, 6},
    {3, 7},  // along z
}};

struct McCase {
  std::vector<std::vector<std::uint8_t>> loops;  // each loop: cut-edge ids, oriented outward
};

// The 256 cases, built once.
const std::array<McCase, 256>& mc_table();

}  // namespace osteomap::internal

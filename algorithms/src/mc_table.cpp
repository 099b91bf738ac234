#include "internal/mc_table.h"

#include <stdexcept>

namespace osteomap::internal {

namespace {

int edge_of(int a, int b) {
  for (int e = 0; e < 12; ++e) {
    const auto& c = kEdgeCorners[std::size_t(e)];
    if ((c[0] == a && c[1] == b) || (c[0] == b && c[1] == a)) return e;
  }
  throw std::logic_error("mc_table: corners are not adjacent");
}

// The six faces, corners listed counter-clockwise seen from outside (about the outward normal).
constexpr int kFaces[6][4] = {
    {0, 4, 6, 2},  // x = 0, normal −x
    {1, 3, 7, 5},  // x = 1, normal +x
    {0, 1, 5, 4},  // y = 0, normal −y
    {2, 6, 7, 3},  // y = 1, normal +y
    {0, 2, 3, 1},  // z = 0, normal −z
    {4, 5, 7, 6},  // z = 1, normal +z
};

McCase build_case(int config) {
  auto inside = [config](int c) { return ((config >> c) & 1) != 0; };
  // next_edge[e] = where the segment that starts at cut edge e ends.
  std::array<int, 12> next_edge;
  next_edge.fill(-1);
  for (const auto& f : kFaces) {
    for (int s = 0; s < 4; ++s) {
      const int c = f[s], prev = f[(s + 3) % 4];
      if (!inside(c) || inside(prev)) continue;  // c starts a run of inside corners
      int last = s;
      while (inside(f[(last + 1) % 4])) last = (last + 1) % 4;
      const int start = edge_of(prev, c);
      const int end = edge_of(f[last], f[(last + 1) % 4]);
      if (next_edge[std::size_t(start)] != -1) throw std::logic_error("mc_table: edge starts two segments");
      next_edge[std::size_t(start)] = end;
    }
  }
  McCase out;
  std::array<bool, 12> used{};
  for (int e0 = 0; e0 < 12; ++e0) {
    if (next_edge[std::size_t(e0)] < 0 || used[std::size_t(e0)]) continue;
    std::vector<std::uint8_t> loop;
    for (int e = e0; !used[std::size_t(e)]; e = next_edge[std::size_t(e)]) {
      used[std::size_t(e)] = true;
      loop.push_back(std::uint8_t(e));
      if (next_edge[std::size_t(e)] < 0) throw std::logic_error("mc_table: open loop");
    }
    out.loops.push_back(std::move(loop));
  }
  return out;
}

}  // namespace

const std::array<McCase, 256>& mc_table() {
  static const std::array<McCase, 256> table = [] {
    std::array<McCase, 256> t;
    for (int c = 0; c < 256; ++c) t[std::size_t(c)] = build_case(c);
    return t;
  }();
  return table;
}

}  // namespace osteomap::internal

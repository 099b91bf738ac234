#pragma once
// The layered digital ball of the robustness tests (test_robustness.cpp,
// tests/io/test_robustness_foreign.cpp).
//
// A digital ball B (voxels with |c − centre| ≤ R, 1 mm grid) in an image built in layers of the
// 26-neighbourhood (L∞) distance to it: −1 the voxels of B with a 26-neighbour outside it, −2 the layer
// under those, +1 the voxels outside B with a 26-neighbour in it, +2 the ring beyond. Every vertex of an
// extracted surface lies in a grid cube with corners on both sides (marching cubes), so its nearest inside
// voxel is in layer −1 and its nearest outside voxel in layer +1 (a voxel two L∞ steps away from the other
// side is farther than the cube's corners). Giving each layer its own grey level makes the internal and
// external values of every vertex exact.
#include <map>

#include "osteomap/core/volume.h"

namespace osteomap::test {

inline constexpr int kN = 26;
inline constexpr double kR = 7.0;

inline LabelVolume ball(int label = 1) {
  LabelVolume m(Grid::axis_aligned({kN, kN, kN}, Vec3(1, 1, 1)), 0);
  const double c = (kN - 1) / 2.0;
  for (int k = 0; k < kN; ++k)
    for (int j = 0; j < kN; ++j)
      for (int i = 0; i < kN; ++i)
        if ((Vec3(i, j, k) - Vec3(c, c, c)).norm() <= kR) m.at(i, j, k) = label;
  return m;
}

//! Layer of voxel (i, j, k) by L∞ distance to the other side (see the file comment), ±3 beyond ±2.
inline int layer(const LabelVolume& m, int i, int j, int k) {
  auto in = [&](int a, int b, int c) {
    if (a < 0 || b < 0 || c < 0 || a >= kN || b >= kN || c >= kN) return false;
    return m.at(a, b, c) != 0;
  };
  const bool inside = in(i, j, k);
  for (int r = 1; r <= 2; ++r)
    for (int c = -r; c <= r; ++c)
      for (int b = -r; b <= r; ++b)
        for (int a = -r; a <= r; ++a)
          if (in(i + a, j + b, k + c) != inside) {
            // nearest other-side voxel at L∞ distance r (the loop visits r = 1 first)
            return inside ? -r : r;
          }
  return inside ? -3 : 3;
}

inline ImageVolume layered_image(const LabelVolume& m, const std::map<int, float>& hu) {
  ImageVolume img(m.grid, 0.0f);
  for (int k = 0; k < kN; ++k)
    for (int j = 0; j < kN; ++j)
      for (int i = 0; i < kN; ++i) img.at(i, j, k) = hu.at(layer(m, i, j, k));
  return img;
}

}  // namespace osteomap::test

#pragma once
// A grid aligned with a vertebra's anatomical frame (rows of `axes`: e_lr, e_ap, e_si), shared by the canal
// method (vertebra_anatomy.cpp) and the trabecular ROI (trabecular.cpp), and small voxel helpers of both.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <deque>
#include <vector>

#include "osteomap/core/statistics.h"
#include "osteomap/core/volume.h"

namespace osteomap::internal {

//! Cells of side s at frame coordinates lo + s·(i, j, k); frame = axes · (world − origin).
struct FrameGrid {
  Vec3 origin = Vec3::Zero();
  Mat3 axes = Mat3::Identity();
  Vec3 lo = Vec3::Zero();
  double s = 1.0;
  Index3 dims{0, 0, 0};

  Vec3 to_frame(const Vec3& world) const { return axes * (world - origin); }
  Vec3 to_world(const Vec3& f) const { return axes.transpose() * f + origin; }
  Vec3 cell_frame(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return lo + s * Vec3(double(i), double(j), double(k));
  }
  std::int64_t size() const { return dims[0] * dims[1] * dims[2]; }
  std::int64_t index(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return i + dims[0] * (j + dims[1] * k);
  }
  //! Nearest cell of frame point f, clamped into the grid. The truncation of x + ½ is the rounding for
  //! x ≥ −½, and below that both clamp to 0: no libm call (the canal method calls this for every cell of
  //! every run).
  Index3 nearest_cell(const Vec3& f) const {
    Index3 c{};
    for (int a = 0; a < 3; ++a) {
      const double x = (f[a] - lo[a]) / s + 0.5;
      c[std::size_t(a)] = std::clamp<std::int64_t>(std::int64_t(x), 0, dims[std::size_t(a)] - 1);
    }
    return c;
  }
};

//! A frame grid whose cells cover the frame box [fmin, fmax] with `margin` cells on each side; the cell is
//! enlarged when needed so that the grid holds at most max_cells cells.
inline FrameGrid make_frame_grid(const Vec3& origin, const Mat3& axes, const Vec3& fmin, const Vec3& fmax,
                                 double s, int margin = 2, std::int64_t max_cells = std::int64_t(1) << 24) {
  FrameGrid g;
  g.origin = origin;
  g.axes = axes;
  for (;;) {
    g.s = s;
    g.lo = fmin - Vec3::Constant(margin * s);
    for (int a = 0; a < 3; ++a)
      g.dims[std::size_t(a)] = std::int64_t(std::ceil((fmax[a] - fmin[a]) / s)) + 1 + 2 * margin;
    if (g.size() <= max_cells) return g;
    s *= 1.25;
  }
}

//! Labels of the 6- or 26-connected components of the non-zero voxels of a box (0 = background), components
//! numbered 1, 2, … in the order of their lowest linear index. Returns the number of components.
inline int connected_components(const std::vector<std::uint8_t>& mask, const Index3& dims, bool connect26,
                                std::vector<int>& comp) {
  const std::int64_t nx = dims[0], ny = dims[1], nz = dims[2];
  comp.assign(mask.size(), 0);
  int n = 0;
  std::deque<std::int64_t> queue;
  for (std::int64_t start = 0; start < std::int64_t(mask.size()); ++start) {
    if (!mask[std::size_t(start)] || comp[std::size_t(start)]) continue;
    ++n;
    comp[std::size_t(start)] = n;
    queue.push_back(start);
    while (!queue.empty()) {
      const std::int64_t p = queue.front();
      queue.pop_front();
      const std::int64_t i = p % nx, j = (p / nx) % ny, k = p / (nx * ny);
      for (int dk = -1; dk <= 1; ++dk)
        for (int dj = -1; dj <= 1; ++dj)
          for (int di = -1; di <= 1; ++di) {
            const int nnz = (di != 0) + (dj != 0) + (dk != 0);
            if (nnz == 0 || (!connect26 && nnz != 1)) continue;
            const std::int64_t a = i + di, b = j + dj, c = k + dk;
            if (a < 0 || b < 0 || c < 0 || a >= nx || b >= ny || c >= nz) continue;
            const std::int64_t q = a + nx * (b + ny * c);
            if (mask[std::size_t(q)] && !comp[std::size_t(q)]) {
              comp[std::size_t(q)] = n;
              queue.push_back(q);
            }
          }
    }
  }
  return n;
}

//! Percentile p in [0, 100]: osteomap::quantile(v, p / 100) (core/statistics.h, type 7, numpy's default).
//! NaN for an empty sample. \throw InvalidInput on a NaN value.
inline double percentile(const std::vector<double>& v, double p) {
  return quantile(v, p / 100.0);
}

}  // namespace osteomap::internal

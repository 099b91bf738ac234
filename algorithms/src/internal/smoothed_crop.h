#pragma once
// Gaussian-smoothed crops of an image and their trilinear sampler: register_intensity.cpp smooths both exams'
// crops before it compares them, texture_change.cpp too (noise and the interpolation error of thick slices).
// The smoothing itself is internal/gaussian_smoothing.h's (replicated border, double sums).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "internal/gaussian_smoothing.h"
#include "internal/loops.h"
#include "osteomap/core/volume.h"

namespace osteomap::internal {

//! A Gaussian-smoothed crop [lo, lo + n) of an image (voxels beyond the grid replicate its border).
struct Crop {
  Index3 lo{}, n{};
  std::vector<float> v;
  float at(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return v[std::size_t(i + n[0] * (j + n[1] * k))];
  }
};

//! Smoothed values of `im` (σ per grid axis, voxels) on the index box [lo, hi), clamped to the grid. The
//! box is first grown by the kernel radius so that its values equal those of smoothing the whole image.
inline Crop smoothed_crop(const ImageVolume& im, Index3 lo, Index3 hi, const Vec3& sigma_vox, bool parallel) {
  const Index3& dims = im.grid.dims();
  std::int64_t rs[3];
  for (int d = 0; d < 3; ++d) rs[d] = std::int64_t(gaussian_kernel(sigma_vox[d]).size() / 2);
  Crop out;
  Index3 elo{}, en{};
  for (int d = 0; d < 3; ++d) {
    const std::int64_t r = rs[d];
    lo[d] = std::clamp<std::int64_t>(lo[d], 0, dims[d] - 1);
    hi[d] = std::clamp<std::int64_t>(hi[d], lo[d] + 1, dims[d]);
    elo[d] = std::max<std::int64_t>(0, lo[d] - r);
    en[d] = std::min<std::int64_t>(dims[d], hi[d] + r) - elo[d];
    out.lo[d] = lo[d];
    out.n[d] = hi[d] - lo[d];
  }
  std::vector<float> a(std::size_t(en[0] * en[1] * en[2]));
  for_each_index(
      std::size_t(en[1] * en[2]), parallel,
      [&](std::size_t jk) {
        const std::int64_t j = std::int64_t(jk) % en[1], k = std::int64_t(jk) / en[1];
        const float* src = &im.data[std::size_t(im.grid.linear_index(elo[0], elo[1] + j, elo[2] + k))];
        float* dst = &a[std::size_t(en[0] * std::int64_t(jk))];
        std::copy(src, src + en[0], dst);
      },
      512);
  // Beyond the *grid* the border value is replicated, beyond the extended box (which only happens more than
  // r voxels away from the requested box) as well, which the requested box never sees.
  gaussian_smooth(a, en, sigma_vox, SmoothingBorder::Replicate, SmoothingSum::Double, parallel);
  out.v.resize(std::size_t(out.n[0] * out.n[1] * out.n[2]));
  for (std::int64_t k = 0; k < out.n[2]; ++k)
    for (std::int64_t j = 0; j < out.n[1]; ++j)
      for (std::int64_t i = 0; i < out.n[0]; ++i)
        out.v[std::size_t(i + out.n[0] * (j + out.n[1] * k))] = a[std::size_t(
            (lo[0] - elo[0] + i) + en[0] * ((lo[1] - elo[1] + j) + en[1] * (lo[2] - elo[2] + k)))];
  return out;
}

//! Trilinear interpolation of a crop at continuous index u of the full grid; NaN when u is outside the crop
//! by more than half a voxel (within that, the crop's border values are used).
inline double trilinear(const Crop& c, const Vec3& u) {
  double w[3];
  std::int64_t b[3];
  for (int d = 0; d < 3; ++d) {
    const double n = double(c.n[std::size_t(d)]);
    const double x = u[d] - double(c.lo[std::size_t(d)]);
    if (!(x >= -0.5 && x <= n - 0.5)) return std::numeric_limits<double>::quiet_NaN();
    const double xc = std::clamp(x, 0.0, n - 1.0);
    b[d] = std::min<std::int64_t>(std::int64_t(std::floor(xc)), std::int64_t(n) - 1);
    w[d] = xc - double(b[d]);
  }
  double s = 0.0;
  for (int q = 0; q < 8; ++q) {
    const std::int64_t i = std::min(b[0] + (q & 1), c.n[0] - 1),
                       j = std::min(b[1] + ((q >> 1) & 1), c.n[1] - 1),
                       k = std::min(b[2] + ((q >> 2) & 1), c.n[2] - 1);
    const double wt =
        ((q & 1) ? w[0] : 1 - w[0]) * (((q >> 1) & 1) ? w[1] : 1 - w[1]) * (((q >> 2) & 1) ? w[2] : 1 - w[2]);
    if (wt != 0.0) s += wt * double(c.at(i, j, k));
  }
  return s;
}

}  // namespace osteomap::internal

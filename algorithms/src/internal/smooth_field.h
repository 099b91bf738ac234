#pragma once
// The smooth random field of the SmoothDisplacement mask noise model (mask_noise.h):
//   raw(x) = Σ_m a_m cos(k_m · x + φ_m),  g(x) = raw(x) / max_grid |raw|,
// x the world position (mm) of a voxel centre, m = 0 … modes−1, with counter-based draws keyed by
// (seed, stream, m): k_m a uniformly random direction times 2π/λ_m, λ_m uniform in [λ, 2λ) (every
// wavelength ≥ λ), φ_m uniform in [0, 2π), a_m uniform in [½, 1). The maximum is taken over every voxel
// centre of the grid, so max |g| = 1 there and |g| ≤ 1 everywhere on the grid.
// Smoothness (the analytic bound the tests check): |g(x) − g(y)| ≤ lipschitz_per_mm() · |x − y| with
// lipschitz_per_mm() = Σ a_m |k_m| / max |raw| ≤ (2π/λ) Σ a_m / max |raw|.
// Evaluation: cos(k·x + φ) = Re(C · E0[i] · E1[j] · E2[k]) with per-axis tables E_a[n] = exp(i α_a n),
// α = Aᵀ k (A the grid's linear part); one expression serves the maximum and the values, so g is the same
// bit pattern wherever it is evaluated, for any thread count.
#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <cstdint>
#include <vector>

#include "internal/counter_random.h"
#include "osteomap/core/volume.h"

namespace osteomap::internal {

class SmoothField {
 public:
  SmoothField(const Grid& grid, std::uint64_t seed, std::uint64_t stream, int modes, double wavelength_mm,
              bool parallel)
      : modes_(std::size_t(std::max(modes, 0))) {
    const double two_pi = 2.0 * 3.14159265358979323846;
    const Mat3 a = grid.linear();
    const Vec3 t = grid.index_to_world().topRightCorner<3, 1>();
    for (std::size_t m = 0; m < modes_; ++m) {
      auto u = [&](std::uint64_t draw) { return counter_uniform(seed, stream, 0, std::int64_t(m), draw); };
      const double z = 2.0 * u(0) - 1.0, phi = two_pi * u(1);
      const double s = std::sqrt(std::max(0.0, 1.0 - z * z));
      const Vec3 dir(s * std::cos(phi), s * std::sin(phi), z);
      const double lambda = wavelength_mm * (1.0 + u(2));
      const Vec3 k = dir * (two_pi / lambda);
      const double phase = two_pi * u(3), amp = 0.5 + 0.5 * u(4);
      wave_.push_back(k);
      amp_.push_back(amp);
      const Vec3 alpha = a.transpose() * k;
      c_.push_back(std::polar(amp, k.dot(t) + phase));
      for (int ax = 0; ax < 3; ++ax) {
        std::vector<std::complex<double>> e(std::size_t(grid.dims()[std::size_t(ax)]));
        for (std::size_t n = 0; n < e.size(); ++n) e[n] = std::polar(1.0, alpha[ax] * double(n));
        table_[std::size_t(ax)].push_back(std::move(e));
      }
    }
    const std::int64_t nx = grid.nx(), ny = grid.ny(), nz = grid.nz();
    auto slab_max = [&](std::int64_t k0, std::int64_t k1) {
      double mx = 0.0;
      std::vector<std::complex<double>> row(modes_);
      for (std::int64_t k = k0; k < k1; ++k)
        for (std::int64_t j = 0; j < ny; ++j) {
          row_factors(j, k, row);
          for (std::int64_t i = 0; i < nx; ++i) mx = std::max(mx, std::abs(raw_with(row, i)));
        }
      return mx;
    };
    if (parallel)
      max_abs_ = tbb::parallel_reduce(
          tbb::blocked_range<std::int64_t>(0, nz), 0.0,
          [&](const tbb::blocked_range<std::int64_t>& r, double mx) {
            return std::max(mx, slab_max(r.begin(), r.end()));
          },
          [](double x, double y) { return std::max(x, y); });
    else
      max_abs_ = slab_max(0, nz);
  }

  //! The per-row factors C_m · E1[j] · E2[k] (size modes).
  void row_factors(std::int64_t j, std::int64_t k, std::vector<std::complex<double>>& row) const {
    row.resize(modes_);
    for (std::size_t m = 0; m < modes_; ++m)
      row[m] = c_[m] * table_[1][m][std::size_t(j)] * table_[2][m][std::size_t(k)];
  }
  //! raw at voxel i of a row.
  double raw_with(const std::vector<std::complex<double>>& row, std::int64_t i) const {
    double s = 0.0;
    for (std::size_t m = 0; m < modes_; ++m) {
      const std::complex<double>& e = table_[0][m][std::size_t(i)];
      s += row[m].real() * e.real() - row[m].imag() * e.imag();
    }
    return s;
  }
  //! raw at voxel (i, j, k): the operations of row_factors then raw_with, in the same order (so the same
  //! bits), without a buffer.
  double raw(std::int64_t i, std::int64_t j, std::int64_t k) const {
    double s = 0.0;
    for (std::size_t m = 0; m < modes_; ++m) {
      const std::complex<double> r = c_[m] * table_[1][m][std::size_t(j)] * table_[2][m][std::size_t(k)];
      const std::complex<double>& e = table_[0][m][std::size_t(i)];
      s += r.real() * e.real() - r.imag() * e.imag();
    }
    return s;
  }
  //! g at voxel (i, j, k), in [−1, 1] (0 everywhere when the field vanishes on the grid).
  double value(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return max_abs_ > 0.0 ? raw(i, j, k) / max_abs_ : 0.0;
  }
  double max_abs_raw() const { return max_abs_; }
  //! Σ a_m |k_m| / max |raw|: a Lipschitz constant of g (per mm).
  double lipschitz_per_mm() const {
    double s = 0.0;
    for (std::size_t m = 0; m < modes_; ++m) s += amp_[m] * wave_[m].norm();
    return max_abs_ > 0.0 ? s / max_abs_ : 0.0;
  }
  const std::vector<Vec3>& wave_vectors() const { return wave_; }  //!< k_m (rad/mm)
  const std::vector<double>& amplitudes() const { return amp_; }   //!< a_m

 private:
  std::size_t modes_;
  std::vector<Vec3> wave_;
  std::vector<double> amp_;
  std::vector<std::complex<double>> c_;
  std::array<std::vector<std::vector<std::complex<double>>>, 3> table_;
  double max_abs_ = 0.0;
};

}  // namespace osteomap::internal

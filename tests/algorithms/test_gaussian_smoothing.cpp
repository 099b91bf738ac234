// internal/gaussian_smoothing.h against a brute-force 3D convolution, both borders and both precisions.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "internal/gaussian_smoothing.h"

using namespace osteomap;
using internal::SmoothingBorder;
using internal::SmoothingSum;

namespace {

//! Σ_{a,b,c} w0_a w1_b w2_c · x(i + a, j + b, k + c), in long double, beyond the array zero or clamped.
std::vector<double> brute_force(const std::vector<float>& x, const Index3& n, const Vec3& sigma,
                                SmoothingBorder border) {
  std::vector<double> w[3];
  for (int d = 0; d < 3; ++d) w[d] = internal::gaussian_kernel(sigma[d]);
  const int r0 = int(w[0].size() / 2), r1 = int(w[1].size() / 2), r2 = int(w[2].size() / 2);
  std::vector<double> out(x.size());
  auto at = [&](std::int64_t i, std::int64_t j, std::int64_t k, bool& inside) {
    inside = i >= 0 && j >= 0 && k >= 0 && i < n[0] && j < n[1] && k < n[2];
    i = std::clamp<std::int64_t>(i, 0, n[0] - 1);
    j = std::clamp<std::int64_t>(j, 0, n[1] - 1);
    k = std::clamp<std::int64_t>(k, 0, n[2] - 1);
    return (long double)x[std::size_t(i + n[0] * (j + n[1] * k))];
  };
  for (std::int64_t k = 0; k < n[2]; ++k)
    for (std::int64_t j = 0; j < n[1]; ++j)
      for (std::int64_t i = 0; i < n[0]; ++i) {
        long double s = 0;
        for (int c = -r2; c <= r2; ++c)
          for (int b = -r1; b <= r1; ++b)
            for (int a = -r0; a <= r0; ++a) {
              bool inside;
              const long double v = at(i + a, j + b, k + c, inside);
              if (!inside && border == SmoothingBorder::Zero) continue;
              s += (long double)w[0][std::size_t(a + r0)] * w[1][std::size_t(b + r1)] *
                   w[2][std::size_t(c + r2)] * v;
            }
        out[std::size_t(i + n[0] * (j + n[1] * k))] = double(s);
      }
  return out;
}

std::vector<float> random_field(const Index3& n, std::uint32_t seed) {
  std::mt19937 g(seed);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<float> v(std::size_t(n[0] * n[1] * n[2]));
  for (float& x : v) x = u(g);
  return v;
}

}  // namespace

TEST_CASE("gaussian smoothing: the kernel", "[gaussian_smoothing]") {
  CHECK(internal::gaussian_kernel(0.0) == std::vector<double>{1.0});
  CHECK(internal::gaussian_kernel(-1.0) == std::vector<double>{1.0});
  for (double sigma : {0.3, 0.7, 1.0, 2.5}) {
    const std::vector<double> w = internal::gaussian_kernel(sigma);
    const int r = int(std::ceil(3 * sigma));
    REQUIRE(w.size() == std::size_t(2 * r + 1));
    double sum = 0;
    for (double x : w) sum += x;
    CHECK(sum == Approx(1.0).epsilon(1e-15));
    for (int t = -r; t <= r; ++t) {
      CHECK(w[std::size_t(t + r)] == w[std::size_t(r - t)]);
      CHECK(w[std::size_t(t + r)] / w[std::size_t(r)] ==
            Approx(std::exp(-0.5 * t * t / (sigma * sigma))).epsilon(1e-14));
    }
  }
}

TEST_CASE("gaussian smoothing: equals the brute-force 3D convolution", "[gaussian_smoothing]") {
  const Index3 n{13, 9, 11};
  const std::vector<float> x = random_field(n, 7);
  for (SmoothingBorder border : {SmoothingBorder::Zero, SmoothingBorder::Replicate})
    for (const Vec3& sigma : {Vec3(0.7, 0.7, 0.7), Vec3(1.2, 0.0, 2.0), Vec3(0.0, 0.0, 0.5)}) {
      const std::vector<double> ref = brute_force(x, n, sigma, border);
      for (SmoothingSum sum : {SmoothingSum::Float, SmoothingSum::Double}) {
        std::vector<float> y = x;
        internal::gaussian_smooth(y, n, sigma, border, sum, false);
        // Float sums: ≤ ~25 terms of ≤ 1 per axis in float, three axes; double sums round to float once per
        // axis.
        const double tol = sum == SmoothingSum::Float ? 2e-6 : 4e-7;
        double worst = 0;
        for (std::size_t t = 0; t < y.size(); ++t) worst = std::max(worst, std::abs(double(y[t]) - ref[t]));
        INFO("border " << int(border) << ", sigma " << sigma.transpose() << ", sum " << int(sum));
        CHECK(worst <= tol);
      }
    }
}

TEST_CASE("gaussian smoothing: a constant field stays constant with the replicated border only",
          "[gaussian_smoothing]") {
  const Index3 n{8, 8, 8};
  std::vector<float> rep(512, 3.0f), zero(512, 3.0f);
  internal::gaussian_smooth(rep, n, Vec3(1.5, 1.5, 1.5), SmoothingBorder::Replicate, SmoothingSum::Double,
                            false);
  internal::gaussian_smooth(zero, n, Vec3(1.5, 1.5, 1.5), SmoothingBorder::Zero, SmoothingSum::Double, false);
  for (float v : rep) CHECK(v == Approx(3.0).epsilon(1e-6));
  // A corner sees the centre and one side of each axis' kernel (radius 5 < 8).
  const std::vector<double> w = internal::gaussian_kernel(1.5);
  double half = 0;
  for (std::size_t t = w.size() / 2; t < w.size(); ++t) half += w[t];
  CHECK(zero[0] == Approx(3.0 * half * half * half).epsilon(1e-6));
  CHECK(half < 0.65);
}

TEST_CASE("gaussian smoothing: serial and parallel give the same bytes", "[gaussian_smoothing]") {
  const Index3 n{70, 61, 53};  // > 4096 outputs per axis-2 row block and many rows on axis 0
  const std::vector<float> x = random_field(n, 11);
  for (SmoothingSum sum : {SmoothingSum::Float, SmoothingSum::Double}) {
    std::vector<float> a = x, b = x;
    internal::gaussian_smooth(a, n, Vec3(1.0, 0.8, 1.3), SmoothingBorder::Replicate, sum, false);
    internal::gaussian_smooth(b, n, Vec3(1.0, 0.8, 1.3), SmoothingBorder::Replicate, sum, true);
    CHECK(a == b);
  }
}

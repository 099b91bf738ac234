// Tests of core/include/osteomap/core/statistics.h: the type-7 quantile against a sorted copy (the definition
// itself) and against numpy, on small samples (selection) and large ones (bucket selection), float and
// double.
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/core/statistics.h"
#include "support.h"

using namespace osteomap;

namespace {

// The definition: x_a + f·(x_{a+1} − x_a) on a sorted copy, h = p·(n − 1), a = ⌊h⌋.
template <class T>
double sorted_quantile(std::vector<T> v, double p) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  const double h = p * double(n - 1);
  const std::size_t a = std::size_t(std::floor(h)), b = std::min(a + 1, n - 1);
  return double(v[a]) + (h - std::floor(h)) * (double(v[b]) - double(v[a]));
}

}  // namespace

TEST_CASE("statistics: quantile equals numpy's default (linear, type 7)", "[algorithms][statistics]") {
  // numpy 1.24: np.quantile([7, 1, 3, 3, 10, 2], [0, .05, .25, .5, .9, 1]) = [1, 1.25, 2.25, 3, 8.5, 10];
  // np.median(|x − median|) = 1.5.
  const std::vector<double> x = {7, 1, 3, 3, 10, 2};
  const double ps[] = {0, 0.05, 0.25, 0.5, 0.9, 1.0}, numpy[] = {1, 1.25, 2.25, 3, 8.5, 10};
  for (int q = 0; q < 6; ++q) CHECK(quantile(x, ps[q]) == Approx(numpy[q]).epsilon(1e-15));
  CHECK(median(x) == 3.0);
  CHECK(median({1, 2, 3, 4}) == 2.5);  // even n: the mean of the two middle values
  CHECK(mad(x) == 1.5);
  CHECK(quantile(std::vector<float>{4.f, 1.f, 2.f, 3.f}, 0.25) == 1.75);
  auto all = x;
  const auto qs = quantiles_in_place(all, {0.9, 0.05, 0.5});  // any order of probabilities
  CHECK(qs == std::vector<double>{quantile(x, 0.9), quantile(x, 0.05), quantile(x, 0.5)});
}

TEST_CASE("statistics: quantiles and order statistics equal those of a sorted copy",
          "[algorithms][statistics]") {
  std::mt19937_64 rng(31);
  const std::vector<double> ps = {0, 0.01, 0.05, 0.25, 0.5, 0.5, 0.75, 0.95, 0.99, 1};
  // Small samples (selection) and large ones (bucket selection from 4096 values on).
  for (std::size_t n : {1, 2, 3, 5, 17, 100, 4095, 4096, 4097, 30000}) {
    INFO("n " << n);
    std::vector<double> ties(n), cont(n), skew(n);
    std::vector<float> flt(n);
    for (std::size_t i = 0; i < n; ++i) {
      ties[i] = double(rng() % 20);
      cont[i] = std::ldexp(double(rng() >> 11), -53) * 3.0 - 1.0;
      skew[i] = i == n / 2 ? 1e12 : double(rng() % 50);
      flt[i] = float(int(rng() % 3000) - 1000) * 0.5f;
    }
    std::vector<double> with_inf = cont;
    with_inf[0] = std::numeric_limits<double>::infinity();
    for (const auto* v : {&ties, &cont, &skew, &with_inf}) {
      auto w = *v;
      const auto q = quantiles_in_place(w, ps);
      for (std::size_t k = 0; k < ps.size(); ++k) {
        const double want = sorted_quantile(*v, ps[k]);
        if (std::isnan(want)) {
          CHECK(std::isnan(q[k]));  // between a finite value and ∞: NaN the same way as the definition
        } else {
          REQUIRE(q[k] == want);  // exact: the same order statistics, the same formula
        }
      }
    }
    auto wf = flt;
    const auto qf = quantiles_in_place(wf, ps);
    for (std::size_t k = 0; k < ps.size(); ++k) REQUIRE(qf[k] == sorted_quantile(flt, ps[k]));
    // Arbitrary ranks, repeated and unordered.
    std::vector<double> sorted = cont;
    std::sort(sorted.begin(), sorted.end());
    const std::vector<std::size_t> ranks = {n - 1, 0, n / 3, n / 3, n / 2, (7 * n) / 8};
    std::vector<double> out(ranks.size());
    auto w = cont;
    order_statistics(w, ranks, out.data());
    for (std::size_t k = 0; k < ranks.size(); ++k) REQUIRE(out[k] == sorted[ranks[k]]);
  }
}

TEST_CASE("statistics: empty samples, NaN and bad probabilities", "[algorithms][statistics]") {
  CHECK(std::isnan(quantile(std::vector<double>{}, 0.5)));
  CHECK(std::isnan(median({})));
  CHECK(std::isnan(mad({})));
  CHECK(median({42}) == 42);
  CHECK(mad({5, 5, 5, 9}) == 0);
  REQUIRE_THROWS_AS(quantile(std::vector<double>{1, std::nan(""), 3}, 0.5), InvalidInput);
  REQUIRE_THROWS_AS(quantile(std::vector<double>{1, 2}, 1.5), InvalidInput);
  REQUIRE_THROWS_AS(quantile(std::vector<double>{1, 2}, std::nan("")), InvalidInput);
  std::vector<double> v = {1, 2, 3};
  double out[1];
  REQUIRE_THROWS_AS(order_statistics(v, {3}, out), InvalidInput);
}

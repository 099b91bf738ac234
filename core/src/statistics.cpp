#include "osteomap/core/statistics.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include "osteomap/core/errors.h"

namespace osteomap {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr std::size_t kBuckets = 4096;  // also the sample size from which bucket selection is used

template <class T>
void require_no_nan(const std::vector<T>& values) {
  for (const T x : values)
    if (std::isnan(x)) throw InvalidInput("quantile of a sample with a NaN value (drop NaNs first)");
}

// Bucket selection (see order_statistics in the header). False, with nothing done, when the values span no
// finite, positive range.
template <class T>
bool bucket_select(const std::vector<T>& v, const std::vector<std::size_t>& r, double* out) {
  const auto [mn, mx] = std::minmax_element(v.begin(), v.end());
  const double lo = double(*mn), range = double(*mx) - double(*mn);
  const double scale = double(kBuckets) / range;
  if (!(range > 0) || !std::isfinite(range) || !std::isfinite(scale)) return false;
  auto bucket = [&](T x) { return std::min(kBuckets - 1, std::size_t((double(x) - lo) * scale)); };
  std::vector<std::size_t> first(kBuckets + 1, 0);  // counts, then the first rank of every bucket
  for (const T x : v) ++first[bucket(x) + 1];
  for (std::size_t b = 1; b <= kBuckets; ++b) first[b] += first[b - 1];
  std::vector<std::size_t> rb(r.size());
  std::vector<int> slot(kBuckets, -1);  // bucket → index into `members`
  std::vector<std::vector<T>> members;
  for (std::size_t q = 0; q < r.size(); ++q) {
    rb[q] = std::size_t(std::upper_bound(first.begin(), first.end(), r[q]) - first.begin()) - 1;
    if (slot[rb[q]] < 0) {
      slot[rb[q]] = int(members.size());
      members.emplace_back();
      members.back().reserve(first[rb[q] + 1] - first[rb[q]]);
    }
  }
  for (const T x : v) {
    const int m = slot[bucket(x)];
    if (m >= 0) members[std::size_t(m)].push_back(x);
  }
  for (std::size_t q = 0; q < r.size(); ++q) {
    auto& m = members[std::size_t(slot[rb[q]])];
    const auto at = m.begin() + std::ptrdiff_t(r[q] - first[rb[q]]);
    std::nth_element(m.begin(), at, m.end());
    out[q] = double(*at);
  }
  return true;
}

// Places the elements of the ascending, distinct `ranks` (all within [lo, hi)) at their sorted positions:
// the rank nearest the middle of the range first (the lower one on a tie), then the ranks on either side of
// it within the two parts it leaves. Between two selected positions every element lies between their values.
template <class T>
void multiselect(std::vector<T>& v, const std::size_t* ranks, std::size_t count, std::size_t lo,
                 std::size_t hi) {
  if (count == 0) return;
  const double mid = 0.5 * double(lo + hi - 1);
  std::size_t pick = 0;
  for (std::size_t q = 1; q < count; ++q)
    if (std::abs(double(ranks[q]) - mid) < std::abs(double(ranks[pick]) - mid)) pick = q;
  const auto b = v.begin();
  std::nth_element(b + std::ptrdiff_t(lo), b + std::ptrdiff_t(ranks[pick]), b + std::ptrdiff_t(hi));
  multiselect(v, ranks, pick, lo, ranks[pick]);
  multiselect(v, ranks + pick + 1, count - pick - 1, ranks[pick] + 1, hi);
}

template <class T>
std::vector<double> quantiles_impl(std::vector<T>& v, const std::vector<double>& ps) {
  for (const double p : ps)
    if (!(p >= 0.0 && p <= 1.0)) throw InvalidInput("quantile probability must lie in [0, 1]");
  require_no_nan(v);
  std::vector<double> out(ps.size(), kNaN);
  const std::size_t n = v.size();
  if (n == 0) return out;
  std::vector<std::size_t> a(ps.size());
  std::vector<double> f(ps.size());
  for (std::size_t q = 0; q < ps.size(); ++q) {
    const double h = ps[q] * double(n - 1);
    a[q] = std::min(std::size_t(std::floor(h)), n - 1);
    f[q] = h - std::floor(h);
  }
  // Large samples: every rank and the next one by bucket selection.
  if (n >= kBuckets) {
    std::vector<std::size_t> ranks;
    for (const std::size_t x : a) {
      ranks.push_back(x);
      ranks.push_back(std::min(x + 1, n - 1));
    }
    std::vector<double> os(ranks.size());
    if (bucket_select(v, ranks, os.data())) {
      for (std::size_t q = 0; q < ps.size(); ++q) out[q] = os[2 * q] + f[q] * (os[2 * q + 1] - os[2 * q]);
      return out;
    }
  }
  // Else the lower ranks by selection; each upper neighbour is the smallest value of the stretch after its
  // rank up to the next selected position (or the end).
  std::vector<std::size_t> lower = a;
  std::sort(lower.begin(), lower.end());
  lower.erase(std::unique(lower.begin(), lower.end()), lower.end());
  multiselect(v, lower.data(), lower.size(), 0, n);
  for (std::size_t q = 0; q < ps.size(); ++q) {
    const std::size_t r = a[q];
    double next = double(v[r]);
    if (r + 1 < n) {
      const auto after = std::upper_bound(lower.begin(), lower.end(), r);
      const std::size_t last = after == lower.end() ? n - 1 : *after;
      next =
          double(*std::min_element(v.begin() + std::ptrdiff_t(r + 1), v.begin() + std::ptrdiff_t(last + 1)));
    }
    out[q] = double(v[r]) + f[q] * (next - double(v[r]));
  }
  return out;
}

template <class T>
void order_statistics_impl(std::vector<T>& v, const std::vector<std::size_t>& ranks, double* out) {
  require_no_nan(v);
  for (const std::size_t r : ranks)
    if (r >= v.size()) throw InvalidInput("order statistic rank beyond the sample");
  if (ranks.empty()) return;
  if (v.size() >= kBuckets && bucket_select(v, ranks, out)) return;
  std::vector<std::size_t> sorted = ranks;
  std::sort(sorted.begin(), sorted.end());
  sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
  multiselect(v, sorted.data(), sorted.size(), 0, v.size());
  for (std::size_t q = 0; q < ranks.size(); ++q) out[q] = double(v[ranks[q]]);
}

}  // namespace

std::vector<double> quantiles_in_place(std::vector<double>& values, const std::vector<double>& ps) {
  return quantiles_impl(values, ps);
}
std::vector<double> quantiles_in_place(std::vector<float>& values, const std::vector<double>& ps) {
  return quantiles_impl(values, ps);
}

double quantile(std::vector<double> values, double p) {
  return quantiles_impl(values, {p})[0];
}
double quantile(std::vector<float> values, double p) {
  return quantiles_impl(values, {p})[0];
}

double median(std::vector<double> values) {
  return quantiles_impl(values, {0.5})[0];
}

double mad(std::vector<double> values) {
  if (values.empty()) return kNaN;
  const double m = quantiles_impl(values, {0.5})[0];
  for (double& x : values) x = std::abs(x - m);
  return quantiles_impl(values, {0.5})[0];
}

void order_statistics(std::vector<double>& values, const std::vector<std::size_t>& ranks, double* out) {
  order_statistics_impl(values, ranks, out);
}
void order_statistics(std::vector<float>& values, const std::vector<std::size_t>& ranks, double* out) {
  order_statistics_impl(values, ranks, out);
}

}  // namespace osteomap

// Functional regions from the inflection points of a weighted Gaussian KDE of vertex distances to the body
// centroid. The rule for T1–T3 is documented in functional_regions.h.
#include "osteomap/algorithms/functional_regions.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <numeric>
#include <string>
#include <utility>

#include "internal/loops.h"
#include "internal/mesh_measures.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"

namespace osteomap {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInvSqrt2Pi = 0.39894228040143267794;
constexpr double kWindow = 9.0;  // kernel support, in bandwidths
constexpr std::int64_t kMinSamples = 2049;
constexpr std::int64_t kMaxSamples = 262145;

//! The sampling grid of the curve: {lo, step, n}.
struct CurveGrid {
  double lo = 0.0, step = 0.0;
  std::int64_t n = 0;
  double x(std::int64_t i) const { return lo + step * double(i); }
};

CurveGrid curve_grid(const KernelDensity& kde, double step_mm) {
  if (!(step_mm > 0.0) || !std::isfinite(step_mm))
    throw InvalidInput("density: grid step " + std::to_string(step_mm) + " mm is not finite and > 0");
  const double h = kde.bandwidth();
  CurveGrid g;
  g.lo = kde.min_value() - 3.0 * h;
  const double hi = kde.max_value() + 3.0 * h;
  const double want = std::ceil((hi - g.lo) / step_mm) + 1.0;
  g.n = std::clamp<std::int64_t>(want > double(kMaxSamples) ? kMaxSamples : std::int64_t(want), kMinSamples,
                                 kMaxSamples);
  g.step = (hi - g.lo) / double(g.n - 1);
  return g;
}

DensityCurve sample_curve(const KernelDensity& kde, const CurveGrid& g) {
  return kde.sample(g.lo, g.step, g.n);
}

//! Root of the analytic function fn in [a, b], given fn(a) and fn(b) of different signs (bisection).
template <class Fn>
double bisect(const Fn& fn, double a, double b, bool a_positive) {
  for (int it = 0; it < 200 && b - a > 1e-9; ++it) {
    const double m = 0.5 * (a + b);
    if ((fn(m) >= 0.0) == a_positive)
      a = m;
    else
      b = m;
  }
  return 0.5 * (a + b);
}

//! Zero crossings of f'' between neighbouring samples, refined; each with the sign of f'' on its left.
std::vector<std::pair<double, bool>> crossings(const KernelDensity& kde, const DensityCurve& c) {
  std::vector<std::pair<double, bool>> out;
  auto d2 = [&](double x) { return kde.d2f(x); };
  for (std::size_t i = 0; i + 1 < c.d2f.size(); ++i) {
    const bool a = c.d2f[i] >= 0.0, b = c.d2f[i + 1] >= 0.0;
    if (a != b) out.emplace_back(bisect(d2, c.d_mm[i], c.d_mm[i + 1], a), a);
  }
  return out;
}

//! Topographic prominence of the value `peak` at a position between samples [il, ir] of y, on the samples
//! [first, y.size()): peak minus the higher of the two lowest values between it and the nearest sample higher
//! than peak on either side (or the end of the range).
double prominence(const std::vector<double>& y, std::size_t first, std::size_t il, std::size_t ir,
                  double peak) {
  double min_l = peak, min_r = peak;
  for (std::size_t j = il + 1; j-- > first;) {
    if (y[j] > peak) break;
    min_l = std::min(min_l, y[j]);
  }
  for (std::size_t j = ir; j < y.size(); ++j) {
    if (y[j] > peak) break;
    min_r = std::min(min_r, y[j]);
  }
  return peak - std::max(min_l, min_r);
}

}  // namespace

BandwidthRule parse_bandwidth(const std::string& s, double* fixed_mm) {
  if (s == "silverman") return BandwidthRule::Silverman;
  if (s == "scott") return BandwidthRule::Scott;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (!s.empty() && end == s.c_str() + s.size() && std::isfinite(v) && v > 0.0) {
    if (fixed_mm) *fixed_mm = v;
    return BandwidthRule::Fixed;
  }
  throw InvalidOption("bandwidth '" + s + "': expected silverman, scott or a positive number of mm",
                      "bandwidth");
}

DensityWeights parse_density_weights(const std::string& s) {
  return parse_enum<DensityWeights>(s);
}

// --- KernelDensity ---------------------------------------------------------------------------------------

KernelDensity::KernelDensity(std::vector<double> values, std::vector<double> weights,
                             const KernelDensityOptions& options) {
  if (values.empty()) throw InvalidInput("density: no values");
  if (weights.empty()) weights.assign(values.size(), 1.0);
  if (weights.size() != values.size())
    throw InvalidInput("density: " + std::to_string(values.size()) + " values but " +
                       std::to_string(weights.size()) + " weights");
  double sum = 0.0;
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i]))
      throw InvalidInput("density: value " + std::to_string(i) + " is not finite");
    if (!std::isfinite(weights[i]) || weights[i] < 0.0)
      throw InvalidInput("density: weight " + std::to_string(i) + " is negative or not finite");
    sum += weights[i];
  }
  if (!(sum > 0.0)) throw InvalidInput("density: the weights sum to zero");

  std::vector<std::size_t> order(values.size());
  std::iota(order.begin(), order.end(), std::size_t(0));
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return values[a] < values[b]; });
  values_.resize(values.size());
  weights_.resize(values.size());
  for (std::size_t i = 0; i < order.size(); ++i) {
    values_[i] = values[order[i]];
    weights_[i] = weights[order[i]] / sum;
  }

  double sw2 = 0.0;
  mean_ = 0.0;
  for (std::size_t i = 0; i < values_.size(); ++i) {
    mean_ += weights_[i] * values_[i];
    sw2 += weights_[i] * weights_[i];
  }
  double var = 0.0;
  for (std::size_t i = 0; i < values_.size(); ++i)
    var += weights_[i] * (values_[i] - mean_) * (values_[i] - mean_);
  n_eff_ = 1.0 / sw2;
  std_ = sw2 < 1.0 ? std::sqrt(var / (1.0 - sw2)) : 0.0;

  switch (options.bandwidth) {
    case BandwidthRule::Fixed:
      if (!(options.fixed_bandwidth_mm > 0.0) || !std::isfinite(options.fixed_bandwidth_mm))
        throw InvalidInput("density: fixed bandwidth " + std::to_string(options.fixed_bandwidth_mm) +
                           " mm is not finite and > 0");
      h_ = options.fixed_bandwidth_mm;
      break;
    case BandwidthRule::Silverman:
      h_ = std_ * std::pow(0.75 * n_eff_, -0.2);
      break;
    case BandwidthRule::Scott:
      h_ = std_ * std::pow(n_eff_, -0.2);
      break;
  }
  if (!(h_ > 0.0) || !std::isfinite(h_))
    throw InvalidInput(std::string("density: ") + to_string(options.bandwidth) +
                       " bandwidth is zero (the values do not spread, or one sample carries all the weight)");
}

std::array<double, 3> KernelDensity::eval(double x) const {
  const double h = h_;
  const auto lo = std::lower_bound(values_.begin(), values_.end(), x - kWindow * h);
  const auto hi = std::upper_bound(lo, values_.end(), x + kWindow * h);
  double s0 = 0.0, s1 = 0.0, s2 = 0.0;
  for (auto it = lo; it != hi; ++it) {
    const double u = (x - *it) / h;
    const double e = weights_[std::size_t(it - values_.begin())] * std::exp(-0.5 * u * u);
    s0 += e;
    s1 -= u * e;
    s2 += (u * u - 1.0) * e;
  }
  const double c = kInvSqrt2Pi / h;
  return {c * s0, c * s1 / h, c * s2 / (h * h)};
}

DensityCurve KernelDensity::sample(double lo, double step, std::int64_t n, bool parallel) const {
  if (n < 1 || !(step > 0.0) || !std::isfinite(step) || !std::isfinite(lo))
    throw InvalidInput("density: sampling grid of " + std::to_string(n) + " samples, step " +
                       std::to_string(step) + " mm is not a grid");
  DensityCurve c;
  c.d_mm.resize(std::size_t(n));
  c.f.resize(std::size_t(n));
  c.df.resize(std::size_t(n));
  c.d2f.resize(std::size_t(n));
  const double h = h_, inv_h = 1.0 / h, delta = step * inv_h, norm = kInvSqrt2Pi / h;
  constexpr std::int64_t kBlock = 64;
  // δ ≤ 0.25 keeps |u| ≤ 9 + 64δ = 25 over a block: exp(−u²/2) ≥ 1e-136, no underflow, and the ~2·64
  // roundings of the recurrence stay near 1e-14 relative.
  const bool step_kernel = delta <= 0.25;
  const double q = std::exp(-delta * delta);
  const std::int64_t blocks = (n + kBlock - 1) / kBlock;
  internal::for_each_index(std::size_t(blocks), parallel, [&](std::size_t b) {
    const std::int64_t j0 = std::int64_t(b) * kBlock, j1 = std::min(n, j0 + kBlock);
    if (!step_kernel) {
      for (std::int64_t j = j0; j < j1; ++j) {
        const double x = lo + step * double(j);
        const auto e = eval(x);
        c.d_mm[std::size_t(j)] = x, c.f[std::size_t(j)] = e[0], c.df[std::size_t(j)] = e[1];
        c.d2f[std::size_t(j)] = e[2];
      }
      return;
    }
    const double x0 = lo + step * double(j0), x1 = lo + step * double(j1 - 1);
    const auto first = std::lower_bound(values_.begin(), values_.end(), x0 - kWindow * h);
    const auto last = std::upper_bound(first, values_.end(), x1 + kWindow * h);
    const std::size_t ia = std::size_t(first - values_.begin()), m = std::size_t(last - first);
    // e[i] = w·exp(−u²/2) and r[i] = exp(−uδ − δ²/2) at the current sample, for the values of the block.
    std::vector<double> e(m), r(m);
    for (std::size_t i = 0; i < m; ++i) {
      const double u = (x0 - values_[ia + i]) * inv_h;
      e[i] = weights_[ia + i] * std::exp(-0.5 * u * u);
      r[i] = std::exp(-u * delta - 0.5 * delta * delta);
    }
    for (std::int64_t j = j0; j < j1; ++j) {
      const double x = lo + step * double(j);
      // The window of eval(x), as an index range into the block's values.
      const std::size_t a = std::size_t(std::lower_bound(first, last, x - kWindow * h) - first);
      const std::size_t z =
          std::size_t(std::upper_bound(first + std::ptrdiff_t(a), last, x + kWindow * h) - first);
      double s0 = 0.0, s1 = 0.0, s2 = 0.0;
      for (std::size_t i = a; i < z; ++i) {
        const double u = (x - values_[ia + i]) * inv_h;
        s0 += e[i];
        s1 -= u * e[i];
        s2 += (u * u - 1.0) * e[i];
      }
      c.d_mm[std::size_t(j)] = x;
      c.f[std::size_t(j)] = norm * s0;
      c.df[std::size_t(j)] = norm * s1 / h;
      c.d2f[std::size_t(j)] = norm * s2 / (h * h);
      if (j + 1 < j1)
        for (std::size_t i = 0; i < m; ++i) {
          e[i] *= r[i];
          r[i] *= q;
        }
    }
  });
  return c;
}

double KernelDensity::f(double x) const {
  return eval(x)[0];
}
double KernelDensity::df(double x) const {
  return eval(x)[1];
}
double KernelDensity::d2f(double x) const {
  return eval(x)[2];
}

std::vector<double> KernelDensity::inflection_points(double step_mm) const {
  const CurveGrid g = curve_grid(*this, step_mm);
  const DensityCurve c = sample_curve(*this, g);
  std::vector<double> out;
  for (const auto& x : crossings(*this, c)) out.push_back(x.first);
  return out;
}

// --- thresholds ------------------------------------------------------------------------------------------

DensityThresholds density_thresholds(const std::vector<double>& values, const std::vector<double>& weights,
                                     const DensityThresholdOptions& options) {
  const KernelDensity kde(values, weights, options.kde);
  DensityThresholds r;
  r.bandwidth_mm = kde.bandwidth();
  r.effective_sample_size = kde.effective_sample_size();
  r.t_mm = {kNaN, kNaN, kNaN};
  r.first_mode_mm = kNaN;
  r.status = ThresholdStatus::FewerThan3Inflections;
  const CurveGrid grid = curve_grid(kde, options.grid_step_mm);
  r.curve = sample_curve(kde, grid);
  const DensityCurve& c = r.curve;
  const std::size_t n = c.f.size();

  const auto zeros = crossings(kde, c);
  for (const auto& z : zeros) {
    InflectionPoint p;
    p.d_mm = z.first;
    const auto e = kde.eval(z.first);
    p.f = e[0];
    p.df = e[1];
    r.inflections.push_back(p);
  }

  // 1. First significant mode (grid maxima; plateaus count once, at their last sample).
  const double fmax = *std::max_element(c.f.begin(), c.f.end());
  std::size_t mode = n;
  for (std::size_t i = 1; i + 1 < n; ++i) {
    if (!(c.f[i] > c.f[i - 1] && c.f[i] >= c.f[i + 1])) continue;
    if (prominence(c.f, 0, i, i, c.f[i]) >= options.mode_prominence * fmax) {
      mode = i;
      break;
    }
  }
  if (mode == n) return r;
  auto df = [&](double x) { return kde.df(x); };
  r.first_mode_mm = c.df[mode] == 0.0  ? c.d_mm[mode]
                    : c.df[mode] > 0.0 ? bisect(df, c.d_mm[mode], c.d_mm[mode + 1], true)
                                       : bisect(df, c.d_mm[mode - 1], c.d_mm[mode], true);

  // 2–3. Candidates beyond the mode and their flank prominence in g = −f' on [mode, end].
  std::vector<double> g(n);
  for (std::size_t i = 0; i < n; ++i) g[i] = -c.df[i];
  double gmax = 0.0;
  for (std::size_t i = mode; i < n; ++i) gmax = std::max(gmax, g[i]);
  std::vector<double> chosen;
  for (std::size_t k = 0; k < zeros.size(); ++k) {
    InflectionPoint& p = r.inflections[k];
    const bool neg_to_pos = !zeros[k].second;
    if (!neg_to_pos || !(p.d_mm > r.first_mode_mm) || !(p.df < 0.0)) continue;
    p.falling_steepest = true;
    // Samples il < x < ir = il + 1.
    const std::size_t il =
        std::min<std::size_t>(n - 2, std::size_t(std::max(0.0, std::floor((p.d_mm - grid.lo) / grid.step))));
    const std::size_t ir = il + 1;
    if (il < mode) continue;
    const double prom = gmax > 0.0 ? prominence(g, mode, il, ir, -p.df) / gmax : 0.0;
    p.prominence = prom;
    p.significant = prom >= options.flank_prominence;
    if (p.significant) chosen.push_back(p.d_mm);
  }

  // 4. The first three.
  if (chosen.size() >= 3) {
    r.t_mm = {chosen[0], chosen[1], chosen[2]};
    r.status = ThresholdStatus::Ok;
  }
  return r;
}

// --- mesh ------------------------------------------------------------------------------------------------

std::vector<double> vertex_areas(const Mesh& mesh) {
  const internal::MeshTriangles mt =
      internal::mesh_triangles(mesh, internal::FirstCorner::Target, "functional regions");
  std::vector<double> area(mt.point.size(), 0.0);
  internal::add_vertex_areas(mt.point, mt.tri, area);
  return area;
}

FunctionalRegionsResult functional_regions(Mesh& mesh, const Vec3& centroid_mm,
                                           const FunctionalRegionsOptions& options) {
  if (mesh.number_of_vertices() == 0) throw InvalidInput("functional regions: mesh has no vertices");
  if (!centroid_mm.allFinite()) throw InvalidInput("functional regions: centroid is not finite");
  const std::vector<double> area = vertex_areas(mesh);

  std::vector<double> dist, weight;
  dist.reserve(mesh.number_of_vertices());
  weight.reserve(mesh.number_of_vertices());
  for (VertexIndex v : mesh.vertices()) {
    const Point3& p = mesh.point(v);
    dist.push_back((Vec3(p.x(), p.y(), p.z()) - centroid_mm).norm());
    weight.push_back(options.weights == DensityWeights::Area ? area[std::size_t(v)] : 1.0);
  }
  if (options.weights == DensityWeights::Area && !(std::accumulate(weight.begin(), weight.end(), 0.0) > 0.0))
    throw InvalidInput("functional regions: the mesh has zero area (area weights)");

  FunctionalRegionsResult r;
  r.density = density_thresholds(dist, weight, options.density);
  const bool ok = r.density.status == ThresholdStatus::Ok;
  const double t1 = r.density.t_mm[0], t2 = r.density.t_mm[1];

  auto dmap = mesh.add_property_map<VertexIndex, float>(prop::dist_centroid_mm, 0.0f).first;
  auto rmap = mesh.add_property_map<VertexIndex, int>(prop::region, -1).first;
  std::size_t i = 0;
  for (VertexIndex v : mesh.vertices()) {
    const double d = dist[i++];
    dmap[v] = float(d);
    int reg = -1;
    if (ok) {
      reg = d < t1 ? 0 : d < t2 ? 1 : 2;
      r.region_area_mm2[std::size_t(reg)] += area[std::size_t(v)];
      ++r.region_vertices[std::size_t(reg)];
    }
    rmap[v] = reg;
  }
  return r;
}

}  // namespace osteomap

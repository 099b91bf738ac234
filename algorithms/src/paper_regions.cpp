// The paper's rule: first falling-flank inflections of the density of distances to the body centroid
// (paper_regions.h).
#include "osteomap/algorithms/paper_regions.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>
#include <utility>

#include "internal/loops.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"

namespace osteomap {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr std::int64_t kMinSamples = 2049;
constexpr std::int64_t kMaxSamples = 262145;

//! Root of fn in [a, b] given that fn(a) ≥ 0 is `a_nonneg` and fn(b) has the other sign (bisection).
template <class Fn>
double bisect(const Fn& fn, double a, double b, bool a_nonneg) {
  for (int it = 0; it < 200 && b - a > 1e-9; ++it) {
    const double m = 0.5 * (a + b);
    if ((fn(m) >= 0.0) == a_nonneg)
      a = m;
    else
      b = m;
  }
  return 0.5 * (a + b);
}

}  // namespace

const char* reason(PaperRuleStatus s) {
  return enum_reason(s);
}

PaperRuleStatus parse_paper_rule_status(const std::string& name) {
  return parse_enum<PaperRuleStatus>(name);
}

PaperThresholds paper_thresholds(const std::vector<double>& values, const std::vector<double>& weights,
                                 const PaperRuleOptions& options) {
  if (!(options.grid_step_mm > 0.0) || !std::isfinite(options.grid_step_mm))
    throw InvalidInput("paper rule: grid step " + std::to_string(options.grid_step_mm) +
                       " mm is not finite and > 0");
  if (!(options.bandwidth_scale > 0.0) || !std::isfinite(options.bandwidth_scale))
    throw InvalidInput("paper rule: bandwidth scale " + std::to_string(options.bandwidth_scale) +
                       " is not finite and > 0");
  KernelDensity kde(values, weights, options.kde);
  if (options.bandwidth_scale != 1.0) {
    KernelDensityOptions fixed;
    fixed.bandwidth = BandwidthRule::Fixed;
    fixed.fixed_bandwidth_mm = kde.bandwidth() * options.bandwidth_scale;
    kde = KernelDensity(values, weights, fixed);
  }
  PaperThresholds r;
  r.bandwidth_mm = kde.bandwidth();
  r.effective_sample_size = kde.effective_sample_size();
  r.t_mm = {kNaN, kNaN, kNaN};
  r.body_mode_mm = kNaN;

  // Sampling grid over [min − 3h, max + 3h].
  const double h = kde.bandwidth();
  const double lo = kde.min_value() - 3.0 * h, hi = kde.max_value() + 3.0 * h;
  const double want = std::ceil((hi - lo) / options.grid_step_mm) + 1.0;
  const std::int64_t n = std::clamp<std::int64_t>(
      want > double(kMaxSamples) ? kMaxSamples : std::int64_t(want), kMinSamples, kMaxSamples);
  const double step = (hi - lo) / double(n - 1);
  r.curve = kde.sample(lo, step, n);
  const DensityCurve& c = r.curve;

  // 1. The body's mode: the first local maximum of f on the grid, refined to the zero of f'.
  std::size_t mode = std::size_t(n);
  for (std::size_t i = 1; i + 1 < std::size_t(n); ++i)
    if (c.f[i] > c.f[i - 1] && c.f[i] >= c.f[i + 1]) {
      mode = i;
      break;
    }
  auto df = [&](double x) { return kde.df(x); };
  auto d2f = [&](double x) { return kde.d2f(x); };
  if (mode < std::size_t(n)) {
    r.body_mode_mm = c.df[mode] == 0.0  ? c.d_mm[mode]
                     : c.df[mode] > 0.0 ? bisect(df, c.d_mm[mode], c.d_mm[mode + 1], true)
                                        : bisect(df, c.d_mm[mode - 1], c.d_mm[mode], true);
  }

  // 2. Inflections; the falling-flank ones beyond the mode.
  for (std::size_t i = 0; i + 1 < std::size_t(n); ++i) {
    const bool a = c.d2f[i] >= 0.0, b = c.d2f[i + 1] >= 0.0;
    if (a == b) continue;
    const double x = bisect(d2f, c.d_mm[i], c.d_mm[i + 1], a);
    r.inflections_mm.push_back(x);
    if (!a && x > r.body_mode_mm && kde.df(x) < 0.0) r.falling_inflections_mm.push_back(x);
  }

  // 3. T1, T2, T3.
  const auto& fi = r.falling_inflections_mm;
  for (std::size_t k = 0; k < 3 && k < fi.size(); ++k) r.t_mm[k] = fi[k];
  r.status = fi.size() >= 3   ? PaperRuleStatus::Ok
             : fi.size() == 2 ? PaperRuleStatus::NoT3
                              : PaperRuleStatus::OnlyT1;
  return r;
}

PaperRegionsResult paper_regions(Mesh& mesh, const Vec3& centroid_mm, const PaperRuleOptions& options) {
  if (mesh.number_of_vertices() == 0) throw InvalidInput("paper rule: the mesh has no vertices");
  if (!centroid_mm.allFinite()) throw InvalidInput("paper rule: the centroid is not finite");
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
    throw InvalidInput("paper rule: the mesh has zero area (area weights)");

  PaperRegionsResult r;
  r.density = paper_thresholds(dist, weight, options);
  const bool ok = has_regions(r.density.status);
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

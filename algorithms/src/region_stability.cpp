// Per-vertebra stability of the regions under small perturbations (region_stability.h).
#include "osteomap/algorithms/region_stability.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "internal/loops.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"

namespace osteomap {

namespace {

struct Outcome {
  std::string status;
  bool regions = false;
  std::vector<int> region;
  VertebraLandmarks landmarks;  // canal
  std::array<double, 3> t{};    // paper
};

Outcome run(Mesh& mesh, const LabelVolume& labels, int label, const Vec3& c, RegionMethod m,
            const PaperRuleOptions& po, const VertebraRegionsOptions& co) {
  Outcome o;
  if (m == RegionMethod::Paper) {
    const PaperRegionsResult r = paper_regions(mesh, c, po);
    o.status = to_string(r.density.status);
    o.regions = has_regions(r.density.status);
    o.t = r.density.t_mm;
  } else {
    const VertebraRegionsResult r = vertebra_regions(mesh, labels, label, c, co);
    o.status = to_string(r.status);
    o.regions = r.status == VertebraRegionsStatus::Ok;
    o.landmarks = r.landmarks;
  }
  o.region = vertex_regions_of(mesh);
  return o;
}

std::vector<double> thresholds(const Outcome& o, const Outcome& ref, RegionMethod m) {
  if (m == RegionMethod::Paper) return {o.t[0], o.t[1], o.t[2]};
  return canal_thresholds(o.landmarks, ref.landmarks);
}

}  // namespace

RegionMethod parse_region_method(const std::string& name) {
  return parse_enum<RegionMethod>(name);
}

std::vector<double> canal_thresholds(const VertebraLandmarks& run, const VertebraLandmarks& frame) {
  const Vec3 ap = frame.axes.row(1).transpose(), si = frame.axes.row(2).transpose();
  const Vec3 ap_r = run.axes.row(1).transpose(), si_r = run.axes.row(2).transpose();
  const Vec3 d = run.centroid_mm - frame.centroid_mm;
  return {ap.dot(d + run.canal_front_mm * ap_r), run.ring_thickness_mm, si.dot(d + run.arch_w_lo_mm * si_r),
          si.dot(d + run.arch_w_hi_mm * si_r)};
}

RegionStabilityResult region_stability(Mesh& mesh, const LabelVolume& labels, int label,
                                       const Vec3& centroid_mm, RegionMethod method,
                                       const RegionStabilityOptions& o) {
  if (!(o.centroid_shift_mm > 0.0) || !std::isfinite(o.centroid_shift_mm))
    throw InvalidInput("region stability: centroid_shift_mm must be finite and > 0");
  if (!(o.scale_change > 0.0 && o.scale_change < 0.5))
    throw InvalidInput("region stability: scale_change must be in (0, 0.5)");
  if (!(o.min_agreement >= 0.0 && o.min_agreement <= 1.0))
    throw InvalidInput("region stability: min_agreement must be in [0, 1]");
  if (!(o.max_threshold_change_mm >= 0.0))
    throw InvalidInput("region stability: max_threshold_change_mm must be >= 0");
  if (!(o.threshold_change_voxels >= 0.0))
    throw InvalidInput("region stability: threshold_change_voxels must be >= 0");

  const Outcome base = run(mesh, labels, label, centroid_mm, method, o.paper, o.canal);
  std::vector<float> base_dist;
  if (method == RegionMethod::Paper) {
    const auto dmap = mesh.property_map<VertexIndex, float>(prop::dist_centroid_mm).first;
    for (VertexIndex v : mesh.vertices()) base_dist.push_back(dmap[v]);
  }
  RegionStabilityResult r;
  r.status = base.status;
  r.thresholds_mm = thresholds(base, base, method);
  auto compare = [&](const std::string& what, const Outcome& x) {
    StabilityRun s;
    s.perturbation = what;
    s.status = x.status;
    s.agreement = region_agreement(mesh, base.region, x.region);
    const auto a = r.thresholds_mm, b = thresholds(x, base, method);
    for (std::size_t k = 0; k < a.size(); ++k)
      if (std::isfinite(a[k]) && std::isfinite(b[k]))
        s.max_threshold_change_mm = std::max(s.max_threshold_change_mm, std::abs(a[k] - b[k]));
    if (x.status != base.status) ++r.status_changes;
    if (s.agreement < r.min_agreement) {
      r.min_agreement = s.agreement;
      r.worst = what;
    }
    r.max_threshold_change_mm = std::max(r.max_threshold_change_mm, s.max_threshold_change_mm);
    r.runs.push_back(s);
  };
  const char* axis = "xyz";
  for (int a = 0; a < 3; ++a)
    for (int sign : {+1, -1}) {
      Vec3 c = centroid_mm;
      c[a] += sign * o.centroid_shift_mm;
      compare(std::string("centroid ") + (sign > 0 ? "+" : "-") + axis[a] + " " +
                  internal::format_number(o.centroid_shift_mm) + " mm",
              run(mesh, labels, label, c, method, o.paper, o.canal));
    }
  for (int sign : {+1, -1}) {
    const double f = 1.0 + sign * o.scale_change;
    PaperRuleOptions po = o.paper;
    VertebraRegionsOptions co = o.canal;
    po.bandwidth_scale *= f;
    co.body_ball_fraction = std::min(0.99, co.body_ball_fraction * f);
    compare(
        std::string(method == RegionMethod::Paper ? "bandwidth" : "ball") + " x" + internal::format_number(f),
        run(mesh, labels, label, centroid_mm, method, po, co));
  }
  r.threshold_limit_mm =
      std::max(o.max_threshold_change_mm, o.threshold_change_voxels * labels.grid.spacing().maxCoeff());
  r.stable = r.status_changes == 0 && r.min_agreement >= o.min_agreement &&
             r.max_threshold_change_mm <= r.threshold_limit_mm;
  if (r.stable) r.worst.clear();
  // Leave the mesh as the unperturbed run wrote it.
  auto rmap = mesh.property_map<VertexIndex, int>(prop::region).first;
  for (VertexIndex v : mesh.vertices()) rmap[v] = base.region[std::size_t(v)];
  if (method == RegionMethod::Paper) {
    auto dmap = mesh.property_map<VertexIndex, float>(prop::dist_centroid_mm).first;
    for (VertexIndex v : mesh.vertices()) dmap[v] = base_dist[std::size_t(v)];
  }
  return r;
}

}  // namespace osteomap

// Single-exam spine characterisation: surfaces, body centroids, texture, functional regions, region
// statistics.
#include "osteomap/algorithms/spine.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <set>

#include "internal/loops.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"

namespace osteomap {

std::array<RegionStats, 3> region_statistics(const Mesh& mesh, const std::vector<MapCriterion>& criteria) {
  const auto rmap = mesh.property_map<VertexIndex, int>(prop::region);
  if (!rmap.second) throw InvalidInput(std::string("region_statistics: the mesh has no ") + prop::region);
  std::vector<Mesh::Property_map<VertexIndex, float>> hu;
  for (MapCriterion c : criteria) {
    const auto m = mesh.property_map<VertexIndex, float>(hu_property(c));
    if (!m.second) throw InvalidInput(std::string("region_statistics: the mesh has no ") + hu_property(c));
    hu.push_back(m.first);
  }
  const std::vector<double> area = vertex_areas(mesh);
  std::array<RegionStats, 3> out;
  std::array<std::vector<std::vector<double>>, 3> values;
  for (auto& v : values) v.assign(criteria.size(), {});
  for (VertexIndex v : mesh.vertices()) {
    const int r = rmap.first[v];
    if (r < 0 || r > 2) continue;
    auto& s = out[std::size_t(r)];
    s.area_mm2 += area[std::size_t(v)];
    ++s.vertices;
    for (std::size_t c = 0; c < criteria.size(); ++c) {
      const double x = hu[c][v];
      if (std::isfinite(x)) values[std::size_t(r)][c].push_back(x);
    }
  }
  for (std::size_t r = 0; r < 3; ++r)
    for (std::size_t c = 0; c < criteria.size(); ++c) {
      RegionCriterionStats st;
      st.criterion = criteria[c];
      const CriterionStats d = describe_values(values[r][c]);  // NaN statistics when empty
      st.valid = d.valid;
      st.mean = d.mean;
      st.median = d.median;
      st.std = d.std;
      out[r].criteria.push_back(st);
    }
  return out;
}

namespace {

//! The paper rule rerun with the bandwidth × (1 ± o.bandwidth_check): a T_k whose nearest falling-flank
//! inflection in the rerun is not the rerun's k-th (the rule took another inflection) is flagged.
void bandwidth_warnings(VertebraAnalysis& v, const SpineOptions& o) {
  if (!(o.bandwidth_check > 0.0)) return;
  const PaperThresholds& base = v.density.density;
  const Mesh& mesh = *v.mesh;
  std::vector<double> dist, weight;
  const std::vector<double> area =
      o.paper.weights == DensityWeights::Area ? vertex_areas(mesh) : std::vector<double>{};
  for (VertexIndex x : mesh.vertices()) {
    const Point3& p = mesh.point(x);
    dist.push_back((Vec3(p.x(), p.y(), p.z()) - v.centroid_mm).norm());
    weight.push_back(area.empty() ? 1.0 : area[std::size_t(x)]);
  }
  // The rule at the two bandwidths, each computed once, when some T_k needs it.
  const std::array<double, 2> factors{1.0 - o.bandwidth_check, 1.0 + o.bandwidth_check};
  std::array<std::optional<PaperThresholds>, 2> at;
  for (int k = 0; k < 3; ++k) {
    const double t = base.t_mm[std::size_t(k)];
    if (!std::isfinite(t)) continue;
    for (std::size_t q = 0; q < 2; ++q) {
      const double f = factors[q];
      if (!at[q]) {
        PaperRuleOptions po = o.paper;
        po.bandwidth_scale *= f;
        at[q] = paper_thresholds(dist, weight, po);
      }
      const PaperThresholds& r = *at[q];
      const auto& fi = r.falling_inflections_mm;
      if (fi.empty()) continue;
      std::size_t nearest = 0;
      for (std::size_t i = 1; i < fi.size(); ++i)
        if (std::abs(fi[i] - t) < std::abs(fi[nearest] - t)) nearest = i;
      if (nearest == std::size_t(k)) continue;
      const double moved = r.t_mm[std::size_t(k)];
      char line[256];
      std::snprintf(
          line, sizeof line,
          "T%d %.1f mm becomes %s with the bandwidth x%.2g (the rule takes another inflection): "
          "T%d is not reliable",
          k + 1, t,
          std::isfinite(moved) ? (internal::format_number(moved, "%.1f") + " mm").c_str() : "absent", f,
          k + 1);
      v.warnings.push_back(line);
      break;
    }
  }
}

//! Steps 4–8 of the file comment on one vertebra whose surface, centroid and texture are done.
//! `canal`: o.canal with the vertebra's prepare_vertebra, which the canal method's runs on it (the centroid's
//! refinement, its regions, the trabecular ROI, the stability reruns) share: its crop, distance map and
//! openings.
void regions_and_density(VertebraAnalysis& v, const ImageVolume& image, const LabelVolume& labels,
                         const VertebraRegionsOptions& canal, const SpineOptions& o) {
  Mesh& mesh = *v.mesh;
  v.density = paper_regions(mesh, v.centroid_mm, o.paper);  // v:dist_centroid_mm, T1–T3 (and v:region)
  std::string no_regions;
  if (o.region_method == RegionMethod::Paper) {
    v.has_regions = has_regions(v.density.density.status);
    if (!v.has_regions) no_regions = std::string("paper rule: ") + reason(v.density.density.status);
  } else {
    v.canal = vertebra_regions(mesh, labels, v.label, v.centroid_mm, canal);
    v.has_regions = v.canal.status == VertebraRegionsStatus::Ok;
    if (!v.has_regions) no_regions = std::string("canal method: ") + reason(v.canal.status);
  }
  if (v.has_regions) v.region_stats = region_statistics(mesh, o.map.criteria);
  if (o.reference && v.has_regions) {
    try {
      v.reference =
          region_agreement(mesh, vertex_regions_of(mesh), labels, v.label, *o.reference, o.reference_values);
      v.reference_checked = true;
    } catch (const InvalidInput& e) {  // the reference has no voxel of this vertebra's label
      v.warnings.push_back(std::string("no agreement with the reference: ") + e.what());
    }
  }
  bandwidth_warnings(v, o);
  TrabecularOptions to = o.trabecular;
  to.regions = canal;
  v.trabecular = trabecular_density(image, labels, v.label, v.centroid_mm, to);
  if (o.stability && v.has_regions) {
    RegionStabilityOptions so = o.stability_options;
    so.paper = o.paper;
    so.canal = canal;
    v.stability = region_stability(mesh, labels, v.label, v.centroid_mm, o.region_method, so);
    v.stability_checked = true;
  }
  if (!v.border_axes.empty()) {
    v.status = VertebraStatus::Truncated;
    v.reason = "the label touches the volume's border (" + join_border_axes(v.border_axes) +
               "): cut by the field of view" + (no_regions.empty() ? "" : "; " + no_regions);
  } else if (!v.has_regions) {
    v.status = VertebraStatus::NoRegions;
    v.reason = no_regions;
  } else {
    v.status = VertebraStatus::Ok;
  }
}

}  // namespace

SpineAnalysis analyse_spine(const ImageVolume& image, const LabelVolume& labels,
                            const SpineOptions& options) {
  if (!image.grid.same_as(labels.grid))
    throw InvalidInput("analyse_spine: the image and the mask are on different grids: " +
                       image.grid.describe_difference(labels.grid));
  require_label_map(labels);
  if (options.reference && !options.reference->grid.same_as(labels.grid))
    throw InvalidInput("analyse_spine: the reference subregion mask is not on the mask's grid: " +
                       labels.grid.describe_difference(options.reference->grid));
  SpineAnalysis result;
  result.criteria = options.map.criteria;
  result.region_method = options.region_method;
  // Every label's box, once: the per-vertebra steps crop from it instead of scanning the whole volume.
  const std::map<int, LabelBox> boxes = label_boxes(labels);
  std::vector<int> present;
  for (const auto& [l, b] : boxes) present.push_back(l);
  // Names and cranio-caudal order; a message names the conventions that fit the mask.
  require_spine_mask(boxes, labels.grid, options.convention);
  std::vector<int> wanted;
  for (int l : present) {
    if (is_vertebra(l, options.convention))
      wanted.push_back(l);
    else
      result.ignored_labels.push_back(l);
  }
  if (!options.only.empty()) {
    const std::set<int> have(present.begin(), present.end());
    for (int l : options.only) {
      if (!have.count(l)) throw InvalidInput("label " + std::to_string(l) + ": not present in the mask");
      if (!is_vertebra(l, options.convention))
        throw InvalidInput("label " + std::to_string(l) + ": not a vertebra under this label convention");
    }
    std::vector<int> keep;
    for (int l : wanted)
      if (std::find(options.only.begin(), options.only.end(), l) != options.only.end()) keep.push_back(l);
    wanted = keep;
  }
  if (wanted.empty()) throw InvalidInput("the mask holds no vertebra label under this label convention");
  const auto at_border = labels_at_border(labels);

  ExtractSurfacesOptions eo = options.extract;
  eo.labels = wanted;
  ExtractSurfacesResult surfaces = extract_surfaces(labels, boxes, eo);

  // The surfaces come from extract_surfaces: closed and free of self-intersections by construction, so the
  // auto inside test need not look for self-intersections.
  MapTextureOptions map_options = options.map;
  map_options.inside.check_self_intersections = false;
  // The vertebrae are independent (own mesh, read-only volumes): analysed in parallel, each into its slot,
  // so the result does not depend on the thread count or the order in which they finish.
  result.vertebrae.resize(surfaces.surfaces.size());
  auto analyse_one = [&](std::size_t index) {
    LabelSurface& s = surfaces.surfaces[index];
    if (options.progress)
      options.progress(label_stem(s.label, options.convention) + " (" + std::to_string(index + 1) + "/" +
                       std::to_string(surfaces.surfaces.size()) + ", " + std::to_string(s.stats.vertices) +
                       " vertices)");
    VertebraAnalysis& v = result.vertebrae[index];
    const LabelBox& box = boxes.at(s.label);
    v.label = s.label;
    v.name = label_stem(s.label, options.convention);
    v.mesh = s.mesh;
    v.surface = s.stats;
    if (auto it = at_border.find(s.label); it != at_border.end()) v.border_axes = it->second;
    try {
      VertebraRegionsOptions canal = options.canal;
      canal.prepared = prepare_vertebra(labels, s.label, canal, &box);
      // The core centroid (step 5 of body_centroid.h); its refinement by the body region (step 6) runs here,
      // with the analysis's canal options and its prepared vertebra.
      BodyCentroidOptions core = options.centroid;
      core.refine = false;
      if (auto it = options.centroids_mm.find(s.label); it != options.centroids_mm.end()) {
        v.centroid_mm = it->second;
        v.centroid_source = CentroidSource::File;
      } else {
        v.centroid_mm = estimate_body_centroid(labels, s.label, box, core).centroid_mm;
        if (options.centroid.refine)
          v.centroid_mm = body_region_centroid(labels, s.label, v.centroid_mm, canal).centroid_mm;
        v.centroid_source = CentroidSource::Estimated;
      }
      const Index3 c = labels.grid.nearest_voxel(v.centroid_mm);
      v.centroid_in_label = labels.grid.contains(c[0], c[1], c[2]) && labels.at(c[0], c[1], c[2]) == s.label;
      if (v.centroid_source == CentroidSource::File) {
        // A given centroid is checked against the vertebra it is given for.
        const BodyCentroidResult est = estimate_body_centroid(labels, s.label, box, core);
        const double off = (v.centroid_mm - est.centroid_mm).norm();
        if (!v.centroid_in_label)
          v.warnings.push_back("the centroid given lies outside the vertebra's voxels");
        if (off > est.max_distance_mm)
          v.warnings.push_back("the centroid given lies " + internal::format_number(off, "%.1f") +
                               " mm from the thickest part of the vertebra (its radius " +
                               internal::format_number(est.max_distance_mm, "%.1f") +
                               " mm): a centroid of another vertebra or convention?");
      }
      v.texture = map_texture(*s.mesh, image, map_options);
      // What the surface and the mapping flagged (islands, cavities, ties …) belongs to the vertebra's
      // warnings.
      v.warnings.insert(v.warnings.end(), s.warnings.begin(), s.warnings.end());
      v.warnings.insert(v.warnings.end(), v.texture.warnings.begin(), v.texture.warnings.end());
      regions_and_density(v, image, labels, canal, options);
    } catch (const Error& e) {
      v.status = VertebraStatus::Failed;
      v.reason = e.what();
    }
  };
  if (options.parallel && surfaces.surfaces.size() > 1)
    tbb::parallel_for(std::size_t(0), surfaces.surfaces.size(), analyse_one, tbb::simple_partitioner());
  else
    for (std::size_t i = 0; i < surfaces.surfaces.size(); ++i) analyse_one(i);
  return result;
}

}  // namespace osteomap

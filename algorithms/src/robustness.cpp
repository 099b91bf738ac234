#include "osteomap/algorithms/robustness.h"

#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <set>

#include "internal/counter_random.h"
#include "internal/loops.h"
#include "internal/mesh_measures.h"
#include "internal/union_find.h"
#include "osteomap/algorithms/functional_regions.h"
#include "osteomap/algorithms/map_surfaces.h"
#include "osteomap/algorithms/vertebra_regions.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/core/statistics.h"

namespace osteomap {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// --- the pipeline on one mask ------------------------------------------------------------------------------

//! One bone of one pipeline run.
struct BoneOutcome {
  int label = 0;
  std::shared_ptr<Mesh> mesh;
  SurfaceStats stats;
  std::vector<CriterionStats> texture;  //!< per requested criterion (request order)
  bool vertebra = false;
  VertebraStatus status = VertebraStatus::Failed;
  Vec3 centroid = Vec3::Constant(kNaN);
  bool has_regions = false;
  PaperThresholds density;
  std::array<RegionStats, 3> region_stats{};
  double trabecular_mean = kNaN;
  double reference_agreement = kNaN;  //!< regions against the reference subregions (when given)
  double boundary_offset_vox = kNaN;  //!< the image's edge against the surface (boundary_offset.h)
  std::vector<std::string> warnings;  //!< what the pipeline flagged on this bone
};

struct CaseOutcome {
  std::map<int, BoneOutcome> bones;
  std::string failure;  //!< the pipeline threw on this mask (e.g. every vertebra erased)
};

//! Area-weighted agreement of a vertebra's regions with the reference subregions around its voxels in the
//! clean mask (NaN without regions or reference voxels).
double reference_agreement(const Mesh& mesh, const LabelVolume& clean_mask, int label,
                           const RobustnessOptions& o) {
  const auto region = mesh.property_map<VertexIndex, int>(prop::region);
  if (!region.second) return kNaN;
  std::vector<int> regions(mesh.num_vertices(), -1);
  for (VertexIndex v : mesh.vertices()) regions[std::size_t(v)] = region.first[v];
  try {
    return region_agreement(mesh, regions, clean_mask, label, *o.reference, o.reference_values).agreement;
  } catch (const InvalidInput&) {
    return kNaN;  // the vertebra has no reference voxel
  }
}

CaseOutcome run_pipeline(const ImageVolume& image, const LabelVolume& mask, const LabelVolume& clean_mask,
                         const RobustnessOptions& o, InsideMethod inside, bool spine,
                         const std::vector<int>& labels) {
  CaseOutcome out;
  // Only the bones of the clean run that are still present are analysed (a lost bone is a metric).
  const std::vector<int> in_mask = labels_present(mask);
  std::vector<int> present;
  for (int l : labels)
    if (std::binary_search(in_mask.begin(), in_mask.end(), l)) present.push_back(l);
  if (present.empty()) return out;
  try {
    if (spine) {
      SpineOptions so = o.spine;
      so.convention = o.convention;
      so.only = present;
      so.map = o.map;
      so.map.criteria = o.criteria;
      so.map.inside.method = inside;
      so.extract = o.extract;
      so.stability = false;
      so.map.parallel = so.extract.parallel = o.parallel;
      const SpineAnalysis a = analyse_spine(image, mask, so);
      for (const VertebraAnalysis& v : a.vertebrae) {
        BoneOutcome b;
        b.label = v.label;
        b.vertebra = true;
        b.status = v.status;
        if (!v.mesh) continue;  // failed without a surface: counted as lost
        b.mesh = v.mesh;
        b.stats = v.surface;
        b.texture = v.texture.stats;
        b.boundary_offset_vox = v.texture.boundary_offset_vox;
        b.centroid = v.centroid_mm;
        b.has_regions = v.has_regions;
        b.density = v.density.density;
        b.region_stats = v.region_stats;
        b.trabecular_mean = v.trabecular.mean;
        if (o.reference && v.has_regions)
          b.reference_agreement = reference_agreement(*v.mesh, clean_mask, v.label, o);
        b.warnings = v.warnings;
        out.bones[b.label] = std::move(b);
      }
    } else {
      MapSurfacesOptions mo;
      mo.extract = o.extract;
      mo.extract.labels = present;
      mo.map = o.map;
      mo.map.criteria = o.criteria;
      mo.map.inside.method = inside;
      mo.map.parallel = mo.extract.parallel = o.parallel;
      mo.convention = o.convention;
      const MapSurfacesResult r = map_label_surfaces(image, mask, mo);
      for (const MappedSurface& s : r.surfaces) {
        BoneOutcome b;
        b.label = s.label;
        b.mesh = s.mesh;
        b.stats = s.stats;
        b.texture = s.texture.stats;
        b.boundary_offset_vox = s.texture.boundary_offset_vox;
        b.warnings = s.warnings;
        b.warnings.insert(b.warnings.end(), s.texture.warnings.begin(), s.texture.warnings.end());
        out.bones[b.label] = std::move(b);
      }
    }
  } catch (const Error& e) {
    out.failure = e.what();
  }
  return out;
}

// --- matching a noisy surface to the clean one
// ---------------------------------------------------------------

using Primitive = CGAL::AABB_face_graph_triangle_primitive<Mesh>;
using AabbTree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;

//! Per-vertex values of a mesh as doubles (NaN where absent).
std::vector<double> vertex_values(const Mesh& m, const char* name) {
  std::vector<double> out(m.num_vertices(), kNaN);
  if (auto p = m.property_map<VertexIndex, float>(name); p.second)
    for (VertexIndex v : m.vertices()) out[std::size_t(v)] = double(p.first[v]);
  return out;
}
std::vector<int> vertex_ints(const Mesh& m, const char* name, int missing) {
  std::vector<int> out(m.num_vertices(), missing);
  if (auto p = m.property_map<VertexIndex, int>(name); p.second)
    for (VertexIndex v : m.vertices()) out[std::size_t(v)] = p.first[v];
  return out;
}

enum VertexClass : int { kSurface = 0, kIsland = 1, kCavity = 2 };

struct Match {
  std::vector<double> dist;                   //!< per noisy vertex, mm
  std::vector<std::vector<double>> clean_hu;  //!< per criterion, per noisy vertex
  std::vector<int> clean_region;              //!< per noisy vertex (−1 none)
  std::vector<int> cls;                       //!< VertexClass per noisy vertex
  int components = 0, cavities = 0;
};

Match match_to_clean(const Mesh& noisy, const Mesh& clean, const std::vector<MapCriterion>& criteria,
                     double voxel_mm, bool parallel) {
  Match m;
  const std::size_t n = noisy.num_vertices();
  AabbTree tree(faces(clean).first, faces(clean).second, clean);
  tree.accelerate_distance_queries();
  std::vector<std::vector<double>> clean_values;
  for (MapCriterion c : criteria) clean_values.push_back(vertex_values(clean, hu_property(c)));
  const std::vector<int> clean_regions = vertex_ints(clean, prop::region, -1);
  m.dist.assign(n, kNaN);
  m.clean_hu.assign(criteria.size(), std::vector<double>(n, kNaN));
  m.clean_region.assign(n, -1);
  std::vector<VertexIndex> verts(noisy.vertices().begin(), noisy.vertices().end());
  internal::for_each_index(
      verts.size(), parallel,
      [&](std::size_t i) {
        const VertexIndex v = verts[i];
        const Point3 p = noisy.point(v);
        const auto hit = tree.closest_point_and_primitive(p);
        const Point3 q = hit.first;
        const FaceIndex f = hit.second;
        const std::size_t slot = std::size_t(v);
        m.dist[slot] = std::sqrt(CGAL::to_double(CGAL::squared_distance(p, q)));
        const auto t = internal::face_triangle(clean, f, internal::FirstCorner::Target, "clean surface");
        const Vec3 a(clean.point(t[0]).x(), clean.point(t[0]).y(), clean.point(t[0]).z());
        const Vec3 b(clean.point(t[1]).x(), clean.point(t[1]).y(), clean.point(t[1]).z());
        const Vec3 c(clean.point(t[2]).x(), clean.point(t[2]).y(), clean.point(t[2]).z());
        const Vec3 x(q.x(), q.y(), q.z());
        // Barycentric weights of q in (a, b, c) (q lies in the triangle up to rounding).
        const Vec3 n3 = (b - a).cross(c - a);
        const double nn = n3.squaredNorm();
        std::array<double, 3> w{1.0, 0.0, 0.0};
        if (nn > 0) {
          w[1] = (x - a).cross(c - a).dot(n3) / nn;
          w[2] = (b - a).cross(x - a).dot(n3) / nn;
          w[0] = 1.0 - w[1] - w[2];
        }
        const std::array<double, 3> d{(x - a).squaredNorm(), (x - b).squaredNorm(), (x - c).squaredNorm()};
        const int nearest = int(std::min_element(d.begin(), d.end()) - d.begin());
        m.clean_region[slot] = clean_regions[std::size_t(t[std::size_t(nearest)])];
        for (std::size_t k = 0; k < criteria.size(); ++k) {
          const auto& cv = clean_values[k];
          const double va = cv[std::size_t(t[0])], vb = cv[std::size_t(t[1])], vc = cv[std::size_t(t[2])];
          if (std::isfinite(va) && std::isfinite(vb) && std::isfinite(vc))
            m.clean_hu[k][slot] = w[0] * va + w[1] * vb + w[2] * vc;
          else
            m.clean_hu[k][slot] = cv[std::size_t(t[std::size_t(nearest)])];
        }
      },
      64);

  // Components of the noisy surface: surface, island or cavity.
  internal::UnionFind uf(n);
  const auto tris = internal::mesh_triangles(noisy, internal::FirstCorner::Target, "noisy surface");
  for (const auto& t : tris.tri) {
    uf.unite(t[0], t[1]);
    uf.unite(t[0], t[2]);
  }
  std::map<std::size_t, int> comp_id;  // root → component index, in vertex order
  std::vector<int> comp(n, -1);
  for (VertexIndex v : noisy.vertices()) {
    const std::size_t r = uf.find(std::size_t(v));
    auto it = comp_id.emplace(r, int(comp_id.size())).first;
    comp[std::size_t(v)] = it->second;
  }
  const int nc = int(comp_id.size());
  std::vector<double> vol6(std::size_t(nc), 0.0);
  std::vector<Vec3> ref(std::size_t(nc), Vec3::Constant(kNaN));
  for (const auto& t : tris.tri) {
    const std::size_t c = std::size_t(comp[t[0]]);
    if (!std::isfinite(ref[c][0])) ref[c] = tris.point[t[0]];
    vol6[c] += internal::signed_volume6(tris.point[t[0]] - ref[c], tris.point[t[1]] - ref[c],
                                        tris.point[t[2]] - ref[c]);
  }
  std::vector<std::vector<double>> comp_dist(static_cast<std::size_t>(nc));
  for (VertexIndex v : noisy.vertices())
    comp_dist[std::size_t(comp[std::size_t(v)])].push_back(m.dist[std::size_t(v)]);
  // The largest component (by |enclosed volume|) is surface; another one is surface when it lies on the
  // clean surface as closely as the largest does (median match distance within one voxel of the largest
  // component's), else an island (positive volume) or a cavity (an inner shell).
  std::vector<double> comp_median(std::size_t(nc), kNaN);
  int largest = 0;
  for (int c = 0; c < nc; ++c) {
    comp_median[std::size_t(c)] = median(comp_dist[std::size_t(c)]);
    if (std::abs(vol6[std::size_t(c)]) > std::abs(vol6[std::size_t(largest)])) largest = c;
    if (vol6[std::size_t(c)] < 0) ++m.cavities;
  }
  std::vector<int> comp_class(std::size_t(nc), kSurface);
  for (int c = 0; c < nc; ++c)
    if (c != largest && !(comp_median[std::size_t(c)] <= comp_median[std::size_t(largest)] + voxel_mm))
      comp_class[std::size_t(c)] = vol6[std::size_t(c)] < 0 ? kCavity : kIsland;
  m.components = nc;
  m.cls.assign(n, kSurface);
  for (VertexIndex v : noisy.vertices())
    m.cls[std::size_t(v)] = comp_class[std::size_t(comp[std::size_t(v)])];
  return m;
}

// --- rows
// ----------------------------------------------------------------------------------------------------

//! Appends the rows of one run: `key` holds the run's columns (model, level, strengths, seed, inside).
class RowSink {
 public:
  RowSink(RobustnessRow key, LabelConvention convention, std::vector<RobustnessRow>& rows)
      : key_(std::move(key)), convention_(convention), rows_(rows) {}
  void add(int label, const std::string& criterion, const std::string& metric, double value) {
    RobustnessRow r = key_;
    r.label = label;
    r.bone = label_stem(label, convention_);
    r.criterion = criterion;
    r.metric = metric;
    r.value = value;
    rows_.push_back(std::move(r));
  }

 private:
  RobustnessRow key_;
  LabelConvention convention_;
  std::vector<RobustnessRow>& rows_;
};

RobustnessRow run_key(std::string model, double level, double strength_vox, double strength_mm,
                      std::uint64_t seed, InsideMethod inside) {
  RobustnessRow r;
  r.model = std::move(model);
  r.level = level;
  r.strength_vox = strength_vox;
  r.strength_mm = strength_mm;
  r.seed = seed;
  r.inside = to_string(inside);
  return r;
}

const char* kRegionNames[3] = {"body", "arch", "processes"};

double criterion_mean(const BoneOutcome& b, std::size_t k) {
  return k < b.texture.size() ? b.texture[k].mean : kNaN;
}

void clean_rows(const CaseOutcome& clean, const RobustnessOptions& o, RowSink& sink) {
  for (const auto& [label, b] : clean.bones) {
    sink.add(label, "", "vertices", double(b.stats.vertices));
    sink.add(label, "", "components", double(b.stats.components));
    sink.add(label, "", "genus", double(b.stats.genus));
    sink.add(label, "", "warnings", double(b.warnings.size()));
    sink.add(label, "", "boundary_offset_vox", b.boundary_offset_vox);
    for (std::size_t k = 0; k < o.criteria.size(); ++k)
      sink.add(label, to_string(o.criteria[k]), "mean", criterion_mean(b, k));
    if (b.vertebra) {
      for (int t = 0; t < 3; ++t)
        sink.add(label, "", "t" + std::to_string(t + 1) + "_mm", b.density.t_mm[std::size_t(t)]);
      sink.add(label, "", "trabecular_mean", b.trabecular_mean);
      if (o.reference) sink.add(label, "", "reference_agreement", b.reference_agreement);
    }
  }
}

//! The falling-flank inflection of `d` nearest to x, and its index (−1 when none).
std::pair<double, int> nearest_inflection(const PaperThresholds& d, double x) {
  double best = kNaN;
  int idx = -1;
  for (std::size_t i = 0; i < d.falling_inflections_mm.size(); ++i) {
    const double v = d.falling_inflections_mm[i];
    if (idx < 0 || std::abs(v - x) < std::abs(best - x)) {
      best = v;
      idx = int(i);
    }
  }
  return {best, idx};
}

void compare_bone(const BoneOutcome& clean, BoneOutcome& noisy, const RobustnessOptions& o, double voxel_mm,
                  RowSink& sink, std::vector<std::string>& notes) {
  const int label = clean.label;
  Mesh& nm = *noisy.mesh;
  const Match m = match_to_clean(nm, *clean.mesh, o.criteria, voxel_mm, o.parallel);
  sink.add(label, "", "lost", 0.0);
  sink.add(label, "", "vertices", double(noisy.stats.vertices));
  sink.add(label, "", "components", double(m.components));
  sink.add(label, "", "genus", double(noisy.stats.genus));
  sink.add(label, "", "cavities", double(m.cavities));
  sink.add(label, "", "boundary_offset_vox", noisy.boundary_offset_vox);
  // Did the engine say something was wrong? (Warnings the clean run did not have.)
  sink.add(label, "", "warnings", double(noisy.warnings.size()));
  sink.add(label, "", "new_warnings",
           double(std::count_if(noisy.warnings.begin(), noisy.warnings.end(), [&](const std::string& w) {
             return std::find(clean.warnings.begin(), clean.warnings.end(), w) == clean.warnings.end();
           })));
  std::int64_t islands = 0, cavity_vertices = 0;
  std::vector<double> surf_dist;
  std::vector<VertexIndex> verts(nm.vertices().begin(), nm.vertices().end());
  for (VertexIndex v : verts) {
    const int c = m.cls[std::size_t(v)];
    islands += c == kIsland;
    cavity_vertices += c == kCavity;
    if (c == kSurface) surf_dist.push_back(m.dist[std::size_t(v)]);
  }
  sink.add(label, "", "island_vertices", double(islands));
  sink.add(label, "", "cavity_vertices", double(cavity_vertices));
  {
    const auto q = quantiles_in_place(surf_dist, {0.5, 0.95});
    sink.add(label, "", "match_dist_median_mm", q[0]);
    sink.add(label, "", "match_dist_p95_mm", q[1]);
  }
  // Per-vertex results on the noisy mesh.
  auto dist_map = nm.add_property_map<VertexIndex, float>(prop::match_dist_mm, 0.0f).first;
  for (VertexIndex v : verts) dist_map[v] = float(m.dist[std::size_t(v)]);
  for (std::size_t k = 0; k < o.criteria.size(); ++k) {
    const std::string cname = to_string(o.criteria[k]);
    const std::vector<double> hu = vertex_values(nm, hu_property(o.criteria[k]));
    auto delta =
        nm.add_property_map<VertexIndex, float>(std::string(prop::hu_delta_prefix) + cname, 0.0f).first;
    std::array<std::vector<double>, 3> abs_by_class;
    std::int64_t missing = 0;
    for (VertexIndex v : verts) {
      const std::size_t s = std::size_t(v);
      const double dhu = hu[s] - m.clean_hu[k][s];
      delta[v] = float(dhu);
      if (!std::isfinite(hu[s])) ++missing;
      if (std::isfinite(dhu)) abs_by_class[std::size_t(m.cls[s])].push_back(std::abs(dhu));
    }
    const auto q = quantiles_in_place(abs_by_class[kSurface], {0.5, 0.95});
    sink.add(label, cname, "dhu_median", q[0]);
    sink.add(label, cname, "dhu_p95", q[1]);
    if (!abs_by_class[kIsland].empty())
      sink.add(label, cname, "dhu_median_island", median(abs_by_class[kIsland]));
    if (!abs_by_class[kCavity].empty())
      sink.add(label, cname, "dhu_median_cavity", median(abs_by_class[kCavity]));
    sink.add(label, cname, "bias_mean", criterion_mean(noisy, k) - criterion_mean(clean, k));
    sink.add(label, cname, "missing_fraction", verts.empty() ? kNaN : double(missing) / double(verts.size()));
  }
  if (!clean.vertebra || !noisy.vertebra) return;
  // Spine: thresholds, their inflections, regions, trabecular density, centroid, status.
  for (int t = 0; t < 3; ++t) {
    const double tc = clean.density.t_mm[std::size_t(t)], tn = noisy.density.t_mm[std::size_t(t)];
    const std::string k = "t" + std::to_string(t + 1);
    sink.add(label, "", k + "_delta_mm", tn - tc);
    if (std::isfinite(tc)) {
      const auto [x, idx] = nearest_inflection(noisy.density, tc);
      sink.add(label, "", k + "_drift_mm", idx < 0 ? kNaN : std::abs(x - tc));
      sink.add(label, "", k + "_slip", idx < 0 || !std::isfinite(tn) ? kNaN : double(idx != t));
    }
  }
  if (clean.has_regions && noisy.has_regions) {
    const std::vector<int> region = vertex_ints(nm, prop::region, -1);
    const std::vector<double> area = vertex_areas(nm);
    double agree_area = 0.0, total = 0.0;
    for (VertexIndex v : verts) {
      const std::size_t s = std::size_t(v);
      if (m.cls[s] != kSurface || m.clean_region[s] < 0) continue;
      total += area[s];
      if (region[s] == m.clean_region[s]) agree_area += area[s];
    }
    sink.add(label, "", "region_agreement", total > 0 ? agree_area / total : kNaN);
    if (o.reference) {
      sink.add(label, "", "reference_agreement", noisy.reference_agreement);
      sink.add(label, "", "reference_agreement_delta", noisy.reference_agreement - clean.reference_agreement);
    }
    for (std::size_t k = 0; k < o.criteria.size(); ++k)
      for (int r = 0; r < 3; ++r) {
        const auto& cs = clean.region_stats[std::size_t(r)].criteria;
        const auto& ns = noisy.region_stats[std::size_t(r)].criteria;
        const double bias = k < cs.size() && k < ns.size() ? ns[k].mean - cs[k].mean : kNaN;
        sink.add(label, to_string(o.criteria[k]), std::string("bias_mean_") + kRegionNames[r], bias);
      }
  }
  sink.add(label, "", "trabecular_bias", noisy.trabecular_mean - clean.trabecular_mean);
  sink.add(label, "", "centroid_shift_mm", (noisy.centroid - clean.centroid).norm());
  sink.add(label, "", "status_changed", double(noisy.status != clean.status));
  if (noisy.status != clean.status)
    notes.push_back(label_stem(label, o.convention) + ": status " + to_string(clean.status) + " -> " +
                    to_string(noisy.status));
}

double voxel_length(const Grid& g) {
  return std::cbrt(g.voxel_volume());
}

//! Every level checked before any run starts, by mask_noise.h itself: perturb_mask on a one-voxel mask
//! validates the level and the options (and costs nothing).
void check_level(const MaskNoiseOptions& noise, MaskNoiseModel m, double level) {
  static const LabelVolume tiny = [] {
    LabelVolume t(Grid::axis_aligned({3, 3, 3}, Vec3(1, 1, 1)), 0);
    t.at(1, 1, 1) = 1;
    return t;
  }();
  MaskNoiseOptions o = noise;
  o.model = m;
  o.level = level;
  o.labels = {1};
  o.parallel = false;
  (void)perturb_mask(tiny, o);
}

//! The runs of one sweep, in level / seed / inside order: add(level, seed, inside, keep), where keep says
//! whether its meshes are kept (KeepMeshes). Only the first `nseeds` seeds are used.
template <class Add>
void for_each_run(const std::vector<double>& levels, std::size_t nseeds, const RobustnessOptions& o,
                  Add&& add) {
  double strongest = 0.0;
  for (double l : levels) strongest = std::max(strongest, std::abs(l));
  for (double level : levels)
    for (std::size_t si = 0; si < nseeds; ++si)
      for (InsideMethod in : o.inside_methods) {
        const bool keep = o.keep_meshes == KeepMeshes::All ||
                          (o.keep_meshes == KeepMeshes::Strongest && si == 0 &&
                           std::abs(level) == strongest && in == o.inside_methods.front());
        add(level, o.seeds[si], in, keep);
      }
}

//! The foreign-mesh runs (robustness.h): appended to `rows` and `runs`, in defect/level/seed/inside order.
void run_foreign_meshes(const ImageVolume& image, const LabelVolume& labels, const std::vector<int>& bones,
                        const std::map<InsideMethod, CaseOutcome>& clean, const RobustnessOptions& o,
                        double voxel_mm, std::vector<std::vector<RobustnessRow>>& rows,
                        std::vector<RobustnessRun>& runs) {
  if (o.mesh_defects.empty()) return;
  // The raw marching-cubes surfaces of the clean mask, once.
  std::map<int, std::shared_ptr<Mesh>> raw;
  if (std::any_of(o.mesh_defects.begin(), o.mesh_defects.end(),
                  [](const MeshDefectSweep& s) { return s.defect == MeshDefect::RawMarchingCubes; })) {
    ExtractSurfacesOptions eo = o.extract;
    eo.smoothing_sigma_vox = 0.0;
    eo.relax_iterations = 0;
    eo.preserve_volume = false;
    eo.decimate_ratio = 1.0;
    eo.remesh_edge_mm = 0.0;
    eo.labels = bones;
    eo.skip_absent_labels = true;
    eo.parallel = o.parallel;
    for (LabelSurface& s : extract_surfaces(labels, eo).surfaces) raw[s.label] = s.mesh;
  }
  struct Plan {
    MeshDefect defect;
    double level;
    std::uint64_t seed;
    InsideMethod inside;
    bool keep;
  };
  std::vector<Plan> plans;
  for (const MeshDefectSweep& s : o.mesh_defects) {
    // Only the flipped faces are drawn at random: the other defects run once, with the first seed.
    const std::size_t nseeds = s.defect == MeshDefect::FlippedFaces ? o.seeds.size() : 1;
    for_each_run(s.levels, nseeds, o, [&](double level, std::uint64_t seed, InsideMethod in, bool keep) {
      plans.push_back({s.defect, level, seed, in, keep});
    });
  }
  const std::size_t first = runs.size();
  runs.resize(first + plans.size());
  rows.resize(first + plans.size());
  internal::for_each_index(
      plans.size(), o.parallel,
      [&](std::size_t i) {
        const Plan& p = plans[i];
        RobustnessRun& run = runs[first + i];
        run.model = to_string(p.defect);
        run.level = p.level;
        run.seed = p.seed;
        run.inside = p.inside;
        RowSink sink(run_key(run.model, p.level, 0.0, 0.0, p.seed, p.inside), o.convention, rows[first + i]);
        MapTextureOptions mo = o.map;
        mo.criteria = o.criteria;
        mo.inside.method = p.inside;
        mo.parallel = o.parallel;
        for (const auto& [label, cb] : clean.at(p.inside).bones) {
          const std::string bone = label_stem(label, o.convention);
          std::shared_ptr<Mesh> source = cb.mesh;
          if (p.defect == MeshDefect::RawMarchingCubes) {
            const auto it = raw.find(label);
            if (it == raw.end()) continue;  // cannot happen: the clean mask has the label
            source = it->second;
          }
          const TriangleSoup soup = make_defective_soup(*source, p.defect, p.level, p.seed);
          ForeignMapping fm;
          try {
            fm = o.mesh_transport(soup, p.defect, image, mo);
          } catch (const Error& e) {
            sink.add(label, "", "refused", 1.0);
            run.notes.push_back(bone + ": refused: " + e.what());
            continue;
          }
          sink.add(label, "", "refused", 0.0);
          BoneOutcome nb;
          nb.label = label;
          nb.mesh = fm.mesh;
          // Genus from χ as for a closed surface: on an open one it counts the holes too (2g + b).
          nb.stats = surface_stats(*fm.mesh);
          nb.texture = fm.texture.stats;
          nb.boundary_offset_vox = fm.texture.boundary_offset_vox;
          nb.warnings = fm.warnings;
          compare_bone(cb, nb, o, voxel_mm, sink, run.notes);
          if (p.keep) {
            RobustnessBone rb;
            rb.label = label;
            rb.mesh = fm.mesh;
            run.bones.push_back(std::move(rb));
          }
        }
      },
      1);
}

}  // namespace

// --- sweeps
// ----------------------------------------------------------------------------------------------------

std::vector<double> default_noise_levels(MaskNoiseModel model) {
  switch (model) {
    case MaskNoiseModel::BoundaryFlips:
      return {0.05, 0.1, 0.2, 0.4};
    case MaskNoiseModel::SurfaceOffset:
      return {-1.0, -0.75, -0.5, -0.25, 0.25, 0.5, 0.75, 1.0};
    case MaskNoiseModel::Dilate6:
    case MaskNoiseModel::Dilate26:
    case MaskNoiseModel::Erode6:
    case MaskNoiseModel::Erode26:
      return {1.0, 2.0};
    case MaskNoiseModel::Islands:
      return {2.0, 8.0};
    case MaskNoiseModel::Cavities:
      return {1.0, 4.0};
    case MaskNoiseModel::SmoothDisplacement:
      return {0.5, 1.0, 2.0};
    case MaskNoiseModel::ContactSwaps:
      return {1.0, 2.0};
    case MaskNoiseModel::SliceDropout:
      return {0.05, 0.1};
  }
  return {};
}

std::vector<NoiseSweep> default_noise_sweeps() {
  std::vector<NoiseSweep> out;
  for (MaskNoiseModel m : all_mask_noise_models()) out.push_back({m, default_noise_levels(m)});
  return out;
}

namespace {

//! "a,b,c" after the colon of `spec` → levels. \throw InvalidOption naming `option`.
std::vector<double> parse_levels(const std::string& spec, const std::string& list, const char* option) {
  std::vector<double> levels;
  std::size_t start = 0;
  while (start <= list.size()) {
    const auto end = std::min(list.find(',', start), list.size());
    const std::string item = list.substr(start, end - start);
    std::size_t used = 0;
    double v = kNaN;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (item.empty() || used != item.size() || !std::isfinite(v))
      throw InvalidOption(
          std::string(option) + " '" + spec + "': level '" + item + "' is not a finite number", option);
    levels.push_back(v);
    start = end + 1;
  }
  return levels;
}

}  // namespace

NoiseSweep parse_noise_sweep(const std::string& spec) {
  const auto colon = spec.find(':');
  NoiseSweep s;
  s.model = parse_mask_noise_model(spec.substr(0, colon));
  s.levels = colon == std::string::npos ? default_noise_levels(s.model)
                                        : parse_levels(spec, spec.substr(colon + 1), "noise");
  return s;
}

std::vector<double> default_defect_levels(MeshDefect defect) {
  switch (defect) {
    case MeshDefect::CutOpen:
      return {0.05, 0.2};
    case MeshDefect::FlippedFaces:
      return {0.001, 0.01, 0.1};
    case MeshDefect::RawMarchingCubes:
    case MeshDefect::Inverted:
    case MeshDefect::Stl:
      break;
  }
  return {1.0};
}

std::vector<MeshDefectSweep> default_defect_sweeps() {
  std::vector<MeshDefectSweep> out;
  for (const auto& n : EnumNames<MeshDefect>::names) out.push_back({n.value, default_defect_levels(n.value)});
  return out;
}

MeshDefectSweep parse_defect_sweep(const std::string& spec) {
  const auto colon = spec.find(':');
  MeshDefectSweep s;
  s.defect = parse_enum<MeshDefect>(spec.substr(0, colon));
  s.levels = colon == std::string::npos ? default_defect_levels(s.defect)
                                        : parse_levels(spec, spec.substr(colon + 1), "mesh_defect");
  return s;
}

namespace {

void check_defect_level(MeshDefect d, double level) {
  const bool ok = d == MeshDefect::CutOpen        ? level > 0.0 && level < 1.0
                  : d == MeshDefect::FlippedFaces ? level > 0.0 && level <= 1.0
                                                  : std::isfinite(level);
  if (!ok)
    throw InvalidOption(std::string("mesh defect '") + to_string(d) + "': level " + std::to_string(level) +
                            (d == MeshDefect::CutOpen ? " is not in (0, 1)" : " is not in (0, 1]"),
                        "mesh_defects");
}

constexpr std::uint64_t kFlipStream = 0x666c6970;  // "flip"

}  // namespace

TriangleSoup make_defective_soup(const Mesh& surface, MeshDefect defect, double level, std::uint64_t seed) {
  check_defect_level(defect, level);
  const auto t = internal::mesh_triangles(surface, internal::FirstCorner::Source, "make_defective_soup");
  std::vector<char> keep(t.tri.size(), 1), flip(t.tri.size(), 0);
  if (defect == MeshDefect::CutOpen) {
    Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
    for (const auto& tri : t.tri)
      for (std::uint32_t i : tri) {
        lo = lo.cwiseMin(t.point[i]);
        hi = hi.cwiseMax(t.point[i]);
      }
    int axis = 0;
    for (int d = 1; d < 3; ++d)
      if (hi[d] - lo[d] > hi[axis] - lo[axis]) axis = d;
    const double cut = hi[axis] - level * (hi[axis] - lo[axis]);
    for (std::size_t f = 0; f < t.tri.size(); ++f) {
      const auto& tri = t.tri[f];
      const double c = (t.point[tri[0]][axis] + t.point[tri[1]][axis] + t.point[tri[2]][axis]) / 3.0;
      keep[f] = !(c > cut);
    }
  } else if (defect == MeshDefect::FlippedFaces) {
    for (std::size_t f = 0; f < t.tri.size(); ++f)
      flip[f] = internal::counter_uniform(seed, kFlipStream, 0, std::int64_t(f)) < level;
  } else if (defect == MeshDefect::Inverted) {
    std::fill(flip.begin(), flip.end(), 1);
  }
  // Points in vertex order, the unreferenced ones dropped.
  std::vector<std::int64_t> index(t.point.size(), -1);
  for (std::size_t f = 0; f < t.tri.size(); ++f)
    if (keep[f])
      for (std::uint32_t i : t.tri[f]) index[i] = 0;
  TriangleSoup soup;
  for (std::size_t i = 0; i < index.size(); ++i)
    if (index[i] == 0) {
      index[i] = std::int64_t(soup.points.size());
      soup.points.push_back(t.point[i]);
    }
  for (std::size_t f = 0; f < t.tri.size(); ++f) {
    if (!keep[f]) continue;
    const auto& tri = t.tri[f];
    if (flip[f])
      soup.triangles.push_back({index[tri[0]], index[tri[2]], index[tri[1]]});
    else
      soup.triangles.push_back({index[tri[0]], index[tri[1]], index[tri[2]]});
  }
  if (soup.triangles.empty()) throw InvalidInput("make_defective_soup: no face left");
  return soup;
}

// --- the benchmark
// ---------------------------------------------------------------------------------------------

void validate_robustness_options(const RobustnessOptions& o) {
  if (o.sweeps.empty() && o.mesh_defects.empty())
    throw InvalidOption("no noise model or mesh defect given", "sweeps");
  if (o.seeds.empty()) throw InvalidOption("no seed given", "seeds");
  if (o.inside_methods.empty()) throw InvalidOption("no inside test given", "inside_methods");
  if (o.criteria.empty()) throw InvalidOption("no criterion given", "criteria");
  for (MapCriterion c : o.criteria)
    if (c == MapCriterion::Normal)
      throw InvalidOption("the normal criterion is not benchmarked (its grey level is not one voxel's)",
                          "criteria");
  for (const NoiseSweep& s : o.sweeps) {
    if (s.levels.empty())
      throw InvalidOption(std::string("noise '") + to_string(s.model) + "': no level", "sweeps");
    for (double l : s.levels) check_level(o.noise, s.model, l);
  }
  for (const MeshDefectSweep& s : o.mesh_defects) {
    if (s.levels.empty())
      throw InvalidOption(std::string("mesh defect '") + to_string(s.defect) + "': no level", "mesh_defects");
    for (double l : s.levels) check_defect_level(s.defect, l);
  }
  if (!o.mesh_defects.empty() && !o.mesh_transport)
    throw InvalidOption("foreign meshes need a mesh transport (io::map_mesh_transport())", "mesh_transport");
  if (o.reference && o.reference_values[0].empty() && o.reference_values[1].empty() &&
      o.reference_values[2].empty())
    throw InvalidOption("a reference subregion mask without reference values", "reference_values");
}

RobustnessResult run_robustness(const ImageVolume& image, const LabelVolume& labels,
                                const RobustnessOptions& o) {
  if (!image.grid.same_as(labels.grid))
    throw InvalidInput("the image and the mask are on different grids: " +
                       image.grid.describe_difference(labels.grid));
  validate_robustness_options(o);
  if (o.reference && !o.reference->grid.same_as(labels.grid))
    throw InvalidInput("the reference subregion mask is not on the mask's grid: " +
                       o.reference->grid.describe_difference(labels.grid));

  std::vector<int> bones = o.labels.empty() ? labels_present(labels) : o.labels;
  {
    const std::vector<int> present = labels_present(labels);
    for (int l : bones)
      if (!std::binary_search(present.begin(), present.end(), l))
        throw InvalidInput("label " + std::to_string(l) + " is not in the mask");
  }
  const bool spine =
      o.convention != LabelConvention::None &&
      std::any_of(bones.begin(), bones.end(), [&](int l) { return is_vertebra(l, o.convention); });
  if (spine) {
    // The spine analysis ignores other labels: compare the vertebrae only.
    bones.erase(
        std::remove_if(bones.begin(), bones.end(), [&](int l) { return !is_vertebra(l, o.convention); }),
        bones.end());
  }

  // Every run, in its order; levels validated before any work (a level 0 run is the clean mask).
  struct Plan {
    MaskNoiseModel model;
    double level;
    std::uint64_t seed;
    InsideMethod inside;
    bool keep;
  };
  std::vector<Plan> plans;
  for (const NoiseSweep& s : o.sweeps)
    for_each_run(s.levels, o.seeds.size(), o,
                 [&](double level, std::uint64_t seed, InsideMethod in, bool keep) {
                   plans.push_back({s.model, level, seed, in, keep});
                 });

  RobustnessResult result;
  result.spine = spine;
  const double voxel_mm = voxel_length(labels.grid);

  // Clean runs (one per inside test).
  std::map<InsideMethod, CaseOutcome> clean;
  for (InsideMethod in : o.inside_methods) {
    if (clean.count(in)) continue;
    clean[in] = run_pipeline(image, labels, labels, o, in, spine, bones);
    if (!clean[in].failure.empty()) throw InvalidInput("the clean mask: " + clean[in].failure);
    RowSink sink(run_key("clean", 0.0, 0.0, 0.0, 0, in), o.convention, result.rows);
    clean_rows(clean[in], o, sink);
  }
  {
    const CaseOutcome& c0 = clean[o.inside_methods.front()];
    result.clean.model = "clean";
    result.clean.inside = o.inside_methods.front();
    for (const auto& [label, b] : c0.bones) {
      RobustnessBone rb;
      rb.label = label;
      rb.mesh = b.mesh;
      rb.has_density = b.vertebra;
      if (b.vertebra && o.keep_densities) rb.density = b.density;
      result.clean.bones.push_back(std::move(rb));
      if (b.stats.components > 1)
        result.warnings.push_back(label_stem(label, o.convention) + ": the clean surface has " +
                                  std::to_string(b.stats.components) + " components");
    }
    for (int l : bones)
      if (!c0.bones.count(l))
        result.warnings.push_back(label_stem(l, o.convention) +
                                  ": no surface from the clean mask (not compared)");
  }

  // Noisy runs, in parallel; each writes only its own slots.
  std::vector<std::vector<RobustnessRow>> rows(plans.size());
  result.runs.resize(plans.size());
  std::atomic<std::size_t> runs_done{0};
  internal::for_each_index(
      plans.size(), o.parallel,
      [&](std::size_t i) {
        const Plan& p = plans[i];
        MaskNoiseOptions no = o.noise;
        no.model = p.model;
        no.level = p.level;
        no.seed = p.seed;
        no.labels = bones;
        no.parallel = o.parallel;
        MaskNoiseResult noisy = perturb_mask(labels, no);
        RobustnessRun& run = result.runs[i];
        run.model = to_string(p.model);
        run.level = p.level;
        run.seed = p.seed;
        run.inside = p.inside;
        run.strength_vox = noisy.strength_vox;
        run.strength_mm = noisy.strength_mm;
        run.voxels_changed = noisy.voxels_changed;
        run.notes = noisy.notes;
        RowSink sink(run_key(run.model, p.level, noisy.strength_vox, noisy.strength_mm, p.seed, p.inside),
                     o.convention, rows[i]);
        const CaseOutcome& c = clean.at(p.inside);
        CaseOutcome n = run_pipeline(image, noisy.mask, labels, o, p.inside, spine, bones);
        if (!n.failure.empty()) run.notes.push_back("the pipeline failed on this mask: " + n.failure);
        for (const auto& [label, cb] : c.bones) {
          const MaskAgreement a = mask_agreement(labels, noisy.mask, label);
          sink.add(label, "", "dice", a.dice);
          sink.add(label, "", "hausdorff_mm", a.hausdorff_mm);
          sink.add(label, "", "mean_surface_distance_mm", a.mean_surface_distance_mm);
          sink.add(label, "", "voxels", double(a.voxels_b));
          auto it = n.bones.find(label);
          if (it == n.bones.end()) {
            sink.add(label, "", "lost", 1.0);
            run.notes.push_back(label_stem(label, o.convention) + ": no surface from the noisy mask");
            continue;
          }
          compare_bone(cb, it->second, o, voxel_mm, sink, run.notes);
          if (p.keep) {
            RobustnessBone rb;
            rb.label = label;
            rb.mesh = it->second.mesh;
            rb.has_density = it->second.vertebra && o.keep_densities;
            if (rb.has_density) rb.density = it->second.density;
            run.bones.push_back(std::move(rb));
          }
        }
        if (o.progress)
          o.progress("run " + std::to_string(++runs_done) + "/" + std::to_string(plans.size()) +
                     " done: " + run.model + " " + internal::format_number(run.level, "%g") + " seed " +
                     std::to_string(run.seed) + " " + to_string(run.inside));
      },
      1);
  run_foreign_meshes(image, labels, bones, clean, o, voxel_mm, rows, result.runs);
  for (auto& r : rows)
    for (auto& row : r) result.rows.push_back(std::move(row));
  return result;
}

}  // namespace osteomap

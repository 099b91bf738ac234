// Surfaces, texture mapping, inside tests, densities and the spine analysis.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "bindings.h"
#include "convert.h"
#include "options.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/functional_regions.h"
#include "osteomap/algorithms/inside.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/algorithms/map_surfaces.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/algorithms/paper_regions.h"
#include "osteomap/algorithms/spine.h"
#include "osteomap/algorithms/spine_dataset.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/provenance.h"

namespace osteomap::python {
namespace {

// --- option tables ----------------------------------------------------------------------------------------
struct ReduceValue {
  using R = NormalProfileOptions::Reduce;
  static R from(const py::handle& h, const std::string& name) {
    const std::string s = Value<std::string>::from(h, name);
    if (s == "mean") return R::Mean;
    if (s == "max") return R::Max;
    if (s == "at") return R::At;
    throw InvalidOption("unknown normal profile reduction '" + s + "' (one of mean, max or at)", name);
  }
  static const char* name(R r) { return r == R::Max ? "max" : r == R::At ? "at" : "mean"; }
  static py::object to(R r) { return py::str(name(r)); }
  static std::string text(R r) { return std::string("\"") + name(r) + "\""; }
};
using InsideValue = ParsedValue<InsideMethod, parse_inside_method>;

template <class O, class Sub>
void add_extract_fields(OptionTable<O>& t, Sub sub) {
  t.add(
       "smoothing_sigma_vox", [sub](O& o) -> double& { return sub(o).smoothing_sigma_vox; },
       "Gaussian pre-smoothing σ in voxels (0: plain binary marching cubes)")
      .add(
          "clamp_margin", [sub](O& o) -> double& { return sub(o).clamp_margin; },
          "m in (0, ½): the field is clamped to ≥ ½+m on the label's voxels, ≤ ½−m elsewhere")
      .add(
          "preserve_volume", [sub](O& o) -> bool& { return sub(o).preserve_volume; },
          "iso-level chosen so that the enclosed volume equals the voxel volume")
      .add(
          "relax_iterations", [sub](O& o) -> int& { return sub(o).relax_iterations; },
          "constrained smoothing passes along the grid edges")
      .add(
          "largest_component_only", [sub](O& o) -> bool& { return sub(o).largest_component_only; },
          "keep only the largest component of each label")
      .add(
          "fill_cavities", [sub](O& o) -> bool& { return sub(o).fill_cavities; },
          "drop closed cavities (inner shells)")
      .add(
          "skip_absent_labels", [sub](O& o) -> bool& { return sub(o).skip_absent_labels; },
          "a requested label absent from the mask is skipped with a warning instead of refused")
      .add(
          "decimate_ratio", [sub](O& o) -> double& { return sub(o).decimate_ratio; },
          "(0, 1]: fraction of edges kept by CGAL edge collapse (1: off)")
      .add(
          "remesh_edge_mm", [sub](O& o) -> double& { return sub(o).remesh_edge_mm; },
          "> 0: isotropic remeshing to this edge length, mm (0: off)");
}

template <class O, class Sub>
void add_map_fields(OptionTable<O>& t, Sub sub) {
  t.template add<CriteriaValue>(
       "criteria", [sub](O & o) -> auto& { return sub(o).criteria; },
       "mapping criteria: euclidean, internal, external, normal, internal_deep, "
       "external_deep (a list or a comma-separated string)")
      .template add<InsideValue>(
          "inside", [sub](O & o) -> auto& { return sub(o).inside.method; },
          "inside test: auto, exact (closed meshes) or winding")
      .add(
          "winding_threshold", [sub](O& o) -> double& { return sub(o).inside.winding_threshold; },
          "winding: inside when w ≥ this")
      .add(
          "winding_accuracy", [sub](O& o) -> double& { return sub(o).inside.winding_accuracy; },
          "winding: β of the dipole expansion (≥ 1)")
      .add(
          "check_self_intersections", [sub](O& o) -> bool& { return sub(o).inside.check_self_intersections; },
          "auto: also test self-intersections before choosing the exact test")
      .add(
          "search_radius_mm", [sub](O& o) -> double& { return sub(o).search_radius_mm; },
          "nearest inside/outside voxel looked for within this distance, mm")
      .add(
          "trilinear_euclidean", [sub](O& o) -> bool& { return sub(o).trilinear_euclidean; },
          "euclidean = trilinear interpolation at the vertex")
      .add(
          "deep_offset_mm", [sub](O& o) -> double& { return sub(o).deep_offset_mm; },
          "δ of internal_deep/external_deep, mm (0: one voxel)")
      .add(
          "euclidean_ties", [sub](O & o) -> auto& { return sub(o).euclidean_ties; },
          "euclidean ties broken by lowest_index or inside")
      .add(
          "tie_rate_warning", [sub](O& o) -> double& { return sub(o).tie_rate_warning; },
          "a euclidean tie rate above this is a warning")
      .add(
          "normal_depth_min_mm", [sub](O& o) -> double& { return sub(o).normal.depth_min_mm; },
          "normal criterion: first sample depth along the outward normal, mm (negative: inward)")
      .add(
          "normal_depth_max_mm", [sub](O& o) -> double& { return sub(o).normal.depth_max_mm; },
          "normal criterion: last sample depth, mm")
      .add(
          "normal_step_mm", [sub](O& o) -> double& { return sub(o).normal.step_mm; },
          "normal criterion: sample spacing, mm")
      .template add<ReduceValue>(
          "normal_reduce", [sub](O & o) -> auto& { return sub(o).normal.reduce; },
          "normal criterion: mean, max, or at (the value at normal_depth_min_mm)")
      .add(
          "boundary_check", [sub](O& o) -> bool& { return sub(o).boundary_check; },
          "warn when the image's edge lies a voxel or more off the surface (a grown or shrunk mask)");
}

const OptionTable<ExtractSurfacesOptions>& extract_table() {
  static const OptionTable<ExtractSurfacesOptions> t = [] {
    OptionTable<ExtractSurfacesOptions> t;
    add_extract_fields(t, [](ExtractSurfacesOptions& o) -> ExtractSurfacesOptions& { return o; });
    return t;
  }();
  return t;
}
const OptionTable<MapTextureOptions>& map_table() {
  static const OptionTable<MapTextureOptions> t = [] {
    OptionTable<MapTextureOptions> t;
    add_map_fields(t, [](MapTextureOptions& o) -> MapTextureOptions& { return o; });
    return t;
  }();
  return t;
}
const OptionTable<MapSurfacesOptions>& map_surfaces_table() {
  static const OptionTable<MapSurfacesOptions> t = [] {
    OptionTable<MapSurfacesOptions> t;
    add_extract_fields(t, [](MapSurfacesOptions& o) -> ExtractSurfacesOptions& { return o.extract; });
    add_map_fields(t, [](MapSurfacesOptions& o) -> MapTextureOptions& { return o.map; });
    return t;
  }();
  return t;
}
const OptionTable<SpineOptions>& spine_table() {
  static const OptionTable<SpineOptions> t = [] {
    OptionTable<SpineOptions> t;
    t.add(
         "region_method", [](SpineOptions & o) -> auto& { return o.region_method; },
         "canal (the canal, body thickness and ring) or paper (radial shells at T1, T2)")
        .add(
            "stability", [](SpineOptions& o) -> bool& { return o.stability; },
            "rerun the region method under small perturbations and report unstable vertebrae")
        .add(
            "bandwidth_check", [](SpineOptions& o) -> double& { return o.bandwidth_check; },
            "flag T_k when the bandwidth × (1 ± this) takes it from another inflection (0: off)")
        .add(
            "density_weights", [](SpineOptions & o) -> auto& { return o.paper.weights; },
            "weights of the density of distances: area or vertex")
        .add(
            "bandwidth_scale", [](SpineOptions& o) -> double& { return o.paper.bandwidth_scale; },
            "KDE bandwidth × this");
    add_extract_fields(t, [](SpineOptions& o) -> ExtractSurfacesOptions& { return o.extract; });
    add_map_fields(t, [](SpineOptions& o) -> MapTextureOptions& { return o.map; });
    return t;
  }();
  return t;
}

// --- results ----------------------------------------------------------------------------------------------

py::dict stats_dict(const SurfaceStats& s) {
  py::dict d;
  d["vertices"] = s.vertices;
  d["faces"] = s.faces;
  d["area_mm2"] = s.area_mm2;
  d["volume_mm3"] = s.volume_mm3;
  d["voxel_volume_mm3"] = s.voxel_volume_mm3;
  d["voxels"] = s.voxels;
  d["components"] = s.components;
  d["genus"] = s.genus;
  return d;
}

py::dict texture_provenance(const MapTextureResult& r, py::dict options) {
  py::dict d;
  d["osteomap"] = io::build_info().version;
  d["options"] = options;
  d["inside_method"] = to_string(r.inside_method);
  d["inside_reason"] = r.inside_reason;
  d["vertices"] = r.vertices;
  d["vertices_outside_volume"] = r.vertices_outside_volume;
  d["euclidean_ties"] = r.euclidean_ties;
  d["euclidean_tie_rate"] = r.euclidean_tie_rate;
  d["deep_offset_mm"] = r.deep_offset_mm;
  d["boundary_offset_vox"] = r.boundary_offset_vox;
  py::dict stats;
  for (const CriterionStats& s : r.stats) {
    py::dict c;
    c["valid"] = s.valid;
    c["missing"] = s.missing;
    c["mean"] = s.mean;
    c["median"] = s.median;
    c["std"] = s.std;
    c["p5"] = s.p5;
    c["p95"] = s.p95;
    stats[to_string(s.criterion)] = c;
  }
  d["stats"] = stats;
  d["warnings"] = strings(r.warnings);
  return d;
}

py::dict curve_dict(const DensityCurve& c) {
  py::dict d;
  d["d_mm"] = to_numpy(c.d_mm);
  d["f"] = to_numpy(c.f);
  d["df"] = to_numpy(c.df);
  d["d2f"] = to_numpy(c.d2f);
  return d;
}

template <class A>
py::array_t<double> array3(const A& a) {
  return to_numpy(std::vector<double>(a.begin(), a.end()));
}

py::dict paper_dict(const PaperThresholds& p) {
  py::dict d;
  d["status"] = to_string(p.status);
  d["t_mm"] = array3(p.t_mm);
  d["body_mode_mm"] = p.body_mode_mm;
  d["bandwidth_mm"] = p.bandwidth_mm;
  d["effective_sample_size"] = p.effective_sample_size;
  d["inflections_mm"] = to_numpy(p.inflections_mm);
  d["falling_inflections_mm"] = to_numpy(p.falling_inflections_mm);
  d["curve"] = curve_dict(p.curve);
  return d;
}

py::dict vertebra_dict(const VertebraAnalysis& v) {
  py::dict d;
  d["label"] = v.label;
  d["name"] = v.name;
  d["status"] = to_string(v.status);
  d["reason"] = v.reason;
  d["centroid_mm"] = vec3_to_numpy(v.centroid_mm);
  d["centroid_source"] = to_string(v.centroid_source);
  d["centroid_in_label"] = v.centroid_in_label;
  d["mesh"] = v.mesh ? py::object(mesh_dict(*v.mesh)) : py::object(py::none());
  d["surface"] = stats_dict(v.surface);
  d["texture"] = texture_provenance(v.texture, py::dict());
  d["has_regions"] = v.has_regions;
  d["thresholds"] = paper_dict(v.density.density);
  d["canal_status"] = to_string(v.canal.status);
  static const char* region_names[] = {"body", "arch", "processes"};
  py::dict regions;
  for (int r = 0; r < 3; ++r) {
    const RegionStats& s = v.region_stats[std::size_t(r)];
    py::dict rd;
    rd["area_mm2"] = s.area_mm2;
    rd["vertices"] = s.vertices;
    py::dict crit;
    for (const RegionCriterionStats& c : s.criteria) {
      py::dict cd;
      cd["valid"] = c.valid;
      cd["mean"] = c.mean;
      cd["median"] = c.median;
      cd["std"] = c.std;
      crit[to_string(c.criterion)] = cd;
    }
    rd["criteria"] = crit;
    regions[region_names[r]] = rd;
  }
  d["regions"] = regions;
  py::dict tb;
  tb["status"] = to_string(v.trabecular.status);
  tb["voxels"] = v.trabecular.voxels;
  tb["volume_mm3"] = v.trabecular.volume_mm3;
  tb["mean"] = v.trabecular.mean;
  tb["median"] = v.trabecular.median;
  tb["std"] = v.trabecular.std;
  tb["p5"] = v.trabecular.p5;
  tb["p95"] = v.trabecular.p95;
  tb["roi_centre_mm"] = vec3_to_numpy(v.trabecular.roi_centre_mm);
  tb["body_volume_mm3"] = v.trabecular.body_volume_mm3;
  d["trabecular"] = tb;
  if (v.stability_checked) {
    py::dict st;
    st["stable"] = v.stability.stable;
    st["min_agreement"] = v.stability.min_agreement;
    st["max_threshold_change_mm"] = v.stability.max_threshold_change_mm;
    st["threshold_limit_mm"] = v.stability.threshold_limit_mm;
    st["status_changes"] = v.stability.status_changes;
    st["worst"] = v.stability.worst;
    d["stability"] = st;
  } else {
    d["stability"] = py::none();
  }
  if (v.reference_checked) {
    py::dict rf;
    rf["agreement"] = v.reference.agreement;
    rf["compared_area_mm2"] = v.reference.compared_area_mm2;
    rf["unmatched_area_mm2"] = v.reference.unmatched_area_mm2;
    py::list conf;
    for (const auto& row : v.reference.confusion_mm2) conf.append(array3(row));
    rf["confusion_mm2"] = conf;
    d["reference"] = rf;
  } else {
    d["reference"] = py::none();
  }
  d["border_axes"] = strings(v.border_axes);
  d["warnings"] = strings(v.warnings);
  return d;
}

void warn_all(const std::vector<std::string>& lines) {
  if (lines.empty()) return;
  py::object warn = py::module_::import("warnings").attr("warn");
  py::object category = py::module_::import("osteomap").attr("OsteomapWarning");
  for (const auto& l : lines) warn(l, category, 2);
}

LabelConvention convention_from(const std::string& s) {
  try {
    return parse_label_convention(s);
  } catch (const Error& e) {
    e.reraise_as("convention");
  }
}

void bind_warning_class(py::module_& m) {
  // Warnings: what makes a result doubtful also goes to Python's warnings (and stays in the result).
  m.attr("OsteomapWarning") = py::reinterpret_steal<py::object>(PyErr_NewExceptionWithDoc(
      "osteomap.OsteomapWarning",
      "What makes a result doubtful (islands, an inverted mesh, a mask off the image's "
      "edge, …); the same lines are in the result's warnings.",
      PyExc_UserWarning, nullptr));
}

void bind_extract(py::module_& m) {
  static const std::string extract_doc =
      R"(Surfaces of a label mask: one closed, 2-manifold, outward-oriented triangle mesh per label, in world mm.

labels: integer array (nx, ny, nz) indexed [i, j, k]; affine: 4×4 index→world (mm); only: a label or labels
(None: every non-zero label). The mask is checked as the command line checks --labels (an image given as a
mask is refused; check_mask=False skips it).

Returns {label: {"vertices": (n, 3) float64 mm, "faces": (m, 3) int64, "iso_level", "stats": {vertices,
faces, area_mm2, volume_mm3, voxel_volume_mm3, voxels, components, genus}, "cavities", "warnings"}}, labels
increasing. Warnings (islands, cavities, absent labels) also go to warnings.warn (OsteomapWarning).)" +
      extract_table().doc();
  m.def(
      "extract_surfaces",
      [](const py::object& labels, const py::object& affine, const py::object& only, bool check_mask,
         std::optional<int> threads, const py::kwargs& kw) {
        ExtractSurfacesOptions o;
        extract_table().apply(o, kw);
        o.labels = label_list(only, "only");
        const LabelVolume v = labels_from(labels, affine_from(affine));
        ExtractSurfacesResult r;
        {
          Work w(threads);
          if (check_mask) require_mask(v, "labels");
          r = extract_surfaces(v, o);
        }
        py::dict out;
        std::vector<std::string> warnings = r.warnings;
        for (const LabelSurface& s : r.surfaces) {
          py::dict d;
          const py::tuple vf = mesh_to_numpy(*s.mesh);
          d["vertices"] = vf[0];
          d["faces"] = vf[1];
          d["iso_level"] = s.iso_level;
          d["stats"] = stats_dict(s.stats);
          d["cavities"] = s.cavities;
          d["warnings"] = strings(s.warnings);
          warnings.insert(warnings.end(), s.warnings.begin(), s.warnings.end());
          out[py::int_(s.label)] = d;
        }
        warn_all(warnings);
        return out;
      },
      py::arg("labels"), py::arg("affine"), py::arg("only") = py::none(), py::arg("check_mask") = true,
      py::arg("threads") = py::none(), extract_doc.c_str());
}

void bind_mapping(py::module_& m) {
  static const std::string map_doc =
      R"(Maps an image's grey levels onto a mesh's vertices (the command line's `map` on one mesh).

vertices (n, 3) world mm, faces (m, 3); image (nx, ny, nz) indexed [i, j, k] with its 4×4 index→world
affine (mm). For every requested criterion c: "hu_<c>" (float32, grey level; NaN when none), "dist_<c>_mm"
(float32, vertex → voxel centre used, mm), "voxel_<c>" (int32, linear voxel index i + nx·(j + ny·k), −1 when
none); "map_status" (int32 bits: 1 outside the image, 2/4/8 no euclidean/internal/external voxel, 16 normal
profile outside, 32/64 no deep voxel); "normal_out" ((n, 3), with the normal criterion). "provenance": the
osteomap version, the options used, the inside test and why, per-criterion statistics and the warnings (also
sent to warnings.warn).)" +
      map_table().doc();
  m.def(
      "map_texture",
      [](const py::object& vertices, const py::object& faces, const py::object& image,
         const py::object& affine, std::optional<int> threads, const py::kwargs& kw) {
        MapTextureOptions o;
        map_table().apply(o, kw);
        const std::shared_ptr<Mesh> mesh = mesh_from(vertices, faces);
        const ImageVolume img = image_from(image, affine_from(affine));
        MapTextureResult r;
        {
          Work w(threads);
          r = map_texture(*mesh, img, o);
        }
        py::dict out = vertex_properties(*mesh);
        out["provenance"] = texture_provenance(r, map_table().values(o));
        warn_all(r.warnings);
        return out;
      },
      py::arg("vertices"), py::arg("faces"), py::arg("image"), py::arg("affine"),
      py::arg("threads") = py::none(), map_doc.c_str());

  static const std::string map_surfaces_doc =
      R"(What `osteomap map --labels` computes: the surface of every label of a mask and the image mapped onto
each (the same bytes as the command line's meshes for the same options).

image and labels on one grid (arrays (nx, ny, nz) indexed [i, j, k]) with its 4×4 index→world affine (mm);
only: labels to map (None: all); convention: names bones in messages (verse, totalseg, total_mr, wrist, none).
Returns {label: {"vertices", "faces", the per-vertex arrays of map_texture, "iso_level", "stats", "warnings",
"provenance"}}.)" +
      map_surfaces_table().doc();
  m.def(
      "map_surfaces",
      [](const py::object& image, const py::object& labels, const py::object& affine, const py::object& only,
         const std::string& convention, std::optional<int> threads, const py::kwargs& kw) {
        MapSurfacesOptions o;
        map_surfaces_table().apply(o, kw);
        o.extract.labels = label_list(only, "only");
        o.convention = convention_from(convention);
        o.labels_input = "labels";
        const Mat4 a = affine_from(affine);
        const ImageVolume img = image_from(image, a);
        const LabelVolume lab = labels_from(labels, a, "labels");
        MapSurfacesResult r;
        {
          Work w(threads);
          require_mask(lab, "labels");
          r = map_label_surfaces(img, lab, o);
        }
        py::dict out;
        std::vector<std::string> warnings = r.warnings;
        const py::dict options = map_surfaces_table().values(o);
        for (const MappedSurface& s : r.surfaces) {
          py::dict d = mesh_dict(*s.mesh);
          d["iso_level"] = s.iso_level;
          d["stats"] = stats_dict(s.stats);
          d["warnings"] = strings(s.warnings);
          d["provenance"] = texture_provenance(s.texture, options);
          const std::string stem = label_stem(s.label, o.convention);
          for (const auto& l : s.warnings) warnings.push_back(l);
          for (const auto& l : s.texture.warnings) warnings.push_back(stem + ": " + l);
          out[py::int_(s.label)] = d;
        }
        warn_all(warnings);
        return out;
      },
      py::arg("image"), py::arg("labels"), py::arg("affine"), py::arg("only") = py::none(),
      py::arg("convention") = "none", py::arg("threads") = py::none(), map_surfaces_doc.c_str());
}

void bind_inside(py::module_& m) {
  m.def(
      "classify_points",
      [](const py::object& vertices, const py::object& faces, const py::object& points,
         const std::string& method, double winding_threshold, double winding_accuracy,
         std::optional<int> threads) {
        const std::shared_ptr<Mesh> mesh = mesh_from(vertices, faces);
        const std::vector<Vec3> p = points_from(points, "points");
        if (method != "exact" && method != "winding")
          throw InvalidOption("unknown method '" + method + "' (one of exact or winding)", "method");
        py::array_t<std::uint8_t> side(py::ssize_t(p.size()));
        py::array_t<double> w;
        if (method == "winding") w = py::array_t<double>(py::ssize_t(p.size()));
        std::uint8_t* s = side.mutable_data();
        double* wn = method == "winding" ? w.mutable_data() : nullptr;
        {
          Work work(threads);
          if (method == "exact") {
            const PointSide test(*mesh);
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, p.size(), 256), [&](const auto& r) {
              for (std::size_t i = r.begin(); i < r.end(); ++i) s[i] = std::uint8_t(test(p[i]));
            });
          } else {
            const PointWinding winding(*mesh, winding_accuracy);
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, p.size(), 256), [&](const auto& r) {
              for (std::size_t i = r.begin(); i < r.end(); ++i) {
                wn[i] = winding(p[i]);
                s[i] = wn[i] >= winding_threshold ? 1 : 0;
              }
            });
          }
        }
        if (method == "exact") return py::make_tuple(side, py::none());
        return py::make_tuple(side, w);
      },
      py::arg("vertices"), py::arg("faces"), py::arg("points"), py::arg("method") = "exact",
      py::arg("winding_threshold") = 0.5, py::arg("winding_accuracy") = 2.0, py::arg("threads") = py::none(),
      R"(Inside/outside of arbitrary world points (mm) against a triangle mesh (vertices (n, 3) mm, faces (m, 3)).

method "exact": CGAL's Side_of_triangle_mesh (AABB tree, exact predicates) on a closed mesh (TopologyError
otherwise). "winding": the generalised winding number w (any mesh: open, self-intersecting), inside when
w ≥ winding_threshold. Returns (side, winding): side uint8 per point (0 outside, 1 inside, 2 on the surface,
exact only), winding float64 per point (None for exact).)");
}

//! bandwidth=: "silverman", "scott" or a number of mm (parse_bandwidth's rules for a string).
KernelDensityOptions kde_options(const py::object& bandwidth) {
  KernelDensityOptions o;
  if (py::isinstance<py::str>(bandwidth)) {
    o.bandwidth = parse_bandwidth(bandwidth.cast<std::string>(), &o.fixed_bandwidth_mm);
  } else {
    o.bandwidth = BandwidthRule::Fixed;
    o.fixed_bandwidth_mm = Value<double>::from(bandwidth, "bandwidth");
  }
  return o;
}

void bind_densities(py::module_& m) {
  m.def(
      "kernel_density",
      [](const py::object& values, const py::object& weights, const py::object& bandwidth,
         const py::object& x, double inflection_step_mm) {
        const KernelDensityOptions o = kde_options(bandwidth);
        std::vector<double> v = values_from(values, "values", true);
        std::vector<double> wt =
            weights.is_none() ? std::vector<double>{} : values_from(weights, "weights", true);
        const std::vector<double> xs = x.is_none() ? std::vector<double>{} : values_from(x, "x", true);
        py::dict out;
        std::vector<double> f(xs.size()), df(xs.size()), d2f(xs.size()), infl;
        double h, n_eff, mean, sd;
        {
          Work w(std::nullopt);
          const KernelDensity kde(std::move(v), std::move(wt), o);
          for (std::size_t i = 0; i < xs.size(); ++i) {
            const auto e = kde.eval(xs[i]);
            f[i] = e[0];
            df[i] = e[1];
            d2f[i] = e[2];
          }
          infl = kde.inflection_points(inflection_step_mm);
          h = kde.bandwidth();
          n_eff = kde.effective_sample_size();
          mean = kde.weighted_mean();
          sd = kde.weighted_std();
        }
        out["bandwidth_mm"] = h;
        out["effective_sample_size"] = n_eff;
        out["weighted_mean"] = mean;
        out["weighted_std"] = sd;
        out["inflection_points"] = to_numpy(infl);
        if (!x.is_none()) {
          out["f"] = to_numpy(f);
          out["df"] = to_numpy(df);
          out["d2f"] = to_numpy(d2f);
        }
        return out;
      },
      py::arg("values"), py::arg("weights") = py::none(), py::arg("bandwidth") = "silverman",
      py::arg("x") = py::none(), py::arg("inflection_step_mm") = 0.05,
      R"(Weighted 1-D Gaussian kernel density estimate (mm) with analytic derivatives.

values: 1-D samples (mm); weights: non-negative, or None (all 1); bandwidth: "silverman", "scott" or a
number of mm. Returns {"bandwidth_mm", "effective_sample_size", "weighted_mean", "weighted_std",
"inflection_points" (every zero of f'', mm), and at the points x when given: "f" (1/mm), "df", "d2f"}.)");

  m.def(
      "functional_regions",
      [](const py::object& vertices, const py::object& faces, const py::object& centroid,
         const std::string& weights, const py::object& bandwidth, double bandwidth_scale,
         double grid_step_mm) {
        PaperRuleOptions o;
        o.weights = parse_density_weights(weights);
        o.kde = kde_options(bandwidth);
        o.bandwidth_scale = bandwidth_scale;
        o.grid_step_mm = grid_step_mm;
        const std::shared_ptr<Mesh> mesh = mesh_from(vertices, faces);
        const Vec3 c = vec3_from(centroid, "centroid_mm");
        PaperRegionsResult r;
        {
          Work w(std::nullopt);
          r = paper_regions(*mesh, c, o);
        }
        py::dict out = paper_dict(r.density);
        for (const auto& item : vertex_properties(*mesh)) out[item.first] = item.second;
        out["region_area_mm2"] = array3(r.region_area_mm2);
        out["region_vertices"] =
            py::make_tuple(r.region_vertices[0], r.region_vertices[1], r.region_vertices[2]);
        return out;
      },
      py::arg("vertices"), py::arg("faces"), py::arg("centroid_mm"), py::arg("weights") = "area",
      py::arg("bandwidth") = "silverman", py::arg("bandwidth_scale") = 1.0, py::arg("grid_step_mm") = 0.05,
      R"(The paper's regions of a vertebra's surface (the T1–T3 that `osteomap spine` reports): the
area-weighted density of vertex distances to the body centroid (world mm), T1, T2, T3 its first inflections
on falling flanks beyond the body's mode; body d < T1, arch T1 ≤ d < T2, processes d ≥ T2.

Returns {"status" (ok, no_t3, only_t1), "t_mm" (3, NaN where not found), "body_mode_mm", "bandwidth_mm",
"effective_sample_size", "inflections_mm", "falling_inflections_mm", "curve" {d_mm, f, df, d2f},
"dist_centroid_mm" (float32 per vertex), "region" (int32 per vertex: 0 body, 1 arch, 2 processes, −1 without
regions), "region_area_mm2", "region_vertices"}.)");
}

py::dict outlier_dict(const VertebraOutlier& o) {
  py::dict d;
  d["status"] = to_string(o.status);
  d["score"] = o.score;
  d["outlier"] = o.outlier;
  d["reason"] = o.reason;
  d["z_trabecular"] = o.z_trabecular;
  return d;
}

//! One case's inputs, converted while the GIL is held; the data-set loader moves them out (once).
struct SpineInput {
  std::string subject;
  ImageVolume image;
  LabelVolume labels;
  std::map<int, Vec3> centroids;
  std::shared_ptr<const LabelVolume> reference;  //!< subregion mask on the labels' grid, or null
};

std::map<int, Vec3> centroids_from(const py::object& centroids) {
  std::map<int, Vec3> out;
  if (centroids.is_none()) return out;
  if (!py::isinstance<py::dict>(centroids))
    throw InvalidInput("expected {label: (x, y, z) world mm}", "centroids");
  for (const auto& item : centroids.cast<py::dict>())
    out[Value<int>::from(item.first, "centroids")] = vec3_from(item.second, "centroids");
  return out;
}

//! Runs analyse_spine_dataset on converted inputs (the mask check inside each case's loader, as the
//! command line's reader does).
SpineDatasetResult run_spine_dataset(std::vector<SpineInput>& inputs, const SpineDatasetOptions& o,
                                     std::optional<int> threads) {
  std::vector<SpineCase> cases;
  for (SpineInput& in : inputs) {
    SpineCase c;
    c.subject = in.subject;
    c.labels_input = inputs.size() == 1 ? "labels" : in.subject + ": labels";
    c.load = [p = &in] {
      SpineCaseData d;
      require_mask(p->labels, "labels");
      d.image = std::move(p->image);
      d.labels = std::move(p->labels);
      d.centroids_mm = std::move(p->centroids);
      d.reference = p->reference;
      return d;
    };
    cases.push_back(std::move(c));
  }
  Work w(threads);
  return analyse_spine_dataset(cases, o);
}

py::list vertebrae_list(const SpineCaseResult& c, std::vector<std::string>& warnings,
                        const std::string& prefix) {
  py::list vertebrae;
  const SpineAnalysis& r = c.analysis;
  for (std::size_t i = 0; i < r.vertebrae.size(); ++i) {
    const VertebraAnalysis& v = r.vertebrae[i];
    py::dict d = vertebra_dict(v);
    d["outlier"] = i < c.within.size() ? py::object(outlier_dict(c.within[i])) : py::object(py::none());
    d["outlier_dataset"] =
        i < c.dataset.size() ? py::object(outlier_dict(c.dataset[i])) : py::object(py::none());
    vertebrae.append(d);
    for (const auto& l : v.warnings) warnings.push_back(prefix + v.name + ": " + l);
    if (v.status != VertebraStatus::Ok)
      warnings.push_back(prefix + v.name + ": " + describe_outcome(v.status, v.reason));
  }
  return vertebrae;
}

py::dict spine_provenance(const SpineDatasetOptions& o) {
  py::dict prov;
  prov["osteomap"] = io::build_info().version;
  prov["options"] = spine_table().values(o.spine);
  prov["outlier_threshold"] = o.outliers.threshold;
  prov["convention"] = to_string(o.spine.convention);
  return prov;
}

py::list criteria_list(const std::vector<MapCriterion>& criteria) {
  py::list crit;
  for (MapCriterion c : criteria) crit.append(to_string(c));
  return crit;
}

SpineDatasetOptions spine_dataset_options(const std::string& convention, const py::object& only,
                                          double outlier_threshold, const py::kwargs& kw) {
  SpineDatasetOptions o;
  spine_table().apply(o.spine, kw);
  o.spine.convention = convention_from(convention);
  o.spine.only = label_list(only, "only");
  o.outliers.threshold = outlier_threshold;
  return o;
}

void bind_spine(py::module_& m) {
  static const std::string spine_doc =
      R"(What `osteomap spine` computes for one case: per vertebra the surface, the body centroid, the texture,
the density thresholds T1–T3, the regions, their grey-level statistics, the trabecular density of the body,
the stability of the regions, and the (T, HU) outlier score against the subject's other vertebrae. World mm
throughout.

image (CT in HU, or MRI) and labels on one grid (arrays (nx, ny, nz) indexed [i, j, k]) with its 4×4
index→world affine; convention: verse, totalseg (or none); only: vertebra labels (None: all); centroids: None
(estimated) or {label: (x, y, z) world mm}; outlier_threshold: a robust distance above it is an outlier;
reference: None or a subregion mask on the same grid (e.g. TPTBox / SPINEPS seg-subreg), reference_values:
None (TPTBox: ([49, 50], [41], [42, …, 48])) or the values of (body, arch, processes) — each vertebra's
"reference" is then {agreement, compared_area_mm2, unmatched_area_mm2, confusion_mm2} (as `spine
--reference`), else None.
Returns {"vertebrae": [per vertebra: label, name, status (ok, no_regions, truncated, failed), reason,
centroid_mm, centroid_source, mesh (vertices, faces, hu_<c>, dist_<c>_mm, voxel_<c>, map_status,
dist_centroid_mm, region), surface, texture, thresholds, regions {body, arch, processes: area_mm2, vertices,
criteria}, trabecular, stability, reference, outlier {status, score, outlier, reason, z_trabecular}, border_axes,
warnings], "ignored_labels", "criteria", "region_method", "provenance"}.)" +
      spine_table().doc();
  m.def(
      "analyse_spine",
      [](const py::object& image, const py::object& labels, const py::object& affine,
         const std::string& convention, const py::object& only, const py::object& centroids,
         double outlier_threshold, const py::object& reference, const py::object& reference_values,
         std::optional<int> threads, const py::kwargs& kw) {
        SpineDatasetOptions o = spine_dataset_options(convention, only, outlier_threshold, kw);
        o.fail_fast = true;  // one case: a bad input raises, as the command line's single case does
        if (!reference_values.is_none()) {
          const py::sequence seq = reference_values.cast<py::sequence>();
          if (seq.size() != 3)
            throw InvalidOption("expected the values of (body, arch, processes)", "reference_values");
          for (std::size_t k = 0; k < 3; ++k)
            o.spine.reference_values[k] = label_list(seq[k], "reference_values");
        }
        std::vector<SpineInput> inputs(1);
        inputs[0].subject = "case";
        inputs[0].centroids = centroids_from(centroids);
        const Mat4 a = affine_from(affine);
        inputs[0].image = image_from(image, a);
        inputs[0].labels = labels_from(labels, a, "labels");
        if (!reference.is_none())
          inputs[0].reference = std::make_shared<LabelVolume>(labels_from(reference, a, "reference"));
        const SpineDatasetResult r = run_spine_dataset(inputs, o, threads);
        const SpineCaseResult& c = r.cases.at(0);
        std::vector<std::string> warnings;
        py::dict out;
        out["vertebrae"] = vertebrae_list(c, warnings, "");
        out["ignored_labels"] = c.analysis.ignored_labels;
        out["criteria"] = criteria_list(c.analysis.criteria);
        out["region_method"] = to_string(c.analysis.region_method);
        out["provenance"] = spine_provenance(o);
        warn_all(warnings);
        return out;
      },
      py::arg("image"), py::arg("labels"), py::arg("affine"), py::arg("convention") = "verse",
      py::arg("only") = py::none(), py::arg("centroids") = py::none(),
      py::arg("outlier_threshold") = SpineOutlierOptions{}.threshold, py::arg("reference") = py::none(),
      py::arg("reference_values") = py::none(), py::arg("threads") = py::none(), spine_doc.c_str());

  static const std::string dataset_doc =
      R"(What `osteomap spine --verse/--manifest` computes: every case through analyse_spine, then the outlier
scores within each subject and, per vertebral level, across subjects (each vertebra against the same vertebra
of the other subjects). World mm throughout.

cases: a list of dicts {"subject": str (unique), "image", "labels", "affine" (as analyse_spine), optionally
"centroids": {label: (x, y, z) mm}}. A case whose data are refused is reported as failed (its reason) and the
others go on. Returns {"cases": [{"subject", "status" (ok, failed), "reason", "vertebrae" (as analyse_spine,
each with "outlier" within the subject and "outlier_dataset" across subjects), "ignored_labels"}],
"failed_cases", "provenance"}. The other keywords as analyse_spine.)";
  m.def(
      "analyse_spine_dataset",
      [](const py::list& cases, const std::string& convention, const py::object& only,
         double outlier_threshold, std::optional<int> threads, const py::kwargs& kw) {
        const SpineDatasetOptions o = spine_dataset_options(convention, only, outlier_threshold, kw);
        std::vector<SpineInput> inputs;
        for (const auto& item : cases) {
          if (!py::isinstance<py::dict>(item))
            throw InvalidInput("expected a list of dicts {subject, image, labels, affine[, centroids]}",
                               "cases");
          const py::dict c = item.cast<py::dict>();
          for (const char* key : {"subject", "image", "labels", "affine"})
            if (!c.contains(key)) throw InvalidInput(std::string("a case without \"") + key + "\"", "cases");
          SpineInput in;
          in.subject = Value<std::string>::from(c["subject"], "subject");
          const std::string who = in.subject + ": ";
          try {
            const Mat4 a = affine_from(c["affine"]);
            in.image = image_from(c["image"], a);
            in.labels = labels_from(c["labels"], a, "labels");
            in.centroids =
                centroids_from(c.contains("centroids") ? py::object(c["centroids"]) : py::object(py::none()));
          } catch (const Error& e) {
            e.reraise_within(in.subject);
          }
          inputs.push_back(std::move(in));
        }
        if (inputs.empty()) throw InvalidInput("no cases", "cases");
        const SpineDatasetResult r = run_spine_dataset(inputs, o, threads);
        std::vector<std::string> warnings;
        py::list out_cases;
        for (const SpineCaseResult& c : r.cases) {
          py::dict d;
          d["subject"] = c.subject;
          d["status"] = to_string(c.status);
          d["reason"] = c.reason;
          d["vertebrae"] = vertebrae_list(c, warnings, c.subject + " ");
          d["ignored_labels"] = c.analysis.ignored_labels;
          if (c.status != CaseStatus::Ok)
            warnings.push_back(c.subject + ": " + describe_outcome(c.status, c.reason));
          out_cases.append(d);
        }
        py::dict out;
        out["cases"] = out_cases;
        out["failed_cases"] = r.failed_cases;
        out["provenance"] = spine_provenance(o);
        warn_all(warnings);
        return out;
      },
      py::arg("cases"), py::arg("convention") = "verse", py::arg("only") = py::none(),
      py::arg("outlier_threshold") = SpineOutlierOptions{}.threshold, py::arg("threads") = py::none(),
      dataset_doc.c_str());
}

}  // namespace

void bind_surfaces(py::module_& m) {
  bind_warning_class(m);
  bind_extract(m);
  bind_mapping(m);
  bind_inside(m);
  bind_densities(m);
  bind_spine(m);
}

}  // namespace osteomap::python

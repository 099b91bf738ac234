// Registration, surface distances and the follow-up analysis.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "bindings.h"
#include "convert.h"
#include "options.h"
#include "osteomap/algorithms/followup.h"
#include "osteomap/algorithms/register_rigid.h"
#include "osteomap/algorithms/surface_distance.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/provenance.h"

namespace osteomap::python {
namespace {

struct EpsilonsValue {
  static std::vector<double> from(const py::handle& h, const std::string& name) {
    std::vector<double> out;
    for (const auto& x : h) out.push_back(Value<double>::from(x, name));
    return out;
  }
  static py::object to(const std::vector<double>& v) { return py::cast(v); }
  static std::string text(const std::vector<double>& v) {
    std::string s = "(";
    for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + Value<double>::text(v[i]);
    return s + ")";
  }
};

template <class O, class Sub>
void add_registration_fields(OptionTable<O>& t, Sub sub) {
  t.add(
       "initial_alignment", [sub](O & o) -> auto& { return sub(o).initial_alignment; },
       "start: principal_axes (candidates), identity or given (initial=)")
      .add(
          "max_iterations", [sub](O& o) -> int& { return sub(o).max_iterations; }, "ICP iterations")
      .add(
          "rotation_tolerance_rad", [sub](O& o) -> double& { return sub(o).rotation_tolerance_rad; },
          "converged when the last rotation step is below this (rad) …")
      .add(
          "translation_tolerance_mm", [sub](O& o) -> double& { return sub(o).translation_tolerance_mm; },
          "… and the last translation step below this (mm)")
      .add(
          "symmetric", [sub](O& o) -> bool& { return sub(o).symmetric; },
          "also the fixed vertices against the moving surface")
      .add(
          "offset_invariant", [sub](O& o) -> bool& { return sub(o).offset_invariant; },
          "fit a uniform normal offset too (a dilation is not a motion)")
      .add(
          "max_correspondence_mm", [sub](O& o) -> double& { return sub(o).max_correspondence_mm; },
          "drop pairs farther apart, mm")
      .add(
          "trim_fraction", [sub](O& o) -> double& { return sub(o).trim_fraction; },
          "keep this fraction of the closest pairs, (0, 1]")
      .add(
          "kernel", [sub](O & o) -> auto& { return sub(o).kernel; }, "robust kernel: none, huber or tukey")
      .add(
          "inlier_distance_mm", [sub](O& o) -> double& { return sub(o).inlier_distance_mm; },
          "check: a vertex this close to the fixed surface is an inlier, mm")
      .add(
          "min_inlier_fraction", [sub](O& o) -> double& { return sub(o).min_inlier_fraction; },
          "check: inlier share of the moving area")
      .add(
          "max_rmse_mm", [sub](O& o) -> double& { return sub(o).max_rmse_mm; },
          "check: RMSE of the inliers, mm")
      .add(
          "require_convergence", [sub](O& o) -> bool& { return sub(o).require_convergence; },
          "check: not converged is a failure");
}

const OptionTable<RigidRegistrationOptions>& registration_table() {
  static const OptionTable<RigidRegistrationOptions> t = [] {
    OptionTable<RigidRegistrationOptions> t;
    add_registration_fields(t, [](RigidRegistrationOptions& o) -> RigidRegistrationOptions& { return o; });
    return t;
  }();
  return t;
}

const OptionTable<FollowupOptions>& followup_table() {
  static const OptionTable<FollowupOptions> t = [] {
    OptionTable<FollowupOptions> t;
    t.add(
         "district_alignment", [](FollowupOptions& o) -> bool& { return o.district_alignment; },
         "align the whole district first, then each bone from it")
        .add(
            "intensity_refinement", [](FollowupOptions& o) -> bool& { return o.intensity_refinement; },
            "refine each bone's registration from the images")
        .add(
            "harmonise", [](FollowupOptions& o) -> bool& { return o.harmonise; },
            "linear p5/p95 match of the follow-up intensities to the baseline")
        .add(
            "search_radius_mm", [](FollowupOptions& o) -> double& { return o.search_radius_mm; },
            "nearest outside voxel within this distance, mm")
        .add(
            "texture", [](FollowupOptions & o) -> auto& { return o.texture; },
            "texture criterion: external or normal_profile")
        .add(
            "texture_change", [](FollowupOptions & o) -> auto& { return o.texture_change; },
            "what tex_change holds: profile, absolute or signed")
        .add(
            "geometry_normalisation", [](FollowupOptions & o) -> auto& { return o.geometry.method; },
            "per-vertex distance to [0, 1]: minmax (per bone) or cap")
        .add(
            "geometry_quantity", [](FollowupOptions & o) -> auto& { return o.geometry.quantity; },
            "which part of the distance scores: absolute, loss, gain or signed")
        .add(
            "geometry_cap_mm", [](FollowupOptions& o) -> double& { return o.geometry.cap_mm; },
            "cap: a distance of this (or more) scores 1, mm")
        .template add<EpsilonsValue>(
            "epsilons", [](FollowupOptions & o) -> auto& { return o.epsilons; },
            "ε of the texture + ε·geometry scores")
        .add(
            "evidence_external_texture",
            [](FollowupOptions& o) -> bool& { return o.evidence_external_texture; },
            "evidence: its texture term is the mean of the profile change's and |tex_diff|'s noise z")
        .add(
            "site_score", [](FollowupOptions & o) -> auto& { return o.site_score; },
            "what finds the erosion sites: evidence, product or epsilon")
        .add(
            "site_evidence", [](FollowupOptions& o) -> double& { return o.site_evidence; },
            "evidence: a site vertex's evidence, noise units")
        .add(
            "site_peak_factor", [](FollowupOptions& o) -> double& { return o.site_peak_factor; },
            "evidence: a site's peak evidence reaches this × the bone's noise quantile of it")
        .add(
            "site_min_depth_voxels", [](FollowupOptions& o) -> double& { return o.site_min_depth_voxels; },
            "evidence: a site's loss reaches this × the voxel's extent along the normal")
        .add(
            "site_threshold", [](FollowupOptions& o) -> double& { return o.site_threshold; },
            "product, epsilon: a site vertex's score")
        .add(
            "min_site_area_mm2", [](FollowupOptions& o) -> double& { return o.min_site_area_mm2; },
            "smallest erosion site, mm²")
        .add(
            "marrow_change", [](FollowupOptions& o) -> bool& { return o.marrow_change; },
            "marrow change and oedema sites")
        .add(
            "marrow_district_factor", [](FollowupOptions& o) -> double& { return o.marrow_district_factor; },
            "oedema: a bone's marrow noise is capped at this × the median of the exam's bones (0: off)");
    add_registration_fields(t,
                            [](FollowupOptions& o) -> RigidRegistrationOptions& { return o.registration; });
    return t;
  }();
  return t;
}

RigidTransform transform_from(const py::handle& h, const char* what) {
  const Mat4 m = affine_from(h, what);
  RigidTransform t;
  t.rotation = m.topLeftCorner<3, 3>();
  t.translation = m.topRightCorner<3, 1>();
  return t;
}

py::dict registration_dict(const RigidRegistrationResult& r) {
  py::dict d;
  d["transform"] = affine_to_numpy(r.transform.matrix());
  d["ok"] = r.ok();
  d["status"] = to_string(r.status);
  d["reason"] = r.reason;
  d["converged"] = r.converged;
  d["settled"] = r.settled;
  d["iterations"] = r.iterations;
  d["rmse_mm"] = r.rmse_mm;
  d["inlier_fraction"] = r.inlier_fraction;
  d["mean_distance_mm"] = r.mean_distance_mm;
  d["offset_mm"] = r.offset_mm;
  d["constrained_dofs"] = r.constrained_dofs;
  py::list cands;
  for (const RegistrationCandidate& c : r.candidates) {
    py::dict cd;
    cd["name"] = c.name;
    cd["start"] = affine_to_numpy(c.start.matrix());
    cd["refined"] = affine_to_numpy(c.refined.matrix());
    cd["score_mm"] = c.score_mm;
    cands.append(cd);
  }
  d["candidates"] = cands;
  d["candidate"] = r.candidate;
  return d;
}

py::dict one_sided(const OneSidedHausdorff& h) {
  py::dict d;
  d["distance_mm"] = h.distance_mm;
  d["from_mm"] = vec3_to_numpy(h.from_mm);
  d["to_mm"] = vec3_to_numpy(h.to_mm);
  d["from_vertex"] = h.from_vertex;
  return d;
}

py::dict hausdorff_dict(const HausdorffResult& h) {
  py::dict d;
  d["method"] = to_string(h.method);
  d["symmetric_mm"] = h.symmetric_mm;
  d["a_to_b"] = one_sided(h.a_to_b);
  d["b_to_a"] = one_sided(h.b_to_a);
  return d;
}

py::dict distance_stats(const SurfaceDistanceResult& r) {
  py::dict d;
  d["vertices"] = r.vertices;
  d["sign_used"] = to_string(r.sign_used);
  d["sign_reason"] = r.sign_reason;
  d["min_mm"] = r.min_mm;
  d["max_mm"] = r.max_mm;
  d["mean_mm"] = r.mean_mm;
  d["mean_abs_mm"] = r.mean_abs_mm;
  d["rms_mm"] = r.rms_mm;
  d["hausdorff_mm"] = r.hausdorff_mm;
  d["hausdorff_vertex"] = r.hausdorff_vertex;
  d["inside_vertices"] = r.inside_vertices;
  return d;
}

py::dict bone_dict(const FollowupBone& b) {
  py::dict d;
  d["label"] = b.label;
  d["status"] = to_string(b.status);
  d["reason"] = b.reason;
  if (b.baseline) {
    const py::tuple vf = mesh_to_numpy(*b.baseline);
    py::dict base;
    base["vertices"] = vf[0];
    base["faces"] = vf[1];
    d["baseline"] = base;
  } else {
    d["baseline"] = py::none();
  }
  d["followup"] = b.followup ? py::object(mesh_dict(*b.followup)) : py::object(py::none());
  d["registration"] = registration_dict(b.registration);
  d["intensity_refined"] = b.intensity_refined;
  d["intensity_status"] = to_string(b.intensity.status);
  d["intensity_reason"] = b.intensity.reason;
  d["transform"] = affine_to_numpy(b.transform.matrix());
  d["centroid_shift_mm"] = b.centroid_shift_mm;
  d["hausdorff"] = hausdorff_dict(b.hausdorff);
  d["distance"] = distance_stats(b.distance);
  d["mean_tex_diff"] = b.mean_tex_diff;
  d["max_tex_diff"] = b.max_tex_diff;
  d["max_evidence"] = b.max_evidence;
  d["site_peak_threshold"] = b.site_peak_threshold;
  d["marrow_sigma"] = b.marrow_sigma;
  d["marrow_sigma_capped"] = b.marrow_sigma_capped;
  py::list sites;
  for (const ErosionSite& s : b.sites) {
    py::dict sd;
    sd["id"] = s.id;
    sd["area_mm2"] = s.area_mm2;
    sd["max_depth_mm"] = s.max_depth_mm;
    sd["max_depth_voxels"] = s.max_depth_voxels;
    sd["volume_mm3"] = s.volume_mm3;
    sd["centroid_mm"] = vec3_to_numpy(s.centroid_mm);
    sd["mean_score"] = s.mean_score;
    sd["max_score"] = s.max_score;
    sd["vertices"] = s.vertices;
    sites.append(sd);
  }
  d["sites"] = sites;
  py::list oedema;
  for (const MarrowRegion& s : b.oedema_sites) {
    py::dict sd;
    sd["id"] = s.id;
    sd["volume_mm3"] = s.volume_mm3;
    sd["voxels"] = s.voxels;
    sd["centre_mm"] = vec3_to_numpy(s.centre_mm);
    sd["median_change"] = s.median_change;
    sd["peak_z"] = s.peak_z;
    oedema.append(sd);
  }
  d["oedema_sites"] = oedema;
  d["eroded_volume_mm3"] = b.eroded_volume_mm3;
  d["eroded_percent"] = b.eroded_percent;
  d["ramris_estimate"] = b.ramris_estimate;
  return d;
}

}  // namespace

void bind_followup(py::module_& m) {
  static const std::string reg_doc =
      R"(Rigid registration of one surface onto another (robust point-to-plane ICP from several starts).

moving and fixed: (vertices (n, 3) world mm, faces (m, 3)); initial: 4×4 rigid matrix (moving → fixed) used as
candidate 0, or the start with initial_alignment="given". Returns {"transform" (4×4, moving world mm → fixed
world mm), "ok" (passed every check), "status" ("ok" or "failed"), "reason" (why it failed), "converged", "settled",
"iterations", "rmse_mm", "inlier_fraction", "mean_distance_mm", "offset_mm", "constrained_dofs",
"candidates", "candidate"}.)" +
      registration_table().doc();
  m.def(
      "register_rigid",
      [](const py::object& mv, const py::object& mf, const py::object& fv, const py::object& ff,
         const py::object& initial, std::optional<int> threads, const py::kwargs& kw) {
        RigidRegistrationOptions o;
        registration_table().apply(o, kw);
        if (!initial.is_none()) o.initial = transform_from(initial, "initial");
        const std::shared_ptr<Mesh> moving = mesh_from(mv, mf);
        const std::shared_ptr<Mesh> fixed = mesh_from(fv, ff);
        RigidRegistrationResult r;
        {
          Work w(threads);
          r = register_rigid(*moving, *fixed, o);
        }
        return registration_dict(r);
      },
      py::arg("moving_vertices"), py::arg("moving_faces"), py::arg("fixed_vertices"), py::arg("fixed_faces"),
      py::arg("initial") = py::none(), py::arg("threads") = py::none(), reg_doc.c_str());

  m.def(
      "hausdorff_distance",
      [](const py::object& av, const py::object& af, const py::object& bv, const py::object& bf,
         const std::string& method, double error_bound_mm, std::optional<int> threads) {
        HausdorffOptions o;
        o.method = parse_enum<HausdorffMethod>(method, "method");
        o.error_bound_mm = error_bound_mm;
        const std::shared_ptr<Mesh> a = mesh_from(av, af);
        const std::shared_ptr<Mesh> b = mesh_from(bv, bf);
        HausdorffResult r;
        {
          Work w(threads);
          r = hausdorff_distance(*a, *b, o);
        }
        return hausdorff_dict(r);
      },
      py::arg("a_vertices"), py::arg("a_faces"), py::arg("b_vertices"), py::arg("b_faces"),
      py::arg("method") = "vertex_to_surface", py::arg("error_bound_mm") = 0.01,
      py::arg("threads") = py::none(),
      R"(Symmetric Hausdorff distance between two triangle meshes in one frame (world mm).

method: vertex_to_surface (every vertex to the other surface), vertex_to_vertex, or bounded_error (CGAL's
bounded-error Hausdorff, within error_bound_mm). Returns {"method", "symmetric_mm", "a_to_b", "b_to_a"}, each
direction {"distance_mm", "from_mm", "to_mm", "from_vertex"}.)");

  m.def(
      "surface_distance",
      [](const py::object& fv, const py::object& ff, const py::object& bv, const py::object& bf,
         const std::string& method, const std::string& sign, std::optional<int> threads) {
        SurfaceDistanceOptions o;
        o.method = parse_enum<DistanceMethod>(method, "method");
        o.sign = parse_enum<SignMethod>(sign, "sign");
        const std::shared_ptr<Mesh> followup = mesh_from(fv, ff);
        const std::shared_ptr<Mesh> baseline = mesh_from(bv, bf);
        SurfaceDistanceResult r;
        {
          Work w(threads);
          r = surface_distance(*followup, *baseline, o);
        }
        py::dict d = distance_stats(r);
        d["dist_followup_mm"] = vertex_properties(*followup)["dist_followup_mm"];
        return d;
      },
      py::arg("followup_vertices"), py::arg("followup_faces"), py::arg("baseline_vertices"),
      py::arg("baseline_faces"), py::arg("method") = "point_to_surface", py::arg("sign") = "auto",
      py::arg("threads") = py::none(),
      R"(Signed distance of every follow-up vertex to the (registered) baseline surface, world mm; negative
inside the baseline (bone lost). method: point_to_surface or vertex_to_vertex; sign: auto, inside_test,
pseudonormal or none. Returns {"dist_followup_mm" (float32 per vertex), "min_mm", "max_mm", "mean_mm",
"mean_abs_mm", "rms_mm", "hausdorff_mm", "hausdorff_vertex", "inside_vertices", "sign_used", "sign_reason"}.)");

  static const std::string followup_doc =
      R"(What `osteomap followup` computes: for every bone in both exams, the rigid co-registration, the
Hausdorff distance, the per-vertex geometry change (normalised to [0, 1]), the texture change (external
criterion), their integration, the erosion sites and the marrow change. World mm throughout.

Each exam: image (intensities in [0, 1], e.g. MRI normalised) and labels (arrays (nx, ny, nz) indexed
[i, j, k]) on one grid with its 4×4 index→world affine; the two exams may be on different grids. only: bone
labels (None: all in both). Returns {"bones": [per bone: label, status, reason, baseline {vertices, faces},
followup {vertices, faces and every per-vertex result: dist_followup_mm, geom_norm, tex_change, …},
registration, transform (4×4 baseline world → follow-up world), hausdorff, distance, sites, oedema_sites,
eroded_volume_mm3, eroded_percent, ramris_estimate, …], "district", "district_excluded" (labels whose two
volumes differ by more than ×0.7, left out of the district's union), "baseline_only", "followup_only",
"epsilon_properties"}.)" +
      followup_table().doc();
  m.def(
      "analyse_followup",
      [](const py::object& bi, const py::object& bl, const py::object& ba, const py::object& fi,
         const py::object& fl, const py::object& fa, const py::object& only, std::optional<int> threads,
         const py::kwargs& kw) {
        FollowupOptions o;
        followup_table().apply(o, kw);
        o.only = label_list(only, "only");
        const Mat4 base_affine = affine_from(ba, "baseline_affine");
        const Mat4 follow_affine = affine_from(fa, "followup_affine");
        const ImageVolume base_image = image_from(bi, base_affine, "baseline_image");
        const LabelVolume base_labels = labels_from(bl, base_affine, "baseline_labels");
        const ImageVolume follow_image = image_from(fi, follow_affine, "followup_image");
        const LabelVolume follow_labels = labels_from(fl, follow_affine, "followup_labels");
        FollowupResult r;
        {
          Work w(threads);
          require_mask(base_labels, "baseline_labels");
          require_mask(follow_labels, "followup_labels");
          r = analyse_followup(base_image, base_labels, follow_image, follow_labels, o);
        }
        py::list bones;
        for (const FollowupBone& b : r.bones) bones.append(bone_dict(b));
        py::dict out;
        out["bones"] = bones;
        out["district"] = registration_dict(r.district);
        out["baseline_only"] = r.baseline_only;
        out["district_excluded"] = r.district_excluded;
        out["followup_only"] = r.followup_only;
        out["epsilon_properties"] = strings(r.epsilon_properties);
        py::dict prov;
        prov["osteomap"] = io::build_info().version;
        prov["options"] = followup_table().values(o);
        out["provenance"] = prov;
        return out;
      },
      py::arg("baseline_image"), py::arg("baseline_labels"), py::arg("baseline_affine"),
      py::arg("followup_image"), py::arg("followup_labels"), py::arg("followup_affine"),
      py::arg("only") = py::none(), py::arg("threads") = py::none(), followup_doc.c_str());
}

}  // namespace osteomap::python

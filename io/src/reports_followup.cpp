// Report of `osteomap followup`: bones.csv, sites.csv (erosions), oedema_sites.csv (texture-only sites),
// summary.json, the follow-up meshes.
#include <filesystem>
#include <limits>

#include "internal/provenance_json.h"
#include "internal/report_table.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/reports.h"

namespace osteomap::io {

namespace fs = std::filesystem;
using namespace internal;

namespace {

ojson mat_json(const Mat4& m) {
  ojson a = ojson::array();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) a.push_back(m(r, c));
  return a;
}

double site_area(const FollowupBone& b) {
  double area = 0;
  for (const auto& s : b.sites) area += s.area_mm2;
  return area;
}

ReportTable<const FollowupBone*> bone_table(LabelConvention conv,
                                            const std::map<int, std::vector<std::string>>& truncated) {
  using R = const FollowupBone*;
  ReportTable<R> t;
  t.add("label", [](R b) { return integer(b->label); })
      .add("name", [conv](R b) { return text(label_name(b->label, conv).value_or("")); })
      .add("status", [](R b) { return text(describe_outcome(b->status, b->reason)); })
      .add("truncated_at",
           [&truncated](R b) {
             const auto it = truncated.find(b->label);
             return text(it == truncated.end() ? "" : join_border_axes(it->second));
           })
      .add("registration",
           [](R b) { return text(describe_outcome(b->registration.status, b->registration.reason)); })
      .add("rmse_mm", [](R b) { return real(b->registration.rmse_mm, 4); })
      .add("inlier_fraction", [](R b) { return real(b->registration.inlier_fraction, 4); })
      .add("iterations", [](R b) { return integer(b->registration.iterations); })
      .add("converged", [](R b) { return flag(b->registration.converged); })
      .add("intensity_refined", [](R b) { return flag(b->intensity_refined); })
      .add("intensity_status",
           [](R b) { return text(describe_outcome(b->intensity.status, b->intensity.reason)); })
      .add("intensity_iterations", [](R b) { return integer(b->intensity.iterations); })
      .add("intensity_rms_initial", [](R b) { return real(b->intensity.rms_initial, 5); })
      .add("intensity_rms_final", [](R b) { return real(b->intensity.rms_final, 5); })
      .add("intensity_gain", [](R b) { return real(b->intensity.gain, 5); })
      .add("intensity_offset", [](R b) { return real(b->intensity.offset, 5); })
      .add("refinement_mm", [](R b) { return real(b->intensity.change_mm, 4); })
      .add("refinement_deg", [](R b) { return real(b->intensity.change_deg, 4); })
      .add("rotation_deg", [](R b) { return real(rotation_angle_deg(b->transform.rotation), 4); })
      .add("centroid_shift_mm", [](R b) { return real(b->centroid_shift_mm, 4); })
      .add("hausdorff_mm", [](R b) { return real(b->hausdorff.symmetric_mm, 4); })
      .add("mean_dist_mm", [](R b) { return real(b->distance.mean_mm, 4); })
      .add("mean_abs_dist_mm", [](R b) { return real(b->distance.mean_abs_mm, 4); })
      .add("min_dist_mm", [](R b) { return real(b->distance.min_mm, 4); })
      .add("max_dist_mm", [](R b) { return real(b->distance.max_mm, 4); })
      .add("mean_tex_diff", [](R b) { return real(b->mean_tex_diff, 4); })
      .add("max_tex_diff", [](R b) { return real(b->max_tex_diff, 4); })
      .add("texture_missing", [](R b) { return integer(b->texture_missing); })
      .add("loss_noise_mm", [](R b) { return real(b->loss_noise.sigma, 4); })
      .add("texture_noise", [](R b) { return real(b->texture_noise.sigma, 5); })
      .add("external_noise",
           [](R b) {
             return real(b->external_noise.vertices > 0 ? b->external_noise.sigma
                                                        : std::numeric_limits<double>::quiet_NaN(),
                         5);
           })
      .add("max_evidence", [](R b) { return real(b->max_evidence, 3); })
      .add("evidence_noise_quantile", [](R b) { return real(b->evidence_noise_quantile, 3); })
      .add("site_peak_threshold", [](R b) { return real(b->site_peak_threshold, 3); })
      .add("tex_change_missing", [](R b) { return integer(b->tex_change_missing); })
      .add("sites", [](R b) { return integer((long long)b->sites.size()); })
      .add("site_area_mm2", [](R b) { return real(site_area(*b), 2); })
      .add("eroded_volume_mm3", [](R b) { return real(b->eroded_volume_mm3, 2); })
      .add("eroded_percent", [](R b) { return real(b->eroded_percent, 3); })
      .add("ramris_estimate", [](R b) { return integer(b->ramris_estimate); })
      .add("baseline_volume_mm3", [](R b) { return real(b->baseline_surface.volume_mm3, 2); })
      .add("followup_volume_mm3", [](R b) { return real(b->followup_surface.volume_mm3, 2); })
      .add("vertices", [](R b) { return integer(b->followup_surface.vertices); })
      .add("oedema_sites", [](R b) { return integer((long long)b->oedema_sites.size()); })
      .add("marrow_regions", [](R b) { return integer(b->marrow_regions); })
      .add("marrow_voxels", [](R b) { return integer(b->marrow_voxels); })
      .add("marrow_noise", [](R b) { return real(b->marrow_sigma, 5); })
      .add("marrow_own_noise", [](R b) { return real(b->marrow_own_sigma, 5); })
      .add("marrow_noise_capped", [](R b) { return integer(b->marrow_sigma_capped ? 1 : 0); })
      .add("marrow_peak_threshold_z", [](R b) { return real(b->marrow_peak_threshold_z, 3); });
  return t;
}

struct SiteRow {
  const FollowupBone* b;
  const ErosionSite* s;
};

ReportTable<SiteRow> site_table(LabelConvention conv) {
  using R = SiteRow;
  ReportTable<R> t;
  t.add("label", [](const R& r) { return integer(r.b->label); })
      .add("name", [conv](const R& r) { return text(label_name(r.b->label, conv).value_or("")); })
      .add("site", [](const R& r) { return integer(r.s->id); })
      .add("area_mm2", [](const R& r) { return real(r.s->area_mm2, 3); })
      .add("max_depth_mm", [](const R& r) { return real(r.s->max_depth_mm, 3); })
      .add("max_depth_voxels", [](const R& r) { return real(r.s->max_depth_voxels, 3); })
      .add("volume_mm3", [](const R& r) { return real(r.s->volume_mm3, 3); });
  for (int a = 0; a < 3; ++a)
    t.add(std::string("centroid_") + "xyz"[a] + "_mm",
          [a](const R& r) { return real(r.s->centroid_mm[a], 3); });
  t.add("mean_score", [](const R& r) { return real(r.s->mean_score, 4); })
      .add("max_score", [](const R& r) { return real(r.s->max_score, 4); })
      .add("vertices", [](const R& r) { return integer(r.s->vertices); });
  return t;
}

struct OedemaRow {
  const FollowupBone* b;
  const MarrowRegion* s;
};

ReportTable<OedemaRow> oedema_table(LabelConvention conv) {
  using R = OedemaRow;
  ReportTable<R> t;
  t.add("label", [](const R& r) { return integer(r.b->label); })
      .add("name", [conv](const R& r) { return text(label_name(r.b->label, conv).value_or("")); })
      .add("site", [](const R& r) { return integer(r.s->id); })
      .add("kind", [](const R&) { return text("oedema"); })
      .add("volume_mm3", [](const R& r) { return real(r.s->volume_mm3, 3); })
      .add("area_mm2", [](const R& r) { return real(r.s->area_mm2, 3); })
      .add("mean_change", [](const R& r) { return real(r.s->mean_change, 5); })
      .add("median_change", [](const R& r) { return real(r.s->median_change, 5); })
      .add("mean_change_z", [](const R& r) { return real(r.s->mean_z, 3); })
      .add("peak_z", [](const R& r) { return real(r.s->peak_z, 3); })
      .add("depth_mm", [](const R& r) { return real(r.s->min_depth_mm, 3); });
  for (int a = 0; a < 3; ++a)
    t.add(std::string("centre_") + "xyz"[a] + "_mm", [a](const R& r) { return real(r.s->centre_mm[a], 3); });
  t.add("max_geom_z", [](const R& r) { return real(r.s->max_geom_z, 3); })
      .add("voxels", [](const R& r) { return integer(r.s->voxels); })
      .add("patch_vertices", [](const R& r) { return integer(r.s->patch_vertices); });
  return t;
}

}  // namespace

std::vector<std::string> write_followup_report(const std::string& dir, const FollowupResult& r,
                                               const FollowupReportOptions& o) {
  const fs::path out(dir);
  ensure_directory(dir);
  ensure_directory((out / "meshes").string());
  const FollowupOptions& fo = o.options;
  const auto bt = bone_table(o.convention, o.truncated);
  const auto st = site_table(o.convention);
  const auto ot = oedema_table(o.convention);
  std::vector<OedemaRow> orows;
  std::vector<const FollowupBone*> brows;
  std::vector<SiteRow> srows;
  std::vector<std::string> files;
  std::vector<MeshFile> meshes;  // written at once (write_meshes) after the tables' rows

  ojson summary;
  summary["units"] = "world millimetres (NIfTI scanner frame); intensities in [0, 1]";
  summary["inputs"] = {{"baseline_image", o.baseline_image},
                       {"baseline_labels", o.baseline_labels},
                       {"followup_image", o.followup_image},
                       {"followup_labels", o.followup_labels}};
  summary["options"] = {{"epsilons", fo.epsilons},
                        {"geometry", to_string(fo.geometry.method)},
                        {"geometry_quantity", to_string(fo.geometry.quantity)},
                        {"cap_mm", fo.geometry.cap_mm},
                        {"distance", to_string(fo.distance.method)},
                        {"hausdorff", to_string(fo.hausdorff.method)},
                        {"texture", to_string(fo.texture)},
                        {"harmonise", fo.harmonise},
                        {"registration", fo.intensity_refinement ? "intensity" : "surface"},
                        {"fit_intensity", fo.intensity.fit_intensity_map},
                        {"normalize", o.normalize},
                        {"site_score", to_string(fo.site_score)},
                        {"texture_change", to_string(fo.texture_change)},
                        {"site_evidence", fo.site_evidence},
                        {"site_min_loss_z", fo.site_min_loss_z},
                        {"site_noise_quantile", fo.site_noise_quantile},
                        {"site_peak_factor", fo.site_peak_factor},
                        {"site_min_depth_voxels", fo.site_min_depth_voxels},
                        {"site_extent_fraction", fo.site_extent_fraction},
                        {"site_epsilon", fo.site_epsilon},
                        {"evidence_gate_z", fo.evidence_gate_z},
                        {"evidence_external_texture", fo.evidence_external_texture},
                        {"site_threshold", fo.site_threshold},
                        {"min_site_area_mm2", fo.min_site_area_mm2},
                        {"marrow_change", fo.marrow_change},
                        {"marrow_depth_mm", fo.marrow.depth_mm},
                        {"marrow_smoothing_mm", fo.marrow.smoothing_mm},
                        {"marrow_threshold_z", fo.marrow.threshold_z},
                        {"marrow_noise_quantile", fo.marrow.noise_quantile},
                        {"marrow_peak_factor", fo.marrow.peak_factor},
                        {"marrow_district_factor", fo.marrow_district_factor},
                        {"marrow_extent_fraction", fo.marrow.extent_fraction},
                        {"marrow_min_volume_mm3", fo.marrow.min_volume_mm3}};
  summary["baseline_only_labels"] = r.baseline_only;
  summary["district_excluded_labels"] = r.district_excluded;
  summary["followup_only_labels"] = r.followup_only;
  summary["bones"] = ojson::array();
  for (const auto& b : r.bones) {
    brows.push_back(&b);
    ojson jb = bt.json(&b);
    const auto& g = b.registration;
    const auto& in = b.intensity;
    jb["transform_baseline_to_followup"] = mat_json(b.transform.matrix());
    jb["transform_source"] = b.intensity_refined ? "intensity" : "surface";
    jb["intensity_refinement"] = {{"status", describe_outcome(in.status, in.reason)},
                                  {"ok", in.ok()},
                                  {"used", b.intensity_refined},
                                  {"iterations", in.iterations},
                                  {"converged", in.converged},
                                  {"voxels", in.voxels},
                                  {"rms_initial", json_number(in.rms_initial)},
                                  {"rms_final", json_number(in.rms_final)},
                                  {"inlier_fraction", in.inlier_fraction},
                                  {"followup_gain", in.gain},
                                  {"followup_offset", in.offset},
                                  {"change_mm", in.change_mm},
                                  {"change_deg", in.change_deg},
                                  {"refined_transform", mat_json(in.refined.matrix())}};
    jb["registration_details"] = {
        {"status", describe_outcome(g.status, g.reason)},
        {"ok", g.ok()},
        {"transform_baseline_to_followup", mat_json(g.transform.matrix())},
        {"rotation_deg", rotation_angle_deg(g.transform.rotation)},
        {"rmse_mm", json_number(g.rmse_mm)},
        {"inlier_fraction", g.inlier_fraction},
        {"iterations", g.iterations},
        {"converged", g.converged},
        {"initial_candidate", g.candidates.empty() ? "" : g.candidates[std::size_t(g.candidate)].name}};
    jb["hausdorff"] = {{"method", to_string(b.hausdorff.method)},
                       {"symmetric_mm", b.hausdorff.symmetric_mm},
                       {"followup_to_baseline_mm", b.hausdorff.b_to_a.distance_mm},
                       {"baseline_to_followup_mm", b.hausdorff.a_to_b.distance_mm}};
    jb["distance"] = {{"rms_mm", b.distance.rms_mm}, {"sign", to_string(b.distance.sign_used)}};
    jb["texture"] = {{"harmonise_scale", b.harmonise_scale}, {"harmonise_offset", b.harmonise_offset}};
    jb["sites"] = ojson::array();
    for (const auto& s : b.sites) {
      srows.push_back({&b, &s});
      jb["sites"].push_back(st.json(srows.back()));
    }
    jb["oedema_sites"] = ojson::array();
    for (const auto& s : b.oedema_sites) {
      orows.push_back({&b, &s});
      jb["oedema_sites"].push_back(ot.json(orows.back()));
    }
    jb["ramris_note"] =
        "estimate: eroded share of the baseline bone volume in 10 % steps, not a RAMRIS reading";
    jb["files"] = ojson::array();
    if (b.followup)
      for (const auto& ext : o.formats) {
        const std::string stem = label_stem(b.label, o.convention);
        meshes.push_back({(out / "meshes" / (stem + "." + ext)).string(), b.followup.get()});
        jb["files"].push_back("meshes/" + stem + "." + ext);
        files.push_back("meshes/" + stem + "." + ext);
      }
    summary["bones"].push_back(jb);
  }
  write_meshes(meshes);
  bt.csv(brows).write((out / "bones.csv").string());
  st.csv(srows).write((out / "sites.csv").string());
  ot.csv(orows).write((out / "oedema_sites.csv").string());
  for (const char* f : {"bones.csv", "sites.csv", "oedema_sites.csv", "summary.json"}) files.push_back(f);
  summary["files"] = files;
  if (o.provenance) summary["provenance"] = provenance_json(o.provenance());
  write_json((out / "summary.json").string(), summary);
  return files;
}

}  // namespace osteomap::io

// The `osteomap followup` job: read, normalise, analyse_followup, then bones.csv, sites.csv, summary.json, meshes.
#include "followup_job.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <ostream>

#include "commands.h"
#include "common.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/tables.h"

namespace osteomap::cli {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

namespace {

ojson num(double v) { return std::isfinite(v) ? ojson(v) : ojson(); }

ojson mat_json(const Mat4& m) {
  ojson a = ojson::array();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) a.push_back(m(r, c));
  return a;
}

}  // namespace

FollowupJobResult run_followup_job(const FollowupJob& job) {
  const ImageVolume bi = read_image_normalised(job.baseline_image, job.normalize);
  const LabelVolume bl = io::read_labels(job.baseline_labels);
  io::require_same_grid(bi.grid, job.baseline_image, bl.grid, job.baseline_labels);
  const ImageVolume fi = read_image_normalised(job.followup_image, job.normalize);
  const LabelVolume fl = io::read_labels(job.followup_labels);
  io::require_same_grid(fi.grid, job.followup_image, fl.grid, job.followup_labels);
  progress("follow-up: " + bl.grid.dims_string() + " baseline and " + fl.grid.dims_string() + " follow-up voxels");
  FollowupJobResult out;
  try {
    out.result = analyse_followup(bi, bl, fi, fl, job.options);
  } catch (const InvalidInput& e) {
    const std::string w = e.what();
    const std::string file = w.rfind("baseline image", 0) == 0    ? job.baseline_image
                             : w.rfind("follow-up image", 0) == 0 ? job.followup_image
                                                                  : job.followup_labels;
    throw InvalidInput(file + ": " + w);
  }
  const FollowupResult& r = out.result;

  // --- outputs ---
  const fs::path dir(job.out_dir);
  io::ensure_directory(job.out_dir);
  io::ensure_directory((dir / "meshes").string());
  io::CsvTable bt({"label", "name", "status", "registration", "rmse_mm", "inlier_fraction", "iterations", "converged",
                   "intensity_refined", "intensity_status", "intensity_iterations", "intensity_rms_initial",
                   "intensity_rms_final", "intensity_gain", "intensity_offset", "refinement_mm", "refinement_deg",
                   "rotation_deg", "centroid_shift_mm", "hausdorff_mm", "mean_dist_mm", "mean_abs_dist_mm", "min_dist_mm",
                   "max_dist_mm", "mean_tex_diff", "max_tex_diff", "texture_missing", "sites", "site_area_mm2",
                   "eroded_volume_mm3", "eroded_percent", "ramris_estimate", "baseline_volume_mm3",
                   "followup_volume_mm3", "vertices"});
  io::CsvTable st({"label", "name", "site", "area_mm2", "max_depth_mm", "volume_mm3", "centroid_x_mm",
                   "centroid_y_mm", "centroid_z_mm", "mean_score", "max_score", "vertices"});
  ojson summary;
  summary["units"] = "world millimetres (NIfTI scanner frame); intensities in [0, 1]";
  summary["inputs"] = {{"baseline_image", job.baseline_image},
                       {"baseline_labels", job.baseline_labels},
                       {"followup_image", job.followup_image},
                       {"followup_labels", job.followup_labels}};
  summary["options"] = {{"epsilons", job.options.epsilons},
                        {"geometry", to_string(job.options.geometry.method)},
                        {"geometry_quantity", to_string(job.options.geometry.quantity)},
                        {"cap_mm", job.options.geometry.cap_mm},
                        {"distance", to_string(job.options.distance.method)},
                        {"hausdorff", to_string(job.options.hausdorff.method)},
                        {"texture", to_string(job.options.texture)},
                        {"harmonise", job.options.harmonise},
                        {"registration", job.options.intensity_refinement ? "intensity" : "surface"},
                        {"fit_intensity", job.options.intensity.fit_intensity_map},
                        {"normalize", job.normalize},
                        {"site_score", job.options.site_score == SiteScore::Product ? "product" : "epsilon"},
                        {"site_threshold", job.options.site_threshold},
                        {"min_site_area_mm2", job.options.min_site_area_mm2}};
  summary["baseline_only_labels"] = r.baseline_only;
  summary["followup_only_labels"] = r.followup_only;
  summary["bones"] = ojson::array();
  for (const auto& b : r.bones) {
    const std::string name = label_name(b.label, job.convention).value_or("");
    const std::string stem = label_stem(b.label, job.convention);
    const auto& g = b.registration;
    double area = 0;
    for (const auto& s : b.sites) area += s.area_mm2;
    const double rot = rotation_angle_deg(b.transform.rotation);
    const auto& in = b.intensity;
    bt.row()
        .add(b.label)
        .add(name)
        .add(b.status)
        .add(g.status)
        .add(g.rmse_mm, 4)
        .add(g.inlier_fraction, 4)
        .add(g.iterations)
        .add(g.converged ? 1 : 0)
        .add(b.intensity_refined ? 1 : 0)
        .add(in.status)
        .add(in.iterations)
        .add(in.rms_initial, 5)
        .add(in.rms_final, 5)
        .add(in.gain, 5)
        .add(in.offset, 5)
        .add(in.change_mm, 4)
        .add(in.change_deg, 4)
        .add(rot, 4)
        .add(b.centroid_shift_mm, 4)
        .add(b.hausdorff.symmetric_mm, 4)
        .add(b.distance.mean_mm, 4)
        .add(b.distance.mean_abs_mm, 4)
        .add(b.distance.min_mm, 4)
        .add(b.distance.max_mm, 4)
        .add(b.mean_tex_diff, 4)
        .add(b.max_tex_diff, 4)
        .add(static_cast<long long>(b.texture_missing))
        .add(static_cast<long long>(b.sites.size()))
        .add(area, 2)
        .add(b.eroded_volume_mm3, 2)
        .add(b.eroded_percent, 3)
        .add(b.ramris_estimate)
        .add(b.baseline_surface.volume_mm3, 2)
        .add(b.followup_surface.volume_mm3, 2)
        .add(static_cast<long long>(b.followup_surface.vertices));
    ojson jb;
    jb["label"] = b.label;
    jb["name"] = name;
    jb["status"] = b.status;
    jb["transform_baseline_to_followup"] = mat_json(b.transform.matrix());
    jb["transform_source"] = b.intensity_refined ? "intensity" : "surface";
    jb["rotation_deg"] = rot;
    jb["centroid_shift_mm"] = b.centroid_shift_mm;
    jb["intensity_refinement"] = {{"status", in.status},
                                  {"ok", in.ok},
                                  {"used", b.intensity_refined},
                                  {"iterations", in.iterations},
                                  {"converged", in.converged},
                                  {"voxels", in.voxels},
                                  {"rms_initial", num(in.rms_initial)},
                                  {"rms_final", num(in.rms_final)},
                                  {"inlier_fraction", in.inlier_fraction},
                                  {"followup_gain", in.gain},
                                  {"followup_offset", in.offset},
                                  {"change_mm", in.change_mm},
                                  {"change_deg", in.change_deg},
                                  {"refined_transform", mat_json(in.refined.matrix())}};
    jb["registration"] = {{"status", g.status},
                          {"ok", g.ok},
                          {"transform_baseline_to_followup", mat_json(g.transform.matrix())},
                          {"rotation_deg", rotation_angle_deg(g.transform.rotation)},
                          {"rmse_mm", num(g.rmse_mm)},
                          {"inlier_fraction", g.inlier_fraction},
                          {"iterations", g.iterations},
                          {"converged", g.converged},
                          {"initial_candidate", g.candidates.empty() ? "" : g.candidates[std::size_t(g.candidate)].name}};
    jb["hausdorff_mm"] = {{"symmetric", b.hausdorff.symmetric_mm},
                          {"followup_to_baseline", b.hausdorff.b_to_a.distance_mm},
                          {"baseline_to_followup", b.hausdorff.a_to_b.distance_mm}};
    jb["distance_mm"] = {{"min", b.distance.min_mm}, {"max", b.distance.max_mm}, {"mean", b.distance.mean_mm},
                         {"mean_abs", b.distance.mean_abs_mm}, {"rms", b.distance.rms_mm},
                         {"sign", to_string(b.distance.sign_used)}};
    jb["texture"] = {{"mean_diff", num(b.mean_tex_diff)}, {"max_diff", num(b.max_tex_diff)},
                     {"missing_vertices", b.texture_missing}, {"harmonise_scale", b.harmonise_scale},
                     {"harmonise_offset", b.harmonise_offset}};
    jb["sites"] = ojson::array();
    for (const auto& s : b.sites) {
      st.row()
          .add(b.label)
          .add(name)
          .add(s.id)
          .add(s.area_mm2, 3)
          .add(s.max_depth_mm, 3)
          .add(s.volume_mm3, 3)
          .add(s.centroid_mm[0], 3)
          .add(s.centroid_mm[1], 3)
          .add(s.centroid_mm[2], 3)
          .add(s.mean_score, 4)
          .add(s.max_score, 4)
          .add(static_cast<long long>(s.vertices));
      jb["sites"].push_back({{"site", s.id}, {"area_mm2", s.area_mm2}, {"max_depth_mm", s.max_depth_mm},
                             {"volume_mm3", s.volume_mm3},
                             {"centroid_mm", {s.centroid_mm[0], s.centroid_mm[1], s.centroid_mm[2]}},
                             {"mean_score", s.mean_score}, {"max_score", s.max_score}});
    }
    jb["eroded_volume_mm3"] = b.eroded_volume_mm3;
    jb["eroded_percent"] = b.eroded_percent;
    jb["ramris_estimate"] = b.ramris_estimate;
    jb["ramris_note"] = "estimate: eroded share of the baseline bone volume in 10 % steps, not a RAMRIS reading";
    jb["files"] = ojson::array();
    if (b.followup)
      for (const auto& ext : job.formats) {
        const fs::path f = dir / "meshes" / (stem + "." + ext);
        io::write_mesh(f.string(), *b.followup);
        jb["files"].push_back("meshes/" + stem + "." + ext);
        out.files.push_back("meshes/" + stem + "." + ext);
      }
    summary["bones"].push_back(jb);
  }
  bt.write((dir / "bones.csv").string());
  st.write((dir / "sites.csv").string());
  for (const char* f : {"bones.csv", "sites.csv", "summary.json"}) out.files.push_back(f);
  summary["files"] = out.files;
  const std::string text = summary.dump(2) + "\n";
  io::write_file_atomically((dir / "summary.json").string(), [&](std::ostream& os) { os << text; });
  return out;
}

void print_followup_table(std::ostream& os, const FollowupJobResult& r, LabelConvention convention) {
  os << "  bone        status  reg rmse mm  rot deg  shift mm  hausdorff mm  min dist mm  tex diff max  sites  "
        "site mm2  RAMRIS est.\n";
  for (const auto& b : r.result.bones) {
    double area = 0;
    for (const auto& s : b.sites) area += s.area_mm2;
    char line[400];
    std::snprintf(line, sizeof line, "  %-11s %-7s %11.3f %8.2f %9.2f %13.3f %12.3f %13.3f %6zu %9.1f %12d%s\n",
                  label_stem(b.label, convention).c_str(), b.status == "ok" ? "ok" : "failed", b.registration.rmse_mm,
                  rotation_angle_deg(b.transform.rotation), b.centroid_shift_mm,
                  b.hausdorff.symmetric_mm, b.distance.min_mm, b.max_tex_diff, b.sites.size(), area,
                  b.ramris_estimate, b.status == "ok" ? "" : ("  (" + b.status + ")").c_str());
    os << line;
  }
}

}  // namespace osteomap::cli

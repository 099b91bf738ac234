// The commands' jobs: files → checks → library → report.
#include "osteomap/io/jobs.h"

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>

#include "internal/concurrent.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/cases.h"
#include "osteomap/io/label_folder.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/output_folder.h"

namespace osteomap::io {

namespace fs = std::filesystem;

namespace {

void say(const Progress& p, const std::string& line) {
  if (p) p(line);
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ",") + x;
  return s;
}
std::string join(const std::vector<int>& v) {
  std::string s;
  for (int x : v) s += (s.empty() ? "" : ",") + std::to_string(x);
  return s;
}

//! The report's provenance source: the record as it stands when summary.json is written, kept in `out`.
ProvenanceSource provenance_into(const RunRecorder& rec, Provenance& out) {
  return [&rec, &out] {
    out = rec.snapshot();
    return out;
  };
}

//! Re-raises an error whose input is one of a function's documented roles (or starts with "<role>: ") with
//! the role replaced by the file behind it; other errors propagate unchanged.
[[noreturn]] void reraise_with_files(const Error& e, const std::map<std::string, std::string>& role_to_path) {
  const std::string& in = e.input();
  for (const auto& [role, path] : role_to_path) {
    if (in == role) e.reraise_as(path);
    if (in.rfind(role + ": ", 0) == 0) e.reraise_as(path + in.substr(role.size()));
  }
  throw;
}

}  // namespace

ImageVolume read_image_normalised(const std::string& path, const std::string& how) {
  if (how != "none" && how != "minmax" && how != "percentile")
    throw InvalidOption("unknown normalisation '" + how + "' (one of none, minmax or percentile)",
                        "normalize");
  ImageVolume img = read_image(path);
  if (how == "none") return img;
  NormalizeOptions no;
  no.method = how == "minmax" ? NormalizeOptions::Method::MinMax : NormalizeOptions::Method::Percentile;
  try {
    return normalize_intensities(img, no);
  } catch (const InvalidInput& e) {
    e.reraise_within(path);
  }
}

//! read_labels, then refuses a volume that is not a label mask (an image given as --labels).
LabelVolume read_label_mask(const std::string& path, std::vector<std::string>* warnings) {
  LabelVolume labels;
  if (fs::is_directory(path)) {
    LabelFolderInfo fi;
    labels = read_label_folder(path, &fi);
    if (warnings) warnings->insert(warnings->end(), fi.warnings.begin(), fi.warnings.end());
  } else {
    labels = read_labels(path);
  }
  try {
    require_label_map(labels);
  } catch (const InvalidInput& e) {
    e.reraise_within(path);
  }
  return labels;
}

//! Every label that touches the border, each contact with `prefix` before it.
void add_truncated(TruncatedLabels& out, const LabelVolume& labels, const std::string& prefix) {
  for (auto& [l, axes] : labels_at_border(labels))
    for (const auto& a : axes) out[l].push_back(prefix + a);
}

MeshJobResult run_mesh_job(const MeshJob& job) {
  RunRecorder rec("mesh", job.invocation);
  rec.job_field("labels_path", job.labels_path);
  rec.job_field("image_path", job.image_path);
  rec.job_field("out_dir", job.out_dir);
  rec.job_field("labels", join(job.extract.labels));
  rec.job_field("convention", to_string(job.report.convention));
  rec.job_field("formats", join(job.report.formats));
  rec.stage("read");
  std::vector<std::string> read_warnings;
  const LabelVolume labels = read_label_mask(job.labels_path, &read_warnings);
  if (!job.image_path.empty()) {
    const ImageVolume image = read_image(job.image_path);
    require_same_grid(image.grid, job.image_path, labels.grid, job.labels_path);
  }
  rec.hash_inputs({{"labels", job.labels_path}, {"image", job.image_path}});
  MeshJobResult out;
  say(job.progress,
      "extracting surfaces from " + job.labels_path + " (" + labels.grid.dims_string() + " voxels)");
  rec.stage("surfaces");
  try {
    out.surfaces = extract_surfaces(labels, job.extract);
  } catch (const InvalidInput& e) {
    e.reraise_within(job.labels_path);
  }
  TruncatedLabels border;
  add_truncated(border, labels, "");
  out.warnings = read_warnings;
  out.warnings.insert(out.warnings.end(), out.surfaces.warnings.begin(), out.surfaces.warnings.end());
  for (const auto& s : out.surfaces.surfaces) {
    if (auto it = border.find(s.label); it != border.end()) out.truncated.insert(*it);
    out.warnings.insert(out.warnings.end(), s.warnings.begin(), s.warnings.end());
  }
  // Everything is computed: only now create the folder and write, each file atomically.
  rec.stage("write");
  OutputFolder folder(job.out_dir, {job.labels_path, job.image_path});
  MeshReportOptions ro = job.report;
  ro.truncated = out.truncated;
  ro.labels_path = job.labels_path;
  ro.image_path = job.image_path;
  ro.extract = job.extract;
  ro.warnings = out.warnings;
  ro.provenance = provenance_into(rec, out.provenance);
  out.files = write_mesh_report(folder.path(), out.surfaces.surfaces, ro);
  folder.commit();
  return out;
}

MeshFileMapping map_mesh_file(const std::string& path, const ImageVolume& image, const MapTextureOptions& map,
                              const std::string* bytes, const Progress& progress) {
  MeshFileMapping out;
  MappedSurface& m = out.surface;
  m.mesh = std::make_shared<Mesh>();
  // The winding test (winding, auto) exists for meshes that are not closed oriented 2-manifolds: read them
  // as triangle soups, orientation repaired. The exact test needs a closed 2-manifold: read strictly. In
  // every mode an inside-out mesh is turned outward and said (the exact parity does not depend on it, the
  // winding number does), and input columns named like osteomap results are renamed.
  const bool soup = map.inside.method != InsideMethod::Exact;
  MeshReadOptions read_options;
  read_options.topology = soup ? MeshReadOptions::Topology::Repair : MeshReadOptions::Topology::Strict;
  read_options.inverted = MeshReadOptions::Inverted::Reorient;
  read_options.rename_reserved_properties = true;
  MeshReadReport read_report;
  try {
    if (bytes)
      read_mesh_bytes(*bytes, path, *m.mesh, read_options, &read_report);
    else
      read_mesh(path, *m.mesh, read_options, &read_report);
  } catch (const InvalidInput& e) {
    if (soup) throw;
    throw InvalidInput(e.message() + " (--inside winding or auto reads such a mesh as a triangle soup)",
                       e.input());
  }
  for (const auto& note : read_report.notes) out.warnings.push_back(path + ": " + note);
  std::int64_t border = 0;
  for (HalfedgeIndex h : m.mesh->halfedges()) border += m.mesh->is_border(h);
  if (border > 0 && soup)
    out.warnings.push_back(
        path + ": an open surface (" + std::to_string(border) +
        " border edges): the bone may be cut, e.g. by the field of view; inside is decided "
        "by the winding number and the bone's means cover the part present only");
  std::string lps_hint;
  if (read_report.space_tag == CoordinateSpace::Unknown) {
    const MirrorCheck mc = check_lps_mirror(*m.mesh, image.grid);
    if (mc.mirror_fits_better()) {
      char b[256];
      std::snprintf(
          b, sizeof b,
          "%s: no SPACE tag, %.0f %% of the vertices lie inside the image as RAS but %.0f %% with x "
          "and y negated: the file was probably written in LPS (3D Slicer's default); add a "
          "'SPACE=LPS' tag or convert it",
          path.c_str(), 100.0 * mc.inside_fraction, 100.0 * mc.mirrored_inside_fraction);
      out.warnings.push_back(b);
      lps_hint = b;
    }
  }
  say(progress, "mapping " + fs::path(path).stem().string() + " (" +
                    std::to_string(m.mesh->number_of_vertices()) + " vertices)");
  try {
    m.texture = map_texture(*m.mesh, image, map);
  } catch (const InvalidInput& e) {
    if (lps_hint.empty()) e.reraise_within(path);
    throw InvalidInput(e.message() + "; " + lps_hint, path);
  } catch (const Error& e) {
    e.reraise_within(path);
  }
  for (const auto& w : m.texture.warnings) out.warnings.push_back(path + ": " + w);
  m.stats.vertices = std::int64_t(m.mesh->number_of_vertices());
  m.stats.faces = std::int64_t(m.mesh->number_of_faces());
  return out;
}

MapJobResult run_map_job(const MapJob& job) {
  if (job.labels_path.empty() == job.mesh_path.empty())
    throw InvalidOption("map needs either a label mask or a mesh (not both)", "labels");
  RunRecorder rec("map", job.invocation);
  rec.job_field("image_path", job.image_path);
  rec.job_field("labels_path", job.labels_path);
  rec.job_field("mesh_path", job.mesh_path);
  rec.job_field("normalize", job.normalize);
  rec.job_field("out_dir", job.out_dir);
  rec.job_field("labels", join(job.options.extract.labels));
  rec.job_field("convention", to_string(job.report.convention));
  rec.job_field("formats", join(job.report.formats));
  rec.stage("read");
  // The image and the mask are read side by side (internal/concurrent.h); a --mesh is read in "texture".
  ImageVolume image;
  LabelVolume labels;
  std::vector<std::string> read_warnings;
  internal::run_both([&] { image = read_image_normalised(job.image_path, job.normalize); },
                     [&] {
                       if (!job.labels_path.empty())
                         labels = read_label_mask(job.labels_path, &read_warnings);
                     });
  MapJobResult out;
  MapReportOptions ro;
  ro.mesh = job.report;
  ro.inputs = {job.image_path, job.labels_path, job.mesh_path, job.normalize};
  ro.options = job.options;
  if (!job.mesh_path.empty()) {
    rec.hash_inputs({{"image", job.image_path}, {"mesh", job.mesh_path}});
    rec.stage("texture");  // reading the mesh file and mapping it
    MeshFileMapping m = map_mesh_file(job.mesh_path, image, job.options.map, nullptr, job.progress);
    out.mesh_stem = fs::path(job.mesh_path).stem().string();
    out.warnings = std::move(m.warnings);
    out.result.surfaces.push_back(std::move(m.surface));
    ro.mesh_stem = out.mesh_stem;
  } else {
    require_same_grid(image.grid, job.image_path, labels.grid, job.labels_path);
    rec.hash_inputs({{"image", job.image_path}, {"labels", job.labels_path}});
    MapSurfacesOptions o = job.options;
    o.labels_input = job.labels_path;
    // map_label_surfaces extracts every surface, then maps the bones one by one, each announced through
    // `progress`: the first announcement ends the "surfaces" stage.
    bool mapping = false;
    o.progress = [&](const std::string& line) {
      if (!mapping) rec.stage("texture");
      mapping = true;
      say(job.progress, line);
    };
    say(job.progress,
        "extracting surfaces from " + job.labels_path + " (" + labels.grid.dims_string() + " voxels)");
    rec.stage("surfaces");
    out.result = map_label_surfaces(image, labels, o);
    out.warnings = read_warnings;
    out.warnings.insert(out.warnings.end(), out.result.warnings.begin(), out.result.warnings.end());
    for (const auto& s : out.result.surfaces) {
      out.warnings.insert(out.warnings.end(), s.warnings.begin(), s.warnings.end());
      for (const auto& w : s.texture.warnings)
        out.warnings.push_back(label_stem(s.label, job.report.convention) + ": " + w);
    }
  }
  // All inputs were good and everything is computed: write.
  rec.stage("write");
  ro.warnings = out.warnings;
  ro.provenance = provenance_into(rec, out.provenance);
  OutputFolder folder(job.out_dir, {job.image_path, job.labels_path, job.mesh_path});
  out.files = write_map_report(folder.path(), out.result, ro);
  folder.commit();
  return out;
}

SpineJobResult run_spine_job(const SpineJob& job) {
  RunRecorder rec("spine", job.invocation);
  rec.job_field("cases", std::to_string(job.cases.size()));
  rec.job_field("assume_direction", job.assume_direction);
  rec.job_field("out_dir", job.out_dir);
  rec.job_field("formats", join(job.formats));
  rec.job_field("plots", job.plots ? "true" : "false");
  SpineDatasetOptions o = job.options;
  o.fail_fast = job.cases.size() == 1;
  // One case: its loading is the "read" stage, then its analysis. Several cases run in parallel (each read,
  // then analysed), so their stages overlap and are timed as one.
  const bool one_case = job.cases.size() == 1;
  rec.stage(one_case ? "read" : "read_surfaces_texture_regions");
  o.on_case_loaded = [&job, &rec, one_case](const SpineCase& c, const SpineCaseData& d) {
    if (one_case) rec.stage("surfaces");
    say(job.progress, "spine " + c.subject + ": " + d.labels.grid.dims_string() + " voxels, " +
                          std::to_string(d.centroids_mm.size()) + " centroids from file");
  };
  // One line per vertebra (from the worker thread of its case); with one case, the first one ends the
  // "surfaces" stage (analyse_spine announces each vertebra once every surface is extracted).
  auto vertebrae_begun = std::make_shared<std::atomic<bool>>(false);
  o.spine.progress = [&job, &rec, one_case, vertebrae_begun](const std::string& line) {
    if (one_case && !vertebrae_begun->exchange(true)) rec.stage("texture_regions");
    say(job.progress, "spine " + line);
  };
  std::vector<SpineCase> cases;
  for (const auto& f : job.cases) cases.push_back(spine_case(f, o.spine.convention, job.assume_direction));
  SpineJobResult out;
  out.result = analyse_spine_dataset(cases, o);
  SpineReportOptions ro;
  ro.cases = job.cases;
  ro.formats = job.formats;
  ro.plots = job.plots;
  ro.options = job.options;
  std::vector<std::string> inputs;
  std::vector<std::pair<std::string, std::string>> roles;
  for (const auto& c : job.cases) {
    inputs.insert(inputs.end(), {c.image, c.labels, c.centroids});
    const std::string who = job.cases.size() == 1 ? "" : c.subject + " ";
    roles.insert(roles.end(),
                 {{who + "image", c.image}, {who + "labels", c.labels}, {who + "centroids", c.centroids}});
  }
  rec.hash_inputs(roles);
  rec.stage("write");
  ro.provenance = provenance_into(rec, out.provenance);
  OutputFolder folder(job.out_dir, inputs);
  out.files = write_spine_report(folder.path(), out.result, ro);
  folder.commit();
  return out;
}

FollowupJobResult run_followup_job(const FollowupJob& job) {
  RunRecorder rec("followup", job.invocation);
  rec.job_field("baseline_image", job.baseline_image);
  rec.job_field("baseline_labels", job.baseline_labels);
  rec.job_field("followup_image", job.followup_image);
  rec.job_field("followup_labels", job.followup_labels);
  rec.job_field("normalize", job.normalize);
  rec.job_field("out_dir", job.out_dir);
  rec.job_field("labels", join(job.options.only));
  rec.job_field("convention", to_string(job.convention));
  rec.job_field("formats", join(job.formats));
  rec.stage("read");
  // Each exam's image and mask side by side (internal/concurrent.h); errors in the order of the inputs.
  ImageVolume bi, fi;
  LabelVolume bl, fl;
  internal::run_both([&] { bi = read_image_normalised(job.baseline_image, job.normalize); },
                     [&] { bl = read_label_mask(job.baseline_labels); });
  require_same_grid(bi.grid, job.baseline_image, bl.grid, job.baseline_labels);
  internal::run_both([&] { fi = read_image_normalised(job.followup_image, job.normalize); },
                     [&] { fl = read_label_mask(job.followup_labels); });
  require_same_grid(fi.grid, job.followup_image, fl.grid, job.followup_labels);
  rec.hash_inputs({{"baseline_image", job.baseline_image},
                   {"baseline_labels", job.baseline_labels},
                   {"followup_image", job.followup_image},
                   {"followup_labels", job.followup_labels}});
  say(job.progress,
      "follow-up: " + bl.grid.dims_string() + " baseline and " + fl.grid.dims_string() + " follow-up voxels");
  FollowupJobResult out;
  rec.stage("surfaces");
  FollowupOptions fo = job.options;
  // One line per bone; the first one ends the "surfaces" stage (analyse_followup announces each bone once
  // every surface of both exams is extracted).
  fo.on_bone = [&](int label, std::size_t i, std::size_t n) {
    if (i == 1) rec.stage("registration_texture");
    say(job.progress, "follow-up " + label_stem(label, job.convention) + " (" + std::to_string(i) + "/" +
                          std::to_string(n) + ")");
  };
  try {
    out.result = analyse_followup(bi, bl, fi, fl, fo);
  } catch (const Error& e) {
    reraise_with_files(e, {{"baseline_image", job.baseline_image},
                           {"baseline_labels", job.baseline_labels},
                           {"followup_image", job.followup_image},
                           {"followup_labels", job.followup_labels}});
  }
  FollowupReportOptions ro;
  ro.baseline_image = job.baseline_image;
  ro.baseline_labels = job.baseline_labels;
  ro.followup_image = job.followup_image;
  ro.followup_labels = job.followup_labels;
  ro.normalize = job.normalize;
  ro.convention = job.convention;
  ro.formats = job.formats;
  ro.options = job.options;
  {
    TruncatedLabels border;
    add_truncated(border, bl, "baseline ");
    add_truncated(border, fl, "follow-up ");
    for (const auto& b : out.result.bones)
      if (auto it = border.find(b.label); it != border.end()) out.truncated.insert(*it);
    ro.truncated = out.truncated;
  }
  rec.stage("write");
  ro.provenance = provenance_into(rec, out.provenance);
  OutputFolder folder(job.out_dir,
                      {job.baseline_image, job.baseline_labels, job.followup_image, job.followup_labels});
  out.files = write_followup_report(folder.path(), out.result, ro);
  folder.commit();
  return out;
}

}  // namespace osteomap::io

// Reports of `osteomap mesh` and `osteomap map`: meshes, meshes.csv, texture.csv, summary.json.
#include <filesystem>

#include "internal/provenance_json.h"
#include "internal/report_table.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/reports.h"

namespace osteomap::io {

namespace fs = std::filesystem;
using namespace internal;

std::vector<std::string> parse_mesh_formats(const std::string& list) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= list.size()) {
    const auto end = std::min(list.find(',', start), list.size());
    const std::string f = list.substr(start, end - start);
    if (f != "ply" && f != "vtk" && f != "off" && f != "obj")
      throw InvalidOption("'" + list + "': unknown mesh format '" + f + "' (expected ply, vtk, off or obj)",
                          "formats");
    out.push_back(f);
    start = end + 1;
  }
  return out;
}

namespace {

//! Adds the files of one mesh in every format (dir/stem.ext) to `out`, their names relative to dir to
//! `names`; write_meshes writes them all at once.
void add_mesh_files(const std::string& dir, const std::string& stem, const Mesh& mesh,
                    const std::vector<std::string>& formats, std::vector<MeshFile>& out,
                    std::vector<std::string>& names) {
  for (const auto& ext : formats) {
    const std::string file = stem + "." + ext;
    out.push_back({(fs::path(dir) / file).string(), &mesh});
    names.push_back(file);
  }
}

//! meshes.csv of a list of surfaces.
struct SurfaceRow {
  int label;
  double iso_level;
  const SurfaceStats* stats;
  const std::vector<std::string>* warnings;
};

std::string join_warnings(const std::vector<std::string>& w) {
  std::string out;
  for (const auto& x : w) out += (out.empty() ? "" : "; ") + x;
  return out;
}

ReportTable<SurfaceRow> surface_table(const MeshReportOptions& o) {
  ReportTable<SurfaceRow> t;
  t.add("label", [](const SurfaceRow& r) { return integer(r.label); })
      .add("name", [&o](const SurfaceRow& r) { return text(label_name(r.label, o.convention).value_or("")); })
      .add("file",
           [&o](const SurfaceRow& r) {
             std::string joined;
             for (const auto& ext : o.formats)
               joined += (joined.empty() ? "" : ";") + label_stem(r.label, o.convention) + "." + ext;
             return text(joined);
           })
      .add("vertices", [](const SurfaceRow& r) { return integer(r.stats->vertices); })
      .add("faces", [](const SurfaceRow& r) { return integer(r.stats->faces); })
      .add("area_mm2", [](const SurfaceRow& r) { return real(r.stats->area_mm2, 2); })
      .add("volume_mm3", [](const SurfaceRow& r) { return real(r.stats->volume_mm3, 2); })
      .add("voxel_volume_mm3", [](const SurfaceRow& r) { return real(r.stats->voxel_volume_mm3, 2); })
      .add("volume_diff_pct",
           [](const SurfaceRow& r) {
             const auto& s = *r.stats;
             return real(100.0 * (s.volume_mm3 - s.voxel_volume_mm3) / s.voxel_volume_mm3, 3);
           })
      .add("voxels", [](const SurfaceRow& r) { return integer(r.stats->voxels); })
      .add("components", [](const SurfaceRow& r) { return integer(r.stats->components); })
      .add("genus", [](const SurfaceRow& r) { return integer(r.stats->genus); })
      .add("iso_level", [](const SurfaceRow& r) { return real(r.iso_level, 4); })
      .add("truncated_at",
           [&o](const SurfaceRow& r) {
             const auto it = o.truncated.find(r.label);
             return text(it == o.truncated.end() ? "" : join_border_axes(it->second));
           })
      .add("warnings",
           [](const SurfaceRow& r) { return text(r.warnings ? join_warnings(*r.warnings) : ""); });
  return t;
}

//! texture.csv: one row per bone and criterion.
struct TextureRow {
  std::string stem;
  int label;
  const MapTextureResult* result;
  const CriterionStats* stats;
};

ReportTable<TextureRow> texture_table(LabelConvention conv) {
  ReportTable<TextureRow> t;
  t.add("bone", [](const TextureRow& r) { return text(r.stem); })
      .add("label", [](const TextureRow& r) { return integer(r.label); })
      .add("name",
           [conv](const TextureRow& r) {
             return text(r.label ? label_name(r.label, conv).value_or("") : std::string());
           })
      .add("criterion", [](const TextureRow& r) { return text(to_string(r.stats->criterion)); })
      .add("vertices", [](const TextureRow& r) { return integer(r.result->vertices); })
      .add("valid", [](const TextureRow& r) { return integer(r.stats->valid); })
      .add("missing", [](const TextureRow& r) { return integer(r.stats->missing); })
      .add("mean", [](const TextureRow& r) { return real(r.stats->mean, 2); })
      .add("median", [](const TextureRow& r) { return real(r.stats->median, 2); })
      .add("std", [](const TextureRow& r) { return real(r.stats->std, 2); })
      .add("p5", [](const TextureRow& r) { return real(r.stats->p5, 2); })
      .add("p95", [](const TextureRow& r) { return real(r.stats->p95, 2); })
      .add("outside_volume", [](const TextureRow& r) { return integer(r.result->vertices_outside_volume); })
      .add("inside_method", [](const TextureRow& r) { return text(to_string(r.result->inside_method)); })
      .add("inside_reason", [](const TextureRow& r) { return text(r.result->inside_reason); })
      .add("euclidean_tie_rate", [](const TextureRow& r) { return real(r.result->euclidean_tie_rate, 4); })
      .add("boundary_offset_vox", [](const TextureRow& r) { return real(r.result->boundary_offset_vox, 3); })
      .add("warnings", [](const TextureRow& r) { return text(join_warnings(r.result->warnings)); });
  return t;
}

}  // namespace

std::vector<std::string> write_mesh_report(const std::string& dir, const std::vector<LabelSurface>& surfaces,
                                           const MeshReportOptions& options) {
  ensure_directory(dir);
  std::vector<std::string> files;
  std::vector<SurfaceRow> rows;
  std::vector<MeshFile> meshes;
  for (const auto& s : surfaces) {
    add_mesh_files(dir, label_stem(s.label, options.convention), *s.mesh, options.formats, meshes, files);
    rows.push_back({s.label, s.iso_level, &s.stats, &s.warnings});
  }
  write_meshes(meshes);
  const auto table = surface_table(options);
  table.csv(rows).write((fs::path(dir) / "meshes.csv").string());
  files.push_back("meshes.csv");

  const ExtractSurfacesOptions& e = options.extract;
  ojson summary = ojson::object();
  summary["units"] = "world millimetres (NIfTI scanner frame)";
  summary["inputs"] = {{"labels", options.labels_path}, {"image", options.image_path}};
  summary["options"] = {{"labels", e.labels},
                        {"sigma_vox", e.smoothing_sigma_vox},
                        {"preserve_volume", e.preserve_volume},
                        {"largest_component", e.largest_component_only},
                        {"fill_cavities", e.fill_cavities},
                        {"decimate_ratio", e.decimate_ratio},
                        {"remesh_edge_mm", e.remesh_edge_mm},
                        {"convention", to_string(options.convention)},
                        {"formats", options.formats}};
  summary["warnings"] = options.warnings;
  summary["surfaces"] = table.json(rows);
  files.push_back("summary.json");
  summary["files"] = files;
  if (options.provenance) summary["provenance"] = provenance_json(options.provenance());
  write_json((fs::path(dir) / "summary.json").string(), summary);
  return files;
}

std::vector<std::string> write_map_report(const std::string& dir, const MapSurfacesResult& result,
                                          const MapReportOptions& options) {
  ensure_directory(dir);
  const LabelConvention conv = options.mesh.convention;
  auto stem_of = [&](const MappedSurface& s) {
    return s.label == 0 && !options.mesh_stem.empty() ? options.mesh_stem : label_stem(s.label, conv);
  };
  std::vector<std::string> files;
  std::vector<SurfaceRow> surfaces;
  std::vector<TextureRow> texture;
  std::vector<MeshFile> meshes;
  for (const auto& s : result.surfaces) {
    add_mesh_files(dir, stem_of(s), *s.mesh, options.mesh.formats, meshes, files);
    if (options.mesh_stem.empty()) surfaces.push_back({s.label, s.iso_level, &s.stats, &s.warnings});
    for (const auto& st : s.texture.stats) texture.push_back({stem_of(s), s.label, &s.texture, &st});
  }
  write_meshes(meshes);
  if (options.mesh_stem.empty()) {
    surface_table(options.mesh).csv(surfaces).write((fs::path(dir) / "meshes.csv").string());
    files.push_back("meshes.csv");
  }
  const auto tt = texture_table(conv);
  tt.csv(texture).write((fs::path(dir) / "texture.csv").string());
  files.push_back("texture.csv");

  const MapTextureOptions& mo = options.options.map;
  ojson summary = ojson::object();
  summary["units"] =
      "world millimetres (NIfTI scanner frame); grey levels as stored in the image (HU for CT)";
  summary["inputs"] = {
      {"image", options.inputs.image}, {"labels", options.inputs.labels}, {"mesh", options.inputs.mesh}};
  summary["warnings"] = options.warnings;
  ojson criteria = ojson::array();
  for (MapCriterion c : mo.criteria) criteria.push_back(to_string(c));
  summary["options"] = {{"criteria", criteria},
                        {"inside", to_string(mo.inside.method)},
                        {"search_radius_mm", mo.search_radius_mm},
                        {"trilinear_euclidean", mo.trilinear_euclidean},
                        {"euclidean_ties", to_string(mo.euclidean_ties)},
                        {"tie_rate_warning", mo.tie_rate_warning},
                        {"boundary_check", mo.boundary_check},
                        {"boundary_warn_vox", mo.boundary.warn_vox},
                        {"deep_offset_mm", mo.deep_offset_mm},
                        {"largest_component", options.options.extract.largest_component_only},
                        {"fill_cavities", options.options.extract.fill_cavities},
                        {"normal_depth_mm", {mo.normal.depth_min_mm, mo.normal.depth_max_mm}},
                        {"normal_step_mm", mo.normal.step_mm},
                        {"normalize", options.inputs.normalize},
                        {"convention", to_string(conv)}};
  if (options.mesh_stem.empty()) summary["surfaces"] = surface_table(options.mesh).json(surfaces);
  summary["texture"] = tt.json(texture);
  files.push_back("summary.json");
  summary["files"] = files;
  if (options.provenance) summary["provenance"] = provenance_json(options.provenance());
  write_json((fs::path(dir) / "summary.json").string(), summary);
  return files;
}

namespace internal {

void write_json(const std::string& path, const ojson& j) {
  // Invalid UTF-8 (e.g. in a file name) is replaced rather than thrown half-way through a report.
  const std::string text = j.dump(2, ' ', false, ojson::error_handler_t::replace) + "\n";
  write_file_atomically(path, [&](std::ostream& os) { os << text; });
}

const char* error_type(const Error& e) {
  if (dynamic_cast<const InvalidOption*>(&e)) return "InvalidOption";
  if (dynamic_cast<const InvalidInput*>(&e)) return "InvalidInput";
  if (dynamic_cast<const IoError*>(&e)) return "IoError";
  if (dynamic_cast<const TopologyError*>(&e)) return "TopologyError";
  if (dynamic_cast<const NotConverged*>(&e)) return "NotConverged";
  return "Error";
}

void write_failure_json(const std::string& dir, ojson inputs, const Error& error, int exit_code) {
  ensure_directory(dir);
  inputs["status"] = "failed";
  inputs["reason"] = error.what();
  inputs["error"] = error_type(error);
  inputs["exit_code"] = exit_code;
  write_json((fs::path(dir) / "failed.json").string(), inputs);
}

}  // namespace internal

}  // namespace osteomap::io

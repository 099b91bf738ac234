// osteomap mesh: label mask → one closed surface per label (world mm) + meshes.csv.
#include <filesystem>
#include <iostream>

#include "commands.h"
#include "common.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/tables.h"

namespace osteomap::cli {

ExtractSurfacesResult extract_job(const MeshJob& job, const LabelVolume& labels) {
  ExtractSurfacesOptions opt = job.extract;
  opt.labels = job.only;
  try {
    progress("extracting surfaces from " + job.labels_path + " (" + labels.grid.dims_string() + " voxels)");
    return extract_surfaces(labels, opt);
  } catch (const InvalidInput& e) {
    throw InvalidInput(job.labels_path + ": " + e.what());
  }
}

std::vector<std::string> write_surface_meshes(const MeshJob& job, const std::string& stem, const Mesh& mesh) {
  std::vector<std::string> files;
  for (const auto& ext : job.formats) {
    const std::string file = stem + "." + ext;
    io::write_mesh((std::filesystem::path(job.out_dir) / file).string(), mesh);
    files.push_back(file);
  }
  return files;
}

std::string write_meshes_csv(const MeshJob& job, const std::vector<LabelSurface>& surfaces) {
  io::CsvTable table({"label", "name", "file", "vertices", "faces", "area_mm2", "volume_mm3", "voxel_volume_mm3",
                      "volume_diff_pct", "voxels", "components", "genus", "iso_level"});
  for (const auto& s : surfaces) {
    std::string joined;
    for (const auto& ext : job.formats) joined += (joined.empty() ? "" : ";") + label_stem(s.label, job.convention) + "." + ext;
    const auto& st = s.stats;
    table.row()
        .add(s.label)
        .add(label_name(s.label, job.convention).value_or(""))
        .add(joined)
        .add(static_cast<long long>(st.vertices))
        .add(static_cast<long long>(st.faces))
        .add(st.area_mm2, 2)
        .add(st.volume_mm3, 2)
        .add(st.voxel_volume_mm3, 2)
        .add(100.0 * (st.volume_mm3 - st.voxel_volume_mm3) / st.voxel_volume_mm3, 3)
        .add(static_cast<long long>(st.voxels))
        .add(st.components)
        .add(st.genus)
        .add(s.iso_level, 4);
  }
  const std::string path = (std::filesystem::path(job.out_dir) / "meshes.csv").string();
  table.write(path);
  return path;
}

MeshJobResult run_mesh_job(const MeshJob& job) {
  const LabelVolume labels = io::read_labels(job.labels_path);
  if (!job.image_path.empty()) {
    const ImageVolume image = io::read_image(job.image_path);
    io::require_same_grid(image.grid, job.image_path, labels.grid, job.labels_path);
  }
  ExtractSurfacesResult res = extract_job(job, labels);
  // Everything is computed: only now create the folder and write, each file atomically.
  io::ensure_directory(job.out_dir);
  for (const auto& s : res.surfaces) write_surface_meshes(job, label_stem(s.label, job.convention), *s.mesh);
  MeshJobResult out;
  out.csv_path = write_meshes_csv(job, res.surfaces);
  out.surfaces = std::move(res.surfaces);
  return out;
}

void add_extract_options(CLI::App& cmd, MeshJob& job) {
  cmd.add_option("--sigma", job.extract.smoothing_sigma_vox,
                 "Gaussian pre-smoothing of the mask, sigma in voxels (0 = none)")
      ->default_val(job.extract.smoothing_sigma_vox)
      ->check(CLI::Range(0.0, 5.0));  // as extract_surfaces requires; else its message would blame the mask file
  cmd.add_flag("--largest-component", job.extract.largest_component_only,
               "Keep only the largest connected component of each label");
  cmd.add_option("--decimate", job.extract.decimate_ratio, "Keep this fraction of the edges (CGAL edge collapse)")
      ->check(CLI::Range(0.001, 1.0));
  cmd.add_option("--remesh", job.extract.remesh_edge_mm, "Isotropic remeshing to this target edge length, mm")
      ->check(CLI::NonNegativeNumber);
  cmd.add_flag("!--no-volume-preservation", job.extract.preserve_volume,
               "Use iso-level 1/2 instead of matching the voxel volume");
}

void add_mesh_command(CLI::App& app) {
  auto job = std::make_shared<MeshJob>();
  auto conv = std::make_shared<std::string>("none");
  auto fmt = std::make_shared<std::string>("ply,vtk");
  auto* cmd = app.add_subcommand("mesh", "Label mask -> one closed, manifold, outward surface per label (world mm)");
  cmd->footer(
      "Writes DIR/<name>.ply and DIR/<name>.vtk per label (L3.ply with a known convention, else label_22.ply)\n"
      "and DIR/meshes.csv (vertices, faces, area mm2, enclosed and voxel volume mm3, components, genus).\n"
      "Examples:\n"
      "  osteomap mesh --labels seg.nii.gz --convention totalseg --out meshes\n"
      "  osteomap mesh --labels mask.nii.gz --only 20,21 --format ply --out meshes\n");
  cmd->add_option("--labels", job->labels_path, "Label mask (NIfTI .nii/.nii.gz)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--image", job->image_path, "Image on the same grid (checked, optional)")->check(CLI::ExistingFile);
  cmd->add_option("--only", job->only, "Labels to extract (comma separated); default: all")->delimiter(',');
  cmd->add_option("--convention", *conv, "Label names: verse, totalseg, wrist (the wrist phantom) or none")
      ->check(CLI::IsMember({"verse", "totalseg", "wrist", "none"}))
      ->default_val("none");
  cmd->add_option("--format", *fmt, "Mesh formats to write: ply, vtk, off, obj (comma separated)")->default_val("ply,vtk");
  cmd->add_option("--out", job->out_dir, "Output folder")->required();
  add_extract_options(*cmd, *job);
  cmd->callback([job, conv, fmt] {
    job->convention = parse_label_convention(*conv);
    job->formats = parse_formats(*fmt);
    const auto r = run_mesh_job(*job);
    std::cout << "wrote " << r.surfaces.size() << " surfaces and " << r.csv_path << "\n";
    for (const auto& s : r.surfaces)
      std::cout << "  " << label_stem(s.label, job->convention) << ": " << s.stats.vertices << " vertices, "
                << s.stats.faces << " faces, volume " << io::format_number(s.stats.volume_mm3, 1) << " mm3 (voxels "
                << io::format_number(s.stats.voxel_volume_mm3, 1) << "), genus " << s.stats.genus << "\n";
  });
}

std::vector<std::string> parse_formats(const std::string& list) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= list.size()) {
    const auto end = std::min(list.find(',', start), list.size());
    const std::string f = list.substr(start, end - start);
    if (f != "ply" && f != "vtk" && f != "off" && f != "obj")
      throw InvalidInput("--format '" + list + "': unknown mesh format '" + f + "' (expected ply, vtk, off or obj)");
    out.push_back(f);
    start = end + 1;
  }
  return out;
}

}  // namespace osteomap::cli

// osteomap mesh: label mask → one closed surface per label (world mm) + meshes.csv.
#include <filesystem>
#include <iostream>

#include "commands.h"
#include "common.h"
#include "osteomap/io/jobs.h"
#include "osteomap/io/label_folder.h"
#include "osteomap/io/tables.h"

namespace osteomap::cli {

void add_mesh_command(CLI::App& app) {
  auto job = std::make_shared<io::MeshJob>();
  auto conv = std::make_shared<std::string>("none");
  auto fmt = std::make_shared<std::string>("ply,vtk");
  auto* cmd =
      app.add_subcommand("mesh", "Label mask -> one closed, manifold, outward surface per label (world mm)");
  cmd->footer(
      "Writes DIR/<name>.ply and DIR/<name>.vtk per label (L3.ply with a known convention, else "
      "label_22.ply)\n"
      "and DIR/meshes.csv (vertices, faces, area mm2, enclosed and voxel volume mm3, components, genus);\n"
      "DIR/summary.json holds the same rows, the options as run and the provenance (inputs' sha256, ...).\n"
      "Examples:\n"
      "  osteomap mesh --labels seg.nii.gz --convention totalseg --out meshes\n"
      "  osteomap mesh --labels mask.nii.gz --only 20,21 --format ply --out meshes\n"
      "  osteomap mesh --labels totalseg_out/ --out meshes   # TotalSegmentator's "
      "segmentations/<class>.nii.gz\n");
  cmd->add_option("--labels", job->labels_path,
                  "Label mask (NIfTI .nii/.nii.gz, or a TotalSegmentator folder of <class>.nii.gz)")
      ->required()
      ->check(CLI::ExistingPath);
  cmd->add_option("--image", job->image_path,
                  "Image on the same grid (NIfTI or DICOM folder; checked, optional)")
      ->check(CLI::ExistingPath);
  cmd->add_option("--only", job->extract.labels, "Labels to extract (comma separated); default: all")
      ->delimiter(',');
  auto* conv_opt =
      cmd->add_option("--convention", *conv,
                      "Label names: verse, totalseg, total_mr, wrist (the wrist phantom) or none "
                      "(a TotalSegmentator folder as --labels: its task by default)")
          ->check(CLI::IsMember(enum_choices<LabelConvention>()))
          ->default_val(*conv);
  cmd->add_option("--format", *fmt, "Mesh formats to write: ply, vtk, off, obj (comma separated)")
      ->default_val(*fmt);
  cmd->add_option("--out", job->out_dir, "Output folder")->required();
  add_extract_options(*cmd, job->extract);
  cmd->callback([job, conv, fmt, cmd, conv_opt] {
    with_flags({{"formats", "--format"}}, [&] {
      io::MeshJob j = *job;
      j.report.convention = parse_label_convention(*conv);
      if (conv_opt->count() == 0 && std::filesystem::is_directory(j.labels_path))
        j.report.convention = io::label_folder_task(j.labels_path);
      j.report.formats = io::parse_mesh_formats(*fmt);
      j.progress = progress_printer();
      j.invocation = invocation(*cmd);
      const auto r = io::run_mesh_job(j);
      std::cout << "wrote " << r.surfaces.surfaces.size() << " surfaces and " << j.out_dir << "/meshes.csv\n";
      for (const auto& s : r.surfaces.surfaces)
        std::cout << "  " << label_stem(s.label, j.report.convention) << ": " << s.stats.vertices
                  << " vertices, " << s.stats.faces << " faces, volume "
                  << io::format_number(s.stats.volume_mm3, 1) << " mm3 (voxels "
                  << io::format_number(s.stats.voxel_volume_mm3, 1) << "), genus " << s.stats.genus << "\n";
      warn_truncated(r.truncated, j.report.convention);
      for (const auto& w : r.warnings) std::cerr << "osteomap: warning: " << w << "\n";
    });
  });
}

}  // namespace osteomap::cli

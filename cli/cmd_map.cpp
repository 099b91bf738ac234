// osteomap map: grey levels of an image mapped onto bone surfaces (euclidean, internal, external, normal).
#include <filesystem>
#include <iostream>

#include "commands.h"
#include "common.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/jobs.h"
#include "osteomap/io/label_folder.h"
#include "osteomap/io/tables.h"

namespace osteomap::cli {

namespace fs = std::filesystem;

void add_map_command(CLI::App& app) {
  struct MapArgs {
    io::MapJob job;
    std::string convention = "none";
    std::string formats = "ply,vtk";
    std::string criteria = "euclidean,internal,external";
    std::string inside = "auto";
    std::string ties = "lowest_index";
    std::string reduce = "mean";
    std::vector<double> normal_depth{0.0, 2.0};
  };
  auto a = std::make_shared<MapArgs>();
  MapTextureOptions& map = a->job.options.map;
  auto* cmd = app.add_subcommand("map", "Map image grey levels onto bone surfaces (world mm)");
  cmd->footer(
      "For every vertex: euclidean = nearest voxel, internal = nearest voxel inside the surface, external =\n"
      "nearest voxel outside it, normal = trilinear samples along the outward normal, internal_deep /\n"
      "external_deep = nearest voxel at least --deep-offset inside / outside (robust to +-1 voxel mask\n"
      "errors). With --inside winding or auto, a --mesh that is not an oriented 2-manifold is read as a\n"
      "triangle soup, its orientation repaired; an inside-out mesh is turned outward (said on stderr and in\n"
      "summary.json warnings). Writes DIR/<bone>.ply\n"
      "and .vtk with v:hu_<criterion>, v:dist_<criterion>_mm, v:voxel_<criterion>, v:map_status,\n"
      "DIR/texture.csv (per bone and criterion: valid/missing vertices, mean, median, std, p5, p95) and\n"
      "DIR/summary.json.\n"
      "Examples:\n"
      "  osteomap map --image ct.nii.gz --labels seg.nii.gz --convention totalseg --out texture\n"
      "  osteomap map --image dicom_series/ --labels segmentations/ --out texture   # DICOM + "
      "TotalSegmentator\n"
      "  osteomap map --image ct.nii.gz --mesh bone.ply --criteria internal,external --out texture\n"
      "  osteomap map --image t1.nii.gz --labels wrist.nii.gz --normalize percentile --criteria normal \\\n"
      "               --normal-depth 0,2 --out texture\n");
  cmd->add_option("--image", a->job.image_path, "Image: NIfTI, or a DICOM series folder (CT in HU or MRI)")
      ->required()
      ->check(CLI::ExistingPath);
  auto* labels = cmd->add_option("--labels", a->job.labels_path,
                                 "Label mask on the image's grid (NIfTI, or a TotalSegmentator folder)")
                     ->check(CLI::ExistingPath);
  auto* mesh = cmd->add_option("--mesh", a->job.mesh_path,
                               "A mesh in world mm (ply, vtk, off, obj, stl) instead of --labels")
                   ->check(CLI::ExistingFile);
  labels->excludes(mesh);
  cmd->add_option("--only", a->job.options.extract.labels, "Labels to map (comma separated); default: all")
      ->delimiter(',');
  auto* conv = cmd->add_option("--convention", a->convention,
                               "Label names: verse, totalseg, total_mr, wrist (the wrist phantom) or none "
                               "(a TotalSegmentator folder as --labels: its task by default)")
                   ->check(CLI::IsMember(enum_choices<LabelConvention>()))
                   ->default_val(a->convention);
  cmd->add_option("--criteria", a->criteria,
                  "euclidean, internal, external, normal, internal_deep, external_deep (comma separated)")
      ->default_val(a->criteria);
  cmd->add_option(
         "--deep-offset", map.deep_offset_mm,
         "internal_deep/external_deep: the voxel must lie this deep inside/outside, mm (0 = one voxel)")
      ->default_val(map.deep_offset_mm)
      ->check(CLI::Range(0.0, 1e3));
  cmd->add_option(
         "--euclidean-ties", a->ties,
         "Euclidean ties (vertex midway between voxel centres): lowest_index, or inside (the voxel inside)")
      ->check(CLI::IsMember({"lowest_index", "inside"}))
      ->default_val(a->ties);
  cmd->add_option("--tie-warning", map.tie_rate_warning,
                  "Warn when the euclidean tie rate exceeds this fraction")
      ->default_val(map.tie_rate_warning)
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--inside", a->inside, "Inside test: auto, exact (closed meshes) or winding")
      ->check(CLI::IsMember({"auto", "exact", "winding"}))
      ->default_val(a->inside);
  cmd->add_option("--radius", map.search_radius_mm, "Search radius for internal/external voxels, mm")
      ->default_val(map.search_radius_mm)
      ->check(CLI::Range(1e-3, 1e3));
  cmd->add_flag("--trilinear", map.trilinear_euclidean, "Euclidean criterion by trilinear interpolation");
  cmd->add_option("--normal-depth", a->normal_depth,
                  "Normal profile depths MIN,MAX in mm (negative = inward)")
      ->delimiter(',')
      ->expected(2);
  cmd->add_option("--normal-step", map.normal.step_mm, "Normal profile sample spacing, mm")
      ->default_val(map.normal.step_mm)
      ->check(CLI::Range(1e-3, 1e3));
  cmd->add_option("--normal-reduce", a->reduce, "Normal profile: mean, max, or at (the value at MIN)")
      ->check(CLI::IsMember({"mean", "max", "at"}))
      ->default_val(a->reduce);
  cmd->add_option("--normalize", a->job.normalize,
                  "Intensity normalisation to [0,1] (MRI): none, minmax, percentile")
      ->check(CLI::IsMember({"none", "minmax", "percentile"}))
      ->default_val(a->job.normalize);
  cmd->add_option("--format", a->formats, "Mesh formats to write: ply, vtk, off, obj")
      ->default_val(a->formats);
  cmd->add_option("--out", a->job.out_dir, "Output folder")->required();
  add_extract_options(*cmd, a->job.options.extract);
  auto report = std::make_shared<bool>(false);
  cmd->add_flag("--report", *report, "Also write DIR/report.html, the interactive report (osteomap report)");
  cmd->callback([a, cmd, conv, report] {
    with_flags({{"formats", "--format"}, {"criteria", "--criteria"}, {"labels", "--labels"}}, [&] {
      if (a->job.labels_path.empty() && a->job.mesh_path.empty())
        throw InvalidInput("map needs --labels or --mesh");
      io::MapJob job = a->job;
      job.report.convention = parse_label_convention(a->convention);
      if (conv->count() == 0 && fs::is_directory(job.labels_path))
        job.report.convention = io::label_folder_task(job.labels_path);
      job.report.formats = io::parse_mesh_formats(a->formats);
      job.options.convention = job.report.convention;
      MapTextureOptions& opt = job.options.map;
      opt.criteria = parse_criteria(a->criteria);
      opt.inside.method = parse_inside_method(a->inside);
      opt.euclidean_ties = parse_euclidean_ties(a->ties);
      opt.normal.depth_min_mm = a->normal_depth.at(0);
      opt.normal.depth_max_mm = a->normal_depth.at(1);
      if (!(opt.normal.depth_min_mm <= opt.normal.depth_max_mm))
        throw InvalidInput("--normal-depth: MIN must not exceed MAX (got " +
                           io::format_number(opt.normal.depth_min_mm, 2) + "," +
                           io::format_number(opt.normal.depth_max_mm, 2) + ")");
      opt.normal.reduce = a->reduce == "max"  ? NormalProfileOptions::Reduce::Max
                          : a->reduce == "at" ? NormalProfileOptions::Reduce::At
                                              : NormalProfileOptions::Reduce::Mean;
      job.progress = progress_printer();
      job.invocation = invocation(*cmd);
      const io::MapJobResult r = io::run_map_job(job);
      for (const auto& w : r.warnings) std::cerr << "osteomap: warning: " << w << "\n";
      const std::string csv = (fs::path(job.out_dir) / "texture.csv").string();
      std::cout << "mapped " << r.result.surfaces.size() << " surface(s); wrote " << csv << "\n";
      for (const auto& s : r.result.surfaces) {
        const std::string stem = s.label == 0 ? r.mesh_stem : label_stem(s.label, job.report.convention);
        std::cout << "  " << stem << " (" << s.texture.vertices << " vertices, inside test "
                  << to_string(s.texture.inside_method) << ": " << s.texture.inside_reason << ")";
        for (const auto& st : s.texture.stats)
          std::cout << "  " << to_string(st.criterion) << " " << io::format_number(st.mean, 1);
        std::cout << "\n";
      }
      if (*report) write_report_for(job.out_dir);
    });
  });
}

}  // namespace osteomap::cli

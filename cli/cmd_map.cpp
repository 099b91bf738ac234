// osteomap map: grey levels of an image mapped onto bone surfaces (euclidean, internal, external, normal).
#include <filesystem>
#include <iostream>

#include "commands.h"
#include "common.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/tables.h"

namespace osteomap::cli {

namespace fs = std::filesystem;

namespace {

struct MapArgs {
  MeshJob mesh;             // --labels (surfaces extracted) …
  std::string mesh_path;    // … or --mesh (a surface from the user's pipeline, world mm)
  std::string criteria = "euclidean,internal,external";
  std::string inside = "auto";
  std::string normalize = "none";
  std::string reduce = "mean";
  std::vector<double> normal_depth{0.0, 2.0};
  MapTextureOptions map;
};

}  // namespace

void write_texture_csv(const std::string& path, const std::vector<MappedBone>& bones, LabelConvention conv) {
  io::CsvTable t({"bone", "label", "name", "criterion", "vertices", "valid", "missing", "mean", "median", "std", "p5",
                  "p95", "outside_volume", "inside_method", "inside_reason"});
  for (const auto& b : bones)
    for (const auto& s : b.result.stats)
      t.row()
          .add(b.stem)
          .add(b.label)
          .add(b.label ? label_name(b.label, conv).value_or("") : std::string())
          .add(to_string(s.criterion))
          .add(static_cast<long long>(b.result.vertices))
          .add(static_cast<long long>(s.valid))
          .add(static_cast<long long>(s.missing))
          .add(s.mean, 2)
          .add(s.median, 2)
          .add(s.std, 2)
          .add(s.p5, 2)
          .add(s.p95, 2)
          .add(static_cast<long long>(b.result.vertices_outside_volume))
          .add(to_string(b.result.inside_method))
          .add(b.result.inside_reason);
  t.write(path);
}

ImageVolume read_image_normalised(const std::string& path, const std::string& how) {
  ImageVolume img = io::read_image(path);
  if (how == "none") return img;
  NormalizeOptions no;
  no.method = how == "minmax" ? NormalizeOptions::Method::MinMax : NormalizeOptions::Method::Percentile;
  try {
    return normalize_intensities(img, no);
  } catch (const InvalidInput& e) {
    throw InvalidInput(path + ": " + e.what());
  }
}

void add_map_command(CLI::App& app) {
  auto a = std::make_shared<MapArgs>();
  auto conv = std::make_shared<std::string>("none");
  auto fmt = std::make_shared<std::string>("ply,vtk");
  auto* cmd = app.add_subcommand("map", "Map image grey levels onto bone surfaces (world mm)");
  cmd->footer(
      "For every vertex: euclidean = nearest voxel, internal = nearest voxel inside the surface, external =\n"
      "nearest voxel outside it, normal = trilinear samples along the outward normal. Writes DIR/<bone>.ply\n"
      "and .vtk with v:hu_<criterion>, v:dist_<criterion>_mm, v:voxel_<criterion>, v:map_status, and\n"
      "DIR/texture.csv (per bone and criterion: valid/missing vertices, mean, median, std, p5, p95).\n"
      "Examples:\n"
      "  osteomap map --image ct.nii.gz --labels seg.nii.gz --convention totalseg --out texture\n"
      "  osteomap map --image ct.nii.gz --mesh bone.ply --criteria internal,external --out texture\n"
      "  osteomap map --image t1.nii.gz --labels wrist.nii.gz --normalize percentile --criteria normal \\\n"
      "               --normal-depth 0,2 --out texture\n");
  cmd->add_option("--image", a->mesh.image_path, "Image (NIfTI; CT in HU or MRI)")->required()->check(CLI::ExistingFile);
  auto* labels = cmd->add_option("--labels", a->mesh.labels_path, "Label mask on the image's grid")->check(CLI::ExistingFile);
  auto* mesh = cmd->add_option("--mesh", a->mesh_path, "A mesh in world mm (ply, vtk, off, obj, stl) instead of --labels")
                   ->check(CLI::ExistingFile);
  labels->excludes(mesh);
  cmd->add_option("--only", a->mesh.only, "Labels to map (comma separated); default: all")->delimiter(',');
  cmd->add_option("--convention", *conv, "Label names: verse, totalseg, wrist (the wrist phantom) or none")
      ->check(CLI::IsMember({"verse", "totalseg", "wrist", "none"}))
      ->default_val("none");
  cmd->add_option("--criteria", a->criteria, "euclidean, internal, external, normal (comma separated)")
      ->default_val(a->criteria);
  cmd->add_option("--inside", a->inside, "Inside test: auto, exact (closed meshes) or winding")
      ->check(CLI::IsMember({"auto", "exact", "winding"}))
      ->default_val(a->inside);
  cmd->add_option("--radius", a->map.search_radius_mm, "Search radius for internal/external voxels, mm")
      ->default_val(a->map.search_radius_mm)
      ->check(CLI::Range(1e-3, 1e3));
  cmd->add_flag("--trilinear", a->map.trilinear_euclidean, "Euclidean criterion by trilinear interpolation");
  cmd->add_option("--normal-depth", a->normal_depth, "Normal profile depths MIN,MAX in mm (negative = inward)")
      ->delimiter(',')
      ->expected(2);
  cmd->add_option("--normal-step", a->map.normal.step_mm, "Normal profile sample spacing, mm")
      ->default_val(a->map.normal.step_mm)
      ->check(CLI::Range(1e-3, 1e3));
  cmd->add_option("--normal-reduce", a->reduce, "Normal profile: mean, max, or at (the value at MIN)")
      ->check(CLI::IsMember({"mean", "max", "at"}))
      ->default_val(a->reduce);
  cmd->add_option("--normalize", a->normalize, "Intensity normalisation to [0,1] (MRI): none, minmax, percentile")
      ->check(CLI::IsMember({"none", "minmax", "percentile"}))
      ->default_val(a->normalize);
  cmd->add_option("--format", *fmt, "Mesh formats to write: ply, vtk, off, obj")->default_val("ply,vtk");
  cmd->add_option("--out", a->mesh.out_dir, "Output folder")->required();
  add_extract_options(*cmd, a->mesh);
  cmd->callback([a, conv, fmt] {
    if (a->mesh.labels_path.empty() && a->mesh_path.empty()) throw InvalidInput("map needs --labels or --mesh");
    a->mesh.convention = parse_label_convention(*conv);
    a->mesh.formats = parse_formats(*fmt);
    MapTextureOptions opt = a->map;
    opt.criteria = parse_criteria(a->criteria);
    opt.inside.method = parse_inside_method(a->inside);
    opt.normal.depth_min_mm = a->normal_depth.at(0);
    opt.normal.depth_max_mm = a->normal_depth.at(1);
    if (!(opt.normal.depth_min_mm <= opt.normal.depth_max_mm))
      throw InvalidInput("--normal-depth: MIN must not exceed MAX (got " + io::format_number(opt.normal.depth_min_mm, 2) +
                         "," + io::format_number(opt.normal.depth_max_mm, 2) + ")");
    opt.normal.reduce = a->reduce == "max"  ? NormalProfileOptions::Reduce::Max
                        : a->reduce == "at" ? NormalProfileOptions::Reduce::At
                                            : NormalProfileOptions::Reduce::Mean;
    const auto& job = a->mesh;
    const ImageVolume image = read_image_normalised(job.image_path, a->normalize);
    std::vector<MappedBone> bones;
    std::vector<LabelSurface> surfaces;
    if (!a->mesh_path.empty()) {
      MappedBone b;
      b.stem = fs::path(a->mesh_path).stem().string();
      b.mesh = std::make_shared<Mesh>();
      io::read_mesh(a->mesh_path, *b.mesh);
      bones.push_back(std::move(b));
    } else {
      const LabelVolume labels = io::read_labels(job.labels_path);
      io::require_same_grid(image.grid, job.image_path, labels.grid, job.labels_path);
      surfaces = extract_job(job, labels).surfaces;
      // Our own surfaces are closed and free of self-intersections by construction: auto need not test it.
      opt.inside.check_self_intersections = false;
      for (const auto& s : surfaces) bones.push_back({label_stem(s.label, job.convention), s.label, s.mesh, {}});
    }
    for (auto& b : bones) {
      progress("mapping " + b.stem + " (" + std::to_string(b.mesh->number_of_vertices()) + " vertices)");
      try {
        b.result = map_texture(*b.mesh, image, opt);
      } catch (const Error& e) {
        const std::string where = a->mesh_path.empty() ? b.stem : a->mesh_path;
        if (dynamic_cast<const TopologyError*>(&e)) throw TopologyError(where + ": " + e.what());
        throw InvalidInput(where + ": " + e.what());
      }
    }
    // All inputs were good and everything is computed: write.
    io::ensure_directory(job.out_dir);
    for (const auto& b : bones) write_surface_meshes(job, b.stem, *b.mesh);
    if (!surfaces.empty()) write_meshes_csv(job, surfaces);
    const std::string csv = (fs::path(job.out_dir) / "texture.csv").string();
    write_texture_csv(csv, bones, job.convention);
    std::cout << "mapped " << bones.size() << " surface(s); wrote " << csv << "\n";
    for (const auto& b : bones) {
      std::cout << "  " << b.stem << " (" << b.result.vertices << " vertices, inside test "
                << to_string(b.result.inside_method) << ": " << b.result.inside_reason << ")";
      for (const auto& s : b.result.stats) std::cout << "  " << to_string(s.criterion) << " " << io::format_number(s.mean, 1);
      std::cout << "\n";
    }
  });
}

}  // namespace osteomap::cli

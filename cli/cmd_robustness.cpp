// osteomap robustness: the benchmark of mapping on noisy segmentations (noise models × levels × seeds).
#include <array>
#include <iostream>
#include <map>
#include <set>

#include "commands.h"
#include "common.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/robustness_job.h"
#include "osteomap/io/tables.h"

namespace osteomap::cli {

void add_robustness_command(CLI::App& app) {
  struct Args {
    io::RobustnessJob job;
    std::vector<std::string> noise;
    std::vector<std::string> defects{"all"};
    std::string reference_values = "49,50;41;42-48";
    std::string seeds = "1";
    std::string criteria = "euclidean,internal,external";
    std::string inside = "exact";
    std::string convention = "auto";
    std::string formats = "ply";
    std::string keep = "strongest";
    std::string phantom;
  };
  auto a = std::make_shared<Args>();
  auto* cmd =
      app.add_subcommand("robustness", "Benchmark mapping on noisy masks: noise models x levels x seeds");
  cmd->footer(
      "Perturbs the mask by each noise model at each level and seed, reruns surfaces, texture and "
      "(vertebrae)\n"
      "the spine regions, and compares every run with the clean one bone by bone: mask Dice/Hausdorff,\n"
      "per-vertex |dHU| (vertices matched to the clean surface), signed bias of bone and region means, dT_k\n"
      "with inflection drift and slips, region agreement, centroid shift, status changes, bones lost.\n"
      "Noise models (level unit): boundary_flips (probability), surface_offset (voxels, signed),\n"
      "dilate6/dilate26/erode6/erode26 (iterations), islands/cavities (count), smooth_displacement "
      "(voxels),\n"
      "contact_swaps (voxels), slice_dropout (probability per slice).\n"
      "Foreign meshes (--mesh-defect, through map --mesh's reading): mesh_raw_mc (unsmoothed marching "
      "cubes),\n"
      "mesh_cut_open (fraction of the longest extent cut away), mesh_flipped_faces (fraction of faces),\n"
      "mesh_inverted, mesh_stl (binary STL soup); a refusal is recorded as refused = 1.\n"
      "--reference: a subregion mask (e.g. TPTBox seg-subreg) for reference_agreement of the regions.\n"
      "Writes DIR/robustness.csv (long format), DIR/summary.csv, DIR/summary.json, DIR/meshes, DIR/plots.\n"
      "Examples:\n"
      "  osteomap robustness --phantom spine --out rob\n"
      "  osteomap robustness --image ct.nii.gz --labels seg.nii.gz --convention totalseg \\\n"
      "                      --noise surface_offset:-1,-0.5,0.5,1 --noise boundary_flips --seeds 1,2 --out "
      "rob\n");
  cmd->add_option("--image", a->job.image_path, "Image: NIfTI, or a DICOM series folder (CT in HU or MRI)")
      ->check(CLI::ExistingPath);
  cmd->add_option("--labels", a->job.labels_path,
                  "The clean bone mask on the image's grid (NIfTI or TotalSegmentator folder)")
      ->check(CLI::ExistingPath);
  cmd->add_option("--phantom", a->phantom, "Use a built-in phantom instead: spine")
      ->check(CLI::IsMember({"spine"}));
  cmd->add_option("--phantom-seed", a->job.phantom_seed, "Seed of the phantom's image noise")->default_val(1);
  cmd->add_option("--dataset", a->job.dataset,
                  "Name of the case in the tables (default: the mask's file stem)");
  cmd->add_option("--noise", a->noise,
                  "MODEL[:L1,L2,...] (repeatable); default: every model at its default levels; 'none'")
      ->take_all();
  cmd->add_option("--mesh-defect", a->defects,
                  "DEFECT[:L1,L2,...] (repeatable), 'all' (default: every defect at its default levels) or "
                  "'none'")
      ->take_all();
  cmd->add_option("--reference", a->job.reference_path,
                  "Reference subregion mask on the mask's grid (vertebrae): reference_agreement rows")
      ->check(CLI::ExistingFile);
  cmd->add_option("--reference-values", a->reference_values,
                  "Reference values of body;arch;processes (default: TPTBox/VerSe subregions)")
      ->default_val(a->reference_values);
  cmd->add_option("--seeds", a->seeds, "Noise seeds (comma separated)")->default_val(a->seeds);
  cmd->add_option("--criteria", a->criteria,
                  "euclidean, internal, external, internal_deep, external_deep (comma separated)")
      ->default_val(a->criteria);
  cmd->add_option("--inside", a->inside, "Inside tests to compare: exact, winding, auto (comma separated)")
      ->default_val(a->inside);
  cmd->add_option(
         "--convention", a->convention,
         "Label names: auto (the spine convention that fits the mask), verse, totalseg, total_mr, none")
      ->default_val(a->convention);
  cmd->add_option("--only", a->job.options.labels, "Bones to compare (comma separated); default: all")
      ->delimiter(',');
  cmd->add_option("--keep-meshes", a->keep,
                  "Noisy surfaces written: none, strongest (each model's largest level, "
                  "first seed), all")
      ->check(CLI::IsMember(enum_choices<KeepMeshes>()))
      ->default_val(a->keep);
  cmd->add_option("--format", a->formats, "Mesh formats: ply, vtk, off, obj, or none")
      ->default_val(a->formats);
  cmd->add_flag(
      "--no-plots", [a](std::int64_t) { a->job.plots = false; }, "No SVG plots");
  cmd->add_option("--normalize", a->job.normalize,
                  "Intensity normalisation to [0,1] (MRI): none, minmax, percentile")
      ->check(CLI::IsMember({"none", "minmax", "percentile"}))
      ->default_val(a->job.normalize);
  cmd->add_option("--blob-radius", a->job.options.noise.blob_radius_vox,
                  "Islands/cavities: ball radius, voxels")
      ->default_val(a->job.options.noise.blob_radius_vox)
      ->check(CLI::Range(0.5, 50.0));
  cmd->add_option("--wavelength", a->job.options.noise.wavelength_mm,
                  "smooth_displacement: shortest wavelength of the field, mm")
      ->default_val(a->job.options.noise.wavelength_mm)
      ->check(CLI::Range(1.0, 1e4));
  cmd->add_option("--out", a->job.out_dir, "Output folder")->required();
  cmd->callback([a, cmd] {
    with_flags({{"formats", "--format"},
                {"criteria", "--criteria"},
                {"noise", "--noise"},
                {"level", "--noise"},
                {"sweeps", "--noise"},
                {"mesh_defects", "--mesh-defect"},
                {"mesh_defect", "--mesh-defect"},
                {"reference", "--reference"},
                {"reference_values", "--reference-values"},
                {"seeds", "--seeds"},
                {"phantom", "--phantom"},
                {"image", "--image"}},
               [&] {
                 io::RobustnessJob job = a->job;
                 job.phantom_spine = a->phantom == "spine";
                 RobustnessOptions& o = job.options;
                 if (!a->noise.empty()) {
                   o.sweeps.clear();
                   if (!(a->noise.size() == 1 && a->noise[0] == "none"))
                     for (const auto& n : a->noise) o.sweeps.push_back(parse_noise_sweep(n));
                 }
                 o.mesh_defects.clear();
                 if (a->defects.size() == 1 && a->defects[0] == "all")
                   o.mesh_defects = default_defect_sweeps();
                 else if (!(a->defects.size() == 1 && a->defects[0] == "none"))
                   for (const auto& d : a->defects) o.mesh_defects.push_back(parse_defect_sweep(d));
                 o.reference_values = parse_reference_values(a->reference_values);
                 o.seeds.clear();
                 for (const auto& s : split_commas(a->seeds)) {
                   std::size_t used = 0;
                   unsigned long long v = 0;
                   try {
                     v = std::stoull(s, &used);
                   } catch (const std::exception&) {
                     used = 0;
                   }
                   if (s.empty() || used != s.size() || s[0] == '-')
                     throw InvalidInput("--seeds: '" + s + "' is not a non-negative integer");
                   o.seeds.push_back(v);
                 }
                 o.criteria = parse_criteria(a->criteria);
                 o.inside_methods.clear();
                 for (const auto& s : split_commas(a->inside))
                   o.inside_methods.push_back(parse_inside_method(s));
                 o.keep_meshes = parse_enum<KeepMeshes>(a->keep);
                 job.formats =
                     a->formats == "none" ? std::vector<std::string>{} : io::parse_mesh_formats(a->formats);
                 job.detect_convention = a->convention == "auto";
                 if (!job.detect_convention) o.convention = parse_label_convention(a->convention);
                 job.progress = progress_printer();
                 job.invocation = invocation(*cmd);
                 const io::RobustnessJobResult r = io::run_robustness_job(job);
                 for (const auto& w : r.result.warnings) std::cerr << "osteomap: warning: " << w << "\n";
                 std::size_t notes = 0;
                 for (const auto& run : r.result.runs) notes += run.notes.size();
                 std::cout << "robustness " << r.dataset << ": " << r.result.runs.size() << " noisy runs, "
                           << r.result.rows.size() << " rows; wrote " << job.out_dir
                           << "/robustness.csv, summary.csv"
                           << (notes ? " (" + std::to_string(notes) + " run notes in summary.json)" : "")
                           << "\n";
               });
  });
}

}  // namespace osteomap::cli

// osteomap spine: single-exam characterisation of the vertebrae (functional regions, region grey levels,
// (T, HU) outliers) for one case or a VerSe data set.
#include <filesystem>
#include <iostream>

#include "commands.h"
#include "common.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/case_outputs.h"
#include "osteomap/io/cases.h"
#include "osteomap/io/jobs.h"
#include "osteomap/io/label_folder.h"
#include "osteomap/io/tables.h"

namespace osteomap::cli {

namespace fs = std::filesystem;

namespace {

//! The cases of --verse / --manifest as a manifest on stdout (subject,image,labels,centroids: the paths as
//! the data-set run reads them), for a workflow that runs one process per subject.
void list_cases(const std::vector<io::SpineCaseFiles>& cases) {
  io::CsvTable t({"subject", "image", "labels", "centroids"});
  for (const auto& c : cases) t.row().add(c.subject).add(c.image).add(c.labels).add(c.centroids);
  std::cout << t.str();
}

//! --record-failure: a failed case leaves DIR/failed.json (and no stale result files); a successful one no
//! stale failed.json.
void clear_stale(const std::string& dir, const std::vector<std::string>& names) {
  for (const auto& n : names) {
    std::error_code ec;
    fs::remove(fs::path(dir) / n, ec);
  }
}

template <class Args>
void run(const Args& a, const CLI::App& cmd) {
  io::SpineJob job = a.job;
  if (!a.verse_root.empty() || !a.manifest.empty()) {
    if (!a.one.centroids.empty()) throw InvalidInput("--centroids cannot be used with --verse or --manifest");
    if (!a.one.reference.empty())
      throw InvalidInput(
          "--reference cannot be used with --verse or --manifest (a manifest's reference column)");
    if (!a.subject.empty()) throw InvalidInput("--subject cannot be used with --verse or --manifest");
    if (a.record_failure) throw InvalidInput("--record-failure is for one case (--image, --labels)");
    job.cases =
        a.verse_root.empty() ? io::read_spine_manifest(a.manifest) : io::find_verse_cases(a.verse_root);
    if (a.list_cases) return list_cases(job.cases);
  } else {
    if (a.list_cases) throw InvalidInput("--list-cases needs --verse or --manifest");
    if (a.one.image.empty() || a.one.labels.empty())
      throw InvalidInput("spine needs --image and --labels (or --verse ROOT, or --manifest CSV)");
    io::SpineCaseFiles c = a.one;
    c.subject = a.subject.empty() ? io::subject_from_image_path(c.image) : a.subject;
    job.cases = {c};
  }
  if (job.out_dir.empty()) throw CLI::RequiredError("--out");
  SpineOptions& so = job.options.spine;
  so.convention = parse_label_convention(a.convention);
  // A TotalSegmentator folder as --labels: its task's ids, unless --convention says otherwise.
  if (!a.convention_given && job.cases.size() == 1 && fs::is_directory(job.cases.front().labels))
    so.convention = io::label_folder_task(job.cases.front().labels);
  so.only = a.only;
  so.extract = a.extract;
  so.map.criteria = parse_criteria(a.criteria);
  so.map.inside.method = parse_inside_method(a.inside);
  so.region_method = parse_enum<RegionMethod>(a.regions, "--regions");
  so.paper.weights = parse_density_weights(a.weights);
  so.paper.kde.bandwidth = parse_bandwidth(a.bandwidth, &so.paper.kde.fixed_bandwidth_mm);
  so.stability = !a.no_stability;
  so.reference_values = parse_reference_values(a.reference_values);
  job.formats = a.formats == "none" ? std::vector<std::string>{} : io::parse_mesh_formats(a.formats);
  job.plots = !a.no_plots;
  job.progress = progress_printer();
  job.invocation = invocation(cmd);
  io::SpineJobResult r;
  if (a.record_failure) {
    try {
      r = io::run_spine_job(job);
    } catch (const InvalidOption&) {  // a bad option is the command's fault, not the case's
      throw;
    } catch (const Error& e) {  // the case's input: recorded for the data-set step, then the usual exit code
      clear_stale(job.out_dir, {"summary.json", "vertebrae.csv", "regions.csv", "subjects.csv"});
      io::write_spine_failure(job.out_dir, job.cases.front(), e,
                              dynamic_cast<const NotConverged*>(&e) ? 4 : 2);
      std::cerr << "osteomap: " << job.cases.front().subject << ": recorded in "
                << (fs::path(job.out_dir) / "failed.json").string() << "\n";
      throw;
    }
    clear_stale(job.out_dir, {"failed.json"});
  } else {
    r = io::run_spine_job(job);
  }
  const auto& res = r.result;
  std::cout << "spine: " << res.cases.size() << " case(s), " << res.failed_cases << " failed; wrote "
            << (fs::path(job.out_dir) / "vertebrae.csv").string() << "\n";
  std::cout << "  subject               vertebra  status     centroid    T1 mm   T2 mm   T3 mm  trab.  "
               "stability  outlier\n";
  for (const auto& c : res.cases) {
    if (c.status != CaseStatus::Ok) {
      std::cout << "  " << c.subject << ": " << describe_outcome(c.status, c.reason) << "\n";
      continue;
    }
    for (std::size_t j = 0; j < c.analysis.vertebrae.size(); ++j) {
      const auto& v = c.analysis.vertebrae[j];
      const bool analysed = v.status != VertebraStatus::Failed;
      const auto t = analysed ? v.density.density.t_mm : std::array<double, 3>{NAN, NAN, NAN};
      const char* stab = !v.stability_checked ? "-" : v.stability.stable ? "stable" : "unstable";
      char line[512];
      std::snprintf(line, sizeof line, "  %-21s %-9s %-10s %-10s %7.2f %7.2f %7.2f %6.1f  %-9s  %s\n",
                    c.subject.c_str(), v.name.c_str(), to_string(v.status), to_string(v.centroid_source),
                    t[0], t[1], t[2], analysed ? v.trabecular.mean : NAN, stab,
                    c.within[j].outlier ? ("yes (" + c.within[j].reason + ")").c_str() : "no");
      std::cout << line;
      if (v.status == VertebraStatus::Truncated || v.status == VertebraStatus::Failed)
        std::cerr << "osteomap: " << c.subject << " " << v.name << ": "
                  << describe_outcome(v.status, v.reason) << "\n";
      for (const auto& w : v.warnings)
        std::cerr << "osteomap: warning: " << c.subject << " " << v.name << ": " << w << "\n";
    }
    for (const auto& v : c.analysis.vertebrae)
      if (v.reference_checked) {
        char line[256];
        std::snprintf(
            line, sizeof line, "  %-21s %-9s agreement with the reference regions %.1f %% of %.0f mm^2\n",
            c.subject.c_str(), v.name.c_str(), 100.0 * v.reference.agreement, v.reference.compared_area_mm2);
        std::cout << line;
      }
  }
  std::size_t vertebrae = 0, failed = 0;
  for (const auto& c : res.cases)
    for (const auto& v : c.analysis.vertebrae) ++vertebrae, failed += v.status == VertebraStatus::Failed;
  if (vertebrae > 0 && failed == vertebrae) {
    std::cerr << "osteomap: every vertebra failed (see vertebrae.csv)\n";
    throw PartialFailure();
  }
  if (res.failed_cases > 0) {
    std::cerr << "osteomap: " << res.failed_cases << " of " << res.cases.size()
              << " subjects failed (see subjects.csv)\n";
    throw PartialFailure();
  }
}

}  // namespace

void add_spine_command(CLI::App& app) {
  struct SpineArgs {
    io::SpineCaseFiles one;
    std::string subject;
    bool record_failure = false;
    bool list_cases = false;
    std::string verse_root;
    std::string manifest;
    std::string convention = "verse";
    bool convention_given = false;
    std::string criteria = "euclidean,internal,external";
    std::string weights = "area";
    std::string regions = "canal";
    bool no_stability = false;
    std::string bandwidth = "silverman";
    std::string reference_values = "49,50;41;42-48";
    std::string inside = "auto";
    std::string formats = "ply,vtk";
    bool no_plots = false;
    std::vector<int> only;
    ExtractSurfacesOptions extract;
    io::SpineJob job;
  };
  auto a = std::make_shared<SpineArgs>();
  auto* cmd =
      app.add_subcommand("spine", "Vertebrae: functional regions, region grey levels, (T, HU) outliers");
  cmd->footer(
      "Per vertebra: surface (world mm), body centroid (from --centroids, else estimated from the mask),\n"
      "texture mapping (euclidean, internal, external), the density of the vertex distances from the "
      "centroid\n"
      "and its falling-flank inflections T1 < T2 < T3 (the paper's rule); regions body / arch / processes "
      "by\n"
      "--regions: canal (default: the canal, the body's thickness and the ring) or paper (d < T1, T1 <= d < "
      "T2,\n"
      "beyond); per region and criterion area, vertices, mean/median/std grey level; the trabecular density\n"
      "(cancellous core of the body, >= 3 mm from its walls, >= 5 mm from its endplates); the stability of "
      "the\n"
      "regions (8 reruns: centroid +-1 mm, scale +-10 %); outliers against the other vertebrae (robust\n"
      "z-scores, Theil-Sen trend) from the region means, the trabecular mean and, under --regions paper, "
      "stable\n"
      "T_k. A vertebra touching the volume's border is 'truncated' (written, not compared); S1/sacrum are "
      "not\n"
      "compared. Non-vertebra labels (ribs, organs) are ignored; labels the convention does not name, or a "
      "mask\n"
      "that looks like an image, are refused. Writes DIR/vertebrae.csv, regions.csv, subjects.csv,\n"
      "summary.json, meshes/<name>.ply|vtk (v:region, v:dist_centroid_mm, v:hu_*), "
      "plots/density_<name>.svg,\n"
      "plots/th_<criterion>.svg, plots/trabecular.svg. With --verse or --manifest, each subject's meshes "
      "and\n"
      "density plots go to DIR/<subject>/. For one process per subject (a cluster, workflow/Snakefile):\n"
      "--list-cases prints the data set's cases, --subject and --record-failure run one of them, and\n"
      "osteomap spine-dataset makes the data-set files from their folders.\n"
      "Exit codes: 0 done, 2 bad input, 3 some subjects of a data set failed or every vertebra failed (what\n"
      "could be done is written).\n"
      "Examples:\n"
      "  osteomap spine --image sub-01_ct.nii.gz --labels sub-01_seg-vert_msk.nii.gz \\\n"
      "                 --centroids sub-01_seg-subreg_ctd.json --out spine\n"
      "  osteomap spine --image ct.nii.gz --labels seg.nii.gz --convention totalseg --out spine\n"
      "  osteomap spine --verse /data/verse --out spine_all\n"
      "  osteomap spine --manifest cases.csv --out spine_all\n");
  auto* image = cmd->add_option("--image", a->one.image, "CT (NIfTI or a DICOM series folder, HU)")
                    ->check(CLI::ExistingPath);
  auto* labels = cmd->add_option("--labels", a->one.labels,
                                 "Vertebra mask on the CT's grid (NIfTI or TotalSegmentator folder)")
                     ->check(CLI::ExistingPath);
  cmd->add_option("--centroids", a->one.centroids, "VerSe centroid file (*_ctd.json, voxel indices)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--reference", a->one.reference,
                  "Reference subregion mask on the mask's grid (TPTBox/SPINEPS seg-subreg): each vertebra's "
                  "area agreement with it (reference_agreement)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--reference-values", a->reference_values,
                  "Reference values of body;arch;processes (default: TPTBox subregions)")
      ->default_val(a->reference_values);
  cmd->add_option("--direction", a->job.assume_direction,
                  "Axis codes (e.g. PIR) for old centroid files without a direction element");
  auto* verse =
      cmd->add_option("--verse", a->verse_root, "A data set in VerSe layout (rawdata/, derivatives/)")
          ->check(CLI::ExistingDirectory);
  verse->excludes(image)->excludes(labels);
  auto* manifest = cmd->add_option("--manifest", a->manifest,
                                   "A CSV manifest: subject,image,labels[,centroids][,reference]")
                       ->check(CLI::ExistingFile);
  manifest->excludes(image)->excludes(labels)->excludes(verse);
  auto* conv =
      cmd->add_option("--convention", a->convention,
                      "Label ids: verse, totalseg or total_mr (refused: one label for all vertebrae); a "
                      "TotalSegmentator folder as --labels: its task by default")
          ->check(CLI::IsMember({"verse", "totalseg", "total_mr"}))
          ->default_val(a->convention);
  cmd->add_option("--only", a->only, "Vertebra labels to analyse (comma separated); default: all")
      ->delimiter(',');
  cmd->add_option("--criteria", a->criteria, "Mapping criteria (comma separated)")->default_val(a->criteria);
  cmd->add_option("--regions", a->regions, "Region method: canal (default) or paper")
      ->check(CLI::IsMember(enum_choices<RegionMethod>()))
      ->default_val(a->regions);
  cmd->add_flag("--no-stability", a->no_stability, "Do not rerun the region method to measure its stability");
  cmd->add_option("--weights", a->weights,
                  "Density weights: area (per vertex area) or vertex (as in the paper)")
      ->check(CLI::IsMember({"area", "vertex"}))
      ->default_val(a->weights);
  cmd->add_option("--bandwidth", a->bandwidth, "KDE bandwidth: silverman, scott or a number of mm")
      ->default_val(a->bandwidth);
  cmd->add_option("--inside", a->inside, "Inside test: auto, exact or winding")
      ->check(CLI::IsMember({"auto", "exact", "winding"}))
      ->default_val(a->inside);
  cmd->add_option("--radius", a->job.options.spine.map.search_radius_mm,
                  "Search radius for internal/external voxels, mm")
      ->default_val(a->job.options.spine.map.search_radius_mm)
      ->check(CLI::Range(1e-3, 1e3));
  cmd->add_option("--outlier-threshold", a->job.options.outliers.threshold,
                  "Robust score above which a vertebra is an outlier")
      ->default_val(a->job.options.outliers.threshold)
      ->check(CLI::Range(0.1, 100.0));
  cmd->add_option("--format", a->formats, "Mesh formats: ply, vtk, off, obj (none: no meshes)")
      ->default_val(a->formats);
  cmd->add_flag("--no-plots", a->no_plots, "Do not write the SVG plots");
  cmd->add_option("--out", a->job.out_dir, "Output folder (required unless --list-cases)");
  cmd->add_option("--subject", a->subject,
                  "Subject id of one case (default: the CT's file name without _ct)");
  cmd->add_flag(
      "--record-failure", a->record_failure,
      "One case: when its input is refused, write DIR/failed.json with the error (for spine-dataset)");
  cmd->add_flag(
      "--list-cases", a->list_cases,
      "With --verse or --manifest: print the cases as CSV (subject,image,labels,centroids) and exit");
  add_extract_options(*cmd, a->extract);
  auto report = std::make_shared<bool>(false);
  cmd->add_flag("--report", *report, "Also write DIR/report.html, the interactive report (osteomap report)");
  cmd->callback([a, cmd, conv, report] {
    a->convention_given = conv->count() > 0;
    with_flags({{"formats", "--format"},
                {"criteria", "--criteria"},
                {"bandwidth", "--bandwidth"},
                {"reference_values", "--reference-values"}},
               [&] {
                 try {
                   run(*a, *cmd);
                 } catch (const PartialFailure&) {  // what could be done is written: report it too
                   if (*report) write_report_for(a->job.out_dir);
                   throw;
                 }
                 if (*report && !a->list_cases) write_report_for(a->job.out_dir);
               });
  });
}

}  // namespace osteomap::cli

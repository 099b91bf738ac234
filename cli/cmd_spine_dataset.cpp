// osteomap spine-dataset: the data-set step over per-subject `osteomap spine` folders (io/case_outputs.h):
// outliers across subjects, combined tables, cohort plots, failed subjects listed.
#include <filesystem>
#include <fstream>
#include <iostream>

#include "commands.h"
#include "common.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/case_outputs.h"

namespace osteomap::cli {

namespace fs = std::filesystem;

void add_spine_dataset_command(CLI::App& app) {
  struct Args {
    std::vector<std::string> dirs;
    std::string list;
    bool no_plots = false;
    io::SpineDatasetJob job;
  };
  auto a = std::make_shared<Args>();
  auto* cmd = app.add_subcommand(
      "spine-dataset",
      "Data-set step over per-subject spine folders: outliers across subjects, combined tables");
  cmd->footer(
      "Reads the output folders of single-case runs (osteomap spine --image --labels --subject ID --out\n"
      "DIR/ID --record-failure, one per subject, e.g. on a cluster: workflow/Snakefile), scores the (T, HU)\n"
      "and trabecular outliers within each subject and against the same level of the other subjects, and\n"
      "writes OUT/vertebrae.csv, regions.csv, subjects.csv, summary.json, plots/th_<criterion>.svg,\n"
      "plots/trabecular.svg and the cohort plots plots/cohort_th_<criterion>.svg, "
      "plots/cohort_trabecular.svg\n"
      "(per level: median, spread, outliers named). With each case in OUT/<subject>, these files are the\n"
      "bytes `osteomap spine --manifest` writes for the same subjects (summary.json up to its provenance).\n"
      "A folder with failed.json (the case's error) or without summary.json is listed as a failed subject.\n"
      "The cases must have run with the same options (refused otherwise). The interactive report is per\n"
      "subject: osteomap report OUT/<subject>.\n"
      "Exit codes: 0 done, 2 bad input, 3 some subjects failed (the others are written).\n"
      "Examples:\n"
      "  osteomap spine-dataset out/sub-01 out/sub-02 out/sub-03 --out out\n"
      "  osteomap spine-dataset --list case_folders.txt --out out\n");
  cmd->add_option("DIR", a->dirs,
                  "Output folders of single-case osteomap spine runs, in the data set's order");
  cmd->add_option("--list", a->list, "A file naming one case folder per line (after any DIR)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--outlier-threshold", a->job.outlier_threshold,
                  "Robust score above which a vertebra is an outlier (default: the cases' own)")
      ->check(CLI::Range(0.1, 100.0));
  cmd->add_flag("--no-plots", a->no_plots, "Do not write the SVG plots");
  cmd->add_option("--out", a->job.out_dir, "Output folder")->required();
  cmd->callback([a, cmd] {
    io::SpineDatasetJob job = a->job;
    job.case_dirs = a->dirs;
    if (!a->list.empty()) {
      std::ifstream in(a->list);
      if (!in) throw IoError("cannot open", a->list);
      for (std::string line; std::getline(in, line);) {
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (line.find_first_not_of(" \t") != std::string::npos) job.case_dirs.push_back(line);
      }
    }
    if (job.case_dirs.empty()) throw InvalidInput("spine-dataset needs case folders (DIR... or --list FILE)");
    job.plots = !a->no_plots;
    job.progress = progress_printer();
    job.invocation = invocation(*cmd);
    const io::SpineDatasetJobResult r = io::run_spine_dataset_job(job);
    const auto& res = r.result;
    std::cout << "spine-dataset: " << res.cases.size() << " case(s), " << res.failed_cases
              << " failed; wrote " << (fs::path(job.out_dir) / "vertebrae.csv").string() << "\n";
    for (const auto& c : res.cases) {
      if (c.status != CaseStatus::Ok) {
        std::cout << "  " << c.subject << ": " << describe_outcome(c.status, c.reason) << "\n";
        continue;
      }
      for (std::size_t j = 0; j < c.analysis.vertebrae.size(); ++j)
        if (c.dataset[j].outlier)
          std::cout << "  " << c.subject << " " << c.analysis.vertebrae[j].name
                    << ": outlier across subjects (score " << c.dataset[j].score << ", "
                    << c.dataset[j].reason << ")\n";
    }
    if (res.failed_cases > 0) {
      std::cerr << "osteomap: " << res.failed_cases << " of " << res.cases.size()
                << " subjects failed (see subjects.csv)\n";
      throw PartialFailure();
    }
  });
}

}  // namespace osteomap::cli

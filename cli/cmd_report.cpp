// osteomap report: one self-contained interactive report.html for an output folder (io/report_html.h).
#include <iostream>

#include "commands.h"
#include "osteomap/io/report_html.h"
#include "osteomap/io/tables.h"

namespace osteomap::cli {

void write_report_for(const std::string& dir, int max_subjects) {
  progress("report: writing " + dir + "/report.html");
  io::ReportOptions options;
  options.max_subjects = max_subjects;
  const io::ReportResult r = io::write_report(dir, options);
  for (const auto& n : r.notes) std::cerr << "osteomap: note: " << n << "\n";
  std::cout << "wrote " << r.path << " (" << io::format_number(double(r.bytes) / 1e6, 2) << " MB, "
            << r.meshes << " mesh(es) in " << r.runs.size() << " section(s); positions within "
            << io::format_number(r.max_position_error_mm * 1e3, 2) << " um)\n";
  if (!r.subjects.empty() || !r.subjects_left_out.empty())
    std::cout << "data set: " << r.subjects.size() << " subject(s) or pair(s) with their meshes, "
              << r.subjects_left_out.size() << " listed without (" << r.failed_subjects.size()
              << " failed)\n";
}

void add_report_command(CLI::App& app) {
  auto dir = std::make_shared<std::string>();
  auto max_subjects = std::make_shared<int>(io::ReportOptions().max_subjects);
  auto* cmd =
      app.add_subcommand("report", "Write an interactive, self-contained report.html for an output folder");
  cmd->footer(
      "DIR is an output folder of osteomap map, mesh, spine, followup or demo (a demo folder gives one "
      "report\n"
      "with a section per sub-run). Writes DIR/report.html: a WebGL view of every mesh coloured by any\n"
      "per-vertex property (legend or colour bar, value on hover), the run's tables, plots, follow-up "
      "epsilon\n"
      "slider and summary.json. It opens offline (three.js is inlined; OSTEOMAP_THREE_JS overrides the\n"
      "three.min.js found at build time). The page needs a browser with WebGL and DecompressionStream.\n"
      "A data set (spine --verse/--manifest, spine-dataset, a workflow's OUT): a subject selector over the\n"
      "case folders its summary.json lists, every subject's status; --max-subjects bounds the file's size.\n"
      "Example:\n  osteomap report demo_out\n");
  cmd->add_option("DIR", *dir, "Output folder of an osteomap command")
      ->required()
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--max-subjects", *max_subjects,
                  "A data set: meshes of the first N subjects only (the others listed); -1 = all")
      ->default_val(*max_subjects)
      ->check(CLI::Range(-1, 1000000));
  cmd->callback([dir, max_subjects] { write_report_for(*dir, *max_subjects); });
}

}  // namespace osteomap::cli

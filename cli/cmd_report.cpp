// osteomap report: one self-contained interactive report.html for an output folder (io/report_html.h).
#include <iostream>

#include "commands.h"
#include "osteomap/io/report_html.h"
#include "osteomap/io/tables.h"

namespace osteomap::cli {

void write_report_for(const std::string& dir) {
  progress("report: writing " + dir + "/report.html");
  const io::ReportResult r = io::write_report(dir);
  for (const auto& n : r.notes) std::cerr << "osteomap: note: " << n << "\n";
  std::cout << "wrote " << r.path << " (" << io::format_number(double(r.bytes) / 1e6, 2) << " MB, "
            << r.meshes << " mesh(es) in " << r.runs.size() << " section(s); positions within "
            << io::format_number(r.max_position_error_mm * 1e3, 2) << " um)\n";
}

void add_report_command(CLI::App& app) {
  auto dir = std::make_shared<std::string>();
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
      "Example:\n  osteomap report demo_out\n");
  cmd->add_option("DIR", *dir, "Output folder of an osteomap command")
      ->required()
      ->check(CLI::ExistingDirectory);
  cmd->callback([dir] { write_report_for(*dir); });
}

}  // namespace osteomap::cli

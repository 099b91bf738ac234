#pragma once
// Subcommands of the osteomap program. Each add_*_command registers its CLI11 subcommand and its callback.
#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "osteomap/io/provenance.h"
#include "osteomap/io/report_html.h"

namespace osteomap::cli {

//! Options shared by every subcommand.
struct Global {
  int threads = 0;                //!< 0 = all hardware threads
  bool quiet = false;             //!< no progress on stderr
  std::vector<std::string> argv;  //!< the command line as given (for summary.json's provenance)
};
Global& global();

//! Progress line on stderr (unless --quiet): one whole line per call, calls from several threads never
//! interleave.
void progress(const std::string& line);

//! The command line of a run of `cmd` for summary.json's provenance: argv as given and every option of `cmd`
//! and of its parent commands (--threads, --quiet) as resolved, defaults included (io::Invocation).
io::Invocation invocation(const CLI::App& cmd);

void add_mesh_command(CLI::App& app);
void add_phantom_command(CLI::App& app);
void add_map_command(CLI::App& app);
void add_spine_command(CLI::App& app);
void add_spine_dataset_command(CLI::App& app);
void add_followup_command(CLI::App& app);
void add_followup_dataset_command(CLI::App& app);
void add_demo_command(CLI::App& app);
void add_robustness_command(CLI::App& app);
void add_report_command(CLI::App& app);

//! Writes DIR/report.html (osteomap report DIR; the --report flag of map, spine, followup, demo).
//! A data set: the meshes of its first `max_subjects` subjects (ReportOptions::max_subjects).
void write_report_for(const std::string& dir, int max_subjects = io::ReportOptions().max_subjects);

//! Thrown after a data-set command wrote its outputs but some cases failed (exit code 3).
struct PartialFailure {};

}  // namespace osteomap::cli

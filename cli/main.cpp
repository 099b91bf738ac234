// osteomap: bone surfaces, texture mapping, spine and follow-up analysis from CT/MRI volumes.
// Exit codes: 0 success, 2 bad input (unreadable or invalid files, bad options), 1 internal error (a bug),
// 3 some cases of a data set failed (the others were written; see the command's subjects table),
// 4 a method did not converge on these data (NotConverged).
#include <algorithm>
#include <iostream>
#include <memory>
#include <mutex>

#include "commands.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/parallel.h"

namespace osteomap::cli {

Global& global() {
  static Global g;
  return g;
}

void progress(const std::string& line) {
  if (global().quiet) return;
  static std::mutex m;
  const std::string text = "osteomap: " + line + "\n";
  std::lock_guard<std::mutex> lock(m);
  std::cerr << text << std::flush;
}

io::Invocation invocation(const CLI::App& cmd) {
  io::Invocation inv;
  inv.argv = global().argv;
  std::vector<const CLI::App*> chain;
  for (const CLI::App* a = &cmd; a; a = a->get_parent()) chain.insert(chain.begin(), a);
  for (const CLI::App* a : chain)
    for (const CLI::Option* opt : a->get_options()) {
      if (opt == a->get_help_ptr() || opt == a->get_help_all_ptr() || opt == a->get_version_ptr()) continue;
      const std::string name = opt->get_name();
      if (name.empty()) continue;
      std::string value;
      if (opt->get_expected_max() ==
          0) {               // a flag: its value as given (--no-x gives false), else its default
        if (opt->count()) {  // "--no-x" named alone: given = true; "--x,!--no-x": the value set
          value = name.rfind("--no-", 0) == 0 || opt->as<bool>() ? "true" : "false";
        } else {
          CLI::Option* o = const_cast<CLI::Option*>(opt);
          o->capture_default_str();
          const std::string dflt = o->get_default_str();
          value = dflt == "true" || dflt == "1" ? "true" : "false";
        }
      } else if (opt->count()) {
        for (const auto& r : opt->results()) value += (value.empty() ? "" : ",") + r;
      } else {
        // Not given: the bound variable's value, i.e. the default (CLI11's default-string capture).
        CLI::Option* o = const_cast<CLI::Option*>(opt);
        o->capture_default_str();
        value = o->get_default_str();
        // A list's default prints as "[0,2]": written as the list would be given ("0,2").
        if (value.size() >= 2 && value.front() == '[' && value.back() == ']')
          value = value.substr(1, value.size() - 2);
      }
      if (name == "--threads" && opt->count()) inv.threads_option = global().threads;
      inv.options.emplace_back(name, value);
    }
  return inv;
}

}  // namespace osteomap::cli

int main(int argc, char** argv) {
  using namespace osteomap;
  cli::global().argv.assign(argv, argv + argc);
  CLI::App app{"osteomap " OSTEOMAP_VERSION
               ": closed bone surfaces and grey-level texture maps from CT/MRI volumes and label masks.\n"
               "All coordinates are world (scanner) millimetres from the NIfTI affine (RAS+).\n\n"
               "Examples:\n"
               "  osteomap demo --out demo_out\n"
               "  osteomap phantom spine --out phantom --seed 7 --fracture L2\n"
               "  osteomap mesh --labels mask.nii.gz --only 20,21 --out meshes\n"
               "  osteomap spine --image ct.nii.gz --labels seg.nii.gz --convention totalseg --out spine\n",
               "osteomap"};
  app.set_version_flag("--version",
                       std::string("osteomap ") + OSTEOMAP_VERSION + " (" +
                           (io::build_info().git_describe.empty() ? std::string("not a git build")
                                                                  : io::build_info().git_describe) +
                           ", " + io::build_info().compiler + ", " + io::build_info().build_type + ")");
  app.add_option("--threads", cli::global().threads,
                 "Worker threads (0 = all cores); results do not depend on it")
      ->check(CLI::Range(0, 1 << 20));  // not NonNegativeNumber, whose message prints DBL_MAX in full
  app.add_flag("--quiet", cli::global().quiet, "No progress messages on stderr");
  app.require_subcommand(1);
  app.fallthrough();
  std::unique_ptr<ThreadLimit> limit;
  app.parse_complete_callback([&] { limit = std::make_unique<ThreadLimit>(cli::global().threads); });

  cli::add_mesh_command(app);
  cli::add_map_command(app);
  cli::add_phantom_command(app);
  cli::add_spine_command(app);
  cli::add_spine_dataset_command(app);
  cli::add_followup_command(app);
  cli::add_followup_dataset_command(app);
  cli::add_robustness_command(app);
  cli::add_demo_command(app);
  cli::add_report_command(app);

  try {
    app.parse(argc, argv);
  } catch (const cli::PartialFailure&) {
    return 3;
  } catch (const CLI::Success& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // One line, as for every other error (CLI11's own app.exit(e) adds a second "Run with --help" line).
    std::string what = e.what();
    std::replace(what.begin(), what.end(), '\n', ' ');
    std::cerr << "osteomap: error: " << what << " (osteomap --help for usage)" << std::endl;
    return 2;
  } catch (const InvalidInput& e) {  // InvalidOption too
    std::cerr << "osteomap: error: " << e.what() << std::endl;
    return 2;
  } catch (const IoError& e) {
    std::cerr << "osteomap: error: " << e.what() << std::endl;
    return 2;
  } catch (const TopologyError& e) {
    std::cerr << "osteomap: error: " << e.what() << std::endl;
    return 2;
  } catch (const NotConverged& e) {
    std::cerr << "osteomap: error: " << e.what() << std::endl;
    return 4;
  } catch (const std::exception& e) {
    std::cerr << "osteomap: internal error: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}

// osteomap: bone surfaces, texture mapping, spine and follow-up analysis from CT/MRI volumes.
// Exit codes: 0 success, 2 bad input (unreadable or invalid files, bad options), 1 internal error (a bug),
// 3 some cases of a data set failed (the others were written; see the command's subjects table),
// 4 a method did not converge on these data (NotConverged).
#include <algorithm>
#include <iostream>
#include <memory>

#include "commands.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/parallel.h"

namespace osteomap::cli {

Global& global() {
  static Global g;
  return g;
}

void progress(const std::string& line) {
  if (!global().quiet) std::cerr << "osteomap: " << line << std::endl;
}

}  // namespace osteomap::cli

int main(int argc, char** argv) {
  using namespace osteomap;
  CLI::App app{"osteomap " OSTEOMAP_VERSION
               ": closed bone surfaces and grey-level texture maps from CT/MRI volumes and label masks.\n"
               "All coordinates are world (scanner) millimetres from the NIfTI affine (RAS+).\n\n"
               "Examples:\n"
               "  osteomap demo --out demo_out\n"
               "  osteomap phantom spine --out phantom --seed 7 --fracture L2\n"
               "  osteomap mesh --labels mask.nii.gz --only 20,21 --out meshes\n"
               "  osteomap spine --image ct.nii.gz --labels seg.nii.gz --convention totalseg --out spine\n",
               "osteomap"};
  app.set_version_flag("--version", std::string("osteomap ") + OSTEOMAP_VERSION);
  app.add_option("--threads", cli::global().threads, "Worker threads (0 = all cores); results do not depend on it")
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
  cli::add_followup_command(app);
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

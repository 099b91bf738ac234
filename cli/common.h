#pragma once
// Pieces shared by the subcommands: extraction flags, option-field → flag mapping, printed tables.
#include <array>
#include <functional>
#include <iosfwd>
#include <map>
#include <string>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/followup.h"
#include "osteomap/core/labels.h"
#include "osteomap/io/jobs.h"

namespace CLI {
class App;
}

namespace osteomap::cli {

//! Options of extract_surfaces as CLI flags (--sigma, --largest-component, --fill-cavities, --decimate,
//! --remesh, --no-volume-preservation).
void add_extract_options(CLI::App& cmd, ExtractSurfacesOptions& extract);

//! "a,b,c" → {"a", "b", "c"} (empty items kept).
std::vector<std::string> split_commas(const std::string& list);

//! "49,50;41;42-48" → the reference values of body, arch, processes (--reference-values of spine and
//! robustness). \throw InvalidOption naming the flag.
std::array<std::vector<int>, 3> parse_reference_values(const std::string& spec);

//! The progress printer of the command line (stderr, unless --quiet), for the library's jobs.
io::Progress progress_printer();

//! Runs `body`; an InvalidOption whose input is an option field listed in `flags` (field → "--flag") is
//! re-raised naming the flag instead, so the user reads the flag they typed.
void with_flags(const std::map<std::string, std::string>& flags, const std::function<void()>& body);

//! One line per bone: registration, Hausdorff, distances, texture change, sites, RAMRIS estimate.
void print_followup_table(std::ostream& os, const FollowupResult& r, LabelConvention convention);

//! One stderr line per bone cut by the field of view ("osteomap: L5 (label 24) touches the volume's border
//! (k=0): cut by the field of view, its figures are flagged truncated_at").
void warn_truncated(const std::map<int, std::vector<std::string>>& truncated, LabelConvention convention);

}  // namespace osteomap::cli

// Pieces shared by the subcommands.
#include "common.h"

#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <ostream>

#include "commands.h"
#include "osteomap/core/errors.h"

namespace osteomap::cli {

void add_extract_options(CLI::App& cmd, ExtractSurfacesOptions& extract) {
  cmd.add_option("--sigma", extract.smoothing_sigma_vox,
                 "Gaussian pre-smoothing of the mask, sigma in voxels (0 = none)")
      ->default_val(extract.smoothing_sigma_vox)
      ->check(
          CLI::Range(0.0, 5.0));  // as extract_surfaces requires; else its message would blame the mask file
  cmd.add_flag(
      "--largest-component", extract.largest_component_only,
      "Keep only the largest connected component of each label (islands and closed cavities dropped)");
  cmd.add_flag(
      "--fill-cavities", extract.fill_cavities,
      "Drop the closed cavities (inner shells) of each label's surface, as if its holes were filled");
  cmd.add_option("--decimate", extract.decimate_ratio, "Keep this fraction of the edges (CGAL edge collapse)")
      ->check(CLI::Range(0.001, 1.0));
  cmd.add_option("--remesh", extract.remesh_edge_mm, "Isotropic remeshing to this target edge length, mm")
      ->check(CLI::NonNegativeNumber);
  cmd.add_flag("!--no-volume-preservation", extract.preserve_volume,
               "Use iso-level 1/2 instead of matching the voxel volume");
}

io::Progress progress_printer() {
  return [](const std::string& line) { progress(line); };
}

void with_flags(const std::map<std::string, std::string>& flags, const std::function<void()>& body) {
  try {
    body();
  } catch (const InvalidOption& e) {
    if (auto it = flags.find(e.input()); it != flags.end()) e.reraise_as(it->second);
    throw;
  }
}

void print_followup_table(std::ostream& os, const FollowupResult& r, LabelConvention convention) {
  os << "  bone        status  reg rmse mm  rot deg  shift mm  hausdorff mm  min dist mm  tex diff max  "
        "sites  "
        "site mm2  RAMRIS est.\n";
  for (const auto& b : r.bones) {
    double area = 0;
    for (const auto& s : b.sites) area += s.area_mm2;
    const bool ok = b.status == BoneStatus::Ok;
    char line[400];
    std::snprintf(line, sizeof line,
                  "  %-11s %-7s %11.3f %8.2f %9.2f %13.3f %12.3f %13.3f %6zu %9.1f %12d%s\n",
                  label_stem(b.label, convention).c_str(), to_string(b.status), b.registration.rmse_mm,
                  rotation_angle_deg(b.transform.rotation), b.centroid_shift_mm, b.hausdorff.symmetric_mm,
                  b.distance.min_mm, b.max_tex_diff, b.sites.size(), area, b.ramris_estimate,
                  ok ? "" : ("  (" + describe_outcome(b.status, b.reason) + ")").c_str());
    os << line;
  }
}

void warn_truncated(const std::map<int, std::vector<std::string>>& truncated, LabelConvention convention) {
  for (const auto& [label, axes] : truncated) {
    std::string where;
    for (const auto& a : axes) where += (where.empty() ? "" : ", ") + a;
    std::cerr << "osteomap: " << label_stem(label, convention) << " (label " << label
              << ") touches the volume's border (" << where
              << "): cut by the field of view; its figures are flagged in the tables' truncated_at column\n";
  }
}

std::vector<std::string> split_commas(const std::string& list) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= list.size()) {
    const auto end = std::min(list.find(',', start), list.size());
    out.push_back(list.substr(start, end - start));
    start = end + 1;
  }
  return out;
}

//! "49,50;41;42-48" → the values of body, arch, processes.
std::array<std::vector<int>, 3> parse_reference_values(const std::string& spec) {
  std::array<std::vector<int>, 3> out;
  std::size_t k = 0, start = 0;
  auto bad = [&](const std::string& why) {
    throw InvalidOption("--reference-values '" + spec + "': " + why, "reference_values");
  };
  while (start <= spec.size()) {
    const auto end = std::min(spec.find(';', start), spec.size());
    if (k == 3) bad("more than three classes (body;arch;processes)");
    for (const std::string& item : split_commas(spec.substr(start, end - start))) {
      const auto dash = item.find('-', 1);
      try {
        std::size_t u1 = 0, u2 = 0;
        const int lo = std::stoi(item.substr(0, dash), &u1);
        const int hi = dash == std::string::npos ? lo : std::stoi(item.substr(dash + 1), &u2);
        if (u1 != item.substr(0, dash).size() ||
            (dash != std::string::npos && u2 != item.size() - dash - 1) || hi < lo || hi - lo > 10000)
          throw std::invalid_argument(item);
        for (int v = lo; v <= hi; ++v) out[k].push_back(v);
      } catch (const std::exception&) {
        bad("'" + item + "' is not a value or a range a-b");
      }
    }
    ++k;
    start = end + 1;
  }
  if (k != 3) bad("needs three classes separated by ';' (body;arch;processes)");
  return out;
}

}  // namespace osteomap::cli

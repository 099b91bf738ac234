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

}  // namespace osteomap::cli

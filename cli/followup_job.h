#pragma once
// The `osteomap followup` job (also run by `osteomap demo`): files → analyse_followup → bones.csv, sites.csv,
// summary.json, the follow-up meshes with every per-vertex property.
#include <iosfwd>
#include <string>
#include <vector>

#include "osteomap/algorithms/followup.h"
#include "osteomap/core/labels.h"

namespace osteomap::cli {

struct FollowupJob {
  std::string baseline_image, baseline_labels, followup_image, followup_labels;
  std::string out_dir;
  std::string normalize = "none";  //!< none | minmax | percentile, applied to both images
  LabelConvention convention = LabelConvention::None;
  std::vector<std::string> formats{"ply", "vtk"};
  FollowupOptions options;
};

struct FollowupJobResult {
  FollowupResult result;
  std::vector<std::string> files;  //!< written, relative to out_dir
};

//! Reads and checks every input (a bad one throws before anything is written), analyses, writes.
FollowupJobResult run_followup_job(const FollowupJob& job);

//! One line per bone: registration, Hausdorff, distances, texture change, sites, RAMRIS estimate.
void print_followup_table(std::ostream& os, const FollowupJobResult& r, LabelConvention convention);

}  // namespace osteomap::cli

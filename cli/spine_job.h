#pragma once
// The `osteomap spine` job (also run by `osteomap demo`): one case or a VerSe data set → vertebrae.csv,
// regions.csv, subjects.csv, summary.json, per-vertebra meshes and SVG plots.
#include <string>
#include <vector>

#include "osteomap/algorithms/spine.h"
#include "osteomap/algorithms/spine_outliers.h"

namespace osteomap::cli {

//! One case: a CT, its vertebra mask and optionally a VerSe centroid file.
struct SpineCaseInput {
  std::string subject;  //!< subject id (the file stem before _ct for VerSe layouts)
  std::string image_path, labels_path, centroids_path;
  std::string out_subdir;  //!< where its meshes and density plots go, relative to the output folder
};

struct SpineJob {
  std::vector<SpineCaseInput> cases;
  std::string out_dir;
  std::string assume_direction;  //!< axis codes for centroid files without a direction element
  std::vector<std::string> formats{"ply", "vtk"};
  bool plots = true;
  SpineOptions spine;
  SpineOutlierOptions outliers;
};

struct SpineCaseResult {
  SpineCaseInput input;
  std::string status = "ok";  //!< "ok" or "failed: <why>"
  SpineAnalysis analysis;
  std::vector<VertebraOutlier> within;   //!< per vertebra, vs the subject's other vertebrae
  std::vector<VertebraOutlier> dataset;  //!< per vertebra, vs the same vertebra of other subjects
};

struct SpineJobResult {
  std::vector<SpineCaseResult> cases;
  std::vector<std::string> files;  //!< written, relative to out_dir
  int failed_cases = 0;
};

//! Finds every case of a VerSe layout under root: rawdata/sub-*/<prefix>_ct.nii[.gz] with
//! derivatives/sub-*/<prefix>_seg-vert_msk.nii[.gz] and (optional) <prefix>_seg-subreg_ctd.json.
//! A CT without its mask is returned with an empty labels_path (reported as failed).
//! \throw InvalidInput when root has no rawdata folder or no CT.
std::vector<SpineCaseInput> find_verse_cases(const std::string& root);

//! Runs every case (in parallel when there are several; a failing case is reported, the others go on), then
//! the outlier scores, then writes the outputs. With a single case, a bad input throws (nothing written).
SpineJobResult run_spine_job(const SpineJob& job);

}  // namespace osteomap::cli

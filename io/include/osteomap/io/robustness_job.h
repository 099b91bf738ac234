#pragma once
//! \file robustness_job.h
//! \brief `osteomap robustness`: the benchmark of mapping on noisy segmentations (robustness.h) from files
//! (or the built-in spine phantom) to its output folder. World millimetres throughout.
//!
//! Output folder (written into a temporary folder and moved into place when complete, output_folder.h):
//! - `robustness.csv`: the long-format table (dataset, model, level, strength_vox, strength_mm, seed, inside,
//!   label, bone, criterion, metric, value), clean rows first (model "clean");
//! - `summary.csv`: per (model, level, inside, criterion) the medians over bones and seeds of the main
//!   metrics (dice, hausdorff_mm, dhu_median, dhu_p95, bias_mean, and on the spine |ΔT_k|, slips,
//!   region_agreement), bones lost — the table of bench/README;
//! - `summary.json`: every parameter and seed, the inputs, every run with its notes, the warnings, the
//!   summary rows, the files, the provenance (jobs.h);
//! - `meshes/<run>_<bone>.<ext>`: the clean surfaces and the kept noisy ones (v:hu_<c>, v:hu_delta_<c>,
//!   v:match_dist_mm, and the spine's v:region, v:dist_centroid_mm);
//! - `plots/`: per model, |ΔHU| p95 and signed bias against the level (one line per criterion), the ΔHU
//!   histogram of the strongest level; on the spine, ΔT_k per vertebra and clean vs noisy densities with the
//!   thresholds marked.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "osteomap/algorithms/robustness.h"
#include "osteomap/io/provenance.h"

namespace osteomap::io {

//! The foreign meshes' way to the mapping (RobustnessOptions::mesh_transport): the soup written as the file a
//! user would bring (binary PLY tagged SPACE=RAS; binary STL for mesh_stl) and read and mapped by
//! map_mesh_file, exactly as `osteomap map --mesh` does.
MeshTransport map_mesh_transport();

struct RobustnessJob {
  std::string image_path, labels_path;  //!< the case (image and its clean mask) …
  bool phantom_spine = false;           //!< … or the built-in spine phantom (seed phantom_seed)
  std::uint64_t phantom_seed = 1;
  std::string dataset;             //!< name in the tables (default: the mask's file stem, or "phantom_spine")
  std::string normalize = "none";  //!< none | minmax | percentile (MRI)
  //! Reference subregion mask on the mask's grid (e.g. TPTBox `seg-subreg`): reference_agreement rows;
  //! its values per class are options.reference_values. Empty: none.
  std::string reference_path;
  //! Pick options.convention from the mask: the one spine convention that fits it (spine_conventions_that_fit
  //! of its label boxes: names, order, one vertebra per label; the spine analysis then runs), none when no
  //! or several fit (a warning says so). The phantom is VerSe. Under total_mr, whose label 19 is every
  //! vertebra, the bones are compared as plain bones, with a warning.
  bool detect_convention = false;
  std::string out_dir;
  std::vector<std::string> formats{"ply"};  //!< mesh formats of the kept surfaces (empty: no meshes)
  bool plots = true;
  RobustnessOptions options;
  std::function<void(const std::string&)> progress;
  Invocation
      invocation;  //!< the command line, for summary.json's provenance (jobs.h; empty for a library call)
};

struct RobustnessJobResult {
  RobustnessResult result;
  std::string dataset;
  std::vector<std::string> files;  //!< relative to out_dir
  Provenance provenance;           //!< summary.json's "provenance" block (jobs.h)
};

//! Reads and checks the inputs (the mask a label map; a spine convention that fits; the image on its grid),
//! runs the benchmark and writes the folder above. \throw osteomap::Error naming the file or the option.
RobustnessJobResult run_robustness_job(const RobustnessJob& job);

}  // namespace osteomap::io

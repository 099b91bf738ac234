#pragma once
//! \file jobs.h
//! \brief What each `osteomap` command runs, from files to its output folder: read and check every input,
//! run the library's algorithm, write the report (reports.h). A C++ caller or a binding runs exactly what the
//! command line runs. World millimetres throughout.
//!
//! Every job reads and checks all its inputs and computes everything before it writes anything: a bad input
//! throws (osteomap::Error naming the file) and leaves no output. The report is written into a temporary
//! folder and moved into the output folder only when complete (output_folder.h), so a failure while writing
//! (a full disk, a signal) leaves no partial set of outputs, and no output ever replaces an input. Errors
//! about an option name the option field (InvalidOption::input()).
//!
//! Provenance. Every job's summary.json ends with a "provenance" block (provenance.h): the osteomap build,
//! the host, the UTC start time, `invocation` (the command line and every option's value; the command line
//! fills it, a library caller may leave it empty), the job's own fields (paths, output folder, formats, …:
//! for a library caller, what it asked for), each input's path, size and SHA-256, the worker threads, and the
//! wall time per stage in ms: "read", "hash_inputs", then the job's own ("surfaces", "texture" for mesh and
//! map; "surfaces", "texture_regions" for spine, "read_surfaces_texture_regions" when a data set's cases run
//! in parallel; "surfaces", "registration_texture" for followup; "benchmark" for robustness), "write" (every
//! file before summary.json).
//!
//! Progress. `progress` receives one line per step and per bone: per bone mapped (map), per vertebra of each
//! subject (spine, from the worker thread of its case), per bone (followup), per noisy run ended
//! (robustness, from worker threads). A printer must therefore be thread-safe. The same record is returned in
//! the job's result (`provenance`). It is the one part of the outputs that differs between two runs on the
//! same inputs; everything else is byte-identical for any thread count.
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/followup.h"
#include "osteomap/algorithms/map_surfaces.h"
#include "osteomap/algorithms/spine_dataset.h"
#include "osteomap/io/provenance.h"
#include "osteomap/io/reports.h"

namespace osteomap::io {

//! Receives one line of progress ("mapping L3 (12034 vertices)"); may be called from worker threads.
using Progress = std::function<void(const std::string&)>;

//! Reads an image and normalises its intensities to [0, 1]: how = "none", "minmax" or "percentile"
//! (normalize_intensities). \throw IoError / InvalidInput naming the file; InvalidOption for another `how`.
ImageVolume read_image_normalised(const std::string& path, const std::string& how);

//! read_labels, then refuses a volume that is not a label mask (an image given as --labels: negative values,
//! too many labels; require_label_map). A folder is read by read_label_folder (TotalSegmentator's per-class
//! masks); what it reports (overlapping masks) is appended to `warnings` when given.
//! \throw IoError / InvalidInput naming the file.
LabelVolume read_label_mask(const std::string& path, std::vector<std::string>* warnings = nullptr);

// --- osteomap mesh ---------------------------------------------------------------------------------------

struct MeshJob {
  std::string labels_path;
  std::string image_path;  //!< optional: checked to share the mask's grid
  std::string out_dir;
  MeshReportOptions report;        //!< convention, formats
  ExtractSurfacesOptions extract;  //!< its `labels`: which labels (empty = all)
  Progress progress;
  Invocation invocation;  //!< the command line, for summary.json's provenance (empty for a library call)
};
//! Label → where it touches the volume's border ("i=0", "k=max", …; followup: "baseline k=max"): a bone cut
//! by the field of view. Its figures are written, flagged in the tables' `truncated_at` column.
using TruncatedLabels = std::map<int, std::vector<std::string>>;

struct MeshJobResult {
  ExtractSurfacesResult surfaces;
  std::vector<std::string> files;  //!< relative to out_dir
  TruncatedLabels truncated;       //!< the extracted labels that touch the border
  //! Labels with islands or closed cavities, requested labels absent (also in meshes.csv "warnings").
  std::vector<std::string> warnings;
  Provenance provenance;  //!< as written in summary.json
};
MeshJobResult run_mesh_job(const MeshJob& job);

// --- osteomap map ----------------------------------------------------------------------------------------

struct MapJob {
  std::string image_path;
  std::string labels_path;  //!< surfaces from a mask …
  std::string mesh_path;    //!< … or one mesh from the user's pipeline (world mm)
  std::string normalize = "none";
  std::string out_dir;
  MeshReportOptions report;
  MapSurfacesOptions options;
  Progress progress;
  Invocation invocation;  //!< the command line, for summary.json's provenance (empty for a library call)
};
struct MapJobResult {
  MapSurfacesResult result;
  std::string mesh_stem;  //!< the --mesh file's stem ("" for surfaces from a mask)
  std::vector<std::string> files;
  //! What the inputs made doubtful (also in summary.json): a mesh without a SPACE tag that lies mostly
  //! outside the image while its LPS mirror lies inside it; what reading a --mesh repaired or reoriented
  //! (MeshReadReport::notes); a label with islands or closed cavities, a requested label absent; the
  //! texture's warnings (MapTextureResult::warnings: an inverted mesh, a criterion without values, a high
  //! euclidean tie rate), each prefixed by its bone or file.
  std::vector<std::string> warnings;
  Provenance provenance;  //!< as written in summary.json
};
MapJobResult run_map_job(const MapJob& job);

//! What `osteomap map --mesh` does with one mesh file: read it as the inside test needs (strictly under the
//! exact test; under winding/auto as a triangle soup, orientation repaired), an inside-out mesh reoriented,
//! reserved input columns renamed, the LPS hint when an untagged mesh fits the image only mirrored; then
//! map_texture. `bytes`, when given, are the file's content (`path` names it and its extension the format).
struct MeshFileMapping {
  MappedSurface surface;              //!< label 0; mesh, texture, stats (vertices, faces)
  std::vector<std::string> warnings;  //!< reading notes and texture warnings, each prefixed by the path
};
//! \throw IoError / InvalidInput naming the file (what the reader or the mapping refuses).
MeshFileMapping map_mesh_file(const std::string& path, const ImageVolume& image, const MapTextureOptions& map,
                              const std::string* bytes = nullptr, const Progress& progress = {});

// --- osteomap spine --------------------------------------------------------------------------------------

struct SpineJob {
  std::vector<SpineCaseFiles> cases;  //!< one case, a VerSe layout (find_verse_cases) or a manifest
  std::string assume_direction;       //!< axis codes for centroid files without a direction element
  std::string out_dir;
  std::vector<std::string> formats{"ply", "vtk"};
  bool plots = true;
  SpineDatasetOptions options;  //!< with a single case, fail_fast is set: a bad input throws
  Progress progress;
  Invocation invocation;  //!< the command line, for summary.json's provenance (empty for a library call)
};
struct SpineJobResult {
  SpineDatasetResult result;
  std::vector<std::string> files;
  Provenance provenance;  //!< as written in summary.json
};
SpineJobResult run_spine_job(const SpineJob& job);

// --- osteomap followup -----------------------------------------------------------------------------------

struct FollowupJob {
  std::string baseline_image, baseline_labels, followup_image, followup_labels;
  std::string normalize = "none";  //!< none | minmax | percentile, applied to both images
  std::string out_dir;
  LabelConvention convention = LabelConvention::None;
  std::vector<std::string> formats{"ply", "vtk"};
  FollowupOptions options;
  Progress progress;
  Invocation invocation;  //!< the command line, for summary.json's provenance (empty for a library call)
};
struct FollowupJobResult {
  FollowupResult result;
  std::vector<std::string> files;
  TruncatedLabels truncated;  //!< bones that touch the border of either exam
  Provenance provenance;      //!< as written in summary.json
};
FollowupJobResult run_followup_job(const FollowupJob& job);

}  // namespace osteomap::io

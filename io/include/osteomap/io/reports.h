#pragma once
//! \file reports.h
//! \brief The output folders of osteomap's commands: meshes, CSV tables and summary.json, written from the
//! library's results. Each table is written from one column list that emits its CSV file and its JSON rows in
//! summary.json alike (same names, same values; JSON numbers at full precision, null for NaN).
//!
//! Units everywhere: world millimetres in the NIfTI RAS+ scanner frame, mm² and mm³, grey levels as stored in
//! the image (HU for CT). Every file is written atomically (temporary file, then rename), so a file is
//! either complete or absent. Paths returned are relative to the report folder.
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/followup.h"
#include "osteomap/algorithms/map_surfaces.h"
#include "osteomap/algorithms/spine_dataset.h"
#include "osteomap/core/labels.h"
#include "osteomap/io/provenance.h"

namespace osteomap::io {

//! The "provenance" block of a summary.json (provenance.h): called once, just before summary.json is written,
//! so that the stage times include the writing of every other file. Empty: no provenance block.
using ProvenanceSource = std::function<Provenance()>;

//! Mesh file formats the writers know (by extension).
//! \throw InvalidOption on another name ("--format '<list>': unknown mesh format 'x'").
std::vector<std::string> parse_mesh_formats(const std::string& comma_list);

// --- mesh ------------------------------------------------------------------------------------------------

struct MeshReportOptions {
  LabelConvention convention = LabelConvention::None;  //!< file stems and names (label_stem)
  std::vector<std::string> formats{"ply", "vtk"};      //!< mesh files per surface
  std::map<int, std::vector<std::string>> truncated;   //!< label → border contacts (column truncated_at)
  // What write_mesh_report's summary.json says about the run (run_mesh_job sets them; map ignores them):
  std::string labels_path, image_path;  //!< the inputs ("" when not used)
  ExtractSurfacesOptions extract;       //!< as run
  std::vector<std::string> warnings;    //!< islands, cavities, requested labels absent
  ProvenanceSource provenance;
};

//! DIR/<stem>.<ext> per surface, DIR/meshes.csv (label, name, file, vertices, faces, area_mm2,
//! volume_mm3, voxel_volume_mm3, volume_diff_pct, voxels, components, genus, iso_level) and DIR/summary.json
//! (inputs, options, the meshes.csv rows, warnings, files, provenance).
std::vector<std::string> write_mesh_report(const std::string& dir, const std::vector<LabelSurface>& surfaces,
                                           const MeshReportOptions& options = {});

// --- map -------------------------------------------------------------------------------------------------

//! What a map report says about its inputs (summary.json).
struct MapReportInputs {
  std::string image, labels, mesh;  //!< paths ("" when not used)
  std::string normalize = "none";   //!< intensity normalisation applied to the image
};

struct MapReportOptions {
  MeshReportOptions mesh;
  //! The stem of the one mesh of `map --mesh` (its surfaces then have label 0 and no meshes.csv row).
  std::string mesh_stem;
  MapReportInputs inputs;
  MapSurfacesOptions options;         //!< as run (for summary.json)
  std::vector<std::string> warnings;  //!< summary.json "warnings" (e.g. an untagged mesh that fits as LPS)
  ProvenanceSource provenance;
};

//! DIR/<stem>.<ext> per bone (every per-vertex property of map_texture), DIR/texture.csv (one row per bone
//! and criterion: vertices, valid, missing, mean, median, std, p5, p95, outside_volume, inside_method,
//! inside_reason), DIR/meshes.csv when the surfaces came from a mask, and DIR/summary.json.
std::vector<std::string> write_map_report(const std::string& dir, const MapSurfacesResult& result,
                                          const MapReportOptions& options);

// --- spine -----------------------------------------------------------------------------------------------

//! The files of one spine case (for subjects.csv and summary.json) and where its meshes and plots go.
struct SpineCaseFiles {
  std::string subject;
  std::string image, labels, centroids;  //!< paths ("" = none)
  std::string out_subdir;                //!< relative to the report folder ("" = the folder itself)
  //! A reference subregion mask on the mask's grid ("" = none): SpineOptions::reference.
  std::string reference;
};

struct SpineReportOptions {
  std::vector<SpineCaseFiles> cases;  //!< one per case, in the result's order
  std::vector<std::string> formats{"ply", "vtk"};
  bool plots = true;            //!< SVG density and (T, HU) plots
  SpineDatasetOptions options;  //!< as run
  ProvenanceSource provenance;
  //! The data-set step (spine_dataset.h in io, `osteomap spine-dataset`): per case and vertebra, the files
  //! its own run already wrote (meshes, density plot; paths relative to the report folder). When given, they
  //! are listed and nothing per case is written; empty: each case's meshes and density plots are written.
  std::vector<std::vector<std::vector<std::string>>> case_files;
};

//! DIR/vertebrae.csv, regions.csv, subjects.csv, summary.json, <subdir>/meshes/<name>.<ext>,
//! <subdir>/plots/density_<name>.svg and plots/th_<criterion>.svg (see the README's `osteomap spine`).
std::vector<std::string> write_spine_report(const std::string& dir, const SpineDatasetResult& result,
                                            const SpineReportOptions& options);

// --- follow-up -------------------------------------------------------------------------------------------

struct FollowupReportOptions {
  std::string baseline_image, baseline_labels, followup_image, followup_labels;  //!< paths
  std::string normalize = "none";
  LabelConvention convention = LabelConvention::None;
  std::vector<std::string> formats{"ply", "vtk"};
  FollowupOptions options;                            //!< as run
  std::map<int, std::vector<std::string>> truncated;  //!< label → border contacts (column truncated_at)
  ProvenanceSource provenance;
};

//! DIR/bones.csv, DIR/sites.csv, DIR/summary.json, DIR/meshes/<bone>.<ext> (the follow-up surfaces with every
//! per-vertex property of analyse_followup).
std::vector<std::string> write_followup_report(const std::string& dir, const FollowupResult& result,
                                               const FollowupReportOptions& options);

}  // namespace osteomap::io

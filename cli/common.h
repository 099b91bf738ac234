#pragma once
// Jobs shared between subcommands (the demo runs the same jobs as the individual commands).
#include <string>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/mesh_fwd.h"

namespace CLI {
class App;
}

namespace osteomap::cli {

struct MeshJob {
  std::string labels_path;
  std::string image_path;  // optional: checked to share the mask's grid
  std::vector<int> only;
  LabelConvention convention = LabelConvention::None;
  std::vector<std::string> formats{"ply", "vtk"};
  std::string out_dir;
  ExtractSurfacesOptions extract;
};

struct MeshJobResult {
  std::vector<LabelSurface> surfaces;
  std::string csv_path;
};

//! Reads, validates, extracts, then writes (nothing is written when an input is bad).
MeshJobResult run_mesh_job(const MeshJob& job);
//! Extracts the job's surfaces from an already read mask (messages prefixed with the mask's path).
ExtractSurfacesResult extract_job(const MeshJob& job, const LabelVolume& labels);
//! Writes DIR/<stem>.<ext> for each of the job's formats; returns the file names.
std::vector<std::string> write_surface_meshes(const MeshJob& job, const std::string& stem, const Mesh& mesh);
//! Writes DIR/meshes.csv; returns its path.
std::string write_meshes_csv(const MeshJob& job, const std::vector<LabelSurface>& surfaces);
//! Options of extract_surfaces as CLI flags (--sigma, --largest-component, --decimate, --remesh).
void add_extract_options(CLI::App& cmd, MeshJob& job);
std::vector<std::string> parse_formats(const std::string& list);

//! A surface with its texture-mapping result.
struct MappedBone {
  std::string stem;  // file stem (L3, label_22, or the --mesh file's stem)
  int label = 0;     // 0 for --mesh
  std::shared_ptr<Mesh> mesh;
  MapTextureResult result;
};
//! Reads an image and normalises its intensities to [0, 1]: how = "none", "minmax" or "percentile"
//! (normalize_intensities); a failure names the file.
ImageVolume read_image_normalised(const std::string& path, const std::string& how);

//! Writes texture.csv: one row per bone and criterion.
void write_texture_csv(const std::string& path, const std::vector<MappedBone>& bones, LabelConvention conv);

}  // namespace osteomap::cli

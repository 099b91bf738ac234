#pragma once
// Jobs shared between subcommands (the demo runs the same jobs as the individual commands).
#include <string>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/core/labels.h"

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
//! Options of extract_surfaces as CLI flags (--sigma, --largest-component, --decimate, --remesh).
void add_extract_options(CLI::App& cmd, MeshJob& job);
std::vector<std::string> parse_formats(const std::string& list);

}  // namespace osteomap::cli

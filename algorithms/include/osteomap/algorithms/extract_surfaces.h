#pragma once
//! \file extract_surfaces.h
//! \brief Label map → one closed, 2-manifold, outward-oriented triangle mesh per label, in world mm.
//!
//! Method. Each label is cropped to its bounding box (padded by one voxel, so labels touching the volume
//! border close too) and turned into a scalar field f on the voxel centres: the label's indicator
//! optionally Gaussian-smoothed (sub-voxel smoothing), then *clamped* so that f ≥ ½ + m on every voxel of
//! the label and f ≤ ½ − m on every other voxel. Marching cubes at ½, with a table generated so that every
//! ambiguous face separates the label's voxels (6-connected foreground, 26-connected background), gives a
//! surface that:
//! - separates exactly the label's voxel centres from all others ("correct to the last voxel": each voxel
//!   centre of the label is inside the mesh, every other one outside);
//! - is closed and 2-manifold for any binary mask (every grid-edge vertex has one polygon per adjacent cube);
//! - has no degenerate face (its vertices lie strictly inside distinct cube edges).
//! With preserve_volume (default) the iso-level is moved within [½ − m/2, ½ + m/2], which moves vertices
//! along their edges but changes neither connectivity nor which voxels are inside, until the enclosed
//! volume equals the voxel volume: Gaussian smoothing otherwise shrinks convex parts.
//! Vertices are mapped to world mm through the grid's full affine; faces are oriented outward even when the
//! affine is a reflection (negative determinant).
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {
struct LabelBox;  // label_checks.h
}

namespace osteomap {

struct ExtractSurfacesOptions {
  std::vector<int> labels;           //!< labels to extract; empty = every non-zero label present
  double smoothing_sigma_vox = 0.7;  //!< Gaussian pre-smoothing σ in voxels (0 = none, plain binary MC)
  double clamp_margin = 0.25;   //!< m in (0, ½): field clamped to ≥ ½+m inside, ≤ ½−m outside; a
                                //!< wide margin keeps thin parts from shrinking under the smoothing
  bool preserve_volume = true;  //!< choose the iso-level in [½ − m/2, ½ + m/2] so that the enclosed
                                //!< volume equals the voxel volume (or comes nearest to it)
  int relax_iterations = 5;     //!< constrained smoothing passes: vertices slide along their grid
                                //!< edges toward their neighbours' mean (0 = off)
  bool largest_component_only = false;  //!< keep only the component of largest enclosed volume (islands
                                        //!< and closed cavities dropped)
  bool fill_cavities = false;           //!< drop the closed cavities (inner shells: components of negative
                                        //!< signed volume), as if the label's holes were filled
  bool skip_absent_labels = false;      //!< a requested label absent from the map is skipped with a warning
                                        //!< (ExtractSurfacesResult::warnings) instead of refused
  double decimate_ratio = 1.0;  //!< (0,1]: keep this fraction of edges by CGAL edge collapse (1 = off)
  double remesh_edge_mm = 0.0;  //!< > 0: CGAL isotropic remeshing to this target edge length (mm)
  bool parallel = true;         //!< labels in parallel (TBB); results identical either way
};

//! Figures of one label's surface.
struct SurfaceStats {
  std::int64_t vertices = 0;
  std::int64_t faces = 0;
  double area_mm2 = 0.0;
  double volume_mm3 = 0.0;        //!< enclosed volume of the mesh
  double voxel_volume_mm3 = 0.0;  //!< voxel count × voxel volume
  std::int64_t voxels = 0;
  int components = 0;  //!< connected components of the mesh
  int genus = 0;       //!< total genus Σ g_i, from χ = V − E + F = Σ (2 − 2 g_i)
};

struct LabelSurface {
  int label = 0;
  std::shared_ptr<Mesh> mesh;  //!< world mm, outward faces
  double iso_level = 0.5;      //!< iso-level used (see ExtractSurfacesOptions::preserve_volume)
  SurfaceStats stats;
  int cavities = 0;  //!< closed cavities (components of negative signed volume) in the surface
  //! What noise may have put into the surface, one line each ("label 3: 4 components …"): more than one
  //! component of positive volume (islands; largest_component_only keeps the largest), closed cavities
  //! (fill_cavities drops them).
  std::vector<std::string> warnings;
};

struct ExtractSurfacesResult {
  std::vector<LabelSurface> surfaces;  //!< in increasing label order
  std::vector<std::string> warnings;   //!< requested labels skipped as absent (skip_absent_labels)
};

//! Extracts the surfaces of the requested labels.
//! \throw InvalidInput when a requested label is absent from the map (naming it; unless
//!        skip_absent_labels), or the map is empty.
ExtractSurfacesResult extract_surfaces(const LabelVolume& labels, const ExtractSurfacesOptions& options = {});
//! The same, with the mask's label_boxes (label_checks.h) already at hand (analyse_spine has them): the
//! volume is not scanned again.
ExtractSurfacesResult extract_surfaces(const LabelVolume& labels, const std::map<int, LabelBox>& boxes,
                                       const ExtractSurfacesOptions& options);

//! Every distinct non-zero label of the map, increasing.
std::vector<int> labels_present(const LabelVolume& labels);

//! Surface statistics of any closed mesh (voxel fields left zero).
//! \throw InvalidInput on a face that is not a triangle ("surface_stats: face N is not a triangle").
SurfaceStats surface_stats(const Mesh& mesh);

}  // namespace osteomap

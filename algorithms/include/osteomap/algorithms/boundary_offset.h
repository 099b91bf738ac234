#pragma once
//! \file boundary_offset.h
//! \brief Where the image's own edge lies against a bone surface: a check that the mask's boundary is where
//! the grey levels say the bone ends.
//!
//! A mask grown or shrunk by about a voxel (what automatic segmenters often do, and what the robustness
//! benchmark's `surface_offset`, `dilate*` and `erode*` models simulate) moves the whole surface off the
//! image's edge in one direction; the internal and external criteria then read the wrong tissue with every
//! status ok. This check sees it from the image alone, for any contrast: at each vertex the grey-level
//! profile along the outward normal (from −reach to +reach voxels, trilinear on the image smoothed by σ) is
//! differentiated, and the position of its strongest step (largest |dI/dt|, refined by a parabola through
//! its neighbours) is the vertex's offset. Positive: the edge lies outside the surface (the surface is
//! inside the bone: the mask is too small); negative: the edge lies inside (the mask is too large). The
//! bone's figure is the median over the vertices whose profile lies within the image. One "voxel" is the
//! cube root of the voxel volume. Units: world millimetres in the NIfTI RAS+ frame for the mesh; the result
//! in voxels and in mm. A profile whose largest step is below 1e-4 of its grey level (a flat image) has no
//! edge and is not counted.
//!
//! What it cannot see: a surface that follows another edge (a thin cortex has two, bone–cortex and
//! cortex–soft tissue, a voxel or two apart on MRI); a median within the warning distance then says nothing.
//! It is a check, not a correction: the surface is never moved.
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

struct BoundaryOffsetOptions {
  double reach_vox = 2.0;            //!< the profile spans [−reach, +reach] voxels along the normal
  double step_vox = 0.25;            //!< sample spacing of the profile, voxels
  double smoothing_sigma_vox = 0.5;  //!< Gaussian σ of the image before sampling (noise), voxels
  double warn_vox = 0.5;             //!< a |median offset| at least this large gives the warning
  bool parallel = true;
};

struct BoundaryOffsetResult {
  double median_vox = std::numeric_limits<double>::quiet_NaN();  //!< + edge outside the surface, − inside
  double median_mm = std::numeric_limits<double>::quiet_NaN();
  //! Share of the profiled vertices whose offset lies on the median's side by at least half the warning
  //! distance: how uniform the shift is.
  double same_side_fraction = std::numeric_limits<double>::quiet_NaN();
  std::int64_t vertices_profiled = 0;
  std::vector<double> offset_vox;  //!< per vertex (index = vertex index), NaN where not profiled
  std::string warning;             //!< empty unless |median_vox| ≥ warn_vox
};

//! The check above. \throw InvalidInput for bad options (reach or step not positive, step > reach).
BoundaryOffsetResult boundary_offset(const Mesh& mesh, const ImageVolume& image,
                                     const BoundaryOffsetOptions& options = {});

}  // namespace osteomap

#pragma once
//! \file mask_noise.h
//! \brief Seeded perturbations of a label mask — the errors automatic segmenters make — and the agreement
//! of two masks (Dice, Hausdorff). The noise models of `osteomap robustness` (robustness.h).
//!
//! Every model acts on the labels listed (empty = every non-zero label present) and leaves the image grid
//! unchanged. A model's strength is a `level` in the model's own unit (see MaskNoiseModel); the result also
//! gives it in voxels and in millimetres, with one "voxel" = the cube root of the voxel volume (mm), so that
//! anisotropic grids are comparable. Random choices use a counter-based generator keyed by (seed, model,
//! label, voxel index): the result depends on the seed only, never on the thread count or on the order the
//! voxels are visited. Level 0 (or a count of 0) returns the mask unchanged, byte for byte.
//!
//! Units: world millimetres through the grid's affine (distances between voxel centres are measured in mm,
//! so oblique and anisotropic grids are respected).
#include <cstdint>
#include <string>
#include <vector>

#include "osteomap/core/volume.h"

namespace osteomap {

//! The noise models. The unit of `level` is given for each.
enum class MaskNoiseModel {
  //! level = probability p ∈ [0, 1]: each boundary voxel of a label (a label voxel with a 6-neighbour of
  //! another value, or a voxel of another value with a 6-neighbour in the label) takes, with probability p,
  //! the value of one of its differing 6-neighbours (chosen at random). Both directions: the label grows and
  //! shrinks by single voxels (the "random boundary flips" of real segmenters; Dice 0.97–0.99 at p ≈ 0.1–0.3).
  BoundaryFlips,
  //! level = signed offset δ in voxels (typically −1 … +1; > 0 grows): the label becomes the set of voxel
  //! centres whose signed distance (mm, negative inside) to the label's clean surface (extract_surfaces with
  //! default options, the surface the pipeline builds) is < δ · voxel. δ = 0 is the clean mask; a larger δ
  //! gives a superset; sub-voxel δ already moves voxels (centres lie at every sub-voxel distance from a
  //! smoothed surface), so curves exist below the 1-voxel breaking point. Grows only into background (0).
  SurfaceOffset,
  //! level = n iterations (integer ≥ 0) of binary dilation into background (0) with the 6-connected
  //! (face) structuring element; other labels are never overwritten.
  Dilate6,
  Dilate26,  //!< the same with the 26-connected (3×3×3) element
  //! level = n iterations of binary erosion with the 6-connected element: a label voxel with a 6-neighbour
  //! (within the grid) not of the label becomes background. Voxels at the grid border count the outside
  //! as the label's (the field of view does not erode).
  Erode6,
  Erode26,  //!< the same with the 26-connected element
  //! level = number of islands per label: balls of radius `blob_radius_vox` voxels set to the label, centred
  //! at random background voxels at a distance in (blob_radius + 1, blob_radius + 1 + shell_vox] voxels
  //! from the label (spurious islands near the bone, disconnected from it). Only background is overwritten.
  Islands,
  //! level = number of closed cavities per label: balls of radius `blob_radius_vox` set to background,
  //! centred at random label voxels whose distance to the label's boundary exceeds blob_radius + 1 voxels
  //! (so every cavity is closed, enclosed by the label). Fewer when the label has no room (the result says).
  Cavities,
  //! level = amplitude A in voxels: the label becomes the voxel centres whose signed distance to the clean
  //! surface (as SurfaceOffset) is < A · voxel · g(x), g a smooth random field in [−1, 1] (a seeded sum of
  //! `field_modes` cosines with wavelengths ≥ `wavelength_mm`, normalised to max |g| = 1 over the grid).
  //! A smooth, low-frequency boundary displacement (a segmenter's systematic local error).
  SmoothDisplacement,
  //! level = depth d in voxels: where two listed labels touch (6-neighbours), each voxel of either label
  //! within d voxels (mm distance ≤ d · voxel) of the other label is given to the other label with
  //! probability ½ (label swaps at vertebra contacts). No effect on labels that touch nothing.
  ContactSwaps,
  //! level = probability p ∈ [0, 1] per slice: along the slice axis (the array axis of largest spacing;
  //! axis 2 on ties), each slice is dropped with probability p — its listed labels set to background (a
  //! slice the segmenter missed).
  SliceDropout,
};

const char* to_string(MaskNoiseModel m);  //!< "boundary_flips", "surface_offset", "dilate6", …
//! \throw InvalidInput on an unknown name (listing the valid ones).
MaskNoiseModel parse_mask_noise_model(const std::string& name);
//! Every model, in declaration order.
std::vector<MaskNoiseModel> all_mask_noise_models();

struct MaskNoiseOptions {
  MaskNoiseModel model = MaskNoiseModel::BoundaryFlips;
  double level = 0.0;          //!< strength, in the model's unit (see MaskNoiseModel)
  std::uint64_t seed = 1;      //!< same seed → same mask, for any thread count
  std::vector<int> labels;     //!< labels perturbed (empty = every non-zero label present)
  double blob_radius_vox = 1.5;  //!< Islands / Cavities: ball radius (voxels)
  double shell_vox = 4.0;        //!< Islands: how far beyond the label the islands may lie (voxels)
  double wavelength_mm = 20.0;   //!< SmoothDisplacement: shortest wavelength of the field
  int field_modes = 8;           //!< SmoothDisplacement: number of cosines in the field
  bool parallel = true;          //!< TBB; the same bytes either way
};

struct MaskNoiseResult {
  LabelVolume mask;              //!< the perturbed mask (same grid)
  double strength_vox = 0.0;     //!< the level as a length in voxels where it is one (offsets, iterations,
                                 //!< radii, depth), else 0
  double strength_mm = 0.0;      //!< the same in mm (strength_vox × voxel)
  std::int64_t voxels_changed = 0;
  //! What the model could not do as asked ("label 3: 2 of 4 cavities placed: no room"), one line each.
  std::vector<std::string> notes;
};

//! Applies one noise model to a mask.
//! \throw InvalidInput on a level outside the model's range (p ∉ [0, 1], negative count, |δ| > 10 voxels,
//!        non-finite), a listed label absent from the mask, or an empty mask.
MaskNoiseResult perturb_mask(const LabelVolume& mask, const MaskNoiseOptions& options);

//! Agreement of one label between two masks on the same grid.
struct MaskAgreement {
  int label = 0;
  std::int64_t voxels_a = 0, voxels_b = 0;
  double dice = 1.0;           //!< 2|A∩B| / (|A| + |B|); 1 when both are empty; 0 when exactly one is
  //! Symmetric Hausdorff distance (mm) between the two voxel sets' boundary voxel centres (a boundary voxel
  //! has a 6-neighbour, or the grid's border, outside the set); exact nearest-neighbour distances between
  //! the two sets of world-mm centres. Infinity when exactly one set is empty, 0 when both are.
  double hausdorff_mm = 0.0;
  double mean_surface_distance_mm = 0.0;  //!< symmetric mean of the boundary-centre distances (mm)
};

//! \throw InvalidInput when the grids differ.
MaskAgreement mask_agreement(const LabelVolume& a, const LabelVolume& b, int label);

}  // namespace osteomap

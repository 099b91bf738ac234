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

#include "osteomap/core/enum_names.h"
#include "osteomap/core/volume.h"

namespace osteomap {

//! The noise models. The unit of `level` is given for each.
enum class MaskNoiseModel {
  //! level = probability p ∈ [0, 1]: each boundary voxel of a label (a label voxel with a 6-neighbour of
  //! another value, or a voxel of another value with a 6-neighbour in the label) takes, with probability p,
  //! the value of one of its differing 6-neighbours (chosen at random, each differing neighbour equally
  //! likely). Both directions: the label grows and shrinks by single voxels (the "random boundary flips" of
  //! real segmenters; Dice 0.97–0.99 at p ≈ 0.1–0.3). Every decision reads the clean mask (simultaneous
  //! update). Values move only between listed labels and background: a voxel of an unlisted label never
  //! changes and is never copied.
  BoundaryFlips,
  //! level = signed offset δ in voxels (typically −1 … +1; > 0 grows): the label becomes the set of voxel
  //! centres whose signed distance (mm, negative inside) to the label's clean surface (extract_surfaces with
  //! default options, the surface the pipeline builds) is < δ · voxel. δ = 0 is the clean mask; a larger δ
  //! gives a superset; sub-voxel δ already moves voxels (centres lie at every sub-voxel distance from a
  //! smoothed surface), so curves exist below the 1-voxel breaking point. Grows only into background (0);
  //! a background voxel wanted by two labels goes to the one with the smaller distance (then the smaller
  //! label). The distance is exact (CGAL AABB tree on the label's mesh); the sign is the voxel's membership.
  SurfaceOffset,
  //! level = n iterations (integer ≥ 0) of binary dilation into background (0) with the 6-connected
  //! (face) structuring element; other labels are never overwritten. Each iteration reads the previous
  //! one's mask; a background voxel next to two listed labels takes the smaller label.
  Dilate6,
  Dilate26,  //!< the same with the 26-connected (3×3×3) element
  //! level = n iterations of binary erosion with the 6-connected element: a label voxel with a 6-neighbour
  //! (within the grid) not of the label becomes background. Voxels at the grid border count the outside
  //! as the label's (the field of view does not erode).
  Erode6,
  Erode26,  //!< the same with the 26-connected element
  //! level = number of islands per label (integer ≥ 0): balls (voxel centres within r = blob_radius_vox ·
  //! voxel mm of the centre) set to the label, centred at random background voxels whose distance to the
  //! label's voxels is in (r + s, r + s + shell_vox · voxel] mm, s the largest spacing (= (blob_radius + 1,
  //! blob_radius + 1 + shell_vox] voxels on an isotropic grid): spurious islands near the bone. A ball is
  //! placed only when every voxel of it is background and none is a 6-neighbour of the label (its clean
  //! voxels or an earlier island), so each island is one new 6-connected component of the label. Centres
  //! are tried in the order of a random key per voxel; fewer when there is no room (the result says).
  Islands,
  //! level = number of closed cavities per label (integer ≥ 0): balls of radius r (as Islands) set to
  //! background, centred at random label voxels farther than r + s mm from the label's boundary voxels
  //! (label voxels with a 6-neighbour outside the label or beyond the grid). A ball is placed only when it
  //! and its 26-neighbour ring lie in the label, inside the grid: every cavity is closed (separated from all
  //! other background even under 26-connectivity, as the surfaces see it) and cavities never touch. Fewer
  //! when the label has no room (the result says).
  Cavities,
  //! level = amplitude A in voxels: the label becomes the voxel centres whose signed distance to the clean
  //! surface (as SurfaceOffset) is < A · voxel · g(x), g a smooth random field in [−1, 1] (a seeded sum of
  //! `field_modes` cosines with wavelengths ≥ `wavelength_mm`, normalised to max |g| = 1 over the grid's
  //! voxel centres; one field for every label, keyed by the seed; see internal/smooth_field.h). Level
  //! A ∈ [0, 10]. A smooth, low-frequency boundary displacement (a segmenter's systematic local error).
  //! Where g > 0 the label grows into background only (conflicts as SurfaceOffset), where g < 0 it shrinks.
  SmoothDisplacement,
  //! level = depth d in voxels (∈ [0, 10]): where two listed labels L and M touch (6-neighbours), each voxel
  //! of L or M within d · voxel mm of the contact — of the centre of a face shared by a voxel of L and a
  //! voxel of M (the midpoint of their centres) — is given to the other label with probability ½ (label
  //! swaps at vertebra contacts): d = 1 reaches the first layer on each side (at half a spacing), d = 2 two
  //! layers on an isotropic grid. A voxel near several contacts goes to the nearest (then the smaller label).
  //! Decisions read the clean mask. No effect on labels that touch nothing; d = 0 changes nothing.
  ContactSwaps,
  //! level = probability p ∈ [0, 1] per slice: along the slice axis (the array axis of largest spacing;
  //! the last such axis on ties, so axis 2 on an isotropic grid), each slice is dropped with probability p —
  //! its listed labels set to background (a slice the segmenter missed).
  SliceDropout,
};

template <>
struct EnumNames<MaskNoiseModel> {
  static constexpr const char* what = "mask noise model";
  static constexpr std::array<EnumName<MaskNoiseModel>, 11> names{{
      {MaskNoiseModel::BoundaryFlips, "boundary_flips"},
      {MaskNoiseModel::SurfaceOffset, "surface_offset"},
      {MaskNoiseModel::Dilate6, "dilate6"},
      {MaskNoiseModel::Dilate26, "dilate26"},
      {MaskNoiseModel::Erode6, "erode6"},
      {MaskNoiseModel::Erode26, "erode26"},
      {MaskNoiseModel::Islands, "islands"},
      {MaskNoiseModel::Cavities, "cavities"},
      {MaskNoiseModel::SmoothDisplacement, "smooth_displacement"},
      {MaskNoiseModel::ContactSwaps, "contact_swaps"},
      {MaskNoiseModel::SliceDropout, "slice_dropout"},
  }};
};
//! parse_enum. \throw InvalidOption on an unknown name (listing the valid ones).
MaskNoiseModel parse_mask_noise_model(const std::string& name);
//! Every model, in declaration order.
std::vector<MaskNoiseModel> all_mask_noise_models();
//! The slice axis of SliceDropout: the array axis of largest spacing (the last such axis on ties).
int slice_dropout_axis(const Grid& grid);

struct MaskNoiseOptions {
  MaskNoiseModel model = MaskNoiseModel::BoundaryFlips;
  double level = 0.0;            //!< strength, in the model's unit (see MaskNoiseModel)
  std::uint64_t seed = 1;        //!< same seed → same mask, for any thread count
  std::vector<int> labels;       //!< labels perturbed (empty = every non-zero label present)
  double blob_radius_vox = 1.5;  //!< Islands / Cavities: ball radius (voxels)
  double shell_vox = 4.0;        //!< Islands: how far beyond the label the islands may lie (voxels)
  double wavelength_mm = 20.0;   //!< SmoothDisplacement: shortest wavelength of the field
  int field_modes = 8;           //!< SmoothDisplacement: number of cosines in the field
  bool parallel = true;          //!< TBB; the same bytes either way
};

struct MaskNoiseResult {
  LabelVolume mask;           //!< the perturbed mask (same grid)
  double strength_vox = 0.0;  //!< the level as a length in voxels where it is one (offsets, iterations,
                              //!< radii, depth), else 0
  double strength_mm = 0.0;   //!< the same in mm (strength_vox × voxel)
  std::int64_t voxels_changed = 0;
  //! What the model could not do as asked ("label 3: 2 of 4 cavities placed: no room"), one line each.
  std::vector<std::string> notes;
};

//! Applies one noise model to a mask.
//! \throw InvalidInput on a level outside the model's range (p ∉ [0, 1], a negative or non-integer count or
//!        iteration number (≤ 1000), |δ| > 10 voxels, A or d ∉ [0, 10], non-finite), an option out of range
//!        (blob_radius_vox ∉ (0, 50], shell_vox ∉ (0, 100], wavelength_mm ≤ 0, field_modes ∉ [1, 64]) —
//!        InvalidOption naming the model, the level and the option; a listed label absent from the mask or
//!        equal to 0, or a mask with no voxel or no label.
MaskNoiseResult perturb_mask(const LabelVolume& mask, const MaskNoiseOptions& options);

//! Agreement of one label between two masks on the same grid.
struct MaskAgreement {
  int label = 0;
  std::int64_t voxels_a = 0, voxels_b = 0;
  double dice = 1.0;  //!< 2|A∩B| / (|A| + |B|); 1 when both are empty; 0 when exactly one is
  //! Symmetric Hausdorff distance (mm) between the two voxel sets' boundary voxel centres (a boundary voxel
  //! has a 6-neighbour, or the grid's border, outside the set); exact nearest-neighbour distances between
  //! the two sets of world-mm centres. Infinity when exactly one set is empty, 0 when both are.
  double hausdorff_mm = 0.0;
  //! Symmetric mean of the boundary-centre distances (mm): the mean of the |∂A| distances A → B and the
  //! |∂B| distances B → A together, (Σ_∂A d + Σ_∂B d) / (|∂A| + |∂B|). Infinity / 0 as hausdorff_mm.
  double mean_surface_distance_mm = 0.0;
  std::int64_t boundary_voxels_a = 0, boundary_voxels_b = 0;  //!< |∂A|, |∂B|
};

//! Exact: nearest neighbours by a k-d tree over the boundary centres (internal/point_kdtree.h), summed in a
//! fixed order, so the figures are the same for any thread count.
//! \throw InvalidInput when the grids differ.
MaskAgreement mask_agreement(const LabelVolume& a, const LabelVolume& b, int label);

}  // namespace osteomap

#pragma once
//! \file marrow_change.h
//! \brief Change of one bone's marrow grey levels between two registered exams: a volumetric comparison of
//! the baseline bone's interior voxels with what the follow-up shows at their registered places, the texture
//! cue that sees a change without any change of shape (bone-marrow oedema, the early sign in rheumatoid
//! arthritis; issue 14 part 3). World millimetres, baseline → follow-up transform as in followup.h;
//! intensities as given (followup.h: in [0, 1]).
//!
//! Method, for bone `label` with baseline surface S_b (the mask's surface), transform T and follow-up image
//! values mapped by v ↦ followup_scale·v + followup_offset (the bone's fitted gain and offset):
//! 1. **interior**: the baseline voxels of the bone whose centre lies at least depth_mm from S_b (distance
//!    to its nearest vertex). The default 1.5 mm skips the cortex (about 1 mm in carpal bones, 0.8 mm in the
//!    phantom) plus half a voxel of partial volume and blur, so the comparison is of marrow with marrow;
//! 2. **change** per interior voxel x: c(x) = F(T x) − B(x), F trilinear in the follow-up image, B the
//!    baseline voxel (signed: negative where the follow-up is darker, e.g. oedema on T1; positive on STIR);
//! 3. **smoothing**: c is smoothed by a Gaussian of σ = smoothing_mm restricted to the interior (normalised
//!    convolution: smooth(c·m) / smooth(m), m the interior's indicator), which averages noise over about
//!    (2√π σ)³ mm³ without mixing cortex or soft tissue in;
//! 4. **noise**: z = (c_s − median c_s) / σ, σ = 1.4826 × the median absolute deviation of c_s (floored at
//!    min_sigma): the bone's own noise and registration residue. Estimated over every interior voxel, then
//!    again over those outside the candidates (step 5) until these stop changing (≤ 10 rounds), so that a
//!    change over a large share of a small bone's marrow (an oedema of 45 mm³ in the phantom's pisiform, 20 %
//!    of its interior) does not inflate its own noise; σ is at most max_sigma (followup.cpp sets it from the
//!    other bones of the exam when a change over most of a small bone's marrow inflates even that estimate);
//! 5. **regions**: connected (6-neighbour) interior voxels of one sign with |z| ≥ threshold_z form a
//!    candidate; its peak |z| must reach the peak threshold max(threshold_z, peak_factor × q), q the
//!    noise_quantile of |z| over the interior voxels outside every candidate (the bone's own noise tail, as
//!    the erosion site rule's calibration in followup.h), and it keeps the voxels with |z| ≥ extent_fraction
//!    × its peak, whose volume must reach min_volume_mm3. Why 0.4: a ball of radius r smoothed by a Gaussian
//!    of σ takes at its boundary 0.49, 0.41, 0.38, 0.38, 0.40, 0.43 of its central value for r/σ = 1.5, 2,
//!    2.5, 3, 4, 6 (the 3-D integral; → 0.5 for a flat edge), so 0.4 × the peak traces lesions of 2–4 mm
//!    radius at σ = 1 mm to within a few per cent of their radius. Per region: volume, centre (mean voxel
//!    centre, mapped by T into the follow-up world), mean and median of the unsmoothed c − median c (image
//!    units; medians over the background) and mean z over its voxels, peak z, the shallowest voxel's depth;
//! 6. **surface** (when a follow-up mesh is given): per vertex p the signed z of largest |z| among the
//!    interior voxels within vertex_reach_mm of T⁻¹ p (`vertex_change`; NaN where none: "what lies below
//!    the vertex"), and per region its surface patch: the vertices within (its shallowest depth +
//!    patch_margin_mm) of one of its voxels (the surface nearest above it), with their area.
//! Regions are candidates of any change of the marrow; followup.cpp keeps as oedema sites those whose patch
//! shows no geometric change (followup.h). Every voxel and vertex is computed into its own slot (TBB), the
//! smoothing in fixed lines and the medians by sorting: the same numbers for any thread count.
#include <cstdint>
#include <limits>
#include <vector>

#include "osteomap/algorithms/register_rigid.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

struct MarrowChangeOptions {
  double depth_mm = 1.5;      //!< interior: voxel centres at least this far from the baseline surface (> 0)
  double smoothing_mm = 1.0;  //!< σ of the Gaussian of the change field, mm (≥ 0; 0 = none)
  double threshold_z = 4.0;   //!< candidate voxels: |z| ≥ this (> 0)
  double noise_quantile = 0.99;  //!< quantile of |z| over the interior outside every candidate …
  double peak_factor = 7.0;  //!< … times this: the peak |z| a region reaches (≥ 0; calibration: bench/README)
  double extent_fraction = 0.4;  //!< a region keeps its voxels with |z| ≥ this × its peak, in [0, 1) (step 5)
  double min_volume_mm3 = 4.0;  //!< smallest region (a ball of radius ≈ 1 mm), mm³ (≥ 0)
  double min_sigma = 1e-4;      //!< floor of σ, image units (> 0)
  double max_sigma = std::numeric_limits<double>::infinity();  //!< ceiling of σ, image units (> min_sigma)
  double vertex_reach_mm = 3.0;  //!< vertex_change: interior voxels within this of the vertex, mm (> 0)
  double patch_margin_mm = 1.0;  //!< a region's patch: vertices within its depth + this of it, mm (≥ 0)
  double followup_scale = 1.0;   //!< follow-up intensities v ↦ followup_scale·v + followup_offset
  double followup_offset = 0.0;
  bool parallel = true;  //!< voxels and vertices in parallel (TBB); identical results either way
};

//! A connected region of changed marrow (file comment, step 5).
struct MarrowRegion {
  int bone = 0;
  int id = 0;               //!< 1, 2, … by decreasing volume
  double volume_mm3 = 0.0;  //!< voxels × voxel volume (the baseline grid's)
  std::int64_t voxels = 0;
  Vec3 centre_mm = Vec3::Zero();           //!< follow-up world
  Vec3 baseline_centre_mm = Vec3::Zero();  //!< baseline world
  double mean_change =
      0.0;  //!< mean of c − median c over the region, image units (signed, follow-up − baseline)
  //! median of c − median c over the region: the change inside the lesion, robust to the region's rim
  //! (the edge of the smoothed field includes rim voxels that changed less)
  double median_change = 0.0;
  double mean_z = 0.0;        //!< mean of z over the region (signed), noise units
  double peak_z = 0.0;        //!< z of largest |z| (signed)
  double min_depth_mm = 0.0;  //!< the shallowest voxel's distance to the baseline surface
  double area_mm2 = 0.0;      //!< its surface patch (step 6; 0 without a mesh)
  std::int64_t patch_vertices = 0;
  double max_geom_z = 0.0;    //!< set by followup.cpp: max |v:geom_z| over the patch
  bool near_erosion = false;  //!< set by followup.cpp: the patch touches an erosion site
};

struct MarrowChangeResult {
  std::vector<MarrowRegion> regions;  //!< by decreasing volume
  std::int64_t interior_voxels = 0;
  double median = 0.0;     //!< of the smoothed change c_s, image units
  double sigma = 0.0;      //!< 1.4826 × MAD of c_s (floored, capped at max_sigma), image units
  double own_sigma = 0.0;  //!< the same before the cap (of the last round: its background), image units
  double raw_sigma = 0.0;  //!< 1.4826 × MAD of the unsmoothed c, image units
  double noise_quantile_z = 0.0;  //!< q of |z| outside the candidates
  double peak_threshold_z = 0.0;  //!< the peak |z| a region had to reach
  std::int64_t candidates =
      0;  //!< connected components with |z| ≥ threshold_z (before the peak and volume rules)
  //! Per follow-up vertex (indexed by std::size_t(vertex); empty without a mesh): step 6.
  std::vector<double> vertex_change;
  std::vector<int> vertex_region;  //!< the region whose patch holds the vertex (nearest), 0 = none
};

//! \throw InvalidOption (input() = "marrow.<field>") for an option out of its documented range.
void check_marrow_change_options(const MarrowChangeOptions& options);

//! Marrow change of bone `label` (see the file comment).
//! \param baseline_surface  the bone's baseline surface (world mm), for the interior's depth
//! \param followup_surface  its follow-up surface for step 6, or nullptr
//! \throw InvalidInput when an image and its mask are on different grids, the bone is absent from the
//!        baseline mask, the surface has no vertex, or an option is out of range; the result has no region
//!        (interior_voxels = 0) when the bone has no voxel that deep.
MarrowChangeResult marrow_change(const Mesh& baseline_surface, const Mesh* followup_surface, int label,
                                 const RigidTransform& baseline_to_followup,
                                 const ImageVolume& baseline_image, const LabelVolume& baseline_labels,
                                 const ImageVolume& followup_image, const MarrowChangeOptions& options = {});

}  // namespace osteomap

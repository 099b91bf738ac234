#pragma once
//! \file register_intensity.h
//! \brief Sub-voxel refinement of one bone's rigid registration between two exams from their image
//! intensities. World millimetres throughout; the transform maps baseline world mm to follow-up world mm, as
//! register_rigid's (register_rigid.h) with the baseline surface moving.
//!
//! Why. Surfaces extracted from label masks place a face only to within its voxel (a face parallel to 0.8 mm
//! slices can sit anywhere in a slice and the mask does not tell), so surface ICP between two exams is
//! limited to about a tenth of a voxel in translation and several tenths of a degree in rotation for a
//! small bone. The partial-volume grey levels of the images hold the sub-voxel position of every edge
//! (cortex against marrow inside, cortex against soft tissue outside), and the bone's own voxels move
//! rigidly with it.
//!
//! Method (intensity-based rigid registration of the bone's region, Gauss–Newton with robust weights):
//! 1. **Region**: the follow-up voxels of the label, plus the unlabelled follow-up voxels within
//!    `ring_voxels` (Chebyshev distance in voxels) of them — the outer edge — at their centres x_i (world
//!    mm). Voxels of other bones never count (they move by their own motions).
//! 2. **Smoothing**: both images are Gaussian-smoothed with σ = `smoothing_sigma_vox` voxels of their own
//!    grid (on a crop around the bone; replicate at the grid border), which suppresses interpolation error
//!    and noise (σ = 1 voxel was best of 0.7–1.6 on the wrist phantom).
//! 3. **Residuals**: r_i = B(T⁻¹ x_i) − (g·F(x_i) + h), with the follow-up map g = `followup_scale`,
//!    h = `followup_offset` (harmonisation), B the smoothed baseline image sampled by Keys cubic
//!    convolution (a = −½, C¹, exact on quadratics: trilinear sampling biases a 0.8 mm slice grid by tenths
//!    of a degree), F the smoothed follow-up at its voxel centres. Samples whose 4×4×4 support leaves the
//!    baseline grid are dropped. With `symmetric`, the baseline's own region (its mask, same ring) adds
//!    r_j = F(T y_j) − B(y_j), F sampled by Keys: both images are then interpolated and both masks used
//!    (needs baseline_labels on the baseline image's grid). On the wrist phantom it neither gains nor loses
//!    (worst bone over six seeds 0.30° either way) and costs twice the time, so it is off by default.
//! 4. **Gauss–Newton**: weights w_i = Tukey biweight of r_i with scale s = max(kernel_c·1.4826·median|r|,
//!    min_kernel_scale) (an erosion's pannus against the former bone's marrow, |r| ≈ 0.5, gets weight 0);
//!    the 6×6 normal equations in a rotation vector (scaled by the RMS radius, so that every unknown is in
//!    mm) about the centroid of the mapped region and a translation, solved over their eigenvectors with
//!    directions below `degenerate_ratio` × the largest eigenvalue left alone; the exact rotation exp([ω]×)
//!    composed onto T⁻¹. With `fit_intensity_map` the map's g and h are two more unknowns (8×8). Converged
//!    when a step moves no region voxel by more than `tolerance_mm`, or when the last 5 steps together moved
//!    no corner of the region's box by more than 10 × tolerance_mm (the weights' discrete changes can keep
//!    a step from vanishing).
//! 5. **Checks**: "ok" when converged within max_iterations, at least half of the region sampled, the
//!    robust cost Σ ρ_Tukey(r_i) at the final scale not larger than at the initial transform, no region
//!    voxel moved by more than `max_change_mm` from where the initial transform put it, and (when fitted) a
//!    positive gain. Otherwise status is "failed: <every reason>", ok is false and `transform` is the
//!    initial one (a refinement that fails its checks is never used).
//!
//! Assumptions. Both exams show the bone with the same contrast up to a linear map (same sequence; give the
//! map, or fit it), and the bone does not deform. Erosions and healing change a small part of
//! the region and are down-weighted by the kernel. Starts within about one voxel of the truth (a surface
//! ICP result) are expected: the smoothed intensities give the cost a basin of about σ + 1 voxel.
//!
//! Accuracy (measured): wrist phantom at 0.4×0.4×0.8 mm, noise 0.02, ten seeds: every bone within 0.047 mm,
//! 144 of 150 within 0.2° (the rest, the smallest bones, ≤ 0.30°), from surface ICP's 0.16–0.40 mm and
//! 0.75–2.4°; a real CT vertebra moved by a known motion: 0.030 mm, 0.040°.
//!
//! Determinism: per-voxel samples are computed in parallel (TBB) into per-voxel slots, the normal equations
//! summed over fixed chunks of voxels and then in chunk order, medians and selections serial: results are
//! bit-identical for any thread count.
#include <cstdint>
#include <limits>
#include <string>

#include "osteomap/algorithms/register_rigid.h"
#include "osteomap/core/volume.h"

namespace osteomap {

struct IntensityRefinementOptions {
  double smoothing_sigma_vox = 1.0;  //!< Gaussian σ in voxels of each image's grid, in [0, 4] (0 = none)
  int ring_voxels = 1;               //!< unlabelled voxels this close to the bone join its region, 0–3
  double kernel_c = 4.685;           //!< Tukey tuning constant (95 % efficiency on Gaussian residuals)
  double min_kernel_scale = 0.02;    //!< lower bound of the kernel scale, intensity units (> 0)
  int max_iterations = 50;           //!< Gauss–Newton iterations, ≥ 1
  double tolerance_mm = 1e-4;        //!< converged when a step moves no region voxel by more than this
  double max_change_mm = 2.0;        //!< largest allowed move of a region voxel from the initial transform
  double degenerate_ratio = 1e-4;    //!< eigenvalue ratio below which a motion is left alone
  double followup_scale = 1.0;       //!< follow-up intensities v ↦ followup_scale·v + followup_offset
  double followup_offset = 0.0;
  //! Fit that map (gain, offset) per bone with the motion, starting from followup_scale/offset: for exams
  //! whose contrast differs (other scanner settings, a slowly varying bias field). Off by default: with
  //! the same contrast it only adds two unknowns.
  bool fit_intensity_map = false;
  bool symmetric = false;  //!< also the baseline's voxels against the follow-up image (see above)
  bool parallel = true;    //!< per-voxel sampling in parallel (TBB); results identical either way
};

struct IntensityRefinementResult {
  RegistrationStatus status = RegistrationStatus::Failed;  //!< Ok: refined and passed its checks
  std::string
      reason;  //!< why, when Failed: "<reason>[; <reason>...]" (describe_outcome: "failed: <reasons>")
  bool ok() const { return status == RegistrationStatus::Ok; }
  RigidTransform initial;           //!< baseline world mm → follow-up world mm, as given
  RigidTransform transform;         //!< refined when ok, else == initial
  RigidTransform refined;           //!< where the iteration ended, ok or not
  double gain = 1.0, offset = 0.0;  //!< the follow-up map at the end (= the options' unless fitted)
  int iterations = 0;
  bool converged = false;
  int constrained_dofs = 6;       //!< motions the data determine in the last step (6 unless degenerate)
  std::int64_t voxels = 0;        //!< region voxels
  double sampled_fraction = 0.0;  //!< share of the region sampled at the final transform
  double kernel_scale = 0.0;      //!< Tukey scale s at the last step, intensity units
  double rms_initial = std::numeric_limits<double>::quiet_NaN();  //!< RMS of |r| < s at the initial transform
  double rms_final = std::numeric_limits<double>::quiet_NaN();    //!< RMS of |r| < s at `refined`
  double inlier_fraction = 0.0;  //!< share of sampled voxels with |r| < s at `refined`
  double change_mm = 0.0;        //!< largest move of a region voxel, refined against initial
  double change_deg = 0.0;       //!< rotation angle between refined and initial
};

//! Refines `initial` (baseline world → follow-up world) for bone `label` of the follow-up mask.
//! baseline_labels is read only with options.symmetric.
//! \throw InvalidInput when an image and its mask are on different grids (the baseline's only when
//!        symmetric), the label is absent from a mask that is read, or an option is out of range.
IntensityRefinementResult refine_rigid_intensity(const ImageVolume& baseline_image,
                                                 const LabelVolume& baseline_labels,
                                                 const ImageVolume& followup_image,
                                                 const LabelVolume& followup_labels, int label,
                                                 const RigidTransform& initial,
                                                 const IntensityRefinementOptions& options = {});

}  // namespace osteomap

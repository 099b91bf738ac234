#pragma once
//! \file texture_change.h
//! \brief Texture change of one bone between two registered exams, on its follow-up surface: the grey levels
//! of the baseline bone's own voxels, compared along each follow-up vertex's normal with what the follow-up
//! shows at the same (registered) places. World millimetres; intensities as given (followup.h: in [0, 1]).
//!
//! Why this quantity. At an erosion the follow-up surface lies inside the former bone, and what the
//! follow-up shows just outside it (pannus, fluid) replaced what the baseline showed there (cortex,
//! marrow). Whether that is brighter or darker depends on the sequence (T1: marrow bright, cortex dark;
//! fat-suppressed T2/STIR: pannus bright, marrow dark; CT: bone bright) and, on T1, on the erosion's depth
//! against the cortex: the sign of a difference is not a property of erosion, its size along the profile
//! is, whatever the contrast. Only the baseline bone's voxels are compared: they move rigidly with the bone
//! (the registration's model), while what lies outside it does not — the joint space and a neighbouring
//! bone move with the neighbour, so comparing them would make every joint-facing vertex "change". Both
//! images are smoothed first (Gaussian, smoothing_sigma_vox voxels of each grid): on thick slices the
//! trilinear profile of a face parallel to the slices depends on where the face sits within its slice,
//! which differs between two exams (measured on the wrist phantom at 0.4 × 0.4 × 0.8 mm: unsmoothed, such
//! faces changed by 0.2–0.4 without any change of the bone).
//!
//! Method. For follow-up vertex p with outward unit normal n (area-weighted face normals) and depths t_k =
//! depth_min_mm, depth_min_mm + step_mm, …, depth_max_mm (the last one exactly), q_k = p + t_k·n:
//! F_k = F(q_k) and B_k = B(T⁻¹ q_k) (T: baseline world → follow-up world), F and B the smoothed images
//! sampled trilinearly, follow-up values mapped by v ↦ followup_scale·v + followup_offset. Sample k is kept
//! when the baseline voxel nearest to T⁻¹ q_k belongs to `label` (the baseline bone), when no voxel of
//! another bone has its centre within other_bone_margin_mm of the voxel nearest to q_k (follow-up) or to T⁻¹
//! q_k (baseline) — smoothing and partial volume carry a neighbour's grey levels that far — and when both
//! samples lie within the images. With at least min_samples kept (else NaN):
//! - change = sqrt(Σ_k (B_k − F_k)²) over the kept samples (≥ 0, intensity units): grows with how much of
//!   the baseline bone along the normal changed and by how much;
//! - mean = mean_k (B_k − F_k) (signed; positive where the follow-up is darker).
//! Where no bone was lost the kept samples are the inward ones (t_k < 0) and change measures noise and
//! registration residue; at an erosion the outward samples that were bone come in as well.
//!
//! Every vertex is computed independently (in parallel, TBB, into its own slot), the smoothing in fixed
//! lines: the same numbers for any thread count.
#include <cstdint>
#include <vector>

#include "osteomap/algorithms/register_rigid.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

struct TextureChangeOptions {
  double depth_min_mm = -1.0;         //!< first sample depth along the outward normal (negative: inside), mm
  double depth_max_mm = 2.0;          //!< last sample depth, mm (≥ depth_min_mm)
  double step_mm = 0.25;              //!< sample spacing, mm (> 0)
  double smoothing_sigma_vox = 1.0;   //!< Gaussian σ in voxels of each image's grid, in [0, 4] (0 = none)
  double other_bone_margin_mm = 1.0;  //!< samples this close to another bone's voxels are dropped, mm (≥ 0)
  int min_samples = 2;                //!< kept samples a vertex needs (≥ 1)
  double followup_scale = 1.0;        //!< follow-up intensities v ↦ followup_scale·v + followup_offset
  double followup_offset = 0.0;
  bool parallel = true;  //!< vertices in parallel (TBB); identical results either way
};

struct TextureChangeResult {
  //! Per vertex, indexed by std::size_t(vertex) (#V = mesh.num_vertices()); NaN where too few samples.
  std::vector<double> change;  //!< sqrt of Σ (B − F)² over the kept samples, ≥ 0
  std::vector<double> mean;    //!< mean of B − F over the kept samples
  std::vector<int> samples;    //!< kept samples
  int profile_samples = 0;     //!< samples per profile before any is dropped
  std::int64_t missing = 0;    //!< vertices with NaN
};

//! Texture change of bone `label` on its follow-up surface (see the file comment).
//! \param followup              the bone's follow-up surface, world mm, outward-oriented triangle mesh
//! \param baseline_to_followup  registration of the bone, baseline world mm → follow-up world mm
//! \param baseline_labels, followup_labels  masks on the grids of their images
//! \throw InvalidInput on a mesh without faces or with non-finite coordinates, an image and its mask on
//!        different grids, or an option out of range.
TextureChangeResult texture_change(const Mesh& followup, int label,
                                   const RigidTransform& baseline_to_followup,
                                   const ImageVolume& baseline_image, const LabelVolume& baseline_labels,
                                   const ImageVolume& followup_image, const LabelVolume& followup_labels,
                                   const TextureChangeOptions& options = {});

}  // namespace osteomap

#pragma once
//! \file body_centroid.h
//! \brief Estimates the centroid of a vertebral *body* from the label mask alone (no centroid file).
//!
//! The centre of mass of a whole vertebra falls near the spinal canal; the body, however, is the thickest
//! part of a vertebra. Method:
//! 1. crop the label to its bounding box padded by one voxel (so the crop's border is background), and fill
//!    its holes (background not 6-connected to the crop's border), unless fill_holes is off;
//! 2. exact Euclidean distance transform of the label's mask in world millimetres: for every voxel centre of
//!    the label, the distance to the nearest voxel centre *not* in the label (so a voxel on the boundary
//!    gets one spacing). Separable algorithm of Felzenszwalb & Huttenlocher, "Distance Transforms of
//!    Sampled Functions", Theory of Computing 8 (2012), one lower envelope of parabolas per grid line, with
//!    the spacing of each array axis (anisotropic voxels are respected). Exact for grids with orthogonal
//!    axes (any rotation or permutation); for a sheared affine the per-axis spacings (column norms) are
//!    used, which is then an approximation;
//! 3. the *core*: label voxels whose distance is ≥ core_fraction × the maximum distance;
//! 4. the largest 26-connected component of the core (most voxels; ties → the component holding the
//!    lowest linear voxel index); when it holds less than min_component_share of the core (a compressed
//!    body no thicker than the arch splits the core into pieces), steps 3–4 are repeated with the fraction
//!    lowered by 0.1 at a time, down to 0.5, until it does (VerSe sub-verse004's L1: 7 pieces at 0.8, the
//!    largest outside the body; at 0.7 one piece holds 74 % and lies 1 mm from the file's centroid);
//! 5. the centroid of that component's voxel centres, mapped through the full affine to world mm: the
//!    *core centroid*;
//! 6. unless refine is off, the centroid of the body region that the canal method finds from that seed
//!    (body_region_centroid, vertebra_regions.h, its default options): the core is a few voxels at the
//!    label's largest thickness and moves by whole voxels with a one-voxel boundary error (TotalSegmentator's
//!    3 mm L1–L5, boundary noise p = 0.5: median 1.3 mm, up to 3.4 mm), the body region's mean by a fraction
//!    of one (median 0.5 mm); it is also nearer the VerSe files' body centroids (median 1.1 against 1.3 mm on
//!    sub-verse004's nine vertebrae) and the phantom's true ones (0.55 against 0.65 mm). When the canal
//!    method gives no body (no canal, no ring) the core centroid is kept (`refined` false).
//! The result is independent of the thread count.
#include <cstdint>
#include <string>
#include <vector>

#include "osteomap/core/volume.h"

namespace osteomap {

struct LabelBox;  // label_checks.h

struct BodyCentroidOptions {
  double core_fraction = 0.8;  //!< in (0, 1]: core = voxels at ≥ this fraction of the maximum distance
  //! When the largest core component holds less than this share of the core (a flattened body no thicker
  //! than the arch), the fraction is lowered in steps of 0.1, not below 0.5, until one does.
  double min_component_share = 0.5;
  //! Count holes of the label (background not 6-connected to the outside of its bounding box, e.g. a
  //! cancellous body left unlabelled inside its cortex) as part of it before the distance transform.
  bool fill_holes = true;
  //! Step 6: the centroid of the canal method's body region seeded at the core centroid; off = the core's.
  bool refine = true;
  bool parallel = true;  //!< distance-transform lines in parallel (TBB); identical result either way
};

struct BodyCentroidResult {
  Vec3 centroid_mm = Vec3::Zero();     //!< world mm (NIfTI RAS+ scanner frame): step 6's, else step 5's
  Vec3 centroid_voxel = Vec3::Zero();  //!< the same as continuous 0-based voxel indices of labels.grid
  //! Maximum over the label of the distance (mm) from a voxel centre to the nearest non-label voxel
  //! centre: the radius of the thickest part (about half its thickness, plus half a voxel).
  double max_distance_mm = 0.0;
  std::int64_t label_voxels = 0;         //!< voxels of the label
  std::int64_t core_voxels = 0;          //!< voxels of the core, every component
  std::int64_t centroid_voxels = 0;      //!< voxels of the component whose centroid is returned
  int core_components = 0;               //!< 26-connected components of the core
  double core_fraction = 0.0;            //!< the core fraction used (see min_component_share)
  Vec3 core_centroid_mm = Vec3::Zero();  //!< step 5's centroid (world mm); = centroid_mm when !refined
  bool refined = false;                  //!< centroid_mm is the body region's centroid (step 6)
};

//! Estimates the body centroid of one label (see the file comment).
//! \param labels  label volume (any affine)
//! \param label   the vertebra's label
//! \throw InvalidInput when the label is absent from the volume ("label 22: not present in the mask"),
//!        or core_fraction is not in (0, 1].
BodyCentroidResult estimate_body_centroid(const LabelVolume& labels, int label,
                                          const BodyCentroidOptions& options = {});
//! The same, the label's box taken from label_boxes(labels) (label_checks.h) instead of a scan of the whole
//! volume: for analyses that visit every label. \throw InvalidInput as above, and for a box that is empty.
BodyCentroidResult estimate_body_centroid(const LabelVolume& labels, int label, const LabelBox& box,
                                          const BodyCentroidOptions& options = {});

//! Exact squared Euclidean distance transform (mm²) of a binary mask on an index box: for every voxel with
//! mask != 0, the squared distance to the nearest voxel centre with mask == 0 (+∞ when there is none); 0 on
//! the others. Voxels x-fastest (i + nx·(j + ny·k)), spacing_mm per array axis. Exposed for tests.
//! \throw InvalidInput when mask.size() != nx·ny·nz or a spacing is not finite and > 0.
std::vector<double> squared_distance_transform(const std::vector<std::uint8_t>& mask, const Index3& dims,
                                               const Vec3& spacing_mm, bool parallel = true);

}  // namespace osteomap

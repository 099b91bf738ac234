#pragma once
//! \file followup.h
//! \brief Follow-up analysis of bones (e.g. wrist erosions in rheumatoid arthritis): where has a bone lost
//! substance between a baseline exam (t1) and a follow-up exam (t2)? World millimetres throughout; image
//! intensities in [0, 1] (normalise MRI first, map_texture.h normalize_intensities).
//!
//! Per bone (the same label in both masks), on its two surfaces (extract_surfaces):
//! 1. **registration**: a district-level alignment of all the bones together, then per bone
//!    register_rigid(baseline → follow-up) from it (register_rigid.h). A registration that fails its checks
//!    makes the bone "failed: registration: …"; nothing else is computed for it. Then (default) the
//!    surface result is refined from the two images' intensities (register_intensity.h: the bone's
//!    voxels, smoothed, sub-voxel): surfaces from masks place a face only within its voxel, the grey
//!    levels say where in it. The refined transform is used when it passes its checks, else the surface
//!    one (FollowupBone::transform says which; FollowupBone::intensity why);
//! 2. **geometry**: the symmetric Hausdorff distance (surface_distance.h); the signed distance of every
//!    follow-up vertex to the registered baseline surface `v:dist_followup_mm` (negative = inside the baseline
//!    bone: bone lost), normalised to `v:geom_norm` ∈ [0, 1] (default: bone loss max(0, −d) over a fixed cap
//!    of 2 mm, so that a bone without change stays near 0; the paper's per-bone min–max of |d| as an option);
//! 3. **texture**: both images mapped onto the follow-up surface with the external criterion (the nearest
//!    voxel centre outside the surface; or the mean of the external normal profile): the follow-up image
//!    directly, the baseline image at T⁻¹(p) (the follow-up surface moved into the baseline frame, its
//!    inside/outside decided there); `v:intensity_baseline`, `v:intensity_followup`, and their difference
//!    baseline − follow-up `v:tex_diff` ∈ [−1, 1]. At an erosion the follow-up surface lies inside the former
//!    bone: outside it the baseline shows bone (bright marrow on T1) and the follow-up pannus (dark), so the
//!    difference is positive. Optional harmonisation maps the follow-up intensities linearly so that their
//!    5th and 95th percentiles (over voxels within 10 mm of any bone) equal the baseline's;
//! 4. **integration**: `v:followup_product` = geom_norm × tex_diff and `v:followup_eps_<ε>` = tex_diff +
//!    ε·geom_norm for each ε (default 1, 0.5, 0.2 as in the paper; <ε> printed with %g);
//! 5. **erosion sites**: the connected patches (edge-connected vertices) of the follow-up surface whose score
//!    (site_score, default the product) is ≥ site_threshold (default 0.1: e.g. 0.5 mm of loss with an
//!    intensity drop of 0.4, while registration residue (≤ 0.1 mm → 0.05) times noise (≈ 0.03) stays
//!    below 0.002), with area ≥ min_site_area_mm2 (default 1 mm²). Per site: area mm², maximum depth mm
//!    (max −d), area-weighted centroid, mean and maximum score, and the volume between the surfaces over the
//!    patch, ∫ max(0, −d) dA;
//! 6. **RAMRIS-style estimate (an estimate, not a reading)**: the eroded volume Σ site volumes relative to the
//!    baseline bone volume, in RAMRIS erosion steps of 10 % (0: none; 1: up to 10 %; … 10: over 90 %).
//! Results do not depend on the number of threads.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/algorithms/register_intensity.h"
#include "osteomap/algorithms/register_rigid.h"
#include "osteomap/algorithms/surface_distance.h"
#include "osteomap/core/enum_names.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

enum class FollowupTexture { External, NormalProfile };
template <>
struct EnumNames<FollowupTexture> {
  static constexpr const char* what = "follow-up texture";
  static constexpr std::array<EnumName<FollowupTexture>, 2> names{
      {{FollowupTexture::External, "external"}, {FollowupTexture::NormalProfile, "normal"}}};
};

enum class SiteScore { Product, Epsilon };
template <>
struct EnumNames<SiteScore> {
  static constexpr const char* what = "site score";
  static constexpr std::array<EnumName<SiteScore>, 2> names{
      {{SiteScore::Product, "product"}, {SiteScore::Epsilon, "epsilon"}}};
};

//! How one bone's analysis ended.
enum class BoneStatus {
  Ok,     //!< every figure computed
  Failed  //!< `reason` says why (registration failed its checks, …); nothing after the failure is computed
};
template <>
struct EnumNames<BoneStatus> {
  static constexpr const char* what = "bone status";
  static constexpr std::array<EnumName<BoneStatus>, 2> names{{{BoneStatus::Ok, "ok"}, {BoneStatus::Failed, "failed"}}};
};

struct FollowupOptions {
  static RigidRegistrationOptions default_registration() {
    RigidRegistrationOptions r;
    r.rotation_tolerance_rad = 2e-4;
    r.translation_tolerance_mm = 2e-3;
    r.max_iterations = 200;
    r.trim_fraction = 1.0;  // the Tukey kernel gives the erosions (residuals ≫ its scale) weight 0
    return r;
  }
  std::vector<int> only;                 //!< labels; empty = every label present in both masks
  ExtractSurfacesOptions extract;        //!< surfaces of both exams
  //! Registration. Defaults differ from register_rigid's: surfaces extracted from two noisy exams never
  //! match exactly, so trimmed ICP ends in a small limit cycle (steps of 1e-5–1e-4 rad as the trimmed set
  //! changes): converged at steps ≤ 2e-4 rad (0.01°) and ≤ 2e-3 mm, within 200 iterations; no trimming,
  //! the Tukey weights alone (trimming 10 % as register_rigid does discards well-placed surface too: on the
  //! wrist phantom keeping every vertex lowers the error of 4 of 5 bones tried, by up to 0.4°).
  RigidRegistrationOptions registration = default_registration();
  //! District-level alignment first: the union of every analysed bone's baseline surface registered onto
  //! the union of the follow-up ones (principal axes + sign candidates, at most district_iterations ICP
  //! iterations); each bone's ICP then starts from it (InitialAlignment::Given). Single bones are often
  //! nearly symmetric (a principal-axis flip by 180° fits them as well as the truth), the whole district
  //! is not. Off: each bone uses `registration` as it is.
  bool district_alignment = true;
  int district_iterations = 30;
  //! Sub-voxel refinement of each bone's surface registration from the images (register_intensity.h); the
  //! harmonisation's linear map, when on, is applied to the follow-up image for it.
  bool intensity_refinement = true;
  IntensityRefinementOptions intensity;
  HausdorffOptions hausdorff;
  SurfaceDistanceOptions distance;
  NormaliseOptions geometry{NormaliseMethod::FixedCap, NormaliseQuantity::Loss, 2.0};
  FollowupTexture texture = FollowupTexture::External;
  NormalProfileOptions normal{0.0, 1.5, 0.25, NormalProfileOptions::Reduce::Mean};  //!< for NormalProfile
  double search_radius_mm = 5.0;         //!< nearest outside voxel within this distance
  bool harmonise = false;                //!< linear p5/p95 match of the follow-up to the baseline
  std::vector<double> epsilons{1.0, 0.5, 0.2};
  SiteScore site_score = SiteScore::Product;
  double site_epsilon = 1.0;             //!< the ε whose score finds sites when site_score == Epsilon
  double site_threshold = 0.1;
  double min_site_area_mm2 = 1.0;
};

struct ErosionSite {
  int bone = 0;
  int id = 0;                  //!< 1, 2, … per bone, by decreasing area
  double area_mm2 = 0.0;
  double max_depth_mm = 0.0;   //!< max over the patch of −v:dist_followup_mm (≥ 0 when bone was lost)
  double volume_mm3 = 0.0;     //!< ∫ max(0, −d) dA over the patch
  Vec3 centroid_mm = Vec3::Zero();  //!< area-weighted, follow-up world
  double mean_score = 0.0, max_score = 0.0;
  std::int64_t vertices = 0;
};

struct FollowupBone {
  int label = 0;
  BoneStatus status = BoneStatus::Failed;
  std::string reason;  //!< why, when Failed (describe_outcome(status, reason) is the text reports print)
  std::shared_ptr<Mesh> baseline, followup;  //!< followup carries every per-vertex property
  SurfaceStats baseline_surface, followup_surface;
  RigidRegistrationResult registration;   //!< surface ICP (register_rigid.h)
  IntensityRefinementResult intensity;    //!< its refinement from the images (when enabled)
  bool intensity_refined = false;         //!< `transform` is the intensity-refined one
  RigidTransform transform;               //!< baseline world → follow-up world used for everything below
  double centroid_shift_mm = 0.0;  //!< |T(c) − c|, c the baseline surface's area centroid
  HausdorffResult hausdorff;
  SurfaceDistanceResult distance;
  NormaliseResult geometry;
  double harmonise_scale = 1.0, harmonise_offset = 0.0;  //!< follow-up intensity ↦ scale·x + offset
  double mean_tex_diff = 0.0, max_tex_diff = 0.0;  //!< over vertices with a value
  std::int64_t texture_missing = 0;                //!< vertices without an outside voxel in either exam
  std::vector<ErosionSite> sites;
  double eroded_volume_mm3 = 0.0;
  double eroded_percent = 0.0;  //!< of the baseline bone volume
  int ramris_estimate = 0;      //!< 0–10
};

struct FollowupResult {
  std::vector<FollowupBone> bones;             //!< in label order
  //! The district-level alignment (when enabled). Only a start for the bones: its RMSE and inlier checks
  //! are off (bones move by their own motions, so the district never fits as one body).
  RigidRegistrationResult district;
  std::vector<int> baseline_only, followup_only;  //!< labels present in one exam only (not analysed)
  std::vector<std::string> epsilon_properties;   //!< "v:followup_eps_1", …
};

//! Analyses every bone present in both exams (see the file comment).
//! Errors name the input they are about in Error::input(): "baseline_image", "baseline_labels",
//! "followup_image" or "followup_labels" (a caller that read files re-raises them with the path), or the
//! option field (InvalidOption: "site_threshold", "epsilons", …).
//! \throw InvalidInput when an image and its mask are on different grids, intensities leave [0, 1], no label
//!        is common to both masks, or a label of `only` is missing from either; InvalidOption for an option
//!        out of range; NotConverged when the district-level alignment fails.
FollowupResult analyse_followup(const ImageVolume& baseline_image, const LabelVolume& baseline_labels,
                                const ImageVolume& followup_image, const LabelVolume& followup_labels,
                                const FollowupOptions& options = {});

//! RAMRIS erosion step of an eroded share of the bone volume (percent): 0 for ≤ 0, else ⌈p/10⌉ capped at 10.
int ramris_step(double eroded_percent);

//! Area under the ROC curve of scores against binary truth (ties count ½; NaN scores are left out).
//! \throw InvalidInput when sizes differ or either class is empty.
double roc_auc(const std::vector<double>& scores, const std::vector<bool>& truth);

}  // namespace osteomap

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
//!    follow-up vertex to the registered baseline surface `v:dist_followup_mm` (negative = inside the
//!    baseline bone: bone lost), normalised to `v:geom_norm` ∈ [0, 1] (default: bone loss max(0, −d) over a
//!    fixed cap of 2 mm, so that a bone without change stays near 0; the paper's per-bone min–max of |d| as
//!    an option);
//! 3. **texture**: both images mapped onto the follow-up surface with the external criterion (the nearest
//!    voxel centre outside the surface; or the mean of the external normal profile): the follow-up image
//!    directly, the baseline image at T⁻¹(p) (the follow-up surface moved into the baseline frame, its
//!    inside/outside decided there); `v:intensity_baseline`, `v:intensity_followup`, and their difference
//!    baseline − follow-up `v:tex_diff` ∈ [−1, 1]. At an erosion the follow-up surface lies inside the former
//!    bone: outside it the baseline shows bone (bright marrow on T1) and the follow-up pannus (dark), so the
//!    difference is positive. Optional harmonisation maps the follow-up intensities linearly so that their
//!    5th and 95th percentiles (over voxels within 10 mm of any bone) equal the baseline's;
//!    **texture change** `v:tex_change` (texture_change option): by default the change of the baseline
//!    bone's own grey levels along each vertex's normal (texture_change.h), whose size carries the erosion
//!    whatever the contrast (the sign of tex_diff flips between sequences and, on T1, with the erosion's
//!    depth against the dark cortex); or |tex_diff|, or tex_diff itself. Its follow-up intensities are
//!    mapped by the bone's fitted gain and offset when the refinement fitted them, else by the harmonisation;
//! 4. **integration**: the paper's `v:followup_product` = geom_norm × tex_diff and `v:followup_eps_<ε>` =
//!    tex_diff + ε·geom_norm for each ε (default 1, 0.5, 0.2; <ε> printed with %g); and the evidence of bone
//!    loss in units of each cue's own noise on this bone: with the loss ℓ = −v:dist_followup_mm and the
//!    texture change c, z_g = (ℓ − median ℓ)/σ_ℓ (`v:geom_z`) and z_t = (c − median c)/σ_c (`v:tex_change_z`;
//!    NaN where c is missing), σ = 1.4826 × the median absolute deviation (floored at min_loss_sigma_mm,
//!    min_texture_sigma), medians and deviations over the bone's background (below); then
//!    `v:followup_evidence` = loss_evidence(z_g, z_t) = max(0, z_g) + Φ(z_g − evidence_gate_z)·max(0, z_t),
//!    where by default (evidence_external_texture) the texture term is the mean of max(0, z_t) and max(0,
//!    z_a), z_a the same robust z of |tex_diff| (`v:tex_external_z`): the profile change reads the baseline
//!    bone's own voxels, |tex_diff| the grey level just outside the surface, two measurements of the one
//!    change that each miss part of it (bench/README: 32 against 28 of 46 evaluation rows reach the best
//!    single cue), Φ the standard normal distribution: the texture counts in proportion to how sure the
//!    geometry is that bone was lost (half at evidence_gate_z = 1 noise unit of loss), so a change of grey
//!    levels without loss (healing, oedema) is not read as erosion;
//! 5. **erosion sites**: connected patches (edge-connected vertices) of the follow-up surface, of area ≥
//!    min_site_area_mm2 (default 1 mm²). Rule (site_score): Evidence (default): the candidate patches, of
//!    vertices with evidence ≥ site_evidence and z_g ≥ site_min_loss_z (bone was lost), whose peak evidence
//!    reaches site_peak_factor × the site_noise_quantile of the evidence over the bone's background — a
//!    threshold from this bone's own noise tail, which surfaces from masks and registration residue make
//!    heavier than Gaussian and different from bone to bone — and whose loss somewhere reaches
//!    site_min_depth_voxels × the extent of a voxel along the normal (Σ_a |n · axis_a|, the larger of the
//!    two grids'): a surface from a mask moves by up to one layer of voxels when the layer flips, as at the
//!    flat top of a bone moved by a fraction of a slice. The background: the vertices
//!    farther than noise_exclusion_mm from every candidate patch found with the noise of all vertices (a
//!    first round); the noise is then estimated again on it. A site keeps its vertices with evidence ≥
//!    site_extent_fraction × its peak (each part that still reaches the threshold a site of its own, so two
//!    erosions joined by a band of registration residue come apart). Product or Epsilon (the paper's
//!    scores): score ≥ site_threshold (0.1: e.g. 0.5 mm of loss with an intensity drop of 0.4). Per site:
//!    area mm², maximum depth mm (max −d), area-weighted centroid, mean and maximum score, and the volume
//!    between the surfaces over the patch, ∫ max(0, −d) dA; `v:followup_site` = its id (0 = none);
//! 6. **marrow change and oedema sites** (marrow_change, default on): the baseline bone's interior voxels
//!    (≥ marrow.depth_mm = 1.5 mm below its surface: past the cortex) compared with the follow-up at their
//!    registered places, smoothed at 1 mm within the interior and normalised by the bone's own noise
//!    (marrow_change.h); connected regions whose peak reaches the noise-calibrated threshold (peak_factor ×
//!    the 99th percentile of |z| outside the candidates) and min_volume_mm3. A region whose surface patch
//!    shows no geometric change — no vertex of an erosion site and max |v:geom_z| below the bone's
//!    site_peak_threshold — is an **oedema site** (texture only: FollowupBone::oedema_sites, with volume,
//!    patch area, mean change in image and noise units, centre); the others are the marrow side of an
//!    erosion (or of a bone change) and are counted in marrow_regions only. `v:marrow_change` = the signed
//!    normalised change of largest size within marrow.vertex_reach_mm (3 mm) below each vertex (NaN where no
//!    interior voxel is that close), `v:oedema_site` = the oedema site whose patch holds the vertex (0 =
//!    none). The follow-up intensities are mapped as for the texture change (the fitted gain and offset).
//!    **District noise reference**: the bones share one image, its noise and its registration quality, so a
//!    bone whose own marrow noise exceeds marrow_district_factor × the median over the exam's bones (at least
//!    3 with a marrow) is not noisier: a change covers most of its marrow (an oedema over 20–30 % of a
//!    pisiform's interior, which the 1 mm smoothing spreads over nearly all of it). Its step 6 is run again
//!    with σ capped at that multiple (FollowupBone::marrow_sigma_capped; marrow_district_factor = 0: off);
//! 7. **RAMRIS-style estimate (an estimate, not a reading)**: the eroded volume Σ site volumes relative to
//! the
//!    baseline bone volume, in RAMRIS erosion steps of 10 % (0: none; 1: up to 10 %; … 10: over 90 %).
//! Results do not depend on the number of threads.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/algorithms/marrow_change.h"
#include "osteomap/algorithms/register_intensity.h"
#include "osteomap/algorithms/register_rigid.h"
#include "osteomap/algorithms/surface_distance.h"
#include "osteomap/algorithms/texture_change.h"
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

//! What `v:tex_change` holds (the texture cue of the evidence): the profile change of the baseline bone's
//! voxels (texture_change.h), |tex_diff|, or tex_diff.
enum class TextureChange { Profile, Absolute, Signed };
template <>
struct EnumNames<TextureChange> {
  static constexpr const char* what = "texture change";
  static constexpr std::array<EnumName<TextureChange>, 3> names{{{TextureChange::Profile, "profile"},
                                                                 {TextureChange::Absolute, "absolute"},
                                                                 {TextureChange::Signed, "signed"}}};
};

//! Which score finds erosion sites (file comment, step 5).
enum class SiteScore { Evidence, Product, Epsilon };
template <>
struct EnumNames<SiteScore> {
  static constexpr const char* what = "site score";
  static constexpr std::array<EnumName<SiteScore>, 3> names{
      {{SiteScore::Evidence, "evidence"}, {SiteScore::Product, "product"}, {SiteScore::Epsilon, "epsilon"}}};
};

//! How one bone's analysis ended.
enum class BoneStatus {
  Ok,     //!< every figure computed
  Failed  //!< `reason` says why (registration failed its checks, …); nothing after the failure is computed
};
template <>
struct EnumNames<BoneStatus> {
  static constexpr const char* what = "bone status";
  static constexpr std::array<EnumName<BoneStatus>, 2> names{
      {{BoneStatus::Ok, "ok"}, {BoneStatus::Failed, "failed"}}};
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
  std::vector<int> only;           //!< labels; empty = every label present in both masks
  ExtractSurfacesOptions extract;  //!< surfaces of both exams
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
  //! is not. A bone whose two surfaces' volumes differ by more than ×0.7 (most likely two bones under one
  //! label: FollowupResult::district_excluded) stays out of the union when others remain, so that it does
  //! not pull the start of the bones that match. Off: each bone uses `registration` as it is.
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
  double search_radius_mm = 5.0;  //!< nearest outside voxel within this distance
  bool harmonise = false;         //!< linear p5/p95 match of the follow-up to the baseline
  std::vector<double> epsilons{1.0, 0.5, 0.2};
  TextureChange texture_change = TextureChange::Profile;  //!< what `v:tex_change` holds
  TextureChangeOptions profile;      //!< for Profile; its follow-up map is set per bone (file comment)
  double noise_exclusion_mm = 3.0;   //!< the background: vertices farther than this from candidate patches
  double min_loss_sigma_mm = 0.02;   //!< floor of σ_ℓ, mm (> 0)
  double min_texture_sigma = 0.005;  //!< floor of σ_c, intensity units (> 0)
  double evidence_gate_z = 1.0;      //!< the texture counts with weight Φ(z_g − this)
  //! Step 4: the evidence's texture term z_t is the mean of max(0, the profile change's z) and max(0, the
  //! z of |tex_diff|) (`v:tex_external_z`), two measurements of one change; false = the texture change's
  //! z alone. Only with texture_change = Profile.
  bool evidence_external_texture = true;
  SiteScore site_score = SiteScore::Evidence;
  double site_evidence = 6.0;         //!< Evidence: a site vertex's evidence, noise units
  double site_min_loss_z = 2.0;       //!< Evidence: and its loss z_g (bone was lost beyond the noise)
  double site_noise_quantile = 0.99;  //!< Evidence: quantile of the evidence over the background …
  double site_peak_factor = 6.0;      //!< … times this: the peak evidence a site reaches
  //! Evidence: and its loss reaches this × the extent of a voxel along the normal somewhere (a mask places
  //! a surface to within one layer of voxels; ErosionSite::max_depth_voxels)
  double site_min_depth_voxels = 1.0;
  double site_extent_fraction = 0.1;  //!< Evidence: a site's vertices reach this share of its peak
  double site_epsilon = 1.0;          //!< the ε whose score finds sites when site_score == Epsilon
  double site_threshold = 0.1;        //!< Product, Epsilon: a site vertex's score
  double min_site_area_mm2 = 1.0;
  bool marrow_change = true;   //!< step 6: marrow change and oedema sites
  MarrowChangeOptions marrow;  //!< for step 6; its follow-up map is set per bone
  //! Step 6: a bone's marrow noise is capped at this × the median over the exam's bones (file comment; the
  //! clean bones of a district lie within 2× of their median: bench/README; 0 = off)
  double marrow_district_factor = 3.0;
  //! Called before each bone is analysed, once every surface of both exams is extracted: its label, its
  //! 1-based index and the number of bones; may be empty. Called from the calling thread.
  std::function<void(int label, std::size_t index, std::size_t count)> on_bone;
};

struct ErosionSite {
  int bone = 0;
  int id = 0;  //!< 1, 2, … per bone, by decreasing area
  double area_mm2 = 0.0;
  double max_depth_mm = 0.0;  //!< max over the patch of −v:dist_followup_mm (≥ 0 when bone was lost)
  //! max over the patch of −v:dist_followup_mm / the extent of a voxel along the vertex's normal (the larger
  //! of the two exams' grids): the loss in layers of voxels (Evidence sites only, else 0)
  double max_depth_voxels = 0.0;
  double volume_mm3 = 0.0;          //!< ∫ max(0, −d) dA over the patch
  Vec3 centroid_mm = Vec3::Zero();  //!< area-weighted, follow-up world
  double mean_score = 0.0, max_score = 0.0;
  std::int64_t vertices = 0;
};

//! Noise of one per-vertex cue on one bone: robust location and scale over the vertices used.
struct CueNoise {
  double median = 0.0;
  double sigma = 0.0;         //!< 1.4826 × median absolute deviation, floored (FollowupOptions)
  std::int64_t vertices = 0;  //!< vertices used (with a finite value, away from first-pass sites)
};

struct FollowupBone {
  int label = 0;
  BoneStatus status = BoneStatus::Failed;
  std::string reason;  //!< why, when Failed (describe_outcome(status, reason) is the text reports print)
  std::shared_ptr<Mesh> baseline, followup;  //!< followup carries every per-vertex property
  SurfaceStats baseline_surface, followup_surface;
  RigidRegistrationResult registration;  //!< surface ICP (register_rigid.h)
  IntensityRefinementResult intensity;   //!< its refinement from the images (when enabled)
  bool intensity_refined = false;        //!< `transform` is the intensity-refined one
  RigidTransform transform;              //!< baseline world → follow-up world used for everything below
  double centroid_shift_mm = 0.0;        //!< |T(c) − c|, c the baseline surface's area centroid
  HausdorffResult hausdorff;
  SurfaceDistanceResult distance;
  NormaliseResult geometry;
  double harmonise_scale = 1.0, harmonise_offset = 0.0;  //!< follow-up intensity ↦ scale·x + offset
  double mean_tex_diff = 0.0, max_tex_diff = 0.0;        //!< over vertices with a value
  std::int64_t texture_missing = 0;                      //!< vertices without an outside voxel in either exam
  std::int64_t tex_change_missing = 0;                   //!< vertices without a `v:tex_change`
  CueNoise loss_noise;                                   //!< of the loss −v:dist_followup_mm, mm
  CueNoise texture_noise;                                //!< of v:tex_change
  CueNoise external_noise;                               //!< of |v:tex_diff| (when evidence_external_texture)
  double max_evidence = 0.0;                             //!< max of v:followup_evidence, noise units
  double evidence_noise_quantile = 0.0;  //!< site_noise_quantile of the evidence over the background
  double site_peak_threshold = 0.0;      //!< the peak evidence a site had to reach on this bone
  std::vector<ErosionSite> sites;
  //! Step 6 (when marrow_change): the texture-only sites (kind "oedema"), by decreasing volume, ids 1, 2, …
  std::vector<MarrowRegion> oedema_sites;
  std::int64_t marrow_regions = 0;       //!< every marrow region found (oedema sites and the others)
  std::int64_t marrow_voxels = 0;        //!< interior voxels compared
  double marrow_sigma = 0.0;             //!< noise of the smoothed marrow change used, image units
  double marrow_own_sigma = 0.0;         //!< the bone's own estimate of it (before the district cap)
  bool marrow_sigma_capped = false;      //!< step 6 ran with the district's cap (file comment)
  double marrow_peak_threshold_z = 0.0;  //!< the peak |z| a marrow region had to reach
  double eroded_volume_mm3 = 0.0;
  double eroded_percent = 0.0;  //!< of the baseline bone volume
  int ramris_estimate = 0;      //!< 0–10
};

struct FollowupResult {
  std::vector<FollowupBone> bones;  //!< in label order
  //! The district-level alignment (when enabled). Only a start for the bones: its RMSE and inlier checks
  //! are off (bones move by their own motions, so the district never fits as one body).
  RigidRegistrationResult district;
  //! Bones left out of the district's union: their volumes differ by more than ×0.7 between the exams.
  std::vector<int> district_excluded;
  std::vector<int> baseline_only, followup_only;  //!< labels present in one exam only (not analysed)
  std::vector<std::string> epsilon_properties;    //!< "v:followup_eps_1", …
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

//! Evidence of bone loss at a vertex from its noise-normalised loss z_g and texture change z_t (NaN: none):
//! max(0, z_g) + Φ(z_g − gate_z)·max(0, z_t) (file comment, step 4); NaN when z_g is not finite.
double loss_evidence(double z_geometry, double z_texture, double gate_z = 0.0);

//! Median and 1.4826 × median absolute deviation of the finite values (the median of an even count: the mean
//! of the two middle values), sigma floored at min_sigma. \throw InvalidInput when no value is finite.
CueNoise robust_noise(const std::vector<double>& values, double min_sigma = 0.0);

//! RAMRIS erosion step of an eroded share of the bone volume (percent): 0 for ≤ 0, else ⌈p/10⌉ capped at 10.
int ramris_step(double eroded_percent);

//! Area under the ROC curve of scores against binary truth (ties count ½; NaN scores are left out).
//! \throw InvalidInput when sizes differ or either class is empty.
double roc_auc(const std::vector<double>& scores, const std::vector<bool>& truth);

}  // namespace osteomap

#pragma once
//! \file wrist_phantom.h
//! \brief The wrist phantom: a baseline and a follow-up MRI-like exam of one wrist (T1-weighted look,
//! intensities in [0, 1]) with label masks of 15 bones, per-bone rigid motions and erosions at known sites,
//! with exact ground truth. Test and demo data of registration and of the follow-up pipeline.
//!
//! Units and frames. Everything is world millimetres in the NIfTI RAS+ frame of the grid (volume.h). The
//! phantom is a left wrist scanned in the "superman" position (prone, arm overhead, palm down): +x radial
//! (thumb side), +y palmar, +z distal (toward the fingers). Both exams share one grid and one world frame.
//!
//! Bones (labels 1–15, names as LabelConvention::Wrist in core/labels.h): 1 scaphoid, 2 lunate,
//! 3 triquetrum, 4 pisiform, 5 trapezium, 6 trapezoid, 7 capitate, 8 hamate, 9 radius, 10 ulna, 11–15 the
//! bases of metacarpals 1–5. Each bone is one *rounded box*: a box of half extents e (some may be 0: a
//! capsule or a sphere) dilated by a ball of radius ρ, at a centre c with an orientation (columns of `axes`
//! = the box's local x, y, z in world). Its signed distance is exact inside and outside, its volume is
//! Steiner's formula 8·e_x·e_y·e_z + 8ρ(e_x·e_y + e_y·e_z + e_z·e_x) + 2πρ²(e_x + e_y + e_z) + 4/3·πρ³ and
//! its centroid is c. Sizes and places are roughly anatomical (capitate 14×16×22 mm, distal radius
//! 34×21×30 mm, …); the distal radius and ulna and the metacarpal bases are closed short bones that lie
//! wholly inside the field of view, so every mask surface is closed. Neighbouring bones are separated by a
//! joint space of at least 2 mm in the baseline and at least kWristMinGapMm (1.5 mm) in the follow-up
//! (exact distances between the shapes, see WristPhantomModel::gap_mm), so every bone surface has voxels
//! outside it that belong to no bone.
//!
//! Tissues and intensities (WristIntensity): each bone is a cortical shell (intact SDF ∈ (−0.8 mm, 0]),
//! dark, around fatty marrow, bright; the joint space (points outside every bone whose distances to the two
//! nearest bones sum to less than kWristJointWidthMm: cartilage and fluid) intermediate-dark; soft tissue
//! (muscle, tendons, synovium) intermediate, inside the wrist outline, a z-parallel rounded rectangle around
//! the bones with a 3 mm subcutaneous fat layer (bright) under its surface; air outside it. Erosion
//! cavities hold pannus (dark). The soft tissue runs to the field of view's z ends (the arm continues).
//!
//! Follow-up motion. Bone b moves by its own rigid transform T_b (baseline world → follow-up world, mm):
//! T_b(x) = R_b (x − c_b) + c_b + t_b, a rotation about the bone's baseline centroid c_b by an angle drawn
//! in [0.4, 1]·max_rotation_deg about a uniformly random axis, and a translation of length drawn in
//! [0.4, 1]·max_translation_mm in a random direction (seeded). Where a pair of bones would come closer than
//! kWristMinGapMm (+0.1 mm), both of their motions (angle and translation) are scaled by 0.8, repeatedly,
//! so crowded bones move less than the maximum. The follow-up bone is the baseline shape moved by T_b: its
//! SDF at p is the baseline SDF at T_b⁻¹(p) (evaluated through the composed pose: axes R_b·axes, centre
//! c_b + t_b), so there is no resampling error.
//!
//! Erosion sites (construction). A site on bone b has a centre c on the surface of the *intact* follow-up
//! bone, on one of its flat faces, an outward unit normal n there, a ball radius r and a depth d. Its ball
//! B = {x : |x − m| < r} has its centre at m = c + (r − d)·n, so it reaches exactly d below the surface
//! along −n, and the cavity is bone ∩ B. Sites are placed so that the whole ball's footprint lies on the
//! face's flat part, so the cavity is exactly a spherical cap of height d: volume π·d²·(3r − d)/3, opening
//! radius √(d·(2r − d)). Erosion sites have r ∈ [2, 3.5] mm and d ∈ [1.5, 3] mm; they face soft tissue:
//! every other bone is at least r + kWristJointWidthMm from m (the cavity's surroundings are soft tissue, not
//! joint space), and the ball stays ≥ 0.5 mm inside the fat layer. Sites on one bone are ≥ 1 mm apart
//! (between balls). In the follow-up each cavity is removed from the bone's mask and filled with pannus;
//! in the baseline it does not exist (baseline_depth_mm = 0). `erosions` sites are spread over
//! 2 + (K − 1)/2 bones (K for K ≤ 2), chosen at random among the bones with a free flat face.
//!
//! Healing (options.healing, default on). One extra site, on a bone of its own, last in `sites`: in the
//! baseline it is a cavity of depth d₀ = baseline_depth_mm ∈ [2.2, 3] mm filled with pannus; in the
//! follow-up it has shrunk to depth d = 0.4·d₀ (same c, n, r ∈ [2.5, 3.5] mm; d₀ + d ≤ 2r so the
//! follow-up cap lies inside the baseline cap) and what remains of it holds soft tissue (the inflammation
//! has resolved). So there the baseline − follow-up intensity just outside the follow-up surface is
//! negative (pannus 0.15 → soft tissue 0.40), the bone between the two caps is bone again (healed_truth) and
//! nothing there counts as eroded.
//!
//! Oedema sites (options.oedema, default 0 = none; a documented count, off by default so that the phantom's
//! bytes and every erosion figure stay what they were). Bone-marrow oedema, the early sign in rheumatoid
//! arthritis, changes the marrow's grey level without any change of shape or labels. Site k is a ball of
//! radius r ∈ [1.5, 2.5] mm in the marrow of a bone with no erosion or healing site (one bone per oedema
//! site, drawn from its own seeded stream, so the motions and erosion sites are the same with or without
//! oedema), centred at a depth D ∈ [r + 1, r + 2.5] mm below the intact follow-up surface (2.5–5 mm): the
//! ball lies wholly in the marrow (≥ 0.2 mm inside the 0.8 mm cortex), so its volume is 4/3·π·r³. Only the
//! follow-up has it; the marrow there takes WristIntensity::oedema (T1: water-rich marrow is darker than
//! fatty marrow, towards the soft-tissue level). The analogues on other contrasts, not modelled here: on
//! fat-suppressed T2/STIR oedema is bright against dark (suppressed) marrow; on CT it is nearly invisible
//! (a few HU; dual-energy CT's virtual non-calcium images show it). Truth: WristPhantom::oedema_sites (centre
//! in both frames, radius, depth, volume), and wrist_phantom.json's "oedema_sites" (written when
//! options.oedema > 0). The masks and the eroded/healed truths do not change.
//!
//! Ground truth. eroded_truth (follow-up grid) is 1 at voxel centres inside the baseline bone moved by T_b
//! (baseline cavities removed) and outside the follow-up bone: exactly the follow-up erosion cavities.
//! healed_truth is 1 inside the follow-up bone and outside the moved baseline bone (the healing site's
//! regrown bone). Masks are decided at voxel centres (bone SDF < 0),
//! consistent with the image. WristPhantomModel::site_at classifies mesh vertices by site.
//!
//! Partial volume and noise. Every voxel is the mean of n×n×n sub-samples at index offsets (s + ½)/n − ½
//! around its centre, computed so only where a tissue boundary may pass within reach of them (decided on the
//! exact SDFs at the centre), other voxels taking their centre's value. Then noise of σ = noise_sigma:
//! Rician (magnitude of the value plus complex Gaussian noise, so ≥ 0) or Gaussian, and a clamp to [0, 1].
//! Float32. Reproducibility: geometry (motions, sites) comes from std::mt19937_64 streams seeded with
//! splitmix64 of the seed; noise from one std::mt19937_64 per exam and z slice seeded with
//! splitmix64(splitmix64(seed) + slice + exam·2³²), turned into normal deviates by Box–Muller on its raw
//! 64-bit output: the same seed gives byte-identical volumes for any thread count.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "osteomap/core/volume.h"

namespace osteomap {

//! Labels of the wrist phantom's bones (1–15).
enum class WristBone : int {
  Scaphoid = 1,
  Lunate,
  Triquetrum,
  Pisiform,
  Trapezium,
  Trapezoid,
  Capitate,
  Hamate,
  Radius,
  Ulna,
  Mc1,
  Mc2,
  Mc3,
  Mc4,
  Mc5
};
constexpr int kWristBoneCount = 15;
//! Minimal distance between the surfaces of any two bones, in both exams, mm.
constexpr double kWristMinGapMm = 1.5;
//! Joint space: outside every bone, where the distances to the two nearest bones sum to less than this, mm.
constexpr double kWristJointWidthMm = 3.5;
//! Cortical shell thickness, mm.
constexpr double kWristCorticalMm = 0.8;
//! Thickness of the subcutaneous fat layer under the wrist outline, mm.
constexpr double kWristFatMm = 3.0;
//! Most erosion sites (options.erosions) the phantom accepts.
constexpr int kWristMaxErosions = 12;
//! Most oedema sites (options.oedema) the phantom accepts.
constexpr int kWristMaxOedema = 6;

//! Tissue classes of the wrist phantom.
enum class WristTissue : std::uint8_t { Air, Fat, SoftTissue, Joint, Cortex, Marrow, Pannus, Oedema };

//! Noise-free T1-weighted intensities of the tissues, in [0, 1].
struct WristIntensity {
  static constexpr double cortex = 0.05;
  static constexpr double marrow = 0.85;  //!< fatty marrow
  static constexpr double joint = 0.30;   //!< cartilage and joint fluid
  static constexpr double soft_tissue = 0.40;
  static constexpr double fat = 0.90;
  static constexpr double air = 0.0;
  static constexpr double pannus = 0.15;  //!< erosion cavities (and the healing site's baseline cavity)
  static constexpr double oedema = 0.50;  //!< oedematous marrow (follow-up only): fatty marrow turned watery
};

enum class WristNoiseModel { Rician, Gaussian };

struct WristPhantomOptions {
  std::uint64_t seed = 1;          //!< seed of motions, sites and noise; same seed → byte-identical output
  Vec3 spacing_mm{0.4, 0.4, 0.8};  //!< voxel size of the axis-aligned RAS grid, each in (0, 2] mm
  int erosions = 4;                //!< erosion sites in the follow-up, 0–kWristMaxErosions
  bool healing = true;             //!< one extra site present in the baseline that shrinks in the follow-up
  int oedema = 0;             //!< oedema sites in the follow-up's marrow, 0–kWristMaxOedema (file comment)
  double noise_sigma = 0.02;  //!< σ of the noise, intensity units, in [0, 0.25]
  WristNoiseModel noise_model = WristNoiseModel::Rician;
  double max_rotation_deg = 3.0;    //!< largest per-bone rotation of the follow-up, degrees, in [0, 10]
  double max_translation_mm = 1.5;  //!< largest per-bone translation of the follow-up, mm, in [0, 3]
  int supersampling = 3;            //!< n: n×n×n partial-volume sub-samples near boundaries (1–5)
};

//! One bone of the phantom and its ground truth (world mm).
struct WristPhantomBone {
  int label = 0;
  std::string name;                  //!< "scaphoid", …, "mc5"
  Vec3 centroid_mm;                  //!< baseline centroid of the intact bone (the box centre)
  Vec3 followup_centroid_mm;         //!< T(centroid_mm)
  Mat3 axes;                         //!< baseline orientation: columns = the box's local x, y, z in world
  Vec3 half_extents_mm;              //!< e, the inner box's half extents (local axes)
  double rounding_mm = 0.0;          //!< ρ, the dilation radius
  double volume_mm3 = 0.0;           //!< intact bone (Steiner's formula), the same in both exams
  double baseline_volume_mm3 = 0.0;  //!< minus the baseline cavity (healing site)
  double followup_volume_mm3 = 0.0;  //!< minus the follow-up cavities
  //! Baseline world → follow-up world, mm: (x_f, 1)ᵀ = transform · (x_b, 1)ᵀ (rotation about centroid_mm).
  Mat4 transform = Mat4::Identity();
  double rotation_deg = 0.0;      //!< angle of the rotation
  double translation_mm = 0.0;    //!< |t|, the centroid's displacement
  std::vector<int> sites;         //!< indices into the phantom's sites on this bone
  std::vector<int> oedema_sites;  //!< indices into the phantom's oedema sites on this bone
};

//! An erosion (or healing) site; see the file comment for the construction.
struct WristErosionSite {
  int bone = 0;                    //!< label
  Vec3 centre_mm;                  //!< on the intact follow-up bone's surface, follow-up world
  Vec3 normal;                     //!< outward unit normal there, follow-up world
  double radius_mm = 0.0;          //!< r
  double depth_mm = 0.0;           //!< d, follow-up depth along −normal (> 0)
  bool healing = false;            //!< the healing site (present in the baseline, shrinks)
  double baseline_depth_mm = 0.0;  //!< 0 for an erosion (no baseline cavity); d₀ > d for the healing site
  Vec3 baseline_centre_mm;         //!< T⁻¹(centre_mm), on the baseline bone's surface
  Vec3 baseline_normal;            //!< R⁻¹·normal
  double cavity_volume_mm3 = 0.0;  //!< follow-up cavity, π d² (3r − d) / 3
  double baseline_cavity_volume_mm3 = 0.0;  //!< baseline cavity (0 unless healing)
  //! Centre of the follow-up ball, c + (r − d)·n.
  Vec3 ball_centre_mm() const { return centre_mm + (radius_mm - depth_mm) * normal; }
  //! Centre of the baseline ball in the baseline world, T⁻¹(c + (r − d₀)·n) (meaningful when d₀ > 0).
  Vec3 baseline_ball_centre_mm() const {
    return baseline_centre_mm + (radius_mm - baseline_depth_mm) * baseline_normal;
  }
};

//! An oedema site: a ball of the follow-up marrow whose grey level changes (file comment).
struct WristOedemaSite {
  int bone = 0;             //!< label
  Vec3 centre_mm;           //!< ball centre, follow-up world
  Vec3 baseline_centre_mm;  //!< T⁻¹(centre_mm), baseline world
  double radius_mm = 0.0;   //!< r
  double depth_mm = 0.0;    //!< D, the centre's depth below the intact bone's surface (−SDF)
  double volume_mm3 = 0.0;  //!< 4/3 π r³ (the ball lies wholly in the marrow)
  double baseline_intensity = WristIntensity::marrow;  //!< noise-free grey level there, baseline
  double followup_intensity = WristIntensity::oedema;  //!< and follow-up
};

//! The analytic phantom at one world point of one exam, without noise or partial volume.
struct WristPoint {
  int label = 0;  //!< bone label (cavities excluded), 0 outside every bone
  int site = -1;  //!< index of the site whose cavity holds the point in this exam, else −1
  WristTissue tissue = WristTissue::Air;
  double intensity = WristIntensity::air;
  double sdf_mm = 0.0;  //!< SDF of the nearest bone, cavities included (< 0 inside; large values capped)
};

//! Where things are, world mm.
struct WristPhantomLayout {
  Vec3 outline_centre_mm;                   //!< axis of the wrist outline (parallel to z)
  std::array<double, 2> outline_half_mm{};  //!< half width (x) and half depth (y) of the outline
  double outline_corner_mm = 0.0;           //!< corner radius of the rounded-rectangle outline
  double fat_mm = kWristFatMm;
  std::array<Vec3, 2> fov_mm;  //!< world box {min, max} covered by the grid's voxel centres
};

class WristPhantomModel;
struct WristPhantom;

//! The phantom's analytic model: validates the options, places the bones, draws the follow-up motions and
//! the sites, and evaluates everything without sampling. Const and thread-safe; copies share the model.
class WristPhantomModel {
 public:
  //! \throw InvalidInput on a spacing not finite or not in (0, 2] mm, a noise σ not in [0, 0.25], erosions
  //!        outside 0–12, a motion bound outside its range, supersampling outside 1–5, a grid of over 2^27
  //!        voxels, or sites that cannot be placed (never for the allowed counts with the built-in layout).
  explicit WristPhantomModel(const WristPhantomOptions& options = {});
  ~WristPhantomModel();
  WristPhantomModel(const WristPhantomModel&);
  WristPhantomModel& operator=(const WristPhantomModel&);

  const WristPhantomOptions& options() const;
  const Grid& grid() const;                            //!< the sampling grid of both exams
  const std::vector<WristPhantomBone>& bones() const;  //!< labels 1–15, in label order
  const std::vector<WristErosionSite>& sites() const;  //!< erosions first, the healing site (if any) last
  const std::vector<WristOedemaSite>& oedema_sites() const;  //!< options.oedema of them
  const WristPhantomLayout& layout() const;
  //! \throw InvalidInput for a label outside 1–15.
  const WristPhantomBone& bone(int label) const;

  //! The analytic phantom at world point p (mm) of the baseline (followup = false) or follow-up exam.
  WristPoint evaluate(const Vec3& p_mm, bool followup) const;
  //! Signed distance (mm, < 0 inside) of bone `label` in one exam, cavities removed: max(intact, −ball).
  //! Its sign is exact; the distance is exact inside and away from cavities, a lower bound near them.
  //! \throw InvalidInput for a label outside 1–15.
  double bone_sdf(int label, bool followup, const Vec3& p_mm) const;
  //! Exact signed distance (mm) of the intact bone (no cavities); the follow-up one is the baseline one
  //! at T⁻¹(p). \throw InvalidInput for a label outside 1–15.
  double intact_bone_sdf(int label, bool followup, const Vec3& p_mm) const;
  //! For a vertex p (follow-up world, mm) of bone `label` (0 = any bone): the index of the site whose
  //! follow-up cavity surface (the spherical cap bone ∩ ∂B, rim included) lies within tolerance_mm of p,
  //! the nearest if several, else −1. The healing site counts only when include_healing.
  int site_at(int label, const Vec3& p_followup_mm, double tolerance_mm, bool include_healing = false) const;
  //! Exact smallest distance (mm) between the surfaces of two intact bones in one exam (negative: overlap).
  //! \throw InvalidInput for a label outside 1–15 or a == b.
  double gap_mm(int label_a, int label_b, bool followup) const;
  //! Samples both exams on grid() (parallel over slices, TBB; same bytes for any thread count).
  WristPhantom sample() const;

 private:
  struct Impl;
  std::shared_ptr<const Impl> impl_;
};

//! The sampled phantom: both exams, their masks and the ground truth.
struct WristPhantom {
  ImageVolume baseline_image;   //!< intensities in [0, 1] (noise included)
  LabelVolume baseline_labels;  //!< bone labels 1–15 at voxel centres, 0 elsewhere
  ImageVolume followup_image;   //!< same grid
  LabelVolume followup_labels;
  Volume<std::uint8_t> eroded_truth;  //!< follow-up grid: 1 = eroded (moved baseline bone ∖ follow-up bone)
  Volume<std::uint8_t> healed_truth;  //!< follow-up grid: 1 = regrown (follow-up bone ∖ moved baseline bone)
  std::vector<WristPhantomBone> bones;        //!< labels 1–15 in order
  std::vector<WristErosionSite> sites;        //!< erosions first, the healing site (if any) last
  std::vector<WristOedemaSite> oedema_sites;  //!< texture-only sites (options.oedema)
  WristPhantomOptions options;
  WristPhantomLayout layout;
  WristPhantomModel model;  //!< the analytic model it was sampled from

  //! See WristPhantomModel::site_at.
  int site_at(int label, const Vec3& p_followup_mm, double tolerance_mm, bool include_healing = false) const {
    return model.site_at(label, p_followup_mm, tolerance_mm, include_healing);
  }
  //! See WristPhantomModel::bone_sdf.
  double bone_sdf(int label, bool followup, const Vec3& p_mm) const {
    return model.bone_sdf(label, followup, p_mm);
  }
  //! \throw InvalidInput for a label outside 1–15.
  const WristPhantomBone& bone(int label) const { return model.bone(label); }
};

//! Generates the phantom: WristPhantomModel(options).sample().
WristPhantom make_wrist_phantom(const WristPhantomOptions& options = {});

//! Names of the files io::write_wrist_phantom writes, in the order it writes them.
std::vector<std::string> wrist_phantom_files();

//! The phantom's truth as JSON text (what wrist_phantom.json holds: transforms, sites, volumes).
std::string wrist_phantom_truth_json(const WristPhantom& phantom);

}  // namespace osteomap

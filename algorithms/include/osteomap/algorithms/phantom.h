#pragma once
//! \file phantom.h
//! \brief The spine phantom: a CT-like lumbar spine (L1–L5) with exact ground truth, the project's own test
//! and demo data.
//!
//! Geometry. Every vertebra is a union (min) of analytic signed distance functions (SDF, mm, < 0 inside),
//! in the vertebra's frame: origin at the nominal body centre, +x toward the patient's Right, +y Anterior,
//! +z Superior (RAS+, so the arch and processes lie toward −y). Parts:
//! - body (functional region 1): an elliptic cylinder with rounded edges whose posterior side is flattened
//!   like the posterior wall of a real lumbar body (40 mm wide, 17 mm anterior semi-axis, posterior wall
//!   14 mm behind the centre, 24 mm tall, 5 mm edge radius);
//! - arch (region 2): two pedicles (posterior bars from the upper half of the body, lateral to a 16 mm wide
//!   spinal canal) and the lamina closing the canal behind it (canal 18 mm deep at the midline);
//! - processes (region 3): a spinous process (posterior, tilted 20° inferior) and two transverse processes
//!   (lateral from the pedicle–lamina junctions, swept 30° posterior).
//! The dimensions are chosen so that, measured from the true body centroid, the body surface lies within
//! [0, T1), the arch mostly within [T1, T2) and the processes mostly beyond T2 (about 95 % of the surface
//! area of a healthy vertebra, see PhantomVertebra::band_agreement), which is what a classification of
//! functional regions by distance from the body centroid needs.
//! The five vertebrae (VerSe labels 20–24 = L1–L5) are stacked along +z, L1 on top, one every 32 mm; the
//! gaps between the bodies are intervertebral discs (a column of the body's cross-section, label 0 in the
//! mask). Around them soft tissue, a 6 mm outer layer of fat inside an elliptic body outline, air outside.
//!
//! Fracture model. A fractured vertebra's body is wedge-compressed: its superior endplate is tilted so that
//! the anterior height is 55 % of the (unchanged) posterior height (a plane through the posterior-superior
//! edge, intersected with the body); the arch is unchanged; the space freed above the collapsed endplate
//! becomes disc tissue. Its body's cancellous bone is compacted (impacted trabeculae): its HU is the
//! vertebra's cancellous HU × kFractureCompaction (220 → 350 HU healthy, 90 → 143 HU osteoporotic). So a
//! fractured body differs clearly in mean HU, in volume (−20 %) and in its centroid (2.2 mm lower, 1.2 mm
//! further back); its distance thresholds move little (T1 22.0 → 21.95 mm, T2 37.85 → 37.05 mm), since the
//! posterior wall and the arch keep their place.
//!
//! Grey levels (HU). Cortical shell (SDF ∈ (−1 mm, 0)) 1000, cancellous bone 220 (healthy) / 90
//! (osteoporotic), discs 90, soft tissue (including the spinal canal) 40, fat −100, air −1000. Partial
//! volume: every voxel is the mean of n×n×n sub-samples at index offsets (s + ½)/n − ½ (s = 0..n−1) around
//! its centre; it is computed so only where a tissue boundary may pass within reach of the sub-samples
//! (decided on the SDFs at the centre, with 0.1 mm to spare), every other voxel getting its centre's value,
//! which is the same mean. Then Gaussian noise σ = noise_hu, and rounding to integer HU. The label mask
//! and the region map are decided at voxel centres (a voxel belongs to a vertebra when the vertebra's SDF
//! at its centre is < 0), consistent with the partial-volume image.
//!
//! Reproducibility. Noise comes from one std::mt19937_64 per z slice (array axis 2) seeded with
//! splitmix64(splitmix64(seed) + slice), turned into normal deviates by Box–Muller on its raw 64-bit output
//! (no std:: distribution), so the same seed gives byte-identical volumes for any thread count and any
//! standard library (std::log/cos/sin aside, whose last-bit differences vanish in the rounding to integer HU
//! but for rare ties).
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "osteomap/core/volume.h"

namespace osteomap {

//! Functional regions of a vertebra, as stored in the region map.
enum class PhantomRegion : std::uint8_t { None = 0, Body = 1, Arch = 2, Processes = 3 };

//! Tissue classes of the phantom.
enum class PhantomTissue : std::uint8_t { Air, Fat, SoftTissue, Disc, Cortical, Cancellous };

//! HU of the phantom's tissues.
struct PhantomHU {
  static constexpr double cortical = 1000.0;
  static constexpr double cancellous = 220.0;  //!< healthy
  static constexpr double cancellous_osteoporotic = 90.0;
  static constexpr double disc = 90.0;
  static constexpr double soft_tissue = 40.0;
  static constexpr double fat = -100.0;
  static constexpr double air = -1000.0;
};
//! Factor on the cancellous HU of a fractured body (compaction): 350 / 220.
constexpr double kFractureCompaction = 350.0 / 220.0;

struct SpinePhantomOptions {
  std::uint64_t seed = 1;                 //!< noise seed; same seed → byte-identical output
  Vec3 spacing_mm{0.5, 0.5, 1.0};         //!< voxel size of the default axis-aligned RAS grid, each in (0, 5]
  double noise_hu = 20.0;                 //!< σ of the Gaussian noise added to every voxel, HU (≥ 0)
  std::vector<std::string> osteoporotic;  //!< vertebrae with osteoporotic cancellous bone ("L3")
  std::vector<std::string> fractured;     //!< vertebrae with a wedge compression fracture ("L2")
  //! Sampling grid override (dims and full index→world affine: oblique, permuted, LPS...). The phantom stays
  //! defined in world mm and is sampled on this grid; spacing_mm is then ignored. Unset: the axis-aligned
  //! RAS grid spine_phantom_grid(diag(spacing_mm)), with the spine at its centre.
  std::optional<Grid> grid;
  int supersampling = 3;  //!< n: n×n×n partial-volume sub-samples near boundaries (1–5)
};

//! Dimensions of one vertebra (mm, degrees), in the vertebra's frame (see the file comment).
struct VertebraDimensions {
  double body_width = 40.0;            //!< x extent of the body
  double body_anterior = 17.0;         //!< anterior semi-axis of the body's ellipse (y)
  double body_posterior = 14.0;        //!< distance of the flat posterior wall behind the centre (y)
  double body_height = 24.0;           //!< posterior (nominal) height (z), centred on the origin
  double body_anterior_height = 24.0;  //!< height at the anterior edge (0.55 × body_height when fractured)
  double body_edge_radius = 5.0;       //!< rounding of the body's rims
  double canal_width = 16.0;           //!< between the pedicles' inner faces
  double canal_depth = 18.0;           //!< posterior wall of the body → anterior face of the lamina
  double pedicle_width = 6.0;          //!< x
  double pedicle_height = 9.0;         //!< z
  double pedicle_z = 5.5;              //!< height of the pedicles' axis above the body centre
  double lamina_thickness = 3.5;       //!< y
  double lamina_height = 11.0;         //!< z
  double lamina_z = 2.75;              //!< height of the lamina's centre above the body centre
  double spinous_length = 26.0;        //!< from the lamina's posterior face
  double spinous_tilt_deg = 20.0;      //!< inferior tilt
  double spinous_width = 6.0;          //!< x
  double spinous_height = 10.0;        //!< z
  double transverse_length = 22.0;     //!< from the pedicle's outer face
  double transverse_tilt_deg = 30.0;   //!< posterior sweep
  double transverse_thickness = 6.0;   //!< in the axial plane, across the process
  double transverse_height = 8.0;      //!< z
  double part_edge_radius = 1.5;       //!< rounding of pedicles, lamina and processes
  double cortical_thickness = 1.0;     //!< cortical shell
};

//! One vertebra of the phantom and its ground truth.
struct PhantomVertebra {
  int label = 0;     //!< VerSe id (20 = L1 … 24 = L5)
  std::string name;  //!< "L1" … "L5"
  bool osteoporotic = false;
  bool fractured = false;
  Vec3 origin_mm;                //!< world position of the vertebra frame's origin (nominal body centre)
  Vec3 body_centroid_mm;         //!< centroid of the body part (world mm), from its exact SDF
  Vec3 body_centroid_voxel;      //!< the same as continuous 0-based voxel indices of the sampling grid
  double body_volume_mm3 = 0.0;  //!< volume of the body part
  double t1_mm = 0.0;            //!< design threshold body | arch: distance from the body centroid
  double t2_mm = 0.0;            //!< design threshold arch | processes
  //! Fraction of the analytic surface area whose distance band ([0,T1) body, [T1,T2) arch, ≥ T2 processes)
  //! equals its true part; T1, T2 are the pair that maximises it (found on a 0.5 mm surface sampling).
  double band_agreement = 0.0;
  double cancellous_hu = 0.0;       //!< cancellous HU of the arch and processes
  double body_cancellous_hu = 0.0;  //!< cancellous HU of the body (compacted when fractured)
  VertebraDimensions dims;
};

//! The analytic phantom at one world point, without noise or partial volume.
struct PhantomPoint {
  int label = 0;                               //!< vertebra label, 0 outside every vertebra
  PhantomRegion region = PhantomRegion::None;  //!< part whose SDF is smallest (inside a vertebra)
  PhantomTissue tissue = PhantomTissue::Air;
  double hu = PhantomHU::air;
  double sdf_mm = 0.0;  //!< signed distance to the nearest vertebra surface (< 0 inside; large values capped)
};

//! Where things are, world mm.
struct SpinePhantomLayout {
  double pitch_mm = 32.0;        //!< distance between consecutive vertebrae along +z (body 24 + disc 8)
  Vec3 torso_centre_mm;          //!< axis of the elliptic body outline (parallel to z)
  double torso_semi_x_mm = 0.0;  //!< semi-axes of the body outline
  double torso_semi_y_mm = 0.0;
  double fat_mm = 6.0;         //!< thickness of the fat layer inside the outline
  std::array<Vec3, 2> fov_mm;  //!< world box {min, max} holding the whole phantom (the default grid's extent)
};

//! The sampled phantom.
struct SpinePhantom {
  ImageVolume ct;                          //!< HU, integer values (noise included)
  LabelVolume labels;                      //!< vertebra labels 20–24 at voxel centres, 0 elsewhere
  Volume<std::uint8_t> regions;            //!< PhantomRegion at voxel centres (0 outside vertebrae)
  std::vector<PhantomVertebra> vertebrae;  //!< L1 … L5
  SpinePhantomOptions options;             //!< as given (grid filled in)
  SpinePhantomLayout layout;
};

//! The phantom's analytic model: validates the options, places the vertebrae and computes the ground truth
//! (centroids, thresholds). Evaluating and sampling are const and thread-safe.
class SpinePhantomModel {
 public:
  //! \throw InvalidInput on a spacing that is not finite or not in (0, 5] mm, negative or non-finite noise,
  //!        an unknown vertebra name (naming it), supersampling outside 1–5, a grid of over 2^27 voxels.
  explicit SpinePhantomModel(const SpinePhantomOptions& options = {});
  ~SpinePhantomModel();
  SpinePhantomModel(const SpinePhantomModel&);
  SpinePhantomModel& operator=(const SpinePhantomModel&);

  const SpinePhantomOptions& options() const;  //!< with options().grid set to the sampling grid
  const Grid& grid() const;
  const std::vector<PhantomVertebra>& vertebrae() const;
  const SpinePhantomLayout& layout() const;

  //! The analytic phantom at world point p (mm).
  PhantomPoint evaluate(const Vec3& p_mm) const;
  //! Samples the phantom on grid() (parallel over slices, TBB; same bytes for any thread count).
  SpinePhantom sample() const;

 private:
  struct Impl;
  std::shared_ptr<const Impl> impl_;
};

//! Grid with this linear part (columns = world step of one voxel along each array axis, mm) whose voxel
//! centres cover the phantom's field of view, centred on it to within a fixed fraction of a voxel (so that no
//! voxel centre falls exactly on one of the phantom's flat faces). diag(spacing) gives the default grid.
//! \throw InvalidInput on a singular linear part or a grid of over 2^27 voxels.
Grid spine_phantom_grid(const Mat3& linear);

//! Generates the phantom: SpinePhantomModel(options).sample().
SpinePhantom make_spine_phantom(const SpinePhantomOptions& options = {});

//! Names of the files write_spine_phantom writes, in the order it writes them.
std::vector<std::string> spine_phantom_files();

//! The phantom's truth as JSON text (what phantom.json holds: every parameter, the seed, the grid, and per
//! vertebra its label, name, state, body centroid (mm and voxel), T1/T2 thresholds (mm), band agreement and
//! part dimensions). io::write_spine_phantom writes it with the volumes.
std::string spine_phantom_truth_json(const SpinePhantom& phantom);

}  // namespace osteomap

#pragma once
//! \file vertebra_regions.h
//! \brief Functional regions of a vertebra (0 body, 1 arch, 2 processes) from its anatomy: the vertebral
//! canal as the landmark, the body as the thick part in front of it, the arch as the bony ring around it and
//! the processes as what extends beyond that ring ("canal" method).
//!
//! All positions and lengths are world millimetres (NIfTI RAS+ scanner frame, through the mask's full
//! affine). Method, on the voxels of one label (cropped, cavities filled):
//! 0. **Analysis grid.** The label's indicator is Gaussian-smoothed by `analysis_smoothing_vox` voxels of
//!    its own grid (per axis) and read trilinearly at ½ on an isotropic grid of `analysis_spacing_mm` (the
//!    mask's axes; its finest spacing when that is finer): the steps below run on that grid. Why: every
//!    landmark below (the canal's wall, the ring's thickness, the body's inscribed radius) is a distance
//!    on voxels; on the mask's own voxels it moves by whole voxels with a resampling or a one-voxel
//!    boundary error (measured: region agreement 86–95 % with the unperturbed run), on the smoothed field
//!    it moves by a fraction of one (95–98 %). σ = 0.7 voxel is the surfaces' own smoothing
//!    (extract_surfaces): it removes a one-voxel bump and fills a one-voxel dent of a flat boundary
//!    (their centres read 0.38 and 0.62) and keeps a plate one voxel thick (0.52 at its centre). 0.75 mm
//!    halves the common 1.5 mm clinical spine grid; 0.5 and 0.35 mm gave the same stability within a point
//!    at 3.4× and 10× the cells (bench/README.md), and the cost of 0.75 mm on a 0.8 mm CT is that of the
//!    mask's own voxels.
//!    `analysis_spacing_mm` = 0 runs on the mask's own voxels (no smoothing), the method before.
//! 1. **Frame.** e_ap = the unit vector from the body centroid c to the centre of mass of the label's voxels
//!    (the posterior elements put the centre of mass behind the body); e_lr and e_si = the principal axes of
//!    the voxel centres projected on the plane ⟂ e_ap, e_lr the one of larger variance (a vertebra is wider
//!    than high); e_si·z ≥ 0, e_lr = e_ap × e_si. Frame coordinates (u, v, w) = (e_lr, e_ap, e_si)·(x − c):
//!    v > 0 is posterior of the centroid.
//! 2. **Canal.** The label is resampled (nearest analysis cell) on a grid aligned with the frame (spacing s =
//!    `frame_spacing_mm`, default the analysis grid's spacing) and projected along e_si (a cell of
//!    the (u, v) plane is bone when its column holds a run of bone longer than `projection_min_run_voxels`
//!    voxels of the mask's coarsest spacing): a ring closed at any height, even in a tilted slice, is
//!    closed in the projection, and a one-voxel bump of a noisy boundary into the canal, in whatever slice,
//!    does not shrink it (with "any cell of the column", the bumps of every slice added up:
//!    TotalSegmentator's 3 mm L1 lost a third of its canal's area at boundary noise p = 0.5). Where that
//!    projection holds no canal (a ring closed only by bridges one voxel high) the search is repeated with
//!    any cell of a column. Its holes (background not 4-connected to the border) whose centre lies posterior
//!    of the centroid (v > 0) and on the midline (|u| ≤ R_b, see 3) are candidates. The search is repeated
//!    with the ring's gaps closed (2-D morphological closing by a disc of 1, 2, … `max_closing_voxels`
//!    cells), and the canal's footprint F is the largest candidate over every closing level (the lowest
//!    closing on a tie: a closing only adds bone, so a ring closed without one keeps its canal, and a small
//!    hole of the processes does not win over a ring with a gap). F is no canal when its equivalent radius
//!    √(area/π) is below `min_canal_radius_fraction` × R_b: measured 0.49–0.99 × R_b on 16 real vertebrae
//!    (C6, T9–L5; CT and MRI masks; the phantom 0.77), so 0.25 is half the smallest. At R_b = 13 mm it is
//!    34 mm², under the ~75 mm² of an absolutely stenosed lumbar dural sac, which lies inside the bony canal.
//! 3. **Body.** R_b = the largest inscribed-ball radius of the label (its maximal Euclidean distance to the
//!    background: the body is the thickest part of a vertebra). The body is the 26-connected component at c
//!    of the morphological opening of the label by a ball of radius r = `body_ball_fraction` × R_b (the
//!    union of all balls of radius r inside the bone: pedicles, laminae and processes, thinner than r, drop
//!    out), grown back by `rim_fraction` × r within the label (the opening cuts the body's rims: a
//!    right-angled rim lies (√2 − 1) r from it), and cut at the canal's front (v ≤ front: the pedicles start
//!    at the posterior wall of the body).
//! 4. **Arch and processes.** Rays are cast in every axial slice of the body's height (below) from each
//!    boundary cell of F outward, away from F's centre (not toward the body); a ray that meets bone within
//!    two cells of the wall measures twice the largest distance to the background (3-D Euclidean distance
//!    transform of the label closed by one voxel of the mask — on the analysis grid by a ball of its
//!    coarsest spacing: an inscribed ball shrinks at every one-voxel dent) along its first run of bone: the
//!    ring's thickness there. t = the interquartile mean of all rays; the local
//!    thickness t_k = the median of the rays of each 22.5° sector around F's centre (t where fewer than 5):
//!    pedicles are wider than laminae. The arch's height is that of the body (the `body_height_percentile`
//!    and 100 − that percentile of w over the body's voxels: pedicles and laminae sit behind the body). A
//!    voxel that is not body is arch when its distance to the canal prism F × [w_lo, w_hi] (from the cells of
//!    F) is at most t_k + s/2 for its sector k (F's wall lies half a cell s beyond its cells), else a process
//!    (spinous, transverse, articular: they extend beyond the ring).
//! 5. **Pieces attached only to the body.** A 6-connected component of the non-body voxels without an arch
//!    voxel that touches the body (a rim lip, an osteophyte: it touches nothing but the body) is body; one
//!    that touches neither (a fragment of a process cut off by noise or by a gap of the mask) stays a
//!    process.
//! 6. **Surface.** Each vertex takes the region of the nearest analysis cell centre of the label (ties:
//!    lowest linear index), as the reference regions of an expert mask are compared with a surface.
//! The result does not depend on the number of threads.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "osteomap/core/enum_names.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

//! How the canal method ended (first = success).
enum class VertebraRegionsStatus { Ok, NoAxis, NoCanal, NoRing };

template <>
struct EnumNames<VertebraRegionsStatus> {
  static constexpr const char* what = "canal-regions status";
  static constexpr std::array<EnumName<VertebraRegionsStatus>, 4> names{{
      {VertebraRegionsStatus::Ok, "ok", "regions from the canal, the body's thickness and the ring"},
      {VertebraRegionsStatus::NoAxis, "no_axis",
       "the body centroid is at the vertebra's centre of mass: no anterior-posterior axis, no regions"},
      {VertebraRegionsStatus::NoCanal, "no_canal",
       "no vertebral canal: the bony ring is open in every axial slice even with its gaps closed, or its "
       "only hole behind the body is too small to be the canal, no regions"},
      {VertebraRegionsStatus::NoRing, "no_ring",
       "no bone around the canal to measure the ring's thickness, no regions"},
  }};
};
const char* reason(VertebraRegionsStatus s);  //!< enum_reason: the one-line reason of the table
//! parse_enum. \throw InvalidOption on a name that is not in the table.
VertebraRegionsStatus parse_vertebra_regions_status(const std::string& name);

struct PreparedVertebra;  // defined in vertebra_anatomy.cpp: see prepare_vertebra
struct LabelBox;          // label_checks.h

struct VertebraRegionsOptions {
  double body_ball_fraction = 0.5;  //!< r / R_b in (0, 1): ball of the opening that keeps the body
  double rim_fraction = 0.5;        //!< in [0, 2]: the opened body is grown back by this × r
  //! Step 0: spacing of the isotropic analysis grid, mm (the mask's finest spacing when finer); 0 = the
  //! mask's own voxels, unsmoothed.
  double analysis_spacing_mm = 0.75;
  double analysis_smoothing_vox = 0.7;  //!< step 0: Gaussian σ in voxels of the mask's grid, in [0, 3]
  double frame_spacing_mm = 0.0;  //!< cell of the frame-aligned grid, mm; 0 = the analysis grid's finest
  int max_closing_voxels = 2;     //!< in [0, 5]: largest gap of the ring (cells) closed to find the canal
  //! In [0, 3], voxels of the mask's coarsest spacing (step 2): a cell of the projection is bone when its
  //! column holds a run of bone cells along e_si longer than this; where that projection has no canal, any
  //! bone cell counts. 0 = any bone cell at once (the method before).
  double projection_min_run_voxels = 1.0;
  //! In [0, 1]: the canal's equivalent radius √(area/π) must reach this × R_b (step 2), else no_canal.
  double min_canal_radius_fraction = 0.25;
  double canal_front_percentile = 5.0;  //!< in [0, 50]: percentile of v over the canal's cells = its front
  double body_height_percentile = 2.0;  //!< in [0, 50): arch height = this … 100 − this percentile of w
  bool parallel = true;                 //!< distance transforms in parallel (TBB); same result either way
  //! prepare_vertebra of this mask and label, or empty: runs on one vertebra (region_stability's eight, the
  //! trabecular ROI) share its crop and distance maps instead of recomputing them; same result either way.
  std::shared_ptr<const PreparedVertebra> prepared;
};

//! The landmarks and thresholds the canal method used (world mm; frame coordinates relative to the centroid).
struct VertebraLandmarks {
  Vec3 centroid_mm = Vec3::Zero();      //!< body centroid c (origin of the frame)
  Vec3 mass_centre_mm = Vec3::Zero();   //!< centre of mass of the label's voxels (cavities filled)
  Mat3 axes = Mat3::Identity();         //!< rows e_lr, e_ap (toward posterior), e_si (e_si·z ≥ 0)
  double body_radius_mm = 0.0;          //!< R_b, largest distance of a voxel centre to the background
  double ball_radius_mm = 0.0;          //!< r = body_ball_fraction × R_b
  Vec3 canal_centre_mm = Vec3::Zero();  //!< centre of F at mid-height of the arch, world
  double canal_front_mm = 0.0;          //!< v of the canal's front (the body's posterior wall)
  double canal_area_mm2 = 0.0;          //!< area of the footprint F
  double canal_volume_mm3 = 0.0;        //!< area of F × the arch height (w_hi − w_lo)
  double ring_thickness_mm = 0.0;       //!< t, over all rays
  //! The ring's local thickness t_k in 16 sectors of 22.5° around the canal's centre in the (u, v) plane,
  //! sector k covering atan2(v − v_c, u − u_c) in [−π + kπ/8, −π + (k+1)π/8); t where too few rays measured
  //! it.
  std::vector<double> ring_sector_thickness_mm;
  std::int64_t ring_rays = 0;  //!< rays that measured t
  double arch_w_lo_mm = 0.0;   //!< w range of the arch (the body's height)
  double arch_w_hi_mm = 0.0;
  int closing_voxels = 0;  //!< gap closing that was needed to find the canal (0 = none)
  //! Cells of the shortest run of bone along e_si that made a cell of the canal's projection bone (step 2):
  //! more than one voxel of the mask, or 1 where that projection had no canal.
  int projection_run_cells = 1;
  double frame_spacing_mm = 0.0;  //!< cell of the frame grid used
};

//! The voxel classification: one region per voxel of a crop of the label's bounding box.
struct VertebraRegionVoxels {
  VertebraRegionsStatus status = VertebraRegionsStatus::Ok;
  VertebraLandmarks landmarks;
  //! The analysis grid (step 0; its affine in world mm): the label's bounding box padded by one voxel,
  //! sampled at analysis_spacing_mm (or the crop of the mask's own grid when that is 0).
  Grid grid;
  //! The crop of the mask the analysis grid covers: its voxels offset … offset + native_dims − 1 of the
  //! label volume (offset may be −1 at a border).
  Index3 offset{};
  Index3 native_dims{};
  //! Search reach of regions_at_vertices, cells of `grid`: 3 voxels of the mask's coarsest spacing.
  int vertex_reach_cells = 3;
  //! Per crop voxel (x-fastest): −1 not in the label (nor a cavity of it), else 0 body, 1 arch, 2 processes;
  //! all −1 when status != Ok.
  std::vector<std::int8_t> region;
  //! Per crop voxel: 1 for the thick body of step 3 before the cut at the canal's front (computed whenever
  //! the frame is, i.e. also for NoCanal and NoRing), else 0. Used for a body ROI when the canal fails.
  std::vector<std::uint8_t> thick_body;
  //! Per cell: 1 when it carries the label (on the analysis grid: the smoothed indicator ≥ ½; cavities 0).
  std::vector<std::uint8_t> label_voxel;
  std::array<std::int64_t, 3> region_voxels{};  //!< label voxels (cavities excluded) per region
};

//! Steps 1–5 of the file comment on the voxels of `label`.
//! \param centroid_mm  body centroid, world mm (a VerSe centroid or estimate_body_centroid)
//! \throw InvalidInput when the label is absent ("label 22: not present in the mask"), the centroid is not
//!        finite, or an option is out of range. An anatomy the method cannot read is a status, not a throw.
VertebraRegionVoxels vertebra_region_voxels(const LabelVolume& labels, int label, const Vec3& centroid_mm,
                                            const VertebraRegionsOptions& options = {});

//! What vertebra_region_voxels computes from the label alone (the label on its analysis grid with its
//! cavities filled, the squared distance map of the label closed by one cell, R_b) and, as they are asked
//! for, the openings by each ball radius: for VertebraRegionsOptions::prepared, which must then have the same
//! analysis_spacing_mm and analysis_smoothing_vox as `options` (its `parallel` is used too). Keeps a pointer
//! to `labels`, which must outlive it; thread-safe. `box`, when given, is the label's entry of
//! label_boxes(labels) (label_checks.h): the crop is taken from it instead of a scan of the whole volume.
//! \throw InvalidInput when the label is absent or an analysis option is out of range.
std::shared_ptr<const PreparedVertebra> prepare_vertebra(const LabelVolume& labels, int label,
                                                         const VertebraRegionsOptions& options = {},
                                                         const LabelBox* box = nullptr);

//! The centroid of a vertebra's body region: the centre of the analysis cells that the canal method
//! (vertebra_region_voxels seeded at `seed_mm`) classifies as body (region 0), world mm. It refines a seed
//! from the thickest part of the label (estimate_body_centroid's core): the body's centroid is what the
//! paper's distances and the canal method's frame are measured from, and a mean over the thousands of cells
//! of the body moves by a fraction of a voxel where the core (a few voxels at the label's largest
//! thickness) moves by whole voxels under a one-voxel boundary error (bench/README.md, "The body centroid").
//! One step, not iterated to a fixed point (a second step moved it more under noise, not less).
struct BodyRegionCentroid {
  Vec3 centroid_mm = Vec3::Zero();  //!< the body region's centroid; the seed when !refined (world mm)
  bool refined = false;             //!< false: the canal method gave no body (status != ok), seed kept
  VertebraRegionsStatus status = VertebraRegionsStatus::Ok;  //!< the canal method's, at the seed
  std::int64_t body_cells = 0;                               //!< analysis cells of the body region
};
//! \throw InvalidInput as vertebra_region_voxels.
BodyRegionCentroid body_region_centroid(const LabelVolume& labels, int label, const Vec3& seed_mm,
                                        const VertebraRegionsOptions& options = {});

struct VertebraRegionsResult {
  VertebraRegionsStatus status = VertebraRegionsStatus::Ok;
  VertebraLandmarks landmarks;
  std::array<double, 3> region_area_mm2{};        //!< vertex areas per region (0 body, 1 arch, 2 processes)
  std::array<std::int64_t, 3> region_vertices{};  //!< vertices per region
  std::array<std::int64_t, 3> region_voxels{};    //!< label voxels per region
  std::int64_t unassigned_vertices =
      0;  //!< vertices with no label voxel within 3 voxels (mesh of another mask)
};

//! The canal method on a vertebra's surface: vertebra_region_voxels, then every vertex takes the region of
//! the nearest voxel centre of the label.
//! Writes on the mesh (property_names.h): `v:region` (int: 0 body, 1 arch, 2 processes; −1 on every vertex
//! when status != Ok, and on unassigned vertices). An existing map of that name is overwritten.
//! \param mesh  the label's surface in world mm (extract_surfaces of the same mask)
//! \throw InvalidInput as vertebra_region_voxels, or a mesh without vertices or with a non-finite vertex.
VertebraRegionsResult vertebra_regions(Mesh& mesh, const LabelVolume& labels, int label,
                                       const Vec3& centroid_mm, const VertebraRegionsOptions& options = {});

//! Region of each vertex (index = vertex index) from a voxel classification: the region of the nearest cell
//! centre carrying the label within vertex_reach_cells (ties: lowest linear index), −1 when none.
std::vector<int> regions_at_vertices(const Mesh& mesh, const VertebraRegionVoxels& voxels);

//! Area-weighted agreement of a surface's regions with a reference.
struct RegionAgreement {
  double agreement = 0.0;  //!< agreeing area / compared area (NaN when nothing is compared)
  double compared_area_mm2 = 0.0;
  double unmatched_area_mm2 = 0.0;  //!< vertices without a reference (no reference voxel within 3 voxels)
  //! Area (mm²) by [reference region][region of the method]; a method's −1 counts in no column.
  std::array<std::array<double, 3>, 3> confusion_mm2{};
};

//! Reference class of each vertex (#V): the class k of the nearest voxel centre of `label` in `vertebrae`
//! whose value in `reference` is one of reference_values[k], within 3 voxels (−1 when none).
//! \throw InvalidInput when the grids differ or the label has no reference voxel.
std::vector<int> reference_regions_at_vertices(const Mesh& mesh, const LabelVolume& vertebrae, int label,
                                               const LabelVolume& reference,
                                               const std::array<std::vector<int>, 3>& reference_values);

//! Agreement of per-vertex regions (#V, 0 body, 1 arch, 2 processes, −1 none) with a reference subregion
//! mask: each vertex takes the class of the nearest voxel centre of `label` in `vertebrae` whose value in
//! `reference` is one of reference_values[k] (class k); agreement is weighted by the vertex areas.
//! Example, the TPTBox/SPINEPS subregions: {{49, 50}, {41}, {42, 43, 44, 45, 46, 47, 48}}.
//! \throw InvalidInput when the sizes or the grids differ, or the label has no reference voxel.
RegionAgreement region_agreement(const Mesh& mesh, const std::vector<int>& vertex_regions,
                                 const LabelVolume& vertebrae, int label, const LabelVolume& reference,
                                 const std::array<std::vector<int>, 3>& reference_values);

//! Area-weighted agreement of two per-vertex region assignments of the same mesh (#V each); a vertex with
//! −1 in either agrees only with −1.
//! \throw InvalidInput on a size mismatch.
double region_agreement(const Mesh& mesh, const std::vector<int>& a, const std::vector<int>& b);

//! The `v:region` map of a mesh as a vector indexed by vertex index. 	hrow InvalidInput when it is absent.
std::vector<int> vertex_regions_of(const Mesh& mesh);

}  // namespace osteomap

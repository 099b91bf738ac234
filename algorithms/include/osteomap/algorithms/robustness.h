#pragma once
//! \file robustness.h
//! \brief The benchmark of mapping on noisy segmentations: perturb a bone mask by seeded noise models
//! (mask_noise.h), rerun the pipeline (surfaces → texture → spine regions when the labels are vertebrae) on
//! every perturbed mask, and compare each run with the clean one, bone by bone.
//!
//! Units: world millimetres in the NIfTI RAS+ frame throughout; grey levels as in the image (HU for CT).
//!
//! Runs. The clean run is the pipeline on the mask as given. A noisy run is one (model, level, seed) of the
//! sweeps, repeated for each inside test listed. Runs are independent and computed in parallel; every
//! figure is a deterministic function of the inputs and the seeds (the same bytes for any thread count).
//!
//! Matching. Each vertex p of a noisy surface is matched to the closest point q of the clean surface of the
//! same bone (CGAL AABB tree, exact closest point); `match_dist_mm` = |p − q|. The clean grey level at q is
//! the barycentric interpolation of the clean vertex values of q's face (the nearest corner's value when a
//! corner has none), and the clean region at q is the region of the face's nearest corner. A noisy vertex
//! belongs to the *surface* when its connected component is the largest one (by |enclosed volume|) or lies
//! on the clean surface as closely as that one does (median match distance within one voxel — the cube root
//! of the voxel volume — of the largest component's); otherwise it belongs to an *island* (a component of
//! positive enclosed volume) or a *cavity* (negative: an inner shell). ΔHU = noisy − clean at the match.
//!
//! Metrics (long format: one row per run, bone, criterion and metric; criterion "" when not per criterion):
//! - mask: `dice`, `hausdorff_mm`, `mean_surface_distance_mm` (mask_agreement), `voxels`;
//! - surface: `vertices`, `components`, `genus`, `cavities` (inner shells), `island_vertices`,
//!   `cavity_vertices`, `match_dist_median_mm`, `match_dist_p95_mm` (surface vertices), `lost` (1 when the
//!   bone produced no surface from the noisy mask, 0 otherwise), `warnings` (what the pipeline flagged on
//!   the bone, e.g. spine.h's threshold and centroid warnings) and `new_warnings` (those the clean run had
//!   not): whether the engine said the input fooled it;
//! - per criterion (any but normal, e.g. the deep criteria of map_texture.h): `dhu_median`, `dhu_p95` (|ΔHU|
//! over surface vertices), `dhu_median_island`,
//!   `dhu_median_cavity` (when there are such vertices), `bias_mean` (signed: the noisy bone mean over all
//!   its vertices − the clean bone mean, the error a user of the tables sees), `missing_fraction`;
//! - spine (vertebrae under a convention): `t1_delta_mm`, `t2_delta_mm`, `t3_delta_mm` (noisy − clean T_k,
//!   NaN when either lacks it), `t<k>_drift_mm` (distance from the clean T_k to the nearest falling-flank
//!   inflection of the noisy density: how far the density's feature itself moved), `t<k>_slip` (1 when the
//!   noisy T_k is not that nearest inflection: the rule picked another inflection), `region_agreement`
//!   (area-weighted share of surface vertices whose region equals the clean region at their match),
//!   per criterion `bias_mean_body`, `bias_mean_arch`, `bias_mean_processes`, `trabecular_bias` (noisy −
//!   clean trabecular mean), `centroid_shift_mm`, `status_changed`.
//! The clean run's own figures are rows of model "clean" (metrics `mean` per criterion, `t1_mm`… ,
//! `trabecular_mean`, `vertices`, `components`, and `reference_agreement` when a reference is given).
//!
//! Reference regions. With a reference subregion mask (RobustnessOptions::reference, e.g. the expert
//! subregions of TPTBox/VerSe: body 49 ∪ 50, arch 41, processes 42–48), every run of a vertebra also gets
//! `reference_agreement`: the area-weighted agreement of its regions with the reference
//! (vertebra_regions.h region_agreement, the reference voxels of the vertebra in the *clean* mask).
//!
//! Foreign meshes. What users bring to `osteomap map --mesh` instead of osteomap's surfaces: each defect
//! (MeshDefect) turns a bone's clean surface into a triangle soup, which reaches the mapping through
//! RobustnessOptions::mesh_transport — io::map_mesh_transport() writes it as a file (PLY; binary STL for
//! `mesh_stl`) and reads and maps it exactly as `map --mesh` does (strict reading under the exact inside
//! test, soup repair under winding/auto, an inside-out mesh reoriented). A run that the reading or the
//! mapping refuses gets `refused` 1 (and its message in the run's notes) — refusing is a right answer;
//! otherwise `refused` 0 and the surface and per-criterion rows above, against the clean run of the same
//! inside test (no mask rows: the mask is the clean one). `new_warnings` says whether the engine flagged
//! what the file did to it.
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "osteomap/algorithms/map_texture.h"
#include "osteomap/algorithms/mask_noise.h"
#include "osteomap/algorithms/paper_regions.h"
#include "osteomap/algorithms/spine.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

//! One noise model at several levels.
struct NoiseSweep {
  MaskNoiseModel model = MaskNoiseModel::BoundaryFlips;
  std::vector<double> levels;
};
//! The documented default levels of a model (README "osteomap robustness").
std::vector<double> default_noise_levels(MaskNoiseModel model);
//! Every model at its default levels.
std::vector<NoiseSweep> default_noise_sweeps();
//! "surface_offset:-1,-0.5,0.5,1" or "dilate6" (default levels). \throw InvalidInput on a bad model/level.
NoiseSweep parse_noise_sweep(const std::string& spec);

//! The foreign-mesh defects (see the file comment). Levels:
enum class MeshDefect {
  RawMarchingCubes,  //!< the clean mask's unsmoothed marching-cubes surface (every vertex halfway between
                     //!< two voxel centres: the euclidean criterion decided by its tie rule); level unused
  CutOpen,           //!< faces whose centroid lies in the top `level` fraction (0, 1) of the bone's extent
                     //!< along its longest box axis removed: an open surface, as a bone cut by the field
                     //!< of view and exported as it is
  FlippedFaces,      //!< a seeded `level` fraction (0, 1] of the faces reversed (inconsistent orientation)
  Inverted,          //!< every face reversed (an inside-out mesh); level unused
  Stl                //!< the clean surface as binary STL: float32 corners without connectivity; level unused
};
template <>
struct EnumNames<MeshDefect> {
  static constexpr const char* what = "mesh defect";
  static constexpr std::array<EnumName<MeshDefect>, 5> names{
      {{MeshDefect::RawMarchingCubes, "mesh_raw_mc"},
       {MeshDefect::CutOpen, "mesh_cut_open"},
       {MeshDefect::FlippedFaces, "mesh_flipped_faces"},
       {MeshDefect::Inverted, "mesh_inverted"},
       {MeshDefect::Stl, "mesh_stl"}}};
};
//! One defect at several levels.
struct MeshDefectSweep {
  MeshDefect defect = MeshDefect::Inverted;
  std::vector<double> levels;
};
std::vector<double> default_defect_levels(MeshDefect defect);
//! Every defect at its default levels.
std::vector<MeshDefectSweep> default_defect_sweeps();
//! "mesh_flipped_faces:0.01,0.1" or "mesh_inverted" (default levels). \throw InvalidInput on a bad
//! name/level.
MeshDefectSweep parse_defect_sweep(const std::string& spec);

//! Triangles by corner indices; world mm. Orientation is per triangle (a soup need not be consistent).
struct TriangleSoup {
  std::vector<Vec3> points;
  std::vector<std::array<std::int64_t, 3>> triangles;
};
//! The soup of a surface with a defect applied (RawMarchingCubes and Stl: the surface as it is; the caller
//! passes the raw surface for the first). Deterministic in `seed`. Unreferenced points are dropped.
//! \throw InvalidInput for a level out of the defect's range or a face that is not a triangle.
TriangleSoup make_defective_soup(const Mesh& surface, MeshDefect defect, double level, std::uint64_t seed);

//! A foreign mesh as the mapping received it.
struct ForeignMapping {
  std::shared_ptr<Mesh> mesh;  //!< the mesh as read (v:hu_<c> set by the mapping)
  MapTextureResult texture;
  std::vector<std::string> warnings;  //!< what reading and mapping flagged (repairs, reorientation, …)
};
//! Brings a defective soup to the mapping (file round trip, reading, map_texture with `map`).
//! \throw osteomap::Error when the reading or the mapping refuses it (recorded as `refused`).
using MeshTransport = std::function<ForeignMapping(const TriangleSoup& soup, MeshDefect defect,
                                                   const ImageVolume& image, const MapTextureOptions& map)>;

//! Which noisy runs keep their surfaces (with `v:hu_delta_<c>`, `v:match_dist_mm`) in the result.
enum class KeepMeshes { None, Strongest, All };
template <>
struct EnumNames<KeepMeshes> {
  static constexpr const char* what = "kept meshes";
  static constexpr std::array<EnumName<KeepMeshes>, 3> names{
      {{KeepMeshes::None, "none"}, {KeepMeshes::Strongest, "strongest"}, {KeepMeshes::All, "all"}}};
};

struct RobustnessOptions {
  std::vector<NoiseSweep> sweeps = default_noise_sweeps();
  std::vector<std::uint64_t> seeds{1};
  std::vector<InsideMethod> inside_methods{InsideMethod::Exact};  //!< each noisy run once per method
  std::vector<MapCriterion> criteria{MapCriterion::Euclidean, MapCriterion::Internal, MapCriterion::External};
  //! Vertebrae under this convention → the spine analysis (T_k, regions, trabecular); else surfaces and
  //! texture only. None: never the spine analysis.
  LabelConvention convention = LabelConvention::None;
  std::vector<int> labels;  //!< bones compared (empty = every label present in the clean mask)
  SpineOptions spine;       //!< its convention, criteria, inside, labels are set from the above
  ExtractSurfacesOptions extract;
  MapTextureOptions map;   //!< its criteria and inside method are set from the above
  MaskNoiseOptions noise;  //!< blob radius, wavelength … (model, level, seed, labels set per run)
  KeepMeshes keep_meshes =
      KeepMeshes::Strongest;   //!< Strongest: the largest |level| of each model, first seed
  bool keep_densities = true;  //!< spine: keep the density curves of the runs whose meshes are kept
  //! Foreign meshes (empty: none). Each (defect, level, seed, inside) is a run of model to_string(defect).
  std::vector<MeshDefectSweep> mesh_defects;
  MeshTransport mesh_transport;  //!< required when mesh_defects is not empty (io::map_mesh_transport())
  //! Reference subregion mask on the mask's grid (spine only), and its values per class (body, arch,
  //! processes): `reference_agreement` rows. Null: none.
  std::shared_ptr<const LabelVolume> reference;
  std::array<std::vector<int>, 3> reference_values{{{49, 50}, {41}, {42, 43, 44, 45, 46, 47, 48}}};
  bool parallel = true;
  //! Called with one line as each noisy run ends ("run 3/12 done: dilate6 1 seed 2 exact"); may be empty.
  //! Called from worker threads, in no fixed order: must be thread-safe.
  std::function<void(const std::string&)> progress;
};

//! One value of the long-format table.
struct RobustnessRow {
  std::string model;  //!< to_string(MaskNoiseModel) or "clean"
  double level = 0.0;
  double strength_vox = 0.0, strength_mm = 0.0;
  std::uint64_t seed = 0;
  std::string inside;  //!< inside test of the run
  int label = 0;
  std::string bone;       //!< label_stem under the convention
  std::string criterion;  //!< "" when the metric is not per criterion
  std::string metric;
  double value = 0.0;
};

//! A bone of one run: its surface (kept runs only) and its density (spine, kept runs only).
struct RobustnessBone {
  int label = 0;
  std::shared_ptr<Mesh> mesh;  //!< noisy surface with v:hu_delta_<c>, v:match_dist_mm, v:hu_<c>
  bool has_density = false;
  PaperThresholds density;
};

struct RobustnessRun {
  std::string model;  //!< "clean" for the clean run
  double level = 0.0;
  std::uint64_t seed = 0;
  InsideMethod inside = InsideMethod::Exact;
  double strength_vox = 0.0, strength_mm = 0.0;
  std::int64_t voxels_changed = 0;
  std::vector<std::string> notes;     //!< the noise model's notes, lost labels, status changes
  std::vector<RobustnessBone> bones;  //!< kept surfaces/densities (empty unless kept)
};

struct RobustnessResult {
  bool spine = false;                 //!< the spine analysis ran (vertebrae under the convention)
  std::vector<RobustnessRow> rows;    //!< clean rows first, then the runs in sweep/level/seed/inside order
  RobustnessRun clean;                //!< the clean run (its bones kept)
  std::vector<RobustnessRun> runs;    //!< the noisy runs, in the same order as their rows
  std::vector<std::string> warnings;  //!< e.g. a bone whose clean surface has several components
};

//! Checks the options alone (sweeps, levels against mask_noise.h's ranges, seeds, criteria): what
//! run_robustness checks before any work. \throw InvalidOption (an InvalidInput) naming the option.
void validate_robustness_options(const RobustnessOptions& options);

//! Runs the benchmark (see the file comment).
//! \param image   CT (HU) or MRI on the mask's grid
//! \param labels  the clean bone mask
//! \throw InvalidInput when the grids differ, a listed label is absent, no sweep/seed/inside/criterion is
//!        given, or a level is out of its model's range (before any work).
RobustnessResult run_robustness(const ImageVolume& image, const LabelVolume& labels,
                                const RobustnessOptions& options = {});

}  // namespace osteomap

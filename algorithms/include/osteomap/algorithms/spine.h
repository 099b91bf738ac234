#pragma once
//! \file spine.h
//! \brief Single-exam characterisation of a vertebral spine: for every vertebra of a CT and its label mask,
//! the surface, the body centroid, the grey levels mapped onto the surface, the functional regions (body,
//! arch, processes) from the inflection points of the density of distances to the body centroid, and the
//! grey-level statistics of every region under every mapping criterion.
//!
//! All positions and distances are world millimetres (NIfTI scanner frame, through the grids' full affines).
//! Per vertebra (label L kept when the convention calls it a vertebra, `is_vertebra`; ribs, organs and every
//! other label are ignored and listed in SpineAnalysis::ignored_labels):
//! 1. surface: extract_surfaces (closed, manifold, outward; world mm);
//! 2. body centroid: the centroid given for L (a VerSe centroid file), else estimate_body_centroid (the
//!    thickest part of the vertebra, refined to the centroid of the canal method's body region, with this
//!    analysis's canal options); `centroid_source` says which ("file" or "estimated");
//! 3. texture: map_texture with the requested criteria (default euclidean, internal, external);
//! 4. density thresholds: the paper's rule (paper_regions.h) on v:dist_centroid_mm — T1–T3, the first
//!    falling-flank inflections of the area-weighted density of distances to the centroid — always computed
//!    and reported, whatever the region method;
//! 5. regions (v:region: 0 body, 1 arch, 2 processes) by `region_method`: Canal (default; the canal, the
//!    body's thickness and the ring, vertebra_regions.h: 86.7 % area agreement on the real C6 with expert
//!    subregions against 62.9 % for the paper's rule, bench/README.md) or Paper (radial shells d < T1,
//!    T1 ≤ d < T2, d ≥ T2);
//! 6. statistics: region_statistics — per region area (mm², one third of the adjacent faces' area per
//!    vertex), vertices, and per criterion the mean, median and standard deviation of the grey level;
//! 7. trabecular density (trabecular.h): grey levels of the cancellous core of the body (≥ 3 mm from its
//!    walls, ≥ 5 mm from its endplates), the figure CT osteoporosis screening reads;
//! 8. stability (region_stability.h, when `stability`): the method rerun with the centroid moved by ±1 mm and
//!    its scale by ±10 %; an unstable vertebra is reported as such (its thresholds are not used to score
//!    outliers).
//! A vertebra whose label touches the border of the volume is cut by the field of view: status Truncated,
//! its figures are computed and written, and it is left out of the outlier statistics. A vertebra whose
//! method finds no regions gets NoRegions (surface, texture, density and trabecular figures kept); one whose
//! analysis fails (no surface, no mapped vertex, …) gets Failed with the reason, and the others go on.
//! The result does not depend on the number of threads.
#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "osteomap/algorithms/body_centroid.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/algorithms/paper_regions.h"
#include "osteomap/algorithms/region_stability.h"
#include "osteomap/algorithms/trabecular.h"
#include "osteomap/algorithms/vertebra_regions.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

//! Grey levels of one region under one criterion.
struct RegionCriterionStats {
  MapCriterion criterion = MapCriterion::Euclidean;
  std::int64_t valid = 0;                //!< vertices of the region with a value
  double mean = 0, median = 0, std = 0;  //!< grey level (HU for CT); NaN when valid == 0
};

//! One functional region of one vertebra.
struct RegionStats {
  double area_mm2 = 0.0;                       //!< Σ vertex areas (one third of the adjacent faces)
  std::int64_t vertices = 0;                   //!< vertices with v:region == this region
  std::vector<RegionCriterionStats> criteria;  //!< in the order requested
};

//! Per-region statistics from `v:region` and `v:hu_<criterion>` on a mesh.
//! \throw InvalidInput when the mesh lacks v:region or a requested v:hu_<criterion> map.
std::array<RegionStats, 3> region_statistics(const Mesh& mesh, const std::vector<MapCriterion>& criteria);

struct SpineOptions {
  LabelConvention convention = LabelConvention::Verse;  //!< which labels are vertebrae, and their names
  std::vector<int> only;                                //!< vertebra labels to analyse; empty = all present
  //! Body centroids given (world mm) per label, e.g. from a VerSe centroid file; other labels are estimated.
  std::map<int, Vec3> centroids_mm;
  ExtractSurfacesOptions extract;  //!< surfaces (its `labels` is set from the vertebrae found)
  MapTextureOptions map;           //!< texture mapping (criteria, inside test, search radius)
  RegionMethod region_method = RegionMethod::Canal;  //!< how v:region is made (see the file comment)
  PaperRuleOptions paper;        //!< density thresholds T1–T3 (and the regions of RegionMethod::Paper)
  VertebraRegionsOptions canal;  //!< the canal method (regions and the trabecular ROI's body)
  TrabecularOptions trabecular;  //!< trabecular ROI margins (its `regions` is replaced by `canal`)
  bool stability = true;         //!< rerun the region method under small perturbations (8 runs)
  RegionStabilityOptions stability_options;  //!< its limits (its paper/canal options are replaced by ours)
  BodyCentroidOptions centroid;              //!< centroid estimate
  //! T_k is flagged when the paper rule with the bandwidth × (1 ± this) takes T_k from another falling-flank
  //! inflection (the one nearest to T_k is not its k-th); 0 = no check. Two more density evaluations.
  double bandwidth_check = 0.1;
  //! A reference subregion mask on the mask's grid (e.g. TPTBox / SPINEPS `seg-subreg`), or null: each
  //! vertebra with regions then gets VertebraAnalysis::reference, the area-weighted agreement of its regions
  //! with it (region_agreement, vertebra_regions.h: every vertex takes the class of the nearest voxel of its
  //! own label whose reference value is one of reference_values[k]).
  std::shared_ptr<const LabelVolume> reference;
  //! The reference values of body, arch and processes; the default is TPTBox's subregions (49 corpus
  //! border, 50 corpus; 41 arcus; 42–48 spinous, transverse and articular processes).
  std::array<std::vector<int>, 3> reference_values{{{49, 50}, {41}, {42, 43, 44, 45, 46, 47, 48}}};
  //! Vertebrae analysed in parallel (TBB; the result is the same for any thread count).
  bool parallel = true;
  //! Called with one line before each vertebra is analysed, once every surface is extracted
  //! ("L3 (2/5, 12034 vertices)"); may be empty. Called from the threads that analyse the vertebrae, so it
  //! must be thread-safe, and the lines may come in any order.
  std::function<void(const std::string&)> progress;
};

//! How a vertebra's analysis ended.
enum class VertebraStatus {
  Ok,         //!< regions and their statistics
  NoRegions,  //!< surface, texture, density and trabecular figures; the method found no regions (`reason`)
  Truncated,  //!< the label touches the volume's border (cut by the field of view): figures computed, not
              //!< compared with the other vertebrae
  Failed      //!< `reason` says why (no surface, no mapped vertex, …)
};
template <>
struct EnumNames<VertebraStatus> {
  static constexpr const char* what = "vertebra status";
  static constexpr std::array<EnumName<VertebraStatus>, 4> names{{{VertebraStatus::Ok, "ok"},
                                                                  {VertebraStatus::NoRegions, "no_regions"},
                                                                  {VertebraStatus::Truncated, "truncated"},
                                                                  {VertebraStatus::Failed, "failed"}}};
};

//! Where a body centroid comes from.
enum class CentroidSource { File, Estimated };
template <>
struct EnumNames<CentroidSource> {
  static constexpr const char* what = "centroid source";
  static constexpr std::array<EnumName<CentroidSource>, 2> names{
      {{CentroidSource::File, "file"}, {CentroidSource::Estimated, "estimated"}}};
};

//! One vertebra's analysis.
struct VertebraAnalysis {
  int label = 0;
  std::string name;  //!< "L3" (label_stem: "label_<N>" when the convention does not name it)
  VertebraStatus status = VertebraStatus::Failed;
  std::string reason;  //!< why, when not Ok (describe_outcome(status, reason) is the text reports print)
  Vec3 centroid_mm = Vec3::Constant(0.0);  //!< body centroid used, world mm
  CentroidSource centroid_source = CentroidSource::Estimated;
  bool centroid_in_label = false;  //!< the centroid's nearest voxel carries this label
  std::shared_ptr<Mesh> mesh;      //!< with v:hu_*, v:dist_centroid_mm, v:region (null when failed)
  SurfaceStats surface;
  MapTextureResult texture;
  bool has_regions = false;     //!< v:region holds regions (Ok, or Truncated with regions)
  PaperRegionsResult density;   //!< the paper's T1–T3 (and its regions under RegionMethod::Paper)
  VertebraRegionsResult canal;  //!< landmarks and status of the canal method (when it ran)
  std::array<RegionStats, 3> region_stats;  //!< 0 body, 1 arch, 2 processes (zeros without regions)
  TrabecularResult trabecular;              //!< cancellous core of the body (grey levels as in the image)
  bool stability_checked = false;           //!< `stability` holds a result
  RegionStabilityResult stability;
  std::vector<std::string> border_axes;  //!< "i=0", "k=max", … where the label touches the border
  //! SpineOptions::reference given, the vertebra has regions and the reference has voxels of its label:
  //! `reference` holds the agreement of its regions with the reference (else a warning says why not).
  bool reference_checked = false;
  RegionAgreement reference;
  //! What makes this vertebra's figures doubtful, one line each (stderr, vertebrae.csv `warnings`,
  //! summary.json): the surface's (islands, closed cavities: LabelSurface::warnings) and the mapping's
  //! (MapTextureResult::warnings); a given centroid outside the vertebra's voxels or farther from the
  //! thickest part of the vertebra than that part's radius (a centroid of another vertebra or convention); a
  //! threshold T_k that the paper's rule takes from another inflection when the bandwidth changes by
  //! ±bandwidth_check (the density's features are fine, the rule's choice is not: T_k unreliable).
  std::vector<std::string> warnings;
};

struct SpineAnalysis {
  std::vector<VertebraAnalysis> vertebrae;  //!< in increasing label order
  std::vector<int> ignored_labels;          //!< labels present that are not vertebrae under the convention
  std::vector<MapCriterion> criteria;       //!< as mapped
  RegionMethod region_method = RegionMethod::Canal;
};

//! Analyses every vertebra of a case (see the file comment).
//! \param image   CT (HU) or MRI on the mask's grid
//! \param labels  vertebra mask (VerSe or TotalSegmentator ids per options.convention)
//! \throw InvalidInput when the grids differ (image, mask and options.reference), the mask holds no vertebra
//! (under the convention), a label of
//!        `only` is absent, or an option is bad. A failure of one vertebra does not throw (its status).
SpineAnalysis analyse_spine(const ImageVolume& image, const LabelVolume& labels,
                            const SpineOptions& options = {});

}  // namespace osteomap

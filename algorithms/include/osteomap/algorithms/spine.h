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
//!    thickest part of the vertebra); `centroid_source` says which ("file" or "estimated");
//! 3. texture: map_texture with the requested criteria (default euclidean, internal, external);
//! 4. regions: functional_regions (v:dist_centroid_mm, v:region, T1–T3; see functional_regions.h);
//! 5. statistics: region_statistics — per region (0 body d < T1, 1 arch T1 ≤ d < T2, 2 processes d ≥ T2)
//!    area (mm², one third of the adjacent faces' area per vertex), vertices, and per criterion the mean,
//!    median and standard deviation of the grey level over the region's vertices with a value.
//! A vertebra whose analysis fails (no surface, no mapped vertex, …) gets status Failed with the reason and
//! the others go on; FewerThan3Inflections keeps the surface and texture but has no regions.
//! The result does not depend on the number of threads.
#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "osteomap/algorithms/body_centroid.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/functional_regions.h"
#include "osteomap/algorithms/map_texture.h"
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
  ExtractSurfacesOptions extract;      //!< surfaces (its `labels` is set from the vertebrae found)
  MapTextureOptions map;               //!< texture mapping (criteria, inside test, search radius)
  FunctionalRegionsOptions regions;    //!< density weights, bandwidth, T rule
  BodyCentroidOptions centroid;        //!< centroid estimate
};

//! How a vertebra's analysis ended.
enum class VertebraStatus {
  Ok,                     //!< regions and their statistics
  FewerThan3Inflections,  //!< surface and texture, no T1–T3, no regions
  Failed                  //!< `reason` says why (no surface, no mapped vertex, …)
};
template <>
struct EnumNames<VertebraStatus> {
  static constexpr const char* what = "vertebra status";
  static constexpr std::array<EnumName<VertebraStatus>, 3> names{
      {{VertebraStatus::Ok, "ok"},
       {VertebraStatus::FewerThan3Inflections, "fewer_than_3_inflections"},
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
  bool centroid_in_label = false;          //!< the centroid's nearest voxel carries this label
  std::shared_ptr<Mesh> mesh;              //!< with v:hu_*, v:dist_centroid_mm, v:region (null when failed)
  SurfaceStats surface;
  MapTextureResult texture;
  FunctionalRegionsResult regions;
  std::array<RegionStats, 3> region_stats;  //!< 0 body, 1 arch, 2 processes (zeros without regions)
};

struct SpineAnalysis {
  std::vector<VertebraAnalysis> vertebrae;  //!< in increasing label order
  std::vector<int> ignored_labels;          //!< labels present that are not vertebrae under the convention
  std::vector<MapCriterion> criteria;       //!< as mapped
};

//! Analyses every vertebra of a case (see the file comment).
//! \param image   CT (HU) or MRI on the mask's grid
//! \param labels  vertebra mask (VerSe or TotalSegmentator ids per options.convention)
//! \throw InvalidInput when the grids differ, the mask holds no vertebra (under the convention), a label of
//!        `only` is absent, or an option is bad. A failure of one vertebra does not throw (its status).
SpineAnalysis analyse_spine(const ImageVolume& image, const LabelVolume& labels, const SpineOptions& options = {});

}  // namespace osteomap

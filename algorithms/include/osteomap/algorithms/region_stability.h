#pragma once
//! \file region_stability.h
//! \brief How much a vertebra's regions and thresholds move under small changes of what they depend on: a
//! per-vertebra stability measure for reports.
//!
//! The method is rerun on the same surface and mask with (world millimetres throughout):
//! - the body centroid moved by ±centroid_shift_mm along each world axis (6 runs: a VerSe centroid and the
//!   estimate from the mask differ by 1–2 mm on real data);
//! - its one continuous scale changed by ±scale_change: the bandwidth h for the paper rule, the opening's
//!   ball r for the canal method (2 runs).
//! Each run is compared with the unperturbed one: the area-weighted share of the surface whose region is
//! unchanged (agreement), and the change of every threshold that both runs have (paper: T1, T2, T3; canal:
//! canal front, ring thickness, arch height limits w_lo and w_hi, as positions in the unperturbed frame).
//! The vertebra is **unstable** when some run agrees on less than min_agreement of the area, moves a
//! threshold by more than max(max_threshold_change_mm, threshold_change_voxels × the mask's largest voxel
//! spacing), or ends with another status (regions gained or lost). Defaults: the worst of the 8 runs must
//! keep 90 % of the area and move no threshold by more than 1.5 mm or one voxel (a threshold read from a mask
//! cannot be finer than its voxels). The project's stability study (bench/README.md) asks a median agreement
//! of 95 % over many perturbations; on the real vertebrae in ../shared/data the worst of these 8 runs is then
//! 3–5 points lower for the canal method, while an unstable rule loses 15–50 points or moves T by 9–19 mm.
#include <array>
#include <string>
#include <vector>

#include "osteomap/algorithms/paper_regions.h"
#include "osteomap/algorithms/vertebra_regions.h"
#include "osteomap/core/enum_names.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

//! The region methods.
enum class RegionMethod { Canal, Paper };
template <>
struct EnumNames<RegionMethod> {
  static constexpr const char* what = "region method";
  static constexpr std::array<EnumName<RegionMethod>, 2> names{
      {{RegionMethod::Canal, "canal"}, {RegionMethod::Paper, "paper"}}};
};
//! parse_enum. \throw InvalidOption on another name.
RegionMethod parse_region_method(const std::string& name);

struct RegionStabilityOptions {
  double centroid_shift_mm = 1.0;        //!< > 0: centroid moves along ±x, ±y, ±z
  double scale_change = 0.1;             //!< in (0, 0.5): h or r × (1 ± this)
  double min_agreement = 0.90;           //!< unstable below this agreement in some run
  double max_threshold_change_mm = 1.5;  //!< unstable above max(this, …) |ΔT| in some run
  double threshold_change_voxels = 1.0;  //!< … and this × the largest voxel spacing of the mask
  PaperRuleOptions paper;                //!< the unperturbed options of the paper rule
  VertebraRegionsOptions canal;          //!< the unperturbed options of the canal method
};

//! One perturbed run.
struct StabilityRun {
  std::string perturbation;              //!< "centroid +x 1 mm", "bandwidth x1.1", "ball x0.9", …
  std::string status;                    //!< the run's status name
  double agreement = 0.0;                //!< with the unperturbed regions
  double max_threshold_change_mm = 0.0;  //!< over the thresholds both runs have (0 when none)
};

struct RegionStabilityResult {
  bool stable = true;
  std::string status;          //!< the unperturbed status name
  double min_agreement = 1.0;  //!< over the runs
  double max_threshold_change_mm = 0.0;
  double threshold_limit_mm =
      0.0;                 //!< the |ΔT| limit applied: max(max_threshold_change_mm, voxels × spacing)
  int status_changes = 0;  //!< runs that ended with another status
  std::string worst;       //!< the perturbation of the lowest agreement ("" when stable)
  std::vector<StabilityRun> runs;     //!< 8 runs, in the order of the file comment
  std::vector<double> thresholds_mm;  //!< the unperturbed thresholds (NaN where absent)
};

//! The canal method's thresholds {canal front, ring thickness, arch w_lo, arch w_hi} (mm) of `run`, its
//! positions expressed in the frame of `frame` (origin and axes), so that runs with different centroids
//! compare as positions in one frame: front = e_ap·(c_run + front_run e_ap,run − c), and so on.
std::vector<double> canal_thresholds(const VertebraLandmarks& run, const VertebraLandmarks& frame);

//! Reruns `method` under the perturbations of the file comment. The mesh's `v:region` (and, for the paper
//! rule, `v:dist_centroid_mm`) is left as the unperturbed run writes it.
//! \param mesh    the label's surface (world mm)
//! \param labels  the mask (used by the canal method)
//! \throw InvalidInput as the method, or on options out of range.
RegionStabilityResult region_stability(Mesh& mesh, const LabelVolume& labels, int label,
                                       const Vec3& centroid_mm, RegionMethod method,
                                       const RegionStabilityOptions& options = {});

}  // namespace osteomap

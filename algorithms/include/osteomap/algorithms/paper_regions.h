#pragma once
//! \file paper_regions.h
//! \brief The paper's rule for the functional regions of a vertebra, as written: thresholds T1 < T2 < T3 at
//! the first inflection points on the falling flanks of the density of vertex distances to the body centroid.
//!
//! All distances are world millimetres. For every vertex v, d(v) = |p(v) − c|, c the body centroid. The
//! density is the weighted Gaussian kernel density estimate of functional_regions.h (KernelDensity: weights
//! one third of the area of the faces around each vertex, or 1; Silverman's bandwidth by default; f, f', f''
//! analytic). The rule:
//! 1. the *body's mode* M is the first local maximum of f (the body is the part of the surface nearest to
//!    its own centroid), located on the sampling grid of the curve and refined to the zero of f';
//! 2. the *falling-flank inflections* are the zeros of f'' beyond M where f'' changes sign from − to + and
//!    f' < 0 (the steepest points of the falling flanks, where a part of the surface ends);
//! 3. T1, T2 are the first two, T3 the third when there is one.
//! Regions whenever T1 and T2 exist: 0 body (d < T1), 1 arch (T1 ≤ d < T2), 2 processes (d ≥ T2). No
//! significance test, no prominence threshold: every falling-flank inflection counts. The curve is sampled on
//! a regular grid over [min d − 3h, max d + 3h] (step grid_step_mm, 2049 to 262145 samples) and every sign
//! change of f'' between samples is refined by bisection on the analytic f'' to 1e-9 mm.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "osteomap/algorithms/functional_regions.h"
#include "osteomap/core/enum_names.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

//! How the paper's rule ended (first = success).
//! (At least one falling-flank inflection always exists: the density's last tail, beyond the largest value.)
enum class PaperRuleStatus { Ok, NoT3, OnlyT1 };

template <>
struct EnumNames<PaperRuleStatus> {
  static constexpr const char* what = "paper-rule status";
  static constexpr std::array<EnumName<PaperRuleStatus>, 3> names{{
      {PaperRuleStatus::Ok, "ok", "T1, T2 and T3 found"},
      {PaperRuleStatus::NoT3, "no_t3",
       "two falling-flank inflections beyond the body's mode: regions from T1 and T2, no T3"},
      {PaperRuleStatus::OnlyT1, "only_t1",
       "one falling-flank inflection beyond the body's mode: T1 only, no regions"},
  }};
};
const char* reason(PaperRuleStatus s);  //!< enum_reason: the one-line reason of the table
//! parse_enum. \throw InvalidOption on a name that is not in the table.
PaperRuleStatus parse_paper_rule_status(const std::string& name);
//! True when the status carries regions (Ok, NoT3).
inline bool has_regions(PaperRuleStatus s) {
  return s == PaperRuleStatus::Ok || s == PaperRuleStatus::NoT3;
}

struct PaperRuleOptions {
  DensityWeights weights = DensityWeights::Area;  //!< per-vertex weights of the density
  KernelDensityOptions kde;                       //!< bandwidth rule (Silverman) or a fixed h
  double bandwidth_scale = 1.0;                   //!< h × this (> 0; for stability checks: 0.9, 1.1)
  double grid_step_mm = 0.05;  //!< sampling step of the curve (≥ 2049 samples regardless)
};

struct PaperThresholds {
  PaperRuleStatus status = PaperRuleStatus::OnlyT1;
  std::array<double, 3> t_mm{};  //!< T1 < T2 < T3; NaN where not found
  double body_mode_mm = 0.0;     //!< M
  double bandwidth_mm = 0.0;     //!< h used (after bandwidth_scale)
  double effective_sample_size = 0.0;
  std::vector<double> inflections_mm;          //!< every zero of f'', increasing
  std::vector<double> falling_inflections_mm;  //!< those of step 2, increasing (T1, T2, T3 the first three)
  DensityCurve curve;                          //!< the grid samples (d, f, f', f'')
};

//! The rule without a mesh: the density of `values` with `weights` (empty = all 1), its inflections, T1–T3.
//! \throw InvalidInput as KernelDensity, a grid_step_mm or bandwidth_scale that is not finite and > 0.
PaperThresholds paper_thresholds(const std::vector<double>& values, const std::vector<double>& weights,
                                 const PaperRuleOptions& options = {});

struct PaperRegionsResult {
  PaperThresholds density;
  std::array<double, 3> region_area_mm2{};        //!< per region (vertex areas); zeros without regions
  std::array<std::int64_t, 3> region_vertices{};  //!< per region
};

//! The paper's rule on a vertebra's surface. Writes on the mesh (property_names.h) `v:dist_centroid_mm`
//! (float, |p − c| mm) and `v:region` (int: 0 body, 1 arch, 2 processes; −1 on every vertex without
//! regions). Existing maps of these names are overwritten.
//! \param mesh         triangle mesh in world mm
//! \param centroid_mm  body centroid, world mm
//! \throw InvalidInput on a mesh without vertices, a non-triangle face, a non-finite centroid, zero total
//! area
//!        with area weights, or bad options.
PaperRegionsResult paper_regions(Mesh& mesh, const Vec3& centroid_mm, const PaperRuleOptions& options = {});

}  // namespace osteomap

#pragma once
//! \file functional_regions.h
//! \brief Functional regions of a vertebra (body, arch, processes) from the inflection points of the
//! density of its vertices' distances to the body centroid.
//!
//! For every vertex v, d(v) = |p(v) − c| (world mm). The distances are summarised by a weighted Gaussian
//! kernel density estimate
//!     f(x) = Σ_i w_i φ_h(x − d_i) / Σ_i w_i,    φ_h(u) = exp(−u²/(2h²)) / (h √(2π)),
//! with weights w_i = one third of the area of the faces around vertex i (default, so that f does not depend
//! on the tessellation) or 1 (per vertex, as in the paper). f, f' and f'' are evaluated analytically from
//! the kernel (φ_h' (u) = −u/h² φ_h, φ_h'' = (u²/h⁴ − 1/h²) φ_h), never by differences of a histogram.
//! Terms with |u| > 9h (φ below 2.6e-18 of its peak) are skipped, after sorting the distances.
//!
//! Bandwidth (as scipy.stats.gaussian_kde with weights): σ = weighted standard deviation with the
//! unbiased-weights correction σ² = Σ w̃_i (d_i − μ)² / (1 − Σ w̃_i²), w̃ = w / Σw; effective sample size
//! n_eff = (Σ w)² / Σ w²; Silverman h = σ (3 n_eff / 4)^(−1/5), Scott h = σ n_eff^(−1/5); or a fixed h.
//!
//! Inflection points: f'' is sampled on a regular grid over [min d − 3h, max d + 3h] (step grid_step_mm,
//! 2049 to 262145 samples); every sign change of f'' between neighbouring samples is located by bisection
//! on the analytic f'' to 1e-9 mm. All of them are reported.
//!
//! Rule for T1 < T2 < T3 (robust to small wiggles of the curve):
//! 1. the *first mode* M is the smallest local maximum of f whose topographic prominence is at least
//!    mode_prominence × max f (prominence of a maximum: its height minus the higher of the two lowest
//!    points of f between it and the nearest higher sample on either side, or the end of the grid);
//! 2. candidates are the inflection points x > M where f'' changes sign from − to + with f'(x) < 0: the
//!    steepest points of the falling flanks (local minima of f'), where a region of the surface ends;
//! 3. each candidate's *flank prominence* is its topographic prominence in the steepness g = −f' on
//!    [M, end] (g(M) = 0): a wiggle on a flank makes a second, shallow local extremum of g whose prominence
//!    is the small dip between them, while a true step of the curve (a plateau or a valley between two
//!    flanks) makes g fall back near zero; a candidate is significant when its flank prominence is at
//!    least flank_prominence × max g over [M, end];
//! 4. T1, T2, T3 are the first three significant candidates in increasing distance. Fewer than three →
//!    status "fewer_than_3_inflections", T1–T3 NaN (never an exception).
//!
//! Regions: 0 body (d < T1), 1 arch (T1 ≤ d < T2), 2 processes (d ≥ T2).
#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "osteomap/core/enum_names.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

enum class BandwidthRule { Silverman, Scott, Fixed };
template <>
struct EnumNames<BandwidthRule> {
  static constexpr const char* what = "bandwidth rule";
  static constexpr std::array<EnumName<BandwidthRule>, 3> names{{{BandwidthRule::Silverman, "silverman"},
                                                                 {BandwidthRule::Scott, "scott"},
                                                                 {BandwidthRule::Fixed, "fixed"}}};
};
//! "silverman" | "scott" | a positive number of mm ("2.5": Fixed). \throw InvalidInput otherwise.
BandwidthRule parse_bandwidth(const std::string& s, double* fixed_mm);

enum class DensityWeights { Area, Vertex };
template <>
struct EnumNames<DensityWeights> {
  static constexpr const char* what = "density weights";
  static constexpr std::array<EnumName<DensityWeights>, 2> names{
      {{DensityWeights::Area, "area"}, {DensityWeights::Vertex, "vertex"}}};
};
DensityWeights parse_density_weights(const std::string& s);  //!< parse_enum. \throw InvalidOption

struct KernelDensityOptions {
  BandwidthRule bandwidth = BandwidthRule::Silverman;  //!< rule for h
  double fixed_bandwidth_mm = 1.0;                     //!< h (mm) when bandwidth == Fixed, > 0
};

//! Density samples for plots: d (mm), f, f', f''.
struct DensityCurve {
  std::vector<double> d_mm, f, df, d2f;
};

//! Weighted 1-D Gaussian kernel density estimate with analytic derivatives (see the file comment).
class KernelDensity {
 public:
  //! \param values   #n samples (mm), finite
  //! \param weights  #n non-negative finite weights with a positive sum, or empty (all 1)
  //! \throw InvalidInput on no values, a size mismatch, a non-finite value or weight, a negative weight, a
  //! zero
  //!        total weight, a non-positive fixed bandwidth, or a zero spread under Silverman/Scott.
  KernelDensity(std::vector<double> values, std::vector<double> weights,
                const KernelDensityOptions& options = {});

  double bandwidth() const { return h_; }                  //!< h, mm
  double effective_sample_size() const { return n_eff_; }  //!< (Σw)² / Σw²
  double weighted_mean() const { return mean_; }
  double weighted_std() const { return std_; }  //!< σ as in the file comment
  double min_value() const { return values_.front(); }
  double max_value() const { return values_.back(); }

  double f(double x) const;    //!< density (1/mm)
  double df(double x) const;   //!< f' (1/mm²)
  double d2f(double x) const;  //!< f'' (1/mm³)
  //! f, f', f'' at once.
  std::array<double, 3> eval(double x) const;
  //! f, f', f'' at x_i = lo + step·i, i < n (n ≥ 1, step > 0): eval(x_i) within a relative 1e-12 of the
  //! largest |value| (tested), with the same kernel window, about ten times faster on fine grids: the
  //! Gaussian is stepped along blocks of 64 samples by two multiplications (exp(−(u+δ)²/2) =
  //! exp(−u²/2)·exp(−uδ − δ²/2), δ = step/h) instead of one exp per sample and value; direct eval where
  //! δ > 0.25. Deterministic for any thread count (blocks are independent).
  DensityCurve sample(double lo, double step, std::int64_t n, bool parallel = true) const;

  //! Every zero crossing of f'' on a grid of step ≤ step_mm (2049 to 262145 samples) over
  //! [min − 3h, max + 3h], refined by bisection; increasing.
  std::vector<double> inflection_points(double step_mm = 0.05) const;

 private:
  std::vector<double> values_;   // sorted
  std::vector<double> weights_;  // normalised to sum 1, in the order of values_
  double h_ = 0.0, n_eff_ = 0.0, mean_ = 0.0, std_ = 0.0;
};

struct InflectionPoint {
  double d_mm = 0.0;
  double f = 0.0;
  double df = 0.0;
  bool falling_steepest = false;  //!< f'' − → + with f' < 0 and beyond the first mode (a candidate)
  double prominence = 0.0;        //!< flank prominence / max steepness (candidates only, else 0)
  bool significant = false;       //!< candidate passing the flank-prominence test
};

struct DensityThresholdOptions {
  KernelDensityOptions kde;       //!< bandwidth
  double grid_step_mm = 0.05;     //!< sampling step of the curve (≥ 2049 samples regardless)
  double mode_prominence = 0.05;  //!< first mode: prominence ≥ this × max f
  double flank_prominence = 0.05;  //!< candidate flank: prominence in −f' ≥ this × max(−f') beyond the mode
};

//! How the T1–T3 rule ended.
enum class ThresholdStatus {
  Ok,                    //!< T1 < T2 < T3 found
  FewerThan3Inflections  //!< fewer than three significant candidates: T1–T3 NaN, no regions
};
template <>
struct EnumNames<ThresholdStatus> {
  static constexpr const char* what = "threshold status";
  static constexpr std::array<EnumName<ThresholdStatus>, 2> names{
      {{ThresholdStatus::Ok, "ok"}, {ThresholdStatus::FewerThan3Inflections, "fewer_than_3_inflections"}}};
};

struct DensityThresholds {
  std::vector<InflectionPoint> inflections;  //!< every zero of f'', increasing
  //! T1 < T2 < T3, NaN unless status == Ok (also when the analysis never ran, e.g. a failed vertebra)
  std::array<double, 3> t_mm{std::numeric_limits<double>::quiet_NaN(),
                             std::numeric_limits<double>::quiet_NaN(),
                             std::numeric_limits<double>::quiet_NaN()};
  ThresholdStatus status = ThresholdStatus::FewerThan3Inflections;  //!< Ok: T1–T3 found
  double first_mode_mm = std::numeric_limits<double>::quiet_NaN();  //!< M (NaN: no significant maximum)
  double bandwidth_mm = std::numeric_limits<double>::quiet_NaN();   //!< h used (NaN: not computed)
  double effective_sample_size = 0.0;                               //!< n_eff
  DensityCurve curve;                                               //!< the grid samples
};

//! The density part of functional_regions, without a mesh: KDE of values with weights, inflection points
//! and the T1–T3 rule of the file comment.
//! \throw InvalidInput as KernelDensity, or a grid_step_mm that is not > 0.
DensityThresholds density_thresholds(const std::vector<double>& values, const std::vector<double>& weights,
                                     const DensityThresholdOptions& options = {});

struct FunctionalRegionsOptions {
  DensityWeights weights = DensityWeights::Area;  //!< per-vertex weights of the density
  DensityThresholdOptions density;                //!< bandwidth, grid, significance thresholds
};

struct FunctionalRegionsResult {
  DensityThresholds density;                //!< inflection points, T1–T3, status, curve, bandwidth
  std::array<double, 3> region_area_mm2{};  //!< area per region (vertex areas), 0 body, 1 arch, 2 processes
  std::array<std::int64_t, 3> region_vertices{};  //!< vertices per region
};

//! Distances to the body centroid, their density, T1–T3 and the regions.
//! Writes on the mesh (names in property_names.h): `v:dist_centroid_mm` (float, |p − c| mm) and `v:region`
//! (int: 0 body, 1 arch, 2 processes; −1 on every vertex when status != "ok"). Existing maps of these names
//! are overwritten.
//! \param mesh         triangle mesh in world mm (need not be closed)
//! \param centroid_mm  body centroid, world mm
//! \pre mesh is a triangle mesh.
//! \throw InvalidInput on a mesh without vertices, a non-triangle face, a non-finite centroid, zero total
//!        area with area weights, or bad options.
FunctionalRegionsResult functional_regions(Mesh& mesh, const Vec3& centroid_mm,
                                           const FunctionalRegionsOptions& options = {});

//! One third of the area of the faces around each vertex (mm²), indexed by vertex index.
std::vector<double> vertex_areas(const Mesh& mesh);

}  // namespace osteomap

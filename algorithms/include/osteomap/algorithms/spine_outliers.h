#pragma once
//! \file spine_outliers.h
//! \brief Outlier vertebrae from their (T_k, mean grey level_k) pairs and their trabecular density, by
//! robust statistics.
//!
//! Every vertebra has, per mapping criterion c and region k (0 body, 1 arch, 2 processes), the pair
//! (T_k mm, mean grey level of region k under c): T1 with the body, T2 with the arch, T3 with the processes;
//! T_k may be NaN (regions not made by thresholds, or thresholds found unstable), and then the pair is the
//! mean alone. It also has the trabecular mean grey level of its body (NaN when not measured).
//! Vertebrae are compared within a *group* (the vertebrae of one subject, or one vertebral level across
//! subjects). For each of the group's features x (every T_k, every mean_{k,c}, the trabecular mean):
//! 1. trend: when the group has ≥ detrend_min vertebrae, x (but not the trabecular mean, which does not grow
//!    along the spine as the vertebrae's size does) is detrended along the spine by the Theil–Sen
//!    line through (level, x) (median of the pairwise slopes, median intercept), since vertebrae grow from
//!    cranial to caudal; residual r = x − line(level). Otherwise r = x;
//! 2. robust scale: s = max(1.4826 · MAD(r), floor), the floor being t_floor_mm for T and
//!    max(hu_floor, hu_floor_relative · |median(x)|) for grey levels (trabecular_floor_relative for the
//!    trabecular mean) (so that vertebrae that are nearly
//!    identical, as in a phantom, do not make noise look significant);
//! 3. robust z-score z = (r − median(r)) / s.
//! A pair's distance is D_{k,c} = √(z_T² + z_mean²) (|z_mean| without T_k); the trabecular distance is
//! |z_trabecular|; a vertebra's score is the largest of them, and it is an outlier when score > threshold
//! (default 3.5: for Gaussian features P(D > 3.5) = e^(−3.5²/2) ≈ 0.2 % per pair). The reason names the
//! feature with the largest distance. Vertebrae marked `excluded` (cut by the field of view, the sacrum),
//! vertebrae without any feature, and groups with fewer than min_group valid vertebrae are not scored.
//! The median/MAD statistics tolerate up to half the group being abnormal; the Theil–Sen line ≈ 29 %.
#include <array>
#include <limits>
#include <string>
#include <vector>

#include "osteomap/core/enum_names.h"

namespace osteomap {

//! One vertebra's pairs.
struct VertebraPairs {
  std::string group;             //!< vertebrae are compared within the same group (e.g. the subject)
  double level = 0;              //!< position along the spine (e.g. 20 for L1 in VerSe ids), for the trend
  std::array<double, 3> t_mm{};  //!< T1, T2, T3 (NaN when not found)
  std::vector<std::array<double, 3>> mean_by_criterion;  //!< [criterion][region] mean grey level (NaN: none)
  double trabecular_mean = std::numeric_limits<double>::quiet_NaN();  //!< cancellous core (NaN: none)
  std::string excluded;  //!< non-empty: not compared with the others, and why ("truncated", "sacrum")
};

struct SpineOutlierOptions {
  double threshold = 3.5;           //!< score above this → outlier
  double t_floor_mm = 1.0;          //!< least robust scale of a threshold T_k (mm)
  double hu_floor = 1.0;            //!< least robust scale of a mean grey level (HU; use ~0.005 for [0,1])
  double hu_floor_relative = 0.01;  //!< … or this fraction of the group's median, whichever is larger
  //! Least robust scale of the trabecular mean, as a fraction of the group's median (or hu_floor): the
  //! cancellous density of healthy neighbouring vertebrae of one subject differs by a few per cent, so a
  //! smaller difference is not a finding even when the others agree to the HU (a phantom).
  double trabecular_floor_relative = 0.05;
  int min_group = 4;                         //!< fewer valid vertebrae in a group → not scored
  int detrend_min = 5;                       //!< at least this many → Theil–Sen detrending along `level`
  std::vector<std::string> criterion_names;  //!< for the reason text ("internal"); default "criterion <c>"
};

//! Whether a vertebra could be scored.
enum class OutlierStatus {
  Ok,               //!< scored
  TooFewVertebrae,  //!< its group has fewer than min_group valid vertebrae
  NoFeatures,       //!< the vertebra has no region mean and no trabecular mean
  Excluded          //!< VertebraPairs::excluded (the reason says why)
};
template <>
struct EnumNames<OutlierStatus> {
  static constexpr const char* what = "outlier status";
  static constexpr std::array<EnumName<OutlierStatus>, 4> names{
      {{OutlierStatus::Ok, "ok"},
       {OutlierStatus::TooFewVertebrae, "too_few_vertebrae"},
       {OutlierStatus::NoFeatures, "no_features"},
       {OutlierStatus::Excluded, "excluded"}}};
};

struct VertebraOutlier {
  OutlierStatus status = OutlierStatus::NoFeatures;
  double score = 0.0;  //!< max_k,c D_{k,c} (NaN when not scored)
  bool outlier = false;
  std::string reason;  //!< the pair with the largest D, e.g. "internal body: z_T=+0.2 z_mean=+6.3"
  int worst_criterion = -1, worst_region = -1;  //!< that pair (−1 when not scored)
  std::array<double, 3> z_t{};                  //!< z of T1..T3
  std::vector<std::array<double, 3>> z_mean;    //!< [criterion][region]
  double z_trabecular = std::numeric_limits<double>::quiet_NaN();
};

//! Scores every vertebra against the others of its group (see the file comment). Output in input order.
//! \throw InvalidInput when vertebrae have different numbers of criteria, or an option is out of range.
std::vector<VertebraOutlier> spine_outliers(const std::vector<VertebraPairs>& vertebrae,
                                            const SpineOutlierOptions& options = {});

//! Theil–Sen line through (x_i, y_i): slope = median of the pairwise slopes over x_i ≠ x_j, intercept =
//! median of y_i − slope·x_i. Exposed for tests. \throw InvalidInput on fewer than 2 distinct x.
std::array<double, 2> theil_sen(const std::vector<double>& x, const std::vector<double>& y);

}  // namespace osteomap

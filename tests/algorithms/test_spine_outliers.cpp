// Robust (T, HU) outliers: Theil–Sen against exact lines, z-scores against hand computation, detrending,
// floors, groups and statuses.
#include <cmath>
#include <vector>

#include "osteomap/algorithms/spine_outliers.h"
#include "osteomap/core/errors.h"
#include "support.h"

using osteomap::SpineOutlierOptions;
using osteomap::VertebraPairs;

namespace {

//! A vertebra of a spine whose thresholds grow and whose HU fall along the levels, with a small
//! deterministic wiggle (±1 % of the level's value).
VertebraPairs vertebra(const std::string& group, int level, double hu_shift = 0.0, double t_shift = 0.0) {
  VertebraPairs v;
  v.group = group;
  v.level = level;
  const double w = 0.01 * std::sin(1.7 * level);
  for (int k = 0; k < 3; ++k)
    v.t_mm[std::size_t(k)] = (15.0 + 10.0 * k + 0.6 * level) * (1 + w) + (k == 0 ? t_shift : 0);
  v.mean_by_criterion.push_back(
      {(400.0 - 6.0 * level) * (1 + w) + hu_shift, 500.0 * (1 - w), 450.0 * (1 + w)});
  v.mean_by_criterion.push_back({900.0 * (1 + w), 950.0 * (1 - w), 920.0 * (1 + w)});
  return v;
}

}  // namespace

TEST_CASE("spine outliers: Theil-Sen recovers a line through an outlier", "[spine]") {
  std::vector<double> x{1, 2, 3, 4, 5, 6, 7}, y;
  for (double v : x) y.push_back(2.5 * v - 4.0);
  auto l = osteomap::theil_sen(x, y);
  CHECK(l[0] == Approx(2.5).margin(1e-12));
  CHECK(l[1] == Approx(-4.0).margin(1e-12));
  y[3] += 100.0;  // one wild point out of 7 does not move the line
  l = osteomap::theil_sen(x, y);
  CHECK(l[0] == Approx(2.5).margin(1e-12));
  CHECK(l[1] == Approx(-4.0).margin(1e-12));
  CHECK_THROWS_AS(osteomap::theil_sen({1, 1}, {2, 3}), osteomap::InvalidInput);
}

TEST_CASE("spine outliers: z-scores equal the median/MAD formula without trend", "[spine]") {
  // Five vertebrae at one level (no detrending possible): HU 100, 102, 98, 101, 140 in criterion 0 region 0.
  std::vector<VertebraPairs> vs;
  const double hu[5] = {100, 102, 98, 101, 140};
  for (int i = 0; i < 5; ++i) {
    VertebraPairs v;
    v.group = "s";
    v.level = 20;
    v.t_mm = {20.0, 35.0, 50.0};
    v.mean_by_criterion.push_back({hu[i], 300.0, 300.0});
    vs.push_back(v);
  }
  SpineOutlierOptions o;
  o.hu_floor = 0.0;
  o.hu_floor_relative = 0.0;
  const auto r = osteomap::spine_outliers(vs, o);
  // median 101, |deviations| 1, 1, 3, 0, 39 → MAD 1 → s = 1.4826.
  for (int i = 0; i < 5; ++i) {
    INFO(i);
    CHECK(r[std::size_t(i)].status == osteomap::OutlierStatus::Ok);
    CHECK(r[std::size_t(i)].z_mean[0][0] == Approx((hu[i] - 101.0) / 1.4826).margin(1e-9));
    CHECK(r[std::size_t(i)].z_t[0] == Approx(0.0).margin(1e-12));  // all equal: the 1 mm floor, z = 0
  }
  CHECK(r[4].outlier);
  CHECK(r[4].reason.rfind("criterion 0 body: z_T=+0.0 z_mean=+26.3", 0) == 0);
  CHECK(r[4].worst_criterion == 0);
  CHECK(r[4].worst_region == 0);
  for (int i = 0; i < 4; ++i) CHECK_FALSE(r[std::size_t(i)].outlier);
  // The relative floor (3 % of 101 HU ≈ 3 HU) makes the 2 HU differences insignificant but not the 39.
  o.hu_floor_relative = 0.03;
  const auto f = osteomap::spine_outliers(vs, o);
  CHECK(f[1].z_mean[0][0] == Approx(1.0 / (0.03 * 101.0)).margin(1e-9));
  CHECK(f[4].outlier);
}

TEST_CASE("spine outliers: a trend along the spine is not an outlier, a deviation from it is", "[spine]") {
  std::vector<VertebraPairs> vs;
  for (int level = 8; level <= 24; ++level)
    vs.push_back(vertebra("sub-01", level, level == 21 ? -70.0 : 0.0));
  const auto r = osteomap::spine_outliers(vs);
  for (std::size_t i = 0; i < vs.size(); ++i) {
    INFO("level " << vs[i].level << ": score " << r[i].score << " (" << r[i].reason << ")");
    CHECK(r[i].status == osteomap::OutlierStatus::Ok);
    CHECK(r[i].outlier == (vs[i].level == 21));
  }
  CHECK(r[13].z_mean[0][0] < -5.0);
  // Without detrending, the spread of the trend (HU 352 → 256 from level 8 to 24) hides the deviation:
  // about |206 − 307| / (1.4826 · 24) ≈ 2.8.
  SpineOutlierOptions flat;
  flat.detrend_min = 1000;
  const auto f = osteomap::spine_outliers(vs, flat);
  CHECK(f[13].z_mean[0][0] == Approx(-2.8).margin(0.3));
  CHECK_FALSE(f[13].outlier);
}

TEST_CASE("spine outliers: groups are scored separately, too few vertebrae and missing thresholds",
          "[spine]") {
  std::vector<VertebraPairs> vs;
  for (int level = 18; level <= 24; ++level) vs.push_back(vertebra("a", level));
  for (int level = 20; level <= 22; ++level) vs.push_back(vertebra("b", level, 500.0));  // 3 < min_group
  VertebraPairs none = vertebra("a", 25);  // no region mean, no trabecular mean
  for (auto& m : none.mean_by_criterion) m = {NAN, NAN, NAN};
  vs.push_back(none);
  VertebraPairs cut = vertebra("a", 26, 5000.0);  // excluded: never scored, whatever its values
  cut.excluded = "truncated";
  vs.push_back(cut);
  const auto r = osteomap::spine_outliers(vs);
  for (std::size_t i = 0; i < 7; ++i) {
    CHECK(r[i].status == osteomap::OutlierStatus::Ok);
    CHECK_FALSE(r[i].outlier);  // group b's shift does not leak into group a
  }
  for (std::size_t i = 7; i < 10; ++i) {
    CHECK(r[i].status == osteomap::OutlierStatus::TooFewVertebrae);
    CHECK(std::isnan(r[i].score));
    CHECK_FALSE(r[i].outlier);
  }
  CHECK(r[10].status == osteomap::OutlierStatus::NoFeatures);
  CHECK_FALSE(r[10].outlier);
  CHECK(r[11].status == osteomap::OutlierStatus::Excluded);
  CHECK(r[11].reason == "truncated");
  CHECK_FALSE(r[11].outlier);
}

TEST_CASE("spine outliers: without T the pair is the mean alone, the trabecular mean is not detrended",
          "[spine]") {
  // Five vertebrae, two abnormal (40 %): a Theil-Sen line through five points would absorb both, so the
  // trabecular mean is compared with the median directly (issue 10: the demo's osteoporotic L4 was missed).
  std::vector<VertebraPairs> vs;
  const double trab[5] = {220, 350, 220, 90, 220};
  for (int i = 0; i < 5; ++i) {
    VertebraPairs v = vertebra("p", 20 + i);
    v.t_mm = {NAN, NAN, NAN};
    v.trabecular_mean = trab[i];
    vs.push_back(v);
  }
  const auto r = osteomap::spine_outliers(vs);
  for (int i = 0; i < 5; ++i) {
    INFO(i << ": " << r[std::size_t(i)].score << " " << r[std::size_t(i)].reason);
    CHECK(r[std::size_t(i)].status == osteomap::OutlierStatus::Ok);
    CHECK(r[std::size_t(i)].outlier == (i == 1 || i == 3));
    CHECK(std::isnan(r[std::size_t(i)].z_t[0]));
  }
  // scale = max(1, 0.05 × median 220) = 11 HU (MAD 0): z = (90 − 220) / 11.
  CHECK(r[3].z_trabecular == Approx(-130.0 / 11.0));
  CHECK(r[3].reason == "trabecular: z=-11.8");
  // Real-like spread (TotalSegmentator example L1–L5: 108–115 HU) flags nothing.
  const double real[5] = {108.4, 113.5, 108.1, 110.8, 115.3};
  for (int i = 0; i < 5; ++i) vs[std::size_t(i)].trabecular_mean = real[i];
  for (const auto& o : osteomap::spine_outliers(vs)) CHECK_FALSE(o.outlier);
}

TEST_CASE("spine outliers: a threshold shift alone flags a vertebra, bad input", "[spine]") {
  std::vector<VertebraPairs> vs;
  for (int level = 16; level <= 24; ++level) vs.push_back(vertebra("s", level, 0.0, level == 19 ? 6.0 : 0.0));
  const auto r = osteomap::spine_outliers(vs);
  for (std::size_t i = 0; i < vs.size(); ++i) CHECK(r[i].outlier == (vs[i].level == 19));
  CHECK(r[3].z_t[0] > 3.5);

  auto bad = vs;
  bad[2].mean_by_criterion.pop_back();
  CHECK_THROWS_AS(osteomap::spine_outliers(bad), osteomap::InvalidInput);
  SpineOutlierOptions o;
  o.threshold = 0;
  CHECK_THROWS_AS(osteomap::spine_outliers(vs, o), osteomap::InvalidInput);
  CHECK(osteomap::spine_outliers({}).empty());
}

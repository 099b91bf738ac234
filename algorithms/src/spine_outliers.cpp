// Outlier vertebrae from their (T_k, mean grey level_k) pairs: Theil–Sen detrending, median/MAD z-scores.
#include "osteomap/algorithms/spine_outliers.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>

#include "osteomap/core/errors.h"
#include "osteomap/core/statistics.h"

namespace osteomap {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

//! Robust z-scores of the values at `idx` (finite), NaN elsewhere. floor: least scale.
std::vector<double> robust_z(const std::vector<double>& x, const std::vector<double>& level,
                             const std::vector<std::size_t>& idx, double floor, int detrend_min) {
  std::vector<double> z(x.size(), kNaN);
  std::vector<std::size_t> ok;
  for (std::size_t i : idx)
    if (std::isfinite(x[i])) ok.push_back(i);
  if (ok.size() < 2) return z;
  std::vector<double> xs, ls;
  for (std::size_t i : ok) xs.push_back(x[i]), ls.push_back(level[i]);
  std::vector<double> r = xs;
  bool distinct = false;
  for (double l : ls) distinct = distinct || l != ls.front();
  if (int(ok.size()) >= detrend_min && distinct) {
    const auto line = theil_sen(ls, xs);
    for (std::size_t j = 0; j < r.size(); ++j) r[j] = xs[j] - (line[1] + line[0] * ls[j]);
  }
  const double med = median(r);
  std::vector<double> dev;
  for (double v : r) dev.push_back(std::abs(v - med));
  const double s = std::max(1.4826 * median(dev), floor);
  for (std::size_t j = 0; j < ok.size(); ++j)
    z[ok[j]] = s > 0         ? (r[j] - med) / s
               : r[j] == med ? 0.0
                             : std::copysign(std::numeric_limits<double>::infinity(), r[j] - med);
  return z;
}

std::string signed_text(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%+.1f", v);
  return b;
}

}  // namespace

std::array<double, 2> theil_sen(const std::vector<double>& x, const std::vector<double>& y) {
  if (x.size() != y.size()) throw InvalidInput("theil_sen: x and y differ in size");
  std::vector<double> slopes;
  for (std::size_t i = 0; i < x.size(); ++i)
    for (std::size_t j = i + 1; j < x.size(); ++j)
      if (x[i] != x[j]) slopes.push_back((y[j] - y[i]) / (x[j] - x[i]));
  if (slopes.empty()) throw InvalidInput("theil_sen: fewer than 2 distinct x");
  const double slope = median(slopes);
  std::vector<double> icpt;
  for (std::size_t i = 0; i < x.size(); ++i) icpt.push_back(y[i] - slope * x[i]);
  return {slope, median(icpt)};
}

std::vector<VertebraOutlier> spine_outliers(const std::vector<VertebraPairs>& vertebrae,
                                            const SpineOutlierOptions& o) {
  if (!(o.threshold > 0) || !(o.t_floor_mm > 0) || !(o.hu_floor >= 0) || !(o.hu_floor_relative >= 0) ||
      o.min_group < 2 || o.detrend_min < 3 || !(o.trabecular_floor_relative >= 0))
    throw InvalidInput(
        "spine_outliers: threshold and t_floor_mm must be > 0, floors >= 0, min_group >= 2, "
        "detrend_min >= 3");
  const std::size_t n = vertebrae.size();
  const std::size_t nc = n ? vertebrae.front().mean_by_criterion.size() : 0;
  for (const auto& v : vertebrae)
    if (v.mean_by_criterion.size() != nc)
      throw InvalidInput("spine_outliers: vertebrae have different numbers of criteria");

  std::vector<VertebraOutlier> out(n);
  std::vector<double> level(n);
  std::map<std::string, std::vector<std::size_t>> groups;  // valid vertebrae per group
  for (std::size_t i = 0; i < n; ++i) {
    const auto& v = vertebrae[i];
    level[i] = v.level;
    out[i].z_t.fill(kNaN);
    out[i].z_mean.assign(nc, {kNaN, kNaN, kNaN});
    out[i].score = kNaN;
    if (!v.excluded.empty()) {
      out[i].status = OutlierStatus::Excluded;
      out[i].reason = v.excluded;
      continue;
    }
    bool any = std::isfinite(v.trabecular_mean);
    for (const auto& m : v.mean_by_criterion)
      for (double x : m) any = any || std::isfinite(x);
    if (!any) {
      out[i].status = OutlierStatus::NoFeatures;
      continue;
    }
    groups[v.group].push_back(i);
  }
  for (const auto& [name, idx] : groups) {
    if (int(idx.size()) < o.min_group) {
      for (std::size_t i : idx) out[i].status = OutlierStatus::TooFewVertebrae;
      continue;
    }
    std::vector<double> x(n, kNaN);
    for (int k = 0; k < 3; ++k) {
      for (std::size_t i : idx) x[i] = vertebrae[i].t_mm[std::size_t(k)];
      const auto z = robust_z(x, level, idx, o.t_floor_mm, o.detrend_min);
      for (std::size_t i : idx) out[i].z_t[std::size_t(k)] = z[i];
    }
    for (std::size_t c = 0; c < nc; ++c)
      for (int k = 0; k < 3; ++k) {
        std::vector<double> vals;
        for (std::size_t i : idx) {
          x[i] = vertebrae[i].mean_by_criterion[c][std::size_t(k)];
          if (std::isfinite(x[i])) vals.push_back(x[i]);
        }
        const double floor = std::max(o.hu_floor, o.hu_floor_relative * std::abs(median(vals)));
        const auto z = robust_z(x, level, idx, std::isfinite(floor) ? floor : o.hu_floor, o.detrend_min);
        for (std::size_t i : idx) out[i].z_mean[c][std::size_t(k)] = z[i];
      }
    {
      std::vector<double> vals;
      for (std::size_t i : idx) {
        x[i] = vertebrae[i].trabecular_mean;
        if (std::isfinite(x[i])) vals.push_back(x[i]);
      }
      // Not detrended: the cancellous density does not grow along the spine as the vertebrae's size does,
      // and a trend line through five vertebrae with two abnormal ones would absorb both.
      const double floor = std::max(o.hu_floor, o.trabecular_floor_relative * std::abs(median(vals)));
      const auto z =
          robust_z(x, level, idx, std::isfinite(floor) ? floor : o.hu_floor, std::numeric_limits<int>::max());
      for (std::size_t i : idx) out[i].z_trabecular = z[i];
    }
    for (std::size_t i : idx) {
      auto& r = out[i];
      r.status = OutlierStatus::Ok;
      r.score = 0.0;
      if (std::isfinite(r.z_trabecular)) {
        r.score = std::abs(r.z_trabecular);
        r.reason = "trabecular: z=" + signed_text(r.z_trabecular);
      }
      for (std::size_t c = 0; c < nc; ++c)
        for (int k = 0; k < 3; ++k) {
          const double zt = r.z_t[std::size_t(k)], zm = r.z_mean[c][std::size_t(k)];
          if (!std::isfinite(zm)) continue;
          const double d = std::isfinite(zt) ? std::hypot(zt, zm) : std::abs(zm);
          if (d > r.score) {
            r.score = d;
            r.worst_criterion = int(c);
            r.worst_region = k;
            static const char* const kRegion[3] = {"body", "arch", "processes"};
            const std::string cname =
                c < o.criterion_names.size() ? o.criterion_names[c] : "criterion " + std::to_string(c);
            r.reason = cname + " " + kRegion[k] + ": " +
                       (std::isfinite(zt) ? "z_T=" + signed_text(zt) + " " : "") +
                       "z_mean=" + signed_text(zm);
          }
        }
      r.outlier = r.score > o.threshold;
    }
  }
  return out;
}

}  // namespace osteomap

// Report of `osteomap spine`: vertebrae.csv, regions.csv, subjects.csv, summary.json, meshes, SVG plots.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "internal/provenance_json.h"
#include "internal/report_table.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/statistics.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/reports.h"
#include "osteomap/io/svg_plot.h"

namespace osteomap::io {

namespace fs = std::filesystem;
using namespace internal;

namespace {

constexpr const char* kRegionName[3] = {"body", "arch", "processes"};
constexpr const char* kRegionColor[3] = {"#d62728", "#2ca02c", "#1f77b4"};

std::string join_numbers(const std::vector<double>& v, int decimals) {
  std::string s;
  for (double x : v) s += (s.empty() ? "" : ";") + format_number(x, decimals);
  return s;
}

//! f at d on the sampled curve (linear interpolation; NaN outside).
double curve_at(const DensityCurve& c, double d) {
  const auto it = std::lower_bound(c.d_mm.begin(), c.d_mm.end(), d);
  if (it == c.d_mm.end() || c.d_mm.empty()) return NAN;
  const std::size_t i = std::size_t(it - c.d_mm.begin());
  if (i == 0) return c.f[0];
  const double t = (d - c.d_mm[i - 1]) / (c.d_mm[i] - c.d_mm[i - 1]);
  return c.f[i - 1] + t * (c.f[i] - c.f[i - 1]);
}

SvgPlot density_plot(const std::string& subject, const VertebraAnalysis& v, DensityWeights weights,
                     RegionMethod method) {
  const auto& d = v.density.density;
  SvgPlot p;
  p.title = (subject.empty() ? "" : subject + " ") + v.name +
            ": density of vertex distances from the body centroid";
  p.x_label = "distance from the body centroid (mm)";
  p.y_label = "density (1/mm)";
  SvgSeries f;
  f.name = std::string("density (") + to_string(weights) + " weights, h " + format_number(d.bandwidth_mm, 2) +
           " mm)";
  f.x = d.curve.d_mm;
  f.y = d.curve.f;
  f.color = "#000000";
  p.series.push_back(f);
  SvgSeries infl;
  infl.name = "inflection points (f'' = 0)";
  infl.style = SvgSeries::Style::Markers;
  infl.color = "#888888";
  infl.width = 3;
  for (double x : d.inflections_mm) infl.x.push_back(x), infl.y.push_back(curve_at(d.curve, x));
  p.series.push_back(infl);
  for (int k = 0; k < 3; ++k) {
    if (!std::isfinite(d.t_mm[std::size_t(k)])) continue;
    SvgVLine l;
    l.x = d.t_mm[std::size_t(k)];
    l.text = "T" + std::to_string(k + 1) + " " + format_number(l.x, 1) + " mm";
    l.color = kRegionColor[k];
    l.width = 1.5;
    p.vlines.push_back(l);
  }
  if (std::isfinite(d.body_mode_mm)) {
    SvgVLine m;
    m.x = d.body_mode_mm;
    m.dash = "3,3";
    m.color = "#999999";
    p.vlines.push_back(m);
  }
  p.note = "status " + describe_outcome(v.status, v.reason) +
           "; T1-T3: falling-flank inflections (paper rule)" +
           (method == RegionMethod::Paper ? ", regions d < T1 body, T1 <= d < T2 arch, beyond processes"
                                          : "; regions by the canal method, not by T") +
           "; dashed: the body's mode";
  return p;
}

//! Trabecular mean grey level per vertebra, cranial to caudal, with the CT screening thresholds on L1.
SvgPlot trabecular_plot(const SpineDatasetResult& r, LabelConvention convention) {
  SvgPlot p;
  p.title = "Trabecular density of the vertebral bodies (cancellous core, >= 3 mm from the walls)";
  p.x_label = "level along the spine (VerSe ids: T12 = 19, L1 = 20, ..., L5 = 24)";
  p.y_label = "mean grey level of the core (HU for CT)";
  const bool many = r.cases.size() > 1;
  SvgSeries s;
  s.name = "trabecular mean";
  s.style = SvgSeries::Style::Markers;
  s.color = "#d62728";
  s.width = 4;
  double lo = INFINITY, hi = -INFINITY;
  for (const auto& c : r.cases)
    for (std::size_t j = 0; j < c.analysis.vertebrae.size(); ++j) {
      const auto& v = c.analysis.vertebrae[j];
      // A failed vertebra has no trabecular figure (its default 0 is not a measurement).
      if (!std::isfinite(v.trabecular.mean) || v.status == VertebraStatus::Failed) continue;
      const double x = spine_level(v.label, convention);
      s.x.push_back(x);
      s.y.push_back(v.trabecular.mean);
      s.labels.push_back((many ? c.subject + " " : "") + v.name +
                         (v.status == VertebraStatus::Truncated ? " (truncated)" : ""));
      s.highlight.push_back(j < c.within.size() && c.within[j].outlier);
      lo = std::min(lo, x), hi = std::max(hi, x);
    }
  p.series.push_back(s);
  if (std::isfinite(lo)) {
    const struct {
      double hu;
      const char* name;
      const char* color;
    } lines[2] = {{110, "CT, L1: <= 110 HU likely osteoporosis", "#ff7f0e"},
                  {160, "CT, L1: >= 160 HU likely normal", "#2ca02c"}};
    for (const auto& l : lines) {
      SvgSeries h;
      h.name = l.name;
      h.x = {lo - 0.5, hi + 0.5};
      h.y = {l.hu, l.hu};
      h.color = l.color;
      h.dash = "5,4";
      p.series.push_back(h);
    }
  }
  p.note = "ringed: outlier vertebra within its subject; the screening lines apply to CT in HU only";
  return p;
}

SvgPlot th_plot(const SpineDatasetResult& r, std::size_t q, const std::string& criterion, double threshold) {
  SvgPlot p;
  p.title = "(T_k, mean grey level of region k), " + criterion + " criterion";
  p.x_label = "threshold T_k (mm from the body centroid)";
  p.y_label = "mean grey level of the region (HU for CT)";
  const bool many = r.cases.size() > 1;
  for (int k = 0; k < 3; ++k) {
    SvgSeries s;
    s.name = std::string(kRegionName[k]) + " (T" + std::to_string(k + 1) + ")";
    s.style = SvgSeries::Style::Markers;
    s.color = kRegionColor[k];
    s.width = 4;
    for (const auto& c : r.cases)
      for (std::size_t j = 0; j < c.analysis.vertebrae.size(); ++j) {
        const auto& v = c.analysis.vertebrae[j];
        if (v.status != VertebraStatus::Ok) continue;
        s.x.push_back(v.density.density.t_mm[std::size_t(k)]);
        s.y.push_back(v.region_stats[std::size_t(k)].criteria[q].mean);
        s.labels.push_back(many ? c.subject + " " + v.name : v.name);
        s.highlight.push_back(j < c.within.size() && c.within[j].outlier);
      }
    p.series.push_back(s);
  }
  p.note = "ringed: outlier vertebra (robust score > " + format_number(threshold, 1) +
           " against the other vertebrae of its subject)";
  return p;
}

//! Per vertebral level (spine_level), the values of the cohort and the named points flagged across subjects.
struct LevelValues {
  std::string name;
  std::vector<double> x, y;  //!< one per vertebra of this level (x unused for 1-D figures)
};

//! Appends a vertical (or horizontal) segment to a Line series; a NaN point breaks the line between segments.
void add_segment(SvgSeries& s, double x0, double y0, double x1, double y1) {
  if (!std::isfinite(x0) || !std::isfinite(y0) || !std::isfinite(x1) || !std::isfinite(y1)) return;
  s.x.insert(s.x.end(), {x0, x1, NAN});
  s.y.insert(s.y.end(), {y0, y1, NAN});
}

//! The trabecular means of a cohort per level: median (line and markers), interquartile range (thick bar),
//! 5th–95th percentile (thin bar), the vertebrae flagged against the same level of the other subjects named.
SvgPlot cohort_trabecular_plot(const SpineDatasetResult& r, LabelConvention convention, double threshold) {
  std::map<double, LevelValues> levels;
  SvgSeries flagged;
  flagged.name = "outlier across subjects (robust score > " + format_number(threshold, 1) + ")";
  flagged.style = SvgSeries::Style::Markers;
  flagged.color = "#d62728";
  flagged.width = 4;
  int subjects = 0;
  for (const auto& c : r.cases) {
    subjects += c.status == CaseStatus::Ok;
    for (std::size_t j = 0; j < c.analysis.vertebrae.size(); ++j) {
      const auto& v = c.analysis.vertebrae[j];
      if (!std::isfinite(v.trabecular.mean) || v.status == VertebraStatus::Failed) continue;
      const double x = spine_level(v.label, convention);
      if (v.status != VertebraStatus::Truncated) {
        auto& l = levels[x];
        l.name = v.name;
        l.y.push_back(v.trabecular.mean);
      }
      if (j < c.dataset.size() && c.dataset[j].outlier) {
        flagged.x.push_back(x);
        flagged.y.push_back(v.trabecular.mean);
        flagged.labels.push_back(c.subject + " " + v.name);
        flagged.highlight.push_back(true);
      }
    }
  }
  SvgPlot p;
  p.title = "Trabecular density per level, " + std::to_string(subjects) + " subjects (cancellous core)";
  p.x_label = "level along the spine (VerSe ids: T12 = 19, L1 = 20, ..., L5 = 24)";
  p.y_label = "mean grey level of the core (HU for CT)";
  SvgSeries median, iqr, p90;
  median.name = "median of the subjects";
  median.color = "#000000";
  median.width = 1.5;
  SvgSeries median_pts;
  median_pts.style = SvgSeries::Style::Markers;
  median_pts.color = "#000000";
  median_pts.width = 3;
  iqr.name = "25th-75th percentile";
  iqr.color = "#1f77b4";
  iqr.width = 6;
  p90.name = "5th-95th percentile";
  p90.color = "#7fb2d9";
  p90.width = 1.5;
  for (auto& [x, l] : levels) {
    std::sort(l.y.begin(), l.y.end());
    median.x.push_back(x);
    median.y.push_back(quantile(l.y, 0.5));
    median_pts.x.push_back(x);
    median_pts.y.push_back(quantile(l.y, 0.5));
    median_pts.labels.push_back(l.name + " (n=" + std::to_string(l.y.size()) + ")");
    add_segment(iqr, x, quantile(l.y, 0.25), x, quantile(l.y, 0.75));
    add_segment(p90, x, quantile(l.y, 0.05), x, quantile(l.y, 0.95));
  }
  p.series = {p90, iqr, median, median_pts, flagged};
  p.note =
      "truncated vertebrae are left out of the statistics; ringed and named: vertebrae flagged against the "
      "same "
      "level of the other subjects";
  return p;
}

//! The (T_k, mean grey level of region k) pairs of a cohort per level and region: the median pair (named by
//! its level), the interquartile ranges of T_k and of the mean as a cross, the vertebrae flagged against the
//! same level of the other subjects named.
SvgPlot cohort_th_plot(const SpineDatasetResult& r, std::size_t q, const std::string& criterion,
                       double threshold) {
  SvgPlot p;
  p.title = "(T_k, mean grey level of region k) per level, " + criterion + " criterion";
  p.x_label = "threshold T_k (mm from the body centroid)";
  p.y_label = "mean grey level of the region (HU for CT)";
  SvgSeries flagged;
  flagged.name = "outlier across subjects (robust score > " + format_number(threshold, 1) + ")";
  flagged.style = SvgSeries::Style::Markers;
  flagged.color = "#000000";
  flagged.width = 3;
  for (int k = 0; k < 3; ++k) {
    std::map<double, LevelValues> levels;
    for (const auto& c : r.cases)
      for (std::size_t j = 0; j < c.analysis.vertebrae.size(); ++j) {
        const auto& v = c.analysis.vertebrae[j];
        if (v.status != VertebraStatus::Ok) continue;
        const double t = v.density.density.t_mm[std::size_t(k)];
        const double m = v.region_stats[std::size_t(k)].criteria[q].mean;
        auto& l = levels[double(v.label)];
        l.name = v.name;
        l.x.push_back(t);
        l.y.push_back(m);
        if (j < c.dataset.size() && c.dataset[j].outlier && std::isfinite(t) && std::isfinite(m)) {
          flagged.x.push_back(t);
          flagged.y.push_back(m);
          flagged.labels.push_back(c.subject + " " + v.name);
          flagged.highlight.push_back(true);
        }
      }
    SvgSeries pts, cross;
    pts.name = std::string(kRegionName[k]) + " (T" + std::to_string(k + 1) + "): median per level";
    pts.style = SvgSeries::Style::Markers;
    pts.color = kRegionColor[k];
    pts.width = 4;
    cross.color = kRegionColor[k];
    cross.width = 1.5;
    for (auto& [lab, l] : levels) {
      std::vector<double> xs, ys;
      for (double x : l.x)
        if (std::isfinite(x)) xs.push_back(x);
      for (double y : l.y)
        if (std::isfinite(y)) ys.push_back(y);
      std::sort(xs.begin(), xs.end());
      std::sort(ys.begin(), ys.end());
      const double mx = quantile(xs, 0.5), my = quantile(ys, 0.5);
      if (!std::isfinite(mx) || !std::isfinite(my)) continue;
      pts.x.push_back(mx);
      pts.y.push_back(my);
      pts.labels.push_back(l.name);
      add_segment(cross, quantile(xs, 0.25), my, quantile(xs, 0.75), my);
      add_segment(cross, mx, quantile(ys, 0.25), mx, quantile(ys, 0.75));
    }
    p.series.push_back(pts);
    if (!cross.x.empty()) p.series.push_back(cross);
  }
  p.series.push_back(flagged);
  p.note =
      "crosses: 25th-75th percentile of T_k and of the mean over the subjects; ringed and named: vertebrae "
      "flagged against the same level of the other subjects";
  return p;
}

//! Whether a plot has a finite point to draw (render_svg refuses one without).
bool has_points(const SvgPlot& p) {
  for (const auto& s : p.series)
    for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i)
      if (std::isfinite(s.x[i]) && std::isfinite(s.y[i])) return true;
  return false;
}

struct VertebraRow {
  const SpineCaseResult* c;
  std::size_t j;
  const VertebraAnalysis& v() const { return c->analysis.vertebrae[j]; }
  const VertebraOutlier& within() const { return c->within[j]; }
  const VertebraOutlier& dataset() const { return c->dataset[j]; }
};

ReportTable<VertebraRow> vertebra_table(const std::vector<MapCriterion>& criteria) {
  using R = VertebraRow;
  ReportTable<R> t;
  t.add("subject", [](const R& r) { return text(r.c->subject); })
      .add("label", [](const R& r) { return integer(r.v().label); })
      .add("name", [](const R& r) { return text(r.v().name); })
      .add("status", [](const R& r) { return text(describe_outcome(r.v().status, r.v().reason)); })
      .add("centroid_source", [](const R& r) { return text(to_string(r.v().centroid_source)); });
  for (int a = 0; a < 3; ++a)
    t.add(std::string("centroid_") + "xyz"[a] + "_mm",
          [a](const R& r) { return real(r.v().centroid_mm[a], 3); });
  t.add("centroid_in_label", [](const R& r) { return flag(r.v().centroid_in_label); })
      .add("vertices", [](const R& r) { return integer(r.v().surface.vertices); })
      .add("area_mm2", [](const R& r) { return real(r.v().surface.area_mm2, 2); })
      .add("truncated_at", [](const R& r) { return text(join_border_axes(r.v().border_axes)); })
      .add("warnings",
           [](const R& r) {
             std::string joined;
             for (const auto& w : r.v().warnings) joined += (joined.empty() ? "" : "; ") + w;
             return text(joined);
           })
      .add("region_method", [](const R& r) { return text(to_string(r.c->analysis.region_method)); })
      .add("regions_status",
           [](const R& r) {
             const auto& v = r.v();
             if (v.status == VertebraStatus::Failed) return text("");  // (a vertebra not failed has a mesh)
             return text(r.c->analysis.region_method == RegionMethod::Paper
                             ? to_string(v.density.density.status)
                             : to_string(v.canal.status));
           })
      .add("density_status",
           [](const R& r) {
             return text(r.v().status != VertebraStatus::Failed ? to_string(r.v().density.density.status)
                                                                : "");
           })
      .add("bandwidth_mm", [](const R& r) { return real(r.v().density.density.bandwidth_mm, 4); })
      .add("inflections",
           [](const R& r) { return integer((long long)r.v().density.density.inflections_mm.size()); })
      .add("inflection_points_mm",
           [](const R& r) { return text(join_numbers(r.v().density.density.inflections_mm, 3)); });
  for (int k = 0; k < 3; ++k)
    t.add("T" + std::to_string(k + 1) + "_mm", [k](const R& r) {
      return real(r.v().status != VertebraStatus::Failed ? r.v().density.density.t_mm[k] : NAN, 3);
    });
  auto canal = [](const R& r, double VertebraLandmarks::*m) {
    const bool has = r.c->analysis.region_method == RegionMethod::Canal && r.v().has_regions;
    return real(has ? r.v().canal.landmarks.*m : NAN, 3);
  };
  t.add("canal_front_mm", [canal](const R& r) { return canal(r, &VertebraLandmarks::canal_front_mm); })
      .add("canal_area_mm2", [canal](const R& r) { return canal(r, &VertebraLandmarks::canal_area_mm2); })
      .add("ring_thickness_mm",
           [canal](const R& r) { return canal(r, &VertebraLandmarks::ring_thickness_mm); })
      .add("body_radius_mm", [canal](const R& r) { return canal(r, &VertebraLandmarks::body_radius_mm); })
      .add("stability",
           [](const R& r) {
             return text(!r.v().stability_checked ? "not_checked"
                         : r.v().stability.stable ? "stable"
                                                  : "unstable");
           })
      .add("stability_min_agreement",
           [](const R& r) { return real(r.v().stability_checked ? r.v().stability.min_agreement : NAN, 4); })
      .add("stability_max_dT_mm",
           [](const R& r) {
             return real(r.v().stability_checked ? r.v().stability.max_threshold_change_mm : NAN, 3);
           })
      .add("stability_worst",
           [](const R& r) { return text(r.v().stability_checked ? r.v().stability.worst : ""); })
      .add("reference_agreement",
           [](const R& r) { return real(r.v().reference_checked ? r.v().reference.agreement : NAN, 4); })
      .add("reference_compared_mm2", [](const R& r) {
        return real(r.v().reference_checked ? r.v().reference.compared_area_mm2 : NAN, 1);
      });
  for (int k = 0; k < 3; ++k) {
    const std::string reg = kRegionName[k];
    t.add(reg + "_area_mm2", [k](const R& r) { return real(r.v().region_stats[k].area_mm2, 2); });
    t.add(reg + "_vertices", [k](const R& r) { return integer(r.v().region_stats[k].vertices); });
    for (std::size_t q = 0; q < criteria.size(); ++q)
      t.add(reg + "_" + to_string(criteria[q]) + "_mean", [k, q](const R& r) {
        const auto& rs = r.v().region_stats[k];
        return real(q < rs.criteria.size() ? rs.criteria[q].mean : NAN, 2);
      });
  }
  auto trab_ok = [](const R& r) { return r.v().status != VertebraStatus::Failed; };
  t.add("trabecular_status",
        [trab_ok](const R& r) { return text(trab_ok(r) ? to_string(r.v().trabecular.status) : ""); })
      .add("trabecular_mean",
           [trab_ok](const R& r) { return real(trab_ok(r) ? r.v().trabecular.mean : NAN, 2); })
      .add("trabecular_median",
           [trab_ok](const R& r) { return real(trab_ok(r) ? r.v().trabecular.median : NAN, 2); })
      .add("trabecular_std",
           [trab_ok](const R& r) { return real(trab_ok(r) ? r.v().trabecular.std : NAN, 2); })
      .add("trabecular_voxels",
           [trab_ok](const R& r) { return integer(trab_ok(r) ? r.v().trabecular.voxels : 0); })
      .add("trabecular_volume_mm3",
           [trab_ok](const R& r) { return real(trab_ok(r) ? r.v().trabecular.volume_mm3 : NAN, 1); });
  t.add("outlier", [](const R& r) { return flag(r.within().outlier); })
      .add("outlier_score", [](const R& r) { return real(r.within().score, 3); })
      .add("outlier_reason", [](const R& r) { return text(r.within().reason); })
      .add("outlier_status", [](const R& r) { return text(to_string(r.within().status)); })
      .add("outlier_dataset", [](const R& r) { return flag(r.dataset().outlier); })
      .add("outlier_dataset_score", [](const R& r) { return real(r.dataset().score, 3); })
      .add("outlier_dataset_status", [](const R& r) { return text(to_string(r.dataset().status)); });
  return t;
}

struct RegionRow {
  const SpineCaseResult* c;
  const VertebraAnalysis* v;
  int region;
  const RegionCriterionStats* cs;
};

ReportTable<RegionRow> region_table() {
  using R = RegionRow;
  ReportTable<R> t;
  t.add("subject", [](const R& r) { return text(r.c->subject); })
      .add("label", [](const R& r) { return integer(r.v->label); })
      .add("name", [](const R& r) { return text(r.v->name); })
      .add("region", [](const R& r) { return text(kRegionName[r.region]); })
      .add("criterion", [](const R& r) { return text(to_string(r.cs->criterion)); })
      .add("area_mm2", [](const R& r) { return real(r.v->region_stats[r.region].area_mm2, 2); })
      .add("vertices", [](const R& r) { return integer(r.v->region_stats[r.region].vertices); })
      .add("valid", [](const R& r) { return integer(r.cs->valid); })
      .add("mean", [](const R& r) { return real(r.cs->mean, 2); })
      .add("median", [](const R& r) { return real(r.cs->median, 2); })
      .add("std", [](const R& r) { return real(r.cs->std, 2); });
  return t;
}

struct SubjectRow {
  const SpineCaseResult* c;
  const SpineCaseFiles* f;
};

ReportTable<SubjectRow> subject_table() {
  using R = SubjectRow;
  ReportTable<R> t;
  t.add("subject", [](const R& r) { return text(r.c->subject); })
      .add("status", [](const R& r) { return text(describe_outcome(r.c->status, r.c->reason)); })
      .add("image", [](const R& r) { return text(r.f->image); })
      .add("labels", [](const R& r) { return text(r.f->labels); })
      .add("centroids", [](const R& r) { return text(r.f->centroids); })
      .add("vertebrae", [](const R& r) { return integer((long long)r.c->analysis.vertebrae.size()); })
      .add("ok",
           [](const R& r) {
             long long n = 0;
             for (const auto& v : r.c->analysis.vertebrae) n += v.status == VertebraStatus::Ok;
             return integer(n);
           })
      .add("truncated",
           [](const R& r) {
             long long n = 0;
             for (const auto& v : r.c->analysis.vertebrae) n += v.status == VertebraStatus::Truncated;
             return integer(n);
           })
      .add("outliers",
           [](const R& r) {
             long long n = 0;
             for (const auto& w : r.c->within) n += w.outlier;
             return integer(n);
           })
      .add("ignored_labels", [](const R& r) {
        std::string s;
        for (int l : r.c->analysis.ignored_labels) s += (s.empty() ? "" : ";") + std::to_string(l);
        return text(s);
      });
  return t;
}

ojson outlier_json(const VertebraOutlier& o) {
  ojson j;
  j["status"] = to_string(o.status);
  j["score"] = json_number(o.score);
  j["outlier"] = o.outlier;
  j["reason"] = o.reason;
  return j;
}

}  // namespace

std::vector<std::string> write_spine_report(const std::string& dir, const SpineDatasetResult& res,
                                            const SpineReportOptions& o) {
  if (o.cases.size() != res.cases.size())
    throw InvalidInput("write_spine_report: " + std::to_string(o.cases.size()) + " case descriptions for " +
                       std::to_string(res.cases.size()) + " cases");
  const fs::path out(dir);
  ensure_directory(dir);
  auto rel = [&](const fs::path& p) { return fs::relative(p, out).generic_string(); };
  const SpineOptions& so = o.options.spine;
  const auto& criteria = so.map.criteria;
  std::vector<std::string> files;
  std::vector<MeshFile> meshes;  // written at once (write_meshes) after the tables' rows

  std::vector<VertebraRow> vrows;
  std::vector<RegionRow> rrows;
  std::vector<SubjectRow> srows;
  const auto vt = vertebra_table(criteria);
  const auto rt = region_table();
  const auto st = subject_table();

  ojson summary;
  summary["units"] =
      "world millimetres (NIfTI scanner frame); grey levels as stored in the image (HU for CT)";
  summary["criteria"] = ojson::array();
  for (MapCriterion m : criteria) summary["criteria"].push_back(to_string(m));
  summary["convention"] = to_string(so.convention);
  summary["region_method"] = to_string(so.region_method);
  summary["reference_values"] = {{"body", so.reference_values[0]},
                                 {"arch", so.reference_values[1]},
                                 {"processes", so.reference_values[2]}};
  summary["density_weights"] = to_string(so.paper.weights);
  summary["bandwidth"] = to_string(so.paper.kde.bandwidth);
  summary["trabecular_roi"] = {{"cortex_margin_mm", so.trabecular.cortex_margin_mm},
                               {"endplate_margin_mm", so.trabecular.endplate_margin_mm}};
  summary["stability_rule"] = {{"checked", so.stability},
                               {"centroid_shift_mm", so.stability_options.centroid_shift_mm},
                               {"scale_change", so.stability_options.scale_change},
                               {"min_agreement", so.stability_options.min_agreement},
                               {"max_threshold_change_mm", so.stability_options.max_threshold_change_mm},
                               {"threshold_change_voxels", so.stability_options.threshold_change_voxels}};
  const SpineOutlierOptions& oo = o.options.outliers;
  summary["outlier_rule"] = {{"threshold", oo.threshold},
                             {"t_floor_mm", oo.t_floor_mm},
                             {"hu_floor", oo.hu_floor},
                             {"hu_floor_relative", oo.hu_floor_relative},
                             {"trabecular_floor_relative", oo.trabecular_floor_relative},
                             {"min_group", oo.min_group},
                             {"detrend_min", oo.detrend_min}};
  // Every vertebra's warnings, one line each ("<subject> <vertebra>: …"), as printed on stderr.
  summary["warnings"] = ojson::array();
  for (std::size_t i = 0; i < res.cases.size(); ++i)
    for (const auto& v : res.cases[i].analysis.vertebrae)
      for (const auto& w : v.warnings)
        summary["warnings"].push_back(o.cases[i].subject + " " + v.name + ": " + w);
  summary["subjects"] = ojson::array();
  for (std::size_t i = 0; i < res.cases.size(); ++i) {
    const SpineCaseResult& c = res.cases[i];
    const SpineCaseFiles& f = o.cases[i];
    const fs::path sdir = out / f.out_subdir;
    ojson js = st.json(SubjectRow{&c, &f});
    js["ignored_labels"] = c.analysis.ignored_labels;
    js["vertebrae"] = ojson::array();
    for (std::size_t j = 0; j < c.analysis.vertebrae.size(); ++j) {
      const VertebraAnalysis& v = c.analysis.vertebrae[j];
      const auto& d = v.density.density;
      vrows.push_back({&c, j});
      ojson jv = vt.json(vrows.back());
      jv["volume_mm3"] = v.surface.volume_mm3;
      jv["inside_test"] = to_string(v.texture.inside_method);
      jv["body_mode_mm"] = json_number(v.status != VertebraStatus::Failed ? d.body_mode_mm : NAN);
      jv["falling_inflections_mm"] = d.falling_inflections_mm;
      if (v.stability_checked) {
        jv["stability_runs"] = ojson::array();
        for (const auto& run : v.stability.runs)
          jv["stability_runs"].push_back({{"perturbation", run.perturbation},
                                          {"status", run.status},
                                          {"agreement", json_number(run.agreement)},
                                          {"max_dT_mm", json_number(run.max_threshold_change_mm)}});
      }
      if (v.reference_checked) jv["reference_confusion_mm2"] = v.reference.confusion_mm2;
      jv["regions"] = ojson::array();
      for (int k = 0; k < 3; ++k)
        for (const auto& cs : v.region_stats[std::size_t(k)].criteria) {
          rrows.push_back({&c, &v, k, &cs});
          jv["regions"].push_back(rt.json(rrows.back()));
        }
      jv["outlier_within_subject"] = outlier_json(c.within[j]);
      jv["outlier_across_subjects"] = outlier_json(c.dataset[j]);
      jv["files"] = ojson::array();
      if (!o.case_files.empty()) {  // the data-set step: the case's own run wrote them
        for (const auto& f : o.case_files.at(i).at(j)) {
          jv["files"].push_back(f);
          files.push_back(f);
        }
      } else if (v.mesh) {
        const fs::path mdir = sdir / "meshes";
        ensure_directory(mdir.string());
        for (const auto& ext : o.formats) {
          const fs::path p = mdir / (v.name + "." + ext);
          meshes.push_back({p.string(), v.mesh.get()});
          jv["files"].push_back(rel(p));
          files.push_back(rel(p));
        }
      }
      if (o.case_files.empty() && o.plots && !d.curve.d_mm.empty()) {
        const fs::path pdir = sdir / "plots";
        ensure_directory(pdir.string());
        const fs::path p = pdir / ("density_" + v.name + ".svg");
        write_svg(p.string(),
                  density_plot(res.cases.size() > 1 ? c.subject : "", v, so.paper.weights, so.region_method));
        jv["files"].push_back(rel(p));
        files.push_back(rel(p));
      }
      js["vertebrae"].push_back(jv);
    }
    srows.push_back({&c, &f});
    summary["subjects"].push_back(js);
  }
  if (o.plots) {
    bool any = false;
    for (const auto& c : res.cases)
      for (const auto& v : c.analysis.vertebrae) any = any || v.status == VertebraStatus::Ok;
    if (any) {
      ensure_directory((out / "plots").string());
      for (std::size_t q = 0; q < criteria.size(); ++q) {
        const fs::path p = out / "plots" / (std::string("th_") + to_string(criteria[q]) + ".svg");
        write_svg(p.string(), th_plot(res, q, to_string(criteria[q]), oo.threshold));
        files.push_back(rel(p));
      }
    }
    bool any_trab = false;
    for (const auto& c : res.cases)
      for (const auto& v : c.analysis.vertebrae)
        any_trab = any_trab || (std::isfinite(v.trabecular.mean) && v.status != VertebraStatus::Failed);
    if (any_trab) {
      ensure_directory((out / "plots").string());
      const fs::path p = out / "plots" / "trabecular.svg";
      write_svg(p.string(), trabecular_plot(res, so.convention));
      files.push_back(rel(p));
    }
    // A data set: the cohort's figures per level (readable for many subjects).
    if (res.cases.size() > 1) {
      if (any)
        for (std::size_t q = 0; q < criteria.size(); ++q) {
          const SvgPlot plot = cohort_th_plot(res, q, to_string(criteria[q]), oo.threshold);
          if (!has_points(plot)) continue;
          const fs::path p = out / "plots" / (std::string("cohort_th_") + to_string(criteria[q]) + ".svg");
          write_svg(p.string(), plot);
          files.push_back(rel(p));
        }
      const SvgPlot plot = cohort_trabecular_plot(res, so.convention, oo.threshold);
      if (any_trab && has_points(plot)) {
        const fs::path p = out / "plots" / "cohort_trabecular.svg";
        write_svg(p.string(), plot);
        files.push_back(rel(p));
      }
    }
  }
  write_meshes(meshes);
  vt.csv(vrows).write((out / "vertebrae.csv").string());
  rt.csv(rrows).write((out / "regions.csv").string());
  st.csv(srows).write((out / "subjects.csv").string());
  for (const char* f : {"vertebrae.csv", "regions.csv", "subjects.csv", "summary.json"}) files.push_back(f);
  summary["files"] = files;
  if (o.provenance) summary["provenance"] = provenance_json(o.provenance());
  write_json((out / "summary.json").string(), summary);
  return files;
}

}  // namespace osteomap::io

// Report of `osteomap spine`: vertebrae.csv, regions.csv, subjects.csv, summary.json, meshes, SVG plots.
#include <cmath>
#include <filesystem>

#include "internal/report_table.h"
#include "osteomap/core/errors.h"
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

SvgPlot density_plot(const std::string& subject, const VertebraAnalysis& v, DensityWeights weights) {
  const auto& d = v.regions.density;
  SvgPlot p;
  p.title = (subject.empty() ? "" : subject + " ") + v.name + ": density of vertex distances from the body centroid";
  p.x_label = "distance from the body centroid (mm)";
  p.y_label = "density (1/mm)";
  SvgSeries f;
  f.name = std::string("density (") + to_string(weights) + " weights, h " + format_number(d.bandwidth_mm, 2) + " mm)";
  f.x = d.curve.d_mm;
  f.y = d.curve.f;
  f.color = "#000000";
  p.series.push_back(f);
  SvgSeries infl;
  infl.name = "inflection points (f'' = 0)";
  infl.style = SvgSeries::Style::Markers;
  infl.color = "#888888";
  infl.width = 3;
  for (const auto& ip : d.inflections) infl.x.push_back(ip.d_mm), infl.y.push_back(ip.f);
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
  if (std::isfinite(d.first_mode_mm)) {
    SvgVLine m;
    m.x = d.first_mode_mm;
    m.dash = "3,3";
    m.color = "#999999";
    p.vlines.push_back(m);
  }
  p.note = "status " + describe_outcome(v.status, v.reason) +
           "; regions: body d < T1 (red), arch T1 <= d < T2 (green), processes d >= T2 (blue); dashed: first mode";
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
        s.x.push_back(v.regions.density.t_mm[std::size_t(k)]);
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
    t.add(std::string("centroid_") + "xyz"[a] + "_mm", [a](const R& r) { return real(r.v().centroid_mm[a], 3); });
  t.add("centroid_in_label", [](const R& r) { return flag(r.v().centroid_in_label); })
      .add("vertices", [](const R& r) { return integer(r.v().surface.vertices); })
      .add("area_mm2", [](const R& r) { return real(r.v().surface.area_mm2, 2); })
      .add("bandwidth_mm", [](const R& r) { return real(r.v().regions.density.bandwidth_mm, 4); })
      .add("inflections", [](const R& r) { return integer((long long)r.v().regions.density.inflections.size()); })
      .add("inflection_points_mm", [](const R& r) {
        std::vector<double> ips;
        for (const auto& ip : r.v().regions.density.inflections) ips.push_back(ip.d_mm);
        return text(join_numbers(ips, 3));
      });
  for (int k = 0; k < 3; ++k)
    t.add("T" + std::to_string(k + 1) + "_mm", [k](const R& r) { return real(r.v().regions.density.t_mm[k], 3); });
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

  std::vector<VertebraRow> vrows;
  std::vector<RegionRow> rrows;
  std::vector<SubjectRow> srows;
  const auto vt = vertebra_table(criteria);
  const auto rt = region_table();
  const auto st = subject_table();

  ojson summary;
  summary["units"] = "world millimetres (NIfTI scanner frame); grey levels as stored in the image (HU for CT)";
  summary["criteria"] = ojson::array();
  for (MapCriterion m : criteria) summary["criteria"].push_back(to_string(m));
  summary["density_weights"] = to_string(so.regions.weights);
  summary["bandwidth"] = to_string(so.regions.density.kde.bandwidth);
  const SpineOutlierOptions& oo = o.options.outliers;
  summary["outlier_rule"] = {{"threshold", oo.threshold},     {"t_floor_mm", oo.t_floor_mm},
                             {"hu_floor", oo.hu_floor},       {"hu_floor_relative", oo.hu_floor_relative},
                             {"min_group", oo.min_group},     {"detrend_min", oo.detrend_min}};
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
      const auto& d = v.regions.density;
      vrows.push_back({&c, j});
      ojson jv = vt.json(vrows.back());
      jv["volume_mm3"] = v.surface.volume_mm3;
      jv["inside_test"] = to_string(v.texture.inside_method);
      jv["first_mode_mm"] = json_number(d.first_mode_mm);
      jv["inflection_points"] = ojson::array();
      for (const auto& ip : d.inflections)
        jv["inflection_points"].push_back({{"d_mm", ip.d_mm}, {"candidate", ip.falling_steepest},
                                           {"prominence", ip.prominence}, {"significant", ip.significant}});
      jv["regions"] = ojson::array();
      for (int k = 0; k < 3; ++k)
        for (const auto& cs : v.region_stats[std::size_t(k)].criteria) {
          rrows.push_back({&c, &v, k, &cs});
          jv["regions"].push_back(rt.json(rrows.back()));
        }
      jv["outlier_within_subject"] = outlier_json(c.within[j]);
      jv["outlier_across_subjects"] = outlier_json(c.dataset[j]);
      jv["files"] = ojson::array();
      if (v.mesh) {
        const fs::path mdir = sdir / "meshes";
        ensure_directory(mdir.string());
        for (const auto& ext : o.formats) {
          const fs::path p = mdir / (v.name + "." + ext);
          write_mesh(p.string(), *v.mesh);
          jv["files"].push_back(rel(p));
          files.push_back(rel(p));
        }
      }
      if (o.plots && !d.curve.d_mm.empty()) {
        const fs::path pdir = sdir / "plots";
        ensure_directory(pdir.string());
        const fs::path p = pdir / ("density_" + v.name + ".svg");
        write_svg(p.string(), density_plot(res.cases.size() > 1 ? c.subject : "", v, so.regions.weights));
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
  }
  vt.csv(vrows).write((out / "vertebrae.csv").string());
  rt.csv(rrows).write((out / "regions.csv").string());
  st.csv(srows).write((out / "subjects.csv").string());
  for (const char* f : {"vertebrae.csv", "regions.csv", "subjects.csv", "summary.json"}) files.push_back(f);
  summary["files"] = files;
  write_json((out / "summary.json").string(), summary);
  return files;
}

}  // namespace osteomap::io

// The `osteomap spine` job: cases → analyse_spine → outliers → tables, meshes, plots, summary.json.
#include "spine_job.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "commands.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/svg_plot.h"
#include "osteomap/io/tables.h"
#include "osteomap/io/verse.h"

namespace osteomap::cli {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

namespace {

constexpr const char* kRegionName[3] = {"body", "arch", "processes"};
constexpr const char* kRegionColor[3] = {"#d62728", "#2ca02c", "#1f77b4"};

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

//! The file at base + one of the NIfTI extensions, or "".
std::string find_nifti(const fs::path& base) {
  for (const char* ext : {".nii.gz", ".nii"}) {
    const fs::path p = base.string() + ext;
    if (fs::is_regular_file(p)) return p.string();
  }
  return {};
}

//! Position along the spine in VerSe ids (C1 = 1 … L6 = 25, T13 between T12 and L1), for any convention.
double spine_level(int label, LabelConvention conv) {
  static const std::map<std::string, double> by_name = [] {
    std::map<std::string, double> m;
    for (int l = 1; l <= 28; ++l)
      if (auto n = label_name(l, LabelConvention::Verse)) m[*n] = l == 28 ? 19.5 : double(l);
    m["S1"] = 26.0;
    return m;
  }();
  if (auto n = label_name(label, conv))
    if (auto it = by_name.find(*n); it != by_name.end()) return it->second;
  return double(label);
}

//! Body centroids (world mm) from a VerSe centroid file, keyed by the mask's labels (matched by name when the
//! mask uses another convention than VerSe's ids).
std::map<int, Vec3> read_centroids(const SpineCaseInput& c, const Grid& grid, const std::string& direction,
                                   LabelConvention conv) {
  std::map<int, Vec3> out;
  if (c.centroids_path.empty()) return out;
  const auto ctd = io::read_verse_centroids(c.centroids_path, grid, direction);
  std::map<std::string, int> mask_label_by_name;
  for (int l = 0; l <= 200; ++l)
    if (auto n = label_name(l, conv); n && is_vertebra(l, conv)) mask_label_by_name[*n] = l;
  for (const auto& e : ctd) {
    int label = e.label;
    if (conv != LabelConvention::Verse) {
      const auto n = label_name(e.label, LabelConvention::Verse);
      const auto it = n ? mask_label_by_name.find(*n) : mask_label_by_name.end();
      if (it == mask_label_by_name.end()) continue;
      label = it->second;
    }
    out[label] = e.world_mm;
  }
  return out;
}

void analyse_case(const SpineJob& job, SpineCaseResult& r) {
  const SpineCaseInput& c = r.input;
  if (c.labels_path.empty()) throw InvalidInput(c.image_path + ": no vertebra mask found for this CT");
  const ImageVolume image = io::read_image(c.image_path);
  const LabelVolume labels = io::read_labels(c.labels_path);
  io::require_same_grid(image.grid, c.image_path, labels.grid, c.labels_path);
  SpineOptions opt = job.spine;
  opt.centroids_mm = read_centroids(c, labels.grid, job.assume_direction, opt.convention);
  progress("spine " + c.subject + ": " + labels.grid.dims_string() + " voxels, " +
           std::to_string(opt.centroids_mm.size()) + " centroids from file");
  try {
    r.analysis = analyse_spine(image, labels, opt);
  } catch (const InvalidInput& e) {
    throw InvalidInput(c.labels_path + ": " + e.what());
  }
}

//! Outlier scores: within each subject (level = position along the spine), and per vertebra name across
//! subjects.
void score_outliers(const SpineJob& job, std::vector<SpineCaseResult>& cases) {
  std::vector<VertebraPairs> within, across;
  std::vector<std::pair<std::size_t, std::size_t>> where;
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const auto& a = cases[i].analysis;
    for (std::size_t j = 0; j < a.vertebrae.size(); ++j) {
      const auto& v = a.vertebrae[j];
      VertebraPairs p;
      p.group = cases[i].input.subject;
      p.level = spine_level(v.label, job.spine.convention);
      const bool ok = v.status == "ok";
      for (int k = 0; k < 3; ++k) p.t_mm[std::size_t(k)] = ok ? v.regions.density.t_mm[std::size_t(k)] : NAN;
      for (std::size_t q = 0; q < a.criteria.size(); ++q) {
        std::array<double, 3> m{NAN, NAN, NAN};
        if (ok)
          for (int k = 0; k < 3; ++k) m[std::size_t(k)] = v.region_stats[std::size_t(k)].criteria[q].mean;
        p.mean_by_criterion.push_back(m);
      }
      within.push_back(p);
      p.group = v.name;
      across.push_back(p);
      where.emplace_back(i, j);
    }
  }
  for (auto& c : cases) {
    c.within.assign(c.analysis.vertebrae.size(), {});
    c.dataset.assign(c.analysis.vertebrae.size(), {});
  }
  if (within.empty()) return;
  SpineOutlierOptions o = job.outliers;
  o.criterion_names.clear();
  for (MapCriterion m : job.spine.map.criteria) o.criterion_names.push_back(to_string(m));
  const auto w = spine_outliers(within, o);
  const auto d = spine_outliers(across, o);
  for (std::size_t n = 0; n < where.size(); ++n) {
    cases[where[n].first].within[where[n].second] = w[n];
    cases[where[n].first].dataset[where[n].second] = d[n];
  }
}

std::string join_numbers(const std::vector<double>& v, int decimals) {
  std::string s;
  for (double x : v) s += (s.empty() ? "" : ";") + io::format_number(x, decimals);
  return s;
}

io::SvgPlot density_plot(const std::string& subject, const VertebraAnalysis& v, DensityWeights weights) {
  const auto& d = v.regions.density;
  io::SvgPlot p;
  p.title = (subject.empty() ? "" : subject + " ") + v.name + ": density of vertex distances from the body centroid";
  p.x_label = "distance from the body centroid (mm)";
  p.y_label = "density (1/mm)";
  io::SvgSeries f;
  f.name = std::string("density (") + to_string(weights) + " weights, h " +
           io::format_number(d.bandwidth_mm, 2) + " mm)";
  f.x = d.curve.d_mm;
  f.y = d.curve.f;
  f.color = "#000000";
  p.series.push_back(f);
  io::SvgSeries infl;
  infl.name = "inflection points (f'' = 0)";
  infl.style = io::SvgSeries::Style::Markers;
  infl.color = "#888888";
  infl.width = 3;
  for (const auto& ip : d.inflections) infl.x.push_back(ip.d_mm), infl.y.push_back(ip.f);
  p.series.push_back(infl);
  for (int k = 0; k < 3; ++k) {
    if (!std::isfinite(d.t_mm[std::size_t(k)])) continue;
    io::SvgVLine l;
    l.x = d.t_mm[std::size_t(k)];
    l.text = "T" + std::to_string(k + 1) + " " + io::format_number(l.x, 1) + " mm";
    l.color = kRegionColor[k];
    l.width = 1.5;
    p.vlines.push_back(l);
  }
  if (std::isfinite(d.first_mode_mm)) {
    io::SvgVLine m;
    m.x = d.first_mode_mm;
    m.dash = "3,3";
    m.color = "#999999";
    p.vlines.push_back(m);
  }
  p.note = "status " + v.status + "; regions: body d < T1 (red), arch T1 <= d < T2 (green), processes d >= T2 (blue); "
           "dashed: first mode";
  return p;
}

io::SvgPlot th_plot(const std::vector<SpineCaseResult>& cases, std::size_t q, const std::string& criterion,
                    double threshold) {
  io::SvgPlot p;
  p.title = "(T_k, mean grey level of region k), " + criterion + " criterion";
  p.x_label = "threshold T_k (mm from the body centroid)";
  p.y_label = "mean grey level of the region (HU for CT)";
  const bool many = cases.size() > 1;
  for (int k = 0; k < 3; ++k) {
    io::SvgSeries s;
    s.name = std::string(kRegionName[k]) + " (T" + std::to_string(k + 1) + ")";
    s.style = io::SvgSeries::Style::Markers;
    s.color = kRegionColor[k];
    s.width = 4;
    for (const auto& c : cases)
      for (std::size_t j = 0; j < c.analysis.vertebrae.size(); ++j) {
        const auto& v = c.analysis.vertebrae[j];
        if (v.status != "ok") continue;
        s.x.push_back(v.regions.density.t_mm[std::size_t(k)]);
        s.y.push_back(v.region_stats[std::size_t(k)].criteria[q].mean);
        s.labels.push_back(many ? c.input.subject + " " + v.name : v.name);
        s.highlight.push_back(j < c.within.size() && c.within[j].outlier);
      }
    p.series.push_back(s);
  }
  p.note = "ringed: outlier vertebra (robust score > " + io::format_number(threshold, 1) +
           " against the other vertebrae of its subject)";
  return p;
}

ojson outlier_json(const VertebraOutlier& o) {
  ojson j;
  j["status"] = o.status;
  j["score"] = std::isfinite(o.score) ? ojson(o.score) : ojson();
  j["outlier"] = o.outlier;
  j["reason"] = o.reason;
  return j;
}

ojson num_or_null(double v) { return std::isfinite(v) ? ojson(v) : ojson(); }

}  // namespace

std::vector<SpineCaseInput> find_verse_cases(const std::string& root) {
  const fs::path raw = fs::path(root) / "rawdata";
  if (!fs::is_directory(raw)) throw InvalidInput(root + ": not a VerSe layout (no rawdata folder)");
  std::vector<SpineCaseInput> out;
  std::vector<fs::path> subjects;
  for (const auto& e : fs::directory_iterator(raw))
    if (e.is_directory() && e.path().filename().string().rfind("sub-", 0) == 0) subjects.push_back(e.path());
  std::sort(subjects.begin(), subjects.end());
  for (const auto& sub : subjects) {
    std::vector<fs::path> cts;
    for (const auto& e : fs::directory_iterator(sub)) {
      const std::string n = e.path().filename().string();
      if (e.is_regular_file() && (ends_with(n, "_ct.nii.gz") || ends_with(n, "_ct.nii"))) cts.push_back(e.path());
    }
    std::sort(cts.begin(), cts.end());
    for (const auto& ct : cts) {
      std::string n = ct.filename().string();
      const std::string prefix = n.substr(0, n.rfind("_ct.nii"));
      const fs::path deriv = fs::path(root) / "derivatives" / sub.filename();
      SpineCaseInput c;
      c.subject = prefix;
      c.image_path = ct.string();
      c.labels_path = find_nifti(deriv / (prefix + "_seg-vert_msk"));
      const fs::path ctd = deriv / (prefix + "_seg-subreg_ctd.json");
      if (fs::is_regular_file(ctd)) c.centroids_path = ctd.string();
      c.out_subdir = prefix;
      out.push_back(c);
    }
  }
  if (out.empty()) throw InvalidInput(root + ": no rawdata/sub-*/*_ct.nii.gz found");
  return out;
}

SpineJobResult run_spine_job(const SpineJob& job) {
  SpineJobResult res;
  res.cases.resize(job.cases.size());
  for (std::size_t i = 0; i < job.cases.size(); ++i) res.cases[i].input = job.cases[i];
  if (res.cases.size() == 1) {
    analyse_case(job, res.cases[0]);  // a bad input throws: nothing is written
  } else {
    tbb::parallel_for(std::size_t(0), res.cases.size(), [&](std::size_t i) {
      try {
        analyse_case(job, res.cases[i]);
      } catch (const std::exception& e) {
        res.cases[i].status = std::string("failed: ") + e.what();
        res.cases[i].analysis = {};
      }
    }, tbb::simple_partitioner());
  }
  for (const auto& c : res.cases) res.failed_cases += c.status != "ok";
  score_outliers(job, res.cases);

  // --- outputs ---
  const fs::path out(job.out_dir);
  io::ensure_directory(job.out_dir);
  auto rel = [&](const fs::path& p) { return fs::relative(p, out).generic_string(); };
  const auto& criteria = job.spine.map.criteria;

  std::vector<std::string> cols{"subject", "label", "name", "status", "centroid_source", "centroid_x_mm",
                                "centroid_y_mm", "centroid_z_mm", "centroid_in_label", "vertices", "area_mm2",
                                "bandwidth_mm", "inflections", "inflection_points_mm", "T1_mm", "T2_mm", "T3_mm"};
  for (int k = 0; k < 3; ++k) {
    cols.push_back(std::string(kRegionName[k]) + "_area_mm2");
    cols.push_back(std::string(kRegionName[k]) + "_vertices");
    for (MapCriterion m : criteria) cols.push_back(std::string(kRegionName[k]) + "_" + to_string(m) + "_mean");
  }
  for (const char* c : {"outlier", "outlier_score", "outlier_reason", "outlier_status", "outlier_dataset",
                        "outlier_dataset_score", "outlier_dataset_status"})
    cols.push_back(c);
  io::CsvTable vt(cols);
  io::CsvTable rt({"subject", "label", "name", "region", "criterion", "area_mm2", "vertices", "valid", "mean",
                   "median", "std"});
  io::CsvTable st({"subject", "status", "image", "labels", "centroids", "vertebrae", "ok", "outliers", "ignored_labels"});
  ojson summary;
  summary["units"] = "world millimetres (NIfTI scanner frame); grey levels as stored in the image (HU for CT)";
  summary["criteria"] = ojson::array();
  for (MapCriterion m : criteria) summary["criteria"].push_back(to_string(m));
  summary["density_weights"] = to_string(job.spine.regions.weights);
  summary["bandwidth"] = to_string(job.spine.regions.density.kde.bandwidth);
  summary["outlier_rule"] = {{"threshold", job.outliers.threshold},
                             {"t_floor_mm", job.outliers.t_floor_mm},
                             {"hu_floor", job.outliers.hu_floor},
                             {"hu_floor_relative", job.outliers.hu_floor_relative},
                             {"min_group", job.outliers.min_group},
                             {"detrend_min", job.outliers.detrend_min}};
  summary["subjects"] = ojson::array();
  for (const auto& c : res.cases) {
    const fs::path sdir = out / c.input.out_subdir;
    ojson js;
    js["subject"] = c.input.subject;
    js["status"] = c.status;
    js["image"] = c.input.image_path;
    js["labels"] = c.input.labels_path;
    js["centroids"] = c.input.centroids_path;
    js["ignored_labels"] = c.analysis.ignored_labels;
    js["vertebrae"] = ojson::array();
    int ok = 0, outliers = 0;
    std::string ignored;
    for (int l : c.analysis.ignored_labels) ignored += (ignored.empty() ? "" : ";") + std::to_string(l);
    for (std::size_t j = 0; j < c.analysis.vertebrae.size(); ++j) {
      const auto& v = c.analysis.vertebrae[j];
      const auto& d = v.regions.density;
      const auto& w = c.within[j];
      const auto& ds = c.dataset[j];
      ok += v.status == "ok";
      outliers += w.outlier;
      std::vector<double> ips;
      for (const auto& ip : d.inflections) ips.push_back(ip.d_mm);
      auto& row = vt.row();
      row.add(c.input.subject)
          .add(v.label)
          .add(v.name)
          .add(v.status)
          .add(v.centroid_source)
          .add(v.centroid_mm[0], 3)
          .add(v.centroid_mm[1], 3)
          .add(v.centroid_mm[2], 3)
          .add(v.centroid_in_label ? 1 : 0)
          .add(static_cast<long long>(v.surface.vertices))
          .add(v.surface.area_mm2, 2)
          .add(d.bandwidth_mm, 4)
          .add(static_cast<long long>(d.inflections.size()))
          .add(join_numbers(ips, 3))
          .add(d.t_mm[0], 3)
          .add(d.t_mm[1], 3)
          .add(d.t_mm[2], 3);
      for (int k = 0; k < 3; ++k) {
        const auto& rs = v.region_stats[std::size_t(k)];
        row.add(rs.area_mm2, 2).add(static_cast<long long>(rs.vertices));
        for (std::size_t q = 0; q < criteria.size(); ++q)
          row.add(q < rs.criteria.size() ? rs.criteria[q].mean : NAN, 2);
      }
      row.add(w.outlier ? 1 : 0).add(w.score, 3).add(w.reason).add(w.status).add(ds.outlier ? 1 : 0).add(ds.score, 3).add(ds.status);

      ojson jv;
      jv["label"] = v.label;
      jv["name"] = v.name;
      jv["status"] = v.status;
      jv["centroid_source"] = v.centroid_source;
      jv["centroid_mm"] = {v.centroid_mm[0], v.centroid_mm[1], v.centroid_mm[2]};
      jv["centroid_in_label"] = v.centroid_in_label;
      jv["vertices"] = v.surface.vertices;
      jv["area_mm2"] = v.surface.area_mm2;
      jv["volume_mm3"] = v.surface.volume_mm3;
      jv["inside_test"] = to_string(v.texture.inside_method);
      jv["bandwidth_mm"] = d.bandwidth_mm;
      jv["first_mode_mm"] = num_or_null(d.first_mode_mm);
      jv["inflection_points"] = ojson::array();
      for (const auto& ip : d.inflections)
        jv["inflection_points"].push_back({{"d_mm", ip.d_mm}, {"candidate", ip.falling_steepest},
                                           {"prominence", ip.prominence}, {"significant", ip.significant}});
      jv["T_mm"] = {num_or_null(d.t_mm[0]), num_or_null(d.t_mm[1]), num_or_null(d.t_mm[2])};
      jv["regions"] = ojson::array();
      for (int k = 0; k < 3; ++k) {
        const auto& rs = v.region_stats[std::size_t(k)];
        ojson jr;
        jr["region"] = kRegionName[k];
        jr["area_mm2"] = rs.area_mm2;
        jr["vertices"] = rs.vertices;
        for (const auto& cs : rs.criteria) {
          jr[to_string(cs.criterion)] = {{"valid", cs.valid}, {"mean", num_or_null(cs.mean)},
                                         {"median", num_or_null(cs.median)}, {"std", num_or_null(cs.std)}};
          rt.row()
              .add(c.input.subject)
              .add(v.label)
              .add(v.name)
              .add(kRegionName[k])
              .add(to_string(cs.criterion))
              .add(rs.area_mm2, 2)
              .add(static_cast<long long>(rs.vertices))
              .add(static_cast<long long>(cs.valid))
              .add(cs.mean, 2)
              .add(cs.median, 2)
              .add(cs.std, 2);
        }
        jv["regions"].push_back(jr);
      }
      jv["outlier_within_subject"] = outlier_json(w);
      jv["outlier_across_subjects"] = outlier_json(ds);
      jv["files"] = ojson::array();
      if (v.mesh) {
        const fs::path mdir = sdir / "meshes";
        io::ensure_directory(mdir.string());
        for (const auto& ext : job.formats) {
          const fs::path f = mdir / (v.name + "." + ext);
          io::write_mesh(f.string(), *v.mesh);
          jv["files"].push_back(rel(f));
          res.files.push_back(rel(f));
        }
      }
      if (job.plots && !d.curve.d_mm.empty()) {
        const fs::path pdir = sdir / "plots";
        io::ensure_directory(pdir.string());
        const fs::path f = pdir / ("density_" + v.name + ".svg");
        io::write_svg(f.string(), density_plot(res.cases.size() > 1 ? c.input.subject : "", v, job.spine.regions.weights));
        jv["files"].push_back(rel(f));
        res.files.push_back(rel(f));
      }
      js["vertebrae"].push_back(jv);
    }
    st.row()
        .add(c.input.subject)
        .add(c.status)
        .add(c.input.image_path)
        .add(c.input.labels_path)
        .add(c.input.centroids_path)
        .add(static_cast<long long>(c.analysis.vertebrae.size()))
        .add(ok)
        .add(outliers)
        .add(ignored);
    summary["subjects"].push_back(js);
  }
  if (job.plots) {
    bool any = false;
    for (const auto& c : res.cases)
      for (const auto& v : c.analysis.vertebrae) any = any || v.status == "ok";
    if (any) {
      io::ensure_directory((out / "plots").string());
      for (std::size_t q = 0; q < criteria.size(); ++q) {
        const fs::path f = out / "plots" / (std::string("th_") + to_string(criteria[q]) + ".svg");
        io::write_svg(f.string(), th_plot(res.cases, q, to_string(criteria[q]), job.outliers.threshold));
        res.files.push_back(rel(f));
      }
    }
  }
  vt.write((out / "vertebrae.csv").string());
  rt.write((out / "regions.csv").string());
  st.write((out / "subjects.csv").string());
  for (const char* f : {"vertebrae.csv", "regions.csv", "subjects.csv", "summary.json"}) res.files.push_back(f);
  summary["files"] = res.files;
  const std::string text = summary.dump(2) + "\n";
  io::write_file_atomically((out / "summary.json").string(), [&](std::ostream& os) { os << text; });
  return res;
}

}  // namespace osteomap::cli

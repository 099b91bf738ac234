// `osteomap robustness`: files (or the spine phantom) → run_robustness → tables, summary.json, meshes, plots.
#include "osteomap/io/robustness_job.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <set>
#include <tuple>

#include "internal/provenance_json.h"
#include "internal/report_table.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/core/statistics.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/jobs.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/output_folder.h"
#include "osteomap/io/svg_plot.h"

namespace osteomap::io {

namespace fs = std::filesystem;
using namespace internal;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

const char* kColors[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd",
                         "#ff7f0e", "#8c564b", "#e377c2", "#17becf"};

struct LongRow {
  const std::string* dataset;
  const RobustnessRow* row;
};

ReportTable<LongRow> long_table() {
  ReportTable<LongRow> t;
  t.add("dataset", [](const LongRow& r) { return text(*r.dataset); })
      .add("model", [](const LongRow& r) { return text(r.row->model); })
      .add("level", [](const LongRow& r) { return real(r.row->level, 4); })
      .add("strength_vox", [](const LongRow& r) { return real(r.row->strength_vox, 4); })
      .add("strength_mm", [](const LongRow& r) { return real(r.row->strength_mm, 4); })
      .add("seed", [](const LongRow& r) { return integer((long long)r.row->seed); })
      .add("inside", [](const LongRow& r) { return text(r.row->inside); })
      .add("label", [](const LongRow& r) { return integer(r.row->label); })
      .add("bone", [](const LongRow& r) { return text(r.row->bone); })
      .add("criterion", [](const LongRow& r) { return text(r.row->criterion); })
      .add("metric", [](const LongRow& r) { return text(r.row->metric); })
      .add("value", [](const LongRow& r) { return real(r.row->value, 6); });
  return t;
}

// --- foreign meshes: a soup as the file a user would bring
// --------------------------------------------------

void put_bytes(std::string& out, const void* p, std::size_t n) {
  out.append(static_cast<const char*>(p), n);
}

//! Binary little-endian PLY: double coordinates, int32 corner indices, tagged SPACE=RAS.
std::string soup_ply_bytes(const TriangleSoup& soup) {
  std::string out =
      "ply\nformat binary_little_endian 1.0\ncomment osteomap robustness foreign mesh SPACE=RAS\n";
  out += "element vertex " + std::to_string(soup.points.size()) +
         "\nproperty double x\nproperty double y\nproperty double z\n";
  out += "element face " + std::to_string(soup.triangles.size()) +
         "\nproperty list uchar int vertex_indices\nend_header\n";
  for (const Vec3& p : soup.points)
    for (int d = 0; d < 3; ++d) {
      const double x = p[d];
      put_bytes(out, &x, 8);
    }
  for (const auto& t : soup.triangles) {
    const unsigned char n = 3;
    put_bytes(out, &n, 1);
    for (std::int64_t i : t) {
      const std::int32_t k = std::int32_t(i);
      put_bytes(out, &k, 4);
    }
  }
  return out;
}

//! Binary STL: float32 corners and facet normals, no connectivity, SPACE=RAS in the 80-byte header.
std::string soup_stl_bytes(const TriangleSoup& soup) {
  std::string out(80, ' ');
  const char* header = "osteomap robustness foreign mesh SPACE=RAS";
  std::memcpy(&out[0], header, std::strlen(header));
  const std::uint32_t n = std::uint32_t(soup.triangles.size());
  put_bytes(out, &n, 4);
  for (const auto& t : soup.triangles) {
    const Vec3 &a = soup.points[std::size_t(t[0])], &b = soup.points[std::size_t(t[1])],
               &c = soup.points[std::size_t(t[2])];
    Vec3 nrm = (b - a).cross(c - a);
    if (nrm.norm() > 0) nrm.normalize();
    for (const Vec3* v : std::array<const Vec3*, 4>{&nrm, &a, &b, &c})
      for (int d = 0; d < 3; ++d) {
        const float x = float((*v)[d]);
        put_bytes(out, &x, 4);
      }
    const std::uint16_t attr = 0;
    put_bytes(out, &attr, 2);
  }
  return out;
}

double median_of(std::vector<double> v) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
  return osteomap::median(std::move(v));  // NaN when empty
}

//! summary.csv: medians over bones and seeds per (model, level, inside, criterion).
struct SummaryRow {
  std::string model, inside, criterion;
  double level = 0.0, strength_mm = 0.0;
  std::map<std::string, double> values;  //!< metric → median (or count for *_count)
};

const std::vector<std::string>& summary_metrics(bool spine) {
  static const std::vector<std::string> base{
      "dice",          "hausdorff_mm",     "dhu_median",          "dhu_p95",
      "bias_mean",     "missing_fraction", "boundary_offset_vox", "lost_count",
      "refused_count", "flagged_count"};
  static const std::vector<std::string> with_spine{"dice",
                                                   "hausdorff_mm",
                                                   "dhu_median",
                                                   "dhu_p95",
                                                   "bias_mean",
                                                   "missing_fraction",
                                                   "boundary_offset_vox",
                                                   "lost_count",
                                                   "refused_count",
                                                   "flagged_count",
                                                   "reference_agreement",
                                                   "abs_t1_delta_mm",
                                                   "abs_t2_delta_mm",
                                                   "abs_t3_delta_mm",
                                                   "slip_count",
                                                   "region_agreement",
                                                   "trabecular_bias",
                                                   "status_changed_count"};
  return spine ? with_spine : base;
}

std::vector<SummaryRow> summarise(const RobustnessResult& r, const std::vector<std::string>& criteria) {
  // Key: model, level, inside → per metric samples; per-criterion metrics keyed by criterion too.
  using Key = std::tuple<std::string, double, std::string, std::string>;
  std::map<Key, std::map<std::string, std::vector<double>>> samples;
  std::map<Key, double> strength;
  std::vector<Key> order;
  auto touch = [&](const Key& k, double s) {
    if (!samples.count(k)) {
      order.push_back(k);
      samples[k];
      strength[k] = s;
    }
  };
  for (const RobustnessRow& row : r.rows) {
    if (row.model == "clean") continue;
    const bool per_criterion = !row.criterion.empty();
    for (const std::string& c : criteria) {
      if (per_criterion && row.criterion != c) continue;
      const Key k{row.model, row.level, row.inside, c};
      touch(k, row.strength_mm);
      auto& m = samples[k];
      const std::string& name = row.metric;
      if (name == "lost")
        m["lost_count"].push_back(row.value);
      else if (name == "refused")
        m["refused_count"].push_back(row.value);
      else if (name == "new_warnings")
        m["flagged_count"].push_back(row.value > 0 ? 1.0 : 0.0);
      else if (name == "status_changed")
        m["status_changed_count"].push_back(row.value);
      else if (name == "t1_slip" || name == "t2_slip" || name == "t3_slip")
        m["slip_count"].push_back(row.value);
      else if (name == "t1_delta_mm" || name == "t2_delta_mm" || name == "t3_delta_mm")
        m["abs_" + name].push_back(std::abs(row.value));
      else
        m[name].push_back(row.value);
    }
  }
  std::vector<SummaryRow> out;
  for (const Key& k : order) {
    SummaryRow s;
    std::tie(s.model, s.level, s.inside, s.criterion) = k;
    s.strength_mm = strength[k];
    for (auto& [name, v] : samples[k]) {
      if (name.size() > 6 && name.compare(name.size() - 6, 6, "_count") == 0) {
        double n = 0;
        for (double x : v)
          if (std::isfinite(x)) n += x;
        s.values[name] = n;
      } else {
        s.values[name] = median_of(v);
      }
    }
    out.push_back(std::move(s));
  }
  return out;
}

ReportTable<SummaryRow> summary_table(bool spine) {
  ReportTable<SummaryRow> t;
  t.add("model", [](const SummaryRow& r) { return text(r.model); })
      .add("level", [](const SummaryRow& r) { return real(r.level, 4); })
      .add("strength_mm", [](const SummaryRow& r) { return real(r.strength_mm, 4); })
      .add("inside", [](const SummaryRow& r) { return text(r.inside); })
      .add("criterion", [](const SummaryRow& r) { return text(r.criterion); });
  for (const std::string& m : summary_metrics(spine))
    t.add(m, [m](const SummaryRow& r) {
      const auto it = r.values.find(m);
      return real(it == r.values.end() ? kNaN : it->second, 4);
    });
  return t;
}

std::string level_text(double level) {
  return format_number(level, 3);
}

std::string run_stem(const RobustnessRun& run) {
  if (run.model == "clean") return "clean";
  return run.model + "_" + level_text(run.level) + "_s" + std::to_string(run.seed) + "_" +
         to_string(run.inside);
}

std::vector<std::string> write_plots(const std::string& dir, const RobustnessResult& r,
                                     const std::vector<SummaryRow>& summary, const RobustnessOptions& o) {
  std::vector<std::string> files;
  const fs::path pdir = fs::path(dir) / "plots";
  ensure_directory(pdir.string());
  std::vector<std::string> models;
  for (const auto& s : summary)
    if (std::find(models.begin(), models.end(), s.model) == models.end()) models.push_back(s.model);
  for (const std::string& model : models) {
    for (const char* metric : {"dhu_p95", "bias_mean"}) {
      SvgPlot p;
      const bool bias = std::string(metric) == "bias_mean";
      p.title =
          model + (bias ? ": signed bias of the bone mean" : ": |ΔHU| p95 per vertex (surface vertices)");
      p.x_label = "level (" + model + ")";
      p.y_label = bias ? "noisy − clean bone mean (median over bones)" : "|ΔHU| p95 (median over bones)";
      int ci = 0;
      for (MapCriterion c : o.criteria)
        for (InsideMethod in : o.inside_methods) {
          SvgSeries s;
          s.name = std::string(to_string(c)) +
                   (o.inside_methods.size() > 1 ? std::string(" / ") + to_string(in) : "");
          s.color = kColors[ci++ % 8];
          for (const auto& row : summary)
            if (row.model == model && row.criterion == to_string(c) && row.inside == to_string(in)) {
              s.x.push_back(row.level);
              const auto it = row.values.find(metric);
              s.y.push_back(it == row.values.end() ? kNaN : it->second);
            }
          p.series.push_back(std::move(s));
        }
      const std::string file = "plots/" + model + "_" + metric + ".svg";
      try {
        write_svg((fs::path(dir) / file).string(), p);
        files.push_back(file);
      } catch (const InvalidInput&) {
        // nothing finite to plot (e.g. every bone lost): no plot
      }
    }
  }
  // Per kept run: ΔHU histogram; on the spine ΔT per vertebra and densities.
  for (const RobustnessRun& run : r.runs) {
    if (run.bones.empty()) continue;
    const std::string stem = run_stem(run);
    {
      SvgPlot p;
      p.title = stem + ": histogram of ΔHU (noisy − clean) over every bone's vertices";
      p.x_label = "ΔHU (grey level, noisy − clean)";
      p.y_label = "vertices per bin";
      int ci = 0;
      for (MapCriterion c : o.criteria) {
        std::vector<double> v;
        for (const auto& b : run.bones) {
          if (!b.mesh) continue;
          const auto pm =
              b.mesh->property_map<VertexIndex, float>(std::string(prop::hu_delta_prefix) + to_string(c));
          if (!pm.second) continue;
          for (VertexIndex vi : b.mesh->vertices())
            if (std::isfinite(pm.first[vi])) v.push_back(pm.first[vi]);
        }
        if (v.empty()) continue;
        const double lo = *std::min_element(v.begin(), v.end()), hi = *std::max_element(v.begin(), v.end());
        const int bins = 60;
        const double w = hi > lo ? (hi - lo) / bins : 1.0;
        std::vector<double> count(bins, 0.0);
        for (double x : v) count[std::size_t(std::min(bins - 1, int((x - lo) / w)))] += 1;
        SvgSeries s;
        s.name = to_string(c);
        s.color = kColors[ci++ % 8];
        for (int i = 0; i < bins; ++i) {
          s.x.push_back(lo + (i + 0.5) * w);
          s.y.push_back(count[std::size_t(i)]);
        }
        p.series.push_back(std::move(s));
      }
      if (!p.series.empty()) {
        const std::string file = "plots/" + stem + "_dhu_hist.svg";
        write_svg((fs::path(dir) / file).string(), p);
        files.push_back(file);
      }
    }
    if (!r.spine) continue;
    {
      SvgPlot p;
      p.title = stem + ": threshold change per vertebra (noisy − clean)";
      p.x_label = "vertebra label";
      p.y_label = "ΔT (mm)";
      for (int k = 0; k < 3; ++k) {
        SvgSeries s;
        s.name = "ΔT" + std::to_string(k + 1);
        s.style = SvgSeries::Style::Markers;
        s.width = 4;
        s.color = kColors[k];
        for (const RobustnessRow& row : r.rows)
          if (row.model == run.model && row.level == run.level && row.seed == run.seed &&
              row.inside == to_string(run.inside) &&
              row.metric == "t" + std::to_string(k + 1) + "_delta_mm") {
            s.x.push_back(row.label);
            s.y.push_back(row.value);
            s.labels.push_back(k == 0 ? row.bone : "");
          }
        p.series.push_back(std::move(s));
      }
      try {
        const std::string file = "plots/" + stem + "_dt.svg";
        write_svg((fs::path(dir) / file).string(), p);
        files.push_back(file);
      } catch (const InvalidInput&) {
      }
    }
    for (const RobustnessBone& b : run.bones) {
      if (!b.has_density) continue;
      const auto clean = std::find_if(r.clean.bones.begin(), r.clean.bones.end(),
                                      [&](const RobustnessBone& c) { return c.label == b.label; });
      if (clean == r.clean.bones.end() || !clean->has_density) continue;
      SvgPlot p;
      const std::string bone = label_stem(b.label, o.convention);
      p.title = stem + ": " + bone + " density of distances to the body centroid";
      p.x_label = "distance from the body centroid (mm)";
      p.y_label = "density (1/mm)";
      for (int which = 0; which < 2; ++which) {
        const PaperThresholds& d = which == 0 ? clean->density : b.density;
        SvgSeries s;
        s.name = which == 0 ? "clean" : "noisy";
        s.color = kColors[which];
        s.dash = which == 0 ? "" : "5,3";
        const std::size_t n = d.curve.d_mm.size();
        const std::size_t step = std::max<std::size_t>(1, n / 800);
        for (std::size_t i = 0; i < n; i += step) {
          s.x.push_back(d.curve.d_mm[i]);
          s.y.push_back(d.curve.f[i]);
        }
        p.series.push_back(std::move(s));
        for (int k = 0; k < 3; ++k)
          if (std::isfinite(d.t_mm[std::size_t(k)])) {
            SvgVLine v;
            v.x = d.t_mm[std::size_t(k)];
            v.text = (which == 0 ? "T" : "T'") + std::to_string(k + 1);
            v.color = kColors[which];
            v.dash = which == 0 ? "" : "5,3";
            p.vlines.push_back(v);
          }
      }
      p.note = "T: clean thresholds (solid), T': noisy (dashed)";
      try {
        const std::string file = "plots/" + stem + "_density_" + bone + ".svg";
        write_svg((fs::path(dir) / file).string(), p);
        files.push_back(file);
      } catch (const InvalidInput&) {
      }
    }
  }
  return files;
}

std::vector<std::string> write_run_meshes(const std::string& dir, const RobustnessResult& r,
                                          const RobustnessOptions& o,
                                          const std::vector<std::string>& formats) {
  std::vector<std::string> files;
  if (formats.empty()) return files;
  ensure_directory((fs::path(dir) / "meshes").string());
  std::vector<MeshFile> meshes;
  auto add_run = [&](const RobustnessRun& run) {
    for (const RobustnessBone& b : run.bones) {
      if (!b.mesh) continue;
      for (const std::string& ext : formats) {
        const std::string file =
            "meshes/" + run_stem(run) + "_" + label_stem(b.label, o.convention) + "." + ext;
        meshes.push_back({(fs::path(dir) / file).string(), b.mesh.get()});
        files.push_back(file);
      }
    }
  };
  add_run(r.clean);
  for (const RobustnessRun& run : r.runs) add_run(run);
  write_meshes(meshes);  // several at once (mesh_io.h)
  return files;
}

ojson options_json(const RobustnessOptions& o) {
  ojson sweeps = ojson::array();
  for (const NoiseSweep& s : o.sweeps)
    sweeps.push_back({{"model", to_string(s.model)}, {"levels", s.levels}});
  ojson criteria = ojson::array(), inside = ojson::array();
  for (MapCriterion c : o.criteria) criteria.push_back(to_string(c));
  for (InsideMethod m : o.inside_methods) inside.push_back(to_string(m));
  ojson defects = ojson::array();
  for (const MeshDefectSweep& s : o.mesh_defects)
    defects.push_back({{"defect", to_string(s.defect)}, {"levels", s.levels}});
  ojson reference = nullptr;
  if (o.reference)
    reference = {{"body", o.reference_values[0]},
                 {"arch", o.reference_values[1]},
                 {"processes", o.reference_values[2]}};
  return {{"sweeps", sweeps},
          {"mesh_defects", defects},
          {"reference_values", reference},
          {"seeds", o.seeds},
          {"criteria", criteria},
          {"inside", inside},
          {"convention", to_string(o.convention)},
          {"labels", o.labels},
          {"noise",
           {{"blob_radius_vox", o.noise.blob_radius_vox},
            {"shell_vox", o.noise.shell_vox},
            {"wavelength_mm", o.noise.wavelength_mm},
            {"field_modes", o.noise.field_modes}}},
          {"extract",
           {{"smoothing_sigma_vox", o.extract.smoothing_sigma_vox},
            {"clamp_margin", o.extract.clamp_margin},
            {"preserve_volume", o.extract.preserve_volume},
            {"relax_iterations", o.extract.relax_iterations}}},
          {"search_radius_mm", o.map.search_radius_mm},
          {"keep_meshes", to_string(o.keep_meshes)}};
}

}  // namespace

MeshTransport map_mesh_transport() {
  return [](const TriangleSoup& soup, MeshDefect defect, const ImageVolume& image,
            const MapTextureOptions& map) {
    const bool stl = defect == MeshDefect::Stl;
    const std::string name = std::string(to_string(defect)) + (stl ? ".stl" : ".ply");
    const std::string bytes = stl ? soup_stl_bytes(soup) : soup_ply_bytes(soup);
    MeshFileMapping m = map_mesh_file(name, image, map, &bytes);
    ForeignMapping out;
    out.mesh = m.surface.mesh;
    out.texture = std::move(m.surface.texture);
    out.warnings = std::move(m.warnings);
    return out;
  };
}

RobustnessJobResult run_robustness_job(const RobustnessJob& job) {
  RunRecorder rec("robustness", job.invocation);  // summary.json's provenance (jobs.h)
  for (const auto& [k, v] : std::vector<std::pair<std::string, std::string>>{
           {"image_path", job.image_path},
           {"labels_path", job.labels_path},
           {"dataset", job.dataset},
           {"phantom_spine", job.phantom_spine ? "true" : "false"},
           {"out_dir", job.out_dir}})
    rec.job_field(k, v);
  rec.stage(job.phantom_spine ? "phantom" : "read");
  RobustnessJobResult out;
  ImageVolume image;
  LabelVolume labels;
  RobustnessOptions o = job.options;
  std::vector<std::string> inputs;
  std::string detect_warning;
  if (!o.mesh_defects.empty() && !o.mesh_transport) o.mesh_transport = map_mesh_transport();
  validate_robustness_options(o);  // before reading or generating anything
  if (job.phantom_spine && !job.reference_path.empty())
    throw InvalidOption("the phantom has no reference subregion mask", "reference");
  if (job.phantom_spine) {
    if (!job.image_path.empty() || !job.labels_path.empty())
      throw InvalidOption("give either the phantom or --image and --labels, not both", "phantom");
    SpinePhantomOptions po;
    po.seed = job.phantom_seed;
    SpinePhantom ph = make_spine_phantom(po);
    image = std::move(ph.ct);
    labels = std::move(ph.labels);
    if (job.detect_convention || o.convention == LabelConvention::None) o.convention = LabelConvention::Verse;
    out.dataset = job.dataset.empty() ? "phantom_spine" : job.dataset;
  } else {
    if (job.image_path.empty() || job.labels_path.empty())
      throw InvalidOption("give --image and --labels (or the spine phantom)", "image");
    labels = read_label_mask(job.labels_path);
    image = read_image_normalised(job.image_path, job.normalize);
    if (!image.grid.same_as(labels.grid))
      throw InvalidInput(job.labels_path + ": not on the image's grid (" + job.image_path +
                         "): " + image.grid.describe_difference(labels.grid));
    const std::vector<int> present = labels_present(labels);
    const std::map<int, LabelBox> boxes = label_boxes(labels);
    if (job.detect_convention) {
      // The conventions that fit the mask itself (names, cranio-caudal order, one vertebra per label): a
      // total_mr mask is total_mr, not totalseg whose C2-C5 its back muscles would be.
      const std::vector<LabelConvention> fit = spine_conventions_that_fit(boxes, labels.grid);
      o.convention = fit.size() == 1 ? fit.front() : LabelConvention::None;
      if (fit.size() > 1) {
        std::string names;
        for (LabelConvention c : fit) names += std::string(names.empty() ? "" : ", ") + to_string(c);
        detect_warning = job.labels_path + ": the labels fit several spine conventions (" + names +
                         "): compared as plain bones; give --convention for the spine analysis";
      }
    }
    const bool merged = std::any_of(present.begin(), present.end(),
                                    [&](int l) { return is_merged_vertebrae(l, o.convention); });
    if (merged) {
      // Nothing per vertebra to compare: the mask's bones are benchmarked as they are (robustness's rows are
      // per bone), and the reader is told why there are no vertebra rows.
      detect_warning =
          job.labels_path + ": every vertebra is one label under --convention " + to_string(o.convention) +
          " (19): compared as plain bones; per-vertebra rows need a mask with one label per level";
    } else if (o.convention == LabelConvention::Verse || o.convention == LabelConvention::TotalSeg ||
               o.convention == LabelConvention::TotalMr) {
      try {
        require_spine_mask(boxes, labels.grid, o.convention);
      } catch (const InvalidInput& e) {
        e.reraise_within(job.labels_path);
      }
    }
    inputs = {job.image_path, job.labels_path};
    if (!job.reference_path.empty()) {
      auto reference = std::make_shared<LabelVolume>(read_label_mask(job.reference_path));
      if (!reference->grid.same_as(labels.grid))
        throw InvalidInput(job.reference_path + ": not on the mask's grid (" + job.labels_path +
                           "): " + labels.grid.describe_difference(reference->grid));
      o.reference = std::move(reference);
      inputs.push_back(job.reference_path);
    }
    out.dataset = job.dataset.empty() ? fs::path(job.labels_path).filename().string() : job.dataset;
    for (const char* ext : {".nii.gz", ".nii"}) {
      const std::string e = ext;
      if (job.dataset.empty() && out.dataset.size() > e.size() &&
          out.dataset.compare(out.dataset.size() - e.size(), e.size(), e) == 0) {
        out.dataset.resize(out.dataset.size() - e.size());
        break;
      }
    }
  }
  if (job.progress)
    job.progress("robustness " + out.dataset + ": " + labels.grid.dims_string() + " voxels, " +
                 std::to_string(o.sweeps.size()) + " noise models");
  rec.hash_inputs({{"image", job.image_path}, {"labels", job.labels_path}});
  rec.stage("benchmark");
  if (job.progress) o.progress = [&job](const std::string& line) { job.progress("robustness " + line); };
  out.result = run_robustness(image, labels, o);
  rec.stage("write");
  if (!detect_warning.empty()) out.result.warnings.insert(out.result.warnings.begin(), detect_warning);

  OutputFolder folder(job.out_dir, inputs);
  const std::string dir = folder.path();
  std::vector<std::string>& files = out.files;
  std::vector<LongRow> rows;
  rows.reserve(out.result.rows.size());
  for (const RobustnessRow& r : out.result.rows) rows.push_back({&out.dataset, &r});
  long_table().csv(rows).write((fs::path(dir) / "robustness.csv").string());
  files.push_back("robustness.csv");
  std::vector<std::string> criteria;
  for (MapCriterion c : o.criteria) criteria.push_back(to_string(c));
  const std::vector<SummaryRow> summary = summarise(out.result, criteria);
  const auto st = summary_table(out.result.spine);
  st.csv(summary).write((fs::path(dir) / "summary.csv").string());
  files.push_back("summary.csv");
  for (auto& f : write_run_meshes(dir, out.result, o, job.formats)) files.push_back(f);
  if (job.plots)
    for (auto& f : write_plots(dir, out.result, summary, o)) files.push_back(f);

  ojson s = ojson::object();
  s["units"] = "world millimetres (NIfTI scanner frame); grey levels as stored in the image (HU for CT)";
  s["dataset"] = out.dataset;
  s["inputs"] = {{"image", job.image_path},          {"labels", job.labels_path},
                 {"reference", job.reference_path},  {"phantom", job.phantom_spine ? "spine" : ""},
                 {"phantom_seed", job.phantom_seed}, {"normalize", job.normalize}};
  s["options"] = options_json(o);
  s["spine"] = out.result.spine;
  s["warnings"] = out.result.warnings;
  ojson runs = ojson::array();
  for (const RobustnessRun& r : out.result.runs)
    runs.push_back({{"model", r.model},
                    {"level", r.level},
                    {"seed", r.seed},
                    {"inside", to_string(r.inside)},
                    {"strength_vox", r.strength_vox},
                    {"strength_mm", r.strength_mm},
                    {"voxels_changed", r.voxels_changed},
                    {"notes", r.notes}});
  s["runs"] = runs;
  s["summary"] = ojson::array();
  for (const SummaryRow& r : summary) s["summary"].push_back(st.json(r));
  files.push_back("summary.json");
  s["files"] = files;
  s["provenance"] = provenance_json(out.provenance = rec.snapshot());
  write_json((fs::path(dir) / "summary.json").string(), s);
  folder.commit();
  return out;
}

}  // namespace osteomap::io

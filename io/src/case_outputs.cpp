// The data-set step over single-case spine outputs: summary.json / failed.json read back, outliers scored
// across subjects, the data-set report written by write_spine_report.
#include "osteomap/io/case_outputs.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "internal/report_table.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/labels.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/output_folder.h"

namespace osteomap::io {

namespace fs = std::filesystem;
using internal::ojson;

namespace {

ojson read_json_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw IoError("cannot open", p.string());
  std::stringstream ss;
  ss << in.rdbuf();
  try {
    return ojson::parse(ss.str());
  } catch (const ojson::exception& e) {
    throw IoError(std::string("not valid JSON (") + e.what() + ")", p.string());
  }
}

//! Reads fields of one JSON object, naming the file and the field when one is missing or of another type.
struct Fields {
  const ojson& j;
  std::string where;

  const ojson& at(const std::string& key) const {
    const auto it = j.find(key);
    if (it == j.end())
      throw InvalidInput("no field '" + key + "' (not written by this osteomap's spine?)", where);
    return *it;
  }
  double num(const std::string& key) const {  // null = NaN (json_number)
    const ojson& v = at(key);
    if (v.is_null()) return NAN;
    if (!v.is_number()) throw InvalidInput("field '" + key + "' is not a number", where);
    return v.get<double>();
  }
  long long integer(const std::string& key) const {
    const ojson& v = at(key);
    if (!v.is_number_integer()) throw InvalidInput("field '" + key + "' is not an integer", where);
    return v.get<long long>();
  }
  std::string str(const std::string& key) const {
    const ojson& v = at(key);
    if (!v.is_string()) throw InvalidInput("field '" + key + "' is not text", where);
    return v.get<std::string>();
  }
  bool flag(const std::string& key) const {
    const ojson& v = at(key);
    if (!v.is_boolean()) throw InvalidInput("field '" + key + "' is not true/false", where);
    return v.get<bool>();
  }
  std::vector<double> numbers(const std::string& key) const {
    std::vector<double> out;
    for (const auto& v : at(key)) out.push_back(v.is_null() ? NAN : v.get<double>());
    return out;
  }
};

//! The inverse of describe_outcome: "name" or "name: reason".
template <class E>
void parse_outcome(const std::string& text, E& status, std::string& reason, const std::string& where) {
  for (const auto& n : EnumNames<E>::names) {
    const std::string name = n.name;
    if (text == name) {
      status = n.value, reason.clear();
      return;
    }
    if (text.rfind(name + ": ", 0) == 0) {
      status = n.value, reason = text.substr(name.size() + 2);
      return;
    }
  }
  throw InvalidInput("unknown " + std::string(EnumNames<E>::what) + " '" + text + "'", where);
}

template <class E>
E parse_named(const std::string& text, const std::string& where) {
  try {
    return parse_enum<E>(text);
  } catch (const InvalidOption& e) {
    throw InvalidInput(e.message(), where);
  }
}

std::vector<std::string> split(const std::string& s, const std::string& sep) {
  std::vector<std::string> out;
  if (s.empty()) return out;
  std::size_t pos = 0;
  for (;;) {
    const std::size_t next = s.find(sep, pos);
    out.push_back(s.substr(pos, next == std::string::npos ? std::string::npos : next - pos));
    if (next == std::string::npos) break;
    pos = next + sep.size();
  }
  return out;
}

constexpr const char* kRegionName[3] = {"body", "arch", "processes"};

VertebraAnalysis read_vertebra(const ojson& jv, const SpineAnalysis& a,
                               const std::vector<std::string>& warnings, const std::string& subject,
                               const std::string& where) {
  const Fields f{jv, where};
  VertebraAnalysis v;
  v.label = int(f.integer("label"));
  v.name = f.str("name");
  const Fields fv{jv, where + ": " + v.name};
  parse_outcome(fv.str("status"), v.status, v.reason, fv.where);
  v.centroid_source = parse_enum<CentroidSource>(fv.str("centroid_source"));
  v.centroid_mm = Vec3(fv.num("centroid_x_mm"), fv.num("centroid_y_mm"), fv.num("centroid_z_mm"));
  v.centroid_in_label = fv.flag("centroid_in_label");
  v.surface.vertices = fv.integer("vertices");
  v.surface.area_mm2 = fv.num("area_mm2");
  v.surface.volume_mm3 = fv.num("volume_mm3");
  v.border_axes = split(fv.str("truncated_at"), ", ");
  const std::string prefix = subject + " " + v.name + ": ";
  for (const auto& w : warnings)
    if (w.rfind(prefix, 0) == 0) v.warnings.push_back(w.substr(prefix.size()));
  const std::string inside =
      fv.str("inside_test");  // "none": no texture (failed), or no criterion needed one
  v.texture.inside_method = inside == "none" ? InsideMethod::None : parse_inside_method(inside);
  const bool failed = v.status == VertebraStatus::Failed;
  auto& d = v.density.density;
  if (!failed) d.status = parse_paper_rule_status(fv.str("density_status"));
  d.bandwidth_mm = fv.num("bandwidth_mm");
  for (const auto& x : split(fv.str("inflection_points_mm"), ";")) d.inflections_mm.push_back(std::stod(x));
  d.t_mm = {fv.num("T1_mm"), fv.num("T2_mm"), fv.num("T3_mm")};
  d.body_mode_mm = fv.num("body_mode_mm");
  d.falling_inflections_mm = fv.numbers("falling_inflections_mm");
  if (a.region_method == RegionMethod::Canal) {
    if (!failed) v.canal.status = parse_named<VertebraRegionsStatus>(fv.str("regions_status"), fv.where);
    v.has_regions = !failed && v.canal.status == VertebraRegionsStatus::Ok;
    v.canal.landmarks.canal_front_mm = fv.num("canal_front_mm");
    v.canal.landmarks.canal_area_mm2 = fv.num("canal_area_mm2");
    v.canal.landmarks.ring_thickness_mm = fv.num("ring_thickness_mm");
    v.canal.landmarks.body_radius_mm = fv.num("body_radius_mm");
  } else {
    v.has_regions = !failed && has_regions(d.status);
  }
  const std::string stab = fv.str("stability");
  v.stability_checked = stab != "not_checked";
  if (v.stability_checked) {
    v.stability.stable = stab == "stable";
    v.stability.min_agreement = fv.num("stability_min_agreement");
    v.stability.max_threshold_change_mm = fv.num("stability_max_dT_mm");
    v.stability.worst = fv.str("stability_worst");
    for (const auto& jr : fv.at("stability_runs")) {
      const Fields fr{jr, fv.where + " stability run"};
      StabilityRun run;
      run.perturbation = fr.str("perturbation");
      run.status = fr.str("status");
      run.agreement = fr.num("agreement");
      run.max_threshold_change_mm = fr.num("max_dT_mm");
      v.stability.runs.push_back(run);
    }
  }
  if (const auto it = fv.j.find("reference_confusion_mm2"); it != fv.j.end()) {
    v.reference_checked = true;
    v.reference.agreement = fv.num("reference_agreement");
    v.reference.compared_area_mm2 = fv.num("reference_compared_mm2");
    v.reference.confusion_mm2 = it->get<std::array<std::array<double, 3>, 3>>();
  }
  for (int k = 0; k < 3; ++k) {
    const std::string reg = kRegionName[k];
    RegionStats& rs = v.region_stats[std::size_t(k)];
    rs.area_mm2 = fv.num(reg + "_area_mm2");
    rs.vertices = fv.integer(reg + "_vertices");
    for (const auto& jr : fv.at("regions")) {
      const Fields fr{jr, fv.where + " " + reg};
      if (fr.str("region") != reg) continue;
      RegionCriterionStats cs;
      const auto crit = parse_criteria(fr.str("criterion"));
      cs.criterion = crit.at(0);
      cs.valid = fr.integer("valid");
      cs.mean = fr.num("mean");
      cs.median = fr.num("median");
      cs.std = fr.num("std");
      rs.criteria.push_back(cs);
    }
  }
  if (!failed) v.trabecular.status = parse_named<TrabecularStatus>(fv.str("trabecular_status"), fv.where);
  v.trabecular.mean = fv.num("trabecular_mean");
  v.trabecular.median = fv.num("trabecular_median");
  v.trabecular.std = fv.num("trabecular_std");
  v.trabecular.voxels = fv.integer("trabecular_voxels");
  v.trabecular.volume_mm3 = fv.num("trabecular_volume_mm3");
  return v;
}

VertebraOutlier read_outlier(const ojson& j, const std::string& where) {
  const Fields f{j, where};
  VertebraOutlier o;
  o.status = parse_enum<OutlierStatus>(f.str("status"));
  o.score = f.num("score");
  o.outlier = f.flag("outlier");
  o.reason = f.str("reason");
  return o;
}

//! The options write_spine_report prints, from the top of a spine summary.json.
SpineDatasetOptions read_options(const Fields& f, std::string& key) {
  SpineDatasetOptions o;
  SpineOptions& so = o.spine;
  so.convention = parse_enum<LabelConvention>(f.str("convention"));
  so.map.criteria.clear();
  for (const auto& c : f.at("criteria"))
    so.map.criteria.push_back(parse_criteria(c.get<std::string>()).at(0));
  so.region_method = parse_enum<RegionMethod>(f.str("region_method"));
  so.paper.weights = parse_enum<DensityWeights>(f.str("density_weights"));
  so.paper.kde.bandwidth = parse_enum<BandwidthRule>(f.str("bandwidth"));
  const Fields t{f.at("trabecular_roi"), f.where + ": trabecular_roi"};
  so.trabecular.cortex_margin_mm = t.num("cortex_margin_mm");
  so.trabecular.endplate_margin_mm = t.num("endplate_margin_mm");
  const Fields s{f.at("stability_rule"), f.where + ": stability_rule"};
  so.stability = s.flag("checked");
  so.stability_options.centroid_shift_mm = s.num("centroid_shift_mm");
  so.stability_options.scale_change = s.num("scale_change");
  so.stability_options.min_agreement = s.num("min_agreement");
  so.stability_options.max_threshold_change_mm = s.num("max_threshold_change_mm");
  so.stability_options.threshold_change_voxels = s.num("threshold_change_voxels");
  const Fields r{f.at("outlier_rule"), f.where + ": outlier_rule"};
  o.outliers.threshold = r.num("threshold");
  o.outliers.t_floor_mm = r.num("t_floor_mm");
  o.outliers.hu_floor = r.num("hu_floor");
  o.outliers.hu_floor_relative = r.num("hu_floor_relative");
  o.outliers.trabecular_floor_relative = r.num("trabecular_floor_relative");
  o.outliers.min_group = int(r.integer("min_group"));
  o.outliers.detrend_min = int(r.integer("detrend_min"));
  ojson k;
  for (const char* name : {"convention", "criteria", "region_method", "density_weights", "bandwidth",
                           "trabecular_roi", "stability_rule", "outlier_rule"})
    k[name] = f.at(name);
  key = k.dump();
  return o;
}

}  // namespace

void write_spine_failure(const std::string& dir, const SpineCaseFiles& files, const Error& error,
                         int exit_code) {
  internal::write_failure_json(dir,
                               {{"subject", files.subject},
                                {"image", files.image},
                                {"labels", files.labels},
                                {"centroids", files.centroids}},
                               error, exit_code);
}

SpineCaseOutput read_spine_case_output(const std::string& folder) {
  SpineCaseOutput out;
  out.folder = folder;
  const fs::path summary_path = fs::path(folder) / "summary.json";
  const fs::path failed_path = fs::path(folder) / "failed.json";
  SpineCaseResult& c = out.result;
  if (!fs::is_regular_file(summary_path)) {
    c.status = CaseStatus::Failed;
    if (fs::is_regular_file(failed_path)) {
      const ojson j = read_json_file(failed_path);
      const Fields f{j, failed_path.string()};
      out.files.subject = f.str("subject");
      out.files.image = f.str("image");
      out.files.labels = f.str("labels");
      out.files.centroids = f.str("centroids");
      c.reason = f.str("reason");
    } else {
      out.files.subject = fs::path(folder).filename().string();
      if (out.files.subject.empty()) out.files.subject = fs::path(folder).parent_path().filename().string();
      c.reason = folder + ": no summary.json or failed.json (the case did not run or did not finish)";
    }
    c.subject = out.files.subject;
    return out;
  }
  const ojson j = read_json_file(summary_path);
  const Fields f{j, summary_path.string()};
  out.options = read_options(f, out.options_key);
  out.has_options = true;
  const ojson& subjects = f.at("subjects");
  if (!subjects.is_array() || subjects.size() != 1)
    throw InvalidInput("holds " + std::to_string(subjects.size()) +
                           " subjects: not the output of one case (osteomap spine --image --labels)",
                       summary_path.string());
  const ojson& js = subjects[0];
  const Fields fs_{js, summary_path.string()};
  out.files.subject = fs_.str("subject");
  out.files.image = fs_.str("image");
  out.files.labels = fs_.str("labels");
  out.files.centroids = fs_.str("centroids");
  c.subject = out.files.subject;
  parse_outcome(fs_.str("status"), c.status, c.reason, summary_path.string());
  SpineAnalysis& a = c.analysis;
  a.criteria = out.options.spine.map.criteria;
  a.region_method = out.options.spine.region_method;
  for (const auto& l : fs_.at("ignored_labels")) a.ignored_labels.push_back(l.get<int>());
  std::vector<std::string> warnings;
  for (const auto& w : f.at("warnings")) warnings.push_back(w.get<std::string>());
  for (const auto& jv : fs_.at("vertebrae")) {
    a.vertebrae.push_back(read_vertebra(jv, a, warnings, c.subject, summary_path.string()));
    const std::string where = summary_path.string() + ": " + a.vertebrae.back().name;
    c.within.push_back(read_outlier(Fields{jv, where}.at("outlier_within_subject"), where));
    c.dataset.push_back(read_outlier(Fields{jv, where}.at("outlier_across_subjects"), where));
    std::vector<std::string> files;
    for (const auto& p : Fields{jv, where}.at("files")) files.push_back(p.get<std::string>());
    out.vertebra_files.push_back(files);
  }
  return out;
}

SpineDatasetJobResult run_spine_dataset_job(const SpineDatasetJob& job) {
  if (job.case_dirs.empty()) throw InvalidInput("spine-dataset: no case folder given");
  RunRecorder rec("spine-dataset", job.invocation);
  rec.job_field("cases", std::to_string(job.case_dirs.size()));
  rec.job_field("out_dir", job.out_dir);
  rec.job_field("plots", job.plots ? "true" : "false");
  rec.stage("read");
  std::vector<SpineCaseOutput> cases;
  std::set<std::string> subjects;
  const SpineCaseOutput* first_with_options = nullptr;
  for (const auto& dir : job.case_dirs) {
    cases.push_back(read_spine_case_output(dir));
    const SpineCaseOutput& c = cases.back();
    if (!subjects.insert(c.files.subject).second)
      throw InvalidInput("subject '" + c.files.subject + "' appears twice in the data set", dir);
    if (job.progress)
      job.progress("spine-dataset " + c.files.subject + ": " +
                   describe_outcome(c.result.status, c.result.reason));
  }
  for (const auto& c : cases) {
    if (!c.has_options) continue;
    if (!first_with_options) {
      first_with_options = &c;
    } else if (c.options_key != first_with_options->options_key) {
      throw InvalidInput(
          "ran with other options than " + first_with_options->folder +
              " (convention, criteria, region method, density, trabecular, stability or outlier rule): "
              "their figures are not comparable",
          (fs::path(c.folder) / "summary.json").string());
    }
  }
  SpineDatasetOptions options;
  if (first_with_options) options = first_with_options->options;
  if (std::isfinite(job.outlier_threshold)) options.outliers.threshold = job.outlier_threshold;

  rec.stage("outliers");
  SpineDatasetJobResult out;
  SpineReportOptions ro;
  ro.plots = job.plots;
  ro.options = options;
  ro.formats.clear();
  const fs::path dest = fs::absolute(job.out_dir);
  std::vector<std::pair<std::string, std::string>> roles;
  std::vector<std::string> inputs;
  for (auto& c : cases) {
    out.result.cases.push_back(std::move(c.result));
    out.result.failed_cases += out.result.cases.back().status != CaseStatus::Ok;
    SpineCaseFiles files = c.files;
    files.out_subdir = fs::relative(fs::absolute(c.folder), dest).generic_string();
    ro.cases.push_back(files);
    std::vector<std::vector<std::string>> rel;
    for (const auto& vf : c.vertebra_files) {
      rel.emplace_back();
      for (const auto& p : vf)
        rel.back().push_back(fs::relative(fs::absolute(fs::path(c.folder) / p), dest).generic_string());
    }
    ro.case_files.push_back(rel);
    for (const char* name : {"summary.json", "failed.json"}) {
      const fs::path p = fs::path(c.folder) / name;
      if (fs::is_regular_file(p)) {
        roles.emplace_back(files.subject + " " + name, p.string());
        inputs.push_back(p.string());
      }
    }
  }
  score_spine_outliers(out.result.cases, options.outliers, options.spine.map.criteria,
                       options.spine.convention);
  rec.hash_inputs(roles);
  rec.stage("write");
  ro.provenance = [&rec, &out] {
    out.provenance = rec.snapshot();
    return out.provenance;
  };
  OutputFolder folder(job.out_dir, inputs);
  out.files = write_spine_report(folder.path(), out.result, ro);
  folder.commit();
  return out;
}

}  // namespace osteomap::io

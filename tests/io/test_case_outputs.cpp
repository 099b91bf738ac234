// The round trip of a spine case through its summary.json (io/case_outputs.h): every status a vertebra can
// end with (ok, no_regions, truncated, failed), NaN figures, warnings with "; " in them, stability runs and
// numbers with more digits than the CSV prints come back as the same doubles, so the data-set report written
// from the read-back case is the same bytes as the case's own.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "osteomap/io/case_outputs.h"
#include "osteomap/io/reports.h"
#include "support.h"

using namespace osteomap;
using namespace osteomap::io;
using osteomap::test::TempDir;
namespace fs = std::filesystem;

namespace {

std::string bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

RegionStats region(double area, std::int64_t vertices, double mean) {
  RegionStats r;
  r.area_mm2 = area;
  r.vertices = vertices;
  for (MapCriterion c : {MapCriterion::Euclidean, MapCriterion::Internal}) {
    RegionCriterionStats s;
    s.criterion = c;
    s.valid = vertices - 1;
    s.mean = mean + (c == MapCriterion::Internal ? 100.0 / 3.0 : 0.0);
    s.median = mean - 1.0 / 7.0;
    s.std = std::sqrt(2.0) * 10;
    r.criteria.push_back(s);
  }
  return r;
}

VertebraAnalysis ok_vertebra(int label, const std::string& name, double shift) {
  VertebraAnalysis v;
  v.label = label;
  v.name = name;
  v.status = VertebraStatus::Ok;
  v.centroid_mm = Vec3(1.0 / 3.0 + shift, -2.5e-7, 123.456789012345);
  v.centroid_source = CentroidSource::File;
  v.centroid_in_label = true;
  v.surface.vertices = 12345;
  v.surface.area_mm2 = 5678.901234567;
  v.surface.volume_mm3 = 2.0e4 / 3.0;
  v.warnings = {"islands: 2 components; the largest kept", "a second warning"};
  v.texture.inside_method = InsideMethod::Exact;
  auto& d = v.density.density;
  d.status = PaperRuleStatus::Ok;
  d.bandwidth_mm = 1.0 / 7.0;
  d.inflections_mm = {3.1234, 10.0 + shift, 20.25, 31.0};
  d.t_mm = {10.0 + shift, 20.25, 31.0};
  d.body_mode_mm = std::exp(1.0);
  d.falling_inflections_mm = {10.0 + shift, 20.25, 31.0};
  v.canal.status = VertebraRegionsStatus::Ok;
  v.canal.landmarks.canal_front_mm = 7.0 / 3.0;
  v.canal.landmarks.canal_area_mm2 = 201.0625;
  v.canal.landmarks.ring_thickness_mm = 4.5;
  v.canal.landmarks.body_radius_mm = 15.0 + shift;
  v.has_regions = true;
  v.region_stats = {region(4000.0 / 3.0, 2000, 300.0 + shift), region(1200.5, 600, 500.0),
                    region(2100.25, 1100, 450.0)};
  v.trabecular.status = TrabecularStatus::Ok;
  v.trabecular.mean = 220.0 + shift / 3.0;
  v.trabecular.median = 219.5;
  v.trabecular.std = 25.0 / 3.0;
  v.trabecular.voxels = 4321;
  v.trabecular.volume_mm3 = 4321.0 * 0.75;
  v.stability_checked = true;
  v.stability.stable = label != 21;
  v.stability.min_agreement = 0.9123456;
  v.stability.max_threshold_change_mm = 0.5;
  v.stability.worst = label != 21 ? "" : "centroid +x 1 mm";
  v.stability.runs = {{"centroid +x 1 mm", "ok", 0.95, 0.25}, {"scale x0.9", "no_canal", NAN, 0.0}};
  if (label == 22) {  // agreement with a reference subregion mask (spine --reference)
    v.reference_checked = true;
    v.reference.agreement = 0.8951;
    v.reference.compared_area_mm2 = 13125.5;
    v.reference.confusion_mm2 = {{{6516.25, 102.5, 16.75}, {271.5, 743.75, 474.25}, {14.0, 499.0, 4487.5}}};
  }
  return v;
}

}  // namespace

TEST_CASE("read_spine_case_output: the data-set report from a read-back case is the case's own bytes",
          "[io][cohort]") {
  TempDir d("case_outputs");
  SpineDatasetResult res;
  SpineCaseResult c;
  c.subject = "sub one";
  c.analysis.criteria = {MapCriterion::Euclidean, MapCriterion::Internal};
  c.analysis.region_method = RegionMethod::Canal;
  c.analysis.ignored_labels = {1, 2, 120};
  for (int l = 20; l <= 23; ++l)
    c.analysis.vertebrae.push_back(ok_vertebra(l, "L" + std::to_string(l - 19), 0.1 * l));
  VertebraAnalysis no_regions = ok_vertebra(24, "L5", 0.0);
  no_regions.status = VertebraStatus::NoRegions;
  no_regions.reason = "canal method: no vertebral canal";
  no_regions.canal.status = VertebraRegionsStatus::NoCanal;
  no_regions.has_regions = false;
  no_regions.region_stats = {};
  no_regions.stability_checked = false;
  no_regions.stability = {};
  no_regions.trabecular.status = TrabecularStatus::ThickBodyOnly;
  c.analysis.vertebrae.push_back(no_regions);
  VertebraAnalysis truncated = ok_vertebra(19, "T12", 0.5);
  truncated.status = VertebraStatus::Truncated;
  truncated.border_axes = {"i=0", "k=max"};
  truncated.reason = "the label touches the volume's border (i=0, k=max): cut by the field of view";
  c.analysis.vertebrae.insert(c.analysis.vertebrae.begin(), truncated);
  VertebraAnalysis failed;
  failed.label = 25;
  failed.name = "L6";
  failed.status = VertebraStatus::Failed;
  failed.reason = "no mapped vertex";
  failed.warnings = {"w; with a semicolon"};
  c.analysis.vertebrae.push_back(failed);  // its trabecular mean is the default 0: not plotted (regression)
  res.cases.push_back(c);

  SpineReportOptions ro;
  ro.cases = {SpineCaseFiles{"sub one", "ct, with a comma.nii.gz", "mask.nii.gz", "", "", ""}};
  ro.formats = {};
  ro.options.spine.map.criteria = c.analysis.criteria;
  ro.options.outliers.threshold = 2.5;
  ro.options.spine.trabecular.cortex_margin_mm = 2.75;
  score_spine_outliers(res.cases, ro.options.outliers, ro.options.spine.map.criteria, LabelConvention::Verse);
  const fs::path a = d.path() / "a", b = d.path() / "b";
  io::write_spine_report(a.string(), res, ro);

  const io::SpineCaseOutput back = io::read_spine_case_output(a.string());
  REQUIRE(back.has_options);
  CHECK(back.files.subject == "sub one");
  CHECK(back.files.image == "ct, with a comma.nii.gz");
  CHECK(back.options.outliers.threshold == 2.5);
  CHECK(back.options.spine.trabecular.cortex_margin_mm == 2.75);
  const auto& va = res.cases[0].analysis.vertebrae;
  const auto& vb = back.result.analysis.vertebrae;
  REQUIRE(vb.size() == va.size());
  for (std::size_t j = 0; j < va.size(); ++j) {
    INFO(va[j].name);
    CHECK(vb[j].status == va[j].status);
    CHECK(vb[j].reason == va[j].reason);
    CHECK(vb[j].warnings == va[j].warnings);
    CHECK(vb[j].border_axes == va[j].border_axes);
    CHECK(vb[j].centroid_mm == va[j].centroid_mm);  // exactly: full precision
    CHECK(vb[j].has_regions == va[j].has_regions);
    CHECK(vb[j].stability.runs.size() == va[j].stability.runs.size());
    if (va[j].status != VertebraStatus::Failed) {
      CHECK(vb[j].trabecular.mean == va[j].trabecular.mean);
      CHECK(vb[j].density.density.t_mm[0] == va[j].density.density.t_mm[0]);
      for (int k = 0; k < 3; ++k)
        for (std::size_t q = 0; q < va[j].region_stats[k].criteria.size(); ++q)
          CHECK(vb[j].region_stats[k].criteria[q].mean == va[j].region_stats[k].criteria[q].mean);
    }
    const double sa = res.cases[0].within[j].score, sb = back.result.within[j].score;
    CHECK((sb == sa || (std::isnan(sa) && std::isnan(sb))));
  }
  CHECK(back.result.analysis.ignored_labels == std::vector<int>{1, 2, 120});

  // The data-set writer on the read-back case, with the options read back: the same bytes.
  SpineDatasetResult again;
  again.cases.push_back(back.result);
  SpineReportOptions rb;
  rb.cases = {back.files};
  rb.options = back.options;
  rb.case_files = {back.vertebra_files};
  score_spine_outliers(again.cases, rb.options.outliers, rb.options.spine.map.criteria,
                       rb.options.spine.convention);
  io::write_spine_report(b.string(), again, rb);
  for (const char* f : {"vertebrae.csv", "regions.csv", "subjects.csv", "summary.json",
                        "plots/th_euclidean.svg", "plots/th_internal.svg", "plots/trabecular.svg"}) {
    INFO(f);
    REQUIRE(fs::exists(a / f));
    CHECK(bytes(b / f) == bytes(a / f));
  }
}

TEST_CASE("read_spine_case_output: failed.json and a folder without outputs are failed cases",
          "[io][cohort]") {
  TempDir d("case_outputs_failed");
  const SpineCaseFiles files{"s7", "img.nii.gz", "lab.nii.gz", "ctd.json", "", ""};
  io::write_spine_failure(d.str("s7"), files, IoError("truncated: expected 10 bytes", "img.nii.gz"), 2);
  const io::SpineCaseOutput f = io::read_spine_case_output(d.str("s7"));
  CHECK(f.result.status == CaseStatus::Failed);
  CHECK(f.result.reason == "img.nii.gz: truncated: expected 10 bytes");
  CHECK(f.files.centroids == "ctd.json");
  CHECK_FALSE(f.has_options);
  const io::SpineCaseOutput m = io::read_spine_case_output(d.str("absent"));
  CHECK(m.result.status == CaseStatus::Failed);
  CHECK(m.files.subject == "absent");
  CHECK_THAT(m.result.reason, Catch::Matchers::Contains("no summary.json or failed.json"));
  // A summary.json that is not JSON is an error naming it.
  fs::create_directories(d.path() / "broken");
  std::ofstream(d.path() / "broken" / "summary.json") << "{ not json";
  CHECK_THROWS_AS(io::read_spine_case_output(d.str("broken")), IoError);
}

// End-to-end tests of `osteomap spine`: one phantom case with its centroid file, a VerSe-layout data set with
// a failing subject, bad input, thread independence, and the TotalSegmentator example (real data).
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_support.h"

using namespace osteomap::test;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

//! The 1 mm phantom (fractured L2) written once per test run by `osteomap phantom spine`.
const fs::path& phantom_dir() {
  static TempDir d("cli_spine_phantom");
  static const fs::path p = [] {
    const fs::path out = d.path() / "ph";
    const Run r =
        run(d, "--quiet phantom spine --out " + q(out.string()) + " --spacing 1,1,1 --seed 5 --fracture L2");
    REQUIRE(r.rc == 0);
    return out;
  }();
  return p;
}

std::string case_args(const fs::path& ph, bool centroids) {
  std::string a = "--image " + q((ph / "phantom_ct.nii.gz").string()) + " --labels " +
                  q((ph / "phantom_seg-vert_msk.nii.gz").string());
  if (centroids) a += " --centroids " + q((ph / "phantom_seg-subreg_ctd.json").string());
  return a;
}

}  // namespace

TEST_CASE("cli: osteomap spine on the phantom with its centroid file", "[cli][spine]") {
  TempDir d("cli_spine");
  const fs::path ph = phantom_dir();
  const fs::path out = d.path() / "out";
  const Run r = run(d, "--quiet spine " + case_args(ph, true) + " --out " + q(out.string()));
  INFO(r.out << r.err);
  REQUIRE(r.rc == 0);
  CHECK(r.err.empty());
  const Csv v = read_csv(out / "vertebrae.csv");
  REQUIRE(v.rows.size() == 5);
  for (std::size_t i = 0; i < 5; ++i) {
    const auto& row = v.rows[i];
    const std::string name = "L" + std::to_string(i + 1);
    INFO(name << ": " << row.at("status") << " outlier " << row.at("outlier") << " "
              << row.at("outlier_reason"));
    CHECK(row.at("subject") == "phantom");
    CHECK(row.at("name") == name);
    CHECK(row.at("status") == "ok");
    CHECK(row.at("centroid_source") == "file");
    CHECK(row.at("centroid_in_label") == "1");
    CHECK(std::stod(row.at("T1_mm")) < std::stod(row.at("T2_mm")));
    CHECK(std::stod(row.at("T2_mm")) < std::stod(row.at("T3_mm")));
    CHECK(std::stod(row.at("body_internal_mean")) > std::stod(row.at("body_external_mean")));
    CHECK(row.at("outlier") == (name == "L2" ? "1" : "0"));
    CHECK(row.at("outlier_dataset_status") == "too_few_vertebrae");  // one subject
    for (const char* f : {"meshes/", "plots/density_"})
      CHECK(fs::is_regular_file(out / (std::string(f) + name + (f[0] == 'm' ? ".ply" : ".svg"))));
  }
  CHECK(read_csv(out / "regions.csv").rows.size() == 5 * 3 * 3);
  // Exactly the documented per-vertex results (issue 11).
  CHECK(ply_vertex_properties(out / "meshes" / "L3.ply") ==
        std::vector<std::string>{"dist_centroid_mm", "dist_euclidean_mm", "dist_external_mm",
                                 "dist_internal_mm", "hu_euclidean", "hu_external", "hu_internal",
                                 "map_status", "region", "voxel_euclidean", "voxel_external",
                                 "voxel_internal"});
  const Csv s = read_csv(out / "subjects.csv");
  REQUIRE(s.rows.size() == 1);
  CHECK(s.rows[0].at("status") == "ok");
  CHECK(s.rows[0].at("outliers") == "1");
  for (const char* c : {"euclidean", "internal", "external"})
    CHECK(fs::is_regular_file(out / "plots" / (std::string("th_") + c + ".svg")));
  const auto js = nlohmann::json::parse(read_text(out / "summary.json"));
  REQUIRE(js["subjects"].size() == 1);
  REQUIRE(js["subjects"][0]["vertebrae"].size() == 5);
  // summary.json's rows come from the same column lists as the CSV files (issue 11): same names, same values.
  const Csv regions = read_csv(out / "regions.csv");
  const Csv verts = read_csv(out / "vertebrae.csv");
  for (std::size_t v = 0; v < 5; ++v) {
    const auto& jv = js["subjects"][0]["vertebrae"][v];
    REQUIRE(jv["regions"].size() == 3 * 3);  // region × criterion, as regions.csv
    for (std::size_t k = 0; k < 9; ++k) {
      const auto& row = regions.rows[9 * v + k];
      CHECK(jv["regions"][k]["region"] == row.at("region"));
      CHECK(jv["regions"][k]["criterion"] == row.at("criterion"));
      CHECK(std::abs(jv["regions"][k]["mean"].get<double>() - std::stod(row.at("mean"))) <= 0.005);
    }
    for (const auto& col : verts.header) CHECK(jv.contains(col));
    CHECK(jv["name"] == verts.rows[v].at("name"));
    CHECK(std::abs(jv["T2_mm"].get<double>() - std::stod(verts.rows[v].at("T2_mm"))) <= 0.0005);
  }
  CHECK(js["subjects"][0]["vertebrae"][1]["outlier_within_subject"]["outlier"] == true);
  CHECK(js["criteria"].size() == 3);

  // The same bytes on one thread.
  const fs::path out1 = d.path() / "out1";
  const Run r1 = run(d, "--quiet --threads 1 spine " + case_args(ph, true) + " --out " + q(out1.string()));
  REQUIRE(r1.rc == 0);
  for (const char* f :
       {"vertebrae.csv", "regions.csv", "summary.json", "meshes/L3.ply", "plots/density_L3.svg"}) {
    INFO(f);
    CHECK(comparable_bytes(out1 / f) == comparable_bytes(out / f));  // summary.json: but its provenance
  }
}

TEST_CASE("cli: osteomap spine flags an osteoporotic vertebra by its trabecular density (issue 10)",
          "[cli][spine]") {
  TempDir d("cli_spine_osteoporotic");
  const fs::path ph = d.path() / "ph";
  REQUIRE(
      run(d, "--quiet phantom spine --out " + q(ph.string()) + " --spacing 1,1,1 --seed 3 --osteoporotic L3")
          .rc == 0);
  const fs::path out = d.path() / "out";
  const Run r = run(d, "--quiet spine " + case_args(ph, false) + " --format none --out " + q(out.string()));
  INFO(r.out << r.err);
  REQUIRE(r.rc == 0);
  const Csv v = read_csv(out / "vertebrae.csv");
  REQUIRE(v.rows.size() == 5);
  for (const auto& row : v.rows) {
    const bool l3 = row.at("name") == "L3";
    INFO(row.at("name") << ": trabecular " << row.at("trabecular_mean") << ", " << row.at("outlier_reason"));
    CHECK(row.at("region_method") == "canal");
    CHECK(row.at("trabecular_status") == "ok");
    CHECK(std::stod(row.at("trabecular_mean")) ==
          Approx(l3 ? 90.0 : 220.0).margin(3.0));  // the phantom's truth
    CHECK(row.at("outlier") == (l3 ? "1" : "0"));
    if (l3) CHECK_THAT(row.at("outlier_reason"), Contains("trabecular"));
    CHECK(row.at("stability") == "stable");
    CHECK(row.at("truncated_at") == "");
  }
  CHECK(fs::is_regular_file(out / "plots" / "trabecular.svg"));
  // The paper's rule on request: the same T1–T3 columns, regions from them.
  const Run p =
      run(d, "--quiet spine " + case_args(ph, false) +
                 " --regions paper --no-stability --format none --out " + q((d.path() / "paper").string()));
  REQUIRE(p.rc == 0);
  const Csv vp = read_csv(d.path() / "paper" / "vertebrae.csv");
  for (std::size_t i = 0; i < 5; ++i) {
    CHECK(vp.rows[i].at("region_method") == "paper");
    CHECK(vp.rows[i].at("stability") == "not_checked");
    CHECK(vp.rows[i].at("T2_mm") == v.rows[i].at("T2_mm"));
  }
  // A VerSe mask under --convention totalseg is refused, naming the mask and the convention that fits.
  const Run bad = run(d, "--quiet spine " + case_args(ph, false) + " --convention totalseg --out " +
                             q((d.path() / "bad").string()));
  CHECK(bad.rc == 2);
  CHECK_THAT(bad.err, Contains("phantom_seg-vert_msk.nii.gz") && Contains("--convention verse"));
  CHECK_FALSE(fs::exists(d.path() / "bad"));
}

TEST_CASE("cli: osteomap spine --verse processes every subject, a failing one is reported", "[cli][spine]") {
  TempDir d("cli_spine_verse");
  const fs::path ph = phantom_dir();
  const fs::path root = d.path() / "verse";
  for (const std::string sub : {"sub-a", "sub-b", "sub-c"}) {
    fs::create_directories(root / "rawdata" / sub);
    fs::create_directories(root / "derivatives" / sub);
    fs::copy_file(ph / "phantom_ct.nii.gz", root / "rawdata" / sub / (sub + "_ct.nii.gz"));
    fs::copy_file(ph / "phantom_seg-vert_msk.nii.gz",
                  root / "derivatives" / sub / (sub + "_seg-vert_msk.nii.gz"));
  }
  fs::copy_file(ph / "phantom_seg-subreg_ctd.json",
                root / "derivatives" / "sub-a" / "sub-a_seg-subreg_ctd.json");
  // sub-c: a truncated CT.
  const fs::path bad = root / "rawdata" / "sub-c" / "sub-c_ct.nii.gz";
  const std::string bytes = read_text(bad);
  write_text(bad, bytes.substr(0, bytes.size() / 2));
  const fs::path out = d.path() / "out";
  const Run r =
      run(d, "--quiet spine --verse " + q(root.string()) + " --format ply --out " + q(out.string()));
  INFO(r.out << r.err);
  CHECK(r.rc == 3);
  CHECK_THAT(r.err, Contains("1 of 3 subjects failed"));
  const Csv s = read_csv(out / "subjects.csv");
  REQUIRE(s.rows.size() == 3);
  CHECK(s.rows[0].at("status") == "ok");
  CHECK(s.rows[1].at("status") == "ok");
  CHECK_THAT(s.rows[2].at("status"), Contains("failed") && Contains("sub-c_ct.nii.gz"));
  const Csv v = read_csv(out / "vertebrae.csv");
  REQUIRE(v.rows.size() == 10);
  for (std::size_t i = 0; i < 10; ++i) {
    CHECK(v.rows[i].at("subject") == (i < 5 ? "sub-a" : "sub-b"));
    CHECK(v.rows[i].at("centroid_source") == (i < 5 ? "file" : "estimated"));
  }
  CHECK(fs::is_regular_file(out / "sub-a" / "meshes" / "L1.ply"));
  CHECK_FALSE(fs::exists(out / "sub-a" / "meshes" / "L1.vtk"));
  CHECK(fs::is_regular_file(out / "sub-b" / "plots" / "density_L5.svg"));
  CHECK(fs::is_regular_file(out / "plots" / "th_internal.svg"));
}

TEST_CASE("cli: osteomap spine --reference reports each vertebra's agreement with a subregion mask",
          "[cli][spine]") {
  // The phantom's true regions (1 body, 2 arch, 3 processes) as the reference: the phantom's bar, >= 90 %.
  TempDir d("cli_spine_reference");
  const fs::path ph = phantom_dir();
  const fs::path out = d.path() / "out";
  const std::string ref = " --reference " + q((ph / "phantom_seg-regions_msk.nii.gz").string());
  const Run r = run(d, "--quiet spine " + case_args(ph, true) + ref +
                           " --reference-values '1;2;3' --only 22,23 --no-stability --format none --out " +
                           q(out.string()));
  INFO(r.out << r.err);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.out, Contains("L3        agreement with the reference regions"));
  const Csv v = read_csv(out / "vertebrae.csv");
  REQUIRE(v.rows.size() == 2);
  for (const auto& row : v.rows) {
    INFO(row.at("name") << ": " << row.at("reference_agreement"));
    CHECK(std::stod(row.at("reference_agreement")) >= 0.90);
    CHECK(std::stod(row.at("reference_compared_mm2")) > 1000.0);
  }
  const auto js = nlohmann::json::parse(read_text(out / "summary.json"));
  const auto& conf = js.at("subjects").at(0).at("vertebrae").at(0).at("reference_confusion_mm2");
  CHECK(conf.size() == 3);
  // Without --reference the columns are there, "nan"; bad values are refused, naming the flag.
  const fs::path out2 = d.path() / "out2";
  const Run n = run(d, "--quiet spine " + case_args(ph, true) +
                           " --only 22 --no-stability --format none --out " + q(out2.string()));
  REQUIRE(n.rc == 0);
  CHECK(read_csv(out2 / "vertebrae.csv").rows.at(0).at("reference_agreement") == "nan");
  const fs::path out3 = d.path() / "out3";
  const Run b = run(d, "--quiet spine " + case_args(ph, true) + ref + " --reference-values '1;2' --out " +
                           q(out3.string()));
  CHECK(b.rc == 2);
  CHECK_THAT(b.err, Contains("--reference-values"));
  CHECK_FALSE(fs::exists(out3));
}

TEST_CASE("cli: osteomap spine rejects bad input with one line and writes nothing", "[cli][spine]") {
  TempDir d("cli_spine_bad");
  const fs::path ph = phantom_dir();
  const fs::path other = d.path() / "other";
  REQUIRE(run(d, "--quiet phantom spine --out " + q(other.string()) + " --spacing 2,2,2").rc == 0);
  const fs::path out = d.path() / "out";
  const Run r = run(d, "--quiet spine --image " + q((other / "phantom_ct.nii.gz").string()) + " --labels " +
                           q((ph / "phantom_seg-vert_msk.nii.gz").string()) + " --out " + q(out.string()));
  CHECK(r.rc == 2);
  CHECK_THAT(r.err, Contains("phantom_ct.nii.gz") && Contains("grid"));
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
  CHECK_FALSE(fs::exists(out));
  const Run m =
      run(d, "--quiet spine --image " + q((ph / "phantom_ct.nii.gz").string()) + " --out " + q(out.string()));
  CHECK(m.rc == 2);
  CHECK_THAT(m.err, Contains("--labels"));
  const Run t =
      run(d, "--quiet spine " + case_args(ph, false) + " --convention totalseg --out " + q(out.string()));
  CHECK(t.rc == 2);
  CHECK_THAT(t.err, Contains("no vertebra"));
  const Run b =
      run(d, "--quiet spine " + case_args(ph, false) + " --bandwidth wide --out " + q(out.string()));
  CHECK(b.rc == 2);
  CHECK_FALSE(fs::exists(out));
}

TEST_CASE("cli: osteomap spine on the TotalSegmentator example (real data)", "[cli][spine][real]") {
  const std::string ct = shared_file("totalsegmentator/example_ct.nii.gz");
  const std::string seg = shared_file("totalsegmentator/example_seg_fast_force_split.nii.gz");
  if (ct.empty() || seg.empty()) return;
  TempDir d("cli_spine_tseg");
  const fs::path out = d.path() / "out";
  const Run r = run(d, "--quiet spine --image " + q(ct) + " --labels " + q(seg) +
                           " --convention totalseg --out " + q(out.string()));
  INFO(r.out << r.err);
  REQUIRE(r.rc == 0);
  const Csv v = read_csv(out / "vertebrae.csv");
  REQUIRE(v.rows.size() == 8);
  const char* names[8] = {"S1", "L5", "L4", "L3", "L2", "L1", "T12", "T11"};
  for (std::size_t i = 0; i < 8; ++i) CHECK(v.rows[i].at("name") == names[i]);
  const Csv s = read_csv(out / "subjects.csv");
  CHECK(s.rows.at(0).at("subject") == "example");
  CHECK(s.rows.at(0).at("ignored_labels").size() > 20);  // ribs, organs, hips, femora
}

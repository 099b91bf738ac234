// End-to-end tests of `osteomap robustness`: the 2 mm spine phantom written by `osteomap phantom spine`, one
// noise model at two levels, the output folder's files and their agreement; bad input refused in one line.
#include <algorithm>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "cli/cli_support.h"
#include "osteomap/core/labels.h"
#include "osteomap/io/nifti.h"

using namespace osteomap::test;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

const fs::path& phantom_2mm() {
  static TempDir d("cli_robustness_phantom");
  static const fs::path out = d.path() / "phantom";
  if (!fs::exists(out / "phantom_ct.nii.gz")) {
    const Run r = run(d, "--quiet phantom spine --out " + q(out.string()) + " --spacing 2,2,2 --seed 3");
    REQUIRE(r.rc == 0);
  }
  return out;
}

std::string case_args(const fs::path& ph) {
  return "--image " + q((ph / "phantom_ct.nii.gz").string()) + " --labels " +
         q((ph / "phantom_seg-vert_msk.nii.gz").string());
}

}  // namespace

TEST_CASE("cli: osteomap robustness on the phantom writes the long table, its summary and the plots",
          "[cli][robustness]") {
  TempDir d("cli_robustness");
  const fs::path ph = phantom_2mm();
  const fs::path out = d.path() / "out";
  const Run r =
      run(d, "--quiet robustness " + case_args(ph) +
                 " --convention verse --only 20,21 --noise dilate6:0,1 --mesh-defect mesh_flipped_faces:0.01 "
                 "--seeds 4 --out " +
                 q(out.string()));
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.out, Contains("3 noisy runs"));
  const auto files = listing(out);
  for (const char* f : {"robustness.csv", "summary.csv", "summary.json", "meshes", "plots"})
    CHECK(files.count(f));
  const Csv t = read_csv(out / "robustness.csv");
  CHECK(t.header == std::vector<std::string>{"dataset", "model", "level", "strength_vox", "strength_mm",
                                             "seed", "inside", "label", "bone", "criterion", "metric",
                                             "value"});
  // Level 0 is the clean mask: every threshold change is exactly zero; level 1 moves internal to soft tissue.
  int zero_rows = 0;
  double internal_bias_l1 = 0.0;
  for (const auto& row : t.rows) {
    CHECK(row.at("dataset") == "phantom_seg-vert_msk");
    CHECK((row.at("bone") == "L1" || row.at("bone") == "L2"));
    if (row.at("model") == "dilate6" && row.at("level") == "0.0000" && row.at("metric") == "t1_delta_mm") {
      CHECK(row.at("value") == "0.000000");
      ++zero_rows;
    }
    if (row.at("model") == "dilate6" && row.at("level") == "1.0000" && row.at("criterion") == "internal" &&
        row.at("metric") == "bias_mean" && row.at("bone") == "L1")
      internal_bias_l1 = std::stod(row.at("value"));
  }
  CHECK(zero_rows == 2);
  CHECK(internal_bias_l1 < -100.0);
  // summary.json holds the parameters, the seed and every run; summary.csv one row per level and criterion.
  const auto s = nlohmann::json::parse(read_text(out / "summary.json"));
  CHECK(s["options"]["seeds"] == nlohmann::json::array({4}));
  CHECK(s["options"]["sweeps"][0]["model"] == "dilate6");
  CHECK(s["runs"].size() == 3);
  CHECK(s["options"]["mesh_defects"][0]["defect"] == "mesh_flipped_faces");
  CHECK(s["spine"] == true);
  const Csv sum = read_csv(out / "summary.csv");
  CHECK(sum.rows.size() == 3 * 3);
  // The exact inside test reads a mesh with flipped faces strictly: both bones refused, and said so.
  int refused_rows = 0;
  for (const auto& row : sum.rows)
    if (row.at("model") == "mesh_flipped_faces") {
      CHECK(row.at("refused_count") == "2.0000");
      ++refused_rows;
    }
  CHECK(refused_rows == 3);
  CHECK(s["runs"][2]["notes"][0].get<std::string>().find("inconsistent orientation") != std::string::npos);
  // The strongest level's surfaces are kept with the per-vertex differences.
  const auto meshes = listing(out / "meshes");
  CHECK(meshes.count("clean_L1.ply"));
  CHECK(meshes.count("dilate6_1.000_s4_exact_L1.ply"));
  const auto props = ply_vertex_properties(out / "meshes" / "dilate6_1.000_s4_exact_L1.ply");
  for (const char* p : {"hu_delta_internal", "match_dist_mm", "hu_internal"})
    CHECK(std::find(props.begin(), props.end(), p) != props.end());
  CHECK(listing(out / "plots").count("dilate6_dhu_p95.svg"));

  // Same seed → same bytes, whatever the thread count.
  const fs::path out1 = d.path() / "out1";
  REQUIRE(run(d, "--quiet --threads 1 robustness " + case_args(ph) +
                     " --convention verse --only 20,21 --noise dilate6:0,1 --mesh-defect "
                     "mesh_flipped_faces:0.01 --seeds 4 --out " +
                     q(out1.string()))
              .rc == 0);
  CHECK(read_text(out / "robustness.csv") == read_text(out1 / "robustness.csv"));
  CHECK(summary_without_provenance(out / "summary.json") ==
        summary_without_provenance(out1 / "summary.json"));
}

TEST_CASE("cli: osteomap robustness refuses bad input with one line and writes nothing",
          "[cli][robustness]") {
  TempDir d("cli_robustness_bad");
  const fs::path ph = phantom_2mm();
  const fs::path out = d.path() / "out";
  for (const std::string& args :
       {case_args(ph) + " --noise bogus:1", case_args(ph) + " --noise boundary_flips:2",
        case_args(ph) + " --noise dilate6:1.5", case_args(ph) + " --seeds -1",
        case_args(ph) + " --criteria normal", "--image " + q((ph / "phantom_ct.nii.gz").string()),
        "--labels " + q((ph / "phantom_ct.nii.gz").string()) + " --image " +
            q((ph / "phantom_ct.nii.gz").string()),
        case_args(ph) + " --convention totalseg", case_args(ph) + " --mesh-defect mesh_cut_open:1",
        case_args(ph) + " --mesh-defect mesh_torn", case_args(ph) + " --reference-values '49;41'",
        case_args(ph) + " --reference " + q((ph / "phantom_ct.nii.gz").string())}) {
    INFO(args);
    const Run r = run(d, "--quiet robustness " + args + " --out " + q(out.string()));
    CHECK(r.rc == 2);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
    CHECK_FALSE(fs::exists(out));
  }
}

TEST_CASE(
    "cli: osteomap robustness compares a mask whose vertebrae are one label as plain bones, and says why",
    "[cli][robustness]") {
  // The phantom with every vertebra merged into label 19 (TotalSegmentator total_mr's "vertebrae"). The
  // label-list detection took it as VerSe (19 = T12) and then refused it; the mask-aware one finds total_mr.
  TempDir d("cli_robustness_merged");
  const fs::path ph = phantom_2mm();
  osteomap::LabelVolume lab = osteomap::io::read_labels((ph / "phantom_seg-vert_msk.nii.gz").string());
  for (auto& v : lab.data)
    if (v != 0) v = 19;
  const std::string merged = d.str("merged.nii.gz");
  osteomap::io::write_labels(merged, lab);
  const std::string args =
      "--image " + q((ph / "phantom_ct.nii.gz").string()) + " --labels " + q(merged) + " --noise dilate6:0,1";
  const fs::path out = d.path() / "out";
  const Run r = run(d, "--quiet robustness " + args + " --out " + q(out.string()));
  INFO(r.err);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.err,
             Contains("every vertebra is one label under --convention total_mr (19): compared as plain "
                      "bones"));
  const Csv t = read_csv(out / "robustness.csv");
  REQUIRE_FALSE(t.rows.empty());
  const std::string stem = osteomap::label_stem(19, osteomap::LabelConvention::TotalMr);
  for (const auto& row : t.rows) REQUIRE(row.at("bone") == stem);
  CHECK(nlohmann::json::parse(read_text(out / "summary.json"))["spine"] == false);
  // Read as VerSe, label 19 is one "T12" 150 mm tall: refused, nothing written.
  const fs::path out2 = d.path() / "out2";
  const Run v = run(d, "--quiet robustness " + args + " --convention verse --out " + q(out2.string()));
  CHECK(v.rc == 2);
  CHECK_THAT(v.err, Contains("holds several vertebrae"));
  CHECK_FALSE(fs::exists(out2));
}

// End-to-end tests of `osteomap followup` on the wrist phantom written by `osteomap phantom wrist`: the
// tables, the meshes' properties, thread independence and bad input.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_support.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/core/volume.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"

using namespace osteomap::test;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

const fs::path& wrist_dir() {
  static TempDir d("cli_followup_phantom");
  static const fs::path p = [] {
    const fs::path out = d.path() / "wrist";
    const Run r = run(d, "--quiet phantom wrist --out " + q(out.string()) + " --seed 2");
    REQUIRE(r.rc == 0);
    return out;
  }();
  return p;
}

std::string inputs(const fs::path& w) {
  return "--baseline-image " + q((w / "baseline_image.nii.gz").string()) + " --baseline-labels " +
         q((w / "baseline_labels.nii.gz").string()) + " --followup-image " +
         q((w / "followup_image.nii.gz").string()) + " --followup-labels " +
         q((w / "followup_labels.nii.gz").string());
}

}  // namespace

TEST_CASE("cli: osteomap followup on the wrist phantom", "[cli][followup]") {
  TempDir d("cli_followup");
  const fs::path w = wrist_dir(), out = d.path() / "out";
  const Run r =
      run(d, "--quiet followup " + inputs(w) + " --convention wrist --only 2,7,9 --out " + q(out.string()));
  INFO(r.out << r.err);
  REQUIRE(r.rc == 0);
  CHECK(r.err.empty());
  const auto truth = nlohmann::json::parse(read_text(w / "wrist_phantom.json"));
  const Csv bones = read_csv(out / "bones.csv");
  REQUIRE(bones.rows.size() == 3);
  const char* names[3] = {"lunate", "capitate", "radius"};
  for (std::size_t i = 0; i < 3; ++i) {
    CHECK(bones.rows[i].at("name") == names[i]);
    CHECK(bones.rows[i].at("status") == "ok");
    CHECK(std::stod(bones.rows[i].at("rmse_mm")) < 0.3);
    CHECK(fs::is_regular_file(out / "meshes" / (std::string(names[i]) + ".ply")));
  }
  // Sites appear on bones with carved erosions only (the truth file lists them).
  std::map<int, int> carved;
  for (const auto& s : truth["sites"])
    if (!s["healing"].get<bool>()) ++carved[s["bone"].get<int>()];
  const Csv sites = read_csv(out / "sites.csv");
  for (const auto& s : sites.rows) CHECK(carved.count(std::stoi(s.at("label"))) == 1);
  for (std::size_t i = 0; i < 3; ++i) {
    const int label = std::stoi(bones.rows[i].at("label"));
    INFO(names[i]);
    CHECK((std::stoi(bones.rows[i].at("sites")) > 0) == (carved.count(label) == 1));
  }
  // Exactly the documented per-vertex results, nothing of the steps behind them (issue 11: map_texture's
  // external triple and v:map_status used to leak onto these meshes).
  CHECK(ply_vertex_properties(out / "meshes" / "capitate.ply") ==
        std::vector<std::string>{"dist_followup_mm", "followup_eps_0.2", "followup_eps_0.5", "followup_eps_1",
                                 "followup_evidence", "followup_product", "followup_site", "geom_norm",
                                 "geom_z", "intensity_baseline", "intensity_followup", "marrow_change",
                                 "oedema_site", "tex_change", "tex_change_z", "tex_diff", "tex_external_z"});
  osteomap::Mesh m;
  osteomap::io::read_mesh((out / "meshes" / "capitate.ply").string(), m);
  for (const char* p :
       {osteomap::prop::dist_followup_mm, osteomap::prop::geom_norm, osteomap::prop::tex_diff,
        osteomap::prop::intensity_baseline, osteomap::prop::intensity_followup,
        osteomap::prop::followup_product, "v:followup_eps_1", "v:followup_eps_0.5", "v:followup_eps_0.2"}) {
    INFO(p);
    CHECK(m.property_map<osteomap::VertexIndex, float>(p).second);
  }
  const auto js = nlohmann::json::parse(read_text(out / "summary.json"));
  REQUIRE(js["bones"].size() == 3);
  CHECK(js["bones"][0]["registration_details"]["transform_baseline_to_followup"].size() == 16);
  for (std::size_t i = 0; i < 3; ++i)  // the CSV row's fields, same names and values (issue 11)
    for (const auto& col : bones.header) {
      INFO(col);
      REQUIRE(js["bones"][i].contains(col));
      const auto& v = js["bones"][i][col];
      if (v.is_string()) CHECK(v.get<std::string>() == bones.rows[i].at(col));
    }
  // The transform used is the intensity-refined one, within 0.1 mm of the truth at the bone's corners-sized
  // ball (8 mm around the centroid) and 0.2 degree.
  for (std::size_t i = 0; i < 3; ++i) {
    const auto& jb = js["bones"][i];
    INFO(names[i] << ": " << jb["intensity_refinement"]["status"]);
    CHECK(bones.rows[i].at("intensity_refined") == "1");
    CHECK(bones.rows[i].at("intensity_status") == "ok");
    CHECK(jb["transform_source"] == "intensity");
    osteomap::Mat4 est, tru;
    for (int a = 0; a < 4; ++a)
      for (int c = 0; c < 4; ++c) {
        est(a, c) = jb["transform_baseline_to_followup"][std::size_t(4 * a + c)].get<double>();
        tru(a, c) = 0;
      }
    const int label = jb["label"].get<int>();
    osteomap::Vec3 centroid;
    for (const auto& tb : truth["bones"])
      if (tb["label"].get<int>() == label) {
        for (int a = 0; a < 4; ++a)
          for (int c = 0; c < 4; ++c)
            tru(a, c) = tb["transform"][std::size_t(a)][std::size_t(c)].get<double>();
        for (int a = 0; a < 3; ++a) centroid[a] = tb["centroid_mm"][std::size_t(a)].get<double>();
      }
    const osteomap::Mat3 dr = est.topLeftCorner<3, 3>() * tru.topLeftCorner<3, 3>().transpose();
    const double angle = std::acos(std::clamp(0.5 * (dr.trace() - 1), -1.0, 1.0)) * 180 / M_PI;
    const osteomap::Vec3 dc = est.topLeftCorner<3, 3>() * centroid + est.topRightCorner<3, 1>() -
                              tru.topLeftCorner<3, 3>() * centroid - tru.topRightCorner<3, 1>();
    CHECK(angle < 0.2);
    CHECK(dc.norm() + angle * M_PI / 180 * 8.0 < 0.1);
  }
  // --registration surface: the surface ICP alone (no refinement).
  const fs::path outs = d.path() / "outs";
  REQUIRE(
      run(d, "--quiet followup " + inputs(w) + " --only 2 --registration surface --out " + q(outs.string()))
          .rc == 0);
  const Csv sb = read_csv(outs / "bones.csv");
  REQUIRE(sb.rows.size() == 1);
  CHECK(sb.rows[0].at("intensity_refined") == "0");
  // --fit-intensity: the fitted follow-up gain is reported (same contrast here: about 1).
  const fs::path outf = d.path() / "outf";
  REQUIRE(
      run(d, "--quiet followup " + inputs(w) + " --only 2 --fit-intensity --out " + q(outf.string())).rc ==
      0);
  const Csv fb = read_csv(outf / "bones.csv");
  REQUIRE(fb.rows.size() == 1);
  CHECK(fb.rows[0].at("intensity_refined") == "1");
  CHECK(std::abs(std::stod(fb.rows[0].at("intensity_gain")) - 1.0) < 0.02);
  CHECK(nlohmann::json::parse(read_text(outs / "summary.json"))["bones"][0]["transform_source"] == "surface");

  const fs::path out1 = d.path() / "out1";
  REQUIRE(run(d, "--quiet --threads 1 followup " + inputs(w) + " --convention wrist --only 2,7,9 --out " +
                     q(out1.string()))
              .rc == 0);
  for (const char* f : {"bones.csv", "sites.csv", "summary.json", "meshes/capitate.ply"}) {
    INFO(f);
    CHECK(comparable_bytes(out1 / f) == comparable_bytes(out / f));  // summary.json: but its provenance
  }
}

TEST_CASE("cli: osteomap followup rejects bad input with one line and writes nothing", "[cli][followup]") {
  TempDir d("cli_followup_bad");
  const fs::path w = wrist_dir(), out = d.path() / "out";
  // A follow-up mask on another grid.
  const fs::path spine = d.path() / "spine";
  REQUIRE(run(d, "--quiet phantom spine --out " + q(spine.string()) + " --spacing 2,2,2").rc == 0);
  const std::string bad_grid = "--baseline-image " + q((w / "baseline_image.nii.gz").string()) +
                               " --baseline-labels " + q((w / "baseline_labels.nii.gz").string()) +
                               " --followup-image " + q((w / "followup_image.nii.gz").string()) +
                               " --followup-labels " + q((spine / "phantom_seg-vert_msk.nii.gz").string());
  const Run g = run(d, "--quiet followup " + bad_grid + " --out " + q(out.string()));
  CHECK(g.rc == 2);
  CHECK_THAT(g.err, Contains("phantom_seg-vert_msk.nii.gz"));
  CHECK(std::count(g.err.begin(), g.err.end(), '\n') == 1);
  // CT in HU is not an intensity in [0, 1] unless normalised.
  const std::string hu = "--baseline-image " + q((spine / "phantom_ct.nii.gz").string()) +
                         " --baseline-labels " + q((spine / "phantom_seg-vert_msk.nii.gz").string()) +
                         " --followup-image " + q((spine / "phantom_ct.nii.gz").string()) +
                         " --followup-labels " + q((spine / "phantom_seg-vert_msk.nii.gz").string());
  const Run h = run(d, "--quiet followup " + hu + " --out " + q(out.string()));
  CHECK(h.rc == 2);
  CHECK_THAT(h.err, Contains("phantom_ct.nii.gz") && Contains("[0, 1]"));
  const Run e = run(d, "--quiet followup " + inputs(w) + " --epsilon 1,x --out " + q(out.string()));
  CHECK(e.rc == 2);
  CHECK_THAT(e.err, Contains("--epsilon"));
  CHECK_FALSE(fs::exists(out));
}

// Issue 11: errors name the input they are about, through Error::input(), never by parsing the message.
TEST_CASE("cli: followup errors name the right file and the flag (regression, issue 11)", "[cli][followup]") {
  TempDir d("cli_followup_names");
  const fs::path w = wrist_dir(), out = d.path() / "out";
  // A label missing from the baseline mask is blamed on the baseline mask (it used to blame the follow-up
  // one).
  fs::path shrunk = d.path() / "baseline_without_2.nii.gz";
  {
    osteomap::LabelVolume b = osteomap::io::read_labels((w / "baseline_labels.nii.gz").string());
    for (auto& v : b.data)
      if (v == 2) v = 0;
    osteomap::io::write_labels(shrunk.string(), b, osteomap::io::NiftiDatatype::UInt8);
  }
  const std::string in = "--baseline-image " + q((w / "baseline_image.nii.gz").string()) +
                         " --baseline-labels " + q(shrunk.string()) + " --followup-image " +
                         q((w / "followup_image.nii.gz").string()) + " --followup-labels " +
                         q((w / "followup_labels.nii.gz").string());
  const Run r = run(d, "--quiet followup " + in + " --only 2 --out " + q(out.string()));
  CHECK(r.rc == 2);
  CHECK_THAT(r.err, Contains("baseline_without_2.nii.gz: label 2: not present in the mask"));
  CHECK_THAT(r.err, !Contains("followup_labels.nii.gz"));
  // An option the library checks is reported under the flag the user typed.
  const Run t = run(d, "--quiet followup " + inputs(w) + " --site-threshold 5 --out " + q(out.string()));
  CHECK(t.rc == 2);
  CHECK_THAT(t.err, Contains("--site-threshold: must lie in (-2, 3)"));
  const Run c = run(d, "--quiet followup " + inputs(w) + " --cap -1 --out " + q(out.string()));
  CHECK(c.rc == 2);
  CHECK_THAT(c.err, Contains("--cap:"));
  // The site depth and the marrow's district reference (issue 14) are named the same way.
  const Run dv =
      run(d, "--quiet followup " + inputs(w) + " --site-min-depth-voxels -1 --out " + q(out.string()));
  CHECK(dv.rc == 2);
  CHECK_THAT(dv.err, Contains("--site-min-depth-voxels: must be finite and >= 0"));
  const Run mf =
      run(d, "--quiet followup " + inputs(w) + " --marrow-district-factor -2 --out " + q(out.string()));
  CHECK(mf.rc == 2);
  CHECK_THAT(mf.err, Contains("--marrow-district-factor: must be finite and >= 0"));
  CHECK_FALSE(fs::exists(out));
}

// `osteomap report` on a data set (issue 13): the page of `spine --manifest`'s folder holds every subject's
// meshes, decoded here from the page and compared with the case folders' PLY files (vertex and face counts,
// every position within the quantisation bound, the faces exactly); a failed subject, a missing case folder
// and the subjects over --max-subjects are named in the page and on stderr; headless Chromium switches the
// subject. A cohort of 3 small spine phantoms and one truncated CT (~4 s).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli_support.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/report_html.h"

using namespace osteomap;
using namespace osteomap::test;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

//! s1..s3: spine phantoms (seeds 1-3, coarse grids, s2 coarser); broken: a truncated CT. `spine --manifest`
//! into DIR/ds.
void make_dataset(const TempDir& d) {
  std::string csv = "subject,image,labels,centroids\n";
  for (int s = 1; s <= 3; ++s) {
    const std::string ph = "ph" + std::to_string(s);
    // s2 on another grid: other meshes, so that a subject mixed up with another shows.
    const Run p = run(d, "--quiet phantom spine --out " + q(d.str(ph)) + " --seed " + std::to_string(s) +
                             (s == 2 ? " --spacing 2.5,2.5,2.5" : " --spacing 2,2,2.5"));
    REQUIRE(p.rc == 0);
    csv += "s" + std::to_string(s) + "," + ph + "/phantom_ct.nii.gz," + ph + "/phantom_seg-vert_msk.nii.gz," +
           ph + "/phantom_seg-subreg_ctd.json\n";
  }
  fs::create_directories(d.path() / "bad");
  const std::string ct = read_text(d.path() / "ph1" / "phantom_ct.nii.gz");
  write_text(d.path() / "bad" / "ct.nii.gz", ct.substr(0, ct.size() / 3));
  fs::copy_file(d.path() / "ph1" / "phantom_seg-vert_msk.nii.gz", d.path() / "bad" / "mask.nii.gz");
  csv += "broken,bad/ct.nii.gz,bad/mask.nii.gz,\n";
  write_text(d.path() / "cases.csv", csv);
  const Run r = run(d, "--quiet spine --manifest " + q(d.str("cases.csv")) + " --out " + q(d.str("ds")) +
                           " --no-stability --criteria internal --format ply,vtk");
  INFO(r.err);
  REQUIRE(r.rc == 3);  // broken failed, the others written
}

//! The JSON of <script id="osteomap-data"> in a report.
nlohmann::json page_data(const fs::path& html_file) {
  const std::string html = read_text(html_file);
  const std::string open = "<script type=\"application/json\" id=\"osteomap-data\">";
  const auto a = html.find(open);
  REQUIRE(a != std::string::npos);
  const auto b = html.find("</script>", a);
  REQUIRE(b != std::string::npos);
  return nlohmann::json::parse(html.substr(a + open.size(), b - a - open.size()));
}

//! An array of the page decoded as the page's JS does (io/report_html.h): base64, inflate, byte planes, the
//! zigzag delta with its stride.
std::vector<std::uint32_t> decode_array(const nlohmann::json& a) {
  const int elem = a.at("elem"), stride = a.at("stride");
  const std::string bytes = io::inflate_bytes(io::base64_decode(a.at("data").get<std::string>()));
  const std::size_t n = bytes.size() / std::size_t(elem);
  std::vector<std::uint32_t> x(n);
  for (std::size_t i = 0; i < n; ++i)
    for (int k = 0; k < elem; ++k)
      x[i] |= std::uint32_t(std::uint8_t(bytes[std::size_t(k) * n + i])) << (8 * k);
  const std::uint64_t mod = std::uint64_t(1) << (8 * elem);
  if (stride > 0)
    for (std::size_t i = std::size_t(stride); i < n; ++i) {
      const std::int64_t z = x[i], d = z % 2 ? -(z + 1) / 2 : z / 2;
      x[i] = std::uint32_t((std::int64_t(x[i - std::size_t(stride)]) + d + std::int64_t(mod)) %
                           std::int64_t(mod));
    }
  return x;
}

//! Compares a mesh of the page with its PLY file: counts, every position within step / 2, faces exact.
void check_mesh_against_ply(const nlohmann::json& data, const nlohmann::json& m, const fs::path& ply) {
  INFO(ply.string());
  Mesh mesh;
  io::read_mesh(ply.string(), mesh);
  REQUIRE(m.at("vertices").get<std::size_t>() == mesh.number_of_vertices());
  REQUIRE(m.at("faces").get<std::size_t>() == mesh.number_of_faces());
  const auto q = decode_array(data.at("arrays").at(m.at("pos").at("array").get<std::size_t>()));
  REQUIRE(q.size() == 3 * mesh.number_of_vertices());
  double worst = 0, bound = 0;
  for (VertexIndex v : mesh.vertices())
    for (int a = 0; a < 3; ++a) {
      const double step = m["pos"]["step"][a],
                   x = double(m["pos"]["min"][a]) + step * q[3 * std::size_t(v) + a];
      worst = std::max(worst, std::abs(x - mesh.point(v)[a]));
      bound = std::max(bound, 0.5 * step);
    }
  CHECK(worst <= bound * (1 + 1e-9) + 1e-12);
  const auto idx = decode_array(data.at("arrays").at(m.at("index").get<std::size_t>()));
  REQUIRE(idx.size() == 3 * mesh.number_of_faces());
  std::size_t k = 0, same = 0;
  for (FaceIndex f : mesh.faces())
    for (VertexIndex v : mesh.vertices_around_face(mesh.halfedge(f))) same += idx[k++] == std::uint32_t(v);
  CHECK(same == idx.size());
}

bool have_chromium() {
  return std::system("command -v chromium >/dev/null 2>&1") == 0;
}

}  // namespace

TEST_CASE("cli report: a data set's page has every subject's meshes, failed and missing subjects named",
          "[cli][report][cohort]") {
  TempDir d("cli_report_cohort");
  make_dataset(d);
  const fs::path ds = d.path() / "ds";
  const Run r = run(d, "--quiet report " + q(ds.string()));
  INFO(r.err);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.err, Contains("broken: failed: "));  // the failed subject on stderr, with its error
  CHECK_THAT(r.err, Contains("bad/ct.nii.gz: truncated"));
  CHECK_THAT(r.out,
             Contains("data set: 3 subject(s) or pair(s) with their meshes, 1 listed without (1 failed)"));
  const nlohmann::json data = page_data(ds / "report.html");
  REQUIRE(data.contains("cohort"));
  const auto& subjects = data["cohort"]["subjects"];
  REQUIRE(subjects.size() == 4);
  // The data-set section: the data set's tables and its cohort plots, no mesh.
  const auto& runs = data.at("runs");
  REQUIRE(runs.size() == 4);
  CHECK(runs[0]["meshes"].empty());
  std::vector<std::string> plots;
  for (const auto& p : runs[0]["plots"]) plots.push_back(p["name"]);
  CHECK(std::count(plots.begin(), plots.end(), "plots/cohort_th_internal.svg") == 1);
  CHECK(std::count(plots.begin(), plots.end(), "plots/th_internal.svg") == 1);
  int total_vertices = 0;
  for (int s = 1; s <= 3; ++s) {
    const std::string id = "s" + std::to_string(s);
    INFO(id);
    const auto& js = subjects[std::size_t(s - 1)];
    CHECK(js["subject"] == id);
    CHECK(js["status"] == "ok");
    const auto& run_ = runs.at(js["run"].get<std::size_t>());
    CHECK(run_["name"] == id);
    // Its meshes: one per PLY file of its case folder (the VTK twins not repeated), each equal to the file.
    std::map<std::string, fs::path> plys;
    for (const auto& e : fs::directory_iterator(ds / id / "meshes"))
      if (e.path().extension() == ".ply") plys["meshes/" + e.path().stem().string()] = e.path();
    REQUIRE(plys.size() == 5);
    REQUIRE(run_["meshes"].size() == plys.size());
    for (const auto& m : run_["meshes"]) {
      REQUIRE(plys.count(m["name"].get<std::string>()) == 1);
      check_mesh_against_ply(data, m, plys.at(m["name"].get<std::string>()));
      total_vertices += m["vertices"].get<int>();
    }
    // Its plots (the density curves) and its rows of the data set's vertebrae.csv.
    CHECK(run_["plots"].size() == 5);
    REQUIRE(run_["tables"].size() == 1);
    const std::string rows = run_["tables"][0]["text"];
    CHECK(std::count(rows.begin(), rows.end(), '\n') == 1 + 5);
  }
  CHECK(total_vertices > 3000);
  // The failed subject: listed with its error, no section.
  CHECK(subjects[3]["subject"] == "broken");
  CHECK(subjects[3]["run"] == -1);
  CHECK_THAT(subjects[3]["status"].get<std::string>(), Contains("bad/ct.nii.gz: truncated"));
  CHECK(subjects[3]["status"].get<std::string>().rfind("failed: ", 0) == 0);

  // A case folder deleted after the run: named on stderr and in the page, the other subjects shown.
  fs::copy(ds, d.path() / "ds2", fs::copy_options::recursive);
  fs::remove_all(d.path() / "ds2" / "s2");
  const Run r2 = run(d, "--quiet report " + q(d.str("ds2")));
  INFO(r2.err);
  REQUIRE(r2.rc == 0);
  CHECK_THAT(r2.err, Contains("s2: its case folder"));
  CHECK_THAT(r2.err, Contains("is missing"));
  const nlohmann::json data2 = page_data(d.path() / "ds2" / "report.html");
  CHECK(data2["runs"].size() == 3);
  CHECK(data2["cohort"]["subjects"][1]["run"] == -1);
  CHECK(data2["cohort"]["subjects"][1]["missing"].size() == 15);  // 5 x (PLY, VTK, density plot)
  CHECK(data2["cohort"]["subjects"][2]["run"].get<int>() > 0);

  // --max-subjects 1: s1's meshes only, s2 and s3 listed without them; the page is smaller.
  const Run r3 = run(d, "--quiet report --max-subjects 1 " + q(ds.string()));
  INFO(r3.err);
  REQUIRE(r3.rc == 0);
  CHECK_THAT(r3.err, Contains("2 subject(s) with meshes not included (--max-subjects 1)"));
  const nlohmann::json data3 = page_data(ds / "report.html");
  CHECK(data3["runs"].size() == 2);
  CHECK(data3["cohort"]["subjects"][2]["note"] == "not included (--max-subjects 1)");
}

TEST_CASE("cli report: headless Chromium switches the subject of a data set's page",
          "[cli][report][cohort][browser]") {
  if (!have_chromium()) {
    WARN("skipped: chromium not found (apt-get install chromium): the report was not tested in a browser");
    return;
  }
  TempDir d("cli_report_cohort_browser");
  make_dataset(d);
  const fs::path ds = d.path() / "ds";
  REQUIRE(run(d, "--quiet report " + q(ds.string())).rc == 0);
  const std::string dom = d.str("dom.html"), log = d.str("chromium.log");
  const std::string cmd =
      "timeout 60 chromium --headless=new --no-sandbox --disable-gpu --use-angle=swiftshader "
      "--enable-unsafe-swiftshader --enable-logging=stderr --no-first-run --user-data-dir=" +
      q(d.str("profile")) + " --virtual-time-budget=10000 --window-size=1280,900 --dump-dom " +
      q("file://" + (ds / "report.html").string() + "#cohort-test") + " >" + q(dom) + " 2>" + q(log);
  const int status = std::system(cmd.c_str());
  INFO(read_text(log));
  REQUIRE(WIFEXITED(status));
  REQUIRE(WEXITSTATUS(status) == 0);
  const std::string html = read_text(dom);
  const auto a = html.find("<pre id=\"selftest\"");
  REQUIRE(a != std::string::npos);
  const auto b = html.find('>', a), e = html.find("</pre>", a);
  REQUIRE((b != std::string::npos && e != std::string::npos));
  std::string text = html.substr(b + 1, e - b - 1);
  for (const auto& [from, to] : std::vector<std::pair<std::string, std::string>>{
           {"&lt;", "<"}, {"&gt;", ">"}, {"&quot;", "\""}, {"&amp;", "&"}})
    for (std::size_t at; (at = text.find(from)) != std::string::npos;) text.replace(at, from.size(), to);
  INFO(text);
  REQUIRE_FALSE(text.empty());
  const nlohmann::json t = nlohmann::json::parse(text);
  CHECK_FALSE(t.contains("error"));
  CHECK(t.at("errors").empty());
  CHECK(read_text(log).find("Uncaught") == std::string::npos);
  // Every subject in the selector (the failed one disabled) and in the list; the failed one listed.
  CHECK(t.at("subjects") == 4);
  CHECK(t.at("in_selector") == 4);
  CHECK(t.at("disabled") == 1);
  CHECK(t.at("rows") == 4);
  CHECK(t.at("failed_listed") == nlohmann::json::array({"broken"}));
  // s1 drawn, then s2 after the switch: the section's heading follows, the canvas is redrawn with bone.
  CHECK(t.at("first") == "s1");
  CHECK(t.at("second") == "s2");
  CHECK_THAT(t.at("heading_before").get<std::string>(), Contains("s1 · 5 mesh(es)"));
  CHECK_THAT(t.at("heading_after").get<std::string>(), Contains("s2 · 5 mesh(es)"));
  CHECK(t.at("selected_before") == "1");
  CHECK(t.at("selected_after") == "2");
  CHECK(t.at("foreground_before").get<int>() > 5000);
  CHECK(t.at("foreground_after").get<int>() > 5000);
  CHECK(t.at("changed_pixels").get<int>() > 100);
}

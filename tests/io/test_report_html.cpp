// The interactive report's file (io/report_html.h): its encoding helpers against known vectors, the meshes
// decoded back out of the HTML (by a decoder written here from the format's description, not the page's)
// within the quantisation bounds, nothing loaded from the network, determinism, and bad folders refused.
#include <CGAL/boost/graph/generators.h>
#include <CGAL/subdivision_method_3.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/report_html.h"
#include "support.h"

using namespace osteomap;
using osteomap::test::TempDir;
namespace fs = std::filesystem;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

void put(const fs::path& p, const std::string& text) {
  std::ofstream f(p, std::ios::binary);
  f << text;
  REQUIRE(f.good());
}

//! An icosphere off the origin (Loop subdivision: non-round coordinates) with a float grey level (one NaN),
//! an integer region 0..2, a linear voxel index (to be left out) and a follow-up ε map (to be left out).
Mesh bone(int levels, double radius) {
  Mesh m;
  CGAL::make_icosahedron(m, Point3(12.5, -40.25, 101.0), radius);
  CGAL::Subdivision_method_3::Loop_subdivision(m, CGAL::parameters::number_of_iterations(levels));
  auto hu = m.add_property_map<VertexIndex, float>("v:hu_internal", 0.f).first;
  auto region = m.add_property_map<VertexIndex, std::int32_t>("v:region", 0).first;
  auto voxel = m.add_property_map<VertexIndex, std::int32_t>("v:voxel_internal", 0).first;
  for (VertexIndex v : m.vertices()) {
    const Point3& p = m.point(v);
    hu[v] = float(300.0 + 250.0 * std::sin(0.3 * p.x()) * std::cos(0.2 * p.z()) + 0.123 * p.y());
    region[v] = p.z() > 105 ? 0 : p.y() > -40 ? 1 : 2;
    voxel[v] = int(v.idx()) * 1000;
  }
  hu[*m.vertices().begin()] = std::numeric_limits<float>::quiet_NaN();
  return m;
}

//! A folder that looks like the output of `osteomap map` (texture.csv, meshes, summary.json).
void write_map_folder(const fs::path& d) {
  fs::create_directories(d);
  io::write_mesh((d / "L1.ply").string(), bone(3, 20.0));
  io::write_mesh((d / "L1.vtk").string(), bone(3, 20.0));  // same stem: the PLY is shown, once
  io::write_mesh((d / "L2.ply").string(), bone(2, 11.0));
  put(d / "texture.csv", "bone,criterion,valid\nL1,internal,642\n");
  put(d / "summary.json", R"({"osteomap_version": "0.1.0", "note": "</script><script>alert(1)</script>"})");
}

//! The page's data block.
nlohmann::json page_data(const std::string& html) {
  const std::string open = "<script type=\"application/json\" id=\"osteomap-data\">";
  const auto a = html.find(open);
  REQUIRE(a != std::string::npos);
  const auto b = html.find("</script>", a);
  REQUIRE(b != std::string::npos);
  return nlohmann::json::parse(html.substr(a + open.size(), b - a - open.size()));
}

//! Decodes data.arrays[id] as the header describes it: base64, zlib, byte planes, zigzag deltas.
std::vector<std::uint32_t> decode(const nlohmann::json& data, int id) {
  const auto& a = data.at("arrays").at(id);
  const int elem = a.at("elem"), stride = a.at("stride");
  std::string bytes = io::base64_decode(a.at("data").get<std::string>());
  std::vector<std::uint32_t> out;
  if (!data.at("compressed").get<bool>()) {
    out.resize(bytes.size() / std::size_t(elem));
    for (std::size_t i = 0; i < out.size(); ++i)
      for (int k = 0; k < elem; ++k)
        out[i] |= std::uint32_t(static_cast<unsigned char>(bytes[i * elem + k])) << 8 * k;
    return out;
  }
  bytes = io::inflate_bytes(bytes);
  const std::size_t count = bytes.size() / std::size_t(elem);
  out.resize(count);
  for (std::size_t i = 0; i < count; ++i)
    for (int k = 0; k < elem; ++k)
      out[i] |= std::uint32_t(static_cast<unsigned char>(bytes[std::size_t(k) * count + i])) << 8 * k;
  const std::uint64_t modulus = std::uint64_t(1) << (8 * elem);
  if (stride > 0)
    for (std::size_t i = std::size_t(stride); i < count; ++i) {
      const std::int64_t z = out[i];
      const std::int64_t d = z % 2 ? -(z + 1) / 2 : z / 2;
      out[i] =
          std::uint32_t((std::int64_t(out[i - stride]) + d + std::int64_t(modulus)) % std::int64_t(modulus));
    }
  return out;
}

const nlohmann::json& mesh_entry(const nlohmann::json& data, const std::string& name) {
  for (const auto& run : data.at("runs"))
    for (const auto& m : run.at("meshes"))
      if (m.at("name") == name) return m;
  FAIL("no mesh " << name << " in the page");
  return data;
}

//! Checks a mesh of the page against the file it came from: positions within step/2, faces exact, the grey
//! level within its step/2 and NaN kept, the region exact, voxel indices left out.
void check_round_trip(const nlohmann::json& data, const nlohmann::json& m, const fs::path& file) {
  Mesh ref;
  io::read_mesh(file.string(), ref);
  REQUIRE(m.at("vertices").get<std::size_t>() == ref.number_of_vertices());
  REQUIRE(m.at("faces").get<std::size_t>() == ref.number_of_faces());
  const auto q = decode(data, m.at("pos").at("array"));
  REQUIRE(q.size() == 3 * ref.number_of_vertices());
  double worst = 0, bound = 0;
  for (int a = 0; a < 3; ++a) bound = std::max(bound, 0.5 * m.at("pos").at("step")[a].get<double>());
  for (VertexIndex v : ref.vertices())
    for (int a = 0; a < 3; ++a) {
      const double x = m.at("pos").at("min")[a].get<double>() +
                       m.at("pos").at("step")[a].get<double>() * q[3 * v.idx() + a];
      worst = std::max(worst, std::abs(x - ref.point(v)[a]));
    }
  CHECK(worst <= bound * (1 + 1e-9));
  CHECK(worst > 0);  // the coordinates are not on the grid: the bound is what is checked
  CHECK(bound <= data.at("position_error_mm").get<double>());
  // 40 mm bounding box / 65535 / 2: 0.3 µm
  CHECK(bound < 0.5e-3);
  const auto idx = decode(data, m.at("index"));
  std::vector<std::uint32_t> ref_idx;
  for (FaceIndex f : ref.faces())
    for (VertexIndex v : ref.vertices_around_face(ref.halfedge(f))) ref_idx.push_back(std::uint32_t(v.idx()));
  CHECK(idx == ref_idx);
  bool saw_hu = false, saw_region = false;
  for (const auto& p : m.at("properties")) {
    const std::string name = p.at("name");
    CHECK(name.rfind("voxel_", 0) != 0);
    const auto u = decode(data, p.at("array"));
    REQUIRE(u.size() == ref.number_of_vertices());
    const double lo = p.at("min"), step = p.at("step");
    if (name == "hu_internal") {
      saw_hu = true;
      CHECK_FALSE(p.contains("categories"));
      const auto hu = ref.property_map<VertexIndex, float>("v:hu_internal").first;
      double err = 0;
      for (VertexIndex v : ref.vertices()) {
        if (std::isnan(hu[v])) {
          CHECK(u[v.idx()] == 65535);
          continue;
        }
        err = std::max(err, std::abs(lo + step * u[v.idx()] - hu[v]));
      }
      CHECK(err <= 0.5 * step * (1 + 1e-6) + 1e-4);  // + float rounding of the stored value
      CHECK(step < 600.0 / 65534 * 1.01);
    }
    if (name == "region") {
      saw_region = true;
      REQUIRE(p.contains("categories"));
      CHECK(p.at("categories").size() == 3);
      CHECK(p.at("categories")[1].at("name") == "arch");
      const auto reg = ref.property_map<VertexIndex, std::int32_t>("v:region").first;
      for (VertexIndex v : ref.vertices()) CHECK(lo + step * u[v.idx()] == reg[v]);
    }
  }
  CHECK(saw_hu);
  CHECK(saw_region);
}

}  // namespace

TEST_CASE("report: base64 and zlib helpers against known vectors", "[io][report]") {
  CHECK(io::base64_encode("") == "");
  CHECK(io::base64_encode("f") == "Zg==");
  CHECK(io::base64_encode("fo") == "Zm8=");
  CHECK(io::base64_encode("foo") == "Zm9v");
  CHECK(io::base64_encode("foobar") == "Zm9vYmFy");
  CHECK(io::base64_encode(std::string("\xff\xfe\x00", 3)) == "//4A");
  for (const std::string s : {"", "f", "fo", "foo", "foob", "fooba", "foobar"})
    CHECK(io::base64_decode(io::base64_encode(s)) == s);
  CHECK_THROWS_AS(io::base64_decode("Zm9"), InvalidInput);
  CHECK_THROWS_AS(io::base64_decode("Zm9*"), InvalidInput);
  CHECK_THROWS_AS(io::base64_decode("Zg==Zg=="), InvalidInput);
  std::string bytes;
  for (int i = 0; i < 100000; ++i) bytes += char((i * 7919) % 251);
  const std::string z = io::deflate_bytes(bytes);
  CHECK(z.size() < bytes.size());
  CHECK(io::inflate_bytes(z) == bytes);
  CHECK_THROWS_AS(io::inflate_bytes(z.substr(0, z.size() / 2)), InvalidInput);
}

TEST_CASE("report: quantised values stay within half a step, integers exact, NaN kept", "[io][report]") {
  std::vector<double> v;
  for (int i = 0; i < 1000; ++i) v.push_back(-1000.0 + 3.14159 * i * i / 100.0);
  v.push_back(std::numeric_limits<double>::quiet_NaN());
  const io::QuantisedValues q = io::quantise_values(v, false);
  CHECK(q.min == -1000.0);
  CHECK(q.step == Approx((v[999] - v[0]) / 65534).epsilon(1e-12));
  for (std::size_t i = 0; i < 1000; ++i) CHECK(std::abs(q.value(i) - v[i]) <= 0.5 * q.step * (1 + 1e-9));
  CHECK(std::isnan(q.value(1000)));
  const io::QuantisedValues iq = io::quantise_values({-3, 7, 65000 - 3}, true);
  CHECK(iq.step == 1);
  CHECK(iq.value(0) == -3);
  CHECK(iq.value(1) == 7);
  CHECK(iq.value(2) == 64997);
}

TEST_CASE("report: the page's meshes decode back to the files within the quantisation bound",
          "[io][report]") {
  TempDir d("report");
  const fs::path dir = d.path() / "texture";
  write_map_folder(dir);
  for (const bool compress : {true, false}) {
    INFO("compress " << compress);
    io::ReportOptions o;
    o.compress = compress;
    const io::ReportResult r = io::write_report(dir.string(), o);
    CHECK(r.path == (dir / "report.html").string());
    CHECK(r.meshes == 2);  // L1.ply and L2.ply (L1.vtk is the same mesh)
    REQUIRE(r.runs.size() == 1);
    CHECK(r.runs[0] == "map .");
    const std::string html = slurp(r.path);
    CHECK(html.size() == r.bytes);
    const nlohmann::json data = page_data(html);
    CHECK(data.at("compressed").get<bool>() == compress);
    check_round_trip(data, mesh_entry(data, "L1"), dir / "L1.ply");
    check_round_trip(data, mesh_entry(data, "L2"), dir / "L2.ply");
    // The run's table and summary are in the page; the summary's "</script>" did not end the data block.
    const auto& run = data.at("runs").at(0);
    CHECK(run.at("tables").at(0).at("name") == "texture.csv");
    CHECK(run.at("tables").at(0).at("text") == "bone,criterion,valid\nL1,internal,642\n");
    CHECK(nlohmann::json::parse(run.at("summary").get<std::string>()).at("note") ==
          "</script><script>alert(1)</script>");
    CHECK(html.find("alert(1)</script>") == std::string::npos);
    // three.js is inlined, not referenced.
    CHECK(html.find("REVISION") != std::string::npos);
  }
}

TEST_CASE("report: nothing in the page loads from the network", "[io][report]") {
  TempDir d("report_net");
  write_map_folder(d.path());
  const std::string html = slurp(io::write_report(d.str()).path);
  // The markup without the inline scripts' text (three.js has "<source.children" in its code): no element
  // with a source or a link, every <script> inline, no <link>, <img>, <iframe>.
  std::string markup;
  int scripts = 0;
  for (std::size_t at = 0;;) {
    const auto open = html.find("<script", at);
    if (open == std::string::npos) {
      markup += html.substr(at);
      break;
    }
    const auto gt = html.find('>', open), close = html.find("</script>", open);
    REQUIRE(gt != std::string::npos);
    REQUIRE(close != std::string::npos);
    markup += html.substr(at, gt + 1 - at);
    at = close;
    ++scripts;
    markup += "</script>";
    at += 9;
  }
  CHECK(scripts == 3);  // three.js, the data, the page's code
  const std::regex element_with_source(
      R"(<(script|link|img|iframe|object|embed|source|audio|video)\b[^>]*\b(src|href|data)\s*=)",
      std::regex::icase);
  CHECK_FALSE(std::regex_search(markup, element_with_source));
  CHECK(markup.find("<link") == std::string::npos);
  for (const char* s :
       {"src=\"http", "src='http", "href=\"http", "href='http", "url(http", "@import", "src=\"//"})
    CHECK(html.find(s) == std::string::npos);
  // And the page forbids itself any fetch: the Content-Security-Policy allows only inline code and data:
  // URLs.
  CHECK(html.find("default-src 'none'") != std::string::npos);
}

TEST_CASE("report: same folder, same bytes, the arrays of repeated meshes are stored once", "[io][report]") {
  TempDir d("report_det");
  write_map_folder(d.path() / "texture");
  // A second sub-run with the same L1 geometry: a demo-like folder with two sections.
  fs::create_directories(d.path() / "meshes");
  io::write_mesh((d.path() / "meshes" / "L1.ply").string(), bone(3, 20.0));
  put(d.path() / "meshes" / "meshes.csv", "bone,faces\nL1,1280\n");
  const io::ReportResult a = io::write_report(d.str());
  const std::string first = slurp(a.path);
  const io::ReportResult b = io::write_report(d.str());
  CHECK(slurp(b.path) == first);
  REQUIRE(a.runs.size() == 2);
  CHECK(a.runs[0] == "mesh meshes");
  CHECK(a.runs[1] == "map texture");
  CHECK(a.meshes == 3);
  const nlohmann::json data = page_data(first);
  const auto& m0 = data.at("runs").at(0).at("meshes").at(0);
  const auto& m1 = data.at("runs").at(1).at("meshes").at(0);
  CHECK(m0.at("pos").at("array") == m1.at("pos").at("array"));
  CHECK(m0.at("index") == m1.at("index"));
  // positions + indices of L1 and L2, and two properties each: 8 arrays, L1's geometry not repeated.
  CHECK(a.arrays == 8);
}

TEST_CASE("report: a folder that is not an osteomap output, or has no mesh, is refused, nothing written",
          "[io][report]") {
  TempDir d("report_bad");
  put(d.path() / "notes.csv", "a,b\n1,2\n");
  CHECK_THROWS_AS(io::write_report(d.str()), InvalidInput);
  CHECK_FALSE(fs::exists(d.path() / "report.html"));
  put(d.path() / "texture.csv", "bone,criterion\n");
  try {
    io::write_report(d.str());
    FAIL("no exception");
  } catch (const InvalidInput& e) {
    CHECK(std::string(e.what()).find("no mesh") != std::string::npos);
  }
  CHECK_FALSE(fs::exists(d.path() / "report.html"));
  CHECK_THROWS_AS(io::write_report((d.path() / "absent").string()), InvalidInput);
  io::ReportOptions o;
  o.three_js = (d.path() / "no_three.min.js").string();
  io::write_mesh((d.path() / "L1.ply").string(), bone(1, 5.0));
  CHECK_THROWS_AS(io::write_report(d.str(), o), IoError);
  CHECK_FALSE(fs::exists(d.path() / "report.html"));
  // leftovers of the atomic write: none
  for (const auto& e : fs::directory_iterator(d.path()))
    CHECK(e.path().filename().string().find(".tmp") == std::string::npos);
}

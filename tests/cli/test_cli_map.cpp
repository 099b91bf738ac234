// End-to-end tests of `osteomap map`: grey levels of an image written here mapped onto the surfaces of a mask
// (--labels) or onto a mesh file (--mesh), the files it writes, the criteria and inside tests, bad input, and
// thread independence.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "cli_support.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"

using namespace osteomap;
using Catch::Matchers::Contains;
using osteomap::test::TempDir;
using namespace osteomap::test;
namespace fs = std::filesystem;

namespace {

//! The texture.csv row of (bone, criterion).
const std::map<std::string, std::string>& csv_row(const Csv& csv, const std::string& bone,
                                                  const std::string& crit) {
  for (const auto& r : csv.rows)
    if (r.at("bone") == bone && r.at("criterion") == crit) return r;
  FAIL("texture.csv has no row for " << bone << " / " << crit);
  return csv.rows.front();
}

//! Values of a float vertex property of a mesh read back from a file; fails when it is absent (or not float).
std::vector<float> float_property(const Mesh& m, const std::string& name) {
  const auto pm = m.property_map<VertexIndex, float>(name);
  INFO("property " << name);
  REQUIRE(pm.second);
  std::vector<float> out;
  for (auto v : m.vertices()) out.push_back(pm.first[v]);
  return out;
}
std::vector<int> int_property(const Mesh& m, const std::string& name) {
  const auto pm = m.property_map<VertexIndex, int>(name);
  INFO("property " << name);
  REQUIRE(pm.second);
  std::vector<int> out;
  for (auto v : m.vertices()) out.push_back(pm.first[v]);
  return out;
}
//! Mean and count of the non-NaN values.
std::pair<double, std::int64_t> mean_valid(const std::vector<float>& x) {
  double s = 0;
  std::int64_t n = 0;
  for (float v : x)
    if (!std::isnan(v)) {
      s += double(v);
      ++n;
    }
  return {n ? s / double(n) : std::nan(""), n};
}

// Two balls with a cortical shell, VerSe labels 20 (L1) and 22 (L3), on an anisotropic, rotated grid.
// HU: 1000 in the label's outer 3 mm, 220 deeper inside, 40 outside every label. The surfaces of
// `osteomap map` enclose exactly the label's voxel centres, and a vertex lies on a grid edge between a voxel
// of the label and one outside it, so its nearest inside voxel is in the shell (1000) and its nearest
// outside voxel in the tissue (40).
struct ShellCase {
  LabelVolume mask;
  ImageVolume image;
};
ShellCase shell_case() {
  const double a = 25.0 * 3.14159265358979323846 / 180.0;
  Mat4 A = Mat4::Identity();
  A.topLeftCorner<3, 3>() = Eigen::AngleAxisd(a, Vec3(0.3, 0.2, 1.0).normalized()).toRotationMatrix() *
                            Vec3(0.9, 1.0, 1.1).asDiagonal();
  A.topRightCorner<3, 1>() = Vec3(-31.0, 12.5, -7.25);
  const Grid g({62, 34, 32}, A);
  ShellCase c{LabelVolume(g, 0), ImageVolume(g, 40.f)};
  const double R = 11.0, shell = 3.0;
  const struct {
    int label;
    Vec3 centre_idx;
  } balls[] = {{20, Vec3(16.2, 16.6, 15.4)}, {22, Vec3(45.7, 17.1, 15.9)}};
  for (const auto& b : balls) {
    const Vec3 centre = g.to_world(b.centre_idx);
    for (std::int64_t k = 0; k < g.nz(); ++k)
      for (std::int64_t j = 0; j < g.ny(); ++j)
        for (std::int64_t i = 0; i < g.nx(); ++i) {
          const double r = (g.to_world(i, j, k) - centre).norm();
          if (r >= R) continue;
          c.mask.at(i, j, k) = b.label;
          c.image.at(i, j, k) = r < R - shell ? 220.f : 1000.f;
        }
  }
  return c;
}

struct Inputs {
  std::string image, mask;
  ShellCase c;
};
Inputs write_inputs(const TempDir& d) {
  Inputs in{d.str("in_ct.nii.gz"), d.str("in_mask.nii.gz"), shell_case()};
  io::write_image(in.image, in.c.image, io::NiftiDatatype::Int16);
  io::write_labels(in.mask, in.c.mask);
  return in;
}

//! Runs `osteomap --quiet ARGS --out OUT` with OUT absent, then with OUT an existing empty folder; each time:
//! exit code 2, nothing on stdout, one line on stderr containing every `needles`, and nothing written.
void expect_bad_input(const TempDir& d, const std::string& args, const std::vector<std::string>& needles) {
  static int n = 0;
  for (const bool pre_existing : {false, true}) {
    const fs::path out = d.path() / ("out_bad" + std::to_string(n++));
    if (pre_existing) fs::create_directories(out);
    const std::set<std::string> before = listing(d.path());
    const Run r = run(d, "--quiet " + args + " --out " + q(out.string()));
    INFO("osteomap --quiet " << args << (pre_existing ? " (output folder exists)" : ""));
    INFO("stderr: " << r.err);
    INFO("stdout: " << r.out);
    CHECK(r.rc == 2);
    CHECK(r.out.empty());
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
    for (const auto& s : needles) CHECK_THAT(r.err, Contains(s));
    if (pre_existing) {
      CHECK(fs::is_directory(out));
      CHECK(fs::is_empty(out));
    } else {
      CHECK(!fs::exists(out));
    }
    CHECK(listing(d.path()) == before);  // no temporary file beside the output folder either
    fs::remove_all(out);
  }
}

const std::vector<std::string> kTextureColumns{"bone",
                                               "label",
                                               "name",
                                               "criterion",
                                               "vertices",
                                               "valid",
                                               "missing",
                                               "mean",
                                               "median",
                                               "std",
                                               "p5",
                                               "p95",
                                               "outside_volume",
                                               "inside_method",
                                               "inside_reason",
                                               "euclidean_tie_rate",
                                               "boundary_offset_vox",
                                               "warnings"};

}  // namespace

TEST_CASE("cli map: --image --labels writes meshes with the texture and texture.csv", "[cli][map]") {
  TempDir d("cli_map");
  const Inputs in = write_inputs(d);
  const fs::path out = d.path() / "tex";
  const Run r = run(d, "--quiet map --image " + q(in.image) + " --labels " + q(in.mask) +
                           " --convention verse --out " + q(out.string()));
  INFO(r.out << r.err);
  REQUIRE(r.rc == 0);
  CHECK(r.err.empty());  // --quiet
  CHECK_THAT(r.out, Contains("mapped 2 surface(s)"));
  CHECK(listing(out) == std::set<std::string>{"L1.ply", "L1.vtk", "L3.ply", "L3.vtk", "meshes.csv",
                                              "summary.json", "texture.csv"});

  // Exactly the documented per-vertex results of the requested criteria (issue 11).
  CHECK(ply_vertex_properties(out / "L1.ply") ==
        std::vector<std::string>{"dist_euclidean_mm", "dist_external_mm", "dist_internal_mm", "hu_euclidean",
                                 "hu_external", "hu_internal", "map_status", "voxel_euclidean",
                                 "voxel_external", "voxel_internal"});
  const Csv csv = read_csv(out / "texture.csv");
  CHECK(csv.header == kTextureColumns);
  REQUIRE(csv.rows.size() == 6);  // 2 bones × 3 default criteria, in request order
  {                               // summary.json holds the same rows, from the same column list (issue 11)
    const auto js = nlohmann::json::parse(read_text(out / "summary.json"));
    REQUIRE(js["texture"].size() == 6);
    for (std::size_t i = 0; i < 6; ++i) {
      CHECK(js["texture"][i]["bone"] == csv.rows[i].at("bone"));
      CHECK(js["texture"][i]["criterion"] == csv.rows[i].at("criterion"));
      CHECK(std::to_string(js["texture"][i]["valid"].get<long long>()) == csv.rows[i].at("valid"));
    }
    CHECK(js["options"]["inside"] == "auto");
    CHECK(js["surfaces"].size() == 2);
  }
  const std::vector<std::string> crits{"euclidean", "internal", "external"};
  for (std::size_t i = 0; i < 6; ++i) {
    CHECK(csv.rows[i].at("bone") == (i < 3 ? "L1" : "L3"));
    CHECK(csv.rows[i].at("label") == (i < 3 ? "20" : "22"));
    CHECK(csv.rows[i].at("name") == (i < 3 ? "L1" : "L3"));
    CHECK(csv.rows[i].at("criterion") == crits[i % 3]);
    CHECK(csv.rows[i].at("inside_method") == "exact");  // auto on closed surfaces
  }
  const Csv meshes = read_csv(out / "meshes.csv");
  REQUIRE(meshes.rows.size() == 2);

  for (const std::string bone : {"L1", "L3"}) {
    INFO(bone);
    for (const std::string ext : {".ply", ".vtk"}) {
      INFO(ext);
      Mesh m;
      io::read_mesh((out / (bone + ext)).string(), m);
      const std::int64_t nv = std::int64_t(m.number_of_vertices());
      CHECK(nv > 1000);
      CHECK(std::to_string(nv) == csv_row(csv, bone, "internal").at("vertices"));
      CHECK(std::to_string(nv) == meshes.rows[bone == "L1" ? 0 : 1].at("vertices"));
      const auto hi = float_property(m, prop::hu_internal), hx = float_property(m, prop::hu_external),
                 he = float_property(m, prop::hu_euclidean);
      float_property(m, prop::dist_internal_mm);
      float_property(m, prop::dist_external_mm);
      float_property(m, prop::dist_euclidean_mm);
      const auto vi = int_property(m, prop::voxel_internal), vx = int_property(m, prop::voxel_external);
      const auto st = int_property(m, prop::map_status);
      CHECK(!m.property_map<VertexIndex, float>(prop::hu_normal).second);  // not requested
      // The file's values are the table's: same count, same mean (2 decimals in the table).
      for (const auto& [crit, values] : std::vector<std::pair<std::string, std::vector<float>>>{
               {"internal", hi}, {"external", hx}, {"euclidean", he}}) {
        INFO(crit);
        const auto& row = csv_row(csv, bone, crit);
        const auto [mean, valid] = mean_valid(values);
        CHECK(std::to_string(valid) == row.at("valid"));
        CHECK(row.at("missing") == "0");
        CHECK(mean == Approx(std::stod(row.at("mean"))).margin(0.006));
      }
      CHECK(mean_valid(hi).first == Approx(1000.0).margin(1e-9));  // the cortical shell
      CHECK(mean_valid(hx).first == Approx(40.0).margin(1e-9));    // the tissue around it
      const double me = mean_valid(he).first;
      CHECK(me > 40.0);
      CHECK(me < 1000.0);
      // Internal voxels are voxels of the bone's label, external voxels are not.
      const int label = bone == "L1" ? 20 : 22;
      std::int64_t wrong = 0;
      for (std::size_t v = 0; v < vi.size(); ++v) {
        wrong += vi[v] < 0 || in.c.mask.data[std::size_t(vi[v])] != label;
        wrong += vx[v] < 0 || in.c.mask.data[std::size_t(vx[v])] != 0;
        wrong += st[v] != 0;
      }
      CHECK(wrong == 0);
    }
  }
  CHECK(csv_row(csv, "L1", "internal").at("outside_volume") == "0");
  CHECK(std::stod(csv_row(csv, "L3", "internal").at("median")) == Approx(1000.0));
  CHECK(std::stod(csv_row(csv, "L3", "external").at("p95")) == Approx(40.0));

  SECTION("--mesh on a mesh file gives the values --labels gives on the same surface") {
    // The mask as the CLI sees it: NIfTI-1 stores the affine in float32, so the in-memory grid differs from
    // the file's by ~1e-7 mm/mm, enough to move a vertex across a tie between two voxel centres.
    const auto surfaces = extract_surfaces(io::read_labels(in.mask)).surfaces;
    REQUIRE(surfaces.size() == 2);
    const std::string mesh_path = d.str("in_bone.ply");
    io::write_mesh(mesh_path, *surfaces[1].mesh);  // label 22, the CLI's default extraction
    const fs::path out2 = d.path() / "tex_mesh";
    const Run r2 = run(
        d, "--quiet map --image " + q(in.image) + " --mesh " + q(mesh_path) + " --out " + q(out2.string()));
    INFO(r2.out << r2.err);
    REQUIRE(r2.rc == 0);
    CHECK(listing(out2) ==
          std::set<std::string>{"in_bone.ply", "in_bone.vtk", "summary.json", "texture.csv"});
    const Csv c2 = read_csv(out2 / "texture.csv");
    REQUIRE(c2.rows.size() == 3);
    CHECK(c2.rows[0].at("bone") == "in_bone");
    CHECK(c2.rows[0].at("label") == "0");
    CHECK(c2.rows[0].at("name").empty());
    Mesh from_mesh, from_labels;
    io::read_mesh((out2 / "in_bone.ply").string(), from_mesh);
    io::read_mesh((out / "L3.ply").string(), from_labels);
    REQUIRE(from_mesh.number_of_vertices() == from_labels.number_of_vertices());
    for (const char* p : {prop::voxel_internal, prop::voxel_external, prop::voxel_euclidean}) {
      const auto a = int_property(from_mesh, p), b = int_property(from_labels, p);
      std::int64_t differ = 0;
      for (std::size_t v = 0; v < a.size(); ++v) differ += a[v] != b[v];
      INFO(p << ": " << differ << " of " << a.size() << " vertices differ");
      CHECK(differ == 0);
    }
    for (const char* p : {prop::hu_internal, prop::hu_external, prop::hu_euclidean})
      CHECK(float_property(from_mesh, p) == float_property(from_labels, p));
    for (const auto& crit : crits)
      CHECK(csv_row(c2, "in_bone", crit).at("mean") == csv_row(csv, "L3", crit).at("mean"));
  }

  SECTION("--criteria normal --normal-depth 1,3 samples outside the surface, -3,-1 inside") {
    const fs::path o_out = d.path() / "normal_out", o_in = d.path() / "normal_in";
    const std::string base = "--quiet map --image " + q(in.image) + " --labels " + q(in.mask) +
                             " --convention verse --only 22 --format ply --criteria normal ";
    const Run ro = run(d, base + "--normal-depth 1,3 --out " + q(o_out.string()));
    INFO(ro.out << ro.err);
    REQUIRE(ro.rc == 0);
    REQUIRE(run(d, base + "--normal-depth -3,-1 --out " + q(o_in.string())).rc == 0);
    CHECK(listing(o_out) == std::set<std::string>{"L3.ply", "meshes.csv", "summary.json", "texture.csv"});
    Mesh mo, mi;
    io::read_mesh((o_out / "L3.ply").string(), mo);
    io::read_mesh((o_in / "L3.ply").string(), mi);
    const auto hno = float_property(mo, prop::hu_normal), hni = float_property(mi, prop::hu_normal);
    CHECK(!mo.property_map<VertexIndex, float>(prop::hu_internal).second);
    CHECK(!mo.property_map<VertexIndex, float>(prop::hu_euclidean).second);
    const auto dn = float_property(mo, "v:dist_normal_mm");
    const Csv c = read_csv(o_out / "texture.csv");
    REQUIRE(c.rows.size() == 1);
    CHECK(c.rows[0].at("criterion") == "normal");
    CHECK(c.rows[0].at("missing") == "0");
    const auto [mo_mean, mo_valid] = mean_valid(hno);
    CHECK(std::to_string(mo_valid) == c.rows[0].at("valid"));
    CHECK(mo_mean == Approx(std::stod(c.rows[0].at("mean"))).margin(0.006));
    CHECK(mean_valid(dn).first == Approx(2.0).margin(1e-6));  // mean sample depth of 1, 1.25, …, 3 mm
    // 1–3 mm out: mostly tissue; 1–3 mm in: mostly the 3 mm cortical shell.
    CHECK(mo_mean < 200.0);
    CHECK(mean_valid(hni).first > 700.0);
    CHECK(std::stod(c.rows[0].at("median")) < 100.0);
  }

  SECTION("--inside winding is reported in texture.csv and agrees with the exact test on closed surfaces") {
    const fs::path o = d.path() / "winding";
    const Run rw = run(d, "--quiet map --image " + q(in.image) + " --labels " + q(in.mask) +
                              " --convention verse --inside winding --format ply --out " + q(o.string()));
    INFO(rw.out << rw.err);
    REQUIRE(rw.rc == 0);
    const Csv c = read_csv(o / "texture.csv");
    REQUIRE(c.rows.size() == 6);
    for (const auto& row : c.rows) CHECK(row.at("inside_method") == "winding");
    for (const std::string bone : {"L1", "L3"}) {
      Mesh mw, me;
      io::read_mesh((o / (bone + ".ply")).string(), mw);
      io::read_mesh((out / (bone + ".ply")).string(), me);
      INFO(bone);
      CHECK(int_property(mw, prop::voxel_internal) == int_property(me, prop::voxel_internal));
      CHECK(int_property(mw, prop::voxel_external) == int_property(me, prop::voxel_external));
    }
  }

  SECTION("--threads 1 and --threads 2 write byte-identical files") {
    const fs::path o1 = d.path() / "t1", o2 = d.path() / "t2";
    const std::string args = "--quiet map --image " + q(in.image) + " --labels " + q(in.mask) +
                             " --convention verse --criteria euclidean,internal,external,normal --out ";
    REQUIRE(run(d, "--threads 1 " + args + q(o1.string())).rc == 0);
    REQUIRE(run(d, "--threads 2 " + args + q(o2.string())).rc == 0);
    const auto files = listing(o1);
    REQUIRE(files == listing(o2));
    REQUIRE(files.size() == 7);
    for (const auto& f : files) {
      INFO(f);
      const std::string b1 = comparable_bytes(o1 / f);  // summary.json: all but the provenance block
      CHECK(!b1.empty());
      CHECK(b1 == comparable_bytes(o2 / f));
    }
  }
}

TEST_CASE("cli map: progress goes to stderr, the summary to stdout", "[cli][map]") {
  TempDir d("cli_map_progress");
  const Inputs in = write_inputs(d);
  const fs::path out = d.path() / "tex";
  const Run r = run(
      d, "map --image " + q(in.image) + " --labels " + q(in.mask) + " --only 20 --out " + q(out.string()));
  INFO(r.out << r.err);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.err, Contains("mapping label_20"));
  CHECK_THAT(r.out, Contains("mapped 1 surface(s)"));
  CHECK_THAT(r.out, Contains("label_20"));
  CHECK_THAT(r.out, Contains("internal 1000.0"));
  CHECK_THAT(r.out, Contains("external 40.0"));
}

TEST_CASE("cli map: bad input exits 2, names the culprit and writes nothing", "[cli][map]") {
  TempDir d("cli_map_err");
  const Inputs in = write_inputs(d);
  const std::string base = "map --image " + q(in.image);

  SECTION("--image and --labels on different grids") {
    ImageVolume shifted = in.c.image;
    Mat4 A = shifted.grid.index_to_world();
    A(0, 3) += 1.0;  // 1 mm off
    shifted.grid = Grid(shifted.grid.dims(), A);
    const std::string p = d.str("in_shifted.nii.gz");
    io::write_image(p, shifted, io::NiftiDatatype::Int16);
    expect_bad_input(d, "map --image " + q(p) + " --labels " + q(in.mask), {p, in.mask, "different grids"});
  }
  SECTION("an open mesh with --inside exact") {
    // An open box (five faces of a cube, the top missing) around the centre of label 22.
    const Vec3 c = in.c.mask.grid.to_world(Vec3(45.7, 17.1, 15.9));
    std::ostringstream off;
    off << "OFF\n8 5 0\n";
    for (int v = 0; v < 8; ++v)
      off << c[0] + ((v & 1) ? 6 : -6) << " " << c[1] + ((v & 2) ? 6 : -6) << " " << c[2] + ((v & 4) ? 6 : -6)
          << "\n";
    off << "4 0 2 3 1\n4 0 1 5 4\n4 1 3 7 5\n4 3 2 6 7\n4 2 0 4 6\n";  // bottom and sides, outward; no top
    const std::string p = d.str("in_open.off");
    write_text(p, off.str());
    expect_bad_input(d, base + " --mesh " + q(p) + " --inside exact", {p, "closed"});
    // With the default (auto) the open mesh is mapped with the winding number.
    const fs::path out = d.path() / "out_open_auto";
    const Run r = run(d, "--quiet " + base + " --mesh " + q(p) + " --format ply --out " + q(out.string()));
    INFO(r.out << r.err);
    REQUIRE(r.rc == 0);
    const Csv csv = read_csv(out / "texture.csv");
    REQUIRE(csv.rows.size() == 3);
    CHECK(csv.rows[0].at("inside_method") == "winding");
    CHECK(!csv.rows[0].at("inside_reason").empty());
    fs::remove_all(out);
  }
  SECTION("an unknown criterion") {
    expect_bad_input(d, base + " --labels " + q(in.mask) + " --criteria euclidean,bogus", {"bogus"});
  }
  SECTION("neither --labels nor --mesh") {
    expect_bad_input(d, base, {"--labels", "--mesh"});
  }
  SECTION("both --labels and --mesh") {
    const std::string mesh_path = d.str("in_bone.ply");
    io::write_mesh(mesh_path, *extract_surfaces(in.c.mask).surfaces.at(0).mesh);
    expect_bad_input(d, base + " --labels " + q(in.mask) + " --mesh " + q(mesh_path), {"--mesh"});
  }
  SECTION("a label absent from the mask") {
    expect_bad_input(d, base + " --labels " + q(in.mask) + " --only 21", {in.mask, "label 21"});
  }
  SECTION("a corrupt mesh file") {
    const std::string p = d.str("in_corrupt.ply");
    write_text(p,
               "ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty double x\nend_header\n");
    expect_bad_input(d, base + " --mesh " + q(p), {p});
  }
}

TEST_CASE("cli map: --mesh D/bone.ply --out D is refused and writes nothing (regression, issue 17)",
          "[cli][map]") {
  TempDir d("cli_map_over_input");
  const Inputs in = write_inputs(d);
  const fs::path meshes = d.path() / "m";
  REQUIRE(
      run(d, "--quiet mesh --labels " + q(in.mask) + " --only 20 --format ply --out " + q(meshes.string()))
          .rc == 0);
  const fs::path bone = meshes / "label_20.ply";
  const std::string before = read_text(bone);
  const Run r = run(d, "--quiet map --image " + q(in.image) + " --mesh " + q(bone.string()) + " --out " +
                           q(meshes.string()));
  CHECK(r.rc == 2);
  CHECK_THAT(r.err, Contains("would replace the input"));
  CHECK(read_text(bone) == before);
  CHECK_FALSE(fs::exists(meshes / "texture.csv"));
  CHECK(listing(meshes) == std::set<std::string>{"label_20.ply", "meshes.csv", "summary.json"});
}

TEST_CASE("cli map: an untagged mesh that fits the image only as LPS is flagged (issue 12)", "[cli][map]") {
  // 3D Slicer writes LPS by default; a file without a SPACE tag is read as RAS. When the mesh then lies
  // outside the image while its LPS mirror lies inside, the user is told (stderr and summary.json).
  TempDir d("cli_map_lps_mirror");
  const Inputs in = write_inputs(d);
  const auto surfaces = extract_surfaces(io::read_labels(in.mask)).surfaces;
  const Mesh& m = *surfaces.at(0).mesh;
  std::ostringstream off;
  off.precision(17);
  off << "OFF\n" << m.number_of_vertices() << " " << m.number_of_faces() << " 0\n";
  for (auto v : m.vertices()) {
    const auto& p = m.point(v);
    off << -p.x() << " " << -p.y() << " " << p.z() << "\n";  // LPS coordinates, no tag
  }
  for (auto f : m.faces()) {
    off << "3";
    for (auto v : m.vertices_around_face(m.halfedge(f))) off << " " << std::size_t(v);
    off << "\n";
  }
  const std::string p = d.str("lps_bone.off");
  write_text(p, off.str());
  const fs::path out = d.path() / "out";
  const Run r =
      run(d, "--quiet map --image " + q(in.image) + " --mesh " + q(p) + " --out " + q(out.string()));
  INFO(r.out << r.err);
  // Every vertex lies outside the image as RAS: refused, and the message says what would fit.
  CHECK(r.rc == 2);
  CHECK_THAT(r.err, Contains("every vertex lies outside the image") && Contains("probably written in LPS") &&
                        Contains("SPACE=LPS") && Contains(p));
  CHECK_FALSE(fs::exists(out));
  // The RAS file of the same surface: no warning.
  const std::string ras = d.str("ras_bone.ply");
  io::write_mesh(ras, m);
  const Run r2 = run(d, "--quiet map --image " + q(in.image) + " --mesh " + q(ras) + " --out " +
                            q((d.path() / "out2").string()));
  REQUIRE(r2.rc == 0);
  CHECK(r2.err.find("LPS") == std::string::npos);
  CHECK(nlohmann::json::parse(read_text(d.path() / "out2" / "summary.json"))["warnings"].empty());
}

// Mesh files that 3D Slicer and VTK read right (issue 12, parts 1–2) and the reading modes (issue 15 part 4,
// issue 17): SPACE=RAS / SPACE=LPS tags written and honoured, every array in one VTK FIELD block, the strict
// and repair modes with their counts, inside-out meshes refused or reoriented, input properties named like
// osteomap's results renamed, a mesh with two properties of one name refused by the writer.
#include <CGAL/boost/graph/generators.h>
#include <CGAL/boost/graph/helpers.h>
#include <CGAL/subdivision_method_3.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/mesh_io.h"
#include "support.h"

using Catch::Matchers::Contains;
using namespace osteomap;
using osteomap::test::TempDir;
namespace fs = std::filesystem;

namespace {

std::string read_text(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

void write_text(const std::string& path, const std::string& s) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f << s;
}

std::string num17(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

//! A closed, outward icosphere (162 vertices) of radius 10 mm about (3, −4, 5).
Mesh sphere() {
  Mesh m;
  CGAL::make_icosahedron(m, Point3(0, 0, 0), 1.0);
  CGAL::Subdivision_method_3::Loop_subdivision(m, CGAL::parameters::number_of_iterations(2));
  for (const VertexIndex v : m.vertices()) {
    const Point3& p = m.point(v);
    const double r = std::sqrt(p.x() * p.x() + p.y() * p.y() + p.z() * p.z());
    m.point(v) = Point3(3 + 10 * p.x() / r, -4 + 10 * p.y() / r, 5 + 10 * p.z() / r);
  }
  return m;
}

struct Soup {
  std::vector<Point3> points;
  std::vector<std::vector<std::size_t>> faces;
};

Soup soup_of(const Mesh& m) {
  Soup s;
  for (const VertexIndex v : m.vertices()) s.points.push_back(m.point(v));
  for (const FaceIndex f : m.faces()) {
    std::vector<std::size_t> t;
    for (const VertexIndex v : CGAL::vertices_around_face(m.halfedge(f), m)) t.push_back(v.idx());
    s.faces.push_back(t);
  }
  return s;
}

//! ASCII PLY of a soup with an optional header comment and one float property per vertex ("value" = index).
std::string ply_text(const Soup& s, const std::string& comment = "", const std::string& prop = "value",
                     bool lps = false) {
  std::string t = "ply\nformat ascii 1.0\n" +
                  (comment.empty() ? std::string() : "comment " + comment + "\n") + "element vertex " +
                  std::to_string(s.points.size()) +
                  "\nproperty double x\nproperty double y\nproperty double z\nproperty float " + prop +
                  "\nelement face " + std::to_string(s.faces.size()) +
                  "\nproperty list uchar int vertex_indices\nend_header\n";
  for (std::size_t i = 0; i < s.points.size(); ++i) {
    const Point3& p = s.points[i];
    t += num17(lps ? -p.x() : p.x()) + " " + num17(lps ? -p.y() : p.y()) + " " + num17(p.z()) + " " +
         std::to_string(i) + "\n";
  }
  for (const auto& f : s.faces) {
    t += std::to_string(f.size());
    for (const std::size_t v : f) t += " " + std::to_string(v);
    t += "\n";
  }
  return t;
}

std::vector<std::size_t> face_vertices(const Mesh& m, FaceIndex f) {
  std::vector<std::size_t> t;
  for (const VertexIndex v : CGAL::vertices_around_face(m.halfedge(f), m)) t.push_back(v.idx());
  return t;
}

bool python_vtk_available() {
  return std::system("/usr/bin/python3 -c 'import vtk' >/dev/null 2>&1") == 0;
}

}  // namespace

// ======================================================================================= coordinate tags

TEST_CASE("mesh_io: every mesh written says SPACE=RAS where 3D Slicer looks for it", "[io][slicer]") {
  TempDir d("modes");
  const Mesh m = sphere();
  for (const char* ext : {".ply", ".vtk", ".obj", ".off"}) {
    INFO(ext);
    const std::string p = d.str(std::string("s") + ext);
    io::write_mesh(p, m);
    const std::string text = read_text(p);
    const std::string head = text.substr(0, 300);
    if (std::string(ext) == ".ply") CHECK(head.find("\ncomment SPACE=RAS\n") != std::string::npos);
    if (std::string(ext) == ".vtk") {
      // vtkDataReader::GetHeader() is line 2, the title: Slicer searches it for "SPACE=RAS".
      const std::size_t l1 = text.find('\n'), l2 = text.find('\n', l1 + 1);
      CHECK(text.substr(l1 + 1, l2 - l1 - 1).find("SPACE=RAS") != std::string::npos);
    }
    if (std::string(ext) == ".obj") CHECK(head.rfind("# ", 0) == 0);
    if (std::string(ext) == ".off") CHECK(head.rfind("OFF\n# ", 0) == 0);
    CHECK(head.find("SPACE=RAS") != std::string::npos);
    Mesh back;
    io::MeshReadReport rep;
    io::read_mesh(p, back, {}, &rep);
    CHECK(rep.space_tag == io::CoordinateSpace::Ras);
    CHECK_FALSE(rep.mirrored_from_lps);
    REQUIRE(back.number_of_vertices() == m.number_of_vertices());
    for (const VertexIndex v : m.vertices()) CHECK(back.point(v) == m.point(v));
  }
}

TEST_CASE("mesh_io: a Slicer-style LPS file reads to the same RAS coordinates and normals", "[io][slicer]") {
  TempDir d("modes");
  const Mesh m = sphere();
  const Soup s = soup_of(m);
  // PLY as Slicer writes it (comment SPACE=LPS), x and y negated.
  write_text(d.str("lps.ply"), ply_text(s, "SPACE=LPS", "value", true));
  write_text(d.str("ras.ply"), ply_text(s, "SPACE=RAS"));
  // VTK as Slicer writes it ("3D Slicer output. SPACE=LPS" title), with normals in LPS too.
  std::string vtk =
      "# vtk DataFile Version 4.2\n3D Slicer output. SPACE=LPS\nASCII\nDATASET POLYDATA\nPOINTS " +
      std::to_string(s.points.size()) + " double\n";
  for (const Point3& p : s.points) vtk += num17(-p.x()) + " " + num17(-p.y()) + " " + num17(p.z()) + "\n";
  vtk += "POLYGONS " + std::to_string(s.faces.size()) + " " + std::to_string(4 * s.faces.size()) + "\n";
  for (const auto& f : s.faces)
    vtk += "3 " + std::to_string(f[0]) + " " + std::to_string(f[1]) + " " + std::to_string(f[2]) + "\n";
  vtk += "POINT_DATA " + std::to_string(s.points.size()) + "\nNORMALS Normals double\n";
  for (const Point3& p : s.points)
    vtk += num17(-(p.x() - 3) / 10) + " " + num17(-(p.y() + 4) / 10) + " " + num17((p.z() - 5) / 10) + "\n";
  write_text(d.str("lps.vtk"), vtk);
  // OBJ as Slicer's exporter writes it (the comment line first).
  std::string obj = "# 3D Slicer output. SPACE=LPS\n";
  for (const Point3& p : s.points)
    obj += "v " + num17(-p.x()) + " " + num17(-p.y()) + " " + num17(p.z()) + "\n";
  for (const auto& f : s.faces)
    obj += "f " + std::to_string(f[0] + 1) + " " + std::to_string(f[1] + 1) + " " + std::to_string(f[2] + 1) +
           "\n";
  write_text(d.str("lps.obj"), obj);

  Mesh ras;
  io::read_mesh(d.str("ras.ply"), ras);
  // The values mapped from an image on the RAS mesh (euclidean, internal, external).
  ImageVolume img(Grid::axis_aligned({30, 30, 30}, Vec3(1, 1, 1), Vec3(-12, -19, -10)));
  for (std::size_t i = 0; i < img.data.size(); ++i) img.data[i] = float((i * 7919) % 1000);
  auto mapped = [&](Mesh m) {
    map_texture(m, img);
    std::vector<float> v;
    for (const char* p : {prop::hu_euclidean, prop::hu_internal, prop::hu_external})
      for (const VertexIndex x : m.vertices()) v.push_back(m.property_map<VertexIndex, float>(p).first[x]);
    return v;
  };
  const std::vector<float> ras_values = mapped(ras);
  CHECK(std::count_if(ras_values.begin(), ras_values.end(), [](float x) { return std::isnan(x); }) == 0);
  for (const char* f : {"lps.ply", "lps.vtk", "lps.obj"}) {
    INFO(f);
    Mesh lps;
    io::MeshReadReport rep;
    io::read_mesh(d.str(f), lps, {}, &rep);
    CHECK(rep.space_tag == io::CoordinateSpace::Lps);
    CHECK(rep.mirrored_from_lps);
    REQUIRE(lps.number_of_vertices() == ras.number_of_vertices());
    for (const VertexIndex v : ras.vertices()) CHECK(lps.point(v) == ras.point(v));  // negation is exact
    CHECK(mapped(lps) == ras_values);
    // Mirroring x and y is a rotation (det +1): the faces keep pointing outward.
    CHECK(rep.signed_volume_mm3 > 0);
    if (std::string(f) == "lps.vtk") {
      const auto n = lps.property_map<VertexIndex, Vector3>(prop::vertex_normal);
      REQUIRE(n.second);
      for (const VertexIndex v : ras.vertices()) {
        const Point3& p = ras.point(v);
        CHECK(n.first[v].x() == Approx((p.x() - 3) / 10).margin(1e-12));
        CHECK(n.first[v].y() == Approx((p.y() + 4) / 10).margin(1e-12));
      }
    }
  }
}

TEST_CASE("mesh_io: a mesh without tag is reported, and the LPS mirror test finds the mirrored one",
          "[io][slicer]") {
  TempDir d("modes");
  Soup s = soup_of(sphere());
  for (Point3& p : s.points) p = Point3(p.x() + 27, p.y() - 36, p.z());  // centre (30, −40, 5)
  write_text(d.str("untagged.ply"), ply_text(s));
  Mesh m;
  io::MeshReadReport rep;
  io::read_mesh(d.str("untagged.ply"), m, {}, &rep);
  CHECK(rep.space_tag == io::CoordinateSpace::Unknown);
  CHECK_FALSE(rep.mirrored_from_lps);
  REQUIRE_FALSE(rep.notes.empty());
  CHECK_THAT(rep.notes.front(), Contains("no SPACE tag"));
  // The sphere spans x ∈ [20, 40], y ∈ [−50, −30], z ∈ [−5, 15]; its LPS mirror x ∈ [−40, −20], y ∈ [30, 50].
  const Grid g = Grid::axis_aligned({23, 23, 23}, Vec3(1, 1, 1), Vec3(-41, 29, -6));
  const io::MirrorCheck c = io::check_lps_mirror(m, g);
  CHECK(c.inside_fraction == 0.0);
  CHECK(c.mirrored_inside_fraction == 1.0);
  CHECK(c.mirror_fits_better());
  const Grid around = Grid::axis_aligned({23, 23, 23}, Vec3(1, 1, 1), Vec3(19, -51, -6));
  CHECK(io::check_lps_mirror(m, around).inside_fraction == 1.0);
  CHECK_FALSE(io::check_lps_mirror(m, around).mirror_fits_better());
  // Reading untagged files as LPS (Slicer's assumption) when asked.
  io::MeshReadOptions o;
  o.untagged = io::CoordinateSpace::Lps;
  Mesh mirrored;
  io::read_mesh(d.str("untagged.ply"), mirrored, o, &rep);
  CHECK(rep.mirrored_from_lps);
  CHECK(mirrored.point(VertexIndex(7)) ==
        Point3(-m.point(VertexIndex(7)).x(), -m.point(VertexIndex(7)).y(), m.point(VertexIndex(7)).z()));
}

// ============================================================================================= VTK FIELD

TEST_CASE("mesh_io: VTK files hold every array in one FIELD block, NORMALS apart, and read back",
          "[io][vtk]") {
  TempDir d("modes");
  Mesh m = sphere();
  auto a = m.add_property_map<VertexIndex, float>("v:hu_internal", 0.f).first;
  auto b = m.add_property_map<VertexIndex, double>("v:dist_centroid_mm", 0.0).first;
  auto c = m.add_property_map<VertexIndex, std::int32_t>("v:region", 0).first;
  auto e = m.add_property_map<VertexIndex, std::uint8_t>("v:flag%x", 0).first;
  auto n = m.add_property_map<VertexIndex, Vector3>(prop::vertex_normal, Vector3(0, 0, 0)).first;
  for (const VertexIndex v : m.vertices()) {
    a[v] = float(v.idx()) * 0.5f - 20.f;
    b[v] = 1e-300 * double(v.idx()) + double(v.idx()) / 3.0;
    c[v] = std::int32_t(v.idx() % 3) - 1;
    e[v] = std::uint8_t(v.idx() * 5);
    n[v] = Vector3(0, 0, 1);
  }
  io::write_mesh(d.str("f.vtk"), m);
  const std::string text = read_text(d.str("f.vtk"));
  CHECK(text.find("FIELD FieldData 4\n") != std::string::npos);
  CHECK(text.find("SCALARS") == std::string::npos);
  CHECK(text.find("\nflag%25x 1 162 unsigned_char\n") != std::string::npos);  // '%' escaped as VTK does
  CHECK(text.find("NORMALS normals float") != std::string::npos);
  Mesh back;
  io::read_mesh(d.str("f.vtk"), back);
  for (const VertexIndex v : m.vertices()) {
    CHECK(back.property_map<VertexIndex, float>("v:hu_internal").first[v] == a[v]);
    CHECK(back.property_map<VertexIndex, double>("v:dist_centroid_mm").first[v] == b[v]);
    CHECK(back.property_map<VertexIndex, std::int32_t>("v:region").first[v] == c[v]);
    CHECK(back.property_map<VertexIndex, std::uint8_t>("v:flag%x").first[v] == e[v]);
  }

  if (!python_vtk_available()) {
    WARN(
        "skipped the vtkPolyDataReader check: /usr/bin/python3 has no vtk module (apt-get install "
        "python3-vtk9)");
    return;
  }
  // vtkPolyDataReader with default settings (no ReadAll...On): every array, by name, with its values.
  write_text(d.str("dump.py"),
             "import sys, vtk\n"
             "r = vtk.vtkPolyDataReader()\nr.SetFileName(sys.argv[1])\nr.Update()\n"
             "pd = r.GetOutput().GetPointData()\n"
             "for i in range(pd.GetNumberOfArrays()):\n"
             "    a = pd.GetArray(i)\n"
             "    print(a.GetName(), a.GetNumberOfComponents(), a.GetNumberOfTuples(), "
             "' '.join(repr(a.GetComponent(t, 0)) for t in range(a.GetNumberOfTuples())))\n");
  const std::string cmd = "/usr/bin/python3 \"" + d.str("dump.py") + "\" \"" + d.str("f.vtk") + "\" >\"" +
                          d.str("out.txt") + "\" 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  std::istringstream out(read_text(d.str("out.txt")));
  INFO(out.str().substr(0, 400));
  std::map<std::string, std::vector<double>> arrays;
  for (std::string line; std::getline(out, line);) {
    std::istringstream l(line);
    std::string name;
    int comps = 0;
    std::size_t tuples = 0;
    l >> name >> comps >> tuples;
    std::vector<double> v(tuples);
    for (double& x : v) l >> x;
    arrays[name] = v;
  }
  REQUIRE(arrays.size() == 5);  // four FIELD arrays and the normals
  for (const char* name : {"hu_internal", "dist_centroid_mm", "region", "flag%x"})
    REQUIRE(arrays.count(name));
  for (const VertexIndex v : m.vertices()) {
    CHECK(arrays["hu_internal"][v.idx()] == double(a[v]));
    CHECK(arrays["dist_centroid_mm"][v.idx()] == b[v]);
    CHECK(arrays["region"][v.idx()] == double(c[v]));
    CHECK(arrays["flag%x"][v.idx()] == double(e[v]));
  }
}

// ================================================================================ property names, writer

TEST_CASE("mesh_io: input properties named like osteomap results are renamed on request", "[io]") {
  TempDir d("modes");
  const Soup s = soup_of(sphere());
  // The input has hu_euclidean (as an earlier run wrote it) and in_hu_euclidean (so the new name skips it).
  std::string t = ply_text(s, "", "hu_euclidean");
  t.replace(t.find("property float hu_euclidean\n"), std::string("property float hu_euclidean\n").size(),
            "property float hu_euclidean\nproperty int in_hu_euclidean\nproperty int mine\n");
  std::string body = t.substr(t.find("end_header\n") + 11), head = t.substr(0, t.find("end_header\n") + 11),
              fixed;
  std::istringstream lines(body);
  std::size_t row = 0;
  for (std::string line; std::getline(lines, line); ++row)
    fixed += line + (row < s.points.size() ? " 7 8" : "") + "\n";
  write_text(d.str("in.ply"), head + fixed);
  Mesh plain;
  io::read_mesh(d.str("in.ply"), plain);  // default: names kept (our own files round-trip)
  CHECK(plain.property_map<VertexIndex, float>("v:hu_euclidean").second);
  io::MeshReadOptions o;
  o.rename_reserved_properties = true;
  Mesh m;
  io::MeshReadReport rep;
  io::read_mesh(d.str("in.ply"), m, o, &rep);
  CHECK_FALSE(m.property_map<VertexIndex, float>("v:hu_euclidean").second);
  const auto renamed = m.property_map<VertexIndex, float>("v:in_in_hu_euclidean");
  REQUIRE(renamed.second);
  CHECK(renamed.first[VertexIndex(9)] == 9.f);
  CHECK(m.property_map<VertexIndex, std::int32_t>("v:in_hu_euclidean").first[VertexIndex(9)] == 7);
  CHECK(m.property_map<VertexIndex, std::int32_t>("v:mine").first[VertexIndex(9)] == 8);
  REQUIRE(rep.renamed_properties.size() == 1);
  CHECK(rep.renamed_properties[0] ==
        std::make_pair(std::string("v:hu_euclidean"), std::string("v:in_in_hu_euclidean")));
  for (const char* n : {"v:hu_normal", "voxel_internal", "dist_euclidean_mm", "map_status", "region", "label",
                        "followup_eps_0.5", "normal_out"})
    CHECK(io::is_reserved_property_name(n));
  for (const char* n : {"v:mine", "value", "red", "nx", "hue"}) CHECK_FALSE(io::is_reserved_property_name(n));
}

TEST_CASE("mesh_io: two vertex properties of one name are refused by the writer", "[io]") {
  TempDir d("modes");
  Mesh m = sphere();
  m.add_property_map<VertexIndex, float>("v:hu_euclidean", 1.f);
  m.add_property_map<VertexIndex, double>("v:hu_euclidean", 2.0);  // Surface_mesh allows it (other type)
  for (const char* ext : {".ply", ".vtk"}) {
    try {
      io::write_mesh(d.str(std::string("dup") + ext), m);
      FAIL("written");
    } catch (const IoError& e) {
      CHECK_THAT(e.what(), Contains("two vertex properties are named 'v:hu_euclidean'"));
    }
    CHECK_FALSE(fs::exists(d.str(std::string("dup") + ext)));
  }
  CHECK_THROWS_AS(io::exported_vertex_properties(m), IoError);
}

// ================================================================================ strict and repair modes

TEST_CASE("mesh_io: an inside-out closed mesh is refused, or reoriented and reported", "[io][orientation]") {
  TempDir d("modes");
  Soup s = soup_of(sphere());
  for (auto& f : s.faces) std::reverse(f.begin(), f.end());
  write_text(d.str("inverted.ply"), ply_text(s));
  Mesh m;
  try {
    io::read_mesh(d.str("inverted.ply"), m);
    FAIL("an inside-out mesh was read as it is");
  } catch (const InvalidInput& e) {
    CHECK_THAT(e.what(), Contains("inverted.ply: closed mesh is inside-out"));
  }
  io::MeshReadOptions o;
  o.inverted = io::MeshReadOptions::Inverted::Reorient;
  io::MeshReadReport rep;
  io::read_mesh(d.str("inverted.ply"), m, o, &rep);
  CHECK(rep.reoriented);
  // The enclosed volume of the icosphere (inscribed in the 10 mm sphere): positive, a little under 4/3 π r³.
  CHECK(rep.signed_volume_mm3 > 0.9 * 4.0 / 3.0 * M_PI * 1000);
  CHECK(rep.signed_volume_mm3 < 4.0 / 3.0 * M_PI * 1000);
  // Every face is the file's face reversed; vertex properties stay on their vertex.
  std::size_t f = 0;
  for (const FaceIndex fi : m.faces()) {
    auto t = face_vertices(m, fi);
    auto want = s.faces[f++];
    std::reverse(want.begin(), want.end());
    std::rotate(want.begin(), std::find(want.begin(), want.end(), t[0]), want.end());
    CHECK(t == want);
  }
  CHECK(m.property_map<VertexIndex, float>("v:value").first[VertexIndex(11)] == 11.f);
}

TEST_CASE("mesh_io: repair mode — ten flipped faces, a non-manifold edge and vertex, degenerate faces",
          "[io][repair]") {
  TempDir d("modes");
  const Soup clean = soup_of(sphere());
  io::MeshReadOptions repair;
  repair.topology = io::MeshReadOptions::Topology::Repair;

  SECTION("ten flipped faces: strict refuses, repair reverses exactly those ten") {
    Soup s = clean;
    for (std::size_t k = 0; k < 10; ++k) std::reverse(s.faces[5 + 31 * k].begin(), s.faces[5 + 31 * k].end());
    write_text(d.str("flipped.ply"), ply_text(s));
    Mesh m;
    CHECK_THROWS_AS(io::read_mesh(d.str("flipped.ply"), m), InvalidInput);
    io::MeshReadReport rep;
    io::read_mesh(d.str("flipped.ply"), m, repair, &rep);
    CHECK(rep.repaired);
    CHECK(rep.faces_reversed == 10);  // faces 5, 36, …, 284
    CHECK(rep.vertices_duplicated == 0);
    CHECK_FALSE(rep.reoriented);
    CHECK(CGAL::is_closed(m));
    for (std::size_t f = 0; f < clean.faces.size(); ++f) {
      auto t = face_vertices(m, FaceIndex(Mesh::size_type(f)));
      auto want = clean.faces[f];
      std::rotate(want.begin(), std::find(want.begin(), want.end(), t[0]), want.end());
      CHECK(t == want);
    }
  }
  SECTION("face 0 flipped: the repair follows face 0 (319 reversed), then turns the mesh outward") {
    Soup s = clean;
    std::reverse(s.faces[0].begin(), s.faces[0].end());
    write_text(d.str("face0.ply"), ply_text(s));
    Mesh m;
    io::MeshReadReport rep;
    CHECK_THROWS_WITH(io::read_mesh(d.str("face0.ply"), m, repair, &rep), Contains("mesh is inside-out"));
    repair.inverted = io::MeshReadOptions::Inverted::Reorient;
    io::read_mesh(d.str("face0.ply"), m, repair, &rep);
    CHECK(rep.faces_reversed == 319);
    CHECK(rep.reoriented);
    CHECK(rep.signed_volume_mm3 > 0);
    for (std::size_t f = 0; f < clean.faces.size(); ++f) {
      auto t = face_vertices(m, FaceIndex(Mesh::size_type(f)));
      auto want = clean.faces[f];
      std::rotate(want.begin(), std::find(want.begin(), want.end(), t[0]), want.end());
      CHECK(t == want);
    }
  }
  SECTION("a fin on an edge (non-manifold edge) and a second sphere touching at a vertex") {
    Soup s = clean;
    // Fin: a triangle on edge (f0[0], f0[1]) of face 0 with a new vertex outside.
    const auto e = s.faces[0];
    s.points.emplace_back(3, -4, 25);
    s.faces.push_back({e[1], e[0], s.points.size() - 1});
    // Second sphere: translated so that its vertex 0 coincides with... joined at our vertex 0 by index.
    const std::size_t base = s.points.size();
    for (std::size_t i = 0; i < clean.points.size(); ++i) {
      const Point3& p = clean.points[i];
      const Point3& q0 = clean.points[0];
      s.points.emplace_back(2 * q0.x() - p.x(), 2 * q0.y() - p.y(), 2 * q0.z() - p.z());  // point reflection
    }
    for (const auto& f : clean.faces) {
      std::vector<std::size_t> g;
      for (const std::size_t v : f) g.push_back(v == 0 ? 0 : base + v);  // shares vertex 0 by index
      std::reverse(g.begin(), g.end());  // a point reflection (det −1) turns faces inward: reversed back
      s.faces.push_back(g);
    }
    write_text(d.str("nonmanifold.ply"), ply_text(s));
    Mesh m;
    try {
      io::read_mesh(d.str("nonmanifold.ply"), m);
      FAIL("strict mode read a non-manifold mesh");
    } catch (const InvalidInput& ex) {
      CHECK_THAT(ex.what(), Contains("non-manifold edge"));
    }
    io::MeshReadReport rep;
    io::read_mesh(d.str("nonmanifold.ply"), m, repair, &rep);
    CHECK(rep.repaired);
    CHECK(rep.non_manifold_edges >= 1);
    CHECK(rep.vertices_duplicated >= 1);
    CHECK(m.is_valid(false));
    CHECK(m.number_of_faces() == s.faces.size());
    // Every duplicate carries its original's property value (the file's vertex index).
    const auto value = m.property_map<VertexIndex, float>("v:value").first;
    for (const VertexIndex v : m.vertices()) {
      if (v.idx() < s.points.size()) {
        CHECK(value[v] == float(v.idx()));
      } else {
        const Point3& p = m.point(v);
        bool found = false;
        for (std::size_t i = 0; i < s.points.size() && !found; ++i)
          found = s.points[i] == p && value[v] == float(i);
        CHECK(found);
      }
    }
  }
  SECTION("faces with a repeated vertex are dropped and counted") {
    Soup s = clean;
    s.faces.push_back({3, 4, 3});
    s.faces.push_back({5, 6, 6, 7});
    write_text(d.str("degenerate.ply"), ply_text(s));
    Mesh m;
    CHECK_THROWS_AS(io::read_mesh(d.str("degenerate.ply"), m), InvalidInput);
    io::MeshReadReport rep;
    io::read_mesh(d.str("degenerate.ply"), m, repair, &rep);
    CHECK(rep.degenerate_faces_removed == 2);
    CHECK_FALSE(rep.repaired);  // what is left is the clean sphere
    CHECK(m.number_of_faces() == clean.faces.size());
  }
}

TEST_CASE("mesh_io: our own Surface_mesh builder equals CGAL's, at any valence", "[io]") {
  TempDir d("modes");
  // A bipyramid: two apices of valence N, plus a quad strip cut open (a border) and an isolated vertex.
  const std::size_t N = 3000;
  Soup s;
  s.points = {{0, 0, 10}, {0, 0, -10}};
  for (std::size_t i = 0; i < N; ++i)
    s.points.emplace_back(10 * std::cos(2 * M_PI * double(i) / double(N)),
                          10 * std::sin(2 * M_PI * double(i) / double(N)), 0);
  for (std::size_t i = 0; i < N; ++i) {
    s.faces.push_back({0, 2 + i, 2 + (i + 1) % N});
    if (i != 7) s.faces.push_back({1, 2 + (i + 1) % N, 2 + i});  // one face missing: a border
  }
  s.points.emplace_back(50, 50, 50);  // isolated
  write_text(d.str("bip.ply"), ply_text(s));
  Mesh m;
  io::read_mesh(d.str("bip.ply"), m);
  CHECK(m.is_valid(false));
  CHECK(m.number_of_vertices() == s.points.size());
  CHECK(m.number_of_faces() == s.faces.size());
  std::size_t border = 0;
  for (const auto h : m.halfedges()) border += m.is_border(h);
  CHECK(border == 3);
  CHECK(m.is_isolated(VertexIndex(Mesh::size_type(s.points.size() - 1))));
  for (std::size_t f = 0; f < s.faces.size(); ++f)
    CHECK(face_vertices(m, FaceIndex(Mesh::size_type(f))) == s.faces[f]);
  CHECK(CGAL::halfedges_around_target(m.halfedge(VertexIndex(0)), m).size() == N);
  CHECK(CGAL::halfedges_around_target(m.halfedge(VertexIndex(1)), m).size() == N);
}

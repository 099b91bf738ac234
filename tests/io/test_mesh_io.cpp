// Mesh reading and writing: round trips of PLY / VTK with every property type, OFF / OBJ geometry, STL soups,
// hand-made files of each supported layout (ASCII, binary little / big endian, VTK classic and 5.1), bad
// files, a check of our VTK output by VTK itself (when python3-vtk is installed), and the ManskeLab meshes.
#include <CGAL/boost/graph/generators.h>
#include <CGAL/boost/graph/helpers.h>
#include <CGAL/subdivision_method_3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <iterator>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/parallel.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/mesh_io.h"
#include "support.h"

using Catch::Matchers::Contains;
using osteomap::InvalidInput;
using osteomap::IoError;
using osteomap::Mesh;
using osteomap::Point3;
using osteomap::Vector3;
using osteomap::VertexIndex;
using osteomap::test::TempDir;
namespace io = osteomap::io;
namespace fs = std::filesystem;

namespace {

// ---------------------------------------------------------------------------------------------- file helpers

std::string read_text(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

void write_text(const std::string& path, const std::string& s) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(s.data(), std::streamsize(s.size()));
}

std::vector<std::string> dir_entries(const std::string& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

//! Appends the bytes of a value in the requested byte order.
template <class T>
void put(std::string& out, T v, bool big_endian) {
  unsigned char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  const std::uint16_t one = 1;
  const bool little = *reinterpret_cast<const unsigned char*>(&one) == 1;
  if (little == big_endian) std::reverse(b, b + sizeof(T));
  out.append(reinterpret_cast<const char*>(b), sizeof(T));
}

//! read_mesh must throw E (not just any error), with a one-line message that starts with the path.
template <class E>
void require_read_error(const std::string& path, const std::string& fragment = "") {
  Mesh m;
  try {
    io::read_mesh(path, m);
    FAIL("no exception reading " << path);
  } catch (const osteomap::Error& e) {
    const std::string msg = e.what();
    INFO(msg);
    CHECK(dynamic_cast<const E*>(&e) != nullptr);
    CHECK(msg.rfind(path + ": ", 0) == 0);
    CHECK(msg.find('\n') == std::string::npos);
    if (!fragment.empty()) CHECK_THAT(msg, Contains(fragment));
  }
}

// ---------------------------------------------------------------------------------------------- meshes

const Point3 kCentre(1.5, -2.25, 10.0);

//! Icosphere of radius 20 mm (162 vertices, 320 triangles): Loop subdivision gives non-round coordinates.
Mesh icosphere(int levels = 2) {
  Mesh m;
  CGAL::make_icosahedron(m, kCentre, 20.0);
  CGAL::Subdivision_method_3::Loop_subdivision(m, CGAL::parameters::number_of_iterations(levels));
  return m;
}

//! Properties of every exported type with known values, plus some that must not be exported.
void add_properties(Mesh& m) {
  auto hu = m.add_property_map<VertexIndex, float>(osteomap::prop::hu_internal, 0.f).first;
  auto dist = m.add_property_map<VertexIndex, double>(osteomap::prop::dist_followup_mm, 0.0).first;
  auto label = m.add_property_map<VertexIndex, std::int32_t>(osteomap::prop::label, 0).first;
  auto flags = m.add_property_map<VertexIndex, std::uint8_t>("v:flags", 0).first;
  auto eps = m.add_property_map<VertexIndex, float>("v:followup_eps_0.5", 0.f).first;
  auto normal =
      m.add_property_map<VertexIndex, Vector3>(osteomap::prop::vertex_normal, Vector3(0, 0, 0)).first;
  for (const VertexIndex v : m.vertices()) {
    const auto i = static_cast<int>(v.idx());
    hu[v] = float(i) * 0.37f - 50.f;
    dist[v] = std::sin(double(i)) / 3.0;
    label[v] = i * 7 - 500;
    flags[v] = std::uint8_t((i * 13) % 256);
    eps[v] = -float(i) / 7.f;
    const Vector3 d = m.point(v) - kCentre;
    normal[v] = d / std::sqrt(d.squared_length());
  }
  label[VertexIndex(0)] = std::numeric_limits<std::int32_t>::min();
  label[VertexIndex(1)] = std::numeric_limits<std::int32_t>::max();
  flags[VertexIndex(2)] = 255;
  dist[VertexIndex(3)] = 1e-300;
  // Not exported: unsupported types, other prefixes, face properties.
  m.add_property_map<VertexIndex, bool>("v:selected", true);
  m.add_property_map<VertexIndex, std::size_t>("v:big", 7);
  m.add_property_map<VertexIndex, float>("scratch:tmp", 1.f);
  m.add_property_map<osteomap::FaceIndex, int>("f:region", 3);
}

const std::vector<std::string> kExported = {"v:dist_followup_mm", "v:flags", "v:followup_eps_0.5",
                                            "v:hu_internal",      "v:label", "v:normal_out"};

template <class T>
bool has(const Mesh& m, const std::string& name) {
  return m.property_map<VertexIndex, T>(name).second;
}

template <class T>
std::vector<T> values(const Mesh& m, const std::string& name) {
  const auto [map, ok] = m.property_map<VertexIndex, T>(name);
  REQUIRE(ok);
  std::vector<T> out;
  for (const VertexIndex v : m.vertices()) out.push_back(map[v]);
  return out;
}

std::vector<Point3> points(const Mesh& m) {
  std::vector<Point3> out;
  for (const VertexIndex v : m.vertices()) out.push_back(m.point(v));
  return out;
}

//! Faces as vertex positions in the vertex order, each rotated to start at its smallest index, sorted.
std::vector<std::array<std::size_t, 3>> triangles(const Mesh& m) {
  std::vector<std::size_t> compact(m.num_vertices());
  std::size_t k = 0;
  for (const VertexIndex v : m.vertices()) compact[v.idx()] = k++;
  std::vector<std::array<std::size_t, 3>> out;
  for (const auto f : m.faces()) {
    std::vector<std::size_t> t;
    for (const VertexIndex v : CGAL::vertices_around_face(m.halfedge(f), m)) t.push_back(compact[v.idx()]);
    if (t.size() != 3) FAIL("face of " << t.size() << " vertices");
    std::rotate(t.begin(), std::min_element(t.begin(), t.end()), t.end());
    out.push_back({t[0], t[1], t[2]});
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::size_t border_halfedges(const Mesh& m) {
  std::size_t n = 0;
  for (const auto h : m.halfedges()) n += m.is_border(h) ? 1 : 0;
  return n;
}

//! Everything add_properties wrote is back, with the same types and values.
void check_properties(const Mesh& a, const Mesh& b, double normal_tol) {
  CHECK(io::exported_vertex_properties(b) == kExported);
  REQUIRE(has<float>(b, osteomap::prop::hu_internal));
  REQUIRE(has<double>(b, osteomap::prop::dist_followup_mm));
  REQUIRE(has<std::int32_t>(b, osteomap::prop::label));
  REQUIRE(has<std::uint8_t>(b, "v:flags"));
  REQUIRE(has<float>(b, "v:followup_eps_0.5"));
  REQUIRE(has<Vector3>(b, osteomap::prop::vertex_normal));
  CHECK_FALSE(has<double>(b, osteomap::prop::hu_internal));
  CHECK_FALSE(has<float>(b, osteomap::prop::dist_followup_mm));
  CHECK(values<float>(a, osteomap::prop::hu_internal) == values<float>(b, osteomap::prop::hu_internal));
  CHECK(values<double>(a, osteomap::prop::dist_followup_mm) ==
        values<double>(b, osteomap::prop::dist_followup_mm));
  CHECK(values<std::int32_t>(a, osteomap::prop::label) == values<std::int32_t>(b, osteomap::prop::label));
  CHECK(values<std::uint8_t>(a, "v:flags") == values<std::uint8_t>(b, "v:flags"));
  CHECK(values<float>(a, "v:followup_eps_0.5") == values<float>(b, "v:followup_eps_0.5"));
  const auto na = values<Vector3>(a, osteomap::prop::vertex_normal);
  const auto nb = values<Vector3>(b, osteomap::prop::vertex_normal);
  REQUIRE(na.size() == nb.size());
  double worst = 0;
  for (std::size_t i = 0; i < na.size(); ++i)
    worst = std::max(worst, std::sqrt((na[i] - nb[i]).squared_length()));
  CHECK(worst <= normal_tol);
  for (const char* gone : {"v:selected", "v:big", "scratch:tmp"}) {
    INFO(gone);
    CHECK_FALSE(has<bool>(b, gone));
    CHECK_FALSE(has<std::size_t>(b, gone));
    CHECK_FALSE(has<float>(b, gone));
  }
}

const char* kTetraPly =
    "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
    "element face 4\nproperty list uchar int vertex_indices\nend_header\n"
    "0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";

std::string tetra_ply_with(const std::string& vertex3, const std::string& face3) {
  return std::string(
             "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
             "element face 4\nproperty list uchar int vertex_indices\nend_header\n"
             "0 0 0\n1 0 0\n0 1 0\n") +
         vertex3 + "\n3 0 2 1\n3 0 1 3\n3 0 3 2\n" + face3 + "\n";
}

std::string tetra_off_with(const std::string& vertex3, const std::string& face3) {
  return "OFF\n4 4 6\n0 0 0\n1 0 0\n0 1 0\n" + vertex3 + "\n3 0 2 1\n3 0 1 3\n3 0 3 2\n" + face3 + "\n";
}

//! A PLY (ASCII) of points and triangles, for the topology tests.
std::string ply_of(const std::vector<std::array<double, 3>>& pts,
                   const std::vector<std::vector<int>>& faces) {
  std::ostringstream s;
  s << "ply\nformat ascii 1.0\nelement vertex " << pts.size()
    << "\nproperty double x\nproperty double y\nproperty double z\nelement face " << faces.size()
    << "\nproperty list uchar int vertex_indices\nend_header\n";
  for (const auto& p : pts) s << p[0] << " " << p[1] << " " << p[2] << "\n";
  for (const auto& f : faces) {
    s << f.size();
    for (const int i : f) s << " " << i;
    s << "\n";
  }
  return s.str();
}

bool python_vtk_available() {
  return std::system("/usr/bin/python3 -c \"import vtk\" >/dev/null 2>&1") == 0;
}

}  // namespace

// ================================================================================================ contract

TEST_CASE("mesh_io: exported_vertex_properties lists v: properties sorted by name, normals last", "[io]") {
  Mesh m = icosphere(0);
  CHECK(io::exported_vertex_properties(m).empty());  // only v:point, v:connectivity, v:removed
  add_properties(m);
  CHECK(io::exported_vertex_properties(m) == kExported);
  // A v:normal_out of another type is not a normal and is not exported.
  Mesh other = icosphere(0);
  other.add_property_map<VertexIndex, int>("v:normal_out", 1);
  CHECK(io::exported_vertex_properties(other).empty());
}

// ================================================================================================ round
// trips

TEST_CASE("mesh_io: PLY round trip keeps coordinates exactly, faces and every property type", "[io]") {
  TempDir d("meshio");
  Mesh a = icosphere();
  add_properties(a);
  const std::string path = d.str("sphere.ply");
  io::write_mesh(path, a);
  CHECK(dir_entries(d.str()) == std::vector<std::string>{"sphere.ply"});  // no temporary left behind
  Mesh b;
  io::read_mesh(path, b);
  REQUIRE(b.number_of_vertices() == 162);
  REQUIRE(b.number_of_faces() == 320);
  CHECK(points(b) == points(a));
  CHECK(triangles(b) == triangles(a));
  check_properties(a, b, 1e-6);  // normals are written as float

  SECTION("header layout") {
    const std::string s = read_text(path);
    const std::string header = s.substr(0, s.find("end_header\n") + 11);
    CHECK_THAT(header, Contains("format binary_little_endian 1.0\n"));
    CHECK_THAT(header,
               Contains("element vertex 162\nproperty double x\nproperty double y\nproperty double z\n"
                        "property double dist_followup_mm\nproperty uchar flags\n"
                        "property float followup_eps_0.5\nproperty float hu_internal\nproperty int label\n"
                        "property float nx\nproperty float ny\nproperty float nz\n"
                        "element face 320\nproperty list uchar int vertex_indices\nend_header\n"));
    CHECK(s.size() == header.size() + 162 * (24 + 8 + 1 + 4 + 4 + 4 + 12) + 320 * 13);
  }
}

TEST_CASE("mesh_io: write_meshes writes the bytes of write_mesh, several files at once", "[io]") {
  // Oracle: mesh_bytes of each file (what write_mesh writes one at a time). A failure is the first file's
  // in the list, whatever the order in which the files were written.
  TempDir d("meshio_many");
  std::vector<Mesh> meshes;
  for (int l = 0; l < 4; ++l) {
    meshes.push_back(icosphere(l % 3));
    add_properties(meshes.back());
  }
  std::vector<io::MeshFile> files;
  for (std::size_t i = 0; i < meshes.size(); ++i)
    for (const char* ext : {".ply", ".vtk"})
      files.push_back({d.str("m" + std::to_string(i) + ext), &meshes[i]});
  for (const int threads : {1, 2}) {
    osteomap::ThreadLimit limit(threads);
    io::write_meshes(files);
    for (const auto& f : files) {
      INFO(f.path << ", " << threads << " threads");
      CHECK(read_text(f.path) == io::mesh_bytes(f.path, *f.mesh));
    }
  }
  CHECK(dir_entries(d.str()).size() == files.size());  // no temporary left behind
  std::vector<io::MeshFile> bad = files;
  bad.insert(bad.begin() + 3, {d.str("no_dir/a.ply"), &meshes[0]});
  bad.push_back({d.str("x.stl"), &meshes[0]});
  CHECK_THROWS_WITH(io::write_meshes(bad), Contains("no_dir/a.ply"));
}

TEST_CASE("mesh_io: VTK round trip keeps coordinates exactly, faces and every property type", "[io]") {
  TempDir d("meshio");
  Mesh a = icosphere();
  add_properties(a);
  const std::string path = d.str("sphere.vtk");
  io::write_mesh(path, a);
  Mesh b;
  io::read_mesh(path, b);
  REQUIRE(b.number_of_vertices() == 162);
  REQUIRE(b.number_of_faces() == 320);
  CHECK(points(b) == points(a));  // POINTS double
  CHECK(triangles(b) == triangles(a));
  check_properties(a, b, 1e-6);

  SECTION("legacy 4.2 binary layout") {
    const std::string s = read_text(path);
    CHECK(s.rfind("# vtk DataFile Version 4.2\n", 0) == 0);
    CHECK_THAT(s, Contains("\nBINARY\nDATASET POLYDATA\nPOINTS 162 double\n"));
    CHECK_THAT(s, Contains("\nPOLYGONS 320 1280\n"));
    // Every array in one FIELD block (a default vtkPolyDataReader sees them all), normals as NORMALS.
    CHECK_THAT(s, Contains("\nPOINT_DATA 162\nFIELD FieldData 5\n"));
    CHECK_THAT(s, Contains("\ndist_followup_mm 1 162 double\n"));
    CHECK_THAT(s, Contains("\nflags 1 162 unsigned_char\n"));
    CHECK_THAT(s, Contains("\nlabel 1 162 int\n"));
    CHECK(s.find("SCALARS") == std::string::npos);
    CHECK_THAT(s, Contains("\nNORMALS normals float\n"));
    CHECK(s.find("v:") == std::string::npos);
    // Big-endian: the first POINTS double is the x of vertex 0.
    const std::size_t at = s.find("POINTS 162 double\n") + 18;
    std::uint64_t raw = 0;
    for (int k = 0; k < 8; ++k) raw = (raw << 8) | static_cast<unsigned char>(s[at + std::size_t(k)]);
    double x;
    std::memcpy(&x, &raw, 8);
    CHECK(x == a.point(VertexIndex(0)).x());
  }
}

TEST_CASE("mesh_io: OFF and OBJ round trip the geometry exactly", "[io]") {
  TempDir d("meshio");
  const Mesh a = icosphere();
  for (const char* name : {"sphere.off", "sphere.obj", "SPHERE.OFF"}) {
    INFO(name);
    io::write_mesh(d.str(name), a);
    Mesh b;
    io::read_mesh(d.str(name), b);
    CHECK(b.number_of_vertices() == a.number_of_vertices());
    CHECK(b.number_of_faces() == a.number_of_faces());
    CHECK(points(b) == points(a));
    CHECK(triangles(b) == triangles(a));
  }
}

TEST_CASE("mesh_io: writers number vertices compactly when the mesh has removed elements", "[io]") {
  TempDir d("meshio");
  Mesh a;
  const VertexIndex v0 = a.add_vertex(Point3(0, 0, 0));
  const VertexIndex lone = a.add_vertex(Point3(9, 9, 9));
  const VertexIndex v1 = a.add_vertex(Point3(1, 0, 0));
  const VertexIndex v2 = a.add_vertex(Point3(0, 1, 0));
  const VertexIndex v3 = a.add_vertex(Point3(0, 0, 1));
  a.add_face(v0, v2, v1);
  a.add_face(v0, v1, v3);
  a.add_face(v0, v3, v2);
  a.add_face(v1, v2, v3);
  auto w = a.add_property_map<VertexIndex, double>("v:w", 0.0).first;
  w[v0] = 0.5;
  w[v1] = 1.5;
  w[v2] = 2.5;
  w[v3] = 3.5;
  a.remove_vertex(lone);
  REQUIRE(a.has_garbage());
  for (const char* name : {"t.ply", "t.vtk", "t.off", "t.obj"}) {
    INFO(name);
    io::write_mesh(d.str(name), a);
    Mesh b;
    io::read_mesh(d.str(name), b);
    REQUIRE(b.number_of_vertices() == 4);
    CHECK(b.number_of_faces() == 4);
    CHECK(points(b) == points(a));
    CHECK(triangles(b) == triangles(a));
    CHECK(border_halfedges(b) == 0);
    if (std::string(name) == "t.ply" || std::string(name) == "t.vtk")
      CHECK(values<double>(b, "v:w") == std::vector<double>{0.5, 1.5, 2.5, 3.5});
  }
}

TEST_CASE("mesh_io: read_mesh replaces the mesh only on success", "[io]") {
  TempDir d("meshio");
  Mesh a = icosphere(1);
  add_properties(a);
  write_text(d.str("tetra.ply"), kTetraPly);
  write_text(d.str("bad.ply"), tetra_ply_with("0 0 nan", "3 1 2 3"));
  Mesh m = a;
  CHECK_THROWS_AS(io::read_mesh(d.str("bad.ply"), m), InvalidInput);
  CHECK(m.number_of_vertices() == a.number_of_vertices());
  CHECK(io::exported_vertex_properties(m) == kExported);
  io::read_mesh(d.str("tetra.ply"), m);
  CHECK(m.number_of_vertices() == 4);
  CHECK(m.number_of_faces() == 4);
  CHECK(io::exported_vertex_properties(m).empty());  // the old properties are gone
  CHECK(m.properties<VertexIndex>().size() == 3);    // v:connectivity, v:point, v:removed
}

// ================================================================================================ PLY
// reading

TEST_CASE("mesh_io: ASCII PLY of every scalar type maps properties by the documented rule", "[io]") {
  TempDir d("meshio");
  // A cube of 6 quads (triangulated into 12 triangles), each vertex carrying one property of every PLY type.
  std::ostringstream s;
  s << std::setprecision(17);
  s << "ply\r\nformat ascii 1.0\r\ncomment made by hand\r\nobj_info nothing\r\nelement vertex 8\r\n"
       "property float32 x\r\nproperty float32 y\r\nproperty float32 z\r\n"
       "property char c\r\nproperty int8 c8\r\nproperty uchar uc\r\nproperty uint8 u8\r\n"
       "property short s\r\nproperty int16 s16\r\nproperty ushort us\r\nproperty uint16 us16\r\n"
       "property int i\r\nproperty int32 i32\r\nproperty uint ui\r\nproperty uint32 ui32\r\n"
       "property float f\r\nproperty float64 d\r\nproperty double dd\r\n"
       "property list uchar float texcoords\r\n"
       "element face 6\r\nproperty uchar red\r\nproperty list uchar uint vertex_indices\r\n"
       "property list int int extra\r\n"
       "element edge 2\r\nproperty int vertex1\r\nproperty int vertex2\r\nend_header\r\n";
  for (int v = 0; v < 8; ++v) {
    s << (v & 1) << " " << ((v >> 1) & 1) << " " << ((v >> 2) & 1) << " ";
    s << -v << " " << -2 * v << " " << 250 + v % 6 << " " << v << " ";
    s << -1000 * v << " " << 32767 - v << " " << 65535 - v << " " << v << " ";
    s << -100000 * v << " " << 2147483647 - v << " " << 4000000 + v << " " << v << " ";
    s << 0.25 * v << " " << 0.1 * v << " " << -1e-310 << " 2 0.5 0.75\r\n";
  }
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads)
    s << "200 4 " << q[0] << " " << q[1] << " " << q[2] << " " << q[3] << " 1 -7\r\n";
  s << "0 1\r\n2 3\r\n";
  write_text(d.str("cube.ply"), s.str());

  Mesh m;
  io::read_mesh(d.str("cube.ply"), m);
  REQUIRE(m.number_of_vertices() == 8);
  CHECK(m.number_of_faces() == 12);
  CHECK(CGAL::is_triangle_mesh(m));
  CHECK(border_halfedges(m) == 0);
  for (const char* n : {"v:c", "v:c8", "v:s", "v:s16", "v:us", "v:us16", "v:i", "v:i32", "v:ui", "v:ui32"}) {
    INFO(n);
    CHECK(has<std::int32_t>(m, n));
  }
  CHECK(has<std::uint8_t>(m, "v:uc"));
  CHECK(has<std::uint8_t>(m, "v:u8"));
  CHECK(has<float>(m, "v:f"));
  CHECK(has<double>(m, "v:d"));
  CHECK(has<double>(m, "v:dd"));
  CHECK_FALSE(has<float>(m, "v:texcoords"));  // list properties of vertices are skipped
  CHECK(io::exported_vertex_properties(m).size() == 15);
  const auto c = values<std::int32_t>(m, "v:c8");
  const auto uc = values<std::uint8_t>(m, "v:uc");
  const auto us = values<std::int32_t>(m, "v:us");
  const auto i32 = values<std::int32_t>(m, "v:i32");
  const auto f = values<float>(m, "v:f");
  const auto dd = values<double>(m, "v:d");
  for (int v = 0; v < 8; ++v) {
    CHECK(c[std::size_t(v)] == -2 * v);
    CHECK(uc[std::size_t(v)] == 250 + v % 6);
    CHECK(us[std::size_t(v)] == 65535 - v);
    CHECK(i32[std::size_t(v)] == 2147483647 - v);
    CHECK(f[std::size_t(v)] == 0.25f * float(v));
    CHECK(dd[std::size_t(v)] == 0.1 * v);
  }
}

TEST_CASE("mesh_io: binary big-endian PLY with int counts and normals", "[io]") {
  TempDir d("meshio");
  std::string s =
      "ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
      "property float z\nproperty double nx\nproperty double ny\nproperty double nz\nproperty short t\n"
      "element face 4\nproperty list int int vertex_indices\nend_header\n";
  const float xyz[4][3] = {{0, 0, 0}, {1.5f, 0, 0}, {0, 1.5f, 0}, {0, 0, 1.5f}};
  for (int v = 0; v < 4; ++v) {
    for (const float x : xyz[v]) put<float>(s, x, true);
    for (int k = 0; k < 3; ++k) put<double>(s, k == v % 3 ? 1.0 : 0.0, true);
    put<std::int16_t>(s, std::int16_t(-300 * v), true);
  }
  const int faces[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  for (const auto& f : faces) {
    put<std::int32_t>(s, 3, true);
    for (const int i : f) put<std::int32_t>(s, i, true);
  }
  write_text(d.str("tet.ply"), s);
  Mesh m;
  io::read_mesh(d.str("tet.ply"), m);
  REQUIRE(m.number_of_vertices() == 4);
  CHECK(m.number_of_faces() == 4);
  CHECK(m.point(VertexIndex(3)) == Point3(0, 0, 1.5));
  CHECK(values<std::int32_t>(m, "v:t") == std::vector<std::int32_t>{0, -300, -600, -900});
  const auto n = values<Vector3>(m, "v:normal_out");
  CHECK(n[1] == Vector3(0, 1, 0));
  CHECK(io::exported_vertex_properties(m) == std::vector<std::string>{"v:t", "v:normal_out"});
}

TEST_CASE("mesh_io: PLY uint values beyond int32 are InvalidInput", "[io]") {
  TempDir d("meshio");
  std::string s = kTetraPly;
  s.replace(s.find("property float z\n") + 17, 0, "property uint big\n");
  for (const char* row : {"0 0 0\n", "1 0 0\n", "0 1 0\n", "0 0 1\n"}) {
    const std::string r(row);
    s.replace(s.find(r, s.find("end_header")), r.size(), r.substr(0, r.size() - 1) + " 4294967295\n");
  }
  write_text(d.str("big.ply"), s);
  require_read_error<InvalidInput>(d.str("big.ply"), "int32");
}

// ================================================================================================ VTK
// reading

TEST_CASE("mesh_io: ASCII VTK, classic layout, with field, cell and point data", "[io]") {
  TempDir d("meshio");
  std::string zeros;
  for (int i = 0; i < 24; ++i) zeros += "0 ";
  const std::string file =
      "# vtk DataFile Version 3.0\ncube with everything\nASCII\n\nDATASET POLYDATA\n"
      "FIELD FieldData 1\nTIME 1 1 double\n0.5\n"
      "POINTS 8 float\n0 0 0 1 0 0 0 1 0 1 1 0\n0 0 1 1 0 1 0 1 1 1 1 1\n"
      "POLYGONS 6 30\n4 0 2 3 1\n4 4 5 7 6\n4 0 1 5 4\n4 2 6 7 3\n4 0 4 6 2\n4 1 3 7 5\n"
      "LINES 1 3\n2 0 7\nVERTICES 1 2\n1 3\n"
      "CELL_DATA 8\nSCALARS cellid int 1\nLOOKUP_TABLE default\n0 1 2 3 4 5 6 7\n"
      "NORMALS cellnormals float\n" +
      zeros +
      "\n"
      "POINT_DATA 8\nSCALARS temp float\nLOOKUP_TABLE default\n0.5 1.5 2.5 3.5 4.5 5.5 6.5 7.5\n"
      "SCALARS rgb unsigned_char 3\nLOOKUP_TABLE default\n" +
      zeros +
      "\n"
      "SCALARS mask bit 1\nLOOKUP_TABLE default\n0 1 0 1 1 0 0 1\n"
      "SCALARS id%20number long 1\nLOOKUP_TABLE default\n-4 -3 -2 -1 0 1 2 3\n"
      "COLOR_SCALARS col 3\n" +
      zeros +
      "\n"
      "VECTORS vel double\n" +
      zeros +
      "\n"
      "NORMALS nrm float\n1 0 0 0 1 0 0 0 1 1 0 0 0 1 0 0 0 1 1 0 0 0 1 0\n"
      "TEXTURE_COORDINATES tc 2 float\n0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n"
      "LOOKUP_TABLE my_table 2\n0 0 0 1 1 1 1 1\n"
      "FIELD FieldData 3\nweight 1 8 double\n0.125 0.25 0.375 0.5 0.625 0.75 0.875 1\n"
      "NULL_ARRAY\nuv 2 8 float\n0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n";
  write_text(d.str("cube.vtk"), file);
  Mesh m;
  io::read_mesh(d.str("cube.vtk"), m);
  REQUIRE(m.number_of_vertices() == 8);
  CHECK(m.number_of_faces() == 12);
  CHECK(border_halfedges(m) == 0);
  CHECK(values<float>(m, "v:temp") == std::vector<float>{0.5f, 1.5f, 2.5f, 3.5f, 4.5f, 5.5f, 6.5f, 7.5f});
  CHECK(values<std::uint8_t>(m, "v:mask") == std::vector<std::uint8_t>{0, 1, 0, 1, 1, 0, 0, 1});
  CHECK(values<std::int32_t>(m, "v:id number") == std::vector<std::int32_t>{-4, -3, -2, -1, 0, 1, 2, 3});
  CHECK(values<double>(m, "v:weight") == std::vector<double>{0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 1});
  CHECK(values<Vector3>(m, "v:normal_out")[2] == Vector3(0, 0, 1));
  CHECK(io::exported_vertex_properties(m) ==
        std::vector<std::string>{"v:id number", "v:mask", "v:temp", "v:weight", "v:normal_out"});
}

TEST_CASE("mesh_io: ASCII VTK, 5.1 layout with OFFSETS, CONNECTIVITY and METADATA", "[io]") {
  TempDir d("meshio");
  write_text(d.str("tet.vtk"),
             "# vtk DataFile Version 5.1\nvtk output\nASCII\nDATASET POLYDATA\n"
             "POINTS 4 double\n0 0 0 1 0 0 0 1 0\n0 0 1\n"
             "METADATA\nINFORMATION 2\nNAME L2_NORM_RANGE LOCATION vtkDataArray\nDATA 2 0 1\n"
             "NAME L2_NORM_FINITE_RANGE LOCATION vtkDataArray\nDATA 2 0 1\n\n"
             "VERTICES 1 0\nOFFSETS vtktypeint64\n0\nCONNECTIVITY vtktypeint64\n\n"
             "POLYGONS 5 12\nOFFSETS vtktypeint64\n0 3 6 9 12\nCONNECTIVITY vtktypeint64\n"
             "0 2 1 0 1 3 0 3 2 1 2 3\n"
             "POINT_DATA 4\nFIELD FieldData 1\nvalue 1 4 int\n10 20 30 40\n"
             "METADATA\nCOMPONENT_NAMES\nvalue\n\n");
  Mesh m;
  io::read_mesh(d.str("tet.vtk"), m);
  REQUIRE(m.number_of_vertices() == 4);
  CHECK(m.number_of_faces() == 4);
  CHECK(border_halfedges(m) == 0);
  CHECK(values<std::int32_t>(m, "v:value") == std::vector<std::int32_t>{10, 20, 30, 40});
}

TEST_CASE("mesh_io: binary VTK, 5.1 layout with float points and int64 offsets", "[io]") {
  TempDir d("meshio");
  std::string s = "# vtk DataFile Version 5.1\nvtk output\nBINARY\nDATASET POLYDATA\nPOINTS 4 float\n";
  const float xyz[12] = {0, 0, 0, 1.25f, 0, 0, 0, 1.25f, 0, 0, 0, 1.25f};
  for (const float x : xyz) put<float>(s, x, true);
  s += "\nPOLYGONS 5 12\nOFFSETS vtktypeint64\n";
  for (const std::int64_t o : {0, 3, 6, 9, 12}) put<std::int64_t>(s, o, true);
  s += "\nCONNECTIVITY vtktypeint64\n";
  for (const std::int64_t i : {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3}) put<std::int64_t>(s, i, true);
  s += "\nPOINT_DATA 4\nSCALARS s double 1\nLOOKUP_TABLE default\n";
  for (const double v : {0.1, 0.2, 0.3, 0.4}) put<double>(s, v, true);
  s += "\nSCALARS b unsigned_char\nLOOKUP_TABLE default\n";
  for (const std::uint8_t v : {9, 10, 13, 32}) s.push_back(char(v));  // bytes that look like white space
  s += "\nVECTORS vv float\n";
  for (int k = 0; k < 12; ++k) put<float>(s, 1.f, true);
  s += "\n";
  write_text(d.str("tet.vtk"), s);
  Mesh m;
  io::read_mesh(d.str("tet.vtk"), m);
  REQUIRE(m.number_of_vertices() == 4);
  CHECK(m.number_of_faces() == 4);
  CHECK(m.point(VertexIndex(1)) == Point3(1.25, 0, 0));
  CHECK(values<double>(m, "v:s") == std::vector<double>{0.1, 0.2, 0.3, 0.4});
  CHECK(values<std::uint8_t>(m, "v:b") == std::vector<std::uint8_t>{9, 10, 13, 32});
}

TEST_CASE("mesh_io: VTK triangle strips become triangles", "[io]") {
  TempDir d("meshio");
  write_text(d.str("strip.vtk"),
             "# vtk DataFile Version 2.0\nstrip\nASCII\nDATASET POLYDATA\nPOINTS 5 float\n"
             "0 0 0 0 1 0 1 0 0 1 1 0 2 0 0\nTRIANGLE_STRIPS 1 6\n5 0 1 2 3 4\n");
  Mesh m;
  io::read_mesh(d.str("strip.vtk"), m);
  CHECK(m.number_of_vertices() == 5);
  CHECK(m.number_of_faces() == 3);
  CHECK(CGAL::is_valid_polygon_mesh(m));
}

TEST_CASE("mesh_io: VTK files written by VTK itself, and our VTK file read by VTK", "[io]") {
  if (!python_vtk_available()) {
    WARN("skipped: /usr/bin/python3 has no vtk module (apt-get install python3-vtk9)");
    return;
  }
  TempDir d("meshio");
  SECTION("vtkPolyDataReader reads our binary 4.2 file") {
    Mesh a = icosphere();
    add_properties(a);
    io::write_mesh(d.str("ours.vtk"), a);
    write_text(d.str("check.py"),
               "import sys, vtk\n"
               "r = vtk.vtkPolyDataReader()\nr.SetFileName(sys.argv[1])\nr.ReadAllScalarsOn()\n"
               "r.ReadAllNormalsOn()\nr.Update()\npd = r.GetOutput()\n"
               "pdata = pd.GetPointData()\n"
               "print(pd.GetNumberOfPoints(), pd.GetNumberOfPolys(), pdata.GetNumberOfArrays())\n"
               "print(repr(pd.GetPoint(4)[0]), repr(pd.GetPoint(4)[1]), repr(pd.GetPoint(4)[2]))\n"
               "print(pdata.GetArray('label').GetValue(5), pdata.GetArray('label').GetDataTypeAsString())\n"
               "print(pdata.GetArray('flags').GetValue(7), "
               "pdata.GetArray('flags').GetDataTypeAsString().replace(' ', '_'))\n"
               "print(repr(pdata.GetArray('dist_followup_mm').GetValue(3)))\n"
               "print(repr(pdata.GetNormals().GetTuple3(6)[2]))\n"
               "ids = vtk.vtkIdList()\npd.GetCellPoints(10, ids)\n"
               "print(ids.GetNumberOfIds(), ids.GetId(0), ids.GetId(1), ids.GetId(2))\n");
    const std::string cmd = "/usr/bin/python3 \"" + d.str("check.py") + "\" \"" + d.str("ours.vtk") +
                            "\" >\"" + d.str("out.txt") + "\" 2>&1";
    const int rc = std::system(cmd.c_str());
    std::istringstream out(read_text(d.str("out.txt")));
    INFO(out.str());
    REQUIRE(rc == 0);
    long n_points = 0, n_polys = 0, n_arrays = 0, label5 = 0, flags7 = 0, ids = 0, i0 = 0, i1 = 0, i2 = 0;
    double x = 0, y = 0, z = 0, dist3 = 0, nz6 = 0;
    std::string label_type, flags_type;
    out >> n_points >> n_polys >> n_arrays >> x >> y >> z >> label5 >> label_type >> flags7 >> flags_type >>
        dist3 >> nz6 >> ids >> i0 >> i1 >> i2;
    REQUIRE(out);
    CHECK(n_points == 162);
    CHECK(n_polys == 320);
    CHECK(n_arrays == 6);  // 5 scalars + normals
    CHECK(Point3(x, y, z) == a.point(VertexIndex(4)));
    CHECK(label5 == 5 * 7 - 500);
    CHECK(label_type == "int");
    CHECK(flags7 == (7 * 13) % 256);
    CHECK(flags_type == "unsigned_char");
    CHECK(dist3 == 1e-300);
    CHECK(nz6 == Approx(values<Vector3>(a, "v:normal_out")[6].z()).margin(1e-6));
    // Cell 10 is our face 10 with the same vertices.
    const auto f10 = *std::next(a.faces().begin(), 10);
    std::vector<long> mine;
    for (const VertexIndex v : CGAL::vertices_around_face(a.halfedge(f10), a)) mine.push_back(long(v.idx()));
    CHECK(ids == 3);
    CHECK(std::vector<long>{i0, i1, i2} == mine);
  }
  SECTION("our reader reads what vtkPolyDataWriter writes (5.1 and 4.2, ASCII and binary)") {
    write_text(
        d.str("make.py"),
        "import sys, vtk\n"
        "s = vtk.vtkSphereSource()\ns.SetThetaResolution(16)\ns.SetPhiResolution(9)\ns.Update()\n"
        "pd = s.GetOutput()\n"
        "a = vtk.vtkIntArray()\na.SetName('ring')\n"
        "for i in range(pd.GetNumberOfPoints()): a.InsertNextValue(i * 3 - 7)\n"
        "pd.GetPointData().AddArray(a)\n"
        "b = vtk.vtkDoubleArray()\nb.SetName('height')\n"
        "for i in range(pd.GetNumberOfPoints()): b.InsertNextValue(pd.GetPoint(i)[2])\n"
        "pd.GetPointData().SetScalars(b)\n"
        "c = vtk.vtkFloatArray()\nc.SetName('area')\n"
        "for i in range(pd.GetNumberOfCells()): c.InsertNextValue(i)\n"
        "pd.GetCellData().AddArray(c)\n"
        "for name, binary, version in [('b51', 1, 51), ('a51', 0, 51), ('b42', 1, 42), ('a42', 0, 42)]:\n"
        "    w = vtk.vtkPolyDataWriter()\n    w.SetInputData(pd)\n"
        "    w.SetFileName(sys.argv[1] + '/' + name + '.vtk')\n"
        "    w.SetFileTypeToBinary() if binary else w.SetFileTypeToASCII()\n"
        "    w.SetFileVersion(version) if hasattr(w, 'SetFileVersion') else None\n"
        "    w.Write()\n"
        "print(pd.GetNumberOfPoints(), pd.GetNumberOfPolys())\n"
        "print(repr(pd.GetPoint(5)[0]), repr(pd.GetPoint(5)[1]), repr(pd.GetPoint(5)[2]))\n");
    const std::string cmd = "/usr/bin/python3 \"" + d.str("make.py") + "\" \"" + d.str() + "\" >\"" +
                            d.str("out.txt") + "\" 2>&1";
    const int rc = std::system(cmd.c_str());
    std::istringstream out(read_text(d.str("out.txt")));
    INFO(out.str());
    REQUIRE(rc == 0);
    std::size_t n_points = 0, n_polys = 0;
    double x = 0, y = 0, z = 0;
    out >> n_points >> n_polys >> x >> y >> z;
    REQUIRE(out);
    for (const char* name : {"b51.vtk", "a51.vtk", "b42.vtk", "a42.vtk"}) {
      INFO(name);
      INFO(read_text(d.str(name)).substr(0, 200));
      Mesh m;
      io::read_mesh(d.str(name), m);
      CHECK(m.number_of_vertices() == n_points);
      CHECK(m.number_of_faces() == n_polys);
      CHECK(border_halfedges(m) == 0);
      const Point3 p = m.point(VertexIndex(5));
      CHECK(std::abs(p.x() - x) + std::abs(p.y() - y) + std::abs(p.z() - z) < 1e-6);  // float points
      const auto ring = values<std::int32_t>(m, "v:ring");
      CHECK(ring[4] == 4 * 3 - 7);
      CHECK(has<double>(m, "v:height"));
      CHECK(has<Vector3>(m, "v:normal_out"));  // vtkSphereSource gives point normals
      CHECK_FALSE(has<float>(m, "v:area"));    // cell data
    }
  }
}

// ================================================================================================ OFF, OBJ,
// STL

TEST_CASE("mesh_io: OFF variants and comments", "[io]") {
  TempDir d("meshio");
  write_text(
      d.str("c.off"),
      "# a comment first\nCOFF\n# counts\n4 4 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n"
      "0 1 0 0 0 255 255 # trailing comment\n0 0 1 9 9 9 9\n\n3 0 2 1 255 0 0\n3 0 1 3\n3 0 3 2\n3 1 2 3\n");
  Mesh m;
  io::read_mesh(d.str("c.off"), m);
  CHECK(m.number_of_vertices() == 4);
  CHECK(m.number_of_faces() == 4);
  write_text(d.str("q.off"),
             "OFF 8 6\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n0 0 1\n1 0 1\n0 1 1\n1 1 1\n"
             "4 0 2 3 1\n4 4 5 7 6\n4 0 1 5 4\n4 2 6 7 3\n4 0 4 6 2\n4 1 3 7 5\n");
  io::read_mesh(d.str("q.off"), m);
  CHECK(m.number_of_vertices() == 8);
  CHECK(m.number_of_faces() == 12);
  CHECK(border_halfedges(m) == 0);
}

TEST_CASE("mesh_io: OBJ with v/vt/vn references, negative indices and other statements", "[io]") {
  TempDir d("meshio");
  write_text(
      d.str("t.obj"),
      "# tetrahedron\nmtllib x.mtl\no tet\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"
      "f 1/1/1 3/1/1 2/1/1\nv 0 0 1 1.0\ns off\nf 1//1 2//1 -1//1\nf -4 -1 -2\nusemtl m\nf 2/1 3/1 4/1\n"
      "l 1 2\n");
  Mesh m;
  io::read_mesh(d.str("t.obj"), m);
  CHECK(m.number_of_vertices() == 4);
  CHECK(m.number_of_faces() == 4);
  CHECK(border_halfedges(m) == 0);
}

TEST_CASE("mesh_io: ASCII and binary STL soups are merged into a closed mesh", "[io]") {
  TempDir d("meshio");
  const float tri[4][3][3] = {{{0, 0, 0}, {0, 1, 0}, {1, 0, 0}},
                              {{0, 0, 0}, {1, 0, 0}, {0, 0, 1}},
                              {{0, 0, 0}, {0, 1, 0}, {0, 0, 1}},  // flipped: orient_polygon_soup fixes it
                              {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  std::ostringstream a;
  a << "solid tet\n";
  for (const auto& t : tri) {
    a << "  facet normal 0 0 0\n    outer loop\n";
    for (const auto& v : t) a << "      vertex " << v[0] << " " << v[1] << " " << v[2] << "\n";
    a << "    endloop\n  endfacet\n";
  }
  a << "endsolid tet\n";
  write_text(d.str("ascii.stl"), a.str());
  std::string b(80, ' ');
  b.replace(0, 12, "binary tetra");
  put<std::uint32_t>(b, 4, false);
  for (const auto& t : tri) {
    for (int k = 0; k < 3; ++k) put<float>(b, 0.f, false);
    for (const auto& v : t)
      for (const float x : v) put<float>(b, x, false);
    put<std::uint16_t>(b, 0, false);
  }
  write_text(d.str("binary.stl"), b);
  for (const char* name : {"ascii.stl", "binary.stl"}) {
    INFO(name);
    Mesh m;
    io::read_mesh(d.str(name), m);
    CHECK(m.number_of_vertices() == 4);
    CHECK(m.number_of_faces() == 4);
    CHECK(CGAL::is_closed(m));
    CHECK(CGAL::is_valid_polygon_mesh(m));
  }
  write_text(d.str("cut.stl"), b.substr(0, b.size() - 20));
  require_read_error<IoError>(d.str("cut.stl"), "truncated");
}

// ================================================================================================ bad input

TEST_CASE("mesh_io: truncated binary PLY and VTK are IoError naming the file", "[io]") {
  TempDir d("meshio");
  Mesh a = icosphere();
  add_properties(a);
  io::write_mesh(d.str("full.ply"), a);
  io::write_mesh(d.str("full.vtk"), a);
  for (const char* ext : {".ply", ".vtk"}) {
    const std::string full = read_text(d.str(std::string("full") + ext));
    const std::size_t cuts[] = {full.size() - 1 - (ext[1] == 'v'), full.size() - 10, full.size() / 2, 300,
                                20};
    for (const std::size_t cut : cuts) {
      INFO(ext << " cut at " << cut);
      const std::string path = d.str("cut" + std::to_string(cut) + ext);
      write_text(path, full.substr(0, cut));
      require_read_error<IoError>(path);
    }
  }
  write_text(d.str("cut.ply"), read_text(d.str("full.ply")).substr(0, 2000));
  require_read_error<IoError>(d.str("cut.ply"), "truncated");
}

TEST_CASE("mesh_io: headers claiming absurd counts fail fast", "[io]") {
  TempDir d("meshio");
  const auto start = std::chrono::steady_clock::now();
  std::string bin =
      "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float "
      "y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  bin += std::string(100, '\0');
  write_text(d.str("v.ply"), bin);
  require_read_error<IoError>(d.str("v.ply"), "1000000000000");
  std::string ascii = kTetraPly;
  ascii.replace(ascii.find("element face 4"), 14, "element face 999999999999999999");
  write_text(d.str("f.ply"), ascii);
  require_read_error<IoError>(d.str("f.ply"), "999999999999999999");
  write_text(d.str("overflow.ply"),
             "ply\nformat binary_little_endian 1.0\nelement vertex 18446744073709551615\n"
             "property double x\nproperty double y\nproperty double z\nend_header\n");
  require_read_error<IoError>(d.str("overflow.ply"));
  std::string list =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list int int vertex_indices\nend_header\n";
  list += std::string(36, '\0');
  put<std::int32_t>(list, 2147483647, false);
  list += std::string(12, '\0');
  write_text(d.str("list.ply"), list);
  require_read_error<IoError>(d.str("list.ply"), "2147483647");
  write_text(d.str("p.vtk"),
             "# vtk DataFile Version 4.2\nx\nBINARY\nDATASET POLYDATA\nPOINTS 1000000000000 float\n" +
                 std::string(100, '\0'));
  require_read_error<IoError>(d.str("p.vtk"), "POINTS declares 3000000000000 values");
  write_text(d.str("c.vtk"),
             "# vtk DataFile Version 4.2\nx\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 1 0 0 0 1 0\n"
             "POLYGONS 1 4000000000000\n3 0 1 2\n");
  require_read_error<IoError>(d.str("c.vtk"), "4000000000000");
  write_text(d.str("o.vtk"),
             "# vtk DataFile Version 5.1\nx\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 1 0 0 0 1 0\n"
             "POLYGONS 2000000000000 3\nOFFSETS vtktypeint64\n0 3\nCONNECTIVITY vtktypeint64\n0 1 2\n");
  require_read_error<IoError>(d.str("o.vtk"), "2000000000000");
  write_text(d.str("n.off"), "OFF\n100000000000 1 0\n0 0 0\n");
  require_read_error<IoError>(d.str("n.off"), "100000000000");
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  CHECK(seconds < 2.0);
}

TEST_CASE("mesh_io: a face index out of range is InvalidInput", "[io]") {
  TempDir d("meshio");
  write_text(d.str("f.ply"), tetra_ply_with("0 0 1", "3 1 2 7"));
  require_read_error<InvalidInput>(d.str("f.ply"), "face 3: vertex index 7 out of range (4 vertices)");
  write_text(d.str("neg.ply"), tetra_ply_with("0 0 1", "3 1 2 -1"));
  require_read_error<InvalidInput>(d.str("neg.ply"), "out of range");
  write_text(d.str("f.off"), tetra_off_with("0 0 1", "3 1 2 4"));
  require_read_error<InvalidInput>(d.str("f.off"), "vertex index 4 out of range");
  write_text(d.str("f.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
  require_read_error<InvalidInput>(d.str("f.obj"), "out of range");
  write_text(d.str("n.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n");
  require_read_error<InvalidInput>(d.str("n.obj"), "out of range");
  write_text(d.str("f.vtk"),
             "# vtk DataFile Version 4.2\nx\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n"
             "0 0 0 1 0 0 0 1 0\nPOLYGONS 1 4\n3 0 1 3\n");
  require_read_error<InvalidInput>(d.str("f.vtk"), "vertex index 3 out of range");
}

TEST_CASE("mesh_io: NaN or infinite coordinates are InvalidInput", "[io]") {
  TempDir d("meshio");
  write_text(d.str("nan.ply"), tetra_ply_with("0 nan 1", "3 1 2 3"));
  require_read_error<InvalidInput>(d.str("nan.ply"), "vertex 3 has a non-finite coordinate");
  write_text(d.str("nan.off"), tetra_off_with("0 0 NaN", "3 1 2 3"));
  require_read_error<InvalidInput>(d.str("nan.off"), "vertex 3");
  write_text(d.str("inf.off"), tetra_off_with("0 0 1e999", "3 1 2 3"));
  require_read_error<InvalidInput>(d.str("inf.off"), "non-finite");
  write_text(d.str("inf.obj"), "v 0 0 0\nv 1 0 -inf\nv 0 1 0\nf 1 2 3\n");
  require_read_error<InvalidInput>(d.str("inf.obj"), "vertex 1");
  std::string b =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
      "property double z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  for (const double x : {0.0, 0.0, 0.0, 1.0, std::numeric_limits<double>::quiet_NaN(), 0.0, 0.0, 1.0, 0.0})
    put<double>(b, x, false);
  b.push_back(3);
  for (const std::int32_t i : {0, 1, 2}) put<std::int32_t>(b, i, false);
  write_text(d.str("nan_bin.ply"), b);
  require_read_error<InvalidInput>(d.str("nan_bin.ply"), "vertex 1");
}

TEST_CASE("mesh_io: faces that do not form an oriented manifold are InvalidInput", "[io]") {
  TempDir d("meshio");
  const std::vector<std::array<double, 3>> pts = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}};
  write_text(d.str("edge.ply"), ply_of(pts, {{0, 1, 2}, {1, 0, 3}, {1, 0, 4}}));
  require_read_error<InvalidInput>(d.str("edge.ply"), "non-manifold edge (0, 1): shared by 3 faces");
  write_text(d.str("orient.ply"), ply_of(pts, {{0, 1, 2}, {0, 1, 3}}));
  require_read_error<InvalidInput>(d.str("orient.ply"), "inconsistent orientation");
  const std::vector<std::array<double, 3>> bow = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {-1, 0, 0}, {-1, -1, 0}};
  write_text(d.str("bowtie.ply"), ply_of(bow, {{0, 1, 2}, {0, 3, 4}}));
  require_read_error<InvalidInput>(d.str("bowtie.ply"), "non-manifold vertex 0");
  write_text(d.str("repeat.ply"), ply_of(pts, {{0, 1, 2}, {1, 1, 3}}));
  require_read_error<InvalidInput>(d.str("repeat.ply"), "face 1 uses vertex 1 twice");
  write_text(d.str("two.ply"), ply_of(pts, {{0, 1, 2}, {1, 3}}));
  require_read_error<InvalidInput>(d.str("two.ply"), "face 1 has fewer than 3 vertices");
  write_text(d.str("points.ply"), ply_of(pts, {}));
  require_read_error<InvalidInput>(d.str("points.ply"), "no faces");
  write_text(d.str("points.off"), "OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n");
  require_read_error<InvalidInput>(d.str("points.off"), "no faces");
  write_text(d.str("lines.vtk"),
             "# vtk DataFile Version 4.2\nx\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n"
             "0 0 0 1 0 0 0 1 0\nLINES 1 4\n3 0 1 2\n");
  require_read_error<InvalidInput>(d.str("lines.vtk"), "no faces");
  // The same faces are fine when they are consistent; an isolated vertex is kept.
  write_text(d.str("ok.ply"), ply_of(pts, {{0, 1, 2}, {1, 0, 3}}));
  Mesh m;
  io::read_mesh(d.str("ok.ply"), m);
  CHECK(m.number_of_vertices() == 5);
  CHECK(m.number_of_faces() == 2);
}

TEST_CASE("mesh_io: missing, empty, corrupt files and unknown extensions are IoError", "[io]") {
  TempDir d("meshio");
  require_read_error<IoError>(d.str("missing.ply"), "no such file");
  require_read_error<IoError>(d.str("nothing.vtk"), "no such file");
  for (const char* name : {"empty.ply", "empty.vtk", "empty.off", "empty.obj", "empty.stl"}) {
    write_text(d.str(name), "");
    require_read_error<IoError>(d.str(name), "empty");
  }
  write_text(d.str("blank.off"), "\n  \n");
  require_read_error<IoError>(d.str("blank.off"), "empty");
  write_text(d.str("mesh.xyz"), kTetraPly);
  require_read_error<IoError>(d.str("mesh.xyz"), "unknown mesh file extension '.xyz'");
  write_text(d.str("noext"), kTetraPly);
  require_read_error<IoError>(d.str("noext"), "unknown mesh file extension");
  fs::create_directories(d.str("dir.ply"));
  require_read_error<IoError>(d.str("dir.ply"), "not a regular file");
  write_text(d.str("notply.ply"), "solid x\n");
  require_read_error<IoError>(d.str("notply.ply"), "not a PLY file");
  write_text(d.str("noend.ply"), "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n");
  require_read_error<IoError>(d.str("noend.ply"), "end_header");
  write_text(d.str("type.ply"), "ply\nformat ascii 1.0\nelement vertex 3\nproperty quad x\nend_header\n");
  require_read_error<IoError>(d.str("type.ply"), "'quad'");
  write_text(d.str("word.ply"), tetra_ply_with("0 zero 1", "3 1 2 3"));
  require_read_error<IoError>(d.str("word.ply"), "'zero' is not a number (vertex 3, property y)");
  write_text(d.str("short.ply"), tetra_ply_with("0 0 1", "3 1 2"));
  require_read_error<IoError>(d.str("short.ply"), "truncated");
  write_text(d.str("noxyz.ply"),
             "ply\nformat ascii 1.0\nelement vertex 1\nproperty float u\nend_header\n1\n");
  require_read_error<IoError>(d.str("noxyz.ply"), "x, y and z");
  write_text(d.str("grid.vtk"), "# vtk DataFile Version 3.0\nx\nASCII\nDATASET STRUCTURED_POINTS\n");
  require_read_error<IoError>(d.str("grid.vtk"), "POLYDATA");
  write_text(d.str("nothing.vtk"), "hello\n");
  require_read_error<IoError>(d.str("nothing.vtk"), "not a legacy VTK file");
  write_text(d.str("kw.vtk"), "# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTZ 3 float\n");
  require_read_error<IoError>(d.str("kw.vtk"), "'POINTZ'");
  write_text(d.str("ascii.stl"), "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n");
  require_read_error<IoError>(d.str("ascii.stl"));
  write_text(d.str("not.off"), "PFF\n3 1 0\n");
  require_read_error<IoError>(d.str("not.off"), "not an OFF file");
  write_text(d.str("bad.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n");
  require_read_error<IoError>(d.str("bad.obj"), "line 4");
}

TEST_CASE("mesh_io: failed writes throw IoError and leave no file", "[io]") {
  TempDir d("meshio");
  const Mesh m = icosphere(0);
  const std::string missing = d.str("no/such/dir/m.ply");
  CHECK_THROWS_AS(io::write_mesh(missing, m), IoError);
  CHECK_THROWS_WITH(io::write_mesh(missing, m), Contains(missing));
  CHECK_FALSE(fs::exists(d.str("no")));
  write_text(d.str("file"), "x");
  CHECK_THROWS_AS(io::write_mesh(d.str("file/m.vtk"), m), IoError);
  CHECK_THROWS_WITH(io::write_mesh(d.str("x.stl"), m), Contains("x.stl") && Contains("not supported"));
  CHECK_THROWS_WITH(io::write_mesh(d.str("x.xyz"), m), Contains("unknown mesh file extension"));
  Mesh spaced = m;
  spaced.add_property_map<VertexIndex, float>("v:two words", 1.f);
  CHECK_THROWS_WITH(io::write_mesh(d.str("s.ply"), spaced), Contains("v:two words"));
  CHECK_THROWS_AS(io::write_mesh(d.str("s.vtk"), spaced), IoError);
  Mesh coord = m;
  coord.add_property_map<VertexIndex, double>("v:x", 1.0);
  CHECK_THROWS_WITH(io::write_mesh(d.str("c.ply"), coord), Contains("reserved"));
  CHECK(dir_entries(d.str()) == std::vector<std::string>{"file"});

  fs::create_directories(d.str("ro"));
  fs::permissions(d.str("ro"), fs::perms::owner_read | fs::perms::owner_exec);
  if (::geteuid() == 0) {
    WARN("skipped the read-only directory check: running as root, permissions are not enforced");
  } else {
    for (const char* name : {"m.ply", "m.vtk", "m.off", "m.obj"}) {
      INFO(name);
      CHECK_THROWS_AS(io::write_mesh(d.str(std::string("ro/") + name), m), IoError);
    }
    CHECK(dir_entries(d.str("ro")).empty());
  }
  fs::permissions(d.str("ro"), fs::perms::owner_all);
}

TEST_CASE("mesh_io: cut or corrupted files give osteomap errors, never a crash or a hang", "[io]") {
  TempDir d("meshio");
  Mesh a;
  CGAL::make_icosahedron(a, kCentre, 5.0);
  add_properties(a);
  io::write_mesh(d.str("a.ply"), a);
  io::write_mesh(d.str("a.vtk"), a);
  io::write_mesh(d.str("a.off"), a);
  io::write_mesh(d.str("a.obj"), a);
  write_text(d.str("b.ply"), kTetraPly);
  std::mt19937 rng(20240611);
  std::size_t reads = 0, failures = 0;
  for (const char* name : {"a.ply", "a.vtk", "a.off", "a.obj", "b.ply"}) {
    const std::string full = read_text(d.str(name));
    const std::string ext = fs::path(name).extension().string();
    const std::string path = d.str(std::string("fuzz") + ext);
    const bool binary = ext == ".ply" || ext == ".vtk";
    // Every cut inside the data must fail (the last bytes of the text formats are only a newline).
    const std::size_t step = std::max<std::size_t>(1, full.size() / 250);
    for (std::size_t cut = 0; cut + 2 < full.size(); cut += step) {
      write_text(path, full.substr(0, cut));
      Mesh m;
      ++reads;
      try {
        io::read_mesh(path, m);
        if (binary && std::string(name) == "a.ply") FAIL_CHECK(name << " cut at " << cut << " was read");
      } catch (const osteomap::Error&) {
        ++failures;
      }
    }
    for (int trial = 0; trial < 200; ++trial) {
      std::string bad = full;
      const int flips = 1 + int(rng() % 4);
      for (int k = 0; k < flips; ++k) bad[rng() % bad.size()] = char(rng() % 256);
      write_text(path, bad);
      Mesh m;
      ++reads;
      try {
        io::read_mesh(path, m);
      } catch (const osteomap::Error&) {
        ++failures;
      }
    }
  }
  CHECK(failures > reads / 2);
}

// ================================================================================================ real data

TEST_CASE("mesh_io: ManskeLab VTK 5.1 binary meshes match their PLY twins", "[io][realdata]") {
  const std::string dir = osteomap::test::shared_file("manskelab_carpal_meshes");
  if (dir.empty()) return;
  std::vector<std::string> stems;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".vtk") stems.push_back(e.path().stem().string());
  std::sort(stems.begin(), stems.end());
  REQUIRE(stems.size() == 12);
  for (const std::string& stem : stems) {
    INFO(stem);
    const std::string vtk = dir + "/" + stem + ".vtk";
    REQUIRE(read_text(vtk).rfind("# vtk DataFile Version 5.1\nvtk output\nBINARY\n", 0) == 0);
    Mesh from_vtk, from_ply;
    io::read_mesh(vtk, from_vtk);
    io::read_mesh(dir + "/" + stem + ".ply", from_ply);
    CHECK(from_vtk.number_of_vertices() > 1000);
    CHECK(from_vtk.number_of_vertices() == from_ply.number_of_vertices());
    CHECK(from_vtk.number_of_faces() == from_ply.number_of_faces());
    const auto pv = points(from_vtk), pp = points(from_ply);
    REQUIRE(pv.size() == pp.size());
    double worst = 0;
    for (std::size_t i = 0; i < pv.size(); ++i)
      worst = std::max(worst, std::sqrt(CGAL::squared_distance(pv[i], pp[i])));
    CHECK(worst <= 1e-4);
    CHECK(triangles(from_vtk) == triangles(from_ply));
    CHECK(has<Vector3>(from_vtk, "v:normal_out"));  // the NORMALS of the VTK file
    const bool open = stem.find("Radius") != std::string::npos || stem.find("Ulna") != std::string::npos;
    CHECK((border_halfedges(from_vtk) > 0) == open);
    if (stem.find("Lunate") != std::string::npos) CHECK(CGAL::is_closed(from_vtk));
    if (stem.find("Radius") != std::string::npos) CHECK_FALSE(CGAL::is_closed(from_vtk));
  }
}

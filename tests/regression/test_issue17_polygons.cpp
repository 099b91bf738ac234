// Regression (issue 17): PLY/OBJ/OFF polygons of ≥ 5 vertices with extreme but finite coordinates (1e308,
// 6.5e19, 1e150, 1e-310) reached PMP::triangulate_faces with a NaN normal: SIGFPE in GMP, SIGSEGV in the
// constrained triangulation, or an endless loop later. Polygons are now triangulated by osteomap with exact
// 2D predicates; every result is checked to be a triangulation of the polygon (oracle: exact orientations).
#include <CGAL/boost/graph/helpers.h>

#include <array>
#include <cmath>
#include <fstream>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/mesh_io.h"
#include "support.h"

using namespace osteomap;
using osteomap::test::TempDir;

namespace {

void write_text(const std::string& path, const std::string& s) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f << s;
}

std::string num17(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

//! One polygon (vertex order = file order) as ASCII PLY, OBJ and OFF.
void write_polygon(const TempDir& d, const std::vector<Point3>& p) {
  std::string ply = "ply\nformat ascii 1.0\nelement vertex " + std::to_string(p.size()) +
                    "\nproperty double x\nproperty double y\nproperty double z\nelement face 1\n"
                    "property list uchar int vertex_indices\nend_header\n";
  std::string obj, off = "OFF\n" + std::to_string(p.size()) + " 1 0\n", face = std::to_string(p.size()),
                   objf = "f";
  for (std::size_t i = 0; i < p.size(); ++i) {
    const std::string xyz = num17(p[i].x()) + " " + num17(p[i].y()) + " " + num17(p[i].z());
    ply += xyz + "\n";
    off += xyz + "\n";
    obj += "v " + xyz + "\n";
    face += " " + std::to_string(i);
    objf += " " + std::to_string(i + 1);
  }
  write_text(d.str("p.ply"), ply + face + "\n");
  write_text(d.str("p.off"), off + face + "\n");
  write_text(d.str("p.obj"), obj + objf + "\n");
}

//! The polygon's exact orientation in the projection dropping `axis` (+1/−1), from its lowest vertex.
int orientation_2d(const std::vector<Point3>& p, int axis, int a, int b, int c) {
  const int x = (axis + 1) % 3, y = (axis + 2) % 3;
  return int(CGAL::orientation(Kernel::Point_2(p[a][x], p[a][y]), Kernel::Point_2(p[b][x], p[b][y]),
                               Kernel::Point_2(p[c][x], p[c][y])));
}

//! The mesh is a triangulation of the simple planar polygon p (in its plane z = 0 or a plane where `axis`
//! is dropped): n − 2 triangles over the polygon's vertices, every polygon edge used once in its direction,
//! every other edge twice in opposite directions, every triangle strictly of the polygon's orientation.
void require_triangulates(const Mesh& m, const std::vector<Point3>& p, int axis, int polygon_sign) {
  REQUIRE(m.number_of_vertices() == p.size());
  REQUIRE(m.number_of_faces() == p.size() - 2);
  std::map<std::pair<std::size_t, std::size_t>, int> directed;
  for (const auto f : m.faces()) {
    std::vector<std::size_t> t;
    for (const auto v : CGAL::vertices_around_face(m.halfedge(f), m)) t.push_back(v.idx());
    REQUIRE(t.size() == 3);
    CHECK(orientation_2d(p, axis, int(t[0]), int(t[1]), int(t[2])) == polygon_sign);
    for (int i = 0; i < 3; ++i) ++directed[{t[std::size_t(i)], t[std::size_t((i + 1) % 3)]}];
  }
  const std::size_t n = p.size();
  for (const auto& [e, count] : directed) {
    CHECK(count == 1);
    const bool boundary = (e.first + 1) % n == e.second;
    const bool reverse_present = directed.count({e.second, e.first}) > 0;
    CHECK(boundary != reverse_present);    // a polygon edge has no twin, a diagonal has one
    CHECK((e.second + 1) % n != e.first);  // no polygon edge against its direction
  }
  CHECK(m.is_valid(false));
}

}  // namespace

TEST_CASE("regression: extreme-coordinate polygons are triangulated exactly, never crash",
          "[regression][io]") {
  TempDir d("poly17");
  // A non-convex planar hexagon (z = 0) scaled by each extreme factor, including the fuzzer's.
  const std::vector<std::array<double, 2>> shape = {{0, 0}, {4, 0}, {4, 3}, {2, 1}, {0, 3}, {-1, 1.5}};
  for (const double scale : {1.0, 1e308 / 4, 6.5e19, 1e150, 1e-310, 4.9e-324 * 8}) {
    INFO("scale " << scale);
    std::vector<Point3> p;
    for (const auto& xy : shape) p.emplace_back(xy[0] * scale, xy[1] * scale, 0.0);
    write_polygon(d, p);
    for (const char* file : {"p.ply", "p.off", "p.obj"}) {
      INFO(file);
      Mesh m;
      io::read_mesh(d.str(file), m);
      require_triangulates(m, p, 2, +1);
    }
  }
}

TEST_CASE("regression: the fuzzer's 1e308 pentagon and a non-planar one give triangles or a clean error",
          "[regression][io]") {
  TempDir d("poly17");
  // The first crash input: a non-planar pentagon spanning ±1e308 (its Newell normal overflowed to NaN).
  const std::vector<Point3> p = {
      {0, 0, 0}, {1e308, 0, 0}, {1e308, 1e308, 0}, {0, 1e308, 1e308}, {-1e308, 0.5e308, 0}};
  write_polygon(d, p);
  for (const char* file : {"p.ply", "p.off", "p.obj"}) {
    Mesh m;
    io::MeshReadReport rep;
    io::read_mesh(d.str(file), m, {}, &rep);
    CHECK(m.number_of_faces() == 3);
    CHECK(rep.polygons_triangulated == 1);
    CHECK(m.is_valid(false));
  }
  // A pentagon that crosses itself in every projection is refused with the reason, in the strict mode, and
  // left out (so: no faces, refused too) in the repair mode.
  const std::vector<Point3> bow = {{0, 0, 0}, {2, 2, 0}, {2, 0, 0}, {0, 2, 0}, {1, 3, 0}};
  write_polygon(d, bow);
  Mesh m;
  try {
    io::read_mesh(d.str("p.ply"), m);
    FAIL("a self-intersecting polygon was accepted");
  } catch (const InvalidInput& e) {
    CHECK_THAT(e.what(), Catch::Matchers::Contains("face 0 (5 vertices) cannot be triangulated"));
  }
  io::MeshReadOptions repair;
  repair.topology = io::MeshReadOptions::Topology::Repair;
  CHECK_THROWS_AS(io::read_mesh(d.str("p.ply"), m, repair, nullptr), InvalidInput);
  // Zero area (every vertex on one line) is refused as such.
  write_polygon(d, {{0, 0, 0}, {1, 1, 1}, {2, 2, 2}, {3, 3, 3}, {4, 4, 4}});
  try {
    io::read_mesh(d.str("p.off"), m);
    FAIL("a zero-area polygon was accepted");
  } catch (const InvalidInput& e) {
    CHECK_THAT(e.what(), Catch::Matchers::Contains("zero area"));
  }
}

TEST_CASE("regression: random star-shaped polygons at any scale triangulate into their own area",
          "[regression][io]") {
  TempDir d("poly17");
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(0.3, 1.0);
  for (int trial = 0; trial < 60; ++trial) {
    const int n = 5 + trial % 40;
    const double scale = std::pow(10.0, double(int(rng() % 600) - 300));
    // Star-shaped about the origin: increasing angles, random radii (non-convex), in the plane x + 2y + 3z =
    // 0 tilted so that the dominant axis varies with the trial.
    const Vec3 e1 = trial % 3 == 0 ? Vec3(1, 0, 0) : trial % 3 == 1 ? Vec3(0, 1, 0) : Vec3(0, 0, 1);
    const Vec3 e2 = trial % 3 == 0 ? Vec3(0, 1, 0.25) : trial % 3 == 1 ? Vec3(0.25, 0, 1) : Vec3(1, 0.25, 0);
    std::vector<Point3> p;
    std::vector<std::array<double, 2>> flat;
    for (int i = 0; i < n; ++i) {
      const double a = 2 * M_PI * (i + 0.5 * u(rng) - 0.25) / n, r = u(rng);
      flat.push_back({r * std::cos(a), r * std::sin(a)});
      const Vec3 q = (flat.back()[0] * e1 + flat.back()[1] * e2) * scale;
      p.emplace_back(q[0], q[1], q[2]);
    }
    write_polygon(d, p);
    Mesh m;
    io::read_mesh(d.str(trial % 2 ? "p.obj" : "p.ply"), m);
    // The dominant axis of the plane spanned by e1, e2: the largest component of e1 × e2.
    const Vec3 nrm = e1.cross(e2);
    int axis = 0;
    nrm.cwiseAbs().maxCoeff(&axis);
    INFO("trial " << trial << " n " << n << " scale " << scale);
    require_triangulates(m, p, axis, nrm[axis] > 0 ? 1 : -1);
    // Area (in the unscaled plane coordinates): the triangles add up to the shoelace area.
    double poly_area = 0;
    for (int i = 0; i < n; ++i)
      poly_area += flat[std::size_t(i)][0] * flat[std::size_t((i + 1) % n)][1] -
                   flat[std::size_t((i + 1) % n)][0] * flat[std::size_t(i)][1];
    double tri_area = 0;
    for (const auto f : m.faces()) {
      std::vector<std::size_t> t;
      for (const auto v : CGAL::vertices_around_face(m.halfedge(f), m)) t.push_back(v.idx());
      auto F = [&](std::size_t k) { return flat[t[k]]; };
      tri_area += (F(1)[0] - F(0)[0]) * (F(2)[1] - F(0)[1]) - (F(2)[0] - F(0)[0]) * (F(1)[1] - F(0)[1]);
    }
    CHECK(tri_area == Approx(poly_area).epsilon(1e-12));
  }
}

TEST_CASE("regression: convex quads split as CGAL splits them", "[regression][io]") {
  TempDir d("poly17");
  // Diagonal 0–2 gives triangles of doubled areas 6 and 2 (dot product of the normals 12), diagonal 1–3
  // gives 4 and 4 (16): CGAL's rule takes 1–3.
  write_polygon(d, {{0, 0, 0}, {1, -3, 0}, {2, 0, 0}, {1, 1, 0}});
  Mesh m;
  io::read_mesh(d.str("p.ply"), m);
  REQUIRE(m.number_of_faces() == 2);
  bool has13 = false;
  for (const auto e : m.edges()) {
    const auto a = m.vertex(e, 0).idx(), b = m.vertex(e, 1).idx();
    has13 |= (a == 1 && b == 3) || (a == 3 && b == 1);
  }
  CHECK(has13);
}

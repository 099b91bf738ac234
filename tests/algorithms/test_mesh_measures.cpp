// internal/mesh_measures.h: triangle and per-vertex areas, enclosed volumes, against CGAL's PMP and exact
// (integer-coordinate) shapes; surface_stats and vertex_areas on a mesh that is not triangulated.
#include <CGAL/Polygon_mesh_processing/measure.h>
#include <CGAL/Polygon_mesh_processing/orientation.h>

#include <catch2/catch.hpp>
#include <cmath>

#include "algorithms/synthetic_shapes.h"
#include "internal/mesh_measures.h"
#include "internal/surface_arrays.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/functional_regions.h"
#include "osteomap/core/errors.h"

using namespace osteomap;
namespace PMP = CGAL::Polygon_mesh_processing;

namespace {

//! The axis-aligned box [0, a] × [0, b] × [0, c] as 12 outward triangles (exact volume a·b·c for integers).
Mesh box_mesh(double a, double b, double c, const Vec3& shift = Vec3::Zero()) {
  Mesh m;
  VertexIndex v[8];
  for (int k = 0; k < 8; ++k)
    v[k] = m.add_vertex(
        Point3(shift.x() + (k & 1 ? a : 0), shift.y() + (k & 2 ? b : 0), shift.z() + (k & 4 ? c : 0)));
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    m.add_face(v[q[0]], v[q[1]], v[q[2]]);
    m.add_face(v[q[0]], v[q[2]], v[q[3]]);
  }
  return m;
}

}  // namespace

TEST_CASE("mesh measures: with the first corner at the source, areas are PMP's to the last bit",
          "[mesh_measures]") {
  const Mesh m = test::star_mesh(12, test::bone_radius(), Vec3(120.5, -80.25, 33.0));
  const internal::MeshTriangles mt = internal::mesh_triangles(m, internal::FirstCorner::Source, "test");
  REQUIRE(mt.tri.size() == m.number_of_faces());
  std::size_t k = 0;
  for (FaceIndex f : m.faces()) {
    const auto& t = mt.tri[k++];
    CHECK(internal::triangle_area(mt.point[t[0]], mt.point[t[1]], mt.point[t[2]]) == PMP::face_area(f, m));
  }
  std::vector<double> area(mt.point.size(), 0.0);
  const double total = internal::add_vertex_areas(mt.point, mt.tri, area);
  CHECK(total == PMP::area(m));
  // The SurfaceArrays of register_rigid and surface_distance: the same total, and per vertex the brute-force
  // third of the incident PMP face areas.
  const internal::SurfaceArrays sa = internal::make_surface_arrays(m, "test");
  CHECK(sa.area_mm2 == PMP::area(m));
  for (VertexIndex v : m.vertices()) {
    double brute = 0.0;
    for (FaceIndex f : CGAL::faces_around_target(m.halfedge(v), m)) brute += PMP::face_area(f, m) / 3.0;
    CHECK(sa.vertex_area[sa.compact[std::size_t(v)]] == Approx(brute).epsilon(1e-14));
    CHECK(area[std::size_t(v)] == Approx(brute).epsilon(1e-14));
  }
}

TEST_CASE("mesh measures: vertex_areas (first corner at the target) sums to the area", "[mesh_measures]") {
  const Mesh m = test::star_mesh(10, test::ellipsoid_radius(9, 7, 5), Vec3(-40, 12, 250));
  const std::vector<double> a = vertex_areas(m);
  REQUIRE(a.size() == m.num_vertices());
  double sum = 0.0;
  for (double x : a) sum += x;
  CHECK(sum == Approx(PMP::area(m)).epsilon(1e-13));
  // Against the test suite's own per-vertex areas (CGAL::squared_area, source first): rounding only.
  const std::vector<double> w = test::vertex_area_weights(m);
  for (VertexIndex v : m.vertices()) CHECK(a[std::size_t(v)] == Approx(w[std::size_t(v)]).epsilon(1e-13));
}

TEST_CASE("mesh measures: enclosed volume of exact boxes and of a closed surface", "[mesh_measures]") {
  for (const Vec3& shift : {Vec3(0, 0, 0), Vec3(1024, -2048, 512)}) {
    const Mesh m = box_mesh(3, 5, 7, shift);
    for (auto first : {internal::FirstCorner::Target, internal::FirstCorner::Source}) {
      const internal::MeshTriangles mt = internal::mesh_triangles(m, first, "box");
      // Integer coordinates below 2^12: every product and sum is exact, about the origin or a corner.
      CHECK(internal::enclosed_volume(mt.point, mt.tri, Vec3::Zero()) == 105.0);
      CHECK(internal::enclosed_volume(mt.point, mt.tri, mt.point[0]) == 105.0);
      std::vector<double> area(mt.point.size(), 0.0);
      CHECK(internal::add_vertex_areas(mt.point, mt.tri, area) == 2.0 * (15 + 35 + 21));
    }
    CHECK(surface_stats(m).volume_mm3 == 105.0);
    CHECK(surface_stats(m).area_mm2 == 142.0);
  }
  // A curved closed surface far from the origin: PMP::volume (tetrahedra divided one by one, another
  // determinant expansion) agrees to rounding; the reversed orientation gives the opposite volume.
  Mesh m = test::star_mesh(16, test::bone_radius(), Vec3(300, 200, -150));
  const internal::MeshTriangles mt = internal::mesh_triangles(m, internal::FirstCorner::Target, "bone");
  const double v = internal::enclosed_volume(mt.point, mt.tri, mt.point[0]);
  CHECK(v == Approx(PMP::volume(m)).epsilon(1e-11));
  CHECK(internal::enclosed_volume(mt.point, mt.tri, Vec3::Zero()) == Approx(v).epsilon(1e-11));
  CHECK(surface_stats(m).volume_mm3 == Approx(v).epsilon(1e-11));
  PMP::reverse_face_orientations(m);
  CHECK(surface_stats(m).volume_mm3 == Approx(-v).epsilon(1e-11));
}

TEST_CASE("mesh measures: a quad face is refused by surface_stats and vertex_areas", "[mesh_measures]") {
  // Regression: surface_stats wrote a fourth corner past its three-element arrays on a quad face.
  Mesh m;
  const VertexIndex a = m.add_vertex(Point3(0, 0, 0)), b = m.add_vertex(Point3(1, 0, 0)),
                    c = m.add_vertex(Point3(1, 1, 0)), d = m.add_vertex(Point3(0, 1, 0));
  m.add_face(a, b, c, d);
  CHECK_THROWS_AS(surface_stats(m), InvalidInput);
  CHECK_THROWS_WITH(surface_stats(m), "surface_stats: face 0 is not a triangle");
  CHECK_THROWS_WITH(vertex_areas(m), "functional regions: face 0 is not a triangle");
}

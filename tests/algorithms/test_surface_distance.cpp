// Tests of algorithms/surface_distance: Hausdorff distances (concentric spheres against |r1 − r2| within the
// tessellation error; vertex-to-vertex and vertex-to-surface against brute force; the bounded-error variant
// between its lower and upper oracles), signed per-vertex distances (a sphere inside a larger one, an open
// baseline, a carved dent), normalisation to [0, 1], thread-count independence and bad input.
#include <CGAL/boost/graph/Euler_operations.h>
#include <CGAL/squared_distance_3.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "osteomap/algorithms/surface_distance.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/parallel.h"
#include "osteomap/core/property_names.h"
#include "support.h"
#include "synthetic_shapes.h"

using namespace osteomap;
using osteomap::test::bone_radius;
using osteomap::test::positions;
using osteomap::test::sphere_radius;
using osteomap::test::star_mesh;

namespace {

Kernel::Triangle_3 triangle(const Mesh& m, FaceIndex f) {
  const HalfedgeIndex h = m.halfedge(f);
  return {m.point(m.source(h)), m.point(m.target(h)), m.point(m.target(m.next(h)))};
}

// r − (distance from the centre to the nearest point of the polyhedron): how far the faces sag inside the
// sphere the vertices lie on.
double sagitta(const Mesh& m, const Vec3& centre, double r) {
  double dmin = std::numeric_limits<double>::infinity();
  const Point3 c(centre[0], centre[1], centre[2]);
  for (FaceIndex f : m.faces()) dmin = std::min(dmin, std::sqrt(CGAL::squared_distance(c, triangle(m, f))));
  return r - dmin;
}

double max_edge(const Mesh& m) {
  double e = 0;
  for (auto h : m.halfedges())
    e = std::max(e, std::sqrt(CGAL::squared_distance(m.point(m.source(h)), m.point(m.target(h)))));
  return e;
}

// Brute-force one-sided vertex-to-vertex and vertex-to-surface Hausdorff distances.
double brute_v2v(const Mesh& a, const Mesh& b, std::int64_t* where = nullptr) {
  const auto pa = positions(a), pb = positions(b);
  double h = -1;
  for (std::size_t i = 0; i < pa.size(); ++i) {
    double d = std::numeric_limits<double>::infinity();
    for (const Vec3& q : pb) d = std::min(d, (pa[i] - q).norm());
    if (d > h) {
      h = d;
      if (where) *where = std::int64_t(i);
    }
  }
  return h;
}
double brute_v2s(const Mesh& a, const Mesh& b) {
  double h = -1;
  for (VertexIndex v : a.vertices()) {
    double d2 = std::numeric_limits<double>::infinity();
    for (FaceIndex f : b.faces()) d2 = std::min(d2, CGAL::squared_distance(a.point(v), triangle(b, f)));
    h = std::max(h, std::sqrt(d2));
  }
  return h;
}

std::vector<float> distances(const Mesh& m, const char* name = prop::dist_followup_mm) {
  const auto pm = m.property_map<VertexIndex, float>(name);
  REQUIRE(pm.second);
  std::vector<float> d;
  for (VertexIndex v : m.vertices()) d.push_back(pm.first[v]);
  return d;
}

}  // namespace

TEST_CASE("hausdorff_distance: concentric spheres are |r1 − r2| apart", "[distance]") {
  const Vec3 c(10, -4, 30);
  const double r1 = 8.0, r2 = 10.0;
  const Mesh inner = star_mesh(24, sphere_radius(r1), c), outer = star_mesh(24, sphere_radius(r2), c);
  const double sag1 = sagitta(inner, c, r1), sag2 = sagitta(outer, c, r2);
  REQUIRE(sag2 > 0);
  REQUIRE(sag2 < 0.05);
  // Same directions: every vertex's nearest vertex on the other sphere is its radial twin.
  const auto v2v = hausdorff_distance(inner, outer, {HausdorffMethod::VertexToVertex});
  CHECK(v2v.symmetric_mm == Approx(r2 - r1).margin(1e-12));
  CHECK(v2v.a_to_b.distance_mm == Approx(r2 - r1).margin(1e-12));
  CHECK(v2v.b_to_a.distance_mm == Approx(r2 - r1).margin(1e-12));
  // Vertices to the other surface: inner → outer in [r2 − r1 − sag2, r2 − r1], outer → inner in
  // [r2 − r1, r2 − r1 + sag1].
  const auto v2s = hausdorff_distance(inner, outer);
  CHECK(v2s.method == HausdorffMethod::VertexToSurface);
  CHECK(v2s.a_to_b.distance_mm <= r2 - r1 + 1e-12);
  CHECK(v2s.a_to_b.distance_mm >= r2 - r1 - sag2 - 1e-12);
  CHECK(v2s.b_to_a.distance_mm >= r2 - r1 - 1e-12);
  CHECK(v2s.b_to_a.distance_mm <= r2 - r1 + sag1 + 1e-12);
  CHECK(v2s.symmetric_mm == v2s.b_to_a.distance_mm);
  CHECK((v2s.b_to_a.from_mm - c).norm() == Approx(r2));  // attained at an outer vertex ...
  CHECK((v2s.b_to_a.to_mm - c).norm() <= r1 + 1e-9);     // ... to a point of the inner polyhedron
  // Bounded error: the true polyhedral value, within the bound, and within the tessellation error of r2 − r1.
  HausdorffOptions be{HausdorffMethod::BoundedError, 1e-3};
  const auto bnd = hausdorff_distance(inner, outer, be);
  CHECK(std::abs(bnd.symmetric_mm - (r2 - r1)) <= sag1 + sag2 + 1e-3);
  CHECK(bnd.a_to_b.distance_mm >= v2s.a_to_b.distance_mm - 1e-3);
  CHECK(bnd.b_to_a.distance_mm >= v2s.b_to_a.distance_mm - 1e-3);
  CHECK(std::isfinite(bnd.b_to_a.from_mm[0]));
  CHECK(bnd.b_to_a.from_vertex == -1);
}

TEST_CASE("hausdorff_distance: vertex-to-vertex and vertex-to-surface equal brute force", "[distance]") {
  const Mesh a = star_mesh(5, bone_radius(), Vec3(0.3, 0.1, -0.2));                        // 152 vertices
  const Mesh b = star_mesh(4, osteomap::test::ellipsoid_radius(10, 9, 7), Vec3(1, 0, 0));  // 98 vertices
  std::int64_t wa = -1, wb = -1;
  const double ab = brute_v2v(a, b, &wa), ba = brute_v2v(b, a, &wb);
  const auto h = hausdorff_distance(a, b, {HausdorffMethod::VertexToVertex});
  CHECK(h.a_to_b.distance_mm == ab);  // exactly: the same nearest vertex, the same arithmetic
  CHECK(h.b_to_a.distance_mm == ba);
  CHECK(h.symmetric_mm == std::max(ab, ba));
  CHECK(h.a_to_b.from_vertex == wa);
  CHECK(h.b_to_a.from_vertex == wb);
  const auto s = hausdorff_distance(a, b, {HausdorffMethod::VertexToSurface});
  CHECK(s.a_to_b.distance_mm == Approx(brute_v2s(a, b)).margin(1e-12));
  CHECK(s.b_to_a.distance_mm == Approx(brute_v2s(b, a)).margin(1e-12));
  CHECK(s.a_to_b.distance_mm <= h.a_to_b.distance_mm);  // the surface is nearer than its vertices
  // Bounded error: at least the vertex value (vertices are surface points), at most the vertex value plus
  // the largest edge (the distance to b is 1-Lipschitz and every point of a face is within an edge of a
  // vertex).
  const auto e = hausdorff_distance(a, b, {HausdorffMethod::BoundedError, 1e-4});
  CHECK(e.a_to_b.distance_mm >= s.a_to_b.distance_mm - 1e-4);
  CHECK(e.a_to_b.distance_mm <= s.a_to_b.distance_mm + max_edge(a));
  CHECK(e.b_to_a.distance_mm >= s.b_to_a.distance_mm - 1e-4);
  CHECK(e.b_to_a.distance_mm <= s.b_to_a.distance_mm + max_edge(b));
  CHECK(e.symmetric_mm == std::max(e.a_to_b.distance_mm, e.b_to_a.distance_mm));
  // Identical meshes are 0 apart by every method.
  for (auto m :
       {HausdorffMethod::VertexToVertex, HausdorffMethod::VertexToSurface, HausdorffMethod::BoundedError})
    CHECK(hausdorff_distance(a, a, {m, 1e-4}).symmetric_mm <= 1e-4);
}

TEST_CASE("surface_distance: a sphere inside a larger one is −(r2 − r1) everywhere", "[distance]") {
  const Vec3 c(-3, 7, 12);
  const double r1 = 8.0, r2 = 10.0;
  Mesh inner = star_mesh(24, sphere_radius(r1), c);
  Mesh outer = star_mesh(24, sphere_radius(r2), c);
  const double sag1 = sagitta(inner, c, r1), sag2 = sagitta(outer, c, r2);
  SECTION("point to surface, inside test (closed baseline)") {
    const auto r = surface_distance(inner, outer);
    CHECK(r.sign_used == SignMethod::InsideTest);
    CHECK(r.sign_reason == "closed baseline");
    CHECK(r.vertices == std::int64_t(inner.number_of_vertices()));
    CHECK(r.inside_vertices == r.vertices);
    CHECK(r.max_mm <= -(r2 - r1 - sag2) + 1e-9);
    CHECK(r.min_mm >= -(r2 - r1) - 1e-9);
    CHECK(r.mean_abs_mm == Approx(-r.mean_mm));
    CHECK(r.hausdorff_mm == Approx(-r.min_mm));
    CHECK(r.rms_mm >= r.mean_abs_mm);
    for (float d : distances(inner)) CHECK(std::abs(d + (r2 - r1)) <= sag2 + 1e-6);
    // The other way round: bone gained, positive.
    const auto g = surface_distance(outer, inner);
    CHECK(g.inside_vertices == 0);
    CHECK(g.min_mm >= r2 - r1 - 1e-9);
    CHECK(g.max_mm <= r2 - r1 + sag1 + 1e-9);
  }
  SECTION("pseudonormal sign agrees with the inside test on a closed baseline") {
    const auto r = surface_distance(inner, outer, {DistanceMethod::PointToSurface, SignMethod::PseudoNormal});
    CHECK(r.sign_used == SignMethod::PseudoNormal);
    CHECK(r.inside_vertices == r.vertices);
    const auto g = surface_distance(outer, inner, {DistanceMethod::PointToSurface, SignMethod::PseudoNormal});
    CHECK(g.inside_vertices == 0);
  }
  SECTION("vertex to vertex: exactly the radial twin") {
    const auto r = surface_distance(inner, outer, {DistanceMethod::VertexToVertex});
    CHECK(r.inside_vertices == r.vertices);
    for (float d : distances(inner)) CHECK(d == Approx(-(r2 - r1)).margin(1e-6));
    const auto p = surface_distance(inner, outer, {DistanceMethod::VertexToVertex, SignMethod::PseudoNormal});
    CHECK(p.inside_vertices == p.vertices);
    const auto u = surface_distance(inner, outer, {DistanceMethod::VertexToVertex, SignMethod::None});
    CHECK(u.inside_vertices == 0);
    CHECK(u.min_mm == Approx(r2 - r1).margin(1e-12));
  }
}

TEST_CASE("surface_distance: open baseline falls back to the pseudonormal sign", "[distance]") {
  const double r1 = 8.0, r2 = 10.0;
  Mesh inner = star_mesh(20, sphere_radius(r1));
  Mesh outer = star_mesh(20, sphere_radius(r2));
  std::vector<FaceIndex> cap;
  for (FaceIndex f : outer.faces())
    if (CGAL::centroid(triangle(outer, f)).z() > 8.0) cap.push_back(f);
  REQUIRE(!cap.empty());
  for (FaceIndex f : cap) CGAL::Euler::remove_face(outer.halfedge(f), outer);
  outer.collect_garbage();
  const auto r = surface_distance(inner, outer);
  CHECK(r.sign_used == SignMethod::PseudoNormal);
  CHECK_THAT(r.sign_reason, Catch::StartsWith("open baseline: ") && Catch::EndsWith("border edges"));
  const auto d = distances(inner);
  const auto p = positions(inner);
  std::int64_t checked = 0, wrong = 0;
  for (std::size_t i = 0; i < d.size(); ++i)
    if (p[i][2] < 4.0) {  // closest point away from the hole's border
      ++checked;
      wrong += !(d[i] < 0);
      CHECK(std::abs(d[i] + (r2 - r1)) < 0.05);
    }
  CHECK(checked > 1000);
  CHECK(wrong == 0);
  CHECK_THROWS_AS(surface_distance(inner, outer, {DistanceMethod::PointToSurface, SignMethod::InsideTest}),
                  TopologyError);
}

TEST_CASE("surface_distance: a carved dent is bone lost, the rest is unchanged", "[distance]") {
  const Vec3 c(12, -30, 85);
  const Mesh base = star_mesh(30, bone_radius(), c);
  Mesh dented = base;
  const auto moved = osteomap::test::carve_dent(dented, Vec3(0.6, 0.5, 0.6), 0.10, 2.0, c);
  const auto r = surface_distance(dented, base);
  CHECK(r.inside_vertices == std::int64_t(moved.size()));
  CHECK(r.min_mm >= -2.0 - 1e-9);
  CHECK(r.min_mm < -1.5);
  CHECK(r.max_mm <= 1e-9);
  const auto d = distances(dented);
  std::vector<char> is_moved(dented.num_vertices(), 0);
  for (VertexIndex v : moved) is_moved[std::size_t(v)] = 1;
  double far = 0;
  for (VertexIndex v : dented.vertices())
    if (!is_moved[std::size_t(v)]) far = std::max(far, double(std::abs(d[std::size_t(v)])));
  CHECK(far < 1e-9);  // vertices left in place lie on the baseline

  SECTION("normalisation to [0, 1]") {
    const std::vector<float> raw = distances(dented);
    auto g = [&] { return distances(dented, prop::geom_norm); };
    // MinMax of |d| (the paper): unchanged vertices 0, the deepest 1.
    const auto mm = normalise_distances(dented);
    CHECK(mm.lo == 0.0);
    CHECK(mm.hi == Approx(-r.min_mm));
    const auto ga = g();
    CHECK(*std::min_element(ga.begin(), ga.end()) == 0.0f);
    CHECK(*std::max_element(ga.begin(), ga.end()) == 1.0f);
    CHECK(ga[std::size_t(r.hausdorff_vertex)] == 1.0f);
    CHECK(distances(dented) == raw);  // raw mm untouched
    // Loss only is the same here (every change is a loss); gain only is constant 0.
    normalise_distances(dented, {NormaliseMethod::MinMax, NormaliseQuantity::Loss});
    CHECK(g() == ga);
    normalise_distances(dented, {NormaliseMethod::MinMax, NormaliseQuantity::Gain});
    for (float x : g()) CHECK(x == 0.0f);
    // Signed min–max: the deepest loss 0, no change 1.
    normalise_distances(dented, {NormaliseMethod::MinMax, NormaliseQuantity::Signed});
    const auto gs = g();
    CHECK(gs[std::size_t(r.hausdorff_vertex)] == 0.0f);
    CHECK(*std::max_element(gs.begin(), gs.end()) == 1.0f);
    // Fixed cap of 1 mm: the dent floor clamps to 1; unchanged 0; signed: unchanged 0.5, floor 0.
    const auto cap =
        normalise_distances(dented, {NormaliseMethod::FixedCap, NormaliseQuantity::Absolute, 1.0});
    CHECK(cap.clamped > 0);
    CHECK(cap.hi == 1.0);
    const auto gc = g();
    for (std::size_t i = 0; i < gc.size(); ++i) {
      CHECK(gc[i] >= 0.0f);
      CHECK(gc[i] <= 1.0f);
      CHECK(gc[i] == Approx(std::min(1.0, std::abs(double(raw[i])) / 1.0)).margin(1e-6));
    }
    normalise_distances(dented, {NormaliseMethod::FixedCap, NormaliseQuantity::Signed, 4.0});
    const auto gsc = g();
    for (std::size_t i = 0; i < gsc.size(); ++i)
      CHECK(gsc[i] == Approx(0.5 * (raw[i] / 4.0 + 1.0)).margin(1e-6));
  }
}

TEST_CASE("surface_distance and hausdorff_distance: identical bytes for any thread count", "[distance]") {
  const Vec3 c(1, 2, 3);
  Mesh fu = star_mesh(40, bone_radius(), c);
  osteomap::test::carve_dent(fu, Vec3(-0.2, 0.3, 1), 0.1, 1.5, c);
  const Mesh bl = star_mesh(31, bone_radius(), c);
  std::vector<float> ref;
  HausdorffResult href;
  {
    ThreadLimit one(1);
    surface_distance(fu, bl);
    ref = distances(fu);
    href = hausdorff_distance(fu, bl);
  }
  SurfaceDistanceOptions serial;
  serial.parallel = false;
  surface_distance(fu, bl, serial);
  CHECK(std::memcmp(distances(fu).data(), ref.data(), ref.size() * sizeof(float)) == 0);
  {
    ThreadLimit two(2);
    surface_distance(fu, bl);
    CHECK(std::memcmp(distances(fu).data(), ref.data(), ref.size() * sizeof(float)) == 0);
    const auto h = hausdorff_distance(fu, bl);
    CHECK(std::memcmp(&h.symmetric_mm, &href.symmetric_mm, sizeof(double)) == 0);
    CHECK(h.a_to_b.from_vertex == href.a_to_b.from_vertex);
  }
  for (auto m : {DistanceMethod::PointToSurface, DistanceMethod::VertexToVertex}) {
    std::vector<float> one_thread;
    {
      ThreadLimit one(1);
      surface_distance(fu, bl, {m, SignMethod::PseudoNormal});
      one_thread = distances(fu);
    }
    surface_distance(fu, bl, {m, SignMethod::PseudoNormal});
    CHECK(distances(fu) == one_thread);
  }
}

TEST_CASE("surface_distance: bad input is rejected with typed exceptions", "[distance]") {
  Mesh good = star_mesh(4, sphere_radius(5));
  Mesh empty;
  CHECK_THROWS_AS(surface_distance(empty, good), InvalidInput);
  CHECK_THROWS_AS(surface_distance(good, empty), InvalidInput);
  CHECK_THROWS_AS(hausdorff_distance(empty, good), InvalidInput);
  Mesh nan = good;
  nan.point(*nan.vertices().begin()) = Point3(0, std::numeric_limits<double>::infinity(), 0);
  CHECK_THROWS_WITH(surface_distance(nan, good), Catch::Contains("non-finite"));
  CHECK_THROWS_AS(hausdorff_distance(good, nan), InvalidInput);
  Mesh quad;
  quad.add_face(quad.add_vertex(Point3(0, 0, 0)), quad.add_vertex(Point3(1, 0, 0)),
                quad.add_vertex(Point3(1, 1, 0)), quad.add_vertex(Point3(0, 1, 0)));
  CHECK_THROWS_WITH(surface_distance(good, quad), Catch::Contains("not a triangle"));
  CHECK_THROWS_AS(hausdorff_distance(good, good, {HausdorffMethod::BoundedError, 0.0}), InvalidInput);
  Mesh fresh = star_mesh(4, sphere_radius(5));
  CHECK_THROWS_WITH(normalise_distances(fresh), Catch::Contains("v:dist_followup_mm"));
  surface_distance(fresh, good);
  CHECK_THROWS_AS(normalise_distances(fresh, {NormaliseMethod::FixedCap, NormaliseQuantity::Absolute, 0.0}),
                  InvalidInput);
  fresh.property_map<VertexIndex, float>(prop::dist_followup_mm).first[*fresh.vertices().begin()] =
      std::nanf("");
  CHECK_THROWS_WITH(normalise_distances(fresh), Catch::Contains("non-finite"));
  CHECK_THROWS_AS(normalise_distances(empty), InvalidInput);
}

// Tests of algorithms/inside: the exact scanline classifier against CGAL::Side_of_triangle_mesh on every
// voxel centre (degenerate rays included), the winding-number mode, and the auto choice.
#include <CGAL/Polygon_mesh_processing/orientation.h>
#include <CGAL/Polygon_mesh_processing/triangulate_faces.h>
#include <CGAL/Side_of_triangle_mesh.h>
#include <CGAL/convex_hull_3.h>

#include <cmath>
#include <random>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/inside.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "support.h"

using namespace osteomap;

namespace {

LabelVolume random_blobs(const Grid& g, std::uint64_t seed, double p) {
  std::mt19937_64 rng(seed);
  LabelVolume v(g, 0);
  for (auto& x : v.data) x = (double(rng() >> 11) * 0x1.0p-53 < p) ? 1 : 0;
  return v;
}

// Compares the classifier with Side_of_triangle_mesh on every voxel centre of the grid padded by 2.
void require_agrees_with_cgal(const Mesh& mesh, const Grid& g, std::int64_t* boundary_count = nullptr) {
  VoxelClassifier cls(mesh, g, {InsideMethod::Exact});
  CGAL::Side_of_triangle_mesh<Mesh, Kernel> side(mesh);
  std::int64_t mismatches = 0, boundary = 0;
  for (std::int64_t k = -2; k < g.nz() + 2; ++k)
    for (std::int64_t j = -2; j < g.ny() + 2; ++j)
      for (std::int64_t i = -2; i < g.nx() + 2; ++i) {
        const Vec3 w = g.to_world(i, j, k);
        const auto s = side(Point3(w[0], w[1], w[2]));
        const VoxelSide want = s == CGAL::ON_BOUNDED_SIDE ? VoxelSide::Inside
                               : s == CGAL::ON_BOUNDARY   ? VoxelSide::Boundary
                                                          : VoxelSide::Outside;
        boundary += want == VoxelSide::Boundary;
        if (cls.side(i, j, k) != want) {
          if (mismatches < 5)
            WARN("voxel " << i << " " << j << " " << k << " cgal " << int(want) << " ours "
                          << int(cls.side(i, j, k)));
          ++mismatches;
        }
      }
  REQUIRE(mismatches == 0);
  if (boundary_count) *boundary_count += boundary;
  // The row-walking box classification equals the per-voxel queries.
  const Index3 lo{-2, -2, -2}, hi{g.nx() + 2, g.ny() + 2, g.nz() + 2};
  const auto box = cls.classify_box(lo, hi);
  std::int64_t box_mismatch = 0;
  for (std::int64_t k = lo[2]; k < hi[2]; ++k)
    for (std::int64_t j = lo[1]; j < hi[1]; ++j)
      for (std::int64_t i = lo[0]; i < hi[0]; ++i)
        box_mismatch += box.at(i - lo[0], j - lo[1], k - lo[2]) != std::uint8_t(cls.side(i, j, k));
  REQUIRE(box_mismatch == 0);
}

// A closed triangulated convex polytope whose vertices are voxel centres (integer index coordinates) of g:
// rays along the grid axes pass through its vertices and along its edges and faces.
Mesh lattice_polytope(const Grid& g, std::mt19937_64& rng, int n) {
  std::vector<Point3> pts;
  for (int t = 0; t < n; ++t) {
    const Vec3 w = g.to_world(std::int64_t(1 + rng() % std::uint64_t(g.nx() - 2)),
                              std::int64_t(1 + rng() % std::uint64_t(g.ny() - 2)),
                              std::int64_t(1 + rng() % std::uint64_t(g.nz() - 2)));
    pts.emplace_back(w[0], w[1], w[2]);
  }
  Mesh m;
  CGAL::convex_hull_3(pts.begin(), pts.end(), m);
  CGAL::Polygon_mesh_processing::triangulate_faces(m);
  return m;
}

}  // namespace

TEST_CASE("inside: exact scanline equals Side_of_triangle_mesh on marching-cubes meshes",
          "[algorithms][inside]") {
  Mat4 oblique = Mat4::Identity();
  const double t = 0.4;
  oblique.topLeftCorner<3, 3>() << std::cos(t), 0, std::sin(t), 0, 1, 0, -std::sin(t), 0, std::cos(t);
  oblique.topLeftCorner<3, 3>() = oblique.topLeftCorner<3, 3>() * Vec3(0.7, 1.1, 2.0).asDiagonal();
  oblique.topRightCorner<3, 1>() = Vec3(3, -4, 5);
  const std::vector<Grid> grids = {Grid::axis_aligned({10, 9, 8}, Vec3(1, 1, 1)),
                                   Grid::axis_aligned({10, 9, 8}, Vec3(0.5, 0.5, 3.0), Vec3(-2.25, 1.5, 7)),
                                   Grid({10, 9, 8}, oblique)};
  for (std::size_t gi = 0; gi < grids.size(); ++gi)
    for (std::uint64_t seed = 1; seed <= 6; ++seed)
      for (double sigma : {0.0, 0.7}) {
        INFO("grid " << gi << " seed " << seed << " sigma " << sigma);
        const auto mask = random_blobs(grids[gi], seed, 0.35 + 0.05 * double(seed));
        ExtractSurfacesOptions o;
        o.smoothing_sigma_vox = sigma;
        o.preserve_volume = seed % 2 == 0;
        const auto res = extract_surfaces(mask, o);
        const Mesh& m = *res.surfaces[0].mesh;
        require_agrees_with_cgal(m, grids[gi]);
        // ... and with the mask itself: the surface separates the voxel centres exactly.
        VoxelClassifier cls(m, grids[gi], {InsideMethod::Exact});
        std::int64_t wrong = 0;
        for (std::int64_t k = 0; k < grids[gi].nz(); ++k)
          for (std::int64_t j = 0; j < grids[gi].ny(); ++j)
            for (std::int64_t i = 0; i < grids[gi].nx(); ++i)
              wrong += (cls.side(i, j, k) == VoxelSide::Inside) != (mask.at(i, j, k) == 1);
        REQUIRE(wrong == 0);
      }
}

TEST_CASE("inside: lattice polytopes (rays through vertices, edges and faces) agree with CGAL",
          "[algorithms][inside]") {
  const Grid g = Grid::axis_aligned({12, 11, 10}, Vec3(1, 1, 1), Vec3(0.5, -3, 2));
  std::mt19937_64 rng(3);
  std::int64_t boundary = 0;
  for (int rep = 0; rep < 25; ++rep) {
    INFO("polytope " << rep);
    const Mesh m = lattice_polytope(g, rng, 6 + rep % 10);
    if (m.number_of_faces() < 4) continue;
    require_agrees_with_cgal(m, g, &boundary);
  }
  CHECK(boundary > 0);  // voxel centres on faces, edges and vertices did occur and were classified Boundary
}

TEST_CASE("inside: open meshes — exact refuses, auto switches to winding", "[algorithms][inside]") {
  const Grid g = Grid::axis_aligned({24, 24, 24}, Vec3(1, 1, 1), Vec3(-11.5, -11.5, -11.5));
  LabelVolume ball(g, 0);
  for (std::int64_t k = 0; k < 24; ++k)
    for (std::int64_t j = 0; j < 24; ++j)
      for (std::int64_t i = 0; i < 24; ++i) ball.at(i, j, k) = g.to_world(i, j, k).norm() < 9.0;
  const auto res = extract_surfaces(ball);
  Mesh closed = *res.surfaces[0].mesh;
  Mesh open = closed;
  // Remove the faces in a cap around +z (a hole of radius ≈ 3 mm).
  std::vector<FaceIndex> cap;
  for (auto f : open.faces()) {
    const auto& p = open.point(open.target(open.halfedge(f)));
    if (p.z() > 8.0 && std::hypot(p.x(), p.y()) < 3.0) cap.push_back(f);
  }
  REQUIRE(!cap.empty());
  for (auto f : cap) CGAL::Euler::remove_face(open.halfedge(f), open);
  open.collect_garbage();

  REQUIRE_THROWS_AS(VoxelClassifier(open, g, {InsideMethod::Exact}), TopologyError);
  VoxelClassifier autoc(open, g, {InsideMethod::Auto});
  CHECK(autoc.method() == InsideMethod::Winding);
  CHECK_THAT(autoc.reason(), Catch::Contains("border edges"));
  VoxelClassifier exact(closed, g, {InsideMethod::Exact});
  VoxelClassifier autoclosed(closed, g, {InsideMethod::Auto});
  CHECK(autoclosed.method() == InsideMethod::Exact);
  std::int64_t far = 0, wrong = 0;
  for (std::int64_t k = 0; k < 24; ++k)
    for (std::int64_t j = 0; j < 24; ++j)
      for (std::int64_t i = 0; i < 24; ++i) {
        const Vec3 w = g.to_world(i, j, k);
        const Vec3 hole(0, 0, 9.0);
        if ((w - hole).norm() < 3.0 + 1.0) continue;  // within one voxel of the hole
        ++far;
        wrong += autoc.side(i, j, k) != exact.side(i, j, k);
      }
  CHECK(far > 10000);
  CHECK(wrong == 0);
}

TEST_CASE("inside: winding numbers of a closed mesh are 1 inside and 0 outside", "[algorithms][inside]") {
  const Grid g = Grid::axis_aligned({20, 20, 20}, Vec3(1, 1, 1), Vec3(-9.5, -9.5, -9.5));
  LabelVolume ball(g, 0);
  for (std::int64_t k = 0; k < 20; ++k)
    for (std::int64_t j = 0; j < 20; ++j)
      for (std::int64_t i = 0; i < 20; ++i) ball.at(i, j, k) = g.to_world(i, j, k).norm() < 7.0;
  const auto res = extract_surfaces(ball);
  const Mesh& m = *res.surfaces[0].mesh;
  VoxelClassifier w(m, g, {InsideMethod::Winding});
  double worst = 0;
  for (std::int64_t k = 0; k < 20; ++k)
    for (std::int64_t j = 0; j < 20; ++j)
      for (std::int64_t i = 0; i < 20; ++i) {
        const double expected = ball.at(i, j, k) ? 1.0 : 0.0;
        worst = std::max(worst, std::abs(w.winding_number(i, j, k) - expected));
        REQUIRE(w.side(i, j, k) == (ball.at(i, j, k) ? VoxelSide::Inside : VoxelSide::Outside));
      }
  CHECK(worst < 0.05);
}

TEST_CASE("inside: an inside-out mesh is detected; winding numbers are negated back, exact parity unchanged",
          "[algorithms][inside][regression]") {
  // Regression (issues 15, 17): an inverted mesh gave w = −1 inside, so winding put every voxel outside
  // (100 % NaN internal values, exit 0).
  const Grid g = Grid::axis_aligned({20, 20, 20}, Vec3(1, 1, 1), Vec3(-9.5, -9.5, -9.5));
  LabelVolume ball(g, 0);
  for (std::int64_t k = 0; k < 20; ++k)
    for (std::int64_t j = 0; j < 20; ++j)
      for (std::int64_t i = 0; i < 20; ++i) ball.at(i, j, k) = g.to_world(i, j, k).norm() < 7.0;
  const Mesh outward = *extract_surfaces(ball).surfaces[0].mesh;
  Mesh inverted = outward;
  CGAL::Polygon_mesh_processing::reverse_face_orientations(inverted);
  for (const InsideMethod method : {InsideMethod::Winding, InsideMethod::Exact, InsideMethod::Auto}) {
    INFO(to_string(method));
    VoxelClassifier good(outward, g, {method});
    VoxelClassifier bad(inverted, g, {method});
    CHECK_FALSE(good.inverted());
    CHECK(bad.inverted());
    CHECK(bad.signed_volume_mm3() == Approx(-good.signed_volume_mm3()).epsilon(1e-12));
    CHECK(good.signed_volume_mm3() > 0);
    CHECK_THAT(bad.reason(), Catch::Contains("inverted mesh (faces point inward"));
    const Index3 lo{0, 0, 0}, hi{20, 20, 20};
    CHECK(bad.classify_box(lo, hi).data == good.classify_box(lo, hi).data);
    for (std::int64_t k = 0; k < 20; ++k)
      for (std::int64_t j = 0; j < 20; ++j)
        for (std::int64_t i = 0; i < 20; ++i)
          REQUIRE(bad.side(i, j, k) == (ball.at(i, j, k) ? VoxelSide::Inside : VoxelSide::Outside));
    CHECK(bad.winding_number(10, 10, 10) == Approx(1.0).margin(0.05));
  }
}

TEST_CASE("inside: a vertex of huge valence skips the quadratic self-intersection test (auto → winding)",
          "[algorithms][inside][regression]") {
  // Regression (issue 17): `--inside auto` took 51 s on a closed mesh with one vertex of valence 20 000
  // (CGAL's self-intersection test compares every pair of faces sharing a vertex).
  const std::size_t N = 3000;
  std::vector<Point3> pts = {{0, 0, 8}, {0, 0, -8}};
  for (std::size_t i = 0; i < N; ++i)
    pts.emplace_back(8 * std::cos(2 * M_PI * double(i) / double(N)),
                     8 * std::sin(2 * M_PI * double(i) / double(N)), 0);
  Mesh m;
  for (const Point3& p : pts) m.add_vertex(p);
  for (std::size_t i = 0; i < N; ++i) {
    const auto a = VertexIndex(Mesh::size_type(2 + i)), b = VertexIndex(Mesh::size_type(2 + (i + 1) % N));
    m.add_face(VertexIndex(0), a, b);
    m.add_face(VertexIndex(1), b, a);
  }
  REQUIRE(m.number_of_faces() == 2 * N);
  const Grid g = Grid::axis_aligned({20, 20, 20}, Vec3(1, 1, 1), Vec3(-9.5, -9.5, -9.5));
  VoxelClassifier c(m, g, {InsideMethod::Auto});
  CHECK(c.method() == InsideMethod::Winding);
  CHECK_THAT(c.reason(),
             Catch::Contains("self-intersections not tested") && Catch::Contains("maximum valence 3000"));
  // 2·C(3000, 2) pairs against 32·6000 + 10^6.
  CHECK(self_intersection_pair_budget(6000) == 1192000);
  // The answer is still right: the bipyramid |x|/8·… ; voxel centres well inside and outside.
  CHECK(c.side(10, 10, 10) == VoxelSide::Inside);   // (0.5, 0.5, 0.5)
  CHECK(c.side(10, 10, 17) == VoxelSide::Outside);  // z = 7.5: above the cone at r ≈ 0.7
  CHECK(c.side(0, 0, 10) == VoxelSide::Outside);
  // An ordinary closed mesh is still tested and classified exactly.
  LabelVolume ball(g, 0);
  for (std::int64_t k = 0; k < 20; ++k)
    for (std::int64_t j = 0; j < 20; ++j)
      for (std::int64_t i = 0; i < 20; ++i) ball.at(i, j, k) = g.to_world(i, j, k).norm() < 7.0;
  VoxelClassifier s(*extract_surfaces(ball).surfaces[0].mesh, g, {InsideMethod::Auto});
  CHECK(s.method() == InsideMethod::Exact);
  CHECK(s.reason() == "closed 2-manifold, no self-intersections");
}

TEST_CASE("inside: a vertex beyond the index range is refused before any integer conversion",
          "[algorithms][inside][regression]") {
  // Regression (issue 17): a vertex at 1e20–1e308 mm was converted to int64 indices (undefined behaviour).
  const Grid g = Grid::axis_aligned({10, 10, 10}, Vec3(1, 1, 1));
  for (const double far : {1e20, -1e300, 1.7e308}) {
    Mesh m;
    const auto a = m.add_vertex(Point3(0, 0, 0)), b = m.add_vertex(Point3(5, 0, 0)),
               c = m.add_vertex(Point3(0, far, 0)), d = m.add_vertex(Point3(0, 0, 5));
    m.add_face(a, c, b);
    m.add_face(a, b, d);
    m.add_face(a, d, c);
    m.add_face(b, c, d);
    for (const InsideMethod method : {InsideMethod::Exact, InsideMethod::Winding, InsideMethod::Auto}) {
      try {
        VoxelClassifier cls(m, g, {method});
        FAIL("accepted a vertex at " << far);
      } catch (const InvalidInput& e) {
        CHECK_THAT(e.what(), Catch::Contains("mesh vertex 2 at (0, ") &&
                                 Catch::Contains("beyond the image's index range"));
      }
    }
  }
}

TEST_CASE("inside: PointWinding at arbitrary points — a cube, the cube open, the cube inside out",
          "[algorithms][inside]") {
  // The cube [-1, 1]^3 as 12 outward triangles (vertex index = 4·(x>0) + 2·(y>0) + (z>0)).
  const int faces[12][3] = {{0, 1, 3}, {0, 3, 2}, {4, 6, 7}, {4, 7, 5}, {0, 4, 5}, {0, 5, 1},
                            {2, 3, 7}, {2, 7, 6}, {0, 2, 6}, {0, 6, 4}, {1, 5, 7}, {1, 7, 3}};
  auto cube = [&](bool drop_x_plus, bool flip) {
    Mesh m;
    std::vector<VertexIndex> v;
    for (int i = 0; i < 8; ++i)
      v.push_back(m.add_vertex(Point3(i & 4 ? 1 : -1, i & 2 ? 1 : -1, i & 1 ? 1 : -1)));
    for (int f = 0; f < 12; ++f) {
      if (drop_x_plus && (f == 2 || f == 3)) continue;
      const auto& t = faces[f];
      REQUIRE(m.add_face(v[std::size_t(t[0])], v[std::size_t(flip ? t[2] : t[1])],
                         v[std::size_t(flip ? t[1] : t[2])]) != Mesh::null_face());
    }
    return m;
  };
  const PointWinding closed(cube(false, false));
  CHECK(closed(Vec3(0, 0, 0)) == Approx(1.0).margin(1e-12));
  CHECK(closed(Vec3(0.9, -0.3, 0.7)) == Approx(1.0).margin(1e-12));
  CHECK(closed(Vec3(3, 0, 0)) == Approx(0.0).margin(1e-12));
  CHECK(closed(Vec3(40, 50, -60)) == Approx(0.0).margin(1e-9));  // far: the dipole expansion
  // Open: the face x = +1 removed; at the centre, the solid angle of the five faces left over 4π.
  const PointWinding open(cube(true, false));
  CHECK(open(Vec3(0, 0, 0)) == Approx(5.0 / 6.0).margin(1e-12));
  // Inside out: not negated.
  const PointWinding inverted(cube(false, true));
  CHECK(inverted(Vec3(0, 0, 0)) == Approx(-1.0).margin(1e-12));
  CHECK_THROWS_AS(PointWinding(cube(false, false), 0.5), InvalidOption);
  CHECK_THROWS_AS(PointWinding(Mesh()), InvalidInput);
}

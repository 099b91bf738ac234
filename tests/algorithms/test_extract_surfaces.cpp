// Tests of algorithms/extract_surfaces: validity for any binary mask, exact voxel separation, analytic
// shapes, affines.
#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Side_of_triangle_mesh.h>

#include <cmath>
#include <random>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/algorithms/mesh_checks.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "support.h"

using namespace osteomap;

namespace {

LabelVolume make_mask(const Grid& g, const std::function<int(std::int64_t, std::int64_t, std::int64_t)>& f) {
  LabelVolume v(g);
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i) v.at(i, j, k) = f(i, j, k);
  return v;
}

// Every voxel centre of `label` is strictly inside the mesh and every other voxel centre strictly outside.
std::int64_t misclassified_voxels(const Mesh& mesh, const LabelVolume& v, int label) {
  CGAL::Side_of_triangle_mesh<Mesh, Kernel> side(mesh);
  std::int64_t bad = 0;
  for (std::int64_t k = 0; k < v.grid.nz(); ++k)
    for (std::int64_t j = 0; j < v.grid.ny(); ++j)
      for (std::int64_t i = 0; i < v.grid.nx(); ++i) {
        const Vec3 w = v.grid.to_world(i, j, k);
        const auto s = side(Point3(w[0], w[1], w[2]));
        const bool want_in = v.at(i, j, k) == label;
        if ((want_in && s != CGAL::ON_BOUNDED_SIDE) || (!want_in && s != CGAL::ON_UNBOUNDED_SIDE)) ++bad;
      }
  return bad;
}

void require_valid_and_exact(const LabelVolume& v, const ExtractSurfacesOptions& o) {
  const auto res = extract_surfaces(v, o);
  for (const auto& s : res.surfaces) {
    INFO("label " << s.label << " sigma " << o.smoothing_sigma_vox);
    const auto rep = check_mesh(*s.mesh);
    INFO(rep.describe());
    REQUIRE(rep.valid());
    REQUIRE(misclassified_voxels(*s.mesh, v, s.label) == 0);
    REQUIRE(s.stats.volume_mm3 > 0);
  }
}

}  // namespace

TEST_CASE("extract_surfaces: random binary masks give valid meshes that separate the voxels exactly",
          "[algorithms][extract]") {
  const Grid g = Grid::axis_aligned({9, 8, 7}, Vec3(1.0, 1.3, 0.7), Vec3(-3, 2, 5));
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    std::mt19937_64 rng(seed);
    const double p = 0.2 + 0.6 * double(seed % 5) / 4.0;
    const int nlabels = 1 + int(seed % 3);
    const auto v = make_mask(g, [&](auto, auto, auto) {
      const double u = double(rng() >> 11) * 0x1.0p-53;
      return u < p ? 1 + int(rng() % std::uint64_t(nlabels)) : 0;
    });
    INFO("seed " << seed);
    ExtractSurfacesOptions o;
    o.smoothing_sigma_vox = 0.0;
    require_valid_and_exact(v, o);
    o.smoothing_sigma_vox = 0.7;
    require_valid_and_exact(v, o);
  }
}

TEST_CASE("extract_surfaces: hard configurations (edge/corner contacts, thin parts, cavities, border)",
          "[algorithms][extract]") {
  const Grid g = Grid::axis_aligned({6, 6, 6}, Vec3(1, 1, 1));
  struct Case {
    const char* name;
    std::function<int(std::int64_t, std::int64_t, std::int64_t)> f;
    int components;
    int genus;
  };
  const std::vector<Case> cases = {
      {"single voxel", [](auto i, auto j, auto k) { return i == 2 && j == 2 && k == 2; }, 1, 0},
      {"edge contact",
       [](auto i, auto j, auto k) { return k == 2 && ((i == 2 && j == 2) || (i == 3 && j == 3)); }, 2, 0},
      {"corner contact",
       [](auto i, auto j, auto k) { return (i == 2 && j == 2 && k == 2) || (i == 3 && j == 3 && k == 3); }, 2,
       0},
      {"checkerboard", [](auto i, auto j, auto k) { return (i + j + k) % 2 == 0; }, 0, 0},
      {"whole volume (touches border)", [](auto, auto, auto) { return 1; }, 1, 0},
      {"thin plane", [](auto i, auto, auto) { return i == 0; }, 1, 0},
      {"one-voxel line", [](auto i, auto j, auto) { return i == 3 && j == 3; }, 1, 0},
      {"hollow cube (cavity)",
       [](auto i, auto j, auto k) {
         const bool shell = i >= 1 && i <= 4 && j >= 1 && j <= 4 && k >= 1 && k <= 4;
         const bool hole = i >= 2 && i <= 3 && j >= 2 && j <= 3 && k >= 2 && k <= 3;
         return shell && !hole;
       },
       2, 0},
      {"ring (genus 1)",
       [](auto i, auto j, auto k) {
         return k == 2 && i >= 1 && i <= 4 && j >= 1 && j <= 4 && !(i >= 2 && i <= 3 && j >= 2 && j <= 3);
       },
       1, 1},
  };
  for (const auto& c : cases) {
    INFO(c.name);
    const auto v = make_mask(g, [&](auto i, auto j, auto k) { return c.f(i, j, k) ? 1 : 0; });
    for (double sigma : {0.0, 0.7, 1.5}) {
      ExtractSurfacesOptions o;
      o.smoothing_sigma_vox = sigma;
      require_valid_and_exact(v, o);
      const auto res = extract_surfaces(v, o);
      REQUIRE(res.surfaces.size() == 1);
      if (c.components > 0) {
        CHECK(res.surfaces[0].stats.components == c.components);
        CHECK(res.surfaces[0].stats.genus == c.genus);
      }
    }
  }
}

TEST_CASE("extract_surfaces: the warning of a one-voxel hole gives its shell's volume, not 0.0",
          "[algorithms][extract][regression]") {
  // Regression (TPTBox's CT sample: "1 closed cavities (inner shells, 0.0 mm^3)"): a one-voxel hole in a
  // 5-voxel cube, smoothed by 0.7 voxel, leaves a tiny inner shell. Its volume is printed to two
  // significant digits, and it equals the inner component's enclosed volume (the oracle: the mesh's
  // volume with and without the cavity filled).
  const Grid g = Grid::axis_aligned({9, 9, 9}, Vec3(1.5, 1.5, 1.5));
  const auto v = make_mask(g, [](auto i, auto j, auto k) {
    const bool cube = i >= 2 && i <= 6 && j >= 2 && j <= 6 && k >= 2 && k <= 6;
    return cube && !(i == 4 && j == 4 && k == 4) ? 1 : 0;
  });
  const auto res = extract_surfaces(v);
  REQUIRE(res.surfaces.size() == 1);
  REQUIRE(res.surfaces[0].warnings.size() == 1);
  const std::string& w = res.surfaces[0].warnings[0];
  INFO(w);
  CHECK(w.find("1 closed cavities (inner shells, ") != std::string::npos);
  CHECK(w.find("(inner shells, 0.0 mm^3)") == std::string::npos);
  ExtractSurfacesOptions filled;
  filled.fill_cavities = true;
  const double cavity =
      extract_surfaces(v, filled).surfaces[0].stats.volume_mm3 - res.surfaces[0].stats.volume_mm3;
  REQUIRE(cavity > 0.0);
  const auto at = w.find("(inner shells, ") + std::string("(inner shells, ").size();
  CHECK(std::stod(w.substr(at)) == Approx(cavity).epsilon(0.05));
}

TEST_CASE("extract_surfaces: spheres and ellipsoids match analytic area and volume",
          "[algorithms][extract]") {
  struct Shape {
    Vec3 radii;
    Vec3 spacing;
  };
  const std::vector<Shape> shapes = {
      {{10, 10, 10}, {1, 1, 1}}, {{10, 10, 10}, {0.5, 0.5, 0.5}}, {{10, 10, 10}, {0.5, 0.5, 1.5}},
      {{14, 9, 7}, {1, 1, 1}},   {{14, 9, 7}, {0.4, 0.6, 0.8}},   {{12, 12, 12}, {0.9, 0.9, 2.0}},
  };
  for (const auto& s : shapes) {
    const Index3 dims{std::int64_t(2 * s.radii[0] / s.spacing[0]) + 5,
                      std::int64_t(2 * s.radii[1] / s.spacing[1]) + 5,
                      std::int64_t(2 * s.radii[2] / s.spacing[2]) + 5};
    const Vec3 origin = -0.5 * Vec3(double(dims[0] - 1) * s.spacing[0], double(dims[1] - 1) * s.spacing[1],
                                    double(dims[2] - 1) * s.spacing[2]) +
                        Vec3(0.13, -0.21, 0.07);
    const Grid g = Grid::axis_aligned(dims, s.spacing, origin);
    const auto v = make_mask(g, [&](auto i, auto j, auto k) {
      const Vec3 p = g.to_world(i, j, k);
      return p.cwiseQuotient(s.radii).squaredNorm() <= 1.0 ? 1 : 0;
    });
    const double a = s.radii[0], b = s.radii[1], c = s.radii[2];
    const double vol = 4.0 / 3.0 * M_PI * a * b * c;
    const double pp = 1.6075;  // Knud Thomsen's formula, |error| ≤ 1.061%
    const double area =
        4 * M_PI *
        std::pow((std::pow(a * b, pp) + std::pow(a * c, pp) + std::pow(b * c, pp)) / 3.0, 1.0 / pp);
    const auto res = extract_surfaces(v);
    REQUIRE(res.surfaces.size() == 1);
    const auto& st = res.surfaces[0].stats;
    INFO("radii " << s.radii.transpose() << " spacing " << s.spacing.transpose() << " volume "
                  << st.volume_mm3 << " analytic " << vol << " voxel " << st.voxel_volume_mm3 << " area "
                  << st.area_mm2 << " analytic " << area);
    CHECK(std::abs(st.volume_mm3 - st.voxel_volume_mm3) <= 0.02 * st.voxel_volume_mm3);
    CHECK(std::abs(st.volume_mm3 - vol) <= 0.03 * vol);
    CHECK(std::abs(st.area_mm2 - area) <= 0.06 * area);
    CHECK(st.components == 1);
    CHECK(st.genus == 0);
    CHECK(check_mesh(*res.surfaces[0].mesh).valid());
  }
}

TEST_CASE("extract_surfaces: permuted and oblique affines map vertices exactly", "[algorithms][extract]") {
  // One voxel at index (2,3,1) without smoothing: its vertices are the six face centres of the voxel,
  // index (2±½,3,1), (2,3±½,1), (2,3,1±½), mapped through the affine.
  Mat4 pir = Mat4::Zero();  // PIR: i → −y (posterior), j → −z (inferior), k → +x (right)
  pir(1, 0) = -1.0;
  pir(2, 1) = -2.0;
  pir(0, 2) = 0.5;
  pir.topRightCorner<3, 1>() = Vec3(10, 20, 30);
  pir(3, 3) = 1;
  Mat4 oblique = Mat4::Identity();
  const double t = 0.3;
  oblique.topLeftCorner<3, 3>() << std::cos(t), -std::sin(t), 0, std::sin(t), std::cos(t), 0, 0, 0, 1;
  oblique.topLeftCorner<3, 3>() = oblique.topLeftCorner<3, 3>() * Vec3(0.8, 0.8, 2.5).asDiagonal();
  oblique.topRightCorner<3, 1>() = Vec3(-5, 7, 1);
  for (const Mat4& a : {pir, oblique}) {
    const Grid g({5, 6, 4}, a);
    const auto v = make_mask(g, [](auto i, auto j, auto k) { return i == 2 && j == 3 && k == 1 ? 7 : 0; });
    ExtractSurfacesOptions o;
    o.smoothing_sigma_vox = 0.0;
    o.preserve_volume = false;  // iso-level ½: vertices at edge midpoints
    o.relax_iterations = 0;
    const auto res = extract_surfaces(v, o);
    REQUIRE(res.surfaces.size() == 1);
    const Mesh& m = *res.surfaces[0].mesh;
    REQUIRE(m.number_of_vertices() == 6);
    std::vector<Vec3> expected;
    for (int d = 0; d < 3; ++d)
      for (double s : {-0.5, 0.5}) {
        Vec3 idx(2, 3, 1);
        idx[d] += s;
        expected.push_back(a.topLeftCorner<3, 3>() * idx + a.topRightCorner<3, 1>());
      }
    for (auto vi : m.vertices()) {
      const auto& p = m.point(vi);
      double best = 1e9;
      for (const auto& e : expected) best = std::min(best, (Vec3(p.x(), p.y(), p.z()) - e).norm());
      CHECK(best < 1e-12);
    }
    CHECK(check_mesh(m).valid());  // outward even though PIR has a negative determinant
    CHECK(res.surfaces[0].stats.volume_mm3 > 0);
  }
}

TEST_CASE("extract_surfaces: label selection, largest component, absent labels", "[algorithms][extract]") {
  const Grid g = Grid::axis_aligned({12, 8, 8}, Vec3(1, 1, 1));
  const auto v = make_mask(g, [](auto i, auto j, auto k) {
    if (i >= 1 && i <= 4 && j >= 1 && j <= 4 && k >= 1 && k <= 4) return 3;  // big cube of label 3
    if (i == 8 && j == 2 && k == 2) return 3;                                // a lone voxel of label 3
    if (i >= 7 && i <= 10 && j >= 5 && k >= 4) return 5;
    return 0;
  });
  CHECK(labels_present(v) == std::vector<int>{3, 5});
  ExtractSurfacesOptions o;
  o.labels = {5};
  auto res = extract_surfaces(v, o);
  REQUIRE(res.surfaces.size() == 1);
  CHECK(res.surfaces[0].label == 5);
  o.labels = {3};
  res = extract_surfaces(v, o);
  CHECK(res.surfaces[0].stats.components == 2);
  CHECK(res.surfaces[0].stats.voxels == 65);
  o.largest_component_only = true;
  res = extract_surfaces(v, o);
  CHECK(res.surfaces[0].stats.components == 1);
  CHECK(res.surfaces[0].stats.volume_mm3 > 50.0);
  o.labels = {4};
  REQUIRE_THROWS_AS(extract_surfaces(v, o), InvalidInput);
  REQUIRE_THROWS_WITH(extract_surfaces(v, o), Catch::Contains("label 4"));
  LabelVolume empty(g, 0);
  REQUIRE_THROWS_AS(extract_surfaces(empty), InvalidInput);
}

TEST_CASE("extract_surfaces: serial and parallel give identical meshes", "[algorithms][extract]") {
  const Grid g = Grid::axis_aligned({20, 18, 16}, Vec3(1, 1, 1));
  std::mt19937_64 rng(11);
  const auto v = make_mask(g, [&](auto i, auto j, auto k) {
    const int l = 1 + int((i / 5) + 4 * (j / 6));
    return (rng() % 10 < 7 && k > 1 && k < 14) ? l : 0;
  });
  ExtractSurfacesOptions a, b;
  b.parallel = false;
  const auto ra = extract_surfaces(v, a), rb = extract_surfaces(v, b);
  // From the mask's label_boxes given (as analyse_spine does): the same surfaces.
  const auto rc = extract_surfaces(v, osteomap::label_boxes(v), a);
  REQUIRE(ra.surfaces.size() == rb.surfaces.size());
  REQUIRE(ra.surfaces.size() == rc.surfaces.size());
  for (std::size_t s = 0; s < ra.surfaces.size(); ++s) {
    const Mesh &ma = *ra.surfaces[s].mesh, &mb = *rb.surfaces[s].mesh, &mc = *rc.surfaces[s].mesh;
    REQUIRE(ma.number_of_vertices() == mb.number_of_vertices());
    REQUIRE(ma.number_of_faces() == mb.number_of_faces());
    REQUIRE(ma.number_of_vertices() == mc.number_of_vertices());
    for (auto vi : ma.vertices()) REQUIRE(ma.point(vi) == mb.point(vi));
    for (auto vi : ma.vertices()) REQUIRE(ma.point(vi) == mc.point(vi));
  }
}

TEST_CASE("extract_surfaces: decimation and remeshing keep closed meshes", "[algorithms][extract]") {
  const Grid g = Grid::axis_aligned({30, 30, 30}, Vec3(1, 1, 1), Vec3(-14.5, -14.5, -14.5));
  const auto v =
      make_mask(g, [&](auto i, auto j, auto k) { return g.to_world(i, j, k).norm() <= 11.0 ? 1 : 0; });
  const auto full = extract_surfaces(v);
  ExtractSurfacesOptions o;
  o.decimate_ratio = 0.3;
  const auto dec = extract_surfaces(v, o);
  CHECK(dec.surfaces[0].stats.faces < full.surfaces[0].stats.faces / 2);
  CHECK(check_mesh(*dec.surfaces[0].mesh).closed());
  CHECK(std::abs(dec.surfaces[0].stats.volume_mm3 - full.surfaces[0].stats.volume_mm3) <
        0.02 * full.surfaces[0].stats.volume_mm3);
  o = {};
  o.remesh_edge_mm = 1.5;
  const auto rem = extract_surfaces(v, o);
  CHECK(check_mesh(*rem.surfaces[0].mesh).closed());
  CHECK(std::abs(rem.surfaces[0].stats.volume_mm3 - full.surfaces[0].stats.volume_mm3) <
        0.02 * full.surfaces[0].stats.volume_mm3);
}

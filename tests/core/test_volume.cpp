// Grid and Volume: the index→world affine, checked against hand computations in millimetres.
#include <cmath>
#include <limits>

#include "osteomap/core/errors.h"
#include "osteomap/core/volume.h"
#include "support.h"

using Catch::Matchers::Contains;
using osteomap::Grid;
using osteomap::Index3;
using osteomap::InvalidInput;
using osteomap::Mat4;
using osteomap::Vec3;

namespace {

// VerSe-style PIR grid: array axis 0 runs Posterior (-y, 1 mm), axis 1 Inferior (-z, 1 mm), axis 2 Right
// (+x, 2 mm). The affine's columns are the world axes permuted and signed.
Mat4 pir_affine() {
  Mat4 a;
  a << 0, 0, 2, -77,   //
      -1, 0, 0, 218,   //
      0, -1, 0, -808,  //
      0, 0, 0, 1;
  return a;
}

// Oblique grid: rotated 30° about +z, anisotropic spacing 0.5 × 0.8 × 2.5 mm, origin (10, -20, 5).
Mat4 oblique_affine() {
  const double c = std::sqrt(3.0) / 2.0, s = 0.5;
  Mat4 a;
  a << 0.5 * c, -0.8 * s, 0, 10,  //
      0.5 * s, 0.8 * c, 0, -20,   //
      0, 0, 2.5, 5,               //
      0, 0, 0, 1;
  return a;
}

void require_vec(const Vec3& got, const Vec3& want, double tol = 1e-12) {
  INFO("got " << got.transpose() << ", want " << want.transpose());
  REQUIRE((got - want).norm() <= tol);
}

}  // namespace

TEST_CASE("volume: index to world and back round-trips", "[core]") {
  const Grid g({7, 9, 5}, oblique_affine());
  for (const Vec3& ijk : {Vec3(0, 0, 0), Vec3(6, 8, 4), Vec3(1.25, -3.5, 2.75), Vec3(100, 200, -50)})
    require_vec(g.to_index(g.to_world(ijk)), ijk, 1e-10);
  for (const Vec3& p : {Vec3(0, 0, 0), Vec3(12.5, -17.25, 9), Vec3(-300, 400, 25)})
    require_vec(g.to_world(g.to_index(p)), p, 1e-10);
  REQUIRE((g.world_to_index() * g.index_to_world() - Mat4::Identity()).norm() < 1e-12);
}

TEST_CASE("volume: permuted PIR affine gives hand-computed world positions", "[core]") {
  const Grid g({161, 338, 61}, pir_affine());
  // world = (-77 + 2k, 218 - i, -808 - j)
  require_vec(g.to_world(0, 0, 0), Vec3(-77, 218, -808));
  require_vec(g.to_world(10, 0, 0), Vec3(-77, 208, -808));
  require_vec(g.to_world(0, 5, 0), Vec3(-77, 218, -813));
  require_vec(g.to_world(0, 0, 3), Vec3(-71, 218, -808));
  require_vec(g.to_world(10, 5, 3), Vec3(-71, 208, -813));
  require_vec(g.to_index(Vec3(-71, 208, -813)), Vec3(10, 5, 3));

  REQUIRE(g.nearest_voxel(Vec3(-71.4, 207.6, -813.3)) == Index3{10, 5, 3});
  REQUIRE(g.nearest_voxel(Vec3(-77, 218.4, -807.6)) == Index3{0, 0, 0});
  // Outside the grid is reported, not clamped: x = -79 is k = -1.
  REQUIRE(g.nearest_voxel(Vec3(-79, 218, -808)) == Index3{0, 0, -1});
  REQUIRE_FALSE(g.contains(0, 0, -1));

  require_vec(g.spacing(), Vec3(1, 1, 2));
  REQUIRE(g.voxel_volume() == Approx(2.0));
  // Voxel centres span i 0..160, j 0..337, k 0..60.
  const auto b = g.world_bounds();
  require_vec(b[0], Vec3(-77, 218 - 160, -808 - 337));
  require_vec(b[1], Vec3(-77 + 120, 218, -808));
}

TEST_CASE("volume: oblique affine gives hand-computed world positions", "[core]") {
  const Grid g({7, 9, 5}, oblique_affine());
  // cos 30° = 0.8660254037844386, sin 30° = 0.5.
  // (2,0,0): origin + 2·0.5·(cos, sin, 0) = (10.8660254037844386, -19.5, 5)
  require_vec(g.to_world(2, 0, 0), Vec3(10.8660254037844386, -19.5, 5));
  // (0,5,0): origin + 5·0.8·(-sin, cos, 0) = (8, -16.5358983848622456, 5)
  require_vec(g.to_world(0, 5, 0), Vec3(8, -16.5358983848622456, 5));
  // (0,0,4): origin + 4·2.5·(0, 0, 1) = (10, -20, 15)
  require_vec(g.to_world(0, 0, 4), Vec3(10, -20, 15));
  // (2,5,4): the sum of the three steps = (8.8660254037844386, -16.0358983848622456, 15)
  require_vec(g.to_world(2, 5, 4), Vec3(8.8660254037844386, -16.0358983848622456, 15));

  // A point 0.3 voxel off the centre of (2, 5, 4) along each axis rounds back to it.
  const Vec3 p = g.to_world(Vec3(2.3, 4.7, 4.3));
  REQUIRE(g.nearest_voxel(p) == Index3{2, 5, 4});

  require_vec(g.spacing(), Vec3(0.5, 0.8, 2.5), 1e-12);
  REQUIRE(g.voxel_volume() == Approx(0.5 * 0.8 * 2.5).epsilon(1e-12));
  REQUIRE(g.size() == 7 * 9 * 5);
  REQUIRE(g.dims_string() == "7x9x5");
}

TEST_CASE("volume: linear index is x-fastest and inverts", "[core]") {
  const Grid g = Grid::axis_aligned({4, 3, 2}, Vec3(1, 1, 1));
  REQUIRE(g.linear_index(1, 0, 0) == 1);
  REQUIRE(g.linear_index(0, 1, 0) == 4);
  REQUIRE(g.linear_index(0, 0, 1) == 12);
  REQUIRE(g.linear_index(3, 2, 1) == 23);
  for (std::int64_t n = 0; n < g.size(); ++n) {
    const Index3 ijk = g.index3(n);
    REQUIRE(g.linear_index(ijk[0], ijk[1], ijk[2]) == n);
  }
  osteomap::Volume<int> v(g, 7);
  REQUIRE(v.data.size() == 24);
  v.at(3, 2, 1) = 5;
  REQUIRE(v.data[23] == 5);
  REQUIRE(v.at(0, 0, 0) == 7);
}

TEST_CASE("volume: crop keeps world positions and values", "[core]") {
  const Grid g({7, 9, 5}, oblique_affine());
  osteomap::Volume<int> v(g);
  for (std::int64_t n = 0; n < g.size(); ++n) v.data[std::size_t(n)] = int(n);
  const Index3 lo{2, 3, 1}, hi{5, 7, 4};
  const auto c = osteomap::crop(v, lo, hi);
  REQUIRE(c.grid.dims() == Index3{3, 4, 3});
  require_vec(c.grid.spacing(), g.spacing(), 1e-12);
  REQUIRE((c.grid.linear() - g.linear()).norm() == 0.0);
  for (std::int64_t k = 0; k < 3; ++k)
    for (std::int64_t j = 0; j < 4; ++j)
      for (std::int64_t i = 0; i < 3; ++i) {
        require_vec(c.grid.to_world(i, j, k), g.to_world(i + lo[0], j + lo[1], k + lo[2]), 1e-12);
        REQUIRE(c.at(i, j, k) == v.at(i + lo[0], j + lo[1], k + lo[2]));
      }
}

TEST_CASE("volume: same_as and describe_difference compare dims and affines", "[core]") {
  const Grid a({7, 9, 5}, oblique_affine());
  REQUIRE(a.same_as(Grid({7, 9, 5}, oblique_affine())));
  REQUIRE(a.describe_difference(a).empty());

  const Grid fewer_slices({7, 9, 3}, oblique_affine());  // same affine, different dims
  REQUIRE_FALSE(a.same_as(fewer_slices));
  REQUIRE_THAT(a.describe_difference(fewer_slices), Contains("7x9x5 vs 7x9x3"));

  Mat4 shifted = oblique_affine();
  shifted(0, 3) += 0.5;
  REQUIRE_FALSE(a.same_as(Grid({7, 9, 5}, shifted)));
  REQUIRE_THAT(a.describe_difference(Grid({7, 9, 5}, shifted)), Contains("affines differ by up to 0.5 mm"));

  Mat4 nudged = oblique_affine();
  nudged(1, 3) += 1e-5;  // well within the 1e-3 mm tolerance
  REQUIRE(a.same_as(Grid({7, 9, 5}, nudged)));
}

TEST_CASE("volume: Grid rejects bad spacing, dims and affines", "[core]") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  REQUIRE_THROWS_AS(Grid::axis_aligned({4, 4, 4}, Vec3(1, 0, 1)), InvalidInput);
  REQUIRE_THROWS_WITH(Grid::axis_aligned({4, 4, 4}, Vec3(1, 0, 1)), Contains("spacing along axis 1"));
  REQUIRE_THROWS_AS(Grid::axis_aligned({4, 4, 4}, Vec3(1, 1, nan)), InvalidInput);
  REQUIRE_THROWS_WITH(Grid::axis_aligned({4, 0, 4}, Vec3(1, 1, 1)), Contains("dimension 1 is 0"));
  REQUIRE_THROWS_AS(Grid::axis_aligned({-3, 4, 4}, Vec3(1, 1, 1)), InvalidInput);
  const std::int64_t big = std::int64_t(1) << 31;
  REQUIRE_THROWS_AS(Grid::axis_aligned({big, big, big}, Vec3(1, 1, 1)), InvalidInput);
  REQUIRE_THROWS_WITH(Grid::axis_aligned({big, big, big}, Vec3(1, 1, 1)), Contains("too large"));
  // 2^34 voxels exactly is the limit and accepted (nothing is allocated by a Grid).
  REQUIRE(Grid::axis_aligned({1 << 12, 1 << 12, 1 << 10}, Vec3(1, 1, 1)).size() == std::int64_t(1) << 34);

  Mat4 singular = oblique_affine();
  singular.col(2) = singular.col(0);  // two identical axes
  REQUIRE_THROWS_WITH(Grid({4, 4, 4}, singular), Contains("singular"));
  Mat4 inf_origin = oblique_affine();
  inf_origin(0, 3) = std::numeric_limits<double>::infinity();
  REQUIRE_THROWS_WITH(Grid({4, 4, 4}, inf_origin), Contains("non-finite"));

  const Grid empty;
  REQUIRE(empty.size() == 0);
}

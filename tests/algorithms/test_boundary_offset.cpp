// boundary_offset (algorithms/boundary_offset.h) against an analytic edge.
//
// Oracle: the image of a blurred ball, I(x) = A·(1 − Φ((|x − c| − R0)/s)) (Φ the normal CDF), whose grey
// level falls fastest exactly on the sphere |x − c| = R0, whatever its contrast A (positive: a bright bone;
// negative: a dark one, as a T1 cortex), sampled at the voxel centres. A sphere mesh of radius R then has
// its edge at R0 − R along the outward normal: offset (R0 − R) / voxel, up to the sampling (trilinear
// interpolation of a curved step, a 0.5-voxel smoothing): within 0.1 voxel here.
#include <catch2/catch.hpp>
#include <cmath>

#include "algorithms/synthetic_shapes.h"
#include "osteomap/algorithms/boundary_offset.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"

using namespace osteomap;
using namespace osteomap::test;

namespace {

const Vec3 kCentre(20.5, 19.75, 20.25);

ImageVolume blurred_ball(double r0, double amplitude, const Vec3& spacing = Vec3(1, 1, 1)) {
  const Index3 dims{std::int64_t(std::ceil(41 / spacing[0])), std::int64_t(std::ceil(41 / spacing[1])),
                    std::int64_t(std::ceil(41 / spacing[2]))};
  ImageVolume im(Grid::axis_aligned(dims, spacing), 0.0f);
  const double s = 0.8;  // mm
  for (std::int64_t k = 0; k < dims[2]; ++k)
    for (std::int64_t j = 0; j < dims[1]; ++j)
      for (std::int64_t i = 0; i < dims[0]; ++i) {
        const Vec3 x = im.grid.to_world(Vec3(double(i), double(j), double(k)));
        const double d = (x - kCentre).norm() - r0;
        im.at(i, j, k) = float(100.0 + amplitude * 0.5 * std::erfc(d / (s * std::sqrt(2.0))));
      }
  return im;
}

}  // namespace

TEST_CASE("boundary_offset: the edge of a blurred ball is found where it is, for either contrast",
          "[boundary_offset]") {
  const double r0 = 10.0;
  for (double amplitude : {1000.0, -300.0}) {
    const ImageVolume im = blurred_ball(r0, amplitude);
    for (double r : {9.0, 9.5, 10.0, 10.5, 11.0}) {
      INFO("contrast " << amplitude << ", sphere radius " << r);
      const Mesh m = star_mesh(24, sphere_radius(r), kCentre);
      const BoundaryOffsetResult b = boundary_offset(m, im);
      CHECK(b.vertices_profiled == std::int64_t(m.number_of_vertices()));
      CHECK(b.median_vox == Approx(r0 - r).margin(0.1));
      CHECK(b.median_mm == Approx(b.median_vox).margin(1e-12));  // 1 mm voxels
      // The warning exactly when |offset| ≥ 0.5 voxel, saying which way.
      if (std::abs(r0 - r) >= 0.75) {
        REQUIRE_FALSE(b.warning.empty());
        CHECK(b.warning.find(r < r0 ? "too small" : "too large") != std::string::npos);
        CHECK(b.same_side_fraction > 0.9);
      }
      if (std::abs(r0 - r) <= 0.25) CHECK(b.warning.empty());
    }
  }
}

TEST_CASE("boundary_offset: voxels of 2 mm count the offset in voxels and in mm", "[boundary_offset]") {
  const ImageVolume im = blurred_ball(10.0, 1000.0, Vec3(2, 2, 2));
  const Mesh m = star_mesh(24, sphere_radius(8.0), kCentre);
  const BoundaryOffsetResult b = boundary_offset(m, im);
  CHECK(b.median_mm == Approx(2.0).margin(0.25));
  CHECK(b.median_vox == Approx(b.median_mm / 2.0).margin(1e-12));
  CHECK_FALSE(b.warning.empty());
}

TEST_CASE("boundary_offset: a flat image or a mesh outside it gives no figure and no warning",
          "[boundary_offset]") {
  const Mesh m = star_mesh(12, sphere_radius(8.0), kCentre);
  const ImageVolume flat(Grid::axis_aligned({41, 41, 41}, Vec3(1, 1, 1)), 5.0f);
  const BoundaryOffsetResult b = boundary_offset(m, flat);
  CHECK(b.vertices_profiled == 0);
  CHECK(std::isnan(b.median_vox));
  CHECK(b.warning.empty());
  const Mesh far = star_mesh(12, sphere_radius(8.0), Vec3(500, 500, 500));
  CHECK(boundary_offset(far, blurred_ball(10.0, 1000.0)).vertices_profiled == 0);
  BoundaryOffsetOptions bad;
  bad.step_vox = 0;
  CHECK_THROWS_AS(boundary_offset(m, flat, bad), InvalidInput);
}

TEST_CASE("boundary_offset: map_texture reports it and warns on a surface a voxel off the edge",
          "[boundary_offset][map_texture]") {
  const ImageVolume im = blurred_ball(10.0, 1000.0);
  Mesh on = star_mesh(24, sphere_radius(10.0), kCentre), off = star_mesh(24, sphere_radius(11.0), kCentre);
  const MapTextureResult a = map_texture(on, im);
  const MapTextureResult b = map_texture(off, im);
  CHECK(a.boundary_offset_vox == Approx(0.0).margin(0.1));
  CHECK(b.boundary_offset_vox == Approx(-1.0).margin(0.1));
  auto has_edge_warning = [](const MapTextureResult& r) {
    for (const auto& w : r.warnings)
      if (w.find("image's edge") != std::string::npos) return true;
    return false;
  };
  CHECK_FALSE(has_edge_warning(a));
  CHECK(has_edge_warning(b));
  MapTextureOptions o;
  o.boundary_check = false;
  Mesh off2 = star_mesh(24, sphere_radius(11.0), kCentre);
  const MapTextureResult c = map_texture(off2, im, o);
  CHECK(std::isnan(c.boundary_offset_vox));
  CHECK_FALSE(has_edge_warning(c));
}

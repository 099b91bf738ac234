// Regression: the quad split of marching cubes compared world-space diagonals, so an affine perturbed by a
// float32 rounding (what a NIfTI round trip does) flipped some splits and, after smoothing, moved vertices
// by up to 0.18 mm. The split is now decided in voxel-index space.
#include <cmath>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/core/mesh.h"
#include "support.h"

using namespace osteomap;

TEST_CASE("regression: surfaces do not jump when the affine changes by a rounding error",
          "[regression][extract]") {
  Mat4 a = Mat4::Identity();
  a.topLeftCorner<3, 3>() = Vec3(0.9, 0.9, 1.3).asDiagonal();
  a.topRightCorner<3, 1>() = Vec3(-10.1, 3.3, 7.7);
  Mat4 b = a;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) b(r, c) = double(float(a(r, c)));  // as stored by NIfTI-1
  const Index3 dims{24, 24, 18};
  LabelVolume va(Grid(dims, a), 0), vb(Grid(dims, b), 0);
  for (std::int64_t k = 0; k < dims[2]; ++k)
    for (std::int64_t j = 0; j < dims[1]; ++j)
      for (std::int64_t i = 0; i < dims[0]; ++i) {
        const double x = (double(i) - 11.5) / 9.0, y = (double(j) - 11.5) / 8.0, z = (double(k) - 8.5) / 6.0;
        const int l = x * x + y * y + z * z < 1.0 ? 22 : 0;
        va.at(i, j, k) = l;
        vb.at(i, j, k) = l;
      }
  const auto ra = extract_surfaces(va), rb = extract_surfaces(vb);
  const Mesh &ma = *ra.surfaces[0].mesh, &mb = *rb.surfaces[0].mesh;
  REQUIRE(ma.number_of_vertices() == mb.number_of_vertices());
  REQUIRE(ma.number_of_faces() == mb.number_of_faces());
  double worst = 0;
  for (auto v : ma.vertices()) {
    const auto d = ma.point(v) - mb.point(v);
    worst = std::max(worst, std::sqrt(d.squared_length()));
  }
  CHECK(worst < 1e-5);  // the affines differ by ~1e-7 mm
}

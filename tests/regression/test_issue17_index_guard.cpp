// Regression (issue 17): the one world → index guard of volume.h. Doubles beyond the int64 range (vertices
// at 1e20–1e308 mm) were cast to indices: undefined behaviour that Release "mapped by luck".
#include <cmath>
#include <limits>
#include <string>

#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/volume.h"
#include "support.h"

using namespace osteomap;

TEST_CASE("regression: floor_index, ceil_index and nearest_voxel saturate beyond ±2^40",
          "[regression][core]") {
  constexpr std::int64_t beyond = (std::int64_t(1) << 40) + 1;
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  CHECK(floor_index(2.5) == 2);
  CHECK(floor_index(-2.5) == -3);
  CHECK(ceil_index(-2.5) == -2);
  CHECK(floor_index(kMaxIndex) == std::int64_t(1) << 40);
  for (const double big : {1e20, 1.7976931348623157e308, inf, 2 * kMaxIndex}) {
    CHECK(floor_index(big) == beyond);
    CHECK(ceil_index(big) == beyond);
    CHECK(floor_index(-big) == -beyond);
    CHECK(ceil_index(-big) == -beyond);
    CHECK_FALSE(index_in_range(big));
  }
  CHECK(floor_index(nan) == beyond);
  CHECK_FALSE(index_in_range(nan));
  CHECK_FALSE(index_in_range(Vec3(0, nan, 0)));
  CHECK(index_in_range(Vec3(-kMaxIndex, 0, kMaxIndex)));
  const Grid g = Grid::axis_aligned({10, 20, 30}, Vec3(0.5, 0.5, 2), Vec3(-3, -4, -5));
  for (const Vec3& p : {Vec3(1e20, 0, 0), Vec3(0, -1e308, 0), Vec3(0, 0, nan), Vec3(inf, -inf, 0)}) {
    const Index3 n = g.nearest_voxel(p);
    CHECK_FALSE(g.contains(n[0], n[1], n[2]));
    for (const auto c : n) CHECK(std::abs(c) <= beyond);
  }
  CHECK(g.nearest_voxel(g.to_world(Vec3(3.4, 7.6, 12.5))) == Index3{3, 8, 13});
}

TEST_CASE("regression: map_texture refuses a vertex at 1e20 mm instead of casting it to an index",
          "[regression]") {
  // Issue 17: vertices at 1e20–1e308 mm reached a double → int64 cast in the texture mapper (undefined).
  osteomap::ImageVolume img(osteomap::Grid::axis_aligned({8, 8, 8}, osteomap::Vec3(1, 1, 1)));
  osteomap::Mesh m;
  const auto a = m.add_vertex(osteomap::Point3(1, 1, 1)), b = m.add_vertex(osteomap::Point3(5, 1, 1)),
             c = m.add_vertex(osteomap::Point3(1, 5, 1)), d = m.add_vertex(osteomap::Point3(1e20, 1, 5));
  m.add_face(a, c, b);
  m.add_face(a, b, d);
  m.add_face(a, d, c);
  m.add_face(b, c, d);
  osteomap::MapTextureOptions o;
  o.criteria = {osteomap::MapCriterion::Euclidean};
  try {
    osteomap::map_texture(m, img, o);
    FAIL("no error");
  } catch (const osteomap::InvalidInput& e) {
    CHECK(std::string(e.what()).find("mesh vertex 3 lies beyond") != std::string::npos);
  }
}

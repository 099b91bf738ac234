// Regression: a thin plate cut by the volume border (like T11 in the TotalSegmentator example, 1–3 voxels
// thick in the last slices) lost 25 % of its volume with the default smoothing, because the clamp margin
// (0.1) let the Gaussian shrink it further than the iso-level window could recover.
#include <cmath>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/mesh_checks.h"
#include "osteomap/core/mesh.h"
#include "support.h"

using namespace osteomap;

TEST_CASE("regression: thin plates at the volume border keep their voxel volume", "[regression][extract]") {
  const Grid g = Grid::axis_aligned({30, 30, 6}, Vec3(3, 3, 3));
  LabelVolume v(g, 0);
  for (std::int64_t j = 0; j < 30; ++j)
    for (std::int64_t i = 0; i < 30; ++i) {
      const double r = std::hypot(double(i) - 14.5, double(j) - 14.5);
      // Plate in the last three slices, thinning from 3 voxels at the centre to 1 at the rim.
      const int thickness = r < 4 ? 3 : r < 8 ? 2 : r < 11 ? 1 : 0;
      for (int t = 0; t < thickness; ++t) v.at(i, j, 5 - t) = 33;
    }
  const auto res = extract_surfaces(v);
  REQUIRE(res.surfaces.size() == 1);
  const auto& st = res.surfaces[0].stats;
  INFO("volume " << st.volume_mm3 << " voxel volume " << st.voxel_volume_mm3);
  CHECK(std::abs(st.volume_mm3 - st.voxel_volume_mm3) <= 0.03 * st.voxel_volume_mm3);
  CHECK(check_mesh(*res.surfaces[0].mesh).valid());
}

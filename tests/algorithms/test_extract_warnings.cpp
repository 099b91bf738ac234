// extract_surfaces' warnings where noise fools the surfaces (issue 15 part 3): islands, closed cavities,
// requested labels that are absent; largest_component_only, fill_cavities, skip_absent_labels.
#include <algorithm>
#include <string>
#include <vector>

#include "lego_surface.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/core/errors.h"

using namespace osteomap;
using namespace osteomap::test::lego;

namespace {

//! The digital ball of lego_surface.h (label 1), a hole of radius 2.5 at its centre (a closed cavity) when
//! asked, and a 2×2×2 island of label 1 in a corner when asked.
LabelVolume mask(bool hole, bool island) {
  const std::vector<char> set = ball();
  LabelVolume m(Grid::axis_aligned({kN, kN, kN}, Vec3(1, 1, 1)));
  for (int k = 0; k < kN; ++k)
    for (int j = 0; j < kN; ++j)
      for (int i = 0; i < kN; ++i) {
        const std::size_t t = std::size_t(i + kN * (j + kN * k));
        const double x = i - 11, y = j - 11, z = k - 11;
        m.data[t] = set[t] && !(hole && x * x + y * y + z * z < 2.5 * 2.5);
        if (island && i >= 20 && i < 22 && j >= 20 && j < 22 && k >= 20 && k < 22) m.data[t] = 1;
      }
  return m;
}

bool contains(const std::vector<std::string>& w, const std::string& what) {
  return std::any_of(w.begin(), w.end(),
                     [&](const std::string& s) { return s.find(what) != std::string::npos; });
}

}  // namespace

TEST_CASE("extract_surfaces warns about islands and closed cavities, and drops them on request",
          "[extract][warnings]") {
  const LabelVolume clean = mask(false, false), both = mask(true, true);
  {
    const auto r = extract_surfaces(clean);
    REQUIRE(r.surfaces.size() == 1);
    CHECK(r.surfaces[0].warnings.empty());
    CHECK(r.surfaces[0].cavities == 0);
  }
  const auto r = extract_surfaces(both);
  const LabelSurface& s = r.surfaces.at(0);
  CHECK(s.stats.components == 3);
  CHECK(s.cavities == 1);
  REQUIRE(s.warnings.size() == 2);
  CHECK(contains(s.warnings, "label 1: 2 components (the largest"));
  CHECK(contains(s.warnings, "label 1: 1 closed cavities"));
  // The enclosed volume (outer − cavity + island) matches the voxel volume.
  CHECK(s.stats.volume_mm3 == Approx(s.stats.voxel_volume_mm3).epsilon(0.01));

  ExtractSurfacesOptions o;
  o.fill_cavities = true;
  const LabelSurface f = extract_surfaces(both, o).surfaces.at(0);
  CHECK(f.stats.components == 2);  // ball and island
  CHECK(f.cavities == 0);
  CHECK(f.warnings.size() == 1);
  CHECK(contains(f.warnings, "2 components"));
  // The cavity is filled: about its 81 voxels (the lattice points with r² ≤ 6) more volume; the smoothed
  // surface of a small hole is not its voxel volume, hence the wide bounds.
  const double filled = f.stats.volume_mm3 - s.stats.volume_mm3;
  CHECK(filled > 0.6 * 81);
  CHECK(filled < 1.2 * 81);

  o.fill_cavities = false;
  o.largest_component_only = true;
  const LabelSurface l = extract_surfaces(both, o).surfaces.at(0);
  CHECK(l.stats.components == 1);
  CHECK(l.cavities == 0);
  CHECK(l.warnings.empty());
}

TEST_CASE("extract_surfaces: a requested label that is absent is refused, or skipped with a warning",
          "[extract][warnings]") {
  const LabelVolume m = mask(false, false);
  ExtractSurfacesOptions o;
  o.labels = {1, 7};
  CHECK_THROWS_WITH(extract_surfaces(m, o), Catch::Contains("label 7 is absent"));
  o.skip_absent_labels = true;
  const auto r = extract_surfaces(m, o);
  REQUIRE(r.surfaces.size() == 1);
  CHECK(r.surfaces[0].label == 1);
  REQUIRE(r.warnings.size() == 1);
  CHECK_THAT(r.warnings[0], Catch::Contains("label 7 was requested but is absent"));
  o.labels = {7};
  CHECK_THROWS_WITH(extract_surfaces(m, o), Catch::Contains("none of the requested labels"));
}

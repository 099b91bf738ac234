// Regression (issue 14): an oedema just under an intact cortex was read as an erosion. Its grey-level change
// raised the texture cue of the evidence, and with it the evidence of patches whose loss was only the
// surfaces' usual noise (on the independent simulator's 0.4 × 0.4 × 0.8 mm STIR case: 2 false erosion sites,
// 0.35 and 0.49 mm deep). The site rule now also asks the loss alone to stand out of its own noise tail
// (FollowupOptions::site_loss_peak_factor). Here: the wrist phantom without any erosion at 0.4 × 0.4 × 1.2 mm
// (coarse slices make the loss noise heavy), and in its follow-up a shallow oedema under the cortex of every
// bone (a ball of radius 3 mm around its highest surface voxel, only voxels ≥ 0.9 mm from the background, the
// cortex being 0.8 mm); no shape changes. Before the fix: 10 erosion sites on 9 bones. After: none, and the
// change is reported as oedema.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "osteomap/algorithms/followup.h"
#include "osteomap/algorithms/wrist_phantom.h"
#include "osteomap/core/errors.h"
#include "support.h"

using namespace osteomap;

namespace {

//! Darkens (T1-like oedema: fatty marrow turned watery) the voxels of `label` within radius_mm of its highest
//! voxel (largest world z) that lie at least depth_mm from every voxel centre outside the label. Returns how
//! many voxels changed.
std::int64_t paint_shallow_oedema(ImageVolume& img, const LabelVolume& labels, int label, double radius_mm,
                                  double depth_mm, float value) {
  const Grid& g = labels.grid;
  Index3 top{-1, -1, -1};
  double top_z = -1e300;
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i)
        if (labels.at(i, j, k) == label && g.to_world(i, j, k).z() > top_z) {
          top_z = g.to_world(i, j, k).z();
          top = {i, j, k};
        }
  REQUIRE(top[0] >= 0);
  const Vec3 centre = g.to_world(top[0], top[1], top[2]);
  const Vec3 sp = g.spacing();
  std::int64_t reach[3], near[3];
  for (int a = 0; a < 3; ++a) {
    reach[a] = std::int64_t(std::ceil(radius_mm / sp[a]));
    near[a] = std::int64_t(std::ceil(depth_mm / sp[a]));
  }
  std::vector<Index3> change;
  for (std::int64_t k = top[2] - reach[2]; k <= top[2] + reach[2]; ++k)
    for (std::int64_t j = top[1] - reach[1]; j <= top[1] + reach[1]; ++j)
      for (std::int64_t i = top[0] - reach[0]; i <= top[0] + reach[0]; ++i) {
        if (!g.contains(i, j, k) || labels.at(i, j, k) != label) continue;
        const Vec3 p = g.to_world(i, j, k);
        if ((p - centre).norm() > radius_mm) continue;
        bool deep = true;
        for (std::int64_t c = k - near[2]; c <= k + near[2] && deep; ++c)
          for (std::int64_t b = j - near[1]; b <= j + near[1] && deep; ++b)
            for (std::int64_t a = i - near[0]; a <= i + near[0] && deep; ++a) {
              const bool outside = !g.contains(a, b, c) || labels.at(a, b, c) != label;
              if (outside && (g.to_world(a, b, c) - p).norm() < depth_mm) deep = false;
            }
        if (deep) change.push_back({i, j, k});
      }
  for (const Index3& v : change) img.at(v[0], v[1], v[2]) = value;
  return std::int64_t(change.size());
}

}  // namespace

TEST_CASE("regression issue 14: a shallow oedema under an intact cortex is not an erosion") {
  WristPhantomOptions po;
  po.seed = 1;
  po.spacing_mm = Vec3(0.4, 0.4, 1.2);
  po.erosions = 0;
  po.healing = false;
  WristPhantom ph = make_wrist_phantom(po);
  int painted = 0;
  for (const auto& b : ph.bones) {
    const std::int64_t n =
        paint_shallow_oedema(ph.followup_image, ph.followup_labels, b.label, 3.0, 0.9, 0.3f);
    INFO("bone " << b.label << ": " << n << " voxels");
    CHECK(n > 10);
    painted += n > 10;
  }
  const FollowupResult r =
      analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image, ph.followup_labels, {});
  REQUIRE(r.bones.size() == ph.bones.size());
  int with_oedema = 0;
  for (const auto& b : r.bones) {
    INFO("bone " << b.label << ": evidence peak threshold " << b.site_peak_threshold);
    REQUIRE(b.status == BoneStatus::Ok);
    for (const auto& s : b.sites)
      INFO("site area " << s.area_mm2 << " depth " << s.max_depth_mm << " mm, " << s.max_depth_voxels
                        << " voxels, max score " << s.max_score);
    CHECK(b.sites.empty());  // no shape changed: no erosion
    with_oedema += !b.oedema_sites.empty();
  }
  // The change itself is seen, as oedema, on most bones (the smallest ones' blobs fill much of their
  // interior, the known limitation of marrow_change.h).
  CHECK(with_oedema >= painted * 2 / 3);
  // The rule before the fix (no loss peak) reads the oedemas as erosions: what this test guards against.
  FollowupOptions before;
  before.site_min_depth_voxels = 0.0;
  before.marrow_change = false;
  const FollowupResult r0 =
      analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image, ph.followup_labels, before);
  std::size_t false_sites = 0;
  for (const auto& b : r0.bones) false_sites += b.sites.size();
  CHECK(false_sites >= 3);
}

TEST_CASE("regression issue 14: the depth in voxels is checked, reported and applied") {
  WristPhantomOptions po;
  po.erosions = 1;
  po.healing = false;
  const WristPhantom ph = make_wrist_phantom(po);
  const WristErosionSite& truth = ph.sites.front();
  FollowupOptions o;
  o.only = {truth.bone};
  o.marrow_change = false;
  o.site_min_depth_voxels = -1;
  CHECK_THROWS_AS(
      analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image, ph.followup_labels, o),
      InvalidOption);
  o.site_min_depth_voxels = std::nan("");
  CHECK_THROWS_AS(
      analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image, ph.followup_labels, o),
      InvalidOption);
  o.site_min_depth_voxels = 1.0;
  const FollowupResult r =
      analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image, ph.followup_labels, o);
  REQUIRE(r.bones.size() == 1);
  REQUIRE(r.bones.front().sites.size() == 1);
  const ErosionSite& s = r.bones.front().sites.front();
  INFO("erosion " << truth.depth_mm << " mm deep; site " << s.max_depth_mm << " mm, " << s.max_depth_voxels
                  << " voxels");
  // 0.4 × 0.4 × 0.8 mm voxels: a voxel's extent along a unit normal lies between 0.4 mm (along x or y) and
  // |(0.4, 0.4, 0.8)| = 0.98 mm, so the depth in voxels lies between depth / 0.98 and depth / 0.4.
  CHECK(s.max_depth_voxels >= 1.0);
  CHECK(s.max_depth_voxels >= s.max_depth_mm / 0.98 - 1e-6);
  CHECK(s.max_depth_voxels <= s.max_depth_mm / 0.4 + 1e-6);
  // A depth no site reaches removes it: the condition is applied.
  o.site_min_depth_voxels = s.max_depth_voxels * 1.01;
  const FollowupResult none =
      analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image, ph.followup_labels, o);
  CHECK(none.bones.front().sites.empty());
}

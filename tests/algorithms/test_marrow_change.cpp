// Marrow change and oedema sites (issue 14 part 3): an analytic ball of bone whose marrow darkens in a
// smaller ball (one region, its centre, volume and mean change against the construction), no region from
// noise alone, the same numbers for any thread count; and on the wrist phantom with oedema: every oedema
// site found as an oedema site, none on a bone without one (the eroded and healing bones included), the
// erosion sites unchanged by the marrow step.
#include <cmath>
#include <random>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/followup.h"
#include "osteomap/algorithms/marrow_change.h"
#include "osteomap/algorithms/wrist_phantom.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "support.h"

using namespace osteomap;

namespace {

constexpr double kPi = 3.14159265358979323846;

//! A ball of bone (radius 10 mm, 0.5 mm voxels, centre c): cortex 1 mm (0.05), marrow (0.85), soft tissue
//! outside (0.40); the follow-up's marrow within `lesion_r` of c + offset takes 0.85 + delta. Gaussian noise
//! σ (seeded), values at voxel centres.
struct BallCase {
  ImageVolume base, fu;
  LabelVolume labels;
  Vec3 lesion_centre;
  double lesion_r = 0;
  std::shared_ptr<Mesh> surface;
};

BallCase make_ball(double delta, double lesion_r, double sigma, unsigned seed) {
  const int n = 50;
  const double h = 0.5, R = 10.0;
  const Grid g = Grid::axis_aligned({n, n, n}, Vec3(h, h, h));
  const Vec3 c = g.to_world(Vec3(24.5, 24.5, 24.5));
  BallCase b;
  b.base = ImageVolume(g);
  b.fu = ImageVolume(g);
  b.labels = LabelVolume(g, 0);
  b.lesion_centre = c + Vec3(3.0, -1.0, 0.5);
  b.lesion_r = lesion_r;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const Vec3 p = g.to_world(i, j, k);
        const double r = (p - c).norm();
        double v = r > R ? 0.40 : r > R - 1.0 ? 0.05 : 0.85;
        b.labels.at(i, j, k) = r <= R ? 1 : 0;
        b.base.at(i, j, k) = float(v + noise(rng));
        if (r <= R - 1.0 && (p - b.lesion_centre).norm() <= lesion_r) v += delta;
        b.fu.at(i, j, k) = float(v + noise(rng));
      }
  ExtractSurfacesOptions eo;
  eo.labels = {1};
  b.surface = extract_surfaces(b.labels, eo).surfaces.at(0).mesh;
  return b;
}

//! Voxel centres within the lesion (the volume the detection should recover).
double lesion_voxel_volume(const BallCase& b) {
  const Grid& g = b.labels.grid;
  std::int64_t count = 0;
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i)
        count += (g.to_world(i, j, k) - b.lesion_centre).norm() <= b.lesion_r;
  return double(count) * g.voxel_volume();
}

}  // namespace

TEST_CASE("marrow_change: a darkened marrow ball is one region with its centre, volume and mean change") {
  for (double delta : {-0.30, 0.25}) {
    INFO("delta " << delta);
    const BallCase b = make_ball(delta, 3.0, 0.02, 7);
    const MarrowChangeResult r =
        marrow_change(*b.surface, b.surface.get(), 1, RigidTransform::identity(), b.base, b.labels, b.fu);
    REQUIRE(r.regions.size() == 1);
    const MarrowRegion& s = r.regions[0];
    CHECK((s.centre_mm - b.lesion_centre).norm() <= 0.5);  // ≤ 1 voxel
    const double truth = lesion_voxel_volume(b);           // 4/3 π 3³ = 113 mm³ as voxel centres
    CHECK(truth == Approx(4.0 / 3.0 * kPi * 27.0).epsilon(0.05));
    CHECK(s.volume_mm3 == Approx(truth).epsilon(0.2));
    CHECK(s.mean_change == Approx(delta).epsilon(0.1));
    CHECK((s.peak_z > 0) == (delta > 0));
    CHECK(std::abs(s.mean_z) > 10.0);
    // The patch above it: the lesion's top is 10 − 3.1 − 3 ≈ 3.9 mm deep, the patch the vertices within
    // min_depth + 1 mm of its voxels: a cap of the sphere, non-empty and a small part of its 1257 mm².
    CHECK(s.min_depth_mm ==
          Approx(10.0 - (b.lesion_centre - b.labels.grid.to_world(Vec3(24.5, 24.5, 24.5))).norm() - 3.0)
              .margin(0.6));
    CHECK(s.area_mm2 > 20.0);
    CHECK(s.area_mm2 < 400.0);
    // v:marrow_change's values: the change reaches the surface above the lesion (the candidates' |z| ≥ 4 lie
    // within 3 mm of the nearest vertices), with the lesion's sign; elsewhere it is noise.
    double best = 0;
    for (double v : r.vertex_change)
      if (std::isfinite(v) && std::abs(v) > std::abs(best)) best = v;
    CHECK((best > 0) == (delta > 0));
    CHECK(std::abs(best) >= MarrowChangeOptions{}.threshold_z);
  }
}

TEST_CASE("marrow_change: noise alone gives no region (several seeds), any thread count the same numbers") {
  for (unsigned seed : {1u, 2u, 3u, 4u}) {
    INFO("seed " << seed);
    const BallCase b = make_ball(0.0, 3.0, 0.03, seed);
    const MarrowChangeResult r =
        marrow_change(*b.surface, b.surface.get(), 1, RigidTransform::identity(), b.base, b.labels, b.fu);
    CHECK(r.interior_voxels > 10000);
    CHECK(r.regions.empty());
    CHECK(r.raw_sigma == Approx(0.03 * std::sqrt(2.0)).epsilon(0.1));  // the difference of two noises
  }
  const BallCase b = make_ball(-0.3, 2.5, 0.02, 5);
  MarrowChangeOptions serial;
  serial.parallel = false;
  const MarrowChangeResult a = marrow_change(*b.surface, b.surface.get(), 1, RigidTransform::identity(),
                                             b.base, b.labels, b.fu),
                           s = marrow_change(*b.surface, b.surface.get(), 1, RigidTransform::identity(),
                                             b.base, b.labels, b.fu, serial);
  REQUIRE(a.regions.size() == s.regions.size());
  CHECK(a.sigma == s.sigma);
  for (std::size_t i = 0; i < a.regions.size(); ++i) {
    CHECK(a.regions[i].volume_mm3 == s.regions[i].volume_mm3);
    CHECK(a.regions[i].mean_change == s.regions[i].mean_change);
    CHECK(a.regions[i].area_mm2 == s.regions[i].area_mm2);
  }
  for (std::size_t i = 0; i < a.vertex_change.size(); ++i)
    if (!(a.vertex_change[i] == s.vertex_change[i] ||
          (std::isnan(a.vertex_change[i]) && std::isnan(s.vertex_change[i]))))
      FAIL("vertex " << i << " differs");
}

TEST_CASE("marrow_change: a change over much of the marrow inflates the own noise; max_sigma caps it") {
  // The noise the bone would have without the change (same seed, no lesion), and a lesion over a large share
  // of the interior.
  const BallCase clean = make_ball(0.0, 6.0, 0.02, 11);
  const MarrowChangeResult r0 = marrow_change(*clean.surface, clean.surface.get(), 1,
                                              RigidTransform::identity(), clean.base, clean.labels, clean.fu);
  REQUIRE(r0.regions.empty());
  const BallCase b = make_ball(-0.30, 6.0, 0.02, 11);
  const MarrowChangeResult own =
      marrow_change(*b.surface, b.surface.get(), 1, RigidTransform::identity(), b.base, b.labels, b.fu);
  const double truth = lesion_voxel_volume(b);
  const double interior = double(own.interior_voxels) * b.labels.grid.voxel_volume();
  INFO("lesion " << truth << " mm3 of an interior of " << interior << " mm3; noise without it " << r0.sigma
                 << ", own estimate with it " << own.sigma);
  CHECK(own.own_sigma == own.sigma);  // no cap by default
  CHECK(own.sigma > 1.5 * r0.sigma);  // inflated by the change itself
  MarrowChangeOptions capped;
  capped.max_sigma = 1.5 * r0.sigma;
  const MarrowChangeResult c = marrow_change(*b.surface, b.surface.get(), 1, RigidTransform::identity(),
                                             b.base, b.labels, b.fu, capped);
  CHECK(c.own_sigma >= c.sigma);
  CHECK(c.sigma == capped.max_sigma);
  REQUIRE(!c.regions.empty());
  CHECK(c.regions[0].volume_mm3 == Approx(truth).epsilon(0.25));
  CHECK(c.regions[0].mean_change == Approx(-0.30).epsilon(0.15));
  // The same cap on the clean ball finds nothing: it is the noise level, not a lower threshold.
  const MarrowChangeResult c0 =
      marrow_change(*clean.surface, clean.surface.get(), 1, RigidTransform::identity(), clean.base,
                    clean.labels, clean.fu, capped);
  CHECK(c0.regions.empty());
  MarrowChangeOptions bad;
  bad.max_sigma = 0.5 * bad.min_sigma;
  CHECK_THROWS_AS(
      marrow_change(*b.surface, b.surface.get(), 1, RigidTransform::identity(), b.base, b.labels, b.fu, bad),
      InvalidOption);
}

TEST_CASE("marrow_change: options out of range are refused") {
  MarrowChangeOptions o;
  o.depth_mm = 0;
  CHECK_THROWS_AS(check_marrow_change_options(o), InvalidOption);
  o = {};
  o.extent_fraction = 1.0;
  CHECK_THROWS_AS(check_marrow_change_options(o), InvalidOption);
  o = {};
  o.threshold_z = std::nan("");
  CHECK_THROWS_AS(check_marrow_change_options(o), InvalidOption);
}

TEST_CASE("followup on the wrist phantom with oedema: every oedema site found, none elsewhere") {
  for (std::uint64_t seed : {1u, 2u}) {
    INFO("seed " << seed);
    WristPhantomOptions po;
    po.seed = seed;
    po.oedema = 2;
    const WristPhantom ph = make_wrist_phantom(po);
    REQUIRE(ph.oedema_sites.size() == 2);
    // The oedema bones, one eroded bone, the healing bone and one clean bone.
    std::vector<int> only;
    for (const auto& s : ph.oedema_sites) only.push_back(s.bone);
    only.push_back(ph.sites.front().bone);
    only.push_back(ph.sites.back().bone);  // healing
    for (const auto& b : ph.bones)
      if (b.sites.empty() && b.oedema_sites.empty()) {
        only.push_back(b.label);
        break;
      }
    FollowupOptions o;
    o.only = only;
    const FollowupResult r =
        analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image, ph.followup_labels, o);
    int large = 0;
    for (const auto& b : r.bones) {
      INFO("bone " << b.label);
      REQUIRE(b.status == BoneStatus::Ok);
      const auto& truth = ph.bone(b.label).oedema_sites;
      if (truth.empty()) {
        CHECK(b.oedema_sites.empty());
        continue;
      }
      const WristOedemaSite& t = ph.oedema_sites[std::size_t(truth[0])];
      const double interior_mm3 = double(b.marrow_voxels) * ph.baseline_labels.grid.voxel_volume();
      INFO("oedema " << t.volume_mm3 << " mm3 in an interior of " << interior_mm3 << " mm3, marrow noise "
                     << b.marrow_sigma);
      if (t.volume_mm3 > 0.15 * interior_mm3) {
        // A change over a large share of a small bone's marrow (the pisiform) inflates the bone's own noise
        // estimate; the district's noise reference (followup.h step 6) caps it.
        CHECK(b.marrow_sigma_capped);
        CHECK(b.marrow_own_sigma > b.marrow_sigma);
        ++large;
      } else {
        CHECK(!b.marrow_sigma_capped);
      }
      REQUIRE(b.oedema_sites.size() == truth.size());
      const MarrowRegion& s = b.oedema_sites[0];
      CHECK((s.centre_mm - t.centre_mm).norm() <= 0.8);  // two voxels of 0.4 mm
      // Size and change are blurred by the 1 mm smoothing, the 0.8 mm slices' partial volume and the 1.5 mm
      // interior depth (the ball's top may lie above it); the smallest balls (r = 1.5 mm = 1.5 σ) come out up
      // to twice too large (bench/README lists them). Here: within 0.5–2.5 × the truth.
      CHECK(s.volume_mm3 > 0.5 * t.volume_mm3);
      CHECK(s.volume_mm3 < 2.5 * t.volume_mm3);
      const double delta = WristIntensity::oedema - WristIntensity::marrow;
      CHECK(s.median_change < 0.4 * delta);
      CHECK(s.median_change > 1.05 * delta);
      CHECK(s.area_mm2 > 0);
      CHECK(b.sites.empty());  // no erosion reported there either
      const auto oid = b.followup->property_map<VertexIndex, int>(prop::oedema_site);
      REQUIRE(oid.second);
      const auto mc = b.followup->property_map<VertexIndex, float>(prop::marrow_change);
      REQUIRE(mc.second);
    }
    if (seed == 1) CHECK(large == 1);  // seed 1's pisiform: 45 mm³ in an interior of 233 mm³
    if (large > 0) {
      // Without the district's reference the bone's own inflated noise hides it (the limitation it lifts).
      FollowupOptions own = o;
      own.marrow_district_factor = 0;
      const FollowupResult r1 =
          analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image, ph.followup_labels, own);
      for (const auto& b : r1.bones) {
        const auto& truth = ph.bone(b.label).oedema_sites;
        if (truth.empty()) continue;
        const double interior_mm3 = double(b.marrow_voxels) * ph.baseline_labels.grid.voxel_volume();
        if (ph.oedema_sites[std::size_t(truth[0])].volume_mm3 > 0.15 * interior_mm3) {
          CHECK(!b.marrow_sigma_capped);
          CHECK(b.oedema_sites.empty());
        }
      }
    }
    // The eroded bone keeps its erosion sites; with the marrow step off they are the same.
    FollowupOptions off = o;
    off.marrow_change = false;
    const FollowupResult r0 =
        analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image, ph.followup_labels, off);
    REQUIRE(r0.bones.size() == r.bones.size());
    for (std::size_t k = 0; k < r.bones.size(); ++k) {
      const auto &b = r.bones[k], &b0 = r0.bones[k];
      CHECK(b0.oedema_sites.empty());
      REQUIRE(b.sites.size() == b0.sites.size());
      for (std::size_t i = 0; i < b.sites.size(); ++i) CHECK(b.sites[i].area_mm2 == b0.sites[i].area_mm2);
      if (b.label == ph.sites.front().bone) CHECK(!b.sites.empty());
    }
  }
}

// Body centroid from the mask: the exact distance transform against brute force, input checks, and the
// spine phantom (inside the true body, within 3 mm of its true centroid; the body region's refinement nearer
// the truth and steadier under boundary noise than the core).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "osteomap/algorithms/body_centroid.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/algorithms/mask_noise.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using osteomap::BodyCentroidOptions;
using osteomap::BodyCentroidResult;
using osteomap::Grid;
using osteomap::Index3;
using osteomap::InvalidInput;
using osteomap::LabelVolume;
using osteomap::Mat4;
using osteomap::PhantomRegion;
using osteomap::SpinePhantom;
using osteomap::SpinePhantomOptions;
using osteomap::Vec3;

namespace {

//! Phantom without noise (the labels do not depend on it) at the given spacing, generated once per spacing.
const SpinePhantom& phantom(const Vec3& spacing, const std::vector<std::string>& fractured = {}) {
  static std::vector<std::pair<std::pair<Vec3, std::vector<std::string>>, std::unique_ptr<SpinePhantom>>>
      cache;
  for (auto& c : cache)
    if (c.first.first == spacing && c.first.second == fractured) return *c.second;
  SpinePhantomOptions o;
  o.spacing_mm = spacing;
  o.noise_hu = 0.0;
  o.supersampling = 1;
  o.fractured = fractured;
  cache.emplace_back(std::make_pair(spacing, fractured),
                     std::make_unique<SpinePhantom>(osteomap::make_spine_phantom(o)));
  return *cache.back().second;
}

//! How far one-voxel boundary flips of `label` (p = 0.5, seeds 1 and 2) move its estimate from `clean`
//! (the estimate on the clean mask), mm: one entry per seed appended to `out`.
void moves_under_noise(const LabelVolume& mask, int label, const BodyCentroidOptions& o, const Vec3& clean,
                       std::vector<double>& out) {
  for (std::uint64_t seed = 1; seed <= 2; ++seed) {
    osteomap::MaskNoiseOptions no;
    no.level = 0.5;
    no.seed = seed;
    no.labels = {label};
    const LabelVolume noisy = osteomap::perturb_mask(mask, no).mask;
    out.push_back((osteomap::estimate_body_centroid(noisy, label, o).centroid_mm - clean).norm());
  }
}

}  // namespace

TEST_CASE("body centroid: exact distance transform equals brute force (anisotropic)", "[spine]") {
  const Index3 dims{9, 7, 6};
  const Vec3 spacing(0.7, 1.3, 2.1);
  std::mt19937_64 rng(7);
  std::vector<std::uint8_t> mask(std::size_t(dims[0] * dims[1] * dims[2]));
  for (auto& m : mask) m = (rng() % 100) < 80 ? 1 : 0;
  const auto d2 = osteomap::squared_distance_transform(mask, dims, spacing, true);
  const auto d2s = osteomap::squared_distance_transform(mask, dims, spacing, false);
  CHECK(d2 == d2s);
  double worst = 0.0;
  for (std::int64_t k = 0; k < dims[2]; ++k)
    for (std::int64_t j = 0; j < dims[1]; ++j)
      for (std::int64_t i = 0; i < dims[0]; ++i) {
        const std::size_t idx = std::size_t(i + dims[0] * (j + dims[1] * k));
        double best = std::numeric_limits<double>::infinity();
        if (!mask[idx]) {
          best = 0.0;
        } else {
          for (std::int64_t kk = 0; kk < dims[2]; ++kk)
            for (std::int64_t jj = 0; jj < dims[1]; ++jj)
              for (std::int64_t ii = 0; ii < dims[0]; ++ii)
                if (!mask[std::size_t(ii + dims[0] * (jj + dims[1] * kk))]) {
                  const Vec3 dv((ii - i) * spacing[0], (jj - j) * spacing[1], (kk - k) * spacing[2]);
                  best = std::min(best, dv.squaredNorm());
                }
        }
        worst = std::max(worst, std::abs(best - d2[idx]));
      }
  CHECK(worst < 1e-9);

  // A mask without background: every distance is +inf.
  const std::vector<std::uint8_t> full(8, 1);
  const auto inf = osteomap::squared_distance_transform(full, {2, 2, 2}, Vec3(1, 1, 1));
  CHECK(std::all_of(inf.begin(), inf.end(), [](double v) { return std::isinf(v); }));
  CHECK_THROWS_AS(osteomap::squared_distance_transform(full, {2, 2, 3}, Vec3(1, 1, 1)), InvalidInput);
  CHECK_THROWS_AS(osteomap::squared_distance_transform(full, {2, 2, 2}, Vec3(1, 0, 1)), InvalidInput);
}

TEST_CASE("body centroid: a box's centroid, an absent label, bad options", "[spine]") {
  LabelVolume lv(Grid::axis_aligned({20, 16, 12}, Vec3(0.5, 0.75, 1.25), Vec3(10, -4, 3)));
  for (std::int64_t k = 2; k < 9; ++k)
    for (std::int64_t j = 3; j < 12; ++j)
      for (std::int64_t i = 0; i < 15; ++i) lv.at(i, j, k) = 5;  // touches the volume border at i = 0
  const BodyCentroidResult r = osteomap::estimate_body_centroid(lv, 5);
  CHECK(r.label_voxels == 15 * 9 * 7);
  CHECK(r.centroid_voxels > 0);
  CHECK(r.centroid_voxels <= r.core_voxels);
  // Symmetric box: the core is symmetric about the box's centre.
  CHECK((r.centroid_voxel - Vec3(7.0, 7.0, 5.0)).norm() < 1e-9);
  CHECK((r.centroid_mm - lv.grid.to_world(r.centroid_voxel)).norm() < 1e-12);
  CHECK(r.max_distance_mm == Approx(5.0 * 0.75));  // 5 voxels along j from the centre row to outside

  CHECK_THROWS_WITH(osteomap::estimate_body_centroid(lv, 6), Catch::Matchers::Contains("label 6"));
  CHECK_THROWS_AS(osteomap::estimate_body_centroid(lv, 6), InvalidInput);
  BodyCentroidOptions bad;
  bad.core_fraction = 0.0;
  CHECK_THROWS_AS(osteomap::estimate_body_centroid(lv, 5, bad), InvalidInput);
  bad.core_fraction = 1.5;
  CHECK_THROWS_AS(osteomap::estimate_body_centroid(lv, 5, bad), InvalidInput);
}

TEST_CASE("body centroid: the largest component of the core wins", "[spine]") {
  // A 9³ cube and a 14×9×9 slab, equally thick (maximum distance 5 mm): the core is the cube's centre voxel
  // and 6 voxels along the slab's axis; the larger component decides.
  LabelVolume lv(Grid::axis_aligned({30, 12, 12}, Vec3(1, 1, 1)));
  for (std::int64_t k = 1; k < 10; ++k)
    for (std::int64_t j = 1; j < 10; ++j) {
      for (std::int64_t i = 1; i < 10; ++i) lv.at(i, j, k) = 3;   // 9³ cube
      for (std::int64_t i = 15; i < 29; ++i) lv.at(i, j, k) = 3;  // 14×9×9 slab, same thickness, longer core
    }
  BodyCentroidOptions o;
  o.core_fraction = 0.9;
  const BodyCentroidResult r = osteomap::estimate_body_centroid(lv, 3, o);
  CHECK(r.core_components == 2);
  CHECK(r.centroid_voxel.x() == Approx(21.5));
  CHECK(r.centroid_voxel.y() == Approx(5.0));
  CHECK(r.centroid_voxel.z() == Approx(5.0));
}

TEST_CASE("body centroid: inside the phantom's body, within 3 mm of the true centroid", "[spine]") {
  for (const Vec3& spacing : {Vec3(1, 1, 1), Vec3(0.5, 0.5, 1.0)}) {
    const SpinePhantom& ph = phantom(spacing);
    for (const auto& v : ph.vertebrae) {
      const BodyCentroidResult r = osteomap::estimate_body_centroid(ph.labels, v.label);
      const double err = (r.centroid_mm - v.body_centroid_mm).norm();
      const Index3 n = ph.labels.grid.nearest_voxel(r.centroid_mm);
      INFO("spacing " << spacing.transpose() << " " << v.name << ": estimated " << r.centroid_mm.transpose()
                      << " true " << v.body_centroid_mm.transpose() << " error " << err
                      << " mm, max distance " << r.max_distance_mm << " mm, core " << r.core_voxels
                      << " voxels in " << r.core_components << " components");
      REQUIRE(ph.labels.grid.contains(n[0], n[1], n[2]));
      CHECK(ph.labels.at(n[0], n[1], n[2]) == v.label);
      CHECK(ph.regions.at(n[0], n[1], n[2]) == std::uint8_t(PhantomRegion::Body));
      CHECK(err < 3.0);
    }
  }
}

TEST_CASE("body centroid: from the label's box, the same as from a scan of the mask", "[spine]") {
  // Oracle: estimate_body_centroid without a box (it scans the volume). analyse_spine passes the boxes of
  // label_boxes; a box with no voxels is an absent label.
  const SpinePhantom& ph = phantom(Vec3(1, 1, 1));
  const auto boxes = osteomap::label_boxes(ph.labels);
  for (const auto& v : ph.vertebrae) {
    const BodyCentroidResult a = osteomap::estimate_body_centroid(ph.labels, v.label);
    const BodyCentroidResult b = osteomap::estimate_body_centroid(ph.labels, v.label, boxes.at(v.label));
    INFO(v.name);
    CHECK(a.centroid_mm == b.centroid_mm);
    CHECK(a.max_distance_mm == b.max_distance_mm);
    CHECK(a.core_voxels == b.core_voxels);
    CHECK(a.label_voxels == b.label_voxels);
  }
  CHECK_THROWS_AS(osteomap::estimate_body_centroid(ph.labels, 99, osteomap::LabelBox{}),
                  osteomap::InvalidInput);
}

TEST_CASE("body centroid: a fractured vertebra's estimate stays in its body", "[spine]") {
  const SpinePhantom& ph = phantom(Vec3(1, 1, 1), {"L2"});
  for (const auto& v : ph.vertebrae) {
    if (!v.fractured) continue;
    const BodyCentroidResult r = osteomap::estimate_body_centroid(ph.labels, v.label);
    const double err = (r.centroid_mm - v.body_centroid_mm).norm();
    const Index3 n = ph.labels.grid.nearest_voxel(r.centroid_mm);
    INFO("fractured " << v.name << ": centroid error " << err << " mm");
    CHECK(ph.regions.at(n[0], n[1], n[2]) == std::uint8_t(PhantomRegion::Body));
    CHECK(err < 3.0);
  }
}

TEST_CASE("body centroid: oblique grid gives the same world centroid", "[spine]") {
  // The same box sampled on a rotated, permuted grid: the estimate moves with it.
  LabelVolume a(Grid::axis_aligned({14, 12, 10}, Vec3(1, 1, 1)));
  for (std::int64_t k = 1; k < 9; ++k)
    for (std::int64_t j = 1; j < 8; ++j)
      for (std::int64_t i = 1; i < 13; ++i) a.at(i, j, k) = 1;
  Mat4 m = Mat4::Identity();
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(0.4, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  m.topLeftCorner<3, 3>() = rot;
  m.topRightCorner<3, 1>() = Vec3(5, -7, 11);
  LabelVolume b(Grid(a.grid.dims(), m));
  b.data = a.data;
  const auto ra = osteomap::estimate_body_centroid(a, 1);
  const auto rb = osteomap::estimate_body_centroid(b, 1);
  CHECK((rb.centroid_mm - (rot * ra.centroid_mm + Vec3(5, -7, 11))).norm() < 1e-9);
  CHECK(rb.max_distance_mm == Approx(ra.max_distance_mm));
}

TEST_CASE(
    "body centroid: the body region's centroid is nearer the phantom's true one and steadier under "
    "boundary noise than the core's",
    "[spine]") {
  // Oracle: the phantom's true body centroids (exact SDF). Step 6 (the body region's centroid) against step
  // 5 (the core's, refine off), on the 3 mm and the 1.5 mm phantom, the latter with a fractured (flattened)
  // L2; then one-voxel boundary flips (p = 0.5, two seeds per vertebra) on the 1.5 mm one, each estimate
  // compared with its own clean value. (At 3 mm, p = 0.5 opens the phantom's thin laminae: no canal.)
  for (const double h : {3.0, 1.5}) {
    const SpinePhantom& ph =
        phantom(Vec3::Constant(h), h > 2.0 ? std::vector<std::string>{} : std::vector<std::string>{"L2"});
    double err_refined = 0.0, err_core = 0.0;
    std::vector<double> moved_refined, moved_core;
    BodyCentroidOptions core_only;
    core_only.refine = false;
    for (const auto& v : ph.vertebrae) {
      const BodyCentroidResult r = osteomap::estimate_body_centroid(ph.labels, v.label);
      const BodyCentroidResult c = osteomap::estimate_body_centroid(ph.labels, v.label, core_only);
      INFO(h << " mm " << v.name << ": refined error " << (r.centroid_mm - v.body_centroid_mm).norm()
             << " mm, core error " << (c.centroid_mm - v.body_centroid_mm).norm() << " mm");
      REQUIRE(r.refined);
      CHECK_FALSE(c.refined);
      CHECK(c.centroid_mm == c.core_centroid_mm);
      CHECK(r.core_centroid_mm == c.centroid_mm);  // step 6 starts from step 5
      CHECK((r.centroid_mm - v.body_centroid_mm).norm() < 0.5 * h);
      err_refined += (r.centroid_mm - v.body_centroid_mm).norm();
      err_core += (c.centroid_mm - v.body_centroid_mm).norm();
      if (h > 2.0) continue;
      moves_under_noise(ph.labels, v.label, BodyCentroidOptions{}, r.centroid_mm, moved_refined);
      moves_under_noise(ph.labels, v.label, core_only, c.centroid_mm, moved_core);
    }
    INFO(h << " mm: mean error refined " << err_refined / 5 << " mm, core " << err_core / 5 << " mm");
    CHECK(err_refined < err_core);
    if (h > 2.0) continue;
    std::sort(moved_refined.begin(), moved_refined.end());
    std::sort(moved_core.begin(), moved_core.end());
    INFO("moved by noise: refined median " << moved_refined[5] << " max " << moved_refined.back()
                                           << " mm; core median " << moved_core[5] << " max "
                                           << moved_core.back() << " mm");
    CHECK(moved_refined.back() < 1.0 / 3.0 * h);  // under a third of a voxel
  }
}

TEST_CASE("body centroid: without a canal the core's centroid is kept", "[spine]") {
  // A solid box has no vertebral canal: the canal method gives no body, step 6 keeps step 5's centroid.
  LabelVolume a(Grid::axis_aligned({14, 12, 10}, Vec3(1, 1, 1)));
  for (std::int64_t k = 1; k < 9; ++k)
    for (std::int64_t j = 1; j < 8; ++j)
      for (std::int64_t i = 1; i < 13; ++i) a.at(i, j, k) = 1;
  const BodyCentroidResult r = osteomap::estimate_body_centroid(a, 1);
  CHECK_FALSE(r.refined);
  CHECK(r.centroid_mm == r.core_centroid_mm);
  CHECK((r.centroid_mm - Vec3(6.5, 4.0, 4.5)).norm() < 1e-9);
}

TEST_CASE(
    "body centroid: on TotalSegmentator's 3 mm lumbar vertebrae boundary noise moves the body region's "
    "centroid less than the core's",
    "[spine][real]") {
  // Regression: the core (voxels at >= 0.8 of the largest thickness, a few 3 mm voxels) moved by a median
  // 1.0 mm and up to 6.3 mm under one-voxel boundary flips (p = 0.5), which moved the canal regions of the
  // stability bench; the body region's centroid moves by a median 0.5 mm. Oracle: each estimate on the
  // clean mask.
  const std::string path = osteomap::test::shared_file("totalsegmentator/example_ct_vertebrae.nii.gz");
  if (path.empty()) return;
  const LabelVolume mask = osteomap::io::read_labels(path);
  BodyCentroidOptions core_only;
  core_only.refine = false;
  std::vector<double> moved_refined, moved_core;
  for (int label = 27; label <= 31; ++label) {  // L5 … L1
    const BodyCentroidResult r = osteomap::estimate_body_centroid(mask, label);
    const BodyCentroidResult c = osteomap::estimate_body_centroid(mask, label, core_only);
    REQUIRE(r.refined);
    moves_under_noise(mask, label, BodyCentroidOptions{}, r.centroid_mm, moved_refined);
    moves_under_noise(mask, label, core_only, c.centroid_mm, moved_core);
  }
  std::sort(moved_refined.begin(), moved_refined.end());
  std::sort(moved_core.begin(), moved_core.end());
  const double med_r = 0.5 * (moved_refined[4] + moved_refined[5]),
               med_c = 0.5 * (moved_core[4] + moved_core[5]);
  INFO("refined: median " << med_r << " max " << moved_refined.back() << " mm; core: median " << med_c
                          << " max " << moved_core.back() << " mm");
  CHECK(med_r < 1.0);  // a third of a voxel
  CHECK(med_r < med_c);
  CHECK(moved_refined.back() < moved_core.back());
}

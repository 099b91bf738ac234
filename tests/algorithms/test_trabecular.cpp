// Trabecular density (trabecular.h): the spine phantom's known cancellous HU (healthy, osteoporotic,
// fractured), the ROI's distance to the walls and endplates, the statuses, bad input, and the real
// TotalSegmentator CT and TPTBox MRI.
#include <cmath>
#include <string>

#include "osteomap/algorithms/body_centroid.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/trabecular.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/labels.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using namespace osteomap;

TEST_CASE("trabecular density: the phantom's cancellous HU", "[spine][trabecular]") {
  SpinePhantomOptions po;
  po.spacing_mm = Vec3(1, 1, 1);
  po.noise_hu = 20.0;
  po.osteoporotic = {"L3", "L4"};
  po.fractured = {"L2", "L4"};
  const SpinePhantom ph = make_spine_phantom(po);
  for (const auto& vt : ph.vertebrae) {
    const Vec3 c = estimate_body_centroid(ph.labels, vt.label).centroid_mm;
    const TrabecularResult t = trabecular_density(ph.ct, ph.labels, vt.label, c);
    INFO(vt.name << ": " << to_string(t.status) << ", mean " << t.mean << " (truth " << vt.body_cancellous_hu
                 << "), median " << t.median << ", std " << t.std << ", voxels " << t.voxels);
    REQUIRE(t.status == TrabecularStatus::Ok);
    // Noise 20 HU over thousands of voxels, no cortex (1000 HU) or disc in the ROI: the mean within 2 HU.
    CHECK(t.mean == Approx(vt.body_cancellous_hu).margin(2.0));
    CHECK(t.median == Approx(vt.body_cancellous_hu).margin(2.0));
    CHECK(t.std == Approx(20.0).margin(2.0));
    CHECK(t.p5 > vt.body_cancellous_hu - 40.0);
    CHECK(t.p95 < vt.body_cancellous_hu + 40.0);
    CHECK(t.voxels > 3000);
    CHECK(t.volume_mm3 == Approx(double(t.voxels)));  // 1 mm³ voxels
    CHECK(t.volume_mm3 < t.body_volume_mm3);
    // The ROI's centre lies in the body: within a few mm of the body centroid.
    CHECK((t.roi_centre_mm - c).norm() < 3.0);
  }
}

TEST_CASE("trabecular density: the ROI keeps its margins", "[spine][trabecular]") {
  // A box body (40 × 30 × 24 mm, the posterior half a thin arch-free block would leave NoCanal): the image is
  // the distance to the box's surface, so the ROI's smallest value is its distance to the walls/endplates.
  LabelVolume lab(Grid::axis_aligned({60, 50, 40}, Vec3(1, 1, 1), Vec3(-30, -25, -20)));
  ImageVolume img(lab.grid, 0.0f), wall(lab.grid, 0.0f);
  for (std::int64_t k = 0; k < lab.grid.nz(); ++k)
    for (std::int64_t j = 0; j < lab.grid.ny(); ++j)
      for (std::int64_t i = 0; i < lab.grid.nx(); ++i) {
        const Vec3 x = lab.grid.to_world(i, j, k);
        const bool body = std::abs(x.x()) <= 20 && std::abs(x.y()) <= 15 && std::abs(x.z()) <= 12;
        const bool tail = std::abs(x.x()) <= 4 && x.y() < -15 && x.y() >= -22 && std::abs(x.z()) <= 3;
        if (body || tail) lab.at(i, j, k) = 7;
        if (body) {
          img.at(i, j, k) = float(12.5 - std::abs(x.z()));  // to the endplates
          wall.at(i, j, k) = float(std::min(20.5 - std::abs(x.x()), 15.5 - std::abs(x.y())));  // to the walls
        }
      }
  const TrabecularResult t = trabecular_density(img, lab, 7, Vec3(0, 1, 0));
  INFO(to_string(t.status) << ", voxels " << t.voxels << ", min endplate distance " << t.p5);
  CHECK(t.status == TrabecularStatus::ThickBodyOnly);  // no canal: a solid block behind the body
  REQUIRE(t.voxels > 100);
  const TrabecularResult tw = trabecular_density(wall, lab, 7, Vec3(0, 1, 0));
  // Every ROI voxel lies >= 5 mm from the endplates and >= 3 mm from the walls (and not much more: the ROI
  // reaches the margins to within a voxel).
  CHECK(t.p5 >= 5.0);
  CHECK(t.p5 <= 7.0);
  CHECK(tw.p5 >= 3.0);
  CHECK(tw.p5 <= 5.5);
}

TEST_CASE("trabecular density: statuses and bad input", "[spine][trabecular]") {
  CHECK(std::string(to_string(TrabecularStatus::ThickBodyOnly)) == "thick_body_only");
  CHECK(parse_trabecular_status("too_small") == TrabecularStatus::TooSmall);
  CHECK_THROWS_AS(parse_trabecular_status("x"), InvalidInput);
  LabelVolume lab(Grid::axis_aligned({30, 30, 30}, Vec3(1, 1, 1), Vec3(-15, -15, -15)));
  for (std::int64_t k = 0; k < 30; ++k)
    for (std::int64_t j = 0; j < 30; ++j)
      for (std::int64_t i = 0; i < 30; ++i) {
        const Vec3 x = lab.grid.to_world(i, j, k);
        if (x.norm() <= 4.0 || (std::abs(x.x()) <= 1 && x.y() < 0 && x.y() > -8 && std::abs(x.z()) <= 1))
          lab.at(i, j, k) = 3;
      }
  const ImageVolume img(lab.grid, 100.0f);
  SECTION("a body too small for the margins") {
    const TrabecularResult t = trabecular_density(img, lab, 3, Vec3(0, 0.5, 0));
    CHECK(t.status == TrabecularStatus::TooSmall);
    CHECK(std::isnan(t.mean));
  }
  SECTION("no axis") {
    LabelVolume ball(lab.grid);
    for (std::size_t i = 0; i < ball.data.size(); ++i) {
      const Index3 c = ball.grid.index3(std::int64_t(i));
      ball.data[i] = ball.grid.to_world(c[0], c[1], c[2]).norm() <= 6.0 ? 3 : 0;
    }
    CHECK(trabecular_density(img, ball, 3, Vec3::Zero()).status == TrabecularStatus::NoFrame);
  }
  SECTION("bad input") {
    const ImageVolume other(Grid::axis_aligned({30, 30, 29}, Vec3(1, 1, 1)));
    CHECK_THROWS_AS(trabecular_density(other, lab, 3, Vec3::Zero()), InvalidInput);
    CHECK_THROWS_AS(trabecular_density(img, lab, 4, Vec3::Zero()), InvalidInput);
    TrabecularOptions o;
    o.cortex_margin_mm = 0.0;
    CHECK_THROWS_AS(trabecular_density(img, lab, 3, Vec3::Zero(), o), InvalidInput);
  }
}

TEST_CASE("trabecular density: TotalSegmentator example CT L1-L5 and the TPTBox MRI",
          "[spine][trabecular][realdata]") {
  const std::string ctp = test::shared_file("totalsegmentator/example_ct.nii.gz");
  const std::string mp = test::shared_file("totalsegmentator/example_ct_vertebrae.nii.gz");
  if (ctp.empty() || mp.empty()) return;
  const ImageVolume ct = io::read_image(ctp);
  const LabelVolume lab = io::read_labels(mp);
  for (int l = 31; l >= 27; --l) {  // L1 … L5
    const TrabecularResult t = trabecular_density(ct, lab, l, estimate_body_centroid(lab, l).centroid_mm);
    INFO(label_stem(l, LabelConvention::TotalSeg)
         << ": " << to_string(t.status) << ", mean " << t.mean << " HU, " << t.voxels << " voxels");
    if (test::report_enabled())
      WARN(label_stem(l, LabelConvention::TotalSeg) << " trabecular mean " << t.mean << " HU");
    REQUIRE(t.status == TrabecularStatus::Ok);
    // Cancellous bone, not cortex (≥ 700 HU) nor soft tissue: measured 108–115 HU (bench/README.md).
    CHECK(t.mean > 60.0);
    CHECK(t.mean < 250.0);
    CHECK(t.voxels > 200);
  }
  const std::string mri = test::shared_file("tptbox_mri/sub-mri_label-6_T2w.nii.gz");
  const std::string mm = test::shared_file("tptbox_mri/sub-mri_seg-vert_label-6_msk.nii.gz");
  if (mri.empty() || mm.empty()) return;
  const LabelVolume vl = io::read_labels(mm);
  const TrabecularResult t =
      trabecular_density(io::read_image(mri), vl, 6, estimate_body_centroid(vl, 6).centroid_mm);
  CHECK(t.status == TrabecularStatus::Ok);
  CHECK(t.voxels > 1000);
}

// Single-exam spine analysis: region statistics against brute force, the phantom's ground truth (centroids,
// regions, the fractured and the osteoporotic vertebrae as the outliers), non-vertebra labels, given
// centroids, a rigid motion of the whole case, and the real data (skipped when ../shared/data is absent).
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <vector>

#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/spine.h"
#include "osteomap/algorithms/spine_dataset.h"
#include "osteomap/algorithms/spine_outliers.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/parallel.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/verse.h"
#include "support.h"

using osteomap::LabelVolume;
using osteomap::MapCriterion;
using osteomap::Mesh;
using osteomap::SpineAnalysis;
using osteomap::SpineOptions;
using osteomap::SpinePhantom;
using osteomap::SpinePhantomOptions;
using osteomap::Vec3;
using osteomap::VertexIndex;

namespace {

//! Phantom at 1 mm without noise-free shortcuts: noise 20 HU, partial volume, fractured L2, osteoporotic L4.
const SpinePhantom& phantom_1mm() {
  static const SpinePhantom p = [] {
    SpinePhantomOptions o;
    o.spacing_mm = Vec3(1, 1, 1);
    o.fractured = {"L2"};
    o.osteoporotic = {"L4"};
    o.seed = 11;
    return osteomap::make_spine_phantom(o);
  }();
  return p;
}

const SpineAnalysis& analysis_1mm() {
  static const SpineAnalysis a = osteomap::analyse_spine(phantom_1mm().ct, phantom_1mm().labels);
  return a;
}

std::vector<osteomap::VertebraOutlier> outliers_of(const SpineAnalysis& a) {
  std::vector<osteomap::SpineCaseResult> cases(1);
  cases[0].subject = "phantom";
  cases[0].analysis = a;
  osteomap::score_spine_outliers(cases, {}, a.criteria, osteomap::LabelConvention::Verse);
  return cases[0].within;
}

}  // namespace

TEST_CASE("spine: region statistics equal a brute-force computation", "[spine]") {
  // A tetrahedron-free test: an octahedron with hand-set regions and grey levels.
  Mesh m;
  std::vector<VertexIndex> v;
  for (const Vec3& p :
       {Vec3(1, 0, 0), Vec3(-1, 0, 0), Vec3(0, 2, 0), Vec3(0, -2, 0), Vec3(0, 0, 3), Vec3(0, 0, -3)})
    v.push_back(m.add_vertex(osteomap::Point3(p[0], p[1], p[2])));
  const int faces[8][3] = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
                           {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  for (const auto& f : faces) m.add_face(v[std::size_t(f[0])], v[std::size_t(f[1])], v[std::size_t(f[2])]);
  auto reg = m.add_property_map<VertexIndex, int>(osteomap::prop::region, -1).first;
  auto hu = m.add_property_map<VertexIndex, float>(osteomap::prop::hu_internal, NAN).first;
  auto he = m.add_property_map<VertexIndex, float>(osteomap::prop::hu_external, NAN).first;
  const int r[6] = {0, 0, 1, 1, 2, -1};
  const float h[6] = {100, 300, 50, NAN, 7, 1000};
  for (int i = 0; i < 6; ++i) {
    reg[v[std::size_t(i)]] = r[i];
    hu[v[std::size_t(i)]] = h[i];
    he[v[std::size_t(i)]] = float(-i);
  }
  const auto st = osteomap::region_statistics(m, {MapCriterion::Internal, MapCriterion::External});
  const auto area = osteomap::vertex_areas(m);
  CHECK(st[0].area_mm2 == Approx(area[0] + area[1]));
  CHECK(st[1].area_mm2 == Approx(area[2] + area[3]));
  CHECK(st[2].area_mm2 == Approx(area[4]));
  CHECK(st[0].vertices == 2);
  CHECK(st[0].criteria[0].mean == Approx(200));
  CHECK(st[0].criteria[0].median == Approx(200));
  CHECK(st[0].criteria[0].std == Approx(std::sqrt(2.0) * 100));
  CHECK(st[1].criteria[0].valid == 1);  // the NaN is not counted
  CHECK(st[1].criteria[0].mean == Approx(50));
  CHECK(st[1].criteria[1].mean == Approx(-2.5));
  CHECK(st[2].criteria[0].std == 0.0);
  CHECK(st[0].criteria[1].criterion == MapCriterion::External);
  Mesh bare = m;
  auto bare_region = bare.property_map<VertexIndex, int>(osteomap::prop::region).first;
  bare.remove_property_map(bare_region);
  CHECK_THROWS_AS(osteomap::region_statistics(bare, {MapCriterion::Internal}), osteomap::InvalidInput);
  CHECK_THROWS_AS(osteomap::region_statistics(m, {MapCriterion::Euclidean}), osteomap::InvalidInput);
}

TEST_CASE(
    "spine: the phantom's centroids, regions, trabecular density, its fractured and osteoporotic vertebrae "
    "as the outliers",
    "[spine][spine_analysis_shared]") {
  const SpinePhantom& ph = phantom_1mm();
  const SpineAnalysis& a = analysis_1mm();
  REQUIRE(a.vertebrae.size() == 5);
  CHECK(a.ignored_labels.empty());
  for (std::size_t i = 0; i < 5; ++i) {
    const auto& v = a.vertebrae[i];
    const auto& t = ph.vertebrae[i];
    INFO(v.name << ": " << v.status << ", T " << v.density.density.t_mm[0] << " / "
                << v.density.density.t_mm[1] << " / " << v.density.density.t_mm[2]);
    REQUIRE(v.status == osteomap::VertebraStatus::Ok);
    CHECK(v.name == t.name);
    CHECK(v.centroid_source == osteomap::CentroidSource::Estimated);
    CHECK(v.centroid_in_label);
    CHECK((v.centroid_mm - t.body_centroid_mm).norm() < 3.0);
    CHECK(std::abs(v.density.density.t_mm[0] - t.t1_mm) < 2.0);
    // Region areas add up to the surface; the body is the largest region.
    const auto& rs = v.region_stats;
    CHECK(rs[0].area_mm2 + rs[1].area_mm2 + rs[2].area_mm2 == Approx(v.surface.area_mm2).epsilon(1e-9));
    CHECK(rs[0].vertices + rs[1].vertices + rs[2].vertices == v.surface.vertices);
    CHECK(rs[0].area_mm2 > rs[1].area_mm2);
    // The cortical shell inside, soft tissue outside: internal > euclidean > external in every region.
    for (int k = 0; k < 3; ++k) {
      CHECK(rs[std::size_t(k)].criteria[1].mean > rs[std::size_t(k)].criteria[0].mean);
      CHECK(rs[std::size_t(k)].criteria[0].mean > rs[std::size_t(k)].criteria[2].mean);
    }
  }
  // The fractured L2 (its compacted body) and the osteoporotic L4 (its trabecular density, 90 vs 220 HU).
  const auto out = outliers_of(a);
  for (std::size_t i = 0; i < 5; ++i) {
    INFO(a.vertebrae[i].name << ": score " << out[i].score << " (" << out[i].reason << "), trabecular "
                             << a.vertebrae[i].trabecular.mean);
    CHECK(out[i].status == osteomap::OutlierStatus::Ok);
    CHECK(out[i].outlier == (ph.vertebrae[i].fractured || ph.vertebrae[i].osteoporotic));
    CHECK(a.vertebrae[i].trabecular.mean == Approx(ph.vertebrae[i].osteoporotic ? 90.0
                                                   : ph.vertebrae[i].fractured  ? 350.0
                                                                                : 220.0)
                                                .margin(3.0));
    CHECK(a.vertebrae[i].stability_checked);
    CHECK(a.vertebrae[i].stability.stable);
  }
}

TEST_CASE("spine: a reference subregion mask gives each vertebra its agreement",
          "[spine][spine_analysis_shared]") {
  // Oracle: the phantom's true regions (1 body, 2 arch, 3 processes) as the reference, and region_agreement
  // called on the analysed meshes directly.
  const SpinePhantom& ph = phantom_1mm();
  auto truth = std::make_shared<LabelVolume>(ph.labels.grid);
  for (std::size_t i = 0; i < truth->data.size(); ++i) truth->data[i] = ph.regions.data[i];
  // Without L5's voxels in the reference: L5 gets a warning, not a figure.
  for (std::size_t i = 0; i < truth->data.size(); ++i)
    if (ph.labels.data[i] == 24) truth->data[i] = 0;
  SpineOptions o;
  o.only = {21, 22, 24};
  o.stability = false;
  o.reference = truth;
  o.reference_values = {{{1}, {2}, {3}}};
  const SpineAnalysis a = osteomap::analyse_spine(ph.ct, ph.labels, o);
  REQUIRE(a.vertebrae.size() == 3);
  for (const auto& v : a.vertebrae) {
    INFO(v.name << ": " << v.reference.agreement);
    if (v.label == 24) {
      CHECK_FALSE(v.reference_checked);
      CHECK(std::any_of(v.warnings.begin(), v.warnings.end(), [](const std::string& w) {
        return w.find("no agreement with the reference") != std::string::npos &&
               w.find("label 24 has no reference voxel") != std::string::npos;
      }));
      continue;
    }
    REQUIRE(v.reference_checked);
    const osteomap::RegionAgreement direct = osteomap::region_agreement(
        *v.mesh, osteomap::vertex_regions_of(*v.mesh), ph.labels, v.label, *truth, o.reference_values);
    CHECK(v.reference.agreement == direct.agreement);
    CHECK(v.reference.compared_area_mm2 == direct.compared_area_mm2);
    CHECK(v.reference.confusion_mm2 == direct.confusion_mm2);
    CHECK(v.reference.agreement >= (v.label == 21 ? 0.85 : 0.90));  // the phantom's bar; L2 is fractured
  }
  // A reference on another grid is refused.
  o.reference = std::make_shared<LabelVolume>(ph.labels.grid.crop({0, 0, 0}, {10, 10, 10}));
  CHECK_THROWS_AS(osteomap::analyse_spine(ph.ct, ph.labels, o), osteomap::InvalidInput);
}

TEST_CASE("spine: given centroids are used, other labels are ignored, bad input",
          "[spine][spine_analysis_shared]") {
  const SpinePhantom& ph = phantom_1mm();
  LabelVolume labels = ph.labels;
  // A "sacrum" (VerSe label 26: named by the convention, not a vertebra) beside the spine.
  for (std::int64_t k = 10; k < 20; ++k)
    for (std::int64_t j = 5; j < 10; ++j)
      for (std::int64_t i = 5; i < 10; ++i) labels.at(i, j, k) = 26;
  SpineOptions o;
  o.only = {22, 23};
  o.centroids_mm[22] = ph.vertebrae[2].body_centroid_mm;
  const SpineAnalysis a = osteomap::analyse_spine(ph.ct, labels, o);
  REQUIRE(a.vertebrae.size() == 2);
  CHECK(a.ignored_labels == std::vector<int>{26});
  CHECK(a.vertebrae[0].centroid_source == osteomap::CentroidSource::File);
  CHECK(a.vertebrae[0].centroid_mm == ph.vertebrae[2].body_centroid_mm);
  CHECK(a.vertebrae[1].centroid_source == osteomap::CentroidSource::Estimated);
  // The true centroid gives thresholds close to the estimated one's (same vertebra shape as L3 at 1 mm).
  CHECK(std::abs(a.vertebrae[0].density.density.t_mm[0] -
                 analysis_1mm().vertebrae[2].density.density.t_mm[0]) < 1.0);

  o.only = {26};
  CHECK_THROWS_AS(osteomap::analyse_spine(ph.ct, labels, o), osteomap::InvalidInput);
  o.only = {7};
  CHECK_THROWS_AS(osteomap::analyse_spine(ph.ct, labels, o), osteomap::InvalidInput);
  SpineOptions tseg;
  tseg.convention = osteomap::LabelConvention::TotalSeg;  // 20–24 are organs there: no vertebra
  CHECK_THROWS_AS(osteomap::analyse_spine(ph.ct, ph.labels, tseg), osteomap::InvalidInput);
  osteomap::ImageVolume other(ph.labels.grid.crop({0, 0, 0}, {10, 10, 10}));
  CHECK_THROWS_AS(osteomap::analyse_spine(other, ph.labels), osteomap::InvalidInput);
}

TEST_CASE(
    "spine: a rigid motion of the whole case moves T1, T2 and the canal regions little, threads do not "
    "matter",
    "[spine][slow]") {
  // The same phantom sampled on a grid rotated by 23 degrees about an oblique axis and shifted: the spine
  // moves relative to the voxels, so every step (mask, surface, centroid, density) sees other samples.
  SpinePhantomOptions o;
  o.spacing_mm = Vec3(1, 1, 1);
  o.noise_hu = 0;
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(23.0 * M_PI / 180.0, Vec3(1, 2, 0.5).normalized()).toRotationMatrix();
  const SpinePhantom straight = osteomap::make_spine_phantom(o);
  o.grid = osteomap::spine_phantom_grid(R);
  const SpinePhantom rotated = osteomap::make_spine_phantom(o);
  const SpineAnalysis a = osteomap::analyse_spine(straight.ct, straight.labels);
  const SpineAnalysis b = osteomap::analyse_spine(rotated.ct, rotated.labels);
  REQUIRE(a.vertebrae.size() == 5);
  REQUIRE(b.vertebrae.size() == 5);
  int t3_jumps = 0;
  for (std::size_t i = 0; i < 5; ++i) {
    const auto& va = a.vertebrae[i];
    const auto& vb = b.vertebrae[i];
    for (int k = 0; k < 3; ++k) {
      const double dt =
          std::abs(va.density.density.t_mm[std::size_t(k)] - vb.density.density.t_mm[std::size_t(k)]);
      INFO(va.name << " T" << k + 1 << ": " << va.density.density.t_mm[std::size_t(k)] << " vs "
                   << vb.density.density.t_mm[std::size_t(k)]);
      if (k < 2) CHECK(dt < 0.5);
      // The paper's rule as written takes every falling-flank inflection: on the rotated L1 a shallow one
      // appears before the processes' and T3 moves from 58.0 to 48.5 mm (the instability issue 10 reports;
      // bench/README "Stability"). One such jump is allowed, not more.
      if (k == 2 && dt >= 0.5) ++t3_jumps;
    }
    // The default canal regions: the landmarks within a voxel (1 mm), each region's share of the surface
    // within 5 points (the stability bar: 95 % agreement; measured here 2.3-3.7 points at 1 mm
    // voxels).
    REQUIRE(va.has_regions);
    REQUIRE(vb.has_regions);
    CHECK(std::abs(va.canal.landmarks.canal_front_mm - vb.canal.landmarks.canal_front_mm) < 1.0);
    CHECK(std::abs(va.canal.landmarks.ring_thickness_mm - vb.canal.landmarks.ring_thickness_mm) < 1.0);
    for (int k = 0; k < 3; ++k)
      CHECK(std::abs(va.region_stats[std::size_t(k)].area_mm2 / va.surface.area_mm2 -
                     vb.region_stats[std::size_t(k)].area_mm2 / vb.surface.area_mm2) < 0.05);
  }
  CHECK(t3_jumps <= 1);
  // One thread: the same numbers to the last bit.
  osteomap::ThreadLimit one(1);
  const SpineAnalysis c = osteomap::analyse_spine(straight.ct, straight.labels);
  for (std::size_t i = 0; i < 5; ++i) {
    CHECK(c.vertebrae[i].density.density.t_mm == a.vertebrae[i].density.density.t_mm);
    CHECK(c.vertebrae[i].centroid_mm == a.vertebrae[i].centroid_mm);
    for (int k = 0; k < 3; ++k)
      for (std::size_t q = 0; q < 3; ++q)
        CHECK(c.vertebrae[i].region_stats[std::size_t(k)].criteria[q].mean ==
              a.vertebrae[i].region_stats[std::size_t(k)].criteria[q].mean);
  }
}

TEST_CASE("spine: the TotalSegmentator example end to end (real data)", "[spine][real]") {
  const std::string ct = osteomap::test::shared_file("totalsegmentator/example_ct.nii.gz");
  const std::string seg = osteomap::test::shared_file("totalsegmentator/example_seg_fast_force_split.nii.gz");
  if (ct.empty() || seg.empty()) return;
  SpineOptions o;
  o.convention = osteomap::LabelConvention::TotalSeg;
  const SpineAnalysis a =
      osteomap::analyse_spine(osteomap::io::read_image(ct), osteomap::io::read_labels(seg), o);
  // S1, L5–L1, T12, T11; ribs, hips, femora and organs ignored.
  REQUIRE(a.vertebrae.size() == 8);
  CHECK(a.ignored_labels.size() >= 40);
  int ok = 0;
  for (const auto& v : a.vertebrae) {
    INFO(v.name << ": " << v.status << ", T1 " << v.density.density.t_mm[0]);
    CHECK(v.centroid_in_label);
    CHECK(v.status != osteomap::VertebraStatus::Failed);
    if (v.status != osteomap::VertebraStatus::Ok) continue;
    CHECK(v.trabecular.mean > 60.0);  // bench/README: 104–136 HU
    CHECK(v.trabecular.mean < 250.0);
    ++ok;
    CHECK(v.density.density.t_mm[0] < v.density.density.t_mm[1]);
    // Body mean internal HU above its external mean (bone inside, soft tissue outside).
    CHECK(v.region_stats[0].criteria[1].mean > v.region_stats[0].criteria[2].mean);
  }
  CHECK(ok == 6);  // S1, L5–L1
  // T12 and T11 touch the top of the volume: cut by the field of view, flagged, not compared.
  for (const auto& v : a.vertebrae)
    CHECK((v.status == osteomap::VertebraStatus::Truncated) == (v.name == "T12" || v.name == "T11"));
}

TEST_CASE("spine: estimated body centroids of the VerSe sample lie near its centroid file's (real data)",
          "[spine][real]") {
  const std::string ctd_path = osteomap::test::shared_file("verse/sub-verse004_seg-subreg_ctd.json");
  const std::string msk_path = osteomap::test::shared_file("verse/sub-verse004_seg-vert_msk.nii.gz");
  if (ctd_path.empty() || msk_path.empty()) return;
  const LabelVolume mask = osteomap::io::read_labels(msk_path);
  const auto ctd = osteomap::io::read_verse_centroids(ctd_path, mask.grid);
  REQUIRE(ctd.size() == 9);
  for (const auto& c : ctd) {
    const auto e = osteomap::estimate_body_centroid(mask, c.label);
    // Whole-vertebra centre of mass, for contrast: it falls near the canal, far from the body.
    Vec3 com = Vec3::Zero();
    std::int64_t n = 0;
    for (std::int64_t k = 0; k < mask.grid.nz(); ++k)
      for (std::int64_t j = 0; j < mask.grid.ny(); ++j)
        for (std::int64_t i = 0; i < mask.grid.nx(); ++i)
          if (mask.at(i, j, k) == c.label) com += mask.grid.to_world(i, j, k), ++n;
    com /= double(n);
    INFO("label " << c.label << ": estimate " << (e.centroid_mm - c.world_mm).norm()
                  << " mm from the file's, centre "
                  << "of mass " << (com - c.world_mm).norm() << " mm");
    // Regression: L1 (label 20) is flattened; before the core-fraction fallback its estimate fell 12 mm away.
    CHECK((e.centroid_mm - c.world_mm).norm() < 3.0);
    CHECK((e.centroid_mm - c.world_mm).norm() < (com - c.world_mm).norm());
  }
}

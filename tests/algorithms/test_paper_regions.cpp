// The paper's rule (paper_regions.h): T1–T3 at the first falling-flank inflections of synthetic densities
// with analytic inflection points, the status vocabulary, regions whenever T1 and T2 exist (issue 10), the
// spine phantom's true regions, and the real C6 figure (reported, not a bar: radial shells cannot follow a
// cervical arch).
#include <cmath>
#include <memory>
#include <vector>

#include "osteomap/algorithms/body_centroid.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/paper_regions.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/vertebra_regions.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using namespace osteomap;

namespace {

const std::array<std::vector<int>, 3> kPhantomClasses{{{1}, {2}, {3}}};
const std::array<std::vector<int>, 3> kTptboxClasses{{{49, 50}, {41}, {42, 43, 44, 45, 46, 47, 48}}};

PaperRuleOptions fixed_h(double h) {
  PaperRuleOptions o;
  o.kde.bandwidth = BandwidthRule::Fixed;
  o.kde.fixed_bandwidth_mm = h;
  return o;
}

//! A label volume on a 1 mm grid holding balls (centre, radius) of label 1.
LabelVolume balls(const std::vector<std::pair<Vec3, double>>& b) {
  LabelVolume v(Grid::axis_aligned({80, 80, 40}, Vec3(1, 1, 1), Vec3(-20, -20, -20)));
  for (std::int64_t k = 0; k < v.grid.nz(); ++k)
    for (std::int64_t j = 0; j < v.grid.ny(); ++j)
      for (std::int64_t i = 0; i < v.grid.nx(); ++i)
        for (const auto& [c, r] : b)
          if ((v.grid.to_world(i, j, k) - c).norm() <= r) v.at(i, j, k) = 1;
  return v;
}

}  // namespace

TEST_CASE("paper rule: T1-T3 on the falling flanks of separated modes, mu_k + h", "[spine][paper]") {
  const double h = 1.5;
  // A KDE of one point per component is the mixture itself: its falling inflections are at mu_k + h.
  const PaperThresholds r = paper_thresholds({15.0, 30.0, 45.0, 60.0}, {5.0, 2.0, 1.0, 1.0}, fixed_h(h));
  REQUIRE(r.status == PaperRuleStatus::Ok);
  CHECK(r.body_mode_mm == Approx(15.0).margin(1e-6));
  CHECK(r.t_mm[0] == Approx(16.5).margin(1e-6));
  CHECK(r.t_mm[1] == Approx(31.5).margin(1e-6));
  CHECK(r.t_mm[2] == Approx(46.5).margin(1e-6));
  REQUIRE(r.falling_inflections_mm.size() == 4);
  CHECK(r.falling_inflections_mm[3] == Approx(61.5).margin(1e-6));
  CHECK(r.inflections_mm.size() == 8);
  CHECK(r.bandwidth_mm == h);
}

TEST_CASE("paper rule: statuses no_t3 and only_t1, with NaN where a threshold is missing", "[spine][paper]") {
  const double h = 1.5;
  SECTION("two modes: T1, T2, no T3") {
    const PaperThresholds r = paper_thresholds({15.0, 30.0}, {3.0, 1.0}, fixed_h(h));
    CHECK(r.status == PaperRuleStatus::NoT3);
    CHECK(has_regions(r.status));
    CHECK(r.t_mm[0] == Approx(16.5).margin(1e-6));
    CHECK(r.t_mm[1] == Approx(31.5).margin(1e-6));
    CHECK(std::isnan(r.t_mm[2]));
  }
  SECTION("one mode: T1 only") {
    const PaperThresholds r = paper_thresholds({20.0}, {}, fixed_h(h));
    CHECK(r.status == PaperRuleStatus::OnlyT1);
    CHECK_FALSE(has_regions(r.status));
    CHECK(r.t_mm[0] == Approx(21.5).margin(1e-6));
    CHECK(std::isnan(r.t_mm[1]));
  }
  SECTION("names and reasons") {
    CHECK(std::string(to_string(PaperRuleStatus::NoT3)) == "no_t3");
    CHECK(parse_paper_rule_status("only_t1") == PaperRuleStatus::OnlyT1);
    CHECK(std::string(reason(PaperRuleStatus::Ok)).size() > 5);
    CHECK_THROWS_AS(parse_paper_rule_status("fewer_than_3_inflections"), InvalidInput);
  }
}

TEST_CASE("paper rule: every falling-flank inflection counts (no significance test)", "[spine][paper]") {
  // A weak component on the first mode's flank makes a shoulder (no new maximum) with a falling inflection of
  // its own: the faithful rule takes it as T2 (functional_regions' prominence test skips it). Oracle: the
  // zeros of the mixture's f'' on a 0.3 µm grid (numpy): 16.4705, 20.8642, 31.4998, 46.5000 mm.
  const PaperThresholds r = paper_thresholds({15.0, 19.5, 30.0, 45.0}, {5.0, 0.3, 2.0, 1.0}, fixed_h(1.5));
  REQUIRE(r.status == PaperRuleStatus::Ok);
  CHECK(r.t_mm[0] == Approx(16.4705).margin(0.001));
  CHECK(r.t_mm[1] == Approx(20.8642).margin(0.001));
  CHECK(r.t_mm[2] == Approx(31.4998).margin(0.001));
  CHECK(r.falling_inflections_mm.size() == 4);
}

TEST_CASE("paper rule: the body's mode is the first local maximum, not the highest", "[spine][paper]") {
  const PaperThresholds r = paper_thresholds({10.0, 30.0}, {1.0, 4.0}, fixed_h(1.5));
  CHECK(r.body_mode_mm == Approx(10.0).margin(1e-4));
  CHECK(r.t_mm[0] == Approx(11.4999).margin(1e-3));
  CHECK(r.t_mm[1] == Approx(31.4998).margin(1e-3));
}

TEST_CASE("paper rule: Silverman bandwidth as KernelDensity, and its scale", "[spine][paper]") {
  std::vector<double> v, w;
  for (int i = 0; i < 400; ++i) {
    v.push_back(10.0 + 0.07 * i + 3.0 * std::sin(0.37 * i));
    w.push_back(1.0 + (i % 7) * 0.1);
  }
  const KernelDensity kde(v, w);
  PaperRuleOptions o;
  CHECK(paper_thresholds(v, w, o).bandwidth_mm == Approx(kde.bandwidth()).epsilon(1e-12));
  o.bandwidth_scale = 1.1;
  CHECK(paper_thresholds(v, w, o).bandwidth_mm == Approx(1.1 * kde.bandwidth()).epsilon(1e-12));
  o.bandwidth_scale = 0.0;
  CHECK_THROWS_AS(paper_thresholds(v, w, o), InvalidInput);
  o.bandwidth_scale = 1.0;
  o.grid_step_mm = -1.0;
  CHECK_THROWS_AS(paper_thresholds(v, w, o), InvalidInput);
  CHECK_THROWS_AS(paper_thresholds({}, {}, PaperRuleOptions{}), InvalidInput);
}

TEST_CASE("issue 10: a vertebra without T3 keeps its regions (paper rule)", "[spine][paper][regression]") {
  // A ball of radius 8 mm around the centroid and a small ball 30 mm away: the distances form a peak near
  // 8 mm and a box on [26, 34] mm (Archimedes: the area of a sphere is uniform in the distance from an
  // outside point), two falling flanks, no third.
  const LabelVolume lab = balls({{Vec3(0, 0, 0), 8.0}, {Vec3(30, 0, 0), 4.0}});
  ExtractSurfacesOptions eo;
  eo.labels.assign(1, 1);  // (= {1} trips a GCC 12 -Wnonnull false positive)
  Mesh mesh = *extract_surfaces(lab, eo).surfaces.at(0).mesh;
  PaperRuleOptions o = fixed_h(1.0);
  const PaperRegionsResult r = paper_regions(mesh, Vec3::Zero(), o);
  INFO("T " << r.density.t_mm[0] << " / " << r.density.t_mm[1] << " / " << r.density.t_mm[2]);
  REQUIRE(r.density.status == PaperRuleStatus::NoT3);
  // T1 on the near ball's falling flank, T2 on the far ball's (its distances end at 34 mm).
  CHECK(r.density.t_mm[0] > 8.0);
  CHECK(r.density.t_mm[0] < 12.0);
  CHECK(r.density.t_mm[1] > 32.0);
  CHECK(r.density.t_mm[1] < 35.0);
  const std::vector<int> reg = vertex_regions_of(mesh);
  const std::vector<double> area = vertex_areas(mesh);
  std::array<std::int64_t, 3> n{};
  double far = 0.0, far_arch = 0.0;
  for (VertexIndex v : mesh.vertices()) {
    const Point3& p = mesh.point(v);
    const int k = reg[std::size_t(v)];
    REQUIRE(k >= 0);  // every vertex has a region
    ++n[std::size_t(k)];
    if (p.x() < 15.0) {
      CHECK(k == 0);  // the near ball is the body
    } else {
      CHECK(k >= 1);
      far += area[std::size_t(v)];
      if (k == 1) far_arch += area[std::size_t(v)];
    }
  }
  CHECK(far_arch > 0.9 * far);  // the far ball lies (almost all) between T1 and T2
  CHECK(n[0] + n[1] + n[2] == std::int64_t(mesh.number_of_vertices()));
  CHECK(r.region_vertices[0] == n[0]);
  CHECK(r.region_area_mm2[0] + r.region_area_mm2[1] + r.region_area_mm2[2] ==
        Approx(surface_stats(mesh).area_mm2));
  auto dmap = mesh.property_map<VertexIndex, float>(prop::dist_centroid_mm);
  REQUIRE(dmap.second);
}

TEST_CASE("paper rule: the spine phantom's true regions (>= 90 % of the area)", "[spine][paper]") {
  SpinePhantomOptions po;
  po.spacing_mm = Vec3(1, 1, 1);
  po.noise_hu = 0.0;
  po.supersampling = 1;
  po.fractured = {"L2"};
  const SpinePhantom ph = make_spine_phantom(po);
  LabelVolume truth(ph.labels.grid);
  for (std::size_t i = 0; i < truth.data.size(); ++i) truth.data[i] = ph.regions.data[i];
  for (const auto& vt : ph.vertebrae) {
    ExtractSurfacesOptions eo;
    eo.labels = {vt.label};
    Mesh mesh = *extract_surfaces(ph.labels, eo).surfaces.at(0).mesh;
    for (bool estimated : {false, true}) {
      const Vec3 c =
          estimated ? estimate_body_centroid(ph.labels, vt.label).centroid_mm : vt.body_centroid_mm;
      const PaperRegionsResult r = paper_regions(mesh, c);
      const RegionAgreement a =
          region_agreement(mesh, vertex_regions_of(mesh), ph.labels, vt.label, truth, kPhantomClasses);
      INFO(vt.name << (estimated ? " estimated" : " true") << " centroid: " << to_string(r.density.status)
                   << ", T " << r.density.t_mm[0] << " / " << r.density.t_mm[1] << " / " << r.density.t_mm[2]
                   << ", agreement " << a.agreement);
      REQUIRE(has_regions(r.density.status));
      CHECK(a.agreement >= 0.90);
    }
  }
}

TEST_CASE("paper rule: tptbox_mri C6 (real, reported)", "[spine][paper][realdata]") {
  const std::string vp = test::shared_file("tptbox_mri/sub-mri_seg-vert_label-6_msk.nii.gz");
  const std::string sp = test::shared_file("tptbox_mri/sub-mri_seg-subreg_label-6_msk.nii.gz");
  if (vp.empty() || sp.empty()) return;
  const LabelVolume vert = io::read_labels(vp), sub = io::read_labels(sp);
  ExtractSurfacesOptions eo;
  eo.labels = {6};
  Mesh mesh = *extract_surfaces(vert, eo).surfaces.at(0).mesh;
  const PaperRegionsResult r = paper_regions(mesh, estimate_body_centroid(vert, 6).centroid_mm);
  const RegionAgreement a = region_agreement(mesh, vertex_regions_of(mesh), vert, 6, sub, kTptboxClasses);
  if (test::report_enabled())
    WARN("paper rule on C6: " << to_string(r.density.status) << ", agreement " << a.agreement);
  // Measured 0.629 (bench/README.md); the paper's radial shells are not expected to hold on a cervical arch.
  CHECK(a.agreement > 0.55);
  CHECK(a.agreement < 0.75);
}

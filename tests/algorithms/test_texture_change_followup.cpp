// Issue 14 on the wrist phantom: the texture change carries the erosions whatever the contrast (the inverted
// exams give the same change, while the paper's signed difference flips), the evidence score, and the site
// rule calibrated from each bone's noise: every carved site found and no site on a bone without erosion, on
// a few seeds (the bench runs ten: bench/followup_sim/evaluate.py --phantom-seeds). And the helpers
// (loss_evidence, robust_noise) against their definitions.
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "osteomap/algorithms/followup.h"
#include "osteomap/algorithms/wrist_phantom.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "support.h"

using osteomap::FollowupOptions;
using osteomap::FollowupResult;
using osteomap::Mesh;
using osteomap::Vec3;
using osteomap::VertexIndex;
using osteomap::WristPhantom;

namespace {

Vec3 pos(const Mesh& m, VertexIndex v) {
  return Vec3(m.point(v).x(), m.point(v).y(), m.point(v).z());
}

const FollowupOptions& default_options() {
  static const FollowupOptions o;
  return o;
}

//! ROC AUC of a property over the eroded bones' vertices; truth = within a carved (not healing) ball.
double auc(const WristPhantom& ph, const FollowupResult& r, const char* property) {
  std::vector<double> s;
  std::vector<bool> t;
  for (const auto& b : r.bones) {
    std::vector<const osteomap::WristErosionSite*> balls;
    for (int i : ph.bone(b.label).sites)
      if (!ph.sites[std::size_t(i)].healing) balls.push_back(&ph.sites[std::size_t(i)]);
    if (balls.empty()) continue;
    const Mesh& m = *b.followup;
    const auto p = m.property_map<VertexIndex, float>(property).first;
    for (VertexIndex v : m.vertices()) {
      bool in = false;
      for (const auto* site : balls)
        in = in || (pos(m, v) - site->ball_centre_mm()).norm() <= site->radius_mm;
      s.push_back(p[v]);
      t.push_back(in);
    }
  }
  return osteomap::roc_auc(s, t);
}

//! Every carved site has a reported site whose centroid lies within its radius + 1 mm of the ball centre;
//! no site on a bone without erosion (the healing site's bone included).
void check_sites(const WristPhantom& ph, const FollowupResult& r, const char* what) {
  int carved = 0, found = 0;
  for (const auto& b : r.bones) {
    REQUIRE(b.status == osteomap::BoneStatus::Ok);
    const auto& tb = ph.bone(b.label);
    int erosions = 0;
    for (int i : tb.sites) {
      const auto& site = ph.sites[std::size_t(i)];
      if (site.healing) continue;
      ++erosions;
      ++carved;
      bool hit = false;
      for (const auto& rs : b.sites)
        hit = hit || (rs.centroid_mm - site.ball_centre_mm()).norm() <= site.radius_mm + 1;
      INFO(what << ", " << tb.name << ": site " << i << " (r " << site.radius_mm << ", depth "
                << site.depth_mm << " mm); threshold " << b.site_peak_threshold << ", " << b.sites.size()
                << " sites reported");
      CHECK(hit);
      found += hit ? 1 : 0;
    }
    if (erosions == 0) {
      INFO(what << ", " << tb.name << " (no erosion): peak threshold " << b.site_peak_threshold
                << ", max evidence " << b.max_evidence << ", largest site "
                << (b.sites.empty() ? 0.0 : b.sites.front().area_mm2) << " mm2");
      CHECK(b.sites.empty());
    }
  }
  CHECK(found == carved);
}

}  // namespace

TEST_CASE("follow-up evidence: loss_evidence and robust_noise follow their definitions",
          "[followup][evidence]") {
  auto phi = [](double x) { return 0.5 * (1.0 + std::erf(x / std::sqrt(2.0))); };
  for (double zg : {-4.0, -1.0, 0.0, 0.7, 2.0, 9.0})
    for (double zt : {-3.0, 0.0, 1.5, 40.0}) {
      const double want = std::max(0.0, zg) + phi(zg - 1.0) * std::max(0.0, zt);
      CHECK(osteomap::loss_evidence(zg, zt, 1.0) == Approx(want).epsilon(1e-12).margin(1e-12));
    }
  CHECK(osteomap::loss_evidence(3.0, NAN) == 3.0);  // no texture: the geometry alone
  CHECK(std::isnan(osteomap::loss_evidence(NAN, 2.0)));
  // A texture change where bone was gained (healing) barely counts: Φ(−5) ≈ 3e-7.
  CHECK(osteomap::loss_evidence(-4.0, 100.0, 1.0) < 1e-4);

  std::mt19937 rng(7);
  std::normal_distribution<double> g(0.3, 2.0);
  for (int n : {9, 10, 1001}) {
    std::vector<double> v;
    for (int i = 0; i < n; ++i) v.push_back(g(rng));
    std::vector<double> with_nan = v;
    with_nan.push_back(NAN);
    auto sorted_median = [](std::vector<double> a) {
      std::sort(a.begin(), a.end());
      return a.size() % 2 ? a[a.size() / 2] : 0.5 * (a[a.size() / 2 - 1] + a[a.size() / 2]);
    };
    const double med = sorted_median(v);
    std::vector<double> dev;
    for (double x : v) dev.push_back(std::abs(x - med));
    const auto r = osteomap::robust_noise(with_nan);
    CHECK(r.vertices == n);
    CHECK(r.median == Approx(med).epsilon(1e-14));
    CHECK(r.sigma == Approx(1.4826 * sorted_median(dev)).epsilon(1e-14));
    CHECK(osteomap::robust_noise(v, 1e3).sigma == 1e3);  // the floor
  }
  CHECK_THROWS_AS(osteomap::robust_noise({NAN, NAN}), osteomap::InvalidInput);
}

TEST_CASE("follow-up evidence: the texture change carries the erosions whatever the contrast",
          "[followup][evidence]") {
  // The same phantom with both exams' grey levels inverted (x ↦ 1 − x: dark cortex and pannus become bright,
  // bright marrow dark, as between T1 and a fat-suppressed sequence): the paper's signed difference flips,
  // the profile change does not.
  const WristPhantom ph = osteomap::make_wrist_phantom();
  WristPhantom inv = ph;
  for (auto* img : {&inv.baseline_image, &inv.followup_image})
    for (float& x : img->data) x = 1.0f - x;
  FollowupOptions o;
  o.only = {2, 3, 7, 8, 12};  // lunate (healing), triquetrum (clean), capitate and hamate and mc2 (eroded)
  const FollowupResult a = osteomap::analyse_followup(ph.baseline_image, ph.baseline_labels,
                                                      ph.followup_image, ph.followup_labels, o);
  const FollowupResult b = osteomap::analyse_followup(inv.baseline_image, inv.baseline_labels,
                                                      inv.followup_image, inv.followup_labels, o);
  const double tex = auc(ph, a, osteomap::prop::tex_change), tex_inv = auc(ph, b, osteomap::prop::tex_change);
  const double diff = auc(ph, a, osteomap::prop::tex_diff), diff_inv = auc(ph, b, osteomap::prop::tex_diff);
  const double ev = auc(ph, a, osteomap::prop::followup_evidence),
               ev_inv = auc(ph, b, osteomap::prop::followup_evidence);
  const double geom = auc(ph, a, osteomap::prop::geom_z);
  INFO("AUC texture change " << tex << " / inverted " << tex_inv << "; signed difference " << diff << " / "
                             << diff_inv << "; evidence " << ev << " / " << ev_inv << "; geometry " << geom);
  CHECK(tex >= 0.9);
  CHECK(std::abs(tex - tex_inv) < 0.01);
  CHECK(diff >= 0.7);
  CHECK(diff_inv <= 0.3);  // the sign of the paper's texture cue is the contrast's, not the erosion's
  CHECK(ev >= 0.95);
  CHECK(ev_inv >= 0.95);
  check_sites(ph, a, "T1");
  check_sites(ph, b, "inverted");
}

TEST_CASE("follow-up evidence: the external texture term is the mean of the two texture z's",
          "[followup][evidence]") {
  const WristPhantom ph = osteomap::make_wrist_phantom();
  FollowupOptions o;  // the default: evidence_external_texture
  o.only = {2, 3, 7, 8, 12};
  const FollowupResult r = osteomap::analyse_followup(ph.baseline_image, ph.baseline_labels,
                                                      ph.followup_image, ph.followup_labels, o);
  auto pos0 = [](float z) { return std::isfinite(z) ? std::max(0.0, double(z)) : 0.0; };
  for (const auto& b : r.bones) {
    REQUIRE(b.status == osteomap::BoneStatus::Ok);
    const Mesh& m = *b.followup;
    const auto zg = m.property_map<VertexIndex, float>(osteomap::prop::geom_z).first;
    const auto zt = m.property_map<VertexIndex, float>(osteomap::prop::tex_change_z).first;
    const auto [za, has_za] = m.property_map<VertexIndex, float>(osteomap::prop::tex_external_z);
    const auto td = m.property_map<VertexIndex, float>(osteomap::prop::tex_diff).first;
    const auto ev = m.property_map<VertexIndex, float>(osteomap::prop::followup_evidence).first;
    REQUIRE(has_za);
    REQUIRE(b.external_noise.sigma > 0);
    for (VertexIndex v : m.vertices()) {
      if (std::isfinite(td[v]))
        REQUIRE(double(za[v]) ==
                Approx((std::abs(double(td[v])) - b.external_noise.median) / b.external_noise.sigma)
                    .epsilon(1e-5)
                    .margin(1e-4));
      const double want =
          osteomap::loss_evidence(double(zg[v]), 0.5 * (pos0(zt[v]) + pos0(za[v])), o.evidence_gate_z);
      REQUIRE(double(ev[v]) == Approx(want).epsilon(1e-5).margin(1e-4));
    }
  }
  check_sites(ph, r, "external texture term");
  // Off: the texture change's z alone, no such property.
  FollowupOptions d;
  d.only = {8};
  d.evidence_external_texture = false;
  const FollowupResult r0 = osteomap::analyse_followup(ph.baseline_image, ph.baseline_labels,
                                                       ph.followup_image, ph.followup_labels, d);
  CHECK_FALSE(
      r0.bones.at(0).followup->property_map<VertexIndex, float>(osteomap::prop::tex_external_z).second);
}

TEST_CASE("follow-up sites: every carved site, none on a clean bone, over phantom seeds",
          "[followup][evidence][slow]") {
  // Seed 4: the lowest AUC of seeds 1-10; seed 8: the largest noise peak relative to its bone's noise tail
  // (bench/README, site rule calibration). Seed 1 is checked above (on 5 bones, both contrasts).
  for (std::uint64_t seed : {4u, 8u}) {
    osteomap::WristPhantomOptions po;
    po.seed = seed;
    const WristPhantom ph = osteomap::make_wrist_phantom(po);
    const FollowupResult r = osteomap::analyse_followup(
        ph.baseline_image, ph.baseline_labels, ph.followup_image, ph.followup_labels, default_options());
    REQUIRE(r.bones.size() == 15);
    check_sites(ph, r, ("seed " + std::to_string(seed)).c_str());
  }
}

TEST_CASE("follow-up sites: the paper's product rule stays available, and bad options are refused",
          "[followup][evidence]") {
  const WristPhantom ph = osteomap::make_wrist_phantom();
  FollowupOptions o;
  o.only = {7};
  o.site_score = osteomap::SiteScore::Product;
  const FollowupResult r = osteomap::analyse_followup(ph.baseline_image, ph.baseline_labels,
                                                      ph.followup_image, ph.followup_labels, o);
  REQUIRE(r.bones.size() == 1);
  const Mesh& m = *r.bones[0].followup;
  const auto pr = m.property_map<VertexIndex, float>(osteomap::prop::followup_product).first;
  const auto site = m.property_map<VertexIndex, int>(osteomap::prop::followup_site).first;
  int in_sites = 0;
  for (VertexIndex v : m.vertices())
    if (site[v] > 0) {
      ++in_sites;
      CHECK(pr[v] >= o.site_threshold);  // the product rule's patches
    }
  CHECK(in_sites > 0);
  CHECK(std::string(osteomap::to_string(osteomap::SiteScore::Evidence)) == "evidence");
  CHECK(std::string(osteomap::to_string(osteomap::TextureChange::Profile)) == "profile");
  for (auto bad : {&FollowupOptions::site_noise_quantile, &FollowupOptions::min_loss_sigma_mm}) {
    FollowupOptions w = o;
    w.*bad = -1.0;
    CHECK_THROWS_AS(osteomap::analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image,
                                               ph.followup_labels, w),
                    osteomap::InvalidInput);
  }
}

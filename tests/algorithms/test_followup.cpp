// Follow-up pipeline against the wrist phantom's ground truth: per-bone registration error, erosion detection
// (ROC AUC), every carved site found and none on clean bones, the healing site's negative texture change,
// thread independence; and the ROC / RAMRIS helpers against brute force.
#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <vector>

#include "osteomap/algorithms/followup.h"
#include "osteomap/algorithms/wrist_phantom.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/parallel.h"
#include "osteomap/core/property_names.h"
#include "support.h"

using osteomap::FollowupOptions;
using osteomap::FollowupResult;
using osteomap::Mesh;
using osteomap::Vec3;
using osteomap::VertexIndex;
using osteomap::WristPhantom;

namespace {

const WristPhantom& phantom() {
  static const WristPhantom p = osteomap::make_wrist_phantom();
  return p;
}

// Named, not a default argument: GCC 12 warns (falsely) about a temporary FollowupOptions' vectors.
const FollowupOptions& default_options() {
  static const FollowupOptions o;
  return o;
}

const FollowupResult& result() {
  static const FollowupResult r =
      osteomap::analyse_followup(phantom().baseline_image, phantom().baseline_labels,
                                 phantom().followup_image, phantom().followup_labels, default_options());
  return r;
}

Vec3 pos(const Mesh& m, VertexIndex v) {
  return Vec3(m.point(v).x(), m.point(v).y(), m.point(v).z());
}

osteomap::RigidTransform truth_transform(const osteomap::WristPhantomBone& b) {
  osteomap::RigidTransform t;
  t.rotation = b.transform.topLeftCorner<3, 3>();
  t.translation = b.transform.topRightCorner<3, 1>();
  return t;
}

//! Erosion-site truth per follow-up vertex: on the cavity surface of a (non-healing) site, within 0.6 mm.
constexpr double kTruthTolMm = 0.6;
//! Depth below the intact surface from which a vertex on a site counts as eroded in the ROC (about the
//! surface placement error at 0.4 × 0.4 × 0.8 mm voxels); shallower ones (the rim) are not scored.
constexpr double kRimDepthMm = 0.25;

}  // namespace

TEST_CASE("follow-up: ROC AUC equals the pairwise count, RAMRIS steps", "[followup]") {
  std::mt19937 rng(3);
  std::vector<double> s;
  std::vector<bool> t;
  for (int i = 0; i < 300; ++i) {
    t.push_back(rng() % 3 == 0);
    s.push_back(double(rng() % 20) + (t.back() ? 4.0 : 0.0));  // many ties
  }
  double num = 0, den = 0;
  for (std::size_t i = 0; i < s.size(); ++i)
    for (std::size_t j = 0; j < s.size(); ++j)
      if (t[i] && !t[j]) {
        den += 1;
        num += s[i] > s[j] ? 1.0 : s[i] == s[j] ? 0.5 : 0.0;
      }
  CHECK(osteomap::roc_auc(s, t) == Approx(num / den).epsilon(1e-12));
  CHECK(osteomap::roc_auc({1, 2, 3, 4}, {false, false, true, true}) == 1.0);
  CHECK(osteomap::roc_auc({1, 2, 3, 4}, {true, true, false, false}) == 0.0);
  CHECK(osteomap::roc_auc({1, 1, NAN}, {true, false, true}) == 0.5);
  CHECK_THROWS_AS(osteomap::roc_auc({1, 2}, {true, true}), osteomap::InvalidInput);
  CHECK(osteomap::ramris_step(0.0) == 0);
  CHECK(osteomap::ramris_step(0.3) == 1);
  CHECK(osteomap::ramris_step(10.0) == 1);
  CHECK(osteomap::ramris_step(10.5) == 2);
  CHECK(osteomap::ramris_step(95.0) == 10);
  CHECK(osteomap::ramris_step(400.0) == 10);
}

TEST_CASE("follow-up: every bone registered within 0.1 mm and 0.2 degree, erosions present",
          "[followup][wrist_followup_shared]") {
  const auto& r = result();
  REQUIRE(r.bones.size() == 15);
  double surface_sum = 0, refined_sum = 0;
  for (const auto& b : r.bones) {
    const auto& truth = phantom().bone(b.label);
    const auto& g = b.registration;
    const double angle = osteomap::rotation_angle_deg(b.transform, truth_transform(truth));
    const auto disp = osteomap::displacement(b.transform, truth_transform(truth), *b.baseline);
    const double surface_angle = osteomap::rotation_angle_deg(g.transform, truth_transform(truth));
    INFO(truth.name << ": " << b.status << "; error " << angle << " deg, rms " << disp.rms_mm << " mm, max "
                    << disp.max_mm << " mm (surface ICP alone " << surface_angle << " deg); rmse "
                    << g.rmse_mm << ", " << g.iterations << " iterations, candidate "
                    << g.candidates.at(std::size_t(g.candidate)).name << "; intensity "
                    << describe_outcome(b.intensity.status, b.intensity.reason) << ", "
                    << b.intensity.iterations << " iterations");
    REQUIRE(b.status == osteomap::BoneStatus::Ok);
    CHECK(g.converged);
    REQUIRE(b.intensity_refined);
    CHECK(b.transform.matrix() == b.intensity.transform.matrix());
    CHECK(angle < 0.2);
    CHECK(disp.max_mm < 0.1);
    CHECK(std::abs(b.centroid_shift_mm - truth.translation_mm) < 0.1);
    surface_sum += surface_angle;
    refined_sum += angle;
  }
  // Surfaces from 0.4 × 0.4 × 0.8 mm masks alone leave 0.1–1° (a face parallel to the slices sits anywhere
  // in its slice); the grey levels bring it to a few hundredths.
  CHECK(refined_sum < 0.25 * surface_sum);
}

TEST_CASE("follow-up: registration on other seeds (seed 3: the district alignment no longer fails)",
          "[followup]") {
  for (std::uint64_t seed : {2u, 3u}) {
    osteomap::WristPhantomOptions po;
    po.seed = seed;
    const WristPhantom ph = osteomap::make_wrist_phantom(po);
    const FollowupResult r = osteomap::analyse_followup(
        ph.baseline_image, ph.baseline_labels, ph.followup_image, ph.followup_labels, default_options());
    REQUIRE(r.bones.size() == 15);
    int within = 0;
    for (const auto& b : r.bones) {
      const auto& truth = ph.bone(b.label);
      const double angle = osteomap::rotation_angle_deg(b.transform, truth_transform(truth));
      const auto disp = osteomap::displacement(b.transform, truth_transform(truth), *b.baseline);
      INFO("seed " << seed << ", " << truth.name << ": " << b.status << ", " << angle << " deg, max "
                   << disp.max_mm << " mm; intensity "
                   << describe_outcome(b.intensity.status, b.intensity.reason));
      REQUIRE(b.status == osteomap::BoneStatus::Ok);
      CHECK(b.intensity_refined);
      CHECK(disp.max_mm < 0.1);
      CHECK(angle < 0.3);  // the smallest bones reach 0.2–0.3° on some seeds (see the closing note)
      within += angle < 0.2 ? 1 : 0;
    }
    CHECK(within >= 14);
  }
}

TEST_CASE("follow-up: erosion detection against the phantom's sites", "[followup][wrist_followup_shared]") {
  const auto& r = result();
  const auto& ph = phantom();
  std::vector<double> product, eps1;
  std::vector<bool> truth;
  for (const auto& b : r.bones) {
    REQUIRE(b.status == osteomap::BoneStatus::Ok);
    const auto& tb = ph.bone(b.label);
    int erosions = 0;
    for (int s : tb.sites) erosions += !ph.sites[std::size_t(s)].healing;
    const Mesh& m = *b.followup;
    const auto pr = m.property_map<VertexIndex, float>(osteomap::prop::followup_product).first;
    const auto e1 = m.property_map<VertexIndex, float>("v:followup_eps_1").first;
    for (VertexIndex v : m.vertices()) {
      // Eroded: on a cavity's surface and where the intact bone was, by more than the surface's placement
      // error; the cavity's rim (on a site, shallower than that) is left out of the ROC.
      const Vec3 p = pos(m, v);
      const bool on_site = ph.site_at(b.label, p, kTruthTolMm) >= 0;
      const bool eroded = on_site && ph.model.intact_bone_sdf(b.label, true, p) < -kRimDepthMm;
      if (on_site && !eroded) continue;
      product.push_back(pr[v]);
      eps1.push_back(e1[v]);
      truth.push_back(eroded);
    }
    // Sites: one per carved erosion, near it; none on a bone without erosion.
    INFO(tb.name << ": " << erosions << " erosions carved, " << b.sites.size() << " sites reported");
    if (erosions == 0) {
      CHECK(b.sites.empty());
      CHECK(b.ramris_estimate == 0);
      continue;
    }
    for (int s : tb.sites) {
      const auto& site = ph.sites[std::size_t(s)];
      if (site.healing) continue;
      bool found = false;
      for (const auto& rs : b.sites)
        if ((rs.centroid_mm - site.centre_mm).norm() < site.radius_mm) {
          found = true;
          INFO("site " << s << ": depth " << site.depth_mm << " mm, cavity " << site.cavity_volume_mm3
                       << " mm3; reported depth " << rs.max_depth_mm << ", volume " << rs.volume_mm3
                       << ", area " << rs.area_mm2);
          CHECK(std::abs(rs.max_depth_mm - site.depth_mm) < 0.5);
          // An estimate: the patch also takes in some of the registration residue around the cavity.
          CHECK(rs.volume_mm3 > 0.5 * site.cavity_volume_mm3);
          CHECK(rs.volume_mm3 < 2.0 * site.cavity_volume_mm3);
        }
      CHECK(found);
    }
    CHECK(b.ramris_estimate >= 1);
  }
  const double auc_product = osteomap::roc_auc(product, truth), auc_eps = osteomap::roc_auc(eps1, truth);
  INFO("AUC product " << auc_product << ", texture + 1 x geometry " << auc_eps);
  // The integrated score texture + ε·geometry separates eroded vertices; the product less so, because where
  // an erosion is shallower than the dark cortex the baseline shows cortex (0.05) and the follow-up pannus
  // (0.15): a negative texture change times a positive geometry change.
  CHECK(auc_eps >= 0.95);
  CHECK(auc_product >= 0.75);
}

TEST_CASE("follow-up: the healing site gives a negative texture change",
          "[followup][wrist_followup_shared]") {
  const auto& ph = phantom();
  const auto healing =
      std::find_if(ph.sites.begin(), ph.sites.end(), [](const auto& s) { return s.healing; });
  REQUIRE(healing != ph.sites.end());
  const int index = int(healing - ph.sites.begin());
  for (const auto& b : result().bones) {
    if (b.label != healing->bone) continue;
    const Mesh& m = *b.followup;
    const auto td = m.property_map<VertexIndex, float>(osteomap::prop::tex_diff).first;
    double sum = 0;
    int n = 0;
    for (VertexIndex v : m.vertices())
      if (ph.site_at(b.label, pos(m, v), kTruthTolMm, true) == index && std::isfinite(td[v]))
        sum += td[v], ++n;
    INFO(n << " vertices on the healing site, mean texture change " << sum / n);
    REQUIRE(n > 10);
    CHECK(sum / n < -0.1);
    CHECK(b.sites.empty());  // healing is not erosion
  }
}

TEST_CASE("follow-up: two bones swapped between the exams fail, and the reason says why",
          "[followup][regression]") {
  // Regression: the scaphoid (2608 mm^3) and the trapezoid (1127 mm^3) swapped in the follow-up mask failed
  // with the registration's technical reason alone. The reason now names the volumes and asks whether the
  // labels are the same bone; the other bones (the district alignment is led by them) are unaffected.
  osteomap::WristPhantomOptions po;
  po.spacing_mm = Vec3(0.6, 0.6, 1.2);
  const WristPhantom ph = osteomap::make_wrist_phantom(po);
  osteomap::LabelVolume swapped = ph.followup_labels;
  for (auto& v : swapped.data) v = v == 1 ? 6 : v == 6 ? 1 : v;
  const FollowupResult r = osteomap::analyse_followup(ph.baseline_image, ph.baseline_labels,
                                                      ph.followup_image, swapped, default_options());
  REQUIRE(r.bones.size() == 15);
  CHECK(r.district_excluded == std::vector<int>{1, 6});
  for (const auto& b : r.bones) {
    INFO("bone " << b.label << ": " << osteomap::to_string(b.status) << " " << b.reason);
    if (b.label == 1 || b.label == 6) {
      CHECK(b.status == osteomap::BoneStatus::Failed);
      CHECK_THAT(b.reason, Catch::Matchers::Contains("are the two labels the same bone?"));
      CHECK_THAT(b.reason,
                 Catch::Matchers::Contains(b.label == 1 ? "at follow-up (x0.43)" : "at follow-up (x2.32)"));
    } else {
      CHECK(b.status == osteomap::BoneStatus::Ok);
    }
  }
  // Two bones, one of them swapped: the swapped one stays out of the district's union, so the capitate
  // still registers (with the scaphoid in the union, both failed).
  FollowupOptions o;
  o.only = {1, 7};
  const FollowupResult two =
      osteomap::analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image, swapped, o);
  REQUIRE(two.bones.size() == 2);
  CHECK(two.district_excluded == std::vector<int>{1});
  INFO("capitate: " << two.bones[1].reason);
  CHECK(two.bones[0].status == osteomap::BoneStatus::Failed);
  CHECK(two.bones[1].status == osteomap::BoneStatus::Ok);
  // The clean phantom excludes no bone.
  CHECK(osteomap::analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image,
                                   ph.followup_labels, o)
            .district_excluded.empty());
}

TEST_CASE("follow-up: one thread gives the same numbers, bad input", "[followup][wrist_followup_shared]") {
  const auto& ph = phantom();
  FollowupOptions o;
  o.only = {2, 7};  // lunate (healing) and capitate (two erosions)
  const FollowupResult two = osteomap::analyse_followup(ph.baseline_image, ph.baseline_labels,
                                                        ph.followup_image, ph.followup_labels, o);
  osteomap::ThreadLimit one(1);
  const FollowupResult r1 = osteomap::analyse_followup(ph.baseline_image, ph.baseline_labels,
                                                       ph.followup_image, ph.followup_labels, o);
  REQUIRE(two.bones.size() == 2);
  for (std::size_t i = 0; i < 2; ++i) {
    CHECK(two.bones[i].registration.transform.matrix() == r1.bones[i].registration.transform.matrix());
    CHECK(two.bones[i].transform.matrix() == r1.bones[i].transform.matrix());
    const auto a =
        two.bones[i].followup->property_map<VertexIndex, float>(osteomap::prop::followup_product).first;
    const auto b =
        r1.bones[i].followup->property_map<VertexIndex, float>(osteomap::prop::followup_product).first;
    bool same = true;
    for (VertexIndex v : two.bones[i].followup->vertices())
      same = same && (a[v] == b[v] || (std::isnan(a[v]) && std::isnan(b[v])));
    CHECK(same);
    CHECK(two.bones[i].sites.size() == r1.bones[i].sites.size());
  }
  osteomap::ImageVolume bright = ph.followup_image;
  bright.data[100] = 3.0f;
  CHECK_THROWS_WITH(
      osteomap::analyse_followup(ph.baseline_image, ph.baseline_labels, bright, ph.followup_labels, o),
      Catch::Matchers::Contains("not [0, 1]"));
  o.only = {99};
  CHECK_THROWS_AS(osteomap::analyse_followup(ph.baseline_image, ph.baseline_labels, ph.followup_image,
                                             ph.followup_labels, o),
                  osteomap::InvalidInput);
}

// The wrist phantom: option checks, determinism, intensities and noise, bone volumes against Steiner's
// formula and Monte-Carlo integration, the follow-up motion against the masks, erosion cavities against the
// spherical-cap volume, healing, site_at, joint spaces, files. All lengths world mm.
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "osteomap/algorithms/wrist_phantom.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/parallel.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/phantom_io.h"
#include "support.h"

using Catch::Matchers::Contains;
using osteomap::Grid;
using osteomap::Index3;
using osteomap::Mat3;
using osteomap::Mat4;
using osteomap::Vec3;
using osteomap::WristErosionSite;
using osteomap::WristIntensity;
using osteomap::WristPhantom;
using osteomap::WristPhantomBone;
using osteomap::WristPhantomModel;
using osteomap::WristPhantomOptions;
using osteomap::WristTissue;
using osteomap::test::TempDir;
namespace io = osteomap::io;

namespace {

constexpr double kPi = 3.14159265358979323846;

WristPhantomOptions coarse(double mm = 0.8) {
  WristPhantomOptions o;
  o.spacing_mm = Vec3::Constant(mm);
  return o;
}

//! The default phantom (0.4 × 0.4 × 0.8 mm, seed 1, 4 erosions + healing), generated once.
const WristPhantom& default_phantom() {
  static const WristPhantom ph = osteomap::make_wrist_phantom();
  return ph;
}

std::int64_t count(const osteomap::LabelVolume& v, int label) {
  return std::count(v.data.begin(), v.data.end(), label);
}

//! x_b = T⁻¹ x_f for a rigid T.
Vec3 to_baseline(const WristPhantomBone& b, const Vec3& p) {
  const Mat3 R = b.transform.topLeftCorner<3, 3>();
  const Vec3 t = b.transform.topRightCorner<3, 1>();
  return R.transpose() * (p - t);
}

//! Index box of the voxels whose centres lie within `pad` mm of the world box [lo, hi] (clipped to the grid).
void index_box(const Grid& g, const Vec3& lo, const Vec3& hi, double pad, Index3& a, Index3& b) {
  const Vec3 il = g.to_index(lo - Vec3::Constant(pad)), ih = g.to_index(hi + Vec3::Constant(pad));
  for (int d = 0; d < 3; ++d) {
    a[std::size_t(d)] = std::max<std::int64_t>(0, std::int64_t(std::floor(std::min(il[d], ih[d]))));
    b[std::size_t(d)] =
        std::min<std::int64_t>(g.dims()[std::size_t(d)], std::int64_t(std::ceil(std::max(il[d], ih[d]))) + 1);
  }
}

//! World box of a bone in the baseline (from its shape).
void bone_box(const WristPhantomBone& b, Vec3& lo, Vec3& hi) {
  const Vec3 ext = b.axes.cwiseAbs() * b.half_extents_mm + Vec3::Constant(b.rounding_mm);
  lo = b.centroid_mm - ext;
  hi = b.centroid_mm + ext;
}

double cap_volume(double r, double d) {
  return kPi * d * d * (3 * r - d) / 3;
}

struct Stats {
  std::int64_t n = 0;
  double sum = 0, sum2 = 0;
  void add(double x) {
    ++n;
    sum += x;
    sum2 += x * x;
  }
  double mean() const { return sum / double(n); }
  double sd() const { return std::sqrt(std::max(0.0, sum2 / double(n) - mean() * mean())); }
};

}  // namespace

TEST_CASE("wrist phantom: options are validated", "[wrist]") {
  auto bad = [](WristPhantomOptions o, const std::string& what) {
    CHECK_THROWS_AS(WristPhantomModel(o), osteomap::InvalidInput);
    CHECK_THROWS_WITH(WristPhantomModel(o), Contains(what));
  };
  WristPhantomOptions o;
  o.spacing_mm = Vec3(0.4, 0.0, 0.8);
  bad(o, "spacing");
  o.spacing_mm = Vec3(0.4, -1.0, 0.8);
  bad(o, "spacing");
  o.spacing_mm = Vec3(std::nan(""), 0.4, 0.8);
  bad(o, "spacing");
  o.spacing_mm = Vec3(0.4, 0.4, std::numeric_limits<double>::infinity());
  bad(o, "spacing");
  o.spacing_mm = Vec3(2.5, 1.0, 1.0);
  bad(o, "spacing");
  o.spacing_mm = Vec3::Constant(0.08);  // over 2^27 voxels
  bad(o, "2^27");
  o = WristPhantomOptions();
  o.noise_sigma = -0.01;
  bad(o, "noise");
  o.noise_sigma = std::nan("");
  bad(o, "noise");
  o.noise_sigma = 0.3;
  bad(o, "noise");
  o = WristPhantomOptions();
  o.erosions = -1;
  bad(o, "erosions");
  o.erosions = osteomap::kWristMaxErosions + 1;
  bad(o, "erosions");
  o = WristPhantomOptions();
  o.max_rotation_deg = 11;
  bad(o, "rotation");
  o = WristPhantomOptions();
  o.max_translation_mm = -0.5;
  bad(o, "translation");
  o = WristPhantomOptions();
  o.supersampling = 0;
  bad(o, "supersampling");
  o.supersampling = 6;
  bad(o, "supersampling");
  const WristPhantomModel m;
  CHECK_THROWS_AS(m.bone(0), osteomap::InvalidInput);
  CHECK_THROWS_AS(m.bone_sdf(16, false, Vec3::Zero()), osteomap::InvalidInput);
  CHECK_THROWS_AS(m.gap_mm(3, 3, false), osteomap::InvalidInput);
  CHECK_THROWS_AS(m.site_at(-2, Vec3::Zero(), 1.0), osteomap::InvalidInput);
  // The limits themselves are fine.
  o = WristPhantomOptions();
  o.spacing_mm = Vec3::Constant(2.0);
  o.noise_sigma = 0.25;
  o.max_rotation_deg = 10;
  o.max_translation_mm = 3;
  CHECK_NOTHROW(WristPhantomModel(o));
}

TEST_CASE("wrist phantom: sites can be placed for every count and seed, as specified", "[wrist]") {
  for (int k = 0; k <= osteomap::kWristMaxErosions; ++k)
    for (std::uint64_t seed = 1; seed <= 12; ++seed)
      for (bool healing : {true, false}) {
        WristPhantomOptions o;
        o.erosions = k;
        o.seed = seed;
        o.healing = healing;
        INFO("erosions " << k << ", seed " << seed << ", healing " << healing);
        const WristPhantomModel m(o);
        REQUIRE(m.sites().size() == std::size_t(k + (healing ? 1 : 0)));
        std::set<int> eroded, touched;
        for (std::size_t i = 0; i < m.sites().size(); ++i) {
          const WristErosionSite& s = m.sites()[i];
          touched.insert(s.bone);
          if (!s.healing) eroded.insert(s.bone);
          CHECK(s.healing == (healing && i + 1 == m.sites().size()));
          if (!s.healing) {
            CHECK(s.radius_mm >= 2.0);
            CHECK(s.radius_mm <= 3.5);
            CHECK(s.depth_mm >= 1.5);
            CHECK(s.depth_mm <= 3.0);
            CHECK(s.baseline_depth_mm == 0.0);
          }
        }
        const std::size_t expected_bones = k <= 2 ? std::size_t(k) : std::size_t(2 + (k - 1) / 2);
        CHECK(eroded.size() == expected_bones);                   // ≥ 2 bones as soon as there are 2 sites
        if (healing) CHECK(touched.size() == eroded.size() + 1);  // the healing site has a bone of its own
        CHECK(osteomap::kWristBoneCount - int(touched.size()) >= 3);  // at least 3 clean bones
      }
}

TEST_CASE("wrist phantom: bones, names, grid and tissues", "[wrist]") {
  const WristPhantomModel m;
  const Grid& g = m.grid();
  REQUIRE(m.bones().size() == 15);
  const char* names[] = {"scaphoid",  "lunate",   "triquetrum", "pisiform", "trapezium",
                         "trapezoid", "capitate", "hamate",     "radius",   "ulna",
                         "mc1",       "mc2",      "mc3",        "mc4",      "mc5"};
  for (int l = 1; l <= 15; ++l) {
    const WristPhantomBone& b = m.bone(l);
    CHECK(b.label == l);
    CHECK(b.name == names[l - 1]);
    CHECK(osteomap::label_name(l, osteomap::LabelConvention::Wrist) == std::string(names[l - 1]));
    // Steiner's formula for the rounded box.
    const Vec3 e = b.half_extents_mm;
    const double r = b.rounding_mm;
    CHECK(b.volume_mm3 == Approx(8 * e.prod() + 8 * r * (e.x() * e.y() + e.y() * e.z() + e.z() * e.x()) +
                                 2 * kPi * r * r * e.sum() + 4.0 / 3.0 * kPi * r * r * r));
    CHECK(b.volume_mm3 > 400);    // pisiform-sized at least
    CHECK(b.volume_mm3 < 25000);  // distal radius at most
    // Tissues along the bone's local z axis: marrow at the centroid, cortex 0.4 mm under the surface.
    const Vec3 z = b.axes.col(2);
    const double half = e.z() + r;
    CHECK(m.evaluate(b.centroid_mm, false).tissue == WristTissue::Marrow);
    CHECK(m.evaluate(b.centroid_mm, false).label == l);
    CHECK(m.evaluate(b.centroid_mm + z * (half - 0.4), false).tissue == WristTissue::Cortex);
    CHECK(m.evaluate(b.centroid_mm + z * (half - 1.2), false).tissue == WristTissue::Marrow);
    CHECK(m.intact_bone_sdf(l, false, b.centroid_mm + z * half) == Approx(0.0).margin(1e-12));
    CHECK(m.intact_bone_sdf(l, true, b.followup_centroid_mm) == Approx(-std::min({e.x(), e.y(), e.z()}) - r));
  }
  CHECK(osteomap::parse_label_convention("wrist") == osteomap::LabelConvention::Wrist);
  CHECK_FALSE(osteomap::is_vertebra(2, osteomap::LabelConvention::Wrist));
  CHECK_FALSE(osteomap::label_name(16, osteomap::LabelConvention::Wrist).has_value());
  // Axis-aligned RAS grid of the default spacing, a few million voxels.
  CHECK(g.linear().isApprox(Vec3(0.4, 0.4, 0.8).asDiagonal().toDenseMatrix()));
  CHECK(g.size() < 5'000'000);
  CHECK(g.size() > 1'000'000);
  // Air in the grid's corners, soft tissue by the bones, fat under the outline, joint space between the
  // lunate and the capitate.
  CHECK(m.evaluate(g.to_world(0, 0, 0), false).tissue == WristTissue::Air);
  CHECK(m.evaluate(g.to_world(g.nx() - 1, g.ny() - 1, g.nz() - 1), true).tissue == WristTissue::Air);
  const auto& L = m.layout();
  const Vec3 edge(L.outline_centre_mm.x(), L.outline_centre_mm.y() - L.outline_half_mm[1], 0.0);
  CHECK(m.evaluate(edge + Vec3(0, 1.5, 0), false).tissue == WristTissue::Fat);
  CHECK(m.evaluate(edge + Vec3(0, 4.0, 0), false).tissue == WristTissue::SoftTissue);
  CHECK(m.evaluate(edge - Vec3(0, 0.5, 0), false).tissue == WristTissue::Air);
  CHECK(m.evaluate(edge + Vec3(0, 1.5, 0), false).intensity == WristIntensity::fat);
  const WristPhantomBone& lun = m.bone(2);
  const WristPhantomBone& cap = m.bone(7);
  int joint = 0, gap_points = 0;
  for (int s = 0; s <= 2000; ++s) {
    const Vec3 p = lun.centroid_mm + (cap.centroid_mm - lun.centroid_mm) * (s / 2000.0);
    const double a = m.intact_bone_sdf(2, false, p), b = m.intact_bone_sdf(7, false, p);
    if (a <= 0 || b <= 0) continue;
    ++gap_points;
    CHECK(a + b >= osteomap::kWristMinGapMm);
    if (a + b < osteomap::kWristJointWidthMm) joint += m.evaluate(p, false).tissue == WristTissue::Joint;
  }
  CHECK(gap_points > 10);
  CHECK(joint == gap_points);  // the radiocarpal-midcarpal joint space is narrower than the joint width
}

TEST_CASE("wrist phantom: the same seed gives identical bytes for any thread count", "[wrist]") {
  WristPhantomOptions o = coarse(0.8);
  o.seed = 7;
  WristPhantom a, b;
  {
    osteomap::ThreadLimit one(1);
    a = osteomap::make_wrist_phantom(o);
  }
  {
    osteomap::ThreadLimit two(2);
    b = osteomap::make_wrist_phantom(o);
  }
  const WristPhantom c = osteomap::make_wrist_phantom(o);
  // (Whole-array comparisons are parenthesised so that Catch does not print millions of values.)
  CHECK((a.baseline_image.data == b.baseline_image.data));
  CHECK((a.followup_image.data == b.followup_image.data));
  CHECK((a.baseline_labels.data == b.baseline_labels.data));
  CHECK((a.followup_labels.data == b.followup_labels.data));
  CHECK((a.eroded_truth.data == b.eroded_truth.data));
  CHECK((a.healed_truth.data == b.healed_truth.data));
  CHECK((a.followup_image.data == c.followup_image.data));
  for (std::size_t i = 0; i < a.bones.size(); ++i) CHECK(a.bones[i].transform == c.bones[i].transform);
  // Another seed: other motions, sites and noise; the baseline geometry is fixed.
  o.seed = 8;
  const WristPhantom d = osteomap::make_wrist_phantom(o);
  CHECK((d.baseline_labels.data != a.baseline_labels.data));  // the healing site's baseline cavity moved
  CHECK((d.followup_labels.data != a.followup_labels.data));
  int moved_differently = 0;
  for (std::size_t i = 0; i < a.bones.size(); ++i)
    moved_differently += !a.bones[i].transform.isApprox(d.bones[i].transform);
  CHECK(moved_differently == 15);
  std::int64_t differ = 0;
  for (std::size_t i = 0; i < a.followup_image.data.size(); ++i)
    differ += a.followup_image.data[i] != d.followup_image.data[i];
  CHECK(differ > std::int64_t(a.followup_image.data.size() * 9 / 10));
  // Spacing changes the sampling, not the phantom.
  const WristPhantomModel fine;
  o.seed = 1;
  const WristPhantomModel coarse_model(o);
  for (std::size_t i = 0; i < 15; ++i) CHECK(fine.bones()[i].transform == coarse_model.bones()[i].transform);
  REQUIRE(fine.sites().size() == coarse_model.sites().size());
  for (std::size_t i = 0; i < fine.sites().size(); ++i)
    CHECK(fine.sites()[i].centre_mm == coarse_model.sites()[i].centre_mm);
}

TEST_CASE("wrist phantom: intensities in [0, 1], tissue means and noise models",
          "[wrist][wrist_phantom_shared]") {
  const WristPhantom& ph = default_phantom();
  const double sigma = ph.options.noise_sigma;
  REQUIRE(sigma == 0.02);
  for (const auto* img : {&ph.baseline_image, &ph.followup_image}) {
    const auto [lo, hi] = std::minmax_element(img->data.begin(), img->data.end());
    CHECK(*lo >= 0.0f);
    CHECK(*hi <= 1.0f);
    CHECK(*hi > 0.9f);  // fat + noise reaches the top
  }
  // Air in the corner columns of the grid: Rician, mean σ√(π/2), sd σ√(2 − π/2).
  const Grid& g = ph.baseline_image.grid;
  Stats air;
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < 3; ++j)
      for (std::int64_t i = 0; i < 3; ++i) air.add(ph.followup_image.at(i, j, k));
  REQUIRE(air.n > 1000);
  INFO("air: mean " << air.mean() << " sd " << air.sd() << " over " << air.n);
  CHECK(std::abs(air.mean() - sigma * std::sqrt(kPi / 2)) < 5 * sigma / std::sqrt(double(air.n)));
  CHECK(std::abs(air.sd() - sigma * std::sqrt(2 - kPi / 2)) < 0.1 * sigma);
  // Marrow deep inside each bone (every sub-sample of the voxel in marrow): 0.85 + Rician bias σ²/(2·0.85).
  Stats marrow;
  const Vec3 reach = g.spacing() / 2;
  for (std::int64_t idx = 0; idx < g.size(); idx += 7) {
    const int l = ph.baseline_labels.data[std::size_t(idx)];
    if (l == 0) continue;
    const Index3 ijk = g.index3(idx);
    const Vec3 p = g.to_world(ijk[0], ijk[1], ijk[2]);
    if (ph.bone_sdf(l, false, p) < -(osteomap::kWristCorticalMm + reach.norm() + 0.01))
      marrow.add(ph.baseline_image.data[std::size_t(idx)]);
  }
  REQUIRE(marrow.n > 5000);
  INFO("marrow: mean " << marrow.mean() << " sd " << marrow.sd() << " over " << marrow.n);
  CHECK(std::abs(marrow.mean() - (0.85 + sigma * sigma / 1.7)) < 5 * sigma / std::sqrt(double(marrow.n)));
  CHECK(std::abs(marrow.sd() - sigma) < 0.1 * sigma);
  // Gaussian noise clamped at 0: half of the air is exactly 0, its mean is σ/√(2π).
  WristPhantomOptions o = coarse(1.0);
  o.noise_model = osteomap::WristNoiseModel::Gaussian;
  o.noise_sigma = 0.05;
  const WristPhantom gauss = osteomap::make_wrist_phantom(o);
  Stats gair;
  std::int64_t zeros = 0;
  const Grid& gg = gauss.baseline_image.grid;
  for (std::int64_t k = 0; k < gg.nz(); ++k)
    for (std::int64_t j = 0; j < 1; ++j)  // the first row: ≥ 1.5 mm outside the outline
      for (std::int64_t i = 0; i < gg.nx(); ++i) {
        const float v = gauss.baseline_image.at(i, j, k);
        gair.add(v);
        zeros += v == 0.0f;
      }
  REQUIRE(gair.n > 5000);
  INFO("gaussian air: mean " << gair.mean() << ", zeros " << zeros << " of " << gair.n);
  CHECK(std::abs(double(zeros) / double(gair.n) - 0.5) < 0.03);
  CHECK(std::abs(gair.mean() - 0.05 / std::sqrt(2 * kPi)) < 5 * 0.05 / std::sqrt(double(gair.n)));
  // Without noise every voxel away from boundaries holds exactly its tissue's value.
  o.noise_sigma = 0;
  const WristPhantom clean = osteomap::make_wrist_phantom(o);
  const std::set<float> levels = {float(WristIntensity::air),         float(WristIntensity::fat),
                                  float(WristIntensity::soft_tissue), float(WristIntensity::joint),
                                  float(WristIntensity::cortex),      float(WristIntensity::marrow),
                                  float(WristIntensity::pannus)};
  std::int64_t exact = 0;
  for (float v : clean.followup_image.data) exact += levels.count(v);
  CHECK(exact > std::int64_t(clean.followup_image.data.size() * 8 / 10));  // partial volume on the rest
}

TEST_CASE("wrist phantom: bone voxel volumes match the analytic volumes", "[wrist][wrist_phantom_shared]") {
  const WristPhantom& ph = default_phantom();
  const Grid& g = ph.baseline_labels.grid;
  const double vv = g.voxel_volume();
  for (const WristPhantomBone& b : ph.bones) {
    const double vb = double(count(ph.baseline_labels, b.label)) * vv;
    const double vf = double(count(ph.followup_labels, b.label)) * vv;
    INFO(b.name << ": baseline " << vb << " mm3 vs " << b.baseline_volume_mm3 << ", follow-up " << vf
                << " mm3 vs " << b.followup_volume_mm3);
    CHECK(std::abs(vb - b.baseline_volume_mm3) < 0.02 * b.baseline_volume_mm3);
    CHECK(std::abs(vf - b.followup_volume_mm3) < 0.02 * b.followup_volume_mm3);
  }
  // Every mask is closed inside the grid: no bone voxel on the grid's faces.
  for (const auto* lab : {&ph.baseline_labels, &ph.followup_labels})
    for (std::int64_t k = 0; k < g.nz(); ++k)
      for (std::int64_t j = 0; j < g.ny(); ++j)
        for (std::int64_t i = 0; i < g.nx(); ++i) {
          const bool border =
              i == 0 || j == 0 || k == 0 || i == g.nx() - 1 || j == g.ny() - 1 || k == g.nz() - 1;
          if (border && lab->at(i, j, k) != 0)
            FAIL("bone voxel on the grid border at " << i << "," << j << "," << k);
        }
  // Steiner's formula against Monte-Carlo integration of the exact SDF (independent of the grid).
  std::mt19937_64 rng(99);
  for (int l : {1, 4, 9, 11}) {
    const WristPhantomBone& b = ph.bone(l);
    Vec3 lo, hi;
    bone_box(b, lo, hi);
    std::uniform_real_distribution<double> ux(lo.x(), hi.x()), uy(lo.y(), hi.y()), uz(lo.z(), hi.z());
    const int n = 200000;
    int in = 0;
    for (int s = 0; s < n; ++s) in += ph.model.intact_bone_sdf(l, false, Vec3(ux(rng), uy(rng), uz(rng))) < 0;
    const double box = (hi - lo).prod();
    const double mc = box * in / n, err = box * std::sqrt(double(in) * (n - in) / n) / n;
    INFO(b.name << ": Monte-Carlo " << mc << " ± " << err << " mm3, formula " << b.volume_mm3);
    CHECK(std::abs(mc - b.volume_mm3) < 4 * err);
  }
}

TEST_CASE("wrist phantom: the follow-up mask is the baseline bone moved by its transform",
          "[wrist][wrist_phantom_shared]") {
  const WristPhantom& ph = default_phantom();
  const Grid& g = ph.followup_labels.grid;
  double mean_translation = 0;
  for (const WristPhantomBone& b : ph.bones) {
    INFO(b.name);
    const Mat3 R = b.transform.topLeftCorner<3, 3>();
    CHECK((R.transpose() * R).isApprox(Mat3::Identity(), 1e-12));
    CHECK(R.determinant() == Approx(1.0));
    CHECK(b.transform.row(3).isApprox(Eigen::RowVector4d(0, 0, 0, 1)));
    const double angle = Eigen::AngleAxisd(R).angle() * 180 / kPi;
    CHECK(angle == Approx(b.rotation_deg).margin(1e-9));
    CHECK(angle <= ph.options.max_rotation_deg + 1e-9);
    CHECK(angle > 0.1);
    const Vec3 moved = (b.transform * b.centroid_mm.homogeneous()).head<3>();
    CHECK((moved - b.followup_centroid_mm).norm() < 1e-9);  // rotation about the centroid
    CHECK((moved - b.centroid_mm).norm() == Approx(b.translation_mm).margin(1e-9));
    CHECK(b.translation_mm <= ph.options.max_translation_mm + 1e-9);
    CHECK(b.translation_mm > 0.1);
    mean_translation += b.translation_mm / 15;
    // Voxel by voxel around the bone: follow-up label == (baseline intact SDF at T⁻¹(p) < 0), away from the
    // cavities, where the label must be 0.
    Vec3 lo, hi;
    bone_box(b, lo, hi);
    Index3 a, z;
    index_box(g, lo, hi, 3.0, a, z);
    std::int64_t inside = 0, mismatch = 0, in_cavity = 0, cavity_labelled = 0;
    for (std::int64_t k = a[2]; k < z[2]; ++k)
      for (std::int64_t j = a[1]; j < z[1]; ++j)
        for (std::int64_t i = a[0]; i < z[0]; ++i) {
          const Vec3 p = g.to_world(i, j, k);
          const double sdf = ph.model.intact_bone_sdf(b.label, false, to_baseline(b, p));
          bool cavity = false;
          for (int s : b.sites) {
            const WristErosionSite& site = ph.sites[std::size_t(s)];
            if ((p - site.ball_centre_mm()).norm() < site.radius_mm) cavity = true;
          }
          const bool labelled = ph.followup_labels.at(i, j, k) == b.label;
          if (cavity && sdf < 0) {
            ++in_cavity;
            cavity_labelled += labelled;
            continue;
          }
          if (std::abs(sdf) < 1e-9) continue;  // a tie at the surface
          inside += sdf < 0;
          mismatch += labelled != (sdf < 0);
        }
    INFO(inside << " voxels inside, " << in_cavity << " in cavities");
    CHECK(inside > 3000);
    CHECK(mismatch == 0);
    CHECK(cavity_labelled == 0);
    CHECK((in_cavity > 0) == !b.sites.empty());
  }
  CHECK(mean_translation > 0.5);
}

TEST_CASE("wrist phantom: eroded voxels are the cavities, each of the spherical-cap volume",
          "[wrist][wrist_phantom_shared]") {
  const WristPhantom& ph = default_phantom();
  const Grid& g = ph.eroded_truth.grid;
  const double vv = g.voxel_volume();
  REQUIRE(ph.sites.size() == 5);
  std::vector<std::int64_t> per_site(ph.sites.size(), 0);
  std::int64_t total = 0, unassigned = 0;
  for (std::int64_t idx = 0; idx < g.size(); ++idx) {
    if (!ph.eroded_truth.data[std::size_t(idx)]) continue;
    ++total;
    const Index3 ijk = g.index3(idx);
    const Vec3 p = g.to_world(ijk[0], ijk[1], ijk[2]);
    int which = -1;
    for (std::size_t s = 0; s < ph.sites.size(); ++s)
      if ((p - ph.sites[s].ball_centre_mm()).norm() < ph.sites[s].radius_mm) which = int(s);
    if (which < 0) {
      ++unassigned;
      continue;
    }
    ++per_site[std::size_t(which)];
    CHECK(ph.followup_labels.data[std::size_t(idx)] == 0);
  }
  CHECK(total > 0);
  CHECK(unassigned == 0);
  std::mt19937_64 rng(5);
  for (std::size_t s = 0; s < ph.sites.size(); ++s) {
    const WristErosionSite& site = ph.sites[s];
    const WristPhantomBone& b = ph.bone(site.bone);
    const double r = site.radius_mm, d = site.depth_mm;
    INFO("site " << s << " on the " << b.name << ": r " << r << " mm, depth " << d << " mm, cap "
                 << cap_volume(r, d) << " mm3, eroded voxels " << per_site[s] << " = " << per_site[s] * vv
                 << " mm3");
    CHECK(site.cavity_volume_mm3 == Approx(cap_volume(r, d)));
    // The construction: the centre on the intact follow-up surface, the normal its outward normal, the ball
    // reaching `depth` below the surface along −n.
    CHECK(std::abs(ph.model.intact_bone_sdf(site.bone, true, site.centre_mm)) < 1e-9);
    Vec3 grad;
    for (int c = 0; c < 3; ++c) {
      const Vec3 h = Vec3::Unit(c) * 1e-5;
      grad[c] = (ph.model.intact_bone_sdf(site.bone, true, site.centre_mm + h) -
                 ph.model.intact_bone_sdf(site.bone, true, site.centre_mm - h)) /
                2e-5;
    }
    CHECK((grad - site.normal).norm() < 1e-6);
    CHECK(ph.bone_sdf(site.bone, true, site.centre_mm - (d - 0.01) * site.normal) > 0);  // in the cavity
    CHECK(ph.bone_sdf(site.bone, true, site.centre_mm - (d + 0.01) * site.normal) < 0);  // bone below it
    // Facing soft tissue: just outside the surface there, and every other bone far away.
    CHECK(ph.model.evaluate(site.centre_mm + 0.5 * site.normal, true).tissue == WristTissue::SoftTissue);
    for (int l = 1; l <= 15; ++l)
      if (l != site.bone)
        CHECK(ph.model.intact_bone_sdf(l, true, site.ball_centre_mm()) >= r + osteomap::kWristJointWidthMm);
    // Monte-Carlo volume of (moved intact baseline bone) ∖ (follow-up bone) in the ball's cube: the cap
    // formula.
    const Vec3 m = site.ball_centre_mm();
    std::uniform_real_distribution<double> u(-r, r);
    const int n = 100000;
    int in = 0;
    for (int k = 0; k < n; ++k) {
      const Vec3 p = m + Vec3(u(rng), u(rng), u(rng));
      const bool base = ph.bone_sdf(site.bone, false, to_baseline(b, p)) < 0;
      in += base && ph.bone_sdf(site.bone, true, p) >= 0;
    }
    const double cube = 8 * r * r * r;
    const double mc = cube * in / n, err = cube * std::sqrt(double(in) * (n - in) / n) / n;
    INFO("Monte-Carlo cavity " << mc << " ± " << err << " mm3");
    if (site.healing) {
      CHECK(per_site[s] == 0);  // healing: nothing eroded there
      CHECK(in == 0);
      continue;
    }
    CHECK(std::abs(mc - site.cavity_volume_mm3) < 4 * err);
    CHECK(std::abs(double(per_site[s]) * vv - site.cavity_volume_mm3) < 0.12 * site.cavity_volume_mm3);
    // Pannus fills the cavity: the mean of the voxels wholly inside it.
    Stats pannus;
    const double reach = (g.spacing() / 2).norm();
    for (std::int64_t idx = 0; idx < g.size(); ++idx) {
      if (!ph.eroded_truth.data[std::size_t(idx)]) continue;
      const Index3 ijk = g.index3(idx);
      const Vec3 p = g.to_world(ijk[0], ijk[1], ijk[2]);
      if ((p - m).norm() < r - reach && ph.model.intact_bone_sdf(site.bone, true, p) < -reach)
        pannus.add(ph.followup_image.data[std::size_t(idx)]);
    }
    if (pannus.n > 0)
      CHECK(std::abs(pannus.mean() - WristIntensity::pannus) < 0.02 + 5 * 0.02 / std::sqrt(double(pannus.n)));
  }
}

TEST_CASE("wrist phantom: bones without a site are untouched", "[wrist][wrist_phantom_shared]") {
  const WristPhantom& ph = default_phantom();
  const double vv = ph.baseline_labels.grid.voxel_volume();
  std::set<int> with_site;
  for (const WristErosionSite& s : ph.sites) with_site.insert(s.bone);
  CHECK(with_site.size() == 4);  // 4 erosions on 3 bones + the healing bone
  int clean = 0;
  for (const WristPhantomBone& b : ph.bones) {
    std::vector<int> listed;
    for (std::size_t s = 0; s < ph.sites.size(); ++s)
      if (ph.sites[s].bone == b.label) listed.push_back(int(s));
    CHECK(b.sites == listed);
    if (!b.sites.empty()) continue;
    ++clean;
    INFO(b.name);
    CHECK(b.followup_volume_mm3 == b.volume_mm3);
    CHECK(b.baseline_volume_mm3 == b.volume_mm3);
    const double nb = double(count(ph.baseline_labels, b.label)),
                 nf = double(count(ph.followup_labels, b.label));
    CHECK(std::abs(nf - nb) * vv < 0.02 * b.volume_mm3);
    // No eroded or healed voxel inside or next to it.
    std::int64_t touched = 0;
    const Grid& g = ph.eroded_truth.grid;
    for (std::int64_t idx = 0; idx < g.size(); ++idx) {
      if (!ph.eroded_truth.data[std::size_t(idx)] && !ph.healed_truth.data[std::size_t(idx)]) continue;
      const Index3 ijk = g.index3(idx);
      touched += ph.model.intact_bone_sdf(b.label, true, g.to_world(ijk[0], ijk[1], ijk[2])) < 1.0;
    }
    CHECK(touched == 0);
    for (std::size_t s = 0; s < ph.sites.size(); ++s)
      CHECK(ph.site_at(b.label, ph.sites[s].centre_mm, 10.0, true) == -1);
  }
  CHECK(clean == 11);
}

TEST_CASE("wrist phantom: the healing site shrinks and loses its pannus", "[wrist][wrist_phantom_shared]") {
  const WristPhantom& ph = default_phantom();
  REQUIRE(!ph.sites.empty());
  const WristErosionSite& h = ph.sites.back();
  REQUIRE(h.healing);
  const int hk = int(ph.sites.size()) - 1;
  const WristPhantomBone& b = ph.bone(h.bone);
  CHECK(b.sites == std::vector<int>{hk});
  CHECK(h.baseline_depth_mm > h.depth_mm);
  CHECK(h.depth_mm == Approx(0.4 * h.baseline_depth_mm));
  CHECK(h.baseline_depth_mm + h.depth_mm <= 2 * h.radius_mm);  // nested caps
  CHECK(h.baseline_cavity_volume_mm3 == Approx(cap_volume(h.radius_mm, h.baseline_depth_mm)));
  CHECK(h.cavity_volume_mm3 < h.baseline_cavity_volume_mm3);
  CHECK(b.baseline_volume_mm3 == Approx(b.volume_mm3 - h.baseline_cavity_volume_mm3));
  CHECK(b.followup_volume_mm3 == Approx(b.volume_mm3 - h.cavity_volume_mm3));
  // The baseline description is the follow-up one moved back.
  CHECK((h.baseline_centre_mm - to_baseline(b, h.centre_mm)).norm() < 1e-9);
  CHECK(std::abs(ph.model.intact_bone_sdf(h.bone, false, h.baseline_centre_mm)) < 1e-9);
  // Cavity voxels in each exam (intact bone, not labelled), and the healed truth.
  const Grid& g = ph.baseline_labels.grid;
  const double vv = g.voxel_volume();
  std::int64_t cav_base = 0, cav_follow = 0, healed = 0;
  Stats base_pannus, follow_soft;
  const double reach = (g.spacing() / 2).norm();
  Vec3 lo, hi;
  bone_box(b, lo, hi);
  Index3 a, z;
  index_box(g, lo, hi, 3.0, a, z);
  for (std::int64_t k = a[2]; k < z[2]; ++k)
    for (std::int64_t j = a[1]; j < z[1]; ++j)
      for (std::int64_t i = a[0]; i < z[0]; ++i) {
        const Vec3 p = g.to_world(i, j, k);
        const double sb = ph.model.intact_bone_sdf(h.bone, false, p),
                     sf = ph.model.intact_bone_sdf(h.bone, true, p);
        if (sb < 0 && ph.baseline_labels.at(i, j, k) == 0) {
          ++cav_base;
          if (sb < -reach && (p - h.baseline_ball_centre_mm()).norm() < h.radius_mm - reach)
            base_pannus.add(ph.baseline_image.at(i, j, k));
        }
        if (sf < 0 && ph.followup_labels.at(i, j, k) == 0) {
          ++cav_follow;
          if (sf < -reach && (p - h.ball_centre_mm()).norm() < h.radius_mm - reach)
            follow_soft.add(ph.followup_image.at(i, j, k));
        }
        healed += ph.healed_truth.at(i, j, k);
      }
  INFO("healing site on the " << b.name << ": r " << h.radius_mm << ", depth " << h.baseline_depth_mm
                              << " -> " << h.depth_mm << " mm; cavity voxels " << cav_base << " -> "
                              << cav_follow << ", healed " << healed << "; caps "
                              << h.baseline_cavity_volume_mm3 << " -> " << h.cavity_volume_mm3 << " mm3");
  CHECK(cav_follow < cav_base);
  CHECK(std::abs(double(cav_base) * vv - h.baseline_cavity_volume_mm3) < 0.12 * h.baseline_cavity_volume_mm3);
  CHECK(std::abs(double(cav_follow) * vv - h.cavity_volume_mm3) < 0.2 * h.cavity_volume_mm3);
  const double regrown = h.baseline_cavity_volume_mm3 - h.cavity_volume_mm3;
  CHECK(std::abs(double(healed) * vv - regrown) < 0.12 * regrown);
  std::int64_t healed_total = std::count(ph.healed_truth.data.begin(), ph.healed_truth.data.end(), 1);
  CHECK(healed_total == healed);  // nowhere else
  // Intensities: pannus in the baseline cavity, soft tissue in what remains of it at follow-up, so
  // baseline − follow-up is negative there.
  REQUIRE(base_pannus.n > 5);
  CHECK(std::abs(base_pannus.mean() - WristIntensity::pannus) <
        0.02 + 5 * 0.02 / std::sqrt(double(base_pannus.n)));
  const Vec3 inside = h.centre_mm - 0.5 * h.depth_mm * h.normal;  // in the follow-up cavity
  const osteomap::WristPoint pf = ph.model.evaluate(inside, true),
                             pb = ph.model.evaluate(to_baseline(b, inside), false);
  CHECK(pf.tissue == WristTissue::SoftTissue);
  CHECK(pf.site == hk);
  CHECK(pf.label == 0);
  CHECK(pb.tissue == WristTissue::Pannus);
  CHECK(pb.site == hk);
  CHECK(pb.intensity - pf.intensity == Approx(WristIntensity::pannus - WristIntensity::soft_tissue));
  if (follow_soft.n > 0) CHECK(std::abs(follow_soft.mean() - WristIntensity::soft_tissue) < 0.03);
  // Between the caps the bone has regrown: bone again at follow-up.
  const Vec3 regrown_point = h.centre_mm - 0.5 * (h.depth_mm + h.baseline_depth_mm) * h.normal;
  CHECK(ph.model.evaluate(regrown_point, true).label == h.bone);
  CHECK(ph.model.evaluate(to_baseline(b, regrown_point), false).label == 0);
  // site_at ignores the healing site unless asked.
  const Vec3 floor = h.centre_mm - h.depth_mm * h.normal;
  CHECK(ph.site_at(h.bone, floor, 0.05) == -1);
  CHECK(ph.site_at(h.bone, floor, 0.05, true) == hk);
}

TEST_CASE("wrist phantom: site_at finds the cavity surface of a vertex", "[wrist][wrist_phantom_shared]") {
  const WristPhantom& ph = default_phantom();
  std::mt19937_64 rng(17);
  std::normal_distribution<double> nd;
  for (std::size_t k = 0; k < ph.sites.size(); ++k) {
    const WristErosionSite& s = ph.sites[k];
    if (s.healing) continue;
    INFO("site " << k);
    const Vec3 m = s.ball_centre_mm();
    const double r = s.radius_mm, h = (s.depth_mm - r) / r;  // cos of the cap's half-angle, from m
    int tested = 0;
    for (int t = 0; t < 2000 && tested < 200; ++t) {
      Vec3 u(nd(rng), nd(rng), nd(rng));
      u.normalize();
      if (u.dot(s.normal) > h) continue;  // outside the cap (above the face)
      const Vec3 p = m + r * u;           // on the cavity surface
      ++tested;
      CHECK(std::abs(ph.bone_sdf(s.bone, true, p)) < 1e-9);  // it is the follow-up bone's surface
      CHECK(ph.site_at(s.bone, p, 0.1) == int(k));
      CHECK(ph.site_at(0, p, 0.1) == int(k));
      CHECK(ph.site_at(s.bone, p + 0.3 * u, 0.2) == -1);
      CHECK(ph.site_at(s.bone, p + 0.3 * u, 0.4) == int(k));
    }
    CHECK(tested == 200);
    // On the face, beyond the rim: not the site.
    const Vec3 tangent = s.normal.unitOrthogonal();
    const double a = std::sqrt(s.depth_mm * (2 * r - s.depth_mm));
    CHECK(ph.site_at(s.bone, s.centre_mm + (a + 0.05) * tangent, 0.1) == int(k));  // by the rim
    CHECK(ph.site_at(s.bone, s.centre_mm + (a + 0.5) * tangent, 0.1) == -1);
    CHECK(ph.site_at(s.bone % 15 + 1, s.centre_mm - s.depth_mm * s.normal, 0.1) == -1);  // another bone
  }
}

TEST_CASE("wrist phantom: joint spaces of at least 1.5 mm in both exams", "[wrist][wrist_phantom_shared]") {
  const WristPhantom& ph = default_phantom();
  int tight = 0;
  double smallest[2] = {1e9, 1e9};
  for (int a = 1; a <= 15; ++a)
    for (int b = a + 1; b <= 15; ++b)
      for (int f = 0; f < 2; ++f) {
        const double gap = ph.model.gap_mm(a, b, f == 1);
        smallest[f] = std::min(smallest[f], gap);
        if (f == 0 && gap < 3.2) ++tight;
      }
  INFO("smallest gap: baseline " << smallest[0] << " mm, follow-up " << smallest[1]
                                 << " mm; pairs closer than 3.2 mm " << tight);
  CHECK(smallest[0] >= 2.0 - 1e-9);
  CHECK(smallest[1] >= osteomap::kWristMinGapMm);
  CHECK(tight >= 18);  // a packed carpus, not bones spread apart
  // The gap between two spheres-like probes: gap_mm is the exact surface distance (checked along the closest
  // direction by bisection of both SDFs on the segment between the centroids, an upper bound).
  const double g_lc = ph.model.gap_mm(2, 7, false);
  const Vec3 c2 = ph.bone(2).centroid_mm, c7 = ph.bone(7).centroid_mm;
  double along = 1e9;
  for (int s = 0; s <= 4000; ++s) {
    const Vec3 p = c2 + (c7 - c2) * (s / 4000.0);
    const double d2 = ph.model.intact_bone_sdf(2, false, p), d7 = ph.model.intact_bone_sdf(7, false, p);
    if (d2 >= 0 && d7 >= 0) along = std::min(along, d2 + d7);
  }
  CHECK(g_lc <= along + 1e-9);
  // In the masks: no two voxels of different bones closer than 1.5 mm (centre to centre).
  for (const auto* lab : {&ph.baseline_labels, &ph.followup_labels}) {
    const Grid& g = lab->grid;
    const Vec3 sp = g.spacing();
    const int ri = int(std::ceil(1.5 / sp[0])), rj = int(std::ceil(1.5 / sp[1])),
              rk = int(std::ceil(1.5 / sp[2]));
    std::vector<std::array<int, 3>> offsets;
    for (int dk = -rk; dk <= rk; ++dk)
      for (int dj = -rj; dj <= rj; ++dj)
        for (int di = -ri; di <= ri; ++di)
          if (Vec3(di * sp[0], dj * sp[1], dk * sp[2]).norm() < 1.5) offsets.push_back({di, dj, dk});
    std::int64_t close = 0, boundary = 0;
    for (std::int64_t k = 0; k < g.nz(); ++k)
      for (std::int64_t j = 0; j < g.ny(); ++j)
        for (std::int64_t i = 0; i < g.nx(); ++i) {
          const int l = lab->at(i, j, k);
          if (l == 0) continue;
          // Only boundary voxels can be near another bone (none lies on the grid's faces, tested above).
          REQUIRE((i > 0 && j > 0 && k > 0 && i < g.nx() - 1 && j < g.ny() - 1 && k < g.nz() - 1));
          if (lab->at(i - 1, j, k) == l && lab->at(i + 1, j, k) == l && lab->at(i, j - 1, k) == l &&
              lab->at(i, j + 1, k) == l && lab->at(i, j, k - 1) == l && lab->at(i, j, k + 1) == l)
            continue;
          ++boundary;
          for (const auto& o : offsets) {
            const std::int64_t a = i + o[0], b = j + o[1], c = k + o[2];
            if (!g.contains(a, b, c)) continue;
            const int m = lab->at(a, b, c);
            close += m != 0 && m != l;
          }
        }
    CHECK(boundary > 10000);
    CHECK(close == 0);
  }
}

TEST_CASE("wrist phantom: evaluate agrees with the sampled masks", "[wrist][wrist_phantom_shared]") {
  const WristPhantom& ph = default_phantom();
  const Grid& g = ph.baseline_labels.grid;
  std::mt19937_64 rng(3);
  std::uniform_int_distribution<std::int64_t> pick(0, g.size() - 1);
  int bone = 0;
  for (int s = 0; s < 20000; ++s) {
    const std::int64_t idx = pick(rng);
    const Index3 ijk = g.index3(idx);
    const Vec3 p = g.to_world(ijk[0], ijk[1], ijk[2]);
    const osteomap::WristPoint b = ph.model.evaluate(p, false), f = ph.model.evaluate(p, true);
    CHECK(b.label == ph.baseline_labels.data[std::size_t(idx)]);
    CHECK(f.label == ph.followup_labels.data[std::size_t(idx)]);
    CHECK((b.sdf_mm < 0) == (b.label != 0));
    if (b.label) CHECK(b.sdf_mm == Approx(ph.bone_sdf(b.label, false, p)));
    bone += b.label != 0;
  }
  CHECK(bone > 500);
}

TEST_CASE("wrist phantom: files are written atomically and read back", "[wrist]") {
  WristPhantomOptions o = coarse(1.0);
  o.seed = 11;
  o.erosions = 3;
  const WristPhantom ph = osteomap::make_wrist_phantom(o);
  TempDir dir("wrist_phantom");
  osteomap::io::write_wrist_phantom(ph, dir.str("out"));
  const std::vector<std::string> files = osteomap::wrist_phantom_files();
  REQUIRE(files.size() == 7);
  for (const std::string& f : files) CHECK(osteomap::test::fs::exists(dir.str("out/" + f)));
  CHECK(std::distance(osteomap::test::fs::directory_iterator(dir.str("out")), {}) ==
        7);  // no temporary files

  io::NiftiInfo info;
  const osteomap::ImageVolume bi = io::read_image(dir.str("out/baseline_image.nii.gz"), &info);
  CHECK(info.datatype_name == "FLOAT32");
  CHECK(bi.grid.same_as(ph.baseline_image.grid, 1e-5));
  CHECK((bi.data == ph.baseline_image.data));
  const osteomap::ImageVolume fi = io::read_image(dir.str("out/followup_image.nii.gz"));
  CHECK((fi.data == ph.followup_image.data));
  const osteomap::LabelVolume bl = io::read_labels(dir.str("out/baseline_labels.nii.gz"), &info);
  CHECK(info.datatype_name == "UINT8");
  CHECK((bl.data == ph.baseline_labels.data));
  const osteomap::LabelVolume fl = io::read_labels(dir.str("out/followup_labels.nii.gz"));
  CHECK((fl.data == ph.followup_labels.data));
  const osteomap::LabelVolume et = io::read_labels(dir.str("out/followup_eroded_truth.nii.gz"));
  REQUIRE(et.data.size() == ph.eroded_truth.data.size());
  CHECK(std::equal(et.data.begin(), et.data.end(), ph.eroded_truth.data.begin()));
  const osteomap::LabelVolume ht = io::read_labels(dir.str("out/followup_healed_truth.nii.gz"));
  REQUIRE(ht.data.size() == ph.healed_truth.data.size());
  CHECK(std::equal(ht.data.begin(), ht.data.end(), ph.healed_truth.data.begin()));
  CHECK(std::count(ht.data.begin(), ht.data.end(), 1) > 0);  // the healing site regrew bone

  std::ifstream jf(dir.str("out/wrist_phantom.json"));
  const nlohmann::json j = nlohmann::json::parse(jf);
  CHECK(j["seed"].get<std::uint64_t>() == 11);
  CHECK(j["options"]["erosions"] == 3);
  CHECK(j["options"]["healing"] == true);
  CHECK(j["options"]["noise_model"] == "rician");
  CHECK_THAT(j["units"].get<std::string>(), Contains("millimetres"));
  REQUIRE(j["bones"].size() == 15);
  for (std::size_t i = 0; i < 15; ++i) {
    const WristPhantomBone& b = ph.bones[i];
    CHECK(j["bones"][i]["name"] == b.name);
    CHECK(j["bones"][i]["label"] == b.label);
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c)
        CHECK(j["bones"][i]["transform"][std::size_t(r)][std::size_t(c)].get<double>() == b.transform(r, c));
    CHECK(j["bones"][i]["volume_mm3"].get<double>() == b.volume_mm3);
  }
  REQUIRE(j["sites"].size() == 4);
  CHECK(j["sites"][3]["healing"] == true);
  for (std::size_t s = 0; s < 4; ++s) {
    CHECK(j["sites"][s]["bone"] == ph.sites[s].bone);
    CHECK(j["sites"][s]["radius_mm"].get<double>() == ph.sites[s].radius_mm);
    CHECK(j["sites"][s]["centre_mm"][0].get<double>() == ph.sites[s].centre_mm.x());
  }
  CHECK(j["intensities"]["pannus"].get<double>() == WristIntensity::pannus);
  CHECK(j["grid"]["dims"][0] == ph.baseline_image.grid.nx());
}

// The wrist phantom: baseline and follow-up MRI-like exams with per-bone rigid motions and erosions.
// See algorithms/include/osteomap/algorithms/wrist_phantom.h for the model; all lengths are world mm.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <stdexcept>

#include "internal/loops.h"
#include "internal/phantom_random.h"
#include "osteomap/algorithms/wrist_phantom.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/labels.h"

namespace osteomap {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr std::int64_t kMaxPhantomVoxels = std::int64_t(1) << 27;
constexpr double kMaxSpacingMm = 2.0;
constexpr double kMaxNoise = 0.25;
constexpr double kMaxRotationDeg = 10.0;
constexpr double kMaxTranslationMm = 3.0;
constexpr double kBaselineMinGapMm = 2.0;  // design invariant of the layout, checked at construction
constexpr double kGapTargetMm = kWristMinGapMm + 0.1;  // what the follow-up motions are scaled to keep
constexpr double kMotionShrink = 0.8;  // factor on both motions of a pair that comes too close
constexpr double kSoftMarginMm = 6.0;  // soft tissue between the bones' extent and the fat layer
constexpr double kAirMarginMm = 1.5;   // air between the outline and the field of view's x/y edges
constexpr double kZMarginMm = 4.0;     // soft tissue beyond the bones along z, to the field of view's ends
constexpr double kOutlineCornerMm = 12.0;
constexpr double kFaceMarginMm = 0.2;      // a site ball's footprint keeps this far inside the flat face
constexpr double kSiteSeparationMm = 1.0;  // between the balls of two sites on one bone
constexpr double kErosionRadius[2] = {2.0, 3.5};
constexpr double kErosionDepth[2] = {1.5, 3.0};
constexpr double kHealingRadius[2] = {2.5, 3.5};
constexpr double kHealingBaselineDepth[2] = {2.2, 3.0};
constexpr double kHealingShrink = 0.4;  // follow-up depth / baseline depth of the healing site
constexpr int kSiteAttempts = 4000;
constexpr double kOedemaRadius[2] = {1.5, 2.5};
constexpr double kOedemaDepthBeyondRadius[2] = {1.0, 2.5};  // centre depth D − r: the ball clears the cortex

const char* const kFiles[] = {
    "baseline_image.nii.gz",  "baseline_labels.nii.gz",       "followup_image.nii.gz",
    "followup_labels.nii.gz", "followup_eroded_truth.nii.gz", "followup_healed_truth.nii.gz",
    "wrist_phantom.json"};

// --------------------------------------------------------------------------------------------- geometry

struct Aabb {
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity());
  Vec3 hi = Vec3::Constant(-std::numeric_limits<double>::infinity());
  //! True when nothing inside the box can have an SDF below `best` at p (p's distance to the box bounds the
  //! SDF of any shape inside it from below when p is outside the box).
  bool cannot_beat(const Vec3& p, double best) const {
    const double d2 = (lo - p).cwiseMax(p - hi).cwiseMax(0.0).squaredNorm();
    if (d2 == 0.0) return false;
    return best <= 0.0 || d2 >= best * best;
  }
  void add(const Aabb& o) {
    lo = lo.cwiseMin(o.lo);
    hi = hi.cwiseMax(o.hi);
  }
  bool overlaps(const Aabb& o, double pad) const {
    return (lo.array() - pad <= o.hi.array()).all() && (o.lo.array() - pad <= hi.array()).all();
  }
};

//! A box of half extents e (≥ 0) dilated by a ball of radius rho, at centre c, local axes = columns of R.
//! Its SDF is exact everywhere.
struct Shape {
  Vec3 c = Vec3::Zero();
  Mat3 R = Mat3::Identity();
  Mat3 Rt = Mat3::Identity();
  Vec3 e = Vec3::Zero();
  double rho = 0.0;
  Aabb box;

  Shape() = default;
  Shape(const Vec3& centre, const Mat3& axes, const Vec3& half, double r)
      : c(centre), R(axes), Rt(axes.transpose()), e(half), rho(r) {
    const Vec3 ext = axes.cwiseAbs() * half + Vec3::Constant(r);
    box.lo = c - ext;
    box.hi = c + ext;
  }
  double sdf(const Vec3& p) const {
    const Vec3 d = (Rt * (p - c)).cwiseAbs() - e;
    return d.cwiseMax(0.0).norm() + std::min(d.maxCoeff(), 0.0) - rho;
  }
  //! Nearest point of the inner box to p.
  Vec3 project_inner(const Vec3& p) const {
    const Vec3 q = (Rt * (p - c)).cwiseMax(-e).cwiseMin(e);
    return c + R * q;
  }
  double volume() const {
    return 8 * e.prod() + 8 * rho * (e.x() * e.y() + e.y() * e.z() + e.z() * e.x()) +
           2 * kPi * rho * rho * e.sum() + 4.0 / 3.0 * kPi * rho * rho * rho;
  }
};

//! Exact distance between the surfaces of two shapes: the distance between their (convex) inner boxes by
//! alternating projections (Cheney & Goldstein 1959; monotone, converges to the distance), minus the radii.
double shape_gap(const Shape& a, const Shape& b) {
  Vec3 x = a.project_inner(b.c);
  Vec3 y = b.project_inner(x);
  double dist = (x - y).norm();
  for (int it = 0; it < 20000 && dist > 0; ++it) {
    x = a.project_inner(y);
    y = b.project_inner(x);
    const double nd = (x - y).norm();
    const bool done = dist - nd < 1e-13;
    dist = nd;
    if (done) break;
  }
  return dist - a.rho - b.rho;
}

double cap_volume(double r, double d) {
  return kPi * d * d * (3 * r - d) / 3.0;
}

//! 2D rounded rectangle in x, y (the wrist outline); exact SDF.
double outline_sdf(const WristPhantomLayout& L, double x, double y) {
  const double rc = L.outline_corner_mm;
  const double qx = std::abs(x - L.outline_centre_mm.x()) - (L.outline_half_mm[0] - rc);
  const double qy = std::abs(y - L.outline_centre_mm.y()) - (L.outline_half_mm[1] - rc);
  const double ox = std::max(qx, 0.0), oy = std::max(qy, 0.0);
  return std::sqrt(ox * ox + oy * oy) + std::min(std::max(qx, qy), 0.0) - rc;
}

// ----------------------------------------------------------------------------------------------- layout

//! One bone of the built-in layout: centre, outer size along the local axes (2(e + ρ)), rounding ρ and the
//! orientation R = Rz(γ)·Ry(β)·Rx(α), angles (α, β, γ) in degrees. Local x ≈ radio-ulnar, y ≈ dorso-palmar,
//! z ≈ proximo-distal (the long axis of the radius, ulna, capitate and metacarpals).
struct BoneDesign {
  WristBone bone;
  Vec3 centre;
  Vec3 size;
  double rounding;
  Vec3 euler_deg;
};

// clang-format off
const BoneDesign kDesign[kWristBoneCount] = {
    {WristBone::Scaphoid,   {20.1,  0.8,   5.4}, {12.0, 12.0, 21.0}, 3.5, {-12.0,  50.0,   0.0}},
    {WristBone::Lunate,     { 0.0,  0.0,   0.0}, {14.0, 17.0, 13.0}, 3.5, {  6.0,   0.0,   5.0}},
    {WristBone::Triquetrum, {-16.6, -0.4, -1.4}, {12.0, 12.0, 11.0}, 3.0, {  0.0, -25.0,  10.0}},
    {WristBone::Pisiform,   {-16.0, 13.3,  2.8}, { 9.0,  9.0, 10.0}, 2.5, { 15.0,   0.0,   0.0}},
    {WristBone::Trapezium,  {34.9,  5.1,  19.9}, {13.0, 14.0, 13.0}, 3.0, {  0.0,  20.0,  15.0}},
    {WristBone::Trapezoid,  {21.0, -2.9,  23.3}, {10.0, 12.0, 11.0}, 2.8, {  8.0,   0.0,  -8.0}},
    {WristBone::Capitate,   { 5.5,  0.2,  20.0}, {14.0, 16.0, 22.0}, 3.5, {  5.0,   5.0,   0.0}},
    {WristBone::Hamate,     {-12.6, 1.0,  18.0}, {12.0, 16.0, 19.0}, 3.0, {  0.0, -10.0,  -6.0}},
    {WristBone::Radius,     { 9.0,  0.0, -24.0}, {34.0, 21.0, 30.0}, 5.0, {  0.0,  -8.0,   0.0}},
    {WristBone::Ulna,       {-19.3, 0.0, -25.0}, {15.0, 15.0, 28.0}, 5.0, {  0.0,   0.0,   0.0}},
    {WristBone::Mc1,        {36.4,  9.4,  39.8}, {13.0, 12.0, 20.0}, 4.0, {-20.0,  30.0,   0.0}},
    {WristBone::Mc2,        {19.4, -1.0,  41.9}, {12.0, 11.0, 20.0}, 3.5, {  0.0,   5.0,   0.0}},
    {WristBone::Mc3,        { 4.0, -1.0,  44.0}, {13.0, 12.0, 20.0}, 3.5, {  0.0,   0.0,   0.0}},
    {WristBone::Mc4,        {-10.3, 0.0,  40.8}, {10.0, 10.0, 20.0}, 3.0, {  0.0,  -5.0,   0.0}},
    {WristBone::Mc5,        {-23.6, 1.0,  37.6}, {10.0, 10.0, 18.0}, 3.0, {  0.0, -15.0,   0.0}},
};
// clang-format on

Mat3 euler(const Vec3& deg) {
  const Vec3 a = deg * (kPi / 180.0);
  return (Eigen::AngleAxisd(a.z(), Vec3::UnitZ()) * Eigen::AngleAxisd(a.y(), Vec3::UnitY()) *
          Eigen::AngleAxisd(a.x(), Vec3::UnitX()))
      .toRotationMatrix();
}

//! The proximal end of the radius and ulna and the distal end of the metacarpal bases stand for where the
//! field of view cuts a long bone: no erosion there.
bool cut_end(int label, int axis, int sign) {
  if (axis != 2) return false;
  if (label == int(WristBone::Radius) || label == int(WristBone::Ulna)) return sign < 0;
  return label >= int(WristBone::Mc1) && sign > 0;
}

std::vector<Shape> baseline_shapes() {
  std::vector<Shape> s;
  for (const BoneDesign& d : kDesign)
    s.emplace_back(d.centre, euler(d.euler_deg), 0.5 * d.size - Vec3::Constant(d.rounding), d.rounding);
  return s;
}

WristPhantomLayout make_layout() {
  WristPhantomLayout L;
  Aabb all;
  for (const Shape& s : baseline_shapes()) all.add(s.box);
  const Vec3 mid = 0.5 * (all.lo + all.hi);
  L.outline_centre_mm = Vec3(mid.x(), mid.y(), 0.0);
  L.outline_half_mm = {0.5 * (all.hi.x() - all.lo.x()) + kSoftMarginMm + kWristFatMm,
                       0.5 * (all.hi.y() - all.lo.y()) + kSoftMarginMm + kWristFatMm};
  L.outline_corner_mm = kOutlineCornerMm;
  L.fat_mm = kWristFatMm;
  L.fov_mm[0] = Vec3(mid.x() - L.outline_half_mm[0] - kAirMarginMm,
                     mid.y() - L.outline_half_mm[1] - kAirMarginMm, all.lo.z() - kZMarginMm);
  L.fov_mm[1] = Vec3(mid.x() + L.outline_half_mm[0] + kAirMarginMm,
                     mid.y() + L.outline_half_mm[1] + kAirMarginMm, all.hi.z() + kZMarginMm);
  return L;
}

const WristPhantomLayout& layout_constant() {
  static const WristPhantomLayout L = make_layout();
  return L;
}

// ------------------------------------------------------------------------------------------------ random

using internal::splitmix64;
using Rng = internal::PhantomRng;

// Stream tags (splitmix64 of the seed is xor-ed with them).
constexpr std::uint64_t kMotionStream = 0x6D6F74696F6E2121ull;  // "motion!!"
constexpr std::uint64_t kSiteStream = 0x7369746573212121ull;    // "sites!!!"
constexpr std::uint64_t kOedemaStream = 0x6F6564656D612121ull;  // "oedema!!"

std::string num(double v) {
  return internal::format_number(v, "%.6g");
}

void check_options(const WristPhantomOptions& o) {
  for (int d = 0; d < 3; ++d)
    if (!std::isfinite(o.spacing_mm[d]) || !(o.spacing_mm[d] > 0) || o.spacing_mm[d] > kMaxSpacingMm)
      throw InvalidInput("wrist phantom: spacing must be finite and in (0, 2] mm along each axis, not " +
                         num(o.spacing_mm[d]) + " mm along axis " + std::to_string(d));
  if (!std::isfinite(o.noise_sigma) || o.noise_sigma < 0 || o.noise_sigma > kMaxNoise)
    throw InvalidInput(
        "wrist phantom: noise must be a number in [0, 0.25] (intensities are in [0, 1]), not " +
        num(o.noise_sigma));
  if (o.erosions < 0 || o.erosions > kWristMaxErosions)
    throw InvalidInput("wrist phantom: erosions must be 0-" + std::to_string(kWristMaxErosions) + ", not " +
                       std::to_string(o.erosions));
  if (!std::isfinite(o.max_rotation_deg) || o.max_rotation_deg < 0 || o.max_rotation_deg > kMaxRotationDeg)
    throw InvalidInput("wrist phantom: max rotation must be in [0, 10] degrees, not " +
                       num(o.max_rotation_deg));
  if (!std::isfinite(o.max_translation_mm) || o.max_translation_mm < 0 ||
      o.max_translation_mm > kMaxTranslationMm)
    throw InvalidInput("wrist phantom: max translation must be in [0, 3] mm, not " +
                       num(o.max_translation_mm));
  if (o.oedema < 0 || o.oedema > kWristMaxOedema)
    throw InvalidInput("wrist phantom: oedema sites must be 0-" + std::to_string(kWristMaxOedema) + ", not " +
                       std::to_string(o.oedema));
  if (o.supersampling < 1 || o.supersampling > 5)
    throw InvalidInput("wrist phantom: supersampling must be 1-5, not " + std::to_string(o.supersampling));
  if (o.noise_model != WristNoiseModel::Rician && o.noise_model != WristNoiseModel::Gaussian)
    throw InvalidInput("wrist phantom: unknown noise model");
}

//! Grid of diag(spacing) whose voxel centres cover the field of view, centred on it to within a fixed
//! fraction of a voxel. \throw InvalidInput when it would exceed 2^27 voxels.
Grid wrist_grid(const Vec3& spacing, const WristPhantomLayout& L) {
  const Vec3 c = 0.5 * (L.fov_mm[0] + L.fov_mm[1]);
  const Vec3 half = 0.5 * (L.fov_mm[1] - L.fov_mm[0]);
  const Vec3 delta(0.31, 0.37, 0.43);
  Index3 dims;
  Vec3 centre_index;
  double voxels = 1;
  for (int d = 0; d < 3; ++d) {
    const double n = std::ceil(2 * half[d] / spacing[d] - 1e-9) + 2;
    voxels *= n;
    dims[std::size_t(d)] = n < 1e9 ? std::int64_t(n) : std::int64_t(1e9);
    centre_index[d] = 0.5 * (n - 1) - delta[d];
  }
  if (voxels > double(kMaxPhantomVoxels))
    throw InvalidInput("wrist phantom: grid " + std::to_string(dims[0]) + "x" + std::to_string(dims[1]) +
                       "x" + std::to_string(dims[2]) +
                       " would have more than the 2^27 voxels allowed (use a coarser spacing)");
  Mat4 a = Mat4::Identity();
  a.topLeftCorner<3, 3>() = spacing.asDiagonal();
  a.topRightCorner<3, 1>() = c - spacing.cwiseProduct(centre_index);
  return Grid(dims, a);
}

//! The follow-up motion of one bone: rotation by scale·angle about `axis` through the bone's centre, then
//! translation by scale·length along `direction`; scale starts at 1 and shrinks for pairs that come close.
struct BoneMotion {
  Vec3 axis = Vec3::UnitZ();
  double angle = 0.0;  // rad
  Vec3 direction = Vec3::UnitX();
  double length = 0.0;  // mm
  double scale = 1.0;
  Mat3 rotation() const { return Mat3(Eigen::AngleAxisd(scale * angle, axis)); }
  Vec3 translation() const { return scale * length * direction; }
};

//! A flat face of a bone's box that can hold a site: axis and sign of its outward normal (local frame).
struct SiteFace {
  int axis, sign;
  double r_max;  // largest ball radius whose footprint fits
};

}  // namespace

// ------------------------------------------------------------------------------------------------- model

struct WristPhantomModel::Impl {
  //! A cavity ball of one bone in one exam.
  struct Ball {
    Vec3 m;
    double r = 0;
    int site = -1;
    WristTissue fill = WristTissue::Pannus;
  };

  WristPhantomOptions options;
  Grid grid;
  WristPhantomLayout layout;
  std::vector<WristPhantomBone> bones;
  std::vector<WristErosionSite> sites;
  std::array<std::vector<Shape>, 2> shapes;             // [exam][bone index], exam 0 baseline, 1 follow-up
  std::array<std::vector<std::vector<Ball>>, 2> balls;  // [exam][bone index]: its cavities in that exam
  std::vector<std::vector<Ball>> moved_baseline_balls;  // [bone index]: baseline cavities moved by T
  std::vector<WristOedemaSite> oedema_sites;
  std::vector<std::vector<Ball>> oedema_balls;  // [bone index]: its follow-up oedema balls
  double margin = 0;                            // partial-volume decision distance, mm
  double cap = 0;                               // SDF values above this are not needed exactly
  std::vector<Vec3> sub_offsets;                // world offsets of the sub-samples

  struct Probe {
    int b1 = -1;            // nearest bone
    double d1 = 0, d2 = 0;  // the two smallest intact-bone SDFs (exact below cap, else ≥ cap)
    double ball = std::numeric_limits<double>::infinity();    // smallest SDF of b1's cavity balls
    int ball_index = -1;                                      // into balls[exam][b1]
    double oedema = std::numeric_limits<double>::infinity();  // smallest SDF of b1's oedema balls (follow-up)
    double outline = 0;
  };

  //! Everything at p in one exam; cand/ncand restrict the bones considered, `outline` gives the outline's
  //! SDF when known.
  Probe probe(const Vec3& p, int exam, double cap_mm, const int* cand = nullptr, int ncand = -1,
              const double* outline = nullptr) const {
    Probe r;
    r.d1 = r.d2 = cap_mm;
    const std::vector<Shape>& sh = shapes[std::size_t(exam)];
    const int n = cand ? ncand : int(sh.size());
    for (int c = 0; c < n; ++c) {
      const int i = cand ? cand[c] : c;
      const Shape& s = sh[std::size_t(i)];
      if (s.box.cannot_beat(p, r.d2)) continue;
      const double d = s.sdf(p);
      if (d < r.d1) {
        r.d2 = r.d1;
        r.d1 = d;
        r.b1 = i;
      } else if (d < r.d2) {
        r.d2 = d;
      }
    }
    if (r.b1 >= 0) {
      const std::vector<Ball>& bl = balls[std::size_t(exam)][std::size_t(r.b1)];
      for (std::size_t k = 0; k < bl.size(); ++k) {
        const double s = (p - bl[k].m).norm() - bl[k].r;
        if (s < r.ball) {
          r.ball = s;
          r.ball_index = int(k);
        }
      }
      if (exam == 1 && !oedema_balls.empty())
        for (const Ball& o : oedema_balls[std::size_t(r.b1)])
          r.oedema = std::min(r.oedema, (p - o.m).norm() - o.r);
    }
    r.outline = outline ? *outline : outline_sdf(layout, p.x(), p.y());
    return r;
  }

  WristTissue tissue(const Probe& r, int exam) const {
    if (r.d1 < 0) {
      if (r.ball < 0) return balls[std::size_t(exam)][std::size_t(r.b1)][std::size_t(r.ball_index)].fill;
      if (r.d1 > -kWristCorticalMm) return WristTissue::Cortex;
      return r.oedema < 0 ? WristTissue::Oedema : WristTissue::Marrow;
    }
    if (r.d1 + r.d2 < kWristJointWidthMm) return WristTissue::Joint;
    if (r.outline >= 0) return WristTissue::Air;
    if (r.outline > -layout.fat_mm) return WristTissue::Fat;
    return WristTissue::SoftTissue;
  }

  static double intensity(WristTissue t) {
    switch (t) {
      case WristTissue::Cortex:
        return WristIntensity::cortex;
      case WristTissue::Marrow:
        return WristIntensity::marrow;
      case WristTissue::Joint:
        return WristIntensity::joint;
      case WristTissue::SoftTissue:
        return WristIntensity::soft_tissue;
      case WristTissue::Fat:
        return WristIntensity::fat;
      case WristTissue::Pannus:
        return WristIntensity::pannus;
      case WristTissue::Oedema:
        return WristIntensity::oedema;
      case WristTissue::Air:
        break;
    }
    return WristIntensity::air;
  }

  //! Label at the probe's point: the nearest bone when inside it and outside its cavities.
  int label(const Probe& r) const { return r.d1 < 0 && !(r.ball < 0) ? bones[std::size_t(r.b1)].label : 0; }

  //! True when a tissue boundary may pass within `margin` of the point (every SDF here is exact, so
  //! 1-Lipschitz; the joint criterion d1 + d2 is 2-Lipschitz).
  bool near_boundary(const Probe& r) const {
    const double m = margin;
    if (std::abs(r.d1) < m) return true;
    if (r.d1 < 0)
      return std::abs(r.d1 + kWristCorticalMm) < m || std::abs(r.ball) < m || std::abs(r.oedema) < m;
    const double j = r.d1 + r.d2 - kWristJointWidthMm;
    if (std::abs(j) < 2 * m) return true;
    if (j < 0) return false;
    return std::abs(r.outline) < m || std::abs(r.outline + layout.fat_mm) < m;
  }

  //! Mean intensity over the sub-samples of the voxel centred at p; only the bones whose box lies within
  //! reach are evaluated.
  double supersample(const Vec3& p, int exam) const {
    int cand[kWristBoneCount];
    int nc = 0;
    const std::vector<Shape>& sh = shapes[std::size_t(exam)];
    for (std::size_t i = 0; i < sh.size(); ++i)
      if (!sh[i].box.cannot_beat(p, cap + margin)) cand[nc++] = int(i);
    double sum = 0;
    for (const Vec3& off : sub_offsets) sum += intensity(tissue(probe(p + off, exam, cap, cand, nc), exam));
    return sum / double(sub_offsets.size());
  }

  int bone_index(int label) const {
    if (label < 1 || label > kWristBoneCount)
      throw InvalidInput("wrist phantom: no bone with label " + std::to_string(label) + " (labels are 1-15)");
    return label - 1;
  }

  double intact_sdf(int b, int exam, const Vec3& p) const {
    return shapes[std::size_t(exam)][std::size_t(b)].sdf(p);
  }
  double bone_sdf(int b, int exam, const Vec3& p) const {
    double d = intact_sdf(b, exam, p);
    for (const Ball& ball : balls[std::size_t(exam)][std::size_t(b)])
      d = std::max(d, ball.r - (p - ball.m).norm());
    return d;
  }

  // ---- construction helpers

  //! Follow-up shape of a baseline shape under x ↦ R(x − c) + c + t (c = the shape's centre).
  static Shape moved(const Shape& s, const Mat3& R, const Vec3& t) {
    return Shape(s.c + t, R * s.R, s.e, s.rho);
  }

  //! True when a site ball (centre m, radius r) on bone b of exam `exam` faces soft tissue: every other bone
  //! at least r + joint width away, the ball 0.5 mm inside the fat layer and the field of view.
  bool ball_clear(int b, int exam, const Vec3& m, double r) const {
    const std::vector<Shape>& sh = shapes[std::size_t(exam)];
    for (std::size_t j = 0; j < sh.size(); ++j)
      if (int(j) != b && sh[j].sdf(m) < r + kWristJointWidthMm) return false;
    if (outline_sdf(layout, m.x(), m.y()) > -(layout.fat_mm + r + 0.5)) return false;
    const Vec3 pad = Vec3::Constant(r + 0.5);
    return ((m - pad).array() >= layout.fov_mm[0].array()).all() &&
           ((m + pad).array() <= layout.fov_mm[1].array()).all();
  }

  // ---- construction stages, in the order the constructor runs them
  void place_bones();                                          // shapes[0], checking the layout's gaps
  std::vector<BoneMotion> draw_motions();                      // shapes[1]
  void describe_bones(const std::vector<BoneMotion>& motion);  // bones
  std::vector<SiteFace> site_faces(int b, double r_min, double depth) const;
  WristErosionSite place_site(int b, bool healing, Rng& rng) const;
  void place_sites();            // sites
  void place_oedema();           // oedema_sites, oedema_balls, the bones' oedema lists
  void carve_sites();            // balls, the bones' site lists and volumes
  void set_up_partial_volume();  // sub_offsets, margin, cap

  // ---- sampling stages (sample())
  //! The bones whose box comes within cap of the grid row through p (fixed y, z; x varies).
  int row_candidates(int exam, const Vec3& row, int* cand) const;
  //! Row (j, k) of one exam: noiseless intensities and labels, and for the follow-up the eroded and healed
  //! truths; outline holds the outline's SDF per (i, j).
  void rasterise_row(WristPhantom& out, int exam, std::int64_t j, std::int64_t k,
                     const std::vector<double>& outline) const;
  //! Noise on one exam's slice (n voxels from `v`), one engine per exam and slice, then the clamp to [0, 1].
  void add_noise(float* v, std::size_t n, int exam, std::int64_t k) const;
};

WristPhantomModel::WristPhantomModel(const WristPhantomOptions& options) {
  check_options(options);
  auto impl = std::make_shared<Impl>();
  impl->options = options;
  impl->layout = layout_constant();
  impl->grid = wrist_grid(options.spacing_mm, impl->layout);
  impl->place_bones();
  impl->describe_bones(impl->draw_motions());
  impl->place_sites();
  impl->carve_sites();
  impl->place_oedema();
  impl->set_up_partial_volume();
  impl_ = std::move(impl);
}

//! Baseline bones, and the layout's invariant: every pair at least kBaselineMinGapMm apart.
void WristPhantomModel::Impl::place_bones() {
  const std::vector<Shape> base = baseline_shapes();
  const int nb = int(base.size());
  for (int i = 0; i < nb; ++i)
    for (int j = i + 1; j < nb; ++j)
      if (base[std::size_t(i)].box.overlaps(base[std::size_t(j)].box, kBaselineMinGapMm)) {
        const double g = shape_gap(base[std::size_t(i)], base[std::size_t(j)]);
        if (g < kBaselineMinGapMm - 1e-9)
          throw std::logic_error("wrist phantom layout: bones " + std::to_string(i + 1) + " and " +
                                 std::to_string(j + 1) + " are " + num(g) + " mm apart");
      }
  shapes[0] = base;
}

//! Follow-up motions: drawn per bone, then scaled down pairwise until every pair keeps kGapTargetMm.
std::vector<BoneMotion> WristPhantomModel::Impl::draw_motions() {
  const std::vector<Shape>& base = shapes[0];
  const int nb = int(base.size());
  const WristPhantomOptions& o = options;
  Rng motion_rng(splitmix64(splitmix64(o.seed) ^ kMotionStream));
  std::vector<BoneMotion> motion(base.size());
  for (BoneMotion& mo : motion) {
    mo.axis = motion_rng.unit();
    mo.angle = o.max_rotation_deg * motion_rng.uniform(0.4, 1.0) * kPi / 180.0;
    mo.direction = motion_rng.unit();
    mo.length = o.max_translation_mm * motion_rng.uniform(0.4, 1.0);
  }
  std::vector<Shape> follow(base);
  for (int round = 0;; ++round) {
    for (int i = 0; i < nb; ++i)
      follow[std::size_t(i)] = moved(base[std::size_t(i)], motion[std::size_t(i)].rotation(),
                                     motion[std::size_t(i)].translation());
    std::vector<char> close(std::size_t(nb), 0);
    bool any = false;
    for (int i = 0; i < nb; ++i)
      for (int j = i + 1; j < nb; ++j) {
        if (!follow[std::size_t(i)].box.overlaps(follow[std::size_t(j)].box, kGapTargetMm)) continue;
        if (shape_gap(follow[std::size_t(i)], follow[std::size_t(j)]) < kGapTargetMm) {
          close[std::size_t(i)] = close[std::size_t(j)] = 1;
          any = true;
        }
      }
    if (!any) break;
    if (round > 300) throw std::logic_error("wrist phantom: follow-up motions do not keep the joint spaces");
    for (int i = 0; i < nb; ++i)
      if (close[std::size_t(i)]) motion[std::size_t(i)].scale *= kMotionShrink;
  }
  shapes[1] = follow;
  return motion;
}

//! The bones' public description (labels 1–15): shape, analytic volume, follow-up transform.
void WristPhantomModel::Impl::describe_bones(const std::vector<BoneMotion>& motion) {
  for (std::size_t i = 0; i < shapes[0].size(); ++i) {
    const Shape& s = shapes[0][i];
    WristPhantomBone b;
    b.label = int(i) + 1;
    b.name = *label_name(b.label, LabelConvention::Wrist);
    b.centroid_mm = s.c;
    b.axes = s.R;
    b.half_extents_mm = s.e;
    b.rounding_mm = s.rho;
    b.volume_mm3 = s.volume();
    const Mat3 R = motion[i].rotation();
    const Vec3 t = motion[i].translation();
    b.transform.topLeftCorner<3, 3>() = R;
    b.transform.topRightCorner<3, 1>() = s.c + t - R * s.c;
    b.followup_centroid_mm = s.c + t;
    b.rotation_deg = motion[i].scale * motion[i].angle * 180.0 / kPi;
    b.translation_mm = t.norm();
    bones.push_back(b);
  }
}

//! Eligible faces of bone b for a ball of radius r_min and depth `depth`: flat faces wide enough for it
//! (not a cut end) whose ball passes the clearance test in both exams.
std::vector<SiteFace> WristPhantomModel::Impl::site_faces(int b, double r_min, double depth) const {
  std::vector<SiteFace> out;
  const Shape& s = shapes[1][std::size_t(b)];
  const Shape& s0 = shapes[0][std::size_t(b)];
  for (int f = 0; f < 6; ++f) {
    const int a = f / 2, u = (a + 1) % 3, v = (a + 2) % 3;
    const int sign = f % 2 == 0 ? 1 : -1;
    if (cut_end(b + 1, a, sign)) continue;
    const double r_max = std::min(kErosionRadius[1], std::min(s.e[u], s.e[v]) - kFaceMarginMm);
    if (r_max < r_min) continue;
    Vec3 q = Vec3::Zero(), nl = Vec3::Zero();
    q[a] = sign * (s.e[a] + s.rho);
    nl[a] = sign;
    const Vec3 c = s.c + s.R * q, n = s.R * nl;
    if (!ball_clear(b, 1, c + (r_min - depth) * n, r_min)) continue;
    if (!ball_clear(b, 0, s0.c + s0.R * q + (r_min - depth) * (s0.R * nl), r_min)) continue;
    out.push_back({a, sign, r_max});
  }
  return out;
}

//! Draws a site on bone b: a face, r, the follow-up depth and (healing) the baseline depth, a position on
//! the face whose ball footprint stays on its flat part; accepted when clear of other bones and sites.
WristErosionSite WristPhantomModel::Impl::place_site(int b, bool healing, Rng& site_rng) const {
  const double r_lo = healing ? kHealingRadius[0] : kErosionRadius[0];
  const std::vector<SiteFace> fs =
      site_faces(b, r_lo, healing ? kHealingBaselineDepth[1] * kHealingShrink : kErosionDepth[0]);
  const Shape& s = shapes[1][std::size_t(b)];
  const Mat3 R = bones[std::size_t(b)].transform.topLeftCorner<3, 3>();
  const Vec3 tcol = bones[std::size_t(b)].transform.topRightCorner<3, 1>();
  for (int attempt = 0; attempt < kSiteAttempts && !fs.empty(); ++attempt) {
    const SiteFace& f = fs[std::size_t(site_rng.index(int(fs.size())))];
    const double r = site_rng.uniform(
        r_lo, std::max(r_lo, std::min(f.r_max, healing ? kHealingRadius[1] : kErosionRadius[1])));
    double d0 = 0, d;
    if (healing) {
      d0 = site_rng.uniform(kHealingBaselineDepth[0], kHealingBaselineDepth[1]);
      d = kHealingShrink * d0;
    } else {
      d = site_rng.uniform(kErosionDepth[0], kErosionDepth[1]);
    }
    const int a = f.axis, u = (a + 1) % 3, v = (a + 2) % 3;
    const double lu = s.e[u] - r - kFaceMarginMm, lv = s.e[v] - r - kFaceMarginMm;
    Vec3 q = Vec3::Zero(), nl = Vec3::Zero();
    q[a] = f.sign * (s.e[a] + s.rho);
    q[u] = site_rng.uniform(-lu, lu);
    q[v] = site_rng.uniform(-lv, lv);
    nl[a] = f.sign;
    WristErosionSite site;
    site.bone = b + 1;
    site.centre_mm = s.c + s.R * q;
    site.normal = s.R * nl;
    site.radius_mm = r;
    site.depth_mm = d;
    site.healing = healing;
    site.baseline_depth_mm = d0;
    site.baseline_centre_mm = R.transpose() * (site.centre_mm - tcol);
    site.baseline_normal = R.transpose() * site.normal;
    site.cavity_volume_mm3 = cap_volume(r, d);
    site.baseline_cavity_volume_mm3 = healing ? cap_volume(r, d0) : 0.0;
    const Vec3 mf = site.ball_centre_mm();
    if (!ball_clear(b, 1, mf, r)) continue;
    if (healing && !ball_clear(b, 0, site.baseline_ball_centre_mm(), r)) continue;
    bool apart = true;
    for (const WristErosionSite& other : sites)
      if (other.bone == site.bone &&
          (other.ball_centre_mm() - mf).norm() < other.radius_mm + r + kSiteSeparationMm)
        apart = false;
    if (!apart) continue;
    return site;
  }
  throw InvalidInput("wrist phantom: could not place " +
                     std::string(healing ? "the healing site" : "an erosion") + " on the " +
                     bones[std::size_t(b)].name + " (seed " + std::to_string(options.seed) + ")");
}

//! The erosions on the eligible bones (shuffled, two or more sites per bone beyond two erosions), then the
//! healing site on the first eligible bone beyond them that can hold one.
void WristPhantomModel::Impl::place_sites() {
  const int nb = int(shapes[0].size());
  Rng site_rng(splitmix64(splitmix64(options.seed) ^ kSiteStream));
  std::vector<int> eligible;
  for (int b = 0; b < nb; ++b)
    if (!site_faces(b, kErosionRadius[0], kErosionDepth[0]).empty()) eligible.push_back(b);
  for (int i = int(eligible.size()) - 1; i > 0; --i)
    std::swap(eligible[std::size_t(i)], eligible[std::size_t(site_rng.index(i + 1))]);
  const int K = options.erosions;
  const int n_bones = K <= 2 ? K : 2 + (K - 1) / 2;
  if (n_bones + (options.healing ? 1 : 0) > int(eligible.size()))
    throw InvalidInput("wrist phantom: " + std::to_string(K) + " erosions need " + std::to_string(n_bones) +
                       " bones with free faces, the layout has " + std::to_string(eligible.size()));
  for (int k = 0; k < K; ++k)
    sites.push_back(place_site(eligible[std::size_t(k % n_bones)], false, site_rng));
  if (options.healing) {
    int hb = -1;
    for (std::size_t i = std::size_t(n_bones); i < eligible.size() && hb < 0; ++i)
      if (!site_faces(eligible[i], kHealingRadius[0], kHealingBaselineDepth[1] * kHealingShrink).empty())
        hb = eligible[i];
    if (hb < 0) throw InvalidInput("wrist phantom: no bone left for the healing site");
    sites.push_back(place_site(hb, true, site_rng));
  }
}

//! Each site's cavity balls (follow-up; baseline and moved baseline for the healing site) and the bones'
//! site lists and cavity-reduced volumes.
void WristPhantomModel::Impl::carve_sites() {
  const std::size_t nb = shapes[0].size();
  balls[0].assign(nb, {});
  balls[1].assign(nb, {});
  moved_baseline_balls.assign(nb, {});
  for (std::size_t k = 0; k < sites.size(); ++k) {
    const WristErosionSite& s = sites[k];
    const std::size_t b = std::size_t(s.bone - 1);
    bones[b].sites.push_back(int(k));
    const WristTissue fill = s.healing ? WristTissue::SoftTissue : WristTissue::Pannus;
    balls[1][b].push_back({s.ball_centre_mm(), s.radius_mm, int(k), fill});
    if (s.baseline_depth_mm > 0) {
      balls[0][b].push_back({s.baseline_ball_centre_mm(), s.radius_mm, int(k), WristTissue::Pannus});
      moved_baseline_balls[b].push_back({s.centre_mm + (s.radius_mm - s.baseline_depth_mm) * s.normal,
                                         s.radius_mm, int(k), WristTissue::Pannus});
    }
  }
  for (WristPhantomBone& b : bones) {
    b.baseline_volume_mm3 = b.followup_volume_mm3 = b.volume_mm3;
    for (int k : b.sites) {
      b.followup_volume_mm3 -= sites[std::size_t(k)].cavity_volume_mm3;
      b.baseline_volume_mm3 -= sites[std::size_t(k)].baseline_cavity_volume_mm3;
    }
  }
}

//! Oedema sites on bones without any erosion or healing site, one per bone (shuffled from their own stream):
//! r, then points drawn uniformly in the bone's bounding box until one lies at depth D ∈ r + [1, 2.5] mm.
void WristPhantomModel::Impl::place_oedema() {
  oedema_balls.assign(shapes[1].size(), {});
  if (options.oedema == 0) return;
  Rng rng(splitmix64(splitmix64(options.seed) ^ kOedemaStream));
  std::vector<int> free_bones;
  for (std::size_t b = 0; b < bones.size(); ++b) {
    const Shape& s = shapes[1][b];
    const double deepest = s.e.minCoeff() + s.rho;  // the inner box's centre is this deep
    if (bones[b].sites.empty() && deepest >= kOedemaRadius[0] + kOedemaDepthBeyondRadius[0] + 0.5)
      free_bones.push_back(int(b));
  }
  for (int i = int(free_bones.size()) - 1; i > 0; --i)
    std::swap(free_bones[std::size_t(i)], free_bones[std::size_t(rng.index(i + 1))]);
  if (options.oedema > int(free_bones.size()))
    throw InvalidInput("wrist phantom: " + std::to_string(options.oedema) +
                       " oedema sites need as many bones "
                       "without erosion, the layout has " +
                       std::to_string(free_bones.size()) + " (seed " + std::to_string(options.seed) + ")");
  for (int k = 0; k < options.oedema; ++k) {
    const int b = free_bones[std::size_t(k)];
    const Shape& s = shapes[1][std::size_t(b)];
    const double deepest = s.e.minCoeff() + s.rho;
    const double r = rng.uniform(kOedemaRadius[0],
                                 std::min(kOedemaRadius[1], deepest - kOedemaDepthBeyondRadius[0] - 0.5));
    const double d_lo = r + kOedemaDepthBeyondRadius[0], d_hi = r + kOedemaDepthBeyondRadius[1];
    const Vec3 half = s.e + Vec3::Constant(s.rho);
    bool placed = false;
    for (int attempt = 0; attempt < kSiteAttempts && !placed; ++attempt) {
      const Vec3 u(rng.uniform(-half[0], half[0]), rng.uniform(-half[1], half[1]),
                   rng.uniform(-half[2], half[2]));
      const Vec3 p = s.c + s.R * u;
      const double depth = -s.sdf(p);
      if (depth < d_lo || depth > d_hi) continue;
      const WristPhantomBone& bone = bones[std::size_t(b)];
      const Mat3 R = bone.transform.topLeftCorner<3, 3>();
      const Vec3 t = bone.transform.topRightCorner<3, 1>();
      WristOedemaSite site;
      site.bone = b + 1;
      site.centre_mm = p;
      site.baseline_centre_mm = R.transpose() * (p - t);
      site.radius_mm = r;
      site.depth_mm = depth;
      site.volume_mm3 = 4.0 / 3.0 * kPi * r * r * r;
      bones[std::size_t(b)].oedema_sites.push_back(int(oedema_sites.size()));
      oedema_balls[std::size_t(b)].push_back({p, r, int(oedema_sites.size()), WristTissue::Oedema});
      oedema_sites.push_back(site);
      placed = true;
    }
    if (!placed)
      throw InvalidInput("wrist phantom: could not place an oedema site in the " +
                         bones[std::size_t(b)].name + " (seed " + std::to_string(options.seed) + ")");
  }
}

//! Partial volume: a voxel is sub-sampled when a boundary may pass within `margin` of its centre (the
//! distance of its farthest sub-sample, plus a little).
void WristPhantomModel::Impl::set_up_partial_volume() {
  const Mat3 l = grid.linear();
  const int n = options.supersampling;
  double reach = 0;
  for (int sz = 0; sz < n; ++sz)
    for (int sy = 0; sy < n; ++sy)
      for (int sx = 0; sx < n; ++sx) {
        sub_offsets.push_back(l * Vec3((sx + 0.5) / n - 0.5, (sy + 0.5) / n - 0.5, (sz + 0.5) / n - 0.5));
        reach = std::max(reach, sub_offsets.back().norm());
      }
  margin = reach + 1e-6;
  cap = kWristJointWidthMm + 2 * margin + 1e-6;
}

WristPhantomModel::~WristPhantomModel() = default;
WristPhantomModel::WristPhantomModel(const WristPhantomModel&) = default;
WristPhantomModel& WristPhantomModel::operator=(const WristPhantomModel&) = default;

const WristPhantomOptions& WristPhantomModel::options() const {
  return impl_->options;
}
const Grid& WristPhantomModel::grid() const {
  return impl_->grid;
}
const std::vector<WristPhantomBone>& WristPhantomModel::bones() const {
  return impl_->bones;
}
const std::vector<WristErosionSite>& WristPhantomModel::sites() const {
  return impl_->sites;
}
const std::vector<WristOedemaSite>& WristPhantomModel::oedema_sites() const {
  return impl_->oedema_sites;
}
const WristPhantomLayout& WristPhantomModel::layout() const {
  return impl_->layout;
}
const WristPhantomBone& WristPhantomModel::bone(int label) const {
  return impl_->bones[std::size_t(impl_->bone_index(label))];
}

WristPoint WristPhantomModel::evaluate(const Vec3& p, bool followup) const {
  const Impl& m = *impl_;
  const int exam = followup ? 1 : 0;
  const Impl::Probe r = m.probe(p, exam, 1e9);
  WristPoint out;
  out.tissue = m.tissue(r, exam);
  out.intensity = Impl::intensity(out.tissue);
  out.label = m.label(r);
  if (r.d1 < 0 && r.ball < 0)
    out.site = m.balls[std::size_t(exam)][std::size_t(r.b1)][std::size_t(r.ball_index)].site;
  out.sdf_mm = std::numeric_limits<double>::infinity();
  for (int b = 0; b < kWristBoneCount; ++b) out.sdf_mm = std::min(out.sdf_mm, m.bone_sdf(b, exam, p));
  return out;
}

double WristPhantomModel::bone_sdf(int label, bool followup, const Vec3& p) const {
  return impl_->bone_sdf(impl_->bone_index(label), followup ? 1 : 0, p);
}

double WristPhantomModel::intact_bone_sdf(int label, bool followup, const Vec3& p) const {
  return impl_->intact_sdf(impl_->bone_index(label), followup ? 1 : 0, p);
}

double WristPhantomModel::gap_mm(int a, int b, bool followup) const {
  const int ia = impl_->bone_index(a), ib = impl_->bone_index(b);
  if (ia == ib)
    throw InvalidInput("wrist phantom: gap_mm needs two different bones, not " + std::to_string(a) +
                       " twice");
  const auto& sh = impl_->shapes[followup ? 1 : 0];
  return shape_gap(sh[std::size_t(ia)], sh[std::size_t(ib)]);
}

int WristPhantomModel::site_at(int label, const Vec3& p, double tolerance_mm, bool include_healing) const {
  const Impl& m = *impl_;
  if (label != 0) m.bone_index(label);
  int best = -1;
  double best_d = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < m.sites.size(); ++k) {
    const WristErosionSite& s = m.sites[k];
    if ((label != 0 && s.bone != label) || (s.healing && !include_healing)) continue;
    // Distance to the spherical cap {x : |x − m| = r, (x − c)·n ≤ 0}: radial when p's direction from m falls
    // within the cap, else to the rim circle (centre c, radius a, in the plane through c normal to n).
    const Vec3 ball = s.ball_centre_mm();
    const double r = s.radius_mm, h = s.depth_mm - r;  // the plane's height above m along n
    const Vec3 v = p - ball;
    const double len = v.norm();
    double d;
    if (len > 0 && v.dot(s.normal) <= h / r * len) {
      d = std::abs(len - r);
    } else {
      const double a = std::sqrt(std::max(0.0, r * r - h * h));
      const Vec3 w = p - s.centre_mm;
      const double z = w.dot(s.normal);
      const double rho = (w - z * s.normal).norm();
      d = std::hypot(rho - a, z);
    }
    if (d <= tolerance_mm && d < best_d) {
      best_d = d;
      best = int(k);
    }
  }
  return best;
}

int WristPhantomModel::Impl::row_candidates(int exam, const Vec3& row, int* cand) const {
  int nc = 0;
  const std::vector<Shape>& sh = shapes[std::size_t(exam)];
  for (std::size_t b = 0; b < sh.size(); ++b) {
    const Aabb& box = sh[b].box;
    const double dy = std::max({box.lo.y() - row.y(), row.y() - box.hi.y(), 0.0});
    const double dz = std::max({box.lo.z() - row.z(), row.z() - box.hi.z(), 0.0});
    if (dy * dy + dz * dz < cap * cap) cand[nc++] = int(b);
  }
  return nc;
}

void WristPhantomModel::Impl::rasterise_row(WristPhantom& out, int exam, std::int64_t j, std::int64_t k,
                                            const std::vector<double>& outline) const {
  const Grid& g = grid;
  const std::int64_t nx = g.nx();
  ImageVolume& image = exam == 0 ? out.baseline_image : out.followup_image;
  LabelVolume& labels = exam == 0 ? out.baseline_labels : out.followup_labels;
  const std::size_t base = std::size_t(g.linear_index(0, 0, k));
  const double step = g.linear()(0, 0);  // the grid is diag(spacing)
  int cand[kWristBoneCount];
  const Vec3 row = g.to_world(0, j, k);
  const int nc = row_candidates(exam, row, cand);
  for (std::int64_t i = 0; i < nx; ++i) {
    const std::size_t idx = base + std::size_t(i + nx * j);
    const Vec3 p(row.x() + double(i) * step, row.y(), row.z());
    const Probe r = probe(p, exam, cap, cand, nc, &outline[std::size_t(i + nx * j)]);
    image.data[idx] = float(near_boundary(r) ? supersample(p, exam) : intensity(tissue(r, exam)));
    const int lab = label(r);
    labels.data[idx] = lab;
    if (exam == 1 && r.d1 < 0) {
      // Inside the intact follow-up bone = inside the moved intact baseline bone.
      bool in_moved_baseline = true;
      for (const Ball& b : moved_baseline_balls[std::size_t(r.b1)])
        if ((p - b.m).norm() < b.r) in_moved_baseline = false;
      out.eroded_truth.data[idx] = std::uint8_t(in_moved_baseline && lab == 0);
      out.healed_truth.data[idx] = std::uint8_t(!in_moved_baseline && lab != 0);
    }
  }
}

void WristPhantomModel::Impl::add_noise(float* v, std::size_t n, int exam, std::int64_t k) const {
  const double sigma = options.noise_sigma;
  const bool rician = options.noise_model == WristNoiseModel::Rician;
  Rng rng(splitmix64(splitmix64(options.seed) + std::uint64_t(k) + (std::uint64_t(exam) << 32)));
  for (std::size_t q = 0; q < n; ++q) {
    double x = v[q];
    if (sigma > 0) {
      if (rician) {
        const double re = x + sigma * rng.normal(), im = sigma * rng.normal();
        x = std::sqrt(re * re + im * im);
      } else {
        x += sigma * rng.normal();
      }
    }
    v[q] = float(std::clamp(x, 0.0, 1.0));
  }
}

WristPhantom WristPhantomModel::sample() const {
  const Impl& m = *impl_;
  const Grid& g = m.grid;
  WristPhantom out;
  out.model = *this;
  out.baseline_image = ImageVolume(g);
  out.followup_image = ImageVolume(g);
  out.baseline_labels = LabelVolume(g);
  out.followup_labels = LabelVolume(g);
  out.eroded_truth = Volume<std::uint8_t>(g);
  out.healed_truth = Volume<std::uint8_t>(g);
  out.bones = m.bones;
  out.sites = m.sites;
  out.oedema_sites = m.oedema_sites;
  out.options = m.options;
  out.layout = m.layout;
  const std::int64_t nx = g.nx(), ny = g.ny();
  // The grid's array axis 2 runs along world z and the outline is z-invariant: evaluate it once per (i, j).
  std::vector<double> outline(std::size_t(nx * ny));
  for (std::int64_t j = 0; j < ny; ++j)
    for (std::int64_t i = 0; i < nx; ++i) {
      const Vec3 p = g.to_world(i, j, 0);
      outline[std::size_t(i + nx * j)] = outline_sdf(m.layout, p.x(), p.y());
    }
  // Slices in parallel; per slice and exam: the rows, then the noise (its own engine: same bytes for any
  // thread count).
  tbb::parallel_for(
      tbb::blocked_range<std::int64_t>(0, g.nz()), [&](const tbb::blocked_range<std::int64_t>& range) {
        for (std::int64_t k = range.begin(); k != range.end(); ++k)
          for (int exam = 0; exam < 2; ++exam) {
            for (std::int64_t j = 0; j < ny; ++j) m.rasterise_row(out, exam, j, k, outline);
            ImageVolume& image = exam == 0 ? out.baseline_image : out.followup_image;
            m.add_noise(&image.data[std::size_t(g.linear_index(0, 0, k))], std::size_t(nx * ny), exam, k);
          }
      });
  return out;
}

WristPhantom make_wrist_phantom(const WristPhantomOptions& options) {
  return WristPhantomModel(options).sample();
}

std::vector<std::string> wrist_phantom_files() {
  return {std::begin(kFiles), std::end(kFiles)};
}

// ------------------------------------------------------------------------------------------------- files

namespace {

using ojson = nlohmann::ordered_json;

ojson vec(const Vec3& v) {
  return ojson::array({v[0], v[1], v[2]});
}

template <class M>
ojson rows(const M& a) {
  ojson out = ojson::array();
  for (int r = 0; r < a.rows(); ++r) {
    ojson row = ojson::array();
    for (int c = 0; c < a.cols(); ++c) row.push_back(a(r, c));
    out.push_back(row);
  }
  return out;
}

ojson phantom_json(const WristPhantom& ph) {
  const WristPhantomOptions& o = ph.options;
  const Grid& g = ph.baseline_image.grid;
  ojson j = ojson::object();
  j["generator"] = std::string("osteomap ") + OSTEOMAP_VERSION + " phantom wrist";
  j["units"] =
      "world millimetres, NIfTI RAS+ frame of the grid (+x radial, +y palmar, +z distal for this left "
      "wrist); "
      "volumes mm^3, angles degrees, intensities in [0, 1]; each transform maps baseline world mm to "
      "follow-up "
      "world mm: (x_f, 1) = transform * (x_b, 1), rows listed top to bottom";
  j["seed"] = o.seed;
  ojson opt = ojson::object();
  opt["spacing_mm"] = vec(g.spacing());
  opt["erosions"] = o.erosions;
  opt["healing"] = o.healing;
  if (o.oedema > 0)
    opt["oedema"] = o.oedema;  // (absent when 0: the files of a phantom without oedema are unchanged)
  opt["noise_sigma"] = o.noise_sigma;
  opt["noise_model"] = o.noise_model == WristNoiseModel::Rician ? "rician" : "gaussian";
  opt["max_rotation_deg"] = o.max_rotation_deg;
  opt["max_translation_mm"] = o.max_translation_mm;
  opt["supersampling"] = o.supersampling;
  j["options"] = opt;
  ojson grid = ojson::object();
  grid["dims"] = ojson::array({g.nx(), g.ny(), g.nz()});
  grid["index_to_world"] = rows(g.index_to_world());
  grid["axis_codes"] = "RAS";
  j["grid"] = grid;
  ojson in = ojson::object();
  in["cortex"] = WristIntensity::cortex;
  in["marrow"] = WristIntensity::marrow;
  in["joint"] = WristIntensity::joint;
  in["soft_tissue"] = WristIntensity::soft_tissue;
  in["fat"] = WristIntensity::fat;
  in["air"] = WristIntensity::air;
  in["pannus"] = WristIntensity::pannus;
  if (o.oedema > 0) in["oedema"] = WristIntensity::oedema;
  j["intensities"] = in;
  ojson geo = ojson::object();
  geo["cortical_mm"] = kWristCorticalMm;
  geo["joint_width_mm"] = kWristJointWidthMm;
  geo["min_gap_mm"] = kWristMinGapMm;
  geo["fat_mm"] = ph.layout.fat_mm;
  geo["outline_centre_mm"] = vec(ph.layout.outline_centre_mm);
  geo["outline_half_mm"] = ojson::array({ph.layout.outline_half_mm[0], ph.layout.outline_half_mm[1]});
  geo["outline_corner_mm"] = ph.layout.outline_corner_mm;
  geo["fov_min_mm"] = vec(ph.layout.fov_mm[0]);
  geo["fov_max_mm"] = vec(ph.layout.fov_mm[1]);
  geo["bone_shape"] = "box of half extents e dilated by a ball of radius rho (rounded box), axes = columns";
  geo["cavity"] =
      "bone intersected with the ball of radius r centred at centre + (r - depth) * normal: a spherical cap "
      "of "
      "height depth, volume pi depth^2 (3 r - depth) / 3";
  j["geometry"] = geo;
  ojson files = ojson::object();
  files["baseline_image"] = kFiles[0];
  files["baseline_labels"] = kFiles[1];
  files["followup_image"] = kFiles[2];
  files["followup_labels"] = kFiles[3];
  files["followup_eroded_truth"] = kFiles[4];
  files["followup_healed_truth"] = kFiles[5];
  j["files"] = files;
  ojson bones = ojson::array();
  for (const WristPhantomBone& b : ph.bones) {
    ojson e = ojson::object();
    e["label"] = b.label;
    e["name"] = b.name;
    e["centroid_mm"] = vec(b.centroid_mm);
    e["followup_centroid_mm"] = vec(b.followup_centroid_mm);
    e["axes"] = rows(b.axes);
    e["half_extents_mm"] = vec(b.half_extents_mm);
    e["rounding_mm"] = b.rounding_mm;
    e["volume_mm3"] = b.volume_mm3;
    e["baseline_volume_mm3"] = b.baseline_volume_mm3;
    e["followup_volume_mm3"] = b.followup_volume_mm3;
    e["transform"] = rows(b.transform);
    e["rotation_deg"] = b.rotation_deg;
    e["translation_mm"] = b.translation_mm;
    e["sites"] = b.sites;
    if (o.oedema > 0) e["oedema_sites"] = b.oedema_sites;
    bones.push_back(e);
  }
  j["bones"] = bones;
  ojson sites = ojson::array();
  for (std::size_t k = 0; k < ph.sites.size(); ++k) {
    const WristErosionSite& s = ph.sites[k];
    ojson e = ojson::object();
    e["index"] = k;
    e["bone"] = s.bone;
    e["bone_name"] = ph.bones[std::size_t(s.bone - 1)].name;
    e["healing"] = s.healing;
    e["centre_mm"] = vec(s.centre_mm);
    e["normal"] = vec(s.normal);
    e["radius_mm"] = s.radius_mm;
    e["depth_mm"] = s.depth_mm;
    e["baseline_depth_mm"] = s.baseline_depth_mm;
    e["ball_centre_mm"] = vec(s.ball_centre_mm());
    e["baseline_centre_mm"] = vec(s.baseline_centre_mm);
    e["baseline_normal"] = vec(s.baseline_normal);
    e["cavity_volume_mm3"] = s.cavity_volume_mm3;
    e["baseline_cavity_volume_mm3"] = s.baseline_cavity_volume_mm3;
    sites.push_back(e);
  }
  j["sites"] = sites;
  if (o.oedema > 0) {
    ojson oed = ojson::array();
    for (std::size_t k = 0; k < ph.oedema_sites.size(); ++k) {
      const WristOedemaSite& s = ph.oedema_sites[k];
      ojson e = ojson::object();
      e["index"] = k;
      e["kind"] = "oedema";
      e["bone"] = s.bone;
      e["bone_name"] = ph.bones[std::size_t(s.bone - 1)].name;
      e["centre_mm"] = vec(s.centre_mm);
      e["baseline_centre_mm"] = vec(s.baseline_centre_mm);
      e["radius_mm"] = s.radius_mm;
      e["depth_mm"] = s.depth_mm;
      e["volume_mm3"] = s.volume_mm3;
      e["baseline_intensity"] = s.baseline_intensity;
      e["followup_intensity"] = s.followup_intensity;
      oed.push_back(e);
    }
    j["oedema_sites"] = oed;
    j["oedema"] =
        "ball of the follow-up marrow (wholly inside it) whose grey level changes from marrow to oedema; no "
        "change of shape or labels";
  }
  return j;
}

}  // namespace

std::string wrist_phantom_truth_json(const WristPhantom& ph) {
  return phantom_json(ph).dump(2) + "\n";
}

}  // namespace osteomap

// Intensity refinement of a rigid registration (register_intensity.h) against analytic images: a bone-like
// rounded box (dark cortex around bright marrow, in soft tissue) sampled with partial volume on an
// anisotropic grid in two poses related by a known rigid motion. Recovery from perturbed starts, robustness
// to a carved cavity, the harmonisation map, failure reporting and thread independence.
#include <cmath>
#include <limits>

#include "osteomap/algorithms/register_intensity.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/parallel.h"
#include "support.h"

using osteomap::ImageVolume;
using osteomap::IntensityRefinementOptions;
using osteomap::LabelVolume;
using osteomap::Mat3;
using osteomap::RegistrationStatus;
using osteomap::RigidTransform;
using osteomap::Vec3;

namespace {

constexpr double kCortexMm = 0.8;

//! A rounded box: half extents e dilated by rho, centre c, axes = columns of r. Exact SDF.
struct Body {
  Vec3 c{0, 0, 0};
  Mat3 r = Mat3::Identity();
  Vec3 e{5.0, 3.5, 2.5};
  double rho = 2.0;
  double sdf(const Vec3& p) const {
    const Vec3 q = (r.transpose() * (p - c)).cwiseAbs() - e;
    return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0) - rho;
  }
  Body moved(const RigidTransform& t) const {
    Body b = *this;
    b.c = t.apply(c);
    b.r = t.rotation * r;
    return b;
  }
};

//! A spherical cavity (centre, radius) removed from the bone, filled with pannus.
struct Cavity {
  Vec3 m{0, 0, 0};
  double radius = 0;
};

double tissue(const Body& b, const Cavity& cav, const Vec3& p) {
  if (cav.radius > 0 && (p - cav.m).norm() < cav.radius && b.sdf(p) < 0) return 0.15;  // pannus
  const double d = b.sdf(p);
  if (d >= 0) return 0.40;              // soft tissue
  return d > -kCortexMm ? 0.05 : 0.85;  // cortex, marrow
}

const osteomap::Grid& grid() {
  static const osteomap::Grid g =
      osteomap::Grid::axis_aligned({64, 48, 32}, Vec3(0.4, 0.4, 0.8), Vec3(-12.6, -9.4, -12.4));
  return g;
}

//! Partial-volume image (4×4×4 sub-samples where a boundary may pass) and the mask at voxel centres.
void sample(const Body& b, const Cavity& cav, ImageVolume& img, LabelVolume& lab) {
  const osteomap::Grid& g = grid();
  img = ImageVolume(g, 0.f);
  lab = LabelVolume(g, 0);
  const Vec3 sp = g.spacing();
  const double reach = 0.5 * sp.norm() + 1e-9;
  for (std::int64_t k = 0; k < g.dims()[2]; ++k)
    for (std::int64_t j = 0; j < g.dims()[1]; ++j)
      for (std::int64_t i = 0; i < g.dims()[0]; ++i) {
        const Vec3 p = g.to_world(i, j, k);
        const double d = b.sdf(p);
        bool in = d < 0 && !(cav.radius > 0 && (p - cav.m).norm() < cav.radius);
        lab.at(i, j, k) = in ? 1 : 0;
        const bool near = std::abs(d) < reach || std::abs(d + kCortexMm) < reach ||
                          (cav.radius > 0 && std::abs((p - cav.m).norm() - cav.radius) < reach);
        if (!near) {
          img.at(i, j, k) = float(tissue(b, cav, p));
          continue;
        }
        double s = 0;
        for (int c = 0; c < 4; ++c)
          for (int bb = 0; bb < 4; ++bb)
            for (int a = 0; a < 4; ++a)
              s += tissue(b, cav,
                          g.to_world(Vec3(i + (a + 0.5) / 4 - 0.5, j + (bb + 0.5) / 4 - 0.5,
                                          k + (c + 0.5) / 4 - 0.5)));
        img.at(i, j, k) = float(s / 64);
      }
}

Body base_body() {
  Body b;
  b.c = Vec3(0.3, -0.2, 0.1);
  b.r = Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  return b;
}

RigidTransform truth() {
  return RigidTransform::about_point(Vec3(-1, 2, 0.5), 2.0 * M_PI / 180, base_body().c, Vec3(0.7, -0.4, 0.9));
}

//! A start off the truth by 0.8° and about 0.35 mm (what surface ICP leaves on a 0.8 mm slice grid).
RigidTransform perturbed(const RigidTransform& t) {
  const Vec3 c = t.apply(base_body().c);
  return compose(RigidTransform::about_point(Vec3(0.3, 1, -0.6), 0.8 * M_PI / 180, c, Vec3(0.2, -0.25, 0.15)),
                 t);
}

struct Exams {
  ImageVolume base_img, fu_img;
  LabelVolume base_lab, fu_lab;
};

const Exams& exams(bool cavity) {
  static Exams e[2];
  static bool made[2] = {false, false};
  if (!made[cavity]) {
    const Body b0 = base_body(), b1 = b0.moved(truth());
    Cavity cav;
    if (cavity) {  // 2 mm deep cap of radius 2.5 mm on the box's +x face
      const Vec3 n = b1.r.col(0), top = b1.c + (b1.e.x() + b1.rho) * n;
      cav = {top + (2.5 - 2.0) * n, 2.5};
    }
    sample(b0, {}, e[cavity].base_img, e[cavity].base_lab);
    sample(b1, cav, e[cavity].fu_img, e[cavity].fu_lab);
    made[cavity] = true;
  }
  return e[cavity];
}

double max_error_mm(const RigidTransform& a, const RigidTransform& b) {
  // over the bone's bounding box corners (a superset of its points)
  const Body bd = base_body();
  double m = 0;
  for (int c = 0; c < 8; ++c) {
    const Vec3 s((c & 1) ? 1 : -1, (c & 2) ? 1 : -1, (c & 4) ? 1 : -1);
    const Vec3 p = bd.c + bd.r * s.cwiseProduct(bd.e + Vec3::Constant(bd.rho));
    m = std::max(m, (a.apply(p) - b.apply(p)).norm());
  }
  return m;
}

}  // namespace

TEST_CASE("intensity refinement: recovers a known motion on a 0.4 x 0.4 x 0.8 mm grid",
          "[register_intensity]") {
  const Exams& e = exams(false);
  const RigidTransform start = perturbed(truth());
  REQUIRE(max_error_mm(start, truth()) > 0.3);
  const auto r = osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, start);
  INFO(describe_outcome(r.status, r.reason)
       << ": " << r.iterations << " iterations, error " << osteomap::rotation_angle_deg(r.transform, truth())
       << " deg, " << max_error_mm(r.transform, truth()) << " mm; rms " << r.rms_initial << " -> "
       << r.rms_final);
  REQUIRE(r.ok());
  CHECK(r.converged);
  CHECK(r.constrained_dofs == 6);
  CHECK(r.sampled_fraction == 1.0);
  CHECK(r.voxels > 5000);
  CHECK(osteomap::rotation_angle_deg(r.transform, truth()) < 0.1);  // 0.057° (Keys sampling of 0.8 mm slices)
  CHECK(max_error_mm(r.transform, truth()) < 0.02);
  CHECK(r.rms_final < 0.5 * r.rms_initial);
  CHECK(r.change_mm > 0.2);  // about the start's error (region voxels, not box corners)
  CHECK(r.change_mm < max_error_mm(start, truth()) + 0.05);
  CHECK(r.change_deg == Approx(osteomap::rotation_angle_deg(r.refined, start)).margin(1e-12));
}

TEST_CASE("intensity refinement: symmetric (both masks, both images interpolated)", "[register_intensity]") {
  const Exams& e = exams(true);
  IntensityRefinementOptions sym;
  sym.symmetric = true;
  const auto r = osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1,
                                                  perturbed(truth()), sym);
  const auto one =
      osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, perturbed(truth()));
  INFO(describe_outcome(r.status, r.reason)
       << ": error " << osteomap::rotation_angle_deg(r.transform, truth()) << " deg, "
       << max_error_mm(r.transform, truth()) << " mm");
  REQUIRE(r.ok());
  CHECK(r.voxels > 1.9 * one.voxels);  // both regions
  CHECK(osteomap::rotation_angle_deg(r.transform, truth()) < 0.1);
  CHECK(max_error_mm(r.transform, truth()) < 0.04);
  // Needs the baseline mask on the baseline grid, with the label.
  LabelVolume empty(e.base_lab.grid, 0);
  CHECK_THROWS_AS(
      osteomap::refine_rigid_intensity(e.base_img, empty, e.fu_img, e.fu_lab, 1, perturbed(truth()), sym),
      osteomap::InvalidInput);
  CHECK_NOTHROW(
      osteomap::refine_rigid_intensity(e.base_img, empty, e.fu_img, e.fu_lab, 1, perturbed(truth())));
}

TEST_CASE("intensity refinement: the same image from a perturbed start returns to the identity",
          "[register_intensity]") {
  const Exams& e = exams(false);
  const auto r = osteomap::refine_rigid_intensity(e.fu_img, e.fu_lab, e.fu_img, e.fu_lab, 1,
                                                  perturbed(RigidTransform{}));
  REQUIRE(r.ok());
  CHECK(max_error_mm(r.transform, RigidTransform{}) < 1e-3);
  CHECK(r.rms_final < 1e-4);
}

TEST_CASE("intensity refinement: a carved cavity does not pull the fit", "[register_intensity]") {
  const Exams& e = exams(true);
  const auto r =
      osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, perturbed(truth()));
  INFO(describe_outcome(r.status, r.reason)
       << ": error " << osteomap::rotation_angle_deg(r.transform, truth()) << " deg, "
       << max_error_mm(r.transform, truth()) << " mm; inliers " << r.inlier_fraction);
  REQUIRE(r.ok());
  CHECK(osteomap::rotation_angle_deg(r.transform, truth()) < 0.1);
  CHECK(max_error_mm(r.transform, truth()) < 0.04);
  CHECK(r.inlier_fraction < 1.0);  // the cavity's voxels are outliers
  // Without the robust kernel (a huge scale floor: every weight ≈ 1) the cavity drags the fit.
  IntensityRefinementOptions ls;
  ls.min_kernel_scale = 1e3;
  const auto q =
      osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, perturbed(truth()), ls);
  CHECK(max_error_mm(q.refined, truth()) > 2 * max_error_mm(r.transform, truth()));
}

TEST_CASE("intensity refinement: the harmonisation map is applied to the follow-up", "[register_intensity]") {
  const Exams& e = exams(false);
  ImageVolume dim = e.fu_img;  // a follow-up scanned with half the gain and an offset
  for (float& v : dim.data) v = 0.5f * v + 0.2f;
  IntensityRefinementOptions h;
  h.followup_scale = 2.0;
  h.followup_offset = -0.4;
  const auto a =
      osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, perturbed(truth()));
  const auto b =
      osteomap::refine_rigid_intensity(e.base_img, e.base_lab, dim, e.fu_lab, 1, perturbed(truth()), h);
  REQUIRE(b.ok());
  CHECK(max_error_mm(a.transform, b.transform) < 1e-4);
  // Unmapped, the contrast mismatch leaves the residuals large.
  const auto c =
      osteomap::refine_rigid_intensity(e.base_img, e.base_lab, dim, e.fu_lab, 1, perturbed(truth()));
  CHECK(c.rms_final > 10 * a.rms_final);
}

TEST_CASE("intensity refinement: fitting the follow-up's gain and offset per bone", "[register_intensity]") {
  const Exams& e = exams(true);
  ImageVolume other = e.fu_img;  // another scanner setting: 0.7 × the gain, + 0.1
  for (float& v : other.data) v = 0.7f * v + 0.1f;
  IntensityRefinementOptions fit;
  fit.fit_intensity_map = true;
  const auto r =
      osteomap::refine_rigid_intensity(e.base_img, e.base_lab, other, e.fu_lab, 1, perturbed(truth()), fit);
  INFO(describe_outcome(r.status, r.reason) << ": gain " << r.gain << ", offset " << r.offset << "; error "
                                            << osteomap::rotation_angle_deg(r.transform, truth()) << " deg, "
                                            << max_error_mm(r.transform, truth()) << " mm");
  REQUIRE(r.ok());
  CHECK(r.gain == Approx(1 / 0.7).epsilon(0.01));
  CHECK(r.offset == Approx(-0.1 / 0.7).margin(0.01));
  CHECK(osteomap::rotation_angle_deg(r.transform, truth()) < 0.1);
  CHECK(max_error_mm(r.transform, truth()) < 0.04);
  // On the same contrast the fitted map stays the identity and the motion as without fitting.
  const auto same = osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1,
                                                     perturbed(truth()), fit);
  const auto plain =
      osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, perturbed(truth()));
  REQUIRE(same.ok());
  CHECK(same.gain == Approx(1.0).margin(0.01));
  CHECK(same.offset == Approx(0.0).margin(0.01));
  CHECK(plain.gain == 1.0);
  CHECK(max_error_mm(same.transform, plain.transform) < 0.01);
}

TEST_CASE("intensity refinement: failures are reported and the initial transform kept",
          "[register_intensity]") {
  const Exams& e = exams(false);
  const RigidTransform start = perturbed(truth());
  IntensityRefinementOptions tight;
  tight.max_change_mm = 0.05;
  const auto r =
      osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, start, tight);
  CHECK_FALSE(r.ok());
  CHECK(r.status == RegistrationStatus::Failed);
  CHECK(r.reason.find("moved") != std::string::npos);
  CHECK(r.transform.matrix() == start.matrix());
  CHECK(r.change_mm > 0.05);

  IntensityRefinementOptions one;
  one.max_iterations = 1;
  const auto s = osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, start, one);
  CHECK_FALSE(s.ok());
  CHECK(s.status == RegistrationStatus::Failed);
  CHECK(s.reason.find("did not converge") != std::string::npos);

  // The bone mapped far outside the baseline image.
  const RigidTransform away =
      compose(RigidTransform::from_axis_angle(Vec3::UnitX(), 0, Vec3(200, 0, 0)), start);
  const auto o = osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, away);
  CHECK_FALSE(o.ok());
  CHECK(o.status == RegistrationStatus::Failed);
  CHECK(o.reason.find("outside the other exam's image") != std::string::npos);

  CHECK_THROWS_AS(osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 7, start),
                  osteomap::InvalidInput);
  LabelVolume other(osteomap::Grid::axis_aligned({64, 48, 32}, Vec3(0.4, 0.4, 0.8)), 0);
  CHECK_THROWS_AS(osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, other, 1, start),
                  osteomap::InvalidInput);
  IntensityRefinementOptions bad;
  bad.smoothing_sigma_vox = -1;
  CHECK_THROWS_AS(osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, start, bad),
                  osteomap::InvalidInput);
  bad = {};
  bad.ring_voxels = 9;
  CHECK_THROWS_AS(osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, start, bad),
                  osteomap::InvalidInput);
}

TEST_CASE("intensity refinement: one thread or many give the same bytes", "[register_intensity]") {
  const Exams& e = exams(true);
  const auto many =
      osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, perturbed(truth()));
  osteomap::ThreadLimit one(1);
  const auto single =
      osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1, perturbed(truth()));
  CHECK(single.transform.matrix() == many.transform.matrix());
  CHECK(single.iterations == many.iterations);
  CHECK(single.rms_final == many.rms_final);
  IntensityRefinementOptions serial;
  serial.parallel = false;
  const auto s = osteomap::refine_rigid_intensity(e.base_img, e.base_lab, e.fu_img, e.fu_lab, 1,
                                                  perturbed(truth()), serial);
  CHECK(s.transform.matrix() == many.transform.matrix());
}

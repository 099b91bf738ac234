// Tests of algorithms/register_rigid: analytic surfaces (bone-like blob without symmetry, ellipsoid, sphere)
// moved by known rigid motions and recovered; an erosion-like dent that robust (Tukey or trimmed) ICP ignores
// and plain least squares does not; a dilation that the offset-invariant fit ignores; principal-axis sign
// candidates; thread-count independence; failure reporting and bad input. Oracles: the known transform
// (rotation angle of R·R_trueᵀ, displacement of the moving vertices). OSTEOMAP_REALDATA_REPORT=1 prints the
// measured errors, iterations and times.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

#include "osteomap/algorithms/register_rigid.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/parallel.h"
#include "support.h"
#include "synthetic_shapes.h"

using namespace osteomap;
using osteomap::test::bone_radius;
using osteomap::test::report_enabled;
using osteomap::test::star_mesh;

namespace {

// moving = truth⁻¹(fixed): truth maps the moving copy back onto the fixed mesh.
Mesh moved_copy(const Mesh& fixed, const RigidTransform& truth) {
  Mesh m = fixed;
  transform_mesh(m, truth.inverse());
  return m;
}

struct Errors {
  double angle_deg, max_mm, rms_mm;
};
Errors errors(const RigidRegistrationResult& r, const RigidTransform& truth, const Mesh& moving) {
  const Displacement d = displacement(r.transform, truth, moving);
  return {rotation_angle_deg(r.transform, truth), d.max_mm, d.rms_mm};
}

void report(const char* what, const RigidRegistrationResult& r, const Errors& e, double ms = -1) {
  if (!report_enabled()) return;
  std::printf("%-44s %-8s cand %-8s it %3d%s err %.2e deg  max %.2e mm  rms %.2e mm  rmse %.2e  inl %.4f%s",
              what, r.ok() ? "ok" : "FAILED", r.candidates[std::size_t(r.candidate)].name.c_str(),
              r.iterations, r.settled ? "s" : " ", e.angle_deg, e.max_mm, e.rms_mm, r.rmse_mm,
              r.inlier_fraction, ms >= 0 ? "" : "\n");
  if (ms >= 0) std::printf("  %.0f ms\n", ms);
}

bool same_bytes(const RigidTransform& a, const RigidTransform& b) {
  return std::memcmp(a.rotation.data(), b.rotation.data(), sizeof(double) * 9) == 0 &&
         std::memcmp(a.translation.data(), b.translation.data(), sizeof(double) * 3) == 0;
}

const Vec3 kBoneDentDir = Vec3(0.6, 0.5, 0.6);  // on the largest bump: a dent where it pulls the most

}  // namespace

TEST_CASE("register_rigid: RigidTransform helpers", "[registration]") {
  const RigidTransform a = RigidTransform::from_axis_angle(Vec3(1, 2, 3), 0.4, Vec3(1, -2, 3));
  const RigidTransform b = RigidTransform::about_point(Vec3(-1, 0, 2), 1.1, Vec3(5, 5, 5), Vec3(0.5, 0, 0));
  const Vec3 p(3, -1, 7);
  CHECK((a.inverse().apply(a.apply(p)) - p).norm() < 1e-12);
  CHECK(((a * b).apply(p) - a.apply(b.apply(p))).norm() < 1e-12);
  CHECK((b.apply(Vec3(5, 5, 5)) - Vec3(5.5, 5, 5)).norm() < 1e-12);  // the centre stays, then the shift
  CHECK((a.matrix() * p.homogeneous()).head<3>().isApprox(a.apply(p)));
  for (double deg : {1e-6, 0.001, 0.2, 30.0, 90.0, 179.0, 179.9999}) {
    const RigidTransform r = RigidTransform::from_axis_angle(Vec3(0.3, -0.4, 0.8), deg * M_PI / 180.0);
    CHECK(rotation_angle_deg(r.rotation) == Approx(deg).epsilon(1e-9));
    CHECK(rotation_angle_deg(compose(r, a), a) == Approx(deg).epsilon(1e-8));
  }
  CHECK(rotation_angle_deg(Mat3(Mat3::Identity())) == 0.0);
  // Displacement of a translation is its length at every point; of a rotation about the origin, 2 r sin(θ/2).
  const std::vector<Vec3> pts = {Vec3(10, 0, 0), Vec3(0, 0, 0)};
  const Displacement dt =
      displacement(RigidTransform::from_axis_angle(Vec3(0, 0, 1), 0, Vec3(0, 3, 4)), {}, pts);
  CHECK(dt.max_mm == Approx(5.0));
  CHECK(dt.rms_mm == Approx(5.0));
  const Displacement dr = displacement(RigidTransform::from_axis_angle(Vec3(0, 0, 1), M_PI / 3), {}, pts);
  CHECK(dr.max_mm == Approx(10.0));
  CHECK(dr.rms_mm == Approx(10.0 / std::sqrt(2.0)));
  CHECK_THROWS_AS(displacement(a, b, std::vector<Vec3>{}), InvalidInput);
}

TEST_CASE("register_rigid: principal axes of an ellipsoid", "[registration]") {
  const Mesh e = star_mesh(30, osteomap::test::ellipsoid_radius(11, 8, 6.5), Vec3(3, -2, 40));
  const PrincipalAxes pa = principal_axes(e);
  CHECK((pa.centroid_mm - Vec3(3, -2, 40)).norm() < 1e-9);  // the cube sphere is centrally symmetric
  // Increasing eigenvalues: smallest along z (6.5), then y (8), largest along x (11).
  // (Within 1e-3 rad: the quads' diagonals make the tessellation only centrally symmetric.)
  CHECK(std::abs(pa.axes.col(0).dot(Vec3::UnitZ())) > std::cos(1e-3));
  CHECK(std::abs(pa.axes.col(1).dot(Vec3::UnitY())) > std::cos(1e-3));
  CHECK(std::abs(pa.axes.col(2).dot(Vec3::UnitX())) > std::cos(1e-3));
  CHECK(pa.axes.determinant() == Approx(1.0));
  CHECK(pa.eigenvalues_mm2[0] < pa.eigenvalues_mm2[1]);
  CHECK(pa.eigenvalues_mm2[1] < pa.eigenvalues_mm2[2]);
}

TEST_CASE("register_rigid: exact copies moved by known rotations (up to 20°) and shifts are recovered",
          "[registration]") {
  const Mesh fixed = star_mesh(40, bone_radius(), Vec3(12, -30, 85));  // 9602 vertices, off the origin
  const Vec3 c(12, -30, 85);
  const std::vector<RigidTransform> truths = {
      RigidTransform::about_point(Vec3(0, 0, 1), 5.0 * M_PI / 180, c, Vec3(0.5, 0, 0)),
      RigidTransform::about_point(Vec3(1, 1, 0), 12.0 * M_PI / 180, c, Vec3(-1, 2, 0.5)),
      RigidTransform::about_point(Vec3(0.2, -0.7, 0.4), 20.0 * M_PI / 180, c, Vec3(2, -3, 1.5)),
      RigidTransform::about_point(Vec3(-0.8, 0.1, 0.3), 17.0 * M_PI / 180, c + Vec3(10, 0, 0),
                                  Vec3(0, 0, -4)),
  };
  for (InitialAlignment init : {InitialAlignment::PrincipalAxes, InitialAlignment::Identity})
    for (std::size_t k = 0; k < truths.size(); ++k) {
      INFO("truth " << k << ", initial alignment " << to_string(init));
      const Mesh moving = moved_copy(fixed, truths[k]);
      RigidRegistrationOptions o;
      o.initial_alignment = init;
      const auto r = register_rigid(moving, fixed, o);
      const Errors e = errors(r, truths[k], moving);
      report((std::string("exact copy ") + std::to_string(k) + " " + to_string(init)).c_str(), r, e);
      CHECK(r.ok());
      CHECK(r.status == RegistrationStatus::Ok);
      CHECK(r.converged);
      CHECK(r.constrained_dofs == 6);
      CHECK(e.angle_deg < 1e-3);
      CHECK(e.max_mm < 1e-3);
      CHECK(r.rmse_mm < 1e-6);
      CHECK(r.inlier_fraction == Approx(1.0));
      CHECK(r.candidates.size() == (init == InitialAlignment::PrincipalAxes ? 5u : 1u));
    }
}

TEST_CASE("register_rigid: different tessellations of one surface (issue bar 0.1 mm, 0.2°)",
          "[registration]") {
  const Vec3 c(-20, 5, 60);
  const Mesh fixed = star_mesh(58, bone_radius(), c);  // 20186 vertices
  const Mesh shape = star_mesh(37, bone_radius(), c);  // 8216 vertices, a different sampling
  const RigidTransform truth =
      RigidTransform::about_point(Vec3(0.5, 0.3, -0.8), 15.0 * M_PI / 180, c, Vec3(3, 1, -2));
  const Mesh moving = moved_copy(shape, truth);
  const auto r = register_rigid(moving, fixed);
  const Errors e = errors(r, truth, moving);
  report("different tessellations", r, e);
  CHECK(r.ok());
  CHECK(e.angle_deg < 0.2);
  CHECK(e.max_mm < 0.1);
  CHECK(e.angle_deg < 0.05);  // what it actually reaches: chords of two samplings of one smooth surface
  CHECK(e.max_mm < 0.01);
}

TEST_CASE("register_rigid: a dent (10% of the surface, 2 mm deep) does not pull robust ICP",
          "[registration]") {
  const Vec3 c(12, -30, 85);
  const Mesh base = star_mesh(40, bone_radius(), c);
  Mesh dented = base;
  const auto moved = osteomap::test::carve_dent(dented, kBoneDentDir, 0.10, 2.0, c);
  REQUIRE(moved.size() > 500);
  const RigidTransform truth =
      RigidTransform::about_point(Vec3(0.2, -0.7, 0.4), 15.0 * M_PI / 180, c, Vec3(2, -3, 1.5));

  SECTION("dent in the moving copy, in the fixed copy") {
    for (int where = 0; where < 2; ++where) {
      INFO((where == 0 ? "dent in moving" : "dent in fixed"));
      const Mesh& fixed = where == 0 ? base : dented;
      const Mesh moving = moved_copy(where == 0 ? dented : base, truth);
      const auto robust = register_rigid(moving, fixed);  // defaults: Tukey, offset-invariant, untrimmed
      const Errors er = errors(robust, truth, moving);
      report(where == 0 ? "dent moving: defaults (Tukey)" : "dent fixed: defaults (Tukey)", robust, er);
      CHECK(robust.ok());
      CHECK(er.angle_deg < 0.1);
      CHECK(er.max_mm < 0.05);
      CHECK(er.angle_deg < 1e-3);  // what it reaches: the intact 90% fit exactly
      CHECK(er.max_mm < 1e-3);
      CHECK(robust.inlier_fraction > 0.88);
      CHECK(robust.inlier_fraction < 0.99);

      RigidRegistrationOptions plain;
      plain.trim_fraction = 1.0;
      plain.kernel = RobustKernel::None;
      const auto ls = register_rigid(moving, fixed, plain);
      const Errors el = errors(ls, truth, moving);
      report(where == 0 ? "dent moving: plain least squares" : "dent fixed: plain least squares", ls, el);
      CHECK((el.max_mm > 0.05 || el.angle_deg > 0.1));  // the dent pulls plain least squares off the bar
      CHECK(el.max_mm > 10 * er.max_mm);

      // Trimming instead of the kernel, and both.
      RigidRegistrationOptions trim_only = plain;
      trim_only.trim_fraction = 0.85;
      const auto rt = register_rigid(moving, fixed, trim_only);
      const Errors et = errors(rt, truth, moving);
      report("  trimmed 85% only", rt, et);
      CHECK(et.max_mm < 0.05);
      RigidRegistrationOptions both;
      both.trim_fraction = 0.9;
      const auto rk = register_rigid(moving, fixed, both);
      const Errors ek = errors(rk, truth, moving);
      report("  trimmed 90% + Tukey", rk, ek);
      CHECK(ek.max_mm < 0.05);
      RigidRegistrationOptions huber;
      huber.trim_fraction = 0.9;
      huber.kernel = RobustKernel::Huber;
      huber.kernel_c = 1.345;
      const auto rh = register_rigid(moving, fixed, huber);
      const Errors eh = errors(rh, truth, moving);
      report("  trimmed 90% + Huber", rh, eh);
      CHECK(eh.max_mm < 0.05);
    }
  }
}

TEST_CASE("register_rigid: a dilated follow-up with a dent (segmentation offset + erosion)",
          "[registration]") {
  // The follow-up segmentation is 0.3 mm larger everywhere (another threshold) and has lost 10% of its
  // surface 2 mm deep. The offset-invariant fit (default) registers the shape; fitting distances instead
  // lets the offset trade against a motion. Both the symmetric and the one-way correspondences are run.
  const Vec3 c(12, -30, 85);
  const auto bone = bone_radius();
  Mesh followup = star_mesh(40, bone, c);
  osteomap::test::offset_along_normals(followup, 0.3);
  osteomap::test::carve_dent(followup, kBoneDentDir, 0.10, 2.0, c);
  const Mesh baseline_shape = star_mesh(34, bone, c);
  const RigidTransform truth =
      RigidTransform::about_point(Vec3(0.3, 0.9, -0.2), 12.0 * M_PI / 180, c, Vec3(-2, 1, 3));
  const Mesh baseline = moved_copy(baseline_shape, truth);
  for (bool symmetric : {false, true}) {
    INFO("symmetric " << symmetric);
    RigidRegistrationOptions o;
    o.symmetric = symmetric;
    const auto r = register_rigid(baseline, followup, o);
    const Errors e = errors(r, truth, baseline);
    report(symmetric ? "dilated + dent, symmetric" : "dilated + dent", r, e);
    CHECK(r.ok());
    CHECK(e.angle_deg < 0.2);  // the bar ...
    CHECK(e.max_mm < 0.1);
    CHECK(e.angle_deg < 0.02);  // ... and what it reaches (two tessellations, an offset to O(h²κ))
    CHECK(e.max_mm < 0.005);
    CHECK(r.offset_mm == Approx(-0.3).margin(0.01));  // the baseline lies 0.3 mm inside, along the normals
    o.offset_invariant = false;
    const auto rd = register_rigid(baseline, followup, o);
    const Errors ed = errors(rd, truth, baseline);
    report(symmetric ? "  distance fit, symmetric" : "  distance fit", rd, ed);
    CHECK(rd.offset_mm == 0.0);
    CHECK(ed.max_mm > 10 * e.max_mm);  // the distance fit trades the offset against a motion
  }
}

TEST_CASE("register_rigid: principal-axis sign candidates resolve large rotations of an asymmetric bone",
          "[registration]") {
  const Vec3 c(0, 0, 0);
  const Mesh fixed = star_mesh(30, bone_radius(), Vec3(40, 10, -5));
  const PrincipalAxes pa = principal_axes(fixed);
  // 180° about each principal axis (the axes coincide, only the signs differ), and two generic large turns.
  const std::vector<RigidTransform> truths = {
      RigidTransform::about_point(pa.axes.col(0), M_PI, pa.centroid_mm, Vec3(25, -10, 5)),
      RigidTransform::about_point(pa.axes.col(1), M_PI, pa.centroid_mm, Vec3(0, 30, 0)),
      RigidTransform::about_point(pa.axes.col(2), M_PI, pa.centroid_mm, Vec3(-5, -5, 20)),
      RigidTransform::about_point(Vec3(1, 2, -1), 2.1, pa.centroid_mm, Vec3(8, 0, 0)),
      RigidTransform::about_point(Vec3(-0.3, 0.2, 1), 2.8, Vec3(0, 0, 0), Vec3(0, 0, 0)),
  };
  int non_trivial_sign = 0;
  for (std::size_t k = 0; k < truths.size(); ++k) {
    INFO("truth " << k);
    const Mesh moving = moved_copy(fixed, truths[k]);
    const auto r = register_rigid(moving, fixed);
    const Errors e = errors(r, truths[k], moving);
    report((std::string("large rotation ") + std::to_string(k)).c_str(), r, e);
    CHECK(r.ok());
    CHECK(e.angle_deg < 1e-3);
    CHECK(e.max_mm < 1e-3);
    const std::string& name = r.candidates[std::size_t(r.candidate)].name;
    CHECK(name.rfind("axes", 0) == 0);
    non_trivial_sign += name != "axes+++";
    // Starting from the identity alone does not get there.
    RigidRegistrationOptions id;
    id.initial_alignment = InitialAlignment::Identity;
    id.max_iterations = 10;  // (far-off poses make slow closest-point queries)
    const auto ri = register_rigid(moving, fixed, id);
    const Errors ei = errors(ri, truths[k], moving);
    CHECK((!ri.ok() || ei.angle_deg > 1.0));
  }
  CHECK(non_trivial_sign >= 2);  // the other sign patterns were needed, not only the first
}

TEST_CASE("register_rigid: symmetric shapes (ellipsoid, sphere) are aligned up to their symmetry",
          "[registration]") {
  const Vec3 c(5, 6, 7);
  SECTION("ellipsoid: the recovered motion differs from the truth by a symmetry of the ellipsoid") {
    const Mesh fixed = star_mesh(30, osteomap::test::ellipsoid_radius(11, 8, 6.5), c);
    for (double deg : {90.0, 160.0}) {
      INFO(deg << "°");
      const RigidTransform truth =
          RigidTransform::about_point(Vec3(0.1, 0.2, 1), deg * M_PI / 180, c, Vec3(4, 0, -2));
      const Mesh moving = moved_copy(fixed, truth);
      const auto r = register_rigid(moving, fixed);
      CHECK(r.ok());
      CHECK(r.rmse_mm < 1e-6);
      // sym = result ∘ truth⁻¹ maps the ellipsoid onto itself: a proper diag(±1) about its centre.
      const RigidTransform sym = compose(r.transform, truth.inverse());
      double best = 180.0;
      for (Vec3 s : {Vec3(1, 1, 1), Vec3(1, -1, -1), Vec3(-1, 1, -1), Vec3(-1, -1, 1)}) {
        RigidTransform t;
        t.rotation = s.asDiagonal();
        best = std::min(best, rotation_angle_deg(sym, t));
      }
      CHECK(best < 1e-3);
      CHECK((sym.apply(c) - c).norm() < 1e-3);
    }
  }
  SECTION("sphere: rotations are unconstrained, the centre is recovered, the surfaces coincide") {
    for (int n : {24, 40}) {
      INFO("n = " << n);
      const Mesh fixed = star_mesh(n, osteomap::test::sphere_radius(9), c);
      const RigidTransform truth = RigidTransform::about_point(Vec3(1, 0, 1), 0.3, c, Vec3(2, -1, 3));
      const Mesh moving = moved_copy(fixed, truth);
      const auto r = register_rigid(moving, fixed);
      INFO(describe_outcome(r.status, r.reason));
      CHECK(r.ok());
      CHECK(r.constrained_dofs == 3);  // only the translation: the facets do not fix a rotation
      const double centre_err = (r.transform.apply(truth.inverse().apply(c)) - c).norm();
      CHECK(centre_err < 1e-3);
      CHECK(r.rmse_mm < 0.05);  // the facets of two rotated copies: within the sagitta (≈ 0.04 mm at n = 24)
      if (report_enabled())
        std::printf("sphere n=%d: constrained dofs %d, iterations %d, centre error %.2e mm, rmse %.2e mm\n",
                    n, r.constrained_dofs, r.iterations, centre_err, r.rmse_mm);
    }
  }
}

TEST_CASE("register_rigid: identical bytes for any thread count", "[registration]") {
  const Vec3 c(12, -30, 85);
  Mesh dented = star_mesh(40, bone_radius(), c);
  osteomap::test::carve_dent(dented, kBoneDentDir, 0.10, 2.0, c);
  const Mesh fixed = star_mesh(33, bone_radius(), c);
  const RigidTransform truth = RigidTransform::about_point(Vec3(1, -1, 0.5), 0.25, c, Vec3(1, 2, 3));
  const Mesh moving = moved_copy(dented, truth);
  RigidRegistrationResult ref;
  {
    ThreadLimit one(1);
    ref = register_rigid(moving, fixed);
  }
  RigidRegistrationOptions serial;
  serial.parallel = false;
  const RigidRegistrationResult rs = register_rigid(moving, fixed, serial);
  RigidRegistrationResult r2;
  {
    ThreadLimit two(2);
    r2 = register_rigid(moving, fixed);
  }
  // The symmetric variant too.
  RigidRegistrationOptions sym;
  sym.symmetric = true;
  RigidRegistrationResult s1;
  {
    ThreadLimit one(1);
    s1 = register_rigid(moving, fixed, sym);
  }
  const RigidRegistrationResult s2 = register_rigid(moving, fixed, sym);
  CHECK(same_bytes(s1.transform, s2.transform));
  CHECK(s1.iterations == s2.iterations);
  const RigidRegistrationResult rall = register_rigid(moving, fixed);
  for (const RigidRegistrationResult* r :
       std::initializer_list<const RigidRegistrationResult*>{&rs, &r2, &rall}) {
    CHECK(same_bytes(r->transform, ref.transform));
    CHECK(r->iterations == ref.iterations);
    CHECK(std::memcmp(&r->rmse_mm, &ref.rmse_mm, sizeof(double)) == 0);
    CHECK(std::memcmp(&r->inlier_fraction, &ref.inlier_fraction, sizeof(double)) == 0);
    CHECK(r->candidate == ref.candidate);
    for (std::size_t k = 0; k < ref.candidates.size(); ++k)
      CHECK(std::memcmp(&r->candidates[k].score_mm, &ref.candidates[k].score_mm, sizeof(double)) == 0);
  }
}

TEST_CASE("register_rigid: a registration that fails its checks says so", "[registration]") {
  const Mesh bone = star_mesh(20, bone_radius());
  SECTION("disjoint meshes far apart, no correspondence within the cap") {
    Mesh far = bone;
    transform_mesh(far, RigidTransform::from_axis_angle(Vec3(0, 0, 1), 0.0, Vec3(100, 0, 0)));
    RigidRegistrationOptions o;
    o.initial_alignment = InitialAlignment::Identity;
    o.max_correspondence_mm = 5.0;
    const auto r = register_rigid(far, bone, o);
    CHECK(!r.ok());
    CHECK_THAT(describe_outcome(r.status, r.reason),
               Catch::StartsWith("failed: no correspondences within 5 mm"));
    CHECK(r.inlier_fraction == 0.0);
  }
  SECTION("different shapes: the inlier and RMSE checks fail") {
    const Mesh ball = star_mesh(20, osteomap::test::sphere_radius(5));
    const auto r = register_rigid(ball, bone);
    CHECK(!r.ok());
    CHECK_THAT(describe_outcome(r.status, r.reason),
               Catch::StartsWith("failed:") && Catch::Contains("inlier fraction"));
  }
  SECTION("too few iterations: not converged") {
    const Mesh moving = moved_copy(bone, RigidTransform::from_axis_angle(Vec3(1, 0, 0), 0.3, Vec3(1, 1, 1)));
    RigidRegistrationOptions o;
    o.initial_alignment = InitialAlignment::Identity;
    o.max_iterations = 2;
    const auto r = register_rigid(moving, bone, o);
    CHECK(!r.ok());
    CHECK(!r.converged);
    CHECK(r.iterations == 2);
    CHECK_THAT(describe_outcome(r.status, r.reason), Catch::Contains("not converged after 2 iterations"));
    o.require_convergence = false;
    const RigidRegistrationResult again = register_rigid(moving, bone, o);
    CHECK_THAT(describe_outcome(again.status, again.reason), !Catch::Contains("not converged"));
  }
  SECTION("a given start") {
    const RigidTransform truth = RigidTransform::from_axis_angle(Vec3(1, 0, 0), 2.5, Vec3(1, 1, 1));
    const Mesh moving = moved_copy(bone, truth);
    RigidRegistrationOptions o;
    o.initial_alignment = InitialAlignment::Given;
    o.initial = compose(RigidTransform::from_axis_angle(Vec3(0, 1, 1), 0.05), truth);  // ≈ 3° off
    const auto r = register_rigid(moving, bone, o);
    CHECK(r.ok());
    CHECK(r.candidates.size() == 1);
    CHECK(r.candidates[0].name == "given");
    CHECK(rotation_angle_deg(r.transform, truth) < 1e-3);
  }
}

TEST_CASE("register_rigid: bad input is rejected with typed exceptions", "[registration]") {
  const Mesh bone = star_mesh(6, bone_radius());
  Mesh empty;
  CHECK_THROWS_AS(register_rigid(empty, bone), InvalidInput);
  CHECK_THROWS_AS(register_rigid(bone, empty), InvalidInput);
  Mesh nan = bone;
  nan.point(*nan.vertices().begin()) = Point3(std::nan(""), 0, 0);
  CHECK_THROWS_WITH(register_rigid(nan, bone), Catch::Contains("non-finite"));
  CHECK_THROWS_AS(register_rigid(bone, nan), InvalidInput);
  Mesh quad;
  {
    const auto a = quad.add_vertex(Point3(0, 0, 0)), b = quad.add_vertex(Point3(1, 0, 0)),
               c = quad.add_vertex(Point3(1, 1, 0)), d = quad.add_vertex(Point3(0, 1, 0)),
               e = quad.add_vertex(Point3(0, 0, 1));
    quad.add_face(a, b, c, d);
    quad.add_face(a, e, b);
  }
  CHECK_THROWS_WITH(register_rigid(quad, bone), Catch::Contains("not a triangle"));
  Mesh tri;
  tri.add_face(tri.add_vertex(Point3(0, 0, 0)), tri.add_vertex(Point3(1, 0, 0)),
               tri.add_vertex(Point3(0, 1, 0)));
  CHECK_THROWS_WITH(register_rigid(tri, bone), Catch::Contains("at least 4"));
  auto bad = [&](auto edit) {
    RigidRegistrationOptions o;
    edit(o);
    return register_rigid(bone, bone, o);
  };
  CHECK_THROWS_AS(bad([](auto& o) { o.trim_fraction = 0; }), InvalidInput);
  CHECK_THROWS_AS(bad([](auto& o) { o.trim_fraction = 1.5; }), InvalidInput);
  CHECK_THROWS_AS(bad([](auto& o) { o.max_iterations = 0; }), InvalidInput);
  CHECK_THROWS_AS(bad([](auto& o) { o.max_correspondence_mm = -1; }), InvalidInput);
  CHECK_THROWS_AS(bad([](auto& o) { o.rotation_tolerance_rad = 0; }), InvalidInput);
  CHECK_THROWS_AS(bad([](auto& o) { o.kernel_c = std::nan(""); }), InvalidInput);
  CHECK_THROWS_AS(bad([](auto& o) { o.initial.rotation(0, 0) = 2.0; }), InvalidInput);
  CHECK_THROWS_AS(bad([](auto& o) { o.initial.rotation = -Mat3::Identity(); }),
                  InvalidInput);  // a reflection
  CHECK_NOTHROW(bad([](auto&) {}));
}

TEST_CASE("register_rigid: time per registration of a ~20k-vertex bone with a dent", "[registration]") {
  // Two samplings of one surface (20186 and 19496 vertices), a dent in the moving one, 20° and 4 mm apart.
  const Vec3 c(12, -30, 85);
  const Mesh fixed = star_mesh(58, bone_radius(), c);
  Mesh dented = star_mesh(57, bone_radius(), c);
  osteomap::test::carve_dent(dented, kBoneDentDir, 0.10, 2.0, c);
  const RigidTransform truth =
      RigidTransform::about_point(Vec3(0.2, -0.7, 0.4), 20.0 * M_PI / 180, c, Vec3(2, -3, 1.5));
  const Mesh moving = moved_copy(dented, truth);
  for (InitialAlignment init : {InitialAlignment::PrincipalAxes, InitialAlignment::Identity}) {
    RigidRegistrationOptions o;
    o.initial_alignment = init;
    const auto t0 = std::chrono::steady_clock::now();
    const auto r = register_rigid(moving, fixed, o);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    const Errors e = errors(r, truth, moving);
    report((std::string("20k vertices, dent, 20 deg, ") + to_string(init)).c_str(), r, e, ms);
    CHECK(r.ok());
    CHECK(e.angle_deg < 0.1);
    CHECK(e.max_mm < 0.05);
  }
}

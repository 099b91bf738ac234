// internal/robust_gauss_newton.h: the normal equations against a direct product, the eigenvector solve
// against closed-form (pseudo-inverse) least squares, the rigid increment against Rodrigues' formula, and
// the whole step recovering a known rigid motion of a point-to-plane problem.
#include <Eigen/QR>
#include <Eigen/SVD>
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "internal/robust_gauss_newton.h"

using namespace osteomap;

namespace {

using Vec6 = Eigen::Matrix<double, 6, 1>;

struct Problem {
  Eigen::MatrixXd j;  // n × N
  Eigen::VectorXd w, r;
};

Problem random_problem(int n, int cols, std::uint32_t seed) {
  std::mt19937 g(seed);
  std::normal_distribution<double> nd;
  std::uniform_real_distribution<double> ud(0.1, 2.0);
  Problem p{Eigen::MatrixXd(n, cols), Eigen::VectorXd(n), Eigen::VectorXd(n)};
  for (int i = 0; i < n; ++i) {
    for (int c = 0; c < cols; ++c) p.j(i, c) = nd(g);
    p.w[i] = ud(g);
    p.r[i] = nd(g);
  }
  return p;
}

template <int N>
internal::NormalEquations<N> accumulate(const Problem& p, std::size_t chunk, bool parallel) {
  return internal::accumulate_normal_equations<N>(
      std::size_t(p.j.rows()), chunk, parallel,
      [&](std::size_t t, Eigen::Matrix<double, N, 1>& row, double& w, double& r) {
        row = p.j.row(Eigen::Index(t)).transpose();
        w = p.w[Eigen::Index(t)];
        r = p.r[Eigen::Index(t)];
        return true;
      });
}

}  // namespace

TEST_CASE("robust Gauss-Newton: weights", "[robust_gauss_newton]") {
  CHECK(internal::tukey_weight(0.0) == 1.0);
  CHECK(internal::tukey_weight(0.5) == Approx(0.5625));
  CHECK(internal::tukey_weight(-0.5) == internal::tukey_weight(0.5));
  CHECK(internal::tukey_weight(1.0) == 0.0);
  CHECK(internal::tukey_weight(-3.0) == 0.0);
  CHECK(internal::tukey_weight(std::nan("")) == 0.0);
  CHECK(internal::tukey_weight(std::nextafter(1.0, 0.0)) > 0.0);  // zero exactly from |u| = 1 on
  CHECK(internal::huber_weight(0.7) == 1.0);
  CHECK(internal::huber_weight(-1.0) == 1.0);
  CHECK(internal::huber_weight(4.0) == 0.25);
  CHECK(internal::huber_weight(-4.0) == 0.25);
}

TEST_CASE("robust Gauss-Newton: normal equations equal JᵀWJ and JᵀWr, chunks and threads",
          "[robust_gauss_newton]") {
  const Problem p = random_problem(10007, 8, 3);
  const Eigen::MatrixXd a = p.j.transpose() * p.w.asDiagonal() * p.j;
  const Eigen::VectorXd b = p.j.transpose() * (p.w.array() * p.r.array()).matrix();
  const auto serial = accumulate<8>(p, 0, false);
  CHECK((serial.a - a).cwiseAbs().maxCoeff() <= 1e-9 * a.cwiseAbs().maxCoeff());
  CHECK((serial.b - b).cwiseAbs().maxCoeff() <= 1e-9 * b.cwiseAbs().maxCoeff());
  CHECK(serial.a == serial.a.transpose());
  // Fixed chunks: the same bytes serially or in parallel; against one chunk, rounding only.
  const auto chunked = accumulate<8>(p, 1000, false), parallel = accumulate<8>(p, 1000, true);
  CHECK(chunked.a == parallel.a);
  CHECK(chunked.b == parallel.b);
  CHECK((chunked.a - serial.a).cwiseAbs().maxCoeff() <= 1e-10 * a.cwiseAbs().maxCoeff());
  // Rows left out count for nothing.
  const auto even = internal::accumulate_normal_equations<8>(
      std::size_t(p.j.rows()), 0, false,
      [&](std::size_t t, Eigen::Matrix<double, 8, 1>& row, double& w, double& r) {
        if (t % 2) return false;
        row = p.j.row(Eigen::Index(t)).transpose();
        w = p.w[Eigen::Index(t)];
        r = p.r[Eigen::Index(t)];
        return true;
      });
  Eigen::MatrixXd ae = Eigen::MatrixXd::Zero(8, 8);
  for (Eigen::Index t = 0; t < p.j.rows(); t += 2) ae += p.w[t] * p.j.row(t).transpose() * p.j.row(t);
  CHECK((even.a - ae).cwiseAbs().maxCoeff() <= 1e-9 * ae.cwiseAbs().maxCoeff());
  // No rows: zeros.
  const auto none = accumulate<8>(random_problem(0, 8, 1), 4096, true);
  CHECK(none.a.isZero(0));
  CHECK(none.b.isZero(0));
}

TEST_CASE("robust Gauss-Newton: the solve is weighted least squares, minimum-norm when degenerate",
          "[robust_gauss_newton]") {
  Problem p = random_problem(500, 6, 5);
  Eigen::VectorXd sw = p.w.array().sqrt();
  SECTION("full rank: z = argmin |W^½ (J z + r)|") {
    const auto eq = accumulate<6>(p, 0, false);
    int kept = -1;
    const Vec6 z = internal::solve_nondegenerate(eq.a, eq.b, 1e-6, kept);
    const Eigen::VectorXd ref =
        (sw.asDiagonal() * p.j).colPivHouseholderQr().solve(-(sw.array() * p.r.array()).matrix());
    CHECK(kept == 6);
    CHECK((z - ref).norm() <= 1e-12 * ref.norm());
    // The dynamic-size instantiation (register_intensity's) gives the same step.
    const Eigen::MatrixXd ad = eq.a;
    const Eigen::VectorXd bd = eq.b;
    int kd = -1;
    const Eigen::VectorXd zd = internal::solve_nondegenerate(ad, bd, 1e-6, kd);
    CHECK(kd == 6);
    CHECK((zd - z).norm() <= 1e-14 * z.norm());
  }
  SECTION("a direction the data do not see is left at zero (the pseudo-inverse solution)") {
    // Column 4 duplicates column 1: the direction e1 − e4 is unconstrained.
    p.j.col(4) = p.j.col(1);
    const auto eq = accumulate<6>(p, 0, false);
    int kept = -1;
    const Vec6 z = internal::solve_nondegenerate(eq.a, eq.b, 1e-9, kept);
    const Eigen::MatrixXd aw = sw.asDiagonal() * p.j;
    const Eigen::VectorXd ref =
        aw.completeOrthogonalDecomposition().pseudoInverse() * (-(sw.array() * p.r.array()).matrix());
    CHECK(kept == 5);
    CHECK((z - ref).norm() <= 1e-9 * ref.norm());
    CHECK(std::abs(z[1] - z[4]) <= 1e-12 * z.norm());
    // Nothing at all: no step.
    int k0 = -1;
    const Vec6 z0 = internal::solve_nondegenerate(Eigen::Matrix<double, 6, 6>::Zero().eval(),
                                                  Vec6::Zero().eval(), 1e-4, k0);
    CHECK(k0 == 0);
    CHECK(z0.isZero(0));
  }
}

TEST_CASE("robust Gauss-Newton: the rigid increment is the exact rotation about the centre",
          "[robust_gauss_newton]") {
  const Vec3 c(12.0, -3.0, 40.0), omega(0.02, -0.05, 0.03), delta(0.4, 0.1, -0.7);
  const double len = 25.0;
  Vec6 z;
  z << omega * len, delta;
  const internal::RigidIncrement inc = internal::rigid_increment(z, len, c);
  const double th = omega.norm();
  Mat3 k;
  const Vec3 u = omega / th;
  k << 0, -u.z(), u.y(), u.z(), 0, -u.x(), -u.y(), u.x(), 0;
  const Mat3 rodrigues = Mat3::Identity() + std::sin(th) * k + (1 - std::cos(th)) * k * k;
  CHECK(inc.angle_rad == Approx(th).epsilon(1e-15));
  CHECK(inc.shift_mm == Approx(delta.norm()).epsilon(1e-15));
  CHECK((inc.transform.rotation - rodrigues).cwiseAbs().maxCoeff() <= 1e-15);
  CHECK((inc.transform.apply(c) - (c + delta)).norm() <= 1e-13);
  // First order: y + ω × (y − c) + δ, to O(|ω|² |y − c|).
  const Vec3 y(30.0, 10.0, 25.0);
  CHECK((inc.transform.apply(y) - (y + omega.cross(y - c) + delta)).norm() <= th * th * (y - c).norm());
  // A zero step is the identity.
  const internal::RigidIncrement none = internal::rigid_increment(Vec6::Zero().eval(), len, c);
  CHECK(none.transform.rotation == Mat3::Identity());
  CHECK(none.transform.translation.isZero(0));
}

TEST_CASE("robust Gauss-Newton: point-to-plane steps recover a known rigid motion", "[robust_gauss_newton]") {
  // Fixed planes through q_i with normals n_i; moving points x_i = T⁻¹(q_i + t_i), t_i in the plane, so
  // that T puts every x_i on its plane. 5 % gross outliers, 5 mm off their plane, get Tukey weight 0.
  std::mt19937 g(17);
  std::normal_distribution<double> nd;
  const RigidTransform truth =
      RigidTransform::about_point(Vec3(0.3, -0.8, 0.5), 0.12, Vec3(5, 6, 7), Vec3(1.5, -0.8, 2.2));
  const RigidTransform inv = truth.inverse();
  const int n = 2000;
  std::vector<Vec3> x(n), q(n), nrm(n);
  for (int i = 0; i < n; ++i) {
    const Vec3 dir = Vec3(nd(g), nd(g), nd(g)).normalized();
    q[i] = Vec3(5, 6, 7) + 20.0 * dir;
    nrm[i] = (dir + 0.3 * Vec3(nd(g), nd(g), nd(g))).normalized();
    Vec3 t = Vec3(nd(g), nd(g), nd(g));
    t -= t.dot(nrm[i]) * nrm[i];
    x[i] = inv.apply(q[i] + 0.5 * t);
    if (i % 20 == 0) x[i] = inv.apply(q[i] + 5.0 * nrm[i]);
  }
  RigidTransform T;
  for (int it = 0; it < 30; ++it) {
    std::vector<Vec3> xt(n);
    Vec3 c = Vec3::Zero();
    for (int i = 0; i < n; ++i) c += (xt[i] = T.apply(x[i]));
    c /= double(n);
    const auto eq = internal::accumulate_normal_equations<6>(
        std::size_t(n), 256, true, [&](std::size_t i, Vec6& j, double& w, double& r) {
          r = (xt[i] - q[i]).dot(nrm[i]);
          w = internal::tukey_weight(r / 2.0);
          internal::set_rigid_jacobian(j, xt[i] - c, nrm[i], 20.0);
          return w > 0;
        });
    int kept = 0;
    const Vec6 z = internal::solve_nondegenerate(eq.a, eq.b, 1e-6, kept);
    REQUIRE(kept == 6);
    const internal::RigidIncrement inc = internal::rigid_increment(z, 20.0, c);
    T = compose(inc.transform, T);
    if (inc.angle_rad < 1e-12 && inc.shift_mm < 1e-11) break;
  }
  CHECK(rotation_angle_deg(T, truth) <= 1e-8);
  CHECK((T.translation - truth.translation).norm() <= 1e-8);
}

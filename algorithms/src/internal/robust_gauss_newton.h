#pragma once
// One robust Gauss–Newton step of the rigid registrations (register_rigid's point-to-plane ICP,
// register_intensity's intensity refinement): robust weights, weighted normal equations summed in a fixed
// order, their solution over the eigenvectors with the directions the data do not determine left alone,
// and the exact rigid increment of the rotation-vector step.
//
// The unknowns start with the six of a rigid motion about a centre c, (ω·len, δ): y ↦ y + ω × (y − c) + δ
// to first order, the rotation scaled by a length len (mm) so that all six are millimetres and the
// eigenvalue ratio compares like with like. Further unknowns (an offset, an intensity gain) follow.
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "internal/loops.h"
#include "osteomap/algorithms/register_rigid.h"

namespace osteomap::internal {

//! Tukey's biweight w(u) = (1 − u²)² for |u| < 1, else 0 (u = residual / scale).
inline double tukey_weight(double u) {
  if (!(std::abs(u) < 1.0)) return 0.0;
  const double t = 1.0 - u * u;
  return t * t;
}

//! Huber's weight w(u) = 1 for |u| ≤ 1, else 1/|u|.
inline double huber_weight(double u) {
  const double a = std::abs(u);
  return a <= 1.0 ? 1.0 : 1.0 / a;
}

//! Weighted normal equations of N unknowns: a = Σ w J Jᵀ, b = Σ w r J.
template <int N>
struct NormalEquations {
  using Matrix = Eigen::Matrix<double, N, N>;
  using Vector = Eigen::Matrix<double, N, 1>;
  Matrix a = Matrix::Zero();  //!< only its lower triangle while rows are added
  Vector b = Vector::Zero();
  void add(const Vector& j, double w, double r) {
    a.template selfadjointView<Eigen::Lower>().rankUpdate(j, w);
    b += (w * r) * j;
  }
};

//! The first six Jacobian entries of a residual with gradient g (with respect to the moving point x,
//! mm⁻¹ times the residual's unit) under the motion above: ((x − c) × g) / len and g.
template <class Row>
inline void set_rigid_jacobian(Row& j, const Vec3& arm, const Vec3& g, double len) {
  j.template head<3>() = arm.cross(g) / len;
  j.template segment<3>(3) = g;
}

//! The normal equations over the rows t = 0…n−1: row(t, J, w, r) fills every entry of J (N), the weight w
//! and the residual r, and returns false to leave the row out. Rows are summed in order within fixed
//! chunks of `chunk` rows (one chunk of all rows when chunk is 0), the chunks in parallel when asked, then
//! the chunk sums in chunk order: the same bytes for any thread count. The returned a is symmetric.
template <int N, class Row>
NormalEquations<N> accumulate_normal_equations(std::size_t n, std::size_t chunk, bool parallel, Row&& row) {
  if (chunk == 0) chunk = std::max<std::size_t>(n, 1);
  const std::size_t chunks = (n + chunk - 1) / chunk;
  std::vector<NormalEquations<N>> part(chunks);
  for_each_index(
      chunks, parallel,
      [&](std::size_t c) {
        NormalEquations<N>& e = part[c];
        typename NormalEquations<N>::Vector j;
        double w, r;
        for (std::size_t t = c * chunk; t < std::min(n, (c + 1) * chunk); ++t)
          if (row(t, j, w, r)) e.add(j, w, r);
      },
      1);
  NormalEquations<N> sum;
  for (const NormalEquations<N>& e : part) {
    sum.a += e.a;
    sum.b += e.b;
  }
  sum.a = sum.a.template selfadjointView<Eigen::Lower>();
  return sum;
}

//! The Gauss–Newton step z minimising |J z + r|² (weighted) within the well-determined directions:
//! z = −Σ_k (v_k · b / λ_k) v_k over the eigenpairs (λ_k, v_k) of the symmetric a with
//! λ_k > degenerate_ratio · λ_max (none when λ_max ≤ 0). The other directions — motions the data do not
//! determine, such as a sphere's rotations — are left at 0. `kept` receives the number of directions used.
//! Matrix: a fixed-size or dynamic Eigen matrix (the callers' types are kept: they set the rounding).
template <class Matrix, class Vector>
Vector solve_nondegenerate(const Matrix& a, const Vector& b, double degenerate_ratio, int& kept) {
  Eigen::SelfAdjointEigenSolver<Matrix> es(a);
  const double lmax = es.eigenvalues().maxCoeff();
  Vector z = Vector::Zero(b.size());
  kept = 0;
  for (int k = 0; k < int(b.size()); ++k) {
    const double l = es.eigenvalues()[k];
    if (!(l > degenerate_ratio * lmax) || !(lmax > 0)) continue;
    ++kept;
    z -= (es.eigenvectors().col(k).dot(b) / l) * es.eigenvectors().col(k);
  }
  return z;
}

//! The rigid increment of a step z = (ω·len, δ, …) about centre c, exact: y ↦ exp([ω]×)(y − c) + c + δ,
//! the rotation by |ω| about ω/|ω|.
struct RigidIncrement {
  RigidTransform transform;
  double angle_rad = 0.0;  //!< |ω|
  double shift_mm = 0.0;   //!< |δ|
};

template <class Vector>
RigidIncrement rigid_increment(const Vector& z, double len, const Vec3& c) {
  RigidIncrement inc;
  const Vec3 omega = z.template head<3>() / len, delta = z.template segment<3>(3);
  inc.angle_rad = omega.norm();
  if (inc.angle_rad > 0)
    inc.transform.rotation = Eigen::AngleAxisd(inc.angle_rad, omega / inc.angle_rad).toRotationMatrix();
  inc.transform.translation = c + delta - inc.transform.rotation * c;
  inc.shift_mm = delta.norm();
  return inc;
}

}  // namespace osteomap::internal

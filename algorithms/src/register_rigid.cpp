#include "osteomap/algorithms/register_rigid.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>

#include "internal/loops.h"
#include "internal/robust_gauss_newton.h"
#include "internal/surface_arrays.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/core/statistics.h"

namespace osteomap {

using internal::ClosestHint;
using internal::FaceTree;
using internal::SurfaceArrays;
using internal::to_point;
using internal::to_vec;

namespace {

using internal::for_each_index;
using internal::format_number;

using Vec7 = Eigen::Matrix<double, 7, 1>;

constexpr double kInf = std::numeric_limits<double>::infinity();

Mat3 orthonormalise(const Mat3& r) {
  Eigen::JacobiSVD<Mat3> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 u = svd.matrixU();
  const Mat3 v = svd.matrixV();
  if ((u * v.transpose()).determinant() < 0) u.col(2) = -u.col(2);
  return u * v.transpose();
}

void check_options(const RigidRegistrationOptions& o) {
  auto bad = [](const std::string& s) { throw InvalidInput("register_rigid: " + s); };
  if (o.candidate_iterations < 1) bad("candidate_iterations must be ≥ 1");
  if (o.candidate_vertices < 10) bad("candidate_vertices must be ≥ 10");
  if (o.max_iterations < 1) bad("max_iterations must be ≥ 1");
  if (!(o.rotation_tolerance_rad > 0)) bad("rotation tolerance must be > 0");
  if (!(o.translation_tolerance_mm > 0)) bad("translation tolerance must be > 0");
  if (!(o.settle_tolerance_mm >= 0)) bad("settle tolerance must be ≥ 0");
  if (o.settle_iterations < 1) bad("settle_iterations must be ≥ 1");
  if (!(o.max_correspondence_mm > 0)) bad("max correspondence distance must be > 0");
  if (!(o.trim_fraction > 0 && o.trim_fraction <= 1)) bad("trim fraction must be in (0, 1]");
  if (!(o.kernel_c > 0) || !std::isfinite(o.kernel_c)) bad("kernel_c must be a finite number > 0");
  if (!(o.min_kernel_scale_mm > 0)) bad("min kernel scale must be > 0");
  if (!(o.candidate_score_fraction > 0 && o.candidate_score_fraction <= 1))
    bad("candidate score fraction must be in (0, 1]");
  if (!(o.degenerate_ratio >= 0 && o.degenerate_ratio < 1)) bad("degenerate ratio must be in [0, 1)");
  if (!(o.inlier_distance_mm > 0)) bad("inlier distance must be > 0");
  if (!(o.min_inlier_fraction >= 0 && o.min_inlier_fraction <= 1))
    bad("min inlier fraction must be in [0, 1]");
  if (!(o.max_rmse_mm > 0)) bad("max RMSE must be > 0");
  const auto& r = o.initial.rotation;
  if (!r.allFinite() || !o.initial.translation.allFinite()) bad("initial transform is not finite");
  if ((r * r.transpose() - Mat3::Identity()).cwiseAbs().maxCoeff() > 1e-6 || r.determinant() < 0)
    bad("initial transform is not a proper rotation (RRᵀ ≠ I or det < 0)");
}

// Area-weighted second moments of the triangles: ∫_T x xᵀ dA = A/12 (Σ v vᵀ + (Σ v)(Σ v)ᵀ).
PrincipalAxes principal_axes_of(const SurfaceArrays& s, const std::string& what) {
  if (!(s.area_mm2 > 0)) throw InvalidInput(what + ": mesh has zero area");
  const Vec3 ref = s.point[0];  // moments about a point of the mesh (no cancellation far from the origin)
  Vec3 first = Vec3::Zero();
  Mat3 second = Mat3::Zero();
  for (const auto& t : s.tri) {
    const Vec3 a = s.point[t[0]] - ref, b = s.point[t[1]] - ref, c = s.point[t[2]] - ref;
    const double area = 0.5 * (b - a).cross(c - a).norm();
    const Vec3 sum = a + b + c;
    first += area * sum / 3.0;
    second +=
        area / 12.0 * (a * a.transpose() + b * b.transpose() + c * c.transpose() + sum * sum.transpose());
  }
  PrincipalAxes pa;
  pa.area_mm2 = s.area_mm2;
  const Vec3 m = first / s.area_mm2;
  pa.centroid_mm = ref + m;
  const Mat3 cov = second / s.area_mm2 - m * m.transpose();
  Eigen::SelfAdjointEigenSolver<Mat3> es(0.5 * (cov + cov.transpose()));
  pa.eigenvalues_mm2 = es.eigenvalues();
  pa.axes = es.eigenvectors();
  // Deterministic orientation of each axis (largest |component| positive), then right-handed.
  for (int k = 0; k < 3; ++k) {
    Eigen::Index i;
    pa.axes.col(k).cwiseAbs().maxCoeff(&i);
    if (pa.axes(i, k) < 0) pa.axes.col(k) = -pa.axes.col(k);
  }
  if (pa.axes.determinant() < 0) pa.axes.col(2) = -pa.axes.col(2);
  return pa;
}

// Per-vertex result of a closest-point query, in the fixed frame: x a point of the moving surface, n the
// unit normal used, r = (x − target)·n. Forward: x = T(p) for a moving vertex p, target its closest fixed
// point, n the fixed face's normal. Reverse: target a fixed vertex y, x = T(q') for the closest point q' of
// the moving surface to T⁻¹(y), n = R·(moving face normal). Either way x moves with T.
struct Match {
  Vec3 x;
  Vec3 n;    // 0 for a degenerate face
  double d;  // |x − target|
  double r;  // (x − target)·n
};

struct Step {
  bool ok = false;
  double rot = 0.0, trans = 0.0;  // |ω| rad, |δ| mm
  int rank = 0;
  double scale = 0.0;
  double offset = 0.0;  // estimated uniform normal offset o, mm
  double motion = 0.0;  // largest displacement of a moving vertex by the step, mm
};

// One direction of the correspondences: the vertices `subset` of src against the surface of dst.
struct Direction {
  const SurfaceArrays* src = nullptr;
  const SurfaceArrays* dst = nullptr;
  const FaceTree* tree = nullptr;  // over dst, in dst's own frame
  bool reverse = false;            // false: src moving, dst fixed; true: src fixed, dst moving
  std::vector<std::uint32_t> subset;
  std::vector<ClosestHint> hints;
  bool have_hints = false;
  std::vector<Match> m;
};

//! The lower median: the exact element of rank ⌊(n − 1)/2⌋ (statistics.h's median() averages the two middle
//! values for even n; the ICP's robust centre and scale have always taken this element). n ≥ 1.
double lower_median(std::vector<double> v) {
  double out = 0;
  order_statistics(v, {(v.size() - 1) / 2}, &out);
  return out;
}

class Icp {
 public:
  Icp(const SurfaceArrays& moving, const SurfaceArrays& fixed, const FaceTree& fixed_tree,
      const FaceTree* moving_tree, const RigidRegistrationOptions& o)
      : o_(o) {
    dirs_.resize(moving_tree ? 2 : 1);
    dirs_[0].src = &moving;
    dirs_[0].dst = &fixed;
    dirs_[0].tree = &fixed_tree;
    if (moving_tree) {
      dirs_[1].src = &fixed;
      dirs_[1].dst = &moving;
      dirs_[1].tree = moving_tree;
      dirs_[1].reverse = true;
    }
  }

  // Uses at most max_vertices evenly strided vertices of each source (all when 0); forgets the hints.
  void use_subsets(std::size_t max_vertices) {
    for (Direction& d : dirs_) {
      const std::size_t n = d.src->point.size();
      const std::size_t m = max_vertices == 0 ? n : std::min(n, max_vertices);
      d.subset.resize(m);
      for (std::size_t k = 0; k < m; ++k) d.subset[k] = std::uint32_t(k * n / m);
      d.have_hints = false;
    }
  }
  void forget_hints() {
    for (Direction& d : dirs_) d.have_hints = false;
  }

  // Closest points of every direction (or the forward one only) under T, hinted by the previous ones.
  void match(const RigidTransform& T, bool forward_only = false) {
    const RigidTransform inv = T.inverse();
    for (Direction& d : dirs_) {
      if (forward_only && d.reverse) continue;
      d.m.resize(d.subset.size());
      d.hints.resize(d.subset.size());
      for_each_index(d.subset.size(), o_.parallel, [&](std::size_t k) {
        const Vec3& p = d.src->point[d.subset[k]];
        const Vec3 query = d.reverse ? inv.apply(p) : T.apply(p);
        const Point3 pq = to_point(query);
        const ClosestHint c = d.have_hints ? d.tree->closest_point_and_primitive(pq, d.hints[k])
                                           : d.tree->closest_point_and_primitive(pq);
        d.hints[k] = c;
        const Vec3 q = to_vec(c.first);
        const Vec3& fn = d.dst->face_normal[std::size_t(c.second)];
        if (!d.reverse) {
          d.m[k] = Match{query, fn, (query - q).norm(), (query - q).dot(fn)};
        } else {
          const Vec3 x = T.apply(q), n = T.apply_vector(fn);
          d.m[k] = Match{x, n, (query - q).norm(), (x - p).dot(n)};
        }
      });
      d.have_hints = true;
    }
  }

  // Kept correspondences of one direction (within the cap, trimmed), in increasing k.
  std::vector<std::uint32_t> select(const Direction& d) const {
    const std::vector<Match>& m = d.m;
    std::vector<std::uint32_t> keep;
    keep.reserve(m.size());
    for (std::uint32_t k = 0; k < m.size(); ++k)
      if (m[k].d <= o_.max_correspondence_mm && m[k].n.squaredNorm() > 0) keep.push_back(k);
    const std::size_t quota =
        std::max<std::size_t>(1, std::size_t(std::ceil(o_.trim_fraction * double(m.size()))));
    if (keep.size() > quota) {
      std::nth_element(
          keep.begin(), keep.begin() + std::ptrdiff_t(quota - 1), keep.end(),
          [&](std::uint32_t a, std::uint32_t b) { return m[a].d < m[b].d || (m[a].d == m[b].d && a < b); });
      keep.resize(quota);
      std::sort(keep.begin(), keep.end());
    }
    return keep;
  }

  // One ICP iteration: match, select, weight, solve, update T.
  Step iterate(RigidTransform& T) {
    match(T);
    Step st;
    struct Kept {
      const Match* m;
      double area;
    };
    std::vector<Kept> kept;
    for (const Direction& d : dirs_)
      for (std::uint32_t k : select(d)) kept.push_back({&d.m[k], d.src->vertex_area[d.subset[k]]});
    if (kept.empty()) return st;
    // Robust centre (offset_invariant) and scale of the residuals (lower medians, exact selection): the
    // kernel judges |r − centre|.
    std::vector<double> r(kept.size());
    for (std::size_t j = 0; j < kept.size(); ++j) r[j] = kept[j].m->r;
    const double centre = o_.offset_invariant ? lower_median(r) : 0.0;
    for (double& v : r) v = std::abs(v - centre);
    const double s = std::max(o_.kernel_c * 1.4826 * lower_median(r), o_.min_kernel_scale_mm);
    st.scale = s;
    std::vector<double> w(kept.size());
    double wsum = 0.0;
    Vec3 c = Vec3::Zero();
    for (std::size_t j = 0; j < kept.size(); ++j) {
      const double u = r[j] / s;
      double kw = 1.0;
      if (o_.kernel == RobustKernel::Tukey)
        kw = internal::tukey_weight(u);
      else if (o_.kernel == RobustKernel::Huber)
        kw = internal::huber_weight(u);
      w[j] = kw * kept[j].area;
      wsum += w[j];
      c += w[j] * kept[j].m->x;
    }
    if (!(wsum > 0)) return st;
    c /= wsum;
    double l2 = 0.0;
    for (std::size_t j = 0; j < kept.size(); ++j) l2 += w[j] * (kept[j].m->x - c).squaredNorm();
    const double len = l2 > 0 ? std::sqrt(l2 / wsum) : 1.0;  // rotation unknowns scaled to mm at this radius
    // Unknowns: ω·len, δ and (offset_invariant) a uniform normal offset o of the moving surface; the rows
    // summed in order (one chunk, serially).
    const double ocol = o_.offset_invariant ? -1.0 : 0.0;
    const internal::NormalEquations<7> eq = internal::accumulate_normal_equations<7>(
        kept.size(), 0, false, [&](std::size_t j, Vec7& jac, double& wj, double& rj) {
          const Match& mk = *kept[j].m;
          internal::set_rigid_jacobian(jac, mk.x - c, mk.n, len);
          jac[6] = ocol;
          wj = w[j];
          rj = mk.r;
          return true;
        });
    int kept_dirs = 0;  // unconstrained motions are left alone
    const Vec7 z = internal::solve_nondegenerate(eq.a, eq.b, o_.degenerate_ratio, kept_dirs);
    st.rank = kept_dirs - (o_.offset_invariant ? 1 : 0);
    st.offset = z[6];  // o, mm: after the step the residuals are r ≈ o
    const internal::RigidIncrement inc = internal::rigid_increment(z, len, c);
    T = compose(inc.transform, T);
    T.rotation = orthonormalise(T.rotation);
    st.ok = true;
    st.rot = inc.angle_rad;
    st.trans = inc.shift_mm;
    double reach = 0.0;  // farthest moving vertex from the centre of rotation
    for (const Match& mk : dirs_[0].m) reach = std::max(reach, (mk.x - c).norm());
    st.motion = st.rot * reach + st.trans;
    return st;
  }

  // RMS of the closest candidate_score_fraction of the distances of every direction under T, capped at
  // max_correspondence_mm. With offset_invariant the distances are signed (by r) and taken about their
  // median, as the fit sees them: a candidate must not win by letting a dilated surface touch the other.
  double score(const RigidTransform& T) {
    match(T);
    std::vector<double> d;
    for (const Direction& dir : dirs_)
      for (const Match& m : dir.m) d.push_back(m.r < 0 ? -m.d : m.d);
    const double centre = o_.offset_invariant ? lower_median(d) : 0.0;
    for (double& v : d) v = std::min(std::abs(v - centre), o_.max_correspondence_mm);
    const std::size_t quota =
        std::max<std::size_t>(1, std::size_t(std::ceil(o_.candidate_score_fraction * double(d.size()))));
    std::sort(d.begin(), d.end());
    double s = 0.0;
    for (std::size_t k = 0; k < quota; ++k) s += d[k] * d[k];
    return std::sqrt(s / double(quota));
  }

  // The forward matches under T (moving vertices of the current subset), valid until the next call.
  const std::vector<Match>& forward(const RigidTransform& T) {
    match(T, true);
    return dirs_[0].m;
  }

 private:
  const RigidRegistrationOptions& o_;
  std::vector<Direction> dirs_;
};

}  // namespace

// ---------------------------------------------------------------------------------------------------------
double rotation_angle_deg(const Mat3& r) {
  const Vec3 v(r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1));
  const double s = 0.5 * v.norm(), c = 0.5 * (r.trace() - 1.0);
  return std::atan2(s, c) * 180.0 / M_PI;
}

double rotation_angle_deg(const RigidTransform& a, const RigidTransform& b) {
  return rotation_angle_deg(Mat3(a.rotation * b.rotation.transpose()));
}

Displacement displacement(const RigidTransform& a, const RigidTransform& b, const std::vector<Vec3>& points) {
  if (points.empty()) throw InvalidInput("displacement: no points");
  Displacement d;
  double s = 0.0;
  for (const Vec3& p : points) {
    const double e = (a.apply(p) - b.apply(p)).norm();
    d.max_mm = std::max(d.max_mm, e);
    s += e * e;
  }
  d.rms_mm = std::sqrt(s / double(points.size()));
  return d;
}

Displacement displacement(const RigidTransform& a, const RigidTransform& b, const Mesh& mesh) {
  if (mesh.number_of_vertices() == 0) throw InvalidInput("displacement: mesh has no vertices");
  std::vector<Vec3> pts;
  pts.reserve(mesh.number_of_vertices());
  for (VertexIndex v : mesh.vertices()) pts.push_back(to_vec(mesh.point(v)));
  return displacement(a, b, pts);
}

void transform_mesh(Mesh& mesh, const RigidTransform& t) {
  for (VertexIndex v : mesh.vertices()) mesh.point(v) = to_point(t.apply(to_vec(mesh.point(v))));
  auto nm = mesh.property_map<VertexIndex, Vector3>(prop::vertex_normal);
  if (nm.second)
    for (VertexIndex v : mesh.vertices()) {
      const Vector3& n = nm.first[v];
      const Vec3 r = t.apply_vector(Vec3(n.x(), n.y(), n.z()));
      nm.first[v] = Vector3(r[0], r[1], r[2]);
    }
}

PrincipalAxes principal_axes(const Mesh& mesh) {
  return principal_axes_of(internal::make_surface_arrays(mesh, "principal_axes"), "principal_axes");
}

RigidRegistrationResult register_rigid(const Mesh& moving, const Mesh& fixed,
                                       const RigidRegistrationOptions& o) {
  check_options(o);
  const SurfaceArrays mov = internal::make_surface_arrays(moving, "register_rigid: moving mesh");
  const SurfaceArrays fix = internal::make_surface_arrays(fixed, "register_rigid: fixed mesh");
  if (mov.point.size() < 4)
    throw InvalidInput("register_rigid: moving mesh has " + std::to_string(mov.point.size()) +
                       " vertices (a rigid registration needs at least 4)");
  if (!(mov.area_mm2 > 0)) throw InvalidInput("register_rigid: moving mesh has zero area");
  if (!(fix.area_mm2 > 0)) throw InvalidInput("register_rigid: fixed mesh has zero area");

  FaceTree tree(fixed.faces().begin(), fixed.faces().end(), fixed);
  tree.build();
  tree.accelerate_distance_queries();
  std::unique_ptr<FaceTree> moving_tree;
  if (o.symmetric) {
    moving_tree = std::make_unique<FaceTree>(moving.faces().begin(), moving.faces().end(), moving);
    moving_tree->build();
    moving_tree->accelerate_distance_queries();
  }
  Icp icp(mov, fix, tree, moving_tree.get(), o);

  RigidRegistrationResult res;
  RigidTransform initial = o.initial;
  initial.rotation = orthonormalise(initial.rotation);
  switch (o.initial_alignment) {
    case InitialAlignment::Identity:
      res.candidates.push_back({"identity", RigidTransform{}, {}, 0, 0.0});
      break;
    case InitialAlignment::Given:
      res.candidates.push_back({"given", initial, {}, 0, 0.0});
      break;
    case InitialAlignment::PrincipalAxes: {
      res.candidates.push_back({"initial", initial, {}, 0, 0.0});
      const PrincipalAxes pm = principal_axes_of(mov, "register_rigid: moving mesh");
      const PrincipalAxes pf = principal_axes_of(fix, "register_rigid: fixed mesh");
      const double signs[4][3] = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
      const char* names[4] = {"axes+++", "axes+--", "axes-+-", "axes--+"};
      for (int k = 0; k < 4; ++k) {
        RigidTransform t;
        t.rotation = orthonormalise(pf.axes * Vec3(signs[k][0], signs[k][1], signs[k][2]).asDiagonal() *
                                    pm.axes.transpose());
        t.translation = pf.centroid_mm - t.rotation * pm.centroid_mm;
        res.candidates.push_back({names[k], t, {}, 0, 0.0});
      }
      break;
    }
  }

  // Candidate phase (skipped for a single start): a few iterations on strided subsets, then the score.
  if (res.candidates.size() > 1) {
    icp.use_subsets(std::size_t(o.candidate_vertices));
    double best = kInf;
    for (std::size_t c = 0; c < res.candidates.size(); ++c) {
      RegistrationCandidate& cand = res.candidates[c];
      RigidTransform t = cand.start;
      icp.forget_hints();
      for (int it = 0; it < o.candidate_iterations; ++it) {
        const Step st = icp.iterate(t);
        if (!st.ok) break;
        ++cand.iterations;
        if (st.rot <= o.rotation_tolerance_rad && st.trans <= o.translation_tolerance_mm) break;
      }
      cand.refined = t;
      cand.score_mm = icp.score(t);
      if (cand.score_mm < best) {
        best = cand.score_mm;
        res.candidate = int(c);
      }
    }
  } else {
    res.candidates[0].refined = res.candidates[0].start;
  }

  // ICP on every vertex from the chosen start.
  icp.use_subsets(0);
  RigidTransform t = res.candidates[std::size_t(res.candidate)].refined;
  bool lost = false;
  std::vector<RigidTransform> history{t};  // T after each iteration, from the start
  for (int it = 0; it < o.max_iterations; ++it) {
    const Step st = icp.iterate(t);
    if (!st.ok) {
      lost = true;
      break;
    }
    ++res.iterations;
    res.last_rotation_step_rad = st.rot;
    res.last_translation_step_mm = st.trans;
    res.constrained_dofs = st.rank;
    res.kernel_scale_mm = st.scale;
    res.offset_mm = st.offset;
    res.last_motion_mm = st.motion;
    if (st.rot <= o.rotation_tolerance_rad && st.trans <= o.translation_tolerance_mm) {
      res.converged = true;
      break;
    }
    // Settled: the net motion over the last settle_iterations steps is below the tolerance (an
    // oscillation in place, not a slow drift, which would add up).
    history.push_back(t);
    if (history.size() > std::size_t(o.settle_iterations)) {
      const RigidTransform& then = history[history.size() - 1 - std::size_t(o.settle_iterations)];
      if (displacement(t, then, mov.point).max_mm <= o.settle_tolerance_mm) {
        res.converged = res.settled = true;
        break;
      }
    }
  }
  res.transform = t;
  const std::size_t n = mov.point.size();

  // Checks at the final transform.
  const std::vector<Match>& m = icp.forward(t);
  const double cut = std::min(o.inlier_distance_mm, o.max_correspondence_mm);
  double in_area = 0.0, in_sq = 0.0, all_d = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    const double a = mov.vertex_area[k];
    all_d += a * m[k].d;
    if (m[k].d <= cut) {
      in_area += a;
      in_sq += a * m[k].d * m[k].d;
    }
  }
  res.mean_distance_mm = all_d / mov.area_mm2;
  res.inlier_fraction = in_area / mov.area_mm2;
  res.rmse_mm = in_area > 0 ? std::sqrt(in_sq / in_area) : std::numeric_limits<double>::quiet_NaN();

  std::vector<std::string> why;
  if (lost) why.push_back("no correspondences within " + format_number(o.max_correspondence_mm) + " mm");
  if (o.require_convergence && !res.converged && !lost)
    why.push_back("not converged after " + std::to_string(res.iterations) + " iterations (last step " +
                  format_number(res.last_rotation_step_rad) + " rad, " +
                  format_number(res.last_translation_step_mm) + " mm, moving " +
                  format_number(res.last_motion_mm) + " mm)");
  if (res.inlier_fraction < o.min_inlier_fraction)
    why.push_back("inlier fraction " + format_number(res.inlier_fraction) + " < " +
                  format_number(o.min_inlier_fraction));
  if (!(res.rmse_mm <= o.max_rmse_mm))
    why.push_back("RMSE " +
                  (std::isnan(res.rmse_mm) ? std::string("undefined (no inliers)")
                                           : format_number(res.rmse_mm) + " mm") +
                  " > " + format_number(o.max_rmse_mm) + " mm");
  res.status = why.empty() ? RegistrationStatus::Ok : RegistrationStatus::Failed;
  for (std::size_t k = 0; k < why.size(); ++k) res.reason += (k ? "; " : "") + why[k];
  return res;
}

}  // namespace osteomap

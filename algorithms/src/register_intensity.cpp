// Intensity refinement of a rigid registration (register_intensity.h): Gauss–Newton on robustly weighted
// intensity residuals between the smoothed follow-up image at the bone's voxel centres and the smoothed
// baseline image sampled by Keys cubic convolution at T⁻¹ of them.
#include "osteomap/algorithms/register_intensity.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "internal/loops.h"
#include "internal/robust_gauss_newton.h"
#include "internal/smoothed_crop.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/statistics.h"

namespace osteomap {
namespace {

using internal::for_each_index;
using internal::format_number;

using Vec8 = Eigen::Matrix<double, 8, 1>;

constexpr std::size_t kChunk = 4096;  // voxels per partial sum of the normal equations

void check_options(const IntensityRefinementOptions& o) {
  auto bad = [](const std::string& what) { throw InvalidInput("intensity refinement: " + what); };
  if (!(o.smoothing_sigma_vox >= 0 && o.smoothing_sigma_vox <= 4))
    bad("smoothing sigma must be in [0, 4] voxels");
  if (o.ring_voxels < 0 || o.ring_voxels > 3) bad("ring must be 0-3 voxels");
  if (!(o.kernel_c > 0) || !std::isfinite(o.kernel_c)) bad("kernel constant must be > 0");
  if (!(o.min_kernel_scale > 0) || !std::isfinite(o.min_kernel_scale))
    bad("minimum kernel scale must be > 0");
  if (o.max_iterations < 1) bad("max iterations must be >= 1");
  if (!(o.tolerance_mm > 0) || !std::isfinite(o.tolerance_mm)) bad("tolerance must be > 0 mm");
  if (!(o.max_change_mm > 0)) bad("max change must be > 0 mm");
  if (!(o.degenerate_ratio >= 0 && o.degenerate_ratio < 1)) bad("degenerate ratio must be in [0, 1)");
  if (!std::isfinite(o.followup_scale) || !std::isfinite(o.followup_offset) || o.followup_scale == 0)
    bad("follow-up scale must be finite and non-zero, offset finite");
}

using internal::Crop;
using internal::smoothed_crop;

//! Keys cubic convolution weights (a = −½) of the four samples at offsets −1, 0, 1, 2 from floor(x), for
//! fraction t ∈ [0, 1), and their derivatives with respect to x (the piecewise cubic expanded in t).
inline void keys_weights(double t, double w[4], double dw[4]) {
  const double t2 = t * t;
  w[0] = (-0.5 * t + 1.0) * t2 - 0.5 * t;
  w[1] = (1.5 * t - 2.5) * t2 + 1.0;
  w[2] = (-1.5 * t + 2.0) * t2 + 0.5 * t;
  w[3] = (0.5 * t - 0.5) * t2;
  dw[0] = -1.5 * t2 + 2.0 * t - 0.5;
  dw[1] = 4.5 * t2 - 5.0 * t;
  dw[2] = -4.5 * t2 + 4.0 * t + 0.5;
  dw[3] = 1.5 * t2 - t;
}

//! Value and index-space gradient of the crop at continuous grid index q; false when the support leaves it.
bool sample_keys(const Crop& c, const Vec3& q, double& value, Vec3& grad) {
  if (!(q.cwiseAbs().maxCoeff() < 1e9))
    return false;  // NaN or absurd: outside any crop (and no overflow below)
  const Vec3 f(std::floor(q.x()), std::floor(q.y()), std::floor(q.z()));
  const std::int64_t i0 = std::int64_t(f.x()) - 1 - c.lo[0], j0 = std::int64_t(f.y()) - 1 - c.lo[1],
                     k0 = std::int64_t(f.z()) - 1 - c.lo[2];
  if (i0 < 0 || j0 < 0 || k0 < 0 || i0 + 3 >= c.n[0] || j0 + 3 >= c.n[1] || k0 + 3 >= c.n[2]) return false;
  double wx[4], wy[4], wz[4], dx[4], dy[4], dz[4];
  keys_weights(q.x() - f.x(), wx, dx);
  keys_weights(q.y() - f.y(), wy, dy);
  keys_weights(q.z() - f.z(), wz, dz);
  double v = 0, gx = 0, gy = 0, gz = 0;
  for (int kk = 0; kk < 4; ++kk) {
    double pv = 0, px = 0, py = 0;
    for (int jj = 0; jj < 4; ++jj) {
      const float* row = &c.v[std::size_t(i0 + c.n[0] * ((j0 + jj) + c.n[1] * (k0 + kk)))];
      double lv = 0, lx = 0;
      for (int ii = 0; ii < 4; ++ii) {
        lv += wx[ii] * double(row[ii]);
        lx += dx[ii] * double(row[ii]);
      }
      pv += wy[jj] * lv;
      px += wy[jj] * lx;
      py += dy[jj] * lv;
    }
    v += wz[kk] * pv;
    gx += wz[kk] * px;
    gy += wz[kk] * py;
    gz += dz[kk] * pv;
  }
  value = v;
  grad = Vec3(gx, gy, gz);
  return true;
}

double tukey_rho(double u) {  // ρ(u)/c² for u = r/c: (1 − (1 − u²)³)/6, 1/6 beyond
  if (std::abs(u) >= 1) return 1.0 / 6.0;
  const double t = 1 - u * u;
  return (1 - t * t * t) / 6.0;
}

//! The upper middle order statistic (rank ⌊n/2⌋; the median for odd n), 0 when empty: the exact element,
//! as the Tukey scale of this method has always used (statistics.h's median() averages the two middle values
//! for even n).
double upper_middle(std::vector<double> v) {
  if (v.empty()) return 0;
  double out = 0;
  order_statistics(v, {v.size() / 2}, &out);
  return out;
}

//! A bone's region in one exam: its voxels (label, plus unlabelled ones within the ring) and their index box.
struct Region {
  std::vector<Index3> vox;
  Index3 lo{}, hi{};  // [lo, hi)
};

Region bone_region(const LabelVolume& lab, int label, std::int64_t ring, const char* exam) {
  const Index3& n = lab.grid.dims();
  Index3 blo{n[0], n[1], n[2]}, bhi{-1, -1, -1};
  for (std::int64_t k = 0; k < n[2]; ++k)
    for (std::int64_t j = 0; j < n[1]; ++j) {
      const std::int32_t* row = &lab.data[std::size_t(lab.grid.linear_index(0, j, k))];
      for (std::int64_t i = 0; i < n[0]; ++i)
        if (row[i] == label) {
          blo = {std::min(blo[0], i), std::min(blo[1], j), std::min(blo[2], k)};
          bhi = {std::max(bhi[0], i), std::max(bhi[1], j), std::max(bhi[2], k)};
        }
    }
  if (bhi[0] < 0)
    throw InvalidInput("intensity refinement: label " + std::to_string(label) + " is not in the " + exam +
                       " mask");
  Region r;
  for (int d = 0; d < 3; ++d) {
    r.lo[d] = std::max<std::int64_t>(0, blo[d] - ring);
    r.hi[d] = std::min<std::int64_t>(n[d], bhi[d] + ring + 1);
  }
  for (std::int64_t k = r.lo[2]; k < r.hi[2]; ++k)
    for (std::int64_t j = r.lo[1]; j < r.hi[1]; ++j)
      for (std::int64_t i = r.lo[0]; i < r.hi[0]; ++i) {
        const int l = lab.at(i, j, k);
        bool take = l == label;
        if (!take && l == 0 && ring > 0)
          for (std::int64_t c = std::max<std::int64_t>(0, k - ring);
               c <= std::min(n[2] - 1, k + ring) && !take; ++c)
            for (std::int64_t b = std::max<std::int64_t>(0, j - ring);
                 b <= std::min(n[1] - 1, j + ring) && !take; ++b)
              for (std::int64_t a = std::max<std::int64_t>(0, i - ring); a <= std::min(n[0] - 1, i + ring);
                   ++a)
                if (lab.at(a, b, c) == label) {
                  take = true;
                  break;
                }
        if (take) r.vox.push_back({i, j, k});
      }
  return r;
}

//! Continuous index box, in grid `to`, of the index box [lo, hi) of grid `from` mapped by t.
void mapped_box(const Grid& from, const Index3& lo, const Index3& hi, const RigidTransform& t, const Grid& to,
                Vec3& qlo, Vec3& qhi) {
  qlo = Vec3::Constant(std::numeric_limits<double>::infinity());
  qhi = -qlo;
  for (int c = 0; c < 8; ++c) {
    const Vec3 ijk(double(c & 1 ? hi[0] - 1 : lo[0]), double(c & 2 ? hi[1] - 1 : lo[1]),
                   double(c & 4 ? hi[2] - 1 : lo[2]));
    const Vec3 q = to.to_index(t.apply(from.to_world(ijk)));
    qlo = qlo.cwiseMin(q);
    qhi = qhi.cwiseMax(q);
  }
}

//! The crop of `grid` to smooth: its own region's box and the other region's box mapped into it, grown by
//! the largest allowed change and Keys' support. False when the mapped box misses the grid.
bool crop_box(const Grid& grid, const Region& own, const Grid& other_grid, const Region* other,
              const RigidTransform& other_to_own, double max_change_mm, Index3& lo, Index3& hi) {
  lo = own.lo;
  hi = own.hi;
  if (own.vox.empty()) {  // (the baseline side when not symmetric): the mapped box alone
    lo.fill(std::numeric_limits<std::int64_t>::max());
    hi.fill(std::numeric_limits<std::int64_t>::min());
  }
  if (!other) return true;
  Vec3 qlo, qhi;
  mapped_box(other_grid, other->lo, other->hi, other_to_own, grid, qlo, qhi);
  const Vec3 sp = grid.spacing();
  for (int d = 0; d < 3; ++d) {
    const double m = max_change_mm / sp[d] + 3;
    if (!std::isfinite(qlo[d]) || !std::isfinite(qhi[d]) || qhi[d] + m < 0 ||
        qlo[d] - m > double(grid.dims()[d] - 1))
      return false;
    lo[d] = std::min(lo[d], std::int64_t(std::floor(qlo[d] - m)));
    hi[d] = std::max(hi[d], std::int64_t(std::ceil(qhi[d] + m)) + 1);
  }
  return true;
}

//! One exam's side of the cost: region voxel centres p (world mm, that exam) and their smoothed values v.
struct Side {
  std::vector<Vec3> p;
  std::vector<double> v;
};

Side make_side(const Region& r, const Grid& g, const Crop& c) {
  Side s;
  s.p.resize(r.vox.size());
  s.v.resize(r.vox.size());
  for (std::size_t t = 0; t < r.vox.size(); ++t) {
    const Index3& q = r.vox[t];
    s.p[t] = g.to_world(q[0], q[1], q[2]);
    s.v[t] = double(c.at(q[0] - c.lo[0], q[1] - c.lo[1], q[2] - c.lo[2]));
  }
  return s;
}

//! Per-sample linearisation at one transform, for both sides in order (follow-up voxels, then baseline ones):
//! residual r (NaN when not sampled), the point y in the baseline frame, and q with
//! r(after the baseline-frame motion y ↦ y + ω×(y − m) + δ) ≈ r + q·(ω×(y − m) + δ).
struct Samples {
  std::vector<double> r;
  std::vector<Vec3> y, q;
  std::vector<double> f;  // ∂r/∂gain of the follow-up map (∂r/∂offset is −1 or +1: the sign of f's side)
  std::size_t sampled = 0;
};

//! Largest move between two T⁻¹ (ia, ib) of the follow-up points pf (moved by T⁻¹) and the baseline points
//! pb (moved by T).
double max_move_of(const std::vector<Vec3>& pf, const std::vector<Vec3>& pb, const RigidTransform& ia,
                   const RigidTransform& ib) {
  const RigidTransform fa = ia.inverse(), fb = ib.inverse();
  double m = 0;
  for (const Vec3& p : pf) m = std::max(m, (ia.apply(p) - ib.apply(p)).norm());
  for (const Vec3& p : pb) m = std::max(m, (fa.apply(p) - fb.apply(p)).norm());
  return m;
}

//! The corners of a region's index box, world mm (none for an empty region). |a(p) − b(p)| is convex in p,
//! so its maximum over the box is at a corner: they bound every region voxel's move.
std::vector<Vec3> box_corners(const Grid& g, const Region& r) {
  std::vector<Vec3> c;
  if (r.vox.empty()) return c;
  for (int k = 0; k < 8; ++k)
    c.push_back(g.to_world(Vec3(double(k & 1 ? r.hi[0] - 1 : r.lo[0]), double(k & 2 ? r.hi[1] - 1 : r.lo[1]),
                                double(k & 4 ? r.hi[2] - 1 : r.lo[2]))));
  return c;
}

//! The refinement of one bone, one method per stage: the regions (constructor), the smoothed crops and the
//! two sides, sampling at a transform, the residuals' robust scale and cost, the normal equations, the
//! solve and update, the checks. refine_rigid_intensity is run() on a fresh object.
class IntensityRefiner {
 public:
  //! Checks the inputs and finds the regions. \throw InvalidInput (see register_intensity.h)
  IntensityRefiner(const ImageVolume& baseline_image, const LabelVolume& baseline_labels,
                   const ImageVolume& followup_image, const LabelVolume& followup_labels, int label,
                   const RigidTransform& initial, const IntensityRefinementOptions& o)
      : bi_(baseline_image),
        fi_(followup_image),
        gb_(baseline_image.grid),
        gf_(followup_image.grid),
        initial_(initial),
        o_(o) {
    check_options(o);
    if (!followup_image.grid.same_as(followup_labels.grid))
      throw InvalidInput("intensity refinement: follow-up image and mask are on different grids: " +
                         followup_image.grid.describe_difference(followup_labels.grid));
    if (o.symmetric && !baseline_image.grid.same_as(baseline_labels.grid))
      throw InvalidInput("intensity refinement: baseline image and mask are on different grids: " +
                         baseline_image.grid.describe_difference(baseline_labels.grid));
    rf_ = bone_region(followup_labels, label, o.ring_voxels, "follow-up");
    if (o.symmetric) rb_ = bone_region(baseline_labels, label, o.ring_voxels, "baseline");
  }

  IntensityRefinementResult run() {
    IntensityRefinementResult res;
    res.initial = res.transform = res.refined = initial_;
    res.voxels = std::int64_t(rf_.vox.size() + rb_.vox.size());
    if (!prepare_sides()) {
      res.reason = "the bone maps outside the other exam's image";
      return res;
    }
    if (n_ == 0) {
      res.reason = "empty region";
      return res;
    }
    iterate(res);
    finish(res);
    return res;
  }

 private:
  // ---- stage: smoothed crops and the two sides (false when the bone maps outside the other image)
  bool prepare_sides() {
    Index3 flo, fhi, blo, bhi;
    if (!crop_box(gb_, rb_, gf_, &rf_, initial_.inverse(), o_.max_change_mm, blo, bhi) ||
        !crop_box(gf_, rf_, gb_, o_.symmetric ? &rb_ : nullptr, initial_, o_.max_change_mm, flo, fhi))
      return false;
    const Vec3 sigma = Vec3::Constant(o_.smoothing_sigma_vox);
    fc_ = smoothed_crop(fi_, flo, fhi, sigma, o_.parallel);  // mapped by gain, offset when sampled
    bc_ = smoothed_crop(bi_, blo, bhi, sigma, o_.parallel);
    sf_ = make_side(rf_, gf_, fc_);
    sb_ = make_side(rb_, gb_, bc_);
    nf_ = sf_.p.size();
    n_ = nf_ + sb_.p.size();
    // ∂/∂world = Aᵀ·∂/∂index, A the world → index matrix.
    bt_ = gb_.world_to_index().topLeftCorner<3, 3>().transpose();
    ft_ = gf_.world_to_index().topLeftCorner<3, 3>().transpose();
    cf_ = box_corners(gf_, rf_);
    cb_ = box_corners(gb_, rb_);
    return true;
  }

  // ---- stage: sampling. inv = T⁻¹ (follow-up → baseline); the follow-up intensities mapped by gain·v +
  // offset.
  Samples sample(const RigidTransform& inv, double gain, double offset) const {
    Samples s;
    s.r.assign(n_, std::numeric_limits<double>::quiet_NaN());
    s.y.assign(n_, Vec3::Zero());
    s.q.assign(n_, Vec3::Zero());
    s.f.assign(n_, 0.0);
    const RigidTransform fwd = inv.inverse();
    for_each_index(
        n_, o_.parallel,
        [&](std::size_t t) {
          double v;
          Vec3 gi;
          if (t < nf_) {  // r = B(T⁻¹x) − (gain·F(x) + offset)
            const Vec3 y = inv.apply(sf_.p[t]);
            s.y[t] = y;
            if (sample_keys(bc_, gb_.to_index(y), v, gi)) {
              s.r[t] = v - (gain * sf_.v[t] + offset);
              s.q[t] = bt_ * gi;
              s.f[t] = -sf_.v[t];
            }
          } else {  // r = gain·F(T y) + offset − B(y); moving y by u in the baseline frame moves T y by R·u
            const Vec3& y = sb_.p[t - nf_];
            s.y[t] = y;
            if (sample_keys(fc_, gf_.to_index(fwd.apply(y)), v, gi)) {
              s.r[t] = gain * v + offset - sb_.v[t - nf_];
              s.q[t] = -gain * (fwd.rotation.transpose() * (ft_ * gi));
              s.f[t] = v;
            }
          }
        },
        512);
    for (double r : s.r) s.sampled += std::isfinite(r) ? 1 : 0;
    return s;
  }

  // ---- stage: residuals. The Tukey scale (c·1.4826·median |r|, floored), the mean Tukey ρ (unsampled
  // voxels count as ρ = 1/6) and the RMS of the inliers |r| < c.
  double scale_of(const Samples& s) const {
    std::vector<double> a;
    a.reserve(s.sampled);
    for (double r : s.r)
      if (std::isfinite(r)) a.push_back(std::abs(r));
    return std::max(o_.kernel_c * 1.4826 * upper_middle(std::move(a)), o_.min_kernel_scale);
  }
  double cost_of(const Samples& s, double c) const {
    double sum = 0;
    for (double r : s.r) sum += std::isfinite(r) ? tukey_rho(r / c) : 1.0 / 6.0;
    return sum / double(std::max<std::size_t>(1, n_));
  }
  static double inlier_rms(const Samples& s, double c, double* fraction) {
    double sq = 0;
    std::size_t k = 0;
    for (double r : s.r)
      if (std::isfinite(r) && std::abs(r) < c) {
        sq += r * r;
        ++k;
      }
    if (fraction) *fraction = s.sampled ? double(k) / double(s.sampled) : 0.0;
    return k ? std::sqrt(sq / double(k)) : std::numeric_limits<double>::quiet_NaN();
  }

  // ---- stage: normal equations of the 8 unknowns (ω·len, δ, gain, offset) about the sampled points'
  // centroid m, the rotation scaled by their RMS radius len; rmax their largest radius.
  struct Linearisation {
    Vec3 m = Vec3::Zero();
    double len = 1, rmax = 0;
    internal::NormalEquations<8> eq;
  };
  Linearisation linearise(const Samples& s, double scale) const {
    Linearisation l;
    for (std::size_t t = 0; t < n_; ++t)
      if (std::isfinite(s.r[t])) l.m += s.y[t];
    l.m /= double(s.sampled);
    double rad2 = 0;
    for (std::size_t t = 0; t < n_; ++t)
      if (std::isfinite(s.r[t])) {
        rad2 += (s.y[t] - l.m).squaredNorm();
        l.rmax = std::max(l.rmax, (s.y[t] - l.m).norm());
      }
    l.len = std::max(std::sqrt(rad2 / double(s.sampled)), 1e-9);
    l.eq = internal::accumulate_normal_equations<8>(
        n_, kChunk, o_.parallel, [&](std::size_t t, Vec8& j, double& w, double& r) {
          r = s.r[t];
          if (!std::isfinite(r)) return false;
          w = internal::tukey_weight(r / scale);
          if (w == 0) return false;
          internal::set_rigid_jacobian(j, s.y[t] - l.m, s.q[t], l.len);
          j[6] = s.f[t];
          j[7] = t < nf_ ? -1.0 : 1.0;
          return true;
        });
    return l;
  }

  // ---- stage: solve and update. The motion (6 unknowns) or the motion and the follow-up map (8), over
  // the eigenvectors; inv_, gain_, offset_ updated. Returns the bound angle·rmax + |δ| on every sampled
  // voxel's move in this step.
  double update(const Linearisation& l, IntensityRefinementResult& res) {
    const int dims = o_.fit_intensity_map ? 8 : 6;
    const Eigen::MatrixXd a = l.eq.a.topLeftCorner(dims, dims);
    const Eigen::VectorXd b = l.eq.b.head(dims);
    int kept = 0;
    const Eigen::VectorXd z = internal::solve_nondegenerate(a, b, o_.degenerate_ratio, kept);
    res.constrained_dofs = o_.fit_intensity_map ? std::min(kept, 6) : kept;
    if (o_.fit_intensity_map) {
      gain_ += z[6];
      offset_ += z[7];
    }
    // y ↦ y + ω×(y − m) + δ, exactly: rotation exp([ω]×) about m, then δ.
    const internal::RigidIncrement inc = internal::rigid_increment(z, l.len, l.m);
    inv_ = compose(inc.transform, inv_);
    return inc.angle_rad * l.rmax + inc.shift_mm;
  }

  // ---- the Gauss–Newton iteration from the initial transform
  void iterate(IntensityRefinementResult& res) {
    inv0_ = initial_.inverse();
    inv_ = inv0_;
    gain_ = o_.followup_scale;
    offset_ = o_.followup_offset;
    s0_ = sample(inv0_, gain_, offset_);
    std::vector<RigidTransform> history{inv_};
    scale_ = scale_of(s0_);
    s_ = s0_;
    for (int it = 0; it < o_.max_iterations; ++it) {
      if (s_.sampled < 7) break;
      scale_ = scale_of(s_);
      const double step = update(linearise(s_, scale_), res);
      res.iterations = it + 1;
      history.push_back(inv_);
      s_ = sample(inv_, gain_, offset_);
      if (step <= o_.tolerance_mm) {
        res.converged = true;
        break;
      }
      // Settled: no region voxel moved more than 10 tolerances over the last five steps.
      if (history.size() > 5 &&
          max_move_of(cf_, cb_, history[history.size() - 6], inv_) <= 10 * o_.tolerance_mm) {
        res.converged = true;
        break;
      }
    }
  }

  // ---- stage: the figures and the checks at the final transform
  void finish(IntensityRefinementResult& res) const {
    res.refined = inv_.inverse();
    res.gain = gain_;
    res.offset = offset_;
    res.kernel_scale = scale_;
    res.sampled_fraction = double(s_.sampled) / double(n_);
    res.rms_initial = inlier_rms(s0_, scale_, nullptr);
    res.rms_final = inlier_rms(s_, scale_, &res.inlier_fraction);
    res.change_mm = max_move_of(sf_.p, sb_.p, inv_, inv0_);  // exact, over the region voxels
    res.change_deg = rotation_angle_deg(res.refined, initial_);

    std::vector<std::string> why;
    if (!res.converged)
      why.push_back("did not converge in " + std::to_string(o_.max_iterations) + " iterations");
    if (res.sampled_fraction < 0.5)
      why.push_back("only " + format_number(100 * res.sampled_fraction) + " % of the region sampled");
    const double c0 = cost_of(s0_, scale_), c1 = cost_of(s_, scale_);
    if (!(c1 <= c0 * (1 + 1e-9)))
      why.push_back("robust cost rose from " + format_number(c0) + " to " + format_number(c1));
    if (o_.fit_intensity_map && !(gain_ > 0))
      why.push_back("fitted a non-positive intensity gain (" + format_number(gain_) + ")");
    if (!(res.change_mm <= o_.max_change_mm))
      why.push_back("moved " + format_number(res.change_mm) + " mm from the initial transform (> " +
                    format_number(o_.max_change_mm) + " mm)");
    if (why.empty()) {
      res.status = RegistrationStatus::Ok;
      res.transform = res.refined;
    } else {
      for (std::size_t i = 0; i < why.size(); ++i) res.reason += (i ? "; " : "") + why[i];
    }
  }

  const ImageVolume &bi_, &fi_;
  const Grid &gb_, &gf_;
  const RigidTransform initial_;
  const IntensityRefinementOptions& o_;
  Region rf_, rb_;                // follow-up region; baseline region (symmetric only)
  Crop fc_, bc_;                  // smoothed crops of the follow-up and baseline images
  Side sf_, sb_;                  // the follow-up and baseline sides of the cost
  std::size_t nf_ = 0, n_ = 0;    // follow-up samples; all samples (follow-up first)
  Mat3 bt_, ft_;                  // index → world gradient maps of the baseline and follow-up grids
  std::vector<Vec3> cf_, cb_;     // region box corners, for the settle test
  RigidTransform inv0_, inv_;     // T⁻¹ at the start and now
  double gain_ = 1, offset_ = 0;  // follow-up map now
  double scale_ = 0;              // Tukey scale of the last step
  Samples s0_, s_;                // samples at the start and now
};

}  // namespace

IntensityRefinementResult refine_rigid_intensity(const ImageVolume& baseline_image,
                                                 const LabelVolume& baseline_labels,
                                                 const ImageVolume& followup_image,
                                                 const LabelVolume& followup_labels, int label,
                                                 const RigidTransform& initial,
                                                 const IntensityRefinementOptions& options) {
  return IntensityRefiner(baseline_image, baseline_labels, followup_image, followup_labels, label, initial,
                          options)
      .run();
}

}  // namespace osteomap

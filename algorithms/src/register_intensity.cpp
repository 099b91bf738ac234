// Intensity refinement of a rigid registration (register_intensity.h): Gauss–Newton on robustly weighted
// intensity residuals between the smoothed follow-up image at the bone's voxel centres and the smoothed
// baseline image sampled by Keys cubic convolution at T⁻¹ of them.
#include "osteomap/algorithms/register_intensity.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Eigenvalues>

#include "internal/loops.h"
#include "osteomap/core/errors.h"

namespace osteomap {
namespace {

using internal::for_each_index;
using internal::format_number;

using Vec8 = Eigen::Matrix<double, 8, 1>;
using Mat8 = Eigen::Matrix<double, 8, 8>;

constexpr std::size_t kChunk = 4096;  // voxels per partial sum of the normal equations

void check_options(const IntensityRefinementOptions& o) {
  auto bad = [](const std::string& what) { throw InvalidInput("intensity refinement: " + what); };
  if (!(o.smoothing_sigma_vox >= 0 && o.smoothing_sigma_vox <= 4)) bad("smoothing sigma must be in [0, 4] voxels");
  if (o.ring_voxels < 0 || o.ring_voxels > 3) bad("ring must be 0-3 voxels");
  if (!(o.kernel_c > 0) || !std::isfinite(o.kernel_c)) bad("kernel constant must be > 0");
  if (!(o.min_kernel_scale > 0) || !std::isfinite(o.min_kernel_scale)) bad("minimum kernel scale must be > 0");
  if (o.max_iterations < 1) bad("max iterations must be >= 1");
  if (!(o.tolerance_mm > 0) || !std::isfinite(o.tolerance_mm)) bad("tolerance must be > 0 mm");
  if (!(o.max_change_mm > 0)) bad("max change must be > 0 mm");
  if (!(o.degenerate_ratio >= 0 && o.degenerate_ratio < 1)) bad("degenerate ratio must be in [0, 1)");
  if (!std::isfinite(o.followup_scale) || !std::isfinite(o.followup_offset) || o.followup_scale == 0)
    bad("follow-up scale must be finite and non-zero, offset finite");
}

//! A Gaussian-smoothed crop [lo, lo + n) of an image (voxels beyond the grid replicate its border).
struct Crop {
  Index3 lo{}, n{};
  std::vector<float> v;
  float at(std::int64_t i, std::int64_t j, std::int64_t k) const { return v[std::size_t(i + n[0] * (j + n[1] * k))]; }
};

std::vector<double> gaussian(double sigma) {
  if (!(sigma > 0)) return {1.0};
  const int r = int(std::ceil(3.0 * sigma));
  std::vector<double> w(std::size_t(2 * r + 1));
  double sum = 0;
  for (int t = -r; t <= r; ++t) sum += w[std::size_t(t + r)] = std::exp(-0.5 * t * t / (sigma * sigma));
  for (double& x : w) x /= sum;
  return w;
}

//! Smoothed values of `im` (σ per grid axis, voxels) on the index box [lo, hi), clamped to the grid. The
//! box is first grown by the kernel radius so that its values equal those of smoothing the whole image.
Crop smoothed_crop(const ImageVolume& im, Index3 lo, Index3 hi, const Vec3& sigma_vox, bool parallel) {
  const Index3& dims = im.grid.dims();
  std::vector<double> ws[3];
  std::int64_t rs[3];
  for (int d = 0; d < 3; ++d) {
    ws[d] = gaussian(sigma_vox[d]);
    rs[d] = std::int64_t(ws[d].size() / 2);
  }
  Crop out;
  Index3 elo{}, en{};
  for (int d = 0; d < 3; ++d) {
    const std::int64_t r = rs[d];
    lo[d] = std::clamp<std::int64_t>(lo[d], 0, dims[d] - 1);
    hi[d] = std::clamp<std::int64_t>(hi[d], lo[d] + 1, dims[d]);
    elo[d] = std::max<std::int64_t>(0, lo[d] - r);
    en[d] = std::min<std::int64_t>(dims[d], hi[d] + r) - elo[d];
    out.lo[d] = lo[d];
    out.n[d] = hi[d] - lo[d];
  }
  std::vector<float> a(std::size_t(en[0] * en[1] * en[2])), b(a.size());
  for_each_index(std::size_t(en[1] * en[2]), parallel, [&](std::size_t jk) {
    const std::int64_t j = std::int64_t(jk) % en[1], k = std::int64_t(jk) / en[1];
    const float* src = &im.data[std::size_t(im.grid.linear_index(elo[0], elo[1] + j, elo[2] + k))];
    float* dst = &a[std::size_t(en[0] * std::int64_t(jk))];
    std::copy(src, src + en[0], dst);
  }, 512);
  // One axis at a time; beyond the *grid* the border value is replicated, beyond the extended box (which
  // only happens more than r voxels away from the requested box) as well, which the requested box never sees.
  for (int axis = 0; axis < 3; ++axis) {
    const std::int64_t r = rs[axis];
    const std::vector<double>& w = ws[axis];
    if (r == 0) continue;
    const std::int64_t stride = axis == 0 ? 1 : axis == 1 ? en[0] : en[0] * en[1];
    const std::int64_t len = en[axis];
    const std::int64_t lines = en[0] * en[1] * en[2] / len;
    for_each_index(std::size_t(lines), parallel, [&](std::size_t line) {
      std::int64_t base;
      if (axis == 0) base = std::int64_t(line) * en[0];
      else if (axis == 1) base = std::int64_t(line) % en[0] + (std::int64_t(line) / en[0]) * en[0] * en[1];
      else base = std::int64_t(line);
      for (std::int64_t t = 0; t < len; ++t) {
        double acc = 0;
        for (std::int64_t u = -r; u <= r; ++u) {
          const std::int64_t s = std::clamp<std::int64_t>(t + u, 0, len - 1);
          acc += w[std::size_t(u + r)] * double(a[std::size_t(base + s * stride)]);
        }
        b[std::size_t(base + t * stride)] = float(acc);
      }
    }, 512);
    a.swap(b);
  }
  out.v.resize(std::size_t(out.n[0] * out.n[1] * out.n[2]));
  for (std::int64_t k = 0; k < out.n[2]; ++k)
    for (std::int64_t j = 0; j < out.n[1]; ++j)
      for (std::int64_t i = 0; i < out.n[0]; ++i)
        out.v[std::size_t(i + out.n[0] * (j + out.n[1] * k))] =
            a[std::size_t((lo[0] - elo[0] + i) + en[0] * ((lo[1] - elo[1] + j) + en[1] * (lo[2] - elo[2] + k)))];
  return out;
}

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
  if (!(q.cwiseAbs().maxCoeff() < 1e9)) return false;  // NaN or absurd: outside any crop (and no overflow below)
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

double median_of(std::vector<double> v) {
  if (v.empty()) return 0;
  const std::size_t h = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(h), v.end());
  return v[h];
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
    throw InvalidInput("intensity refinement: label " + std::to_string(label) + " is not in the " + exam + " mask");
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
          for (std::int64_t c = std::max<std::int64_t>(0, k - ring); c <= std::min(n[2] - 1, k + ring) && !take; ++c)
            for (std::int64_t b = std::max<std::int64_t>(0, j - ring); b <= std::min(n[1] - 1, j + ring) && !take; ++b)
              for (std::int64_t a = std::max<std::int64_t>(0, i - ring); a <= std::min(n[0] - 1, i + ring); ++a)
                if (lab.at(a, b, c) == label) {
                  take = true;
                  break;
                }
        if (take) r.vox.push_back({i, j, k});
      }
  return r;
}

//! Continuous index box, in grid `to`, of the index box [lo, hi) of grid `from` mapped by t.
void mapped_box(const Grid& from, const Index3& lo, const Index3& hi, const RigidTransform& t, const Grid& to, Vec3& qlo,
                Vec3& qhi) {
  qlo = Vec3::Constant(std::numeric_limits<double>::infinity());
  qhi = -qlo;
  for (int c = 0; c < 8; ++c) {
    const Vec3 ijk(double(c & 1 ? hi[0] - 1 : lo[0]), double(c & 2 ? hi[1] - 1 : lo[1]), double(c & 4 ? hi[2] - 1 : lo[2]));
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
    if (!std::isfinite(qlo[d]) || !std::isfinite(qhi[d]) || qhi[d] + m < 0 || qlo[d] - m > double(grid.dims()[d] - 1))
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

}  // namespace

IntensityRefinementResult refine_rigid_intensity(const ImageVolume& baseline_image, const LabelVolume& baseline_labels,
                                                 const ImageVolume& followup_image, const LabelVolume& followup_labels,
                                                 int label, const RigidTransform& initial,
                                                 const IntensityRefinementOptions& o) {
  check_options(o);
  if (!followup_image.grid.same_as(followup_labels.grid))
    throw InvalidInput("intensity refinement: follow-up image and mask are on different grids: " +
                       followup_image.grid.describe_difference(followup_labels.grid));
  if (o.symmetric && !baseline_image.grid.same_as(baseline_labels.grid))
    throw InvalidInput("intensity refinement: baseline image and mask are on different grids: " +
                       baseline_image.grid.describe_difference(baseline_labels.grid));
  const Grid &gf = followup_image.grid, &gb = baseline_image.grid;
  const Region rf = bone_region(followup_labels, label, o.ring_voxels, "follow-up");
  const Region rb = o.symmetric ? bone_region(baseline_labels, label, o.ring_voxels, "baseline") : Region{};

  IntensityRefinementResult res;
  res.initial = res.transform = res.refined = initial;
  res.voxels = std::int64_t(rf.vox.size() + rb.vox.size());
  Index3 flo, fhi, blo, bhi;
  if (!crop_box(gb, rb, gf, &rf, initial.inverse(), o.max_change_mm, blo, bhi) ||
      !crop_box(gf, rf, gb, o.symmetric ? &rb : nullptr, initial, o.max_change_mm, flo, fhi)) {
    res.status = "failed: the bone maps outside the other exam's image";
    return res;
  }
  const Vec3 sigma = Vec3::Constant(o.smoothing_sigma_vox);
  const Crop fc = smoothed_crop(followup_image, flo, fhi, sigma, o.parallel);  // mapped by gain, offset when sampled
  const Crop bc = smoothed_crop(baseline_image, blo, bhi, sigma, o.parallel);
  const Side sf = make_side(rf, gf, fc), sb = make_side(rb, gb, bc);
  const std::size_t nf = sf.p.size(), n = nf + sb.p.size();
  // ∂/∂world = Aᵀ·∂/∂index, A the world → index matrix.
  const Mat3 bt = gb.world_to_index().topLeftCorner<3, 3>().transpose();
  const Mat3 ft = gf.world_to_index().topLeftCorner<3, 3>().transpose();

  // inv = T⁻¹ (follow-up → baseline); the follow-up intensities mapped by gain·v + offset.
  auto sample = [&](const RigidTransform& inv, double gain, double offset) {
    Samples s;
    s.r.assign(n, std::numeric_limits<double>::quiet_NaN());
    s.y.assign(n, Vec3::Zero());
    s.q.assign(n, Vec3::Zero());
    s.f.assign(n, 0.0);
    const RigidTransform fwd = inv.inverse();
    for_each_index(n, o.parallel, [&](std::size_t t) {
      double v;
      Vec3 gi;
      if (t < nf) {  // r = B(T⁻¹x) − (gain·F(x) + offset)
        const Vec3 y = inv.apply(sf.p[t]);
        s.y[t] = y;
        if (sample_keys(bc, gb.to_index(y), v, gi)) {
          s.r[t] = v - (gain * sf.v[t] + offset);
          s.q[t] = bt * gi;
          s.f[t] = -sf.v[t];
        }
      } else {  // r = gain·F(T y) + offset − B(y); moving y by u in the baseline frame moves T y by R·u
        const Vec3& y = sb.p[t - nf];
        s.y[t] = y;
        if (sample_keys(fc, gf.to_index(fwd.apply(y)), v, gi)) {
          s.r[t] = gain * v + offset - sb.v[t - nf];
          s.q[t] = -gain * (fwd.rotation.transpose() * (ft * gi));
          s.f[t] = v;
        }
      }
    }, 512);
    for (double r : s.r) s.sampled += std::isfinite(r) ? 1 : 0;
    return s;
  };
  auto scale_of = [&](const Samples& s) {
    std::vector<double> a;
    a.reserve(s.sampled);
    for (double r : s.r)
      if (std::isfinite(r)) a.push_back(std::abs(r));
    return std::max(o.kernel_c * 1.4826 * median_of(std::move(a)), o.min_kernel_scale);
  };
  auto cost_of = [&](const Samples& s, double c) {  // mean Tukey ρ (unsampled voxels count as ρ = 1/6)
    double sum = 0;
    for (double r : s.r) sum += std::isfinite(r) ? tukey_rho(r / c) : 1.0 / 6.0;
    return sum / double(std::max<std::size_t>(1, n));
  };
  auto inlier_rms = [&](const Samples& s, double c, double* fraction) {
    double sq = 0;
    std::size_t k = 0;
    for (double r : s.r)
      if (std::isfinite(r) && std::abs(r) < c) {
        sq += r * r;
        ++k;
      }
    if (fraction) *fraction = s.sampled ? double(k) / double(s.sampled) : 0.0;
    return k ? std::sqrt(sq / double(k)) : std::numeric_limits<double>::quiet_NaN();
  };
  // Largest move between two T⁻¹ (ia, ib) of the follow-up points pf and the baseline points pb.
  auto max_move_of = [](const std::vector<Vec3>& pf, const std::vector<Vec3>& pb, const RigidTransform& ia,
                        const RigidTransform& ib) {
    const RigidTransform fa = ia.inverse(), fb = ib.inverse();
    double m = 0;
    for (const Vec3& p : pf) m = std::max(m, (ia.apply(p) - ib.apply(p)).norm());
    for (const Vec3& p : pb) m = std::max(m, (fa.apply(p) - fb.apply(p)).norm());
    return m;
  };
  // For the convergence test, bounded by the corners of the regions' index boxes (|a(p) − b(p)| is convex in
  // p, so its maximum over a box is at a corner).
  auto corners = [](const Grid& g, const Region& r) {
    std::vector<Vec3> c;
    if (r.vox.empty()) return c;
    for (int k = 0; k < 8; ++k)
      c.push_back(g.to_world(Vec3(double(k & 1 ? r.hi[0] - 1 : r.lo[0]), double(k & 2 ? r.hi[1] - 1 : r.lo[1]),
                                  double(k & 4 ? r.hi[2] - 1 : r.lo[2]))));
    return c;
  };
  const std::vector<Vec3> cf = corners(gf, rf), cbx = corners(gb, rb);
  auto max_move = [&](const RigidTransform& ia, const RigidTransform& ib) { return max_move_of(cf, cbx, ia, ib); };

  if (n == 0) {
    res.status = "failed: empty region";
    return res;
  }
  const RigidTransform inv0 = initial.inverse();
  double gain = o.followup_scale, offset = o.followup_offset;
  const Samples s0 = sample(inv0, gain, offset);
  RigidTransform inv = inv0;
  std::vector<RigidTransform> history{inv};
  double scale = scale_of(s0);
  Samples s = s0;
  for (int it = 0; it < o.max_iterations; ++it) {
    if (s.sampled < 7) break;
    scale = scale_of(s);
    Vec3 m = Vec3::Zero();
    for (std::size_t t = 0; t < n; ++t)
      if (std::isfinite(s.r[t])) m += s.y[t];
    m /= double(s.sampled);
    double rad2 = 0, rmax = 0;
    for (std::size_t t = 0; t < n; ++t)
      if (std::isfinite(s.r[t])) {
        rad2 += (s.y[t] - m).squaredNorm();
        rmax = std::max(rmax, (s.y[t] - m).norm());
      }
    const double len = std::max(std::sqrt(rad2 / double(s.sampled)), 1e-9);
    // Normal equations, summed over fixed chunks of voxels in parallel and then over the chunks in order:
    // the same bytes for any thread count.
    const std::size_t chunks = (n + kChunk - 1) / kChunk;
    std::vector<Mat8> ca(chunks, Mat8::Zero());
    std::vector<Vec8> cb(chunks, Vec8::Zero());
    for_each_index(chunks, o.parallel, [&](std::size_t c) {
      Mat8& a = ca[c];
      Vec8& b = cb[c];
      for (std::size_t t = c * kChunk; t < std::min(n, (c + 1) * kChunk); ++t) {
        const double r = s.r[t];
        if (!std::isfinite(r)) continue;
        const double u = r / scale;
        if (std::abs(u) >= 1) continue;
        const double w = (1 - u * u) * (1 - u * u);
        Vec8 j;
        j.head<3>() = (s.y[t] - m).cross(s.q[t]) / len;
        j.segment<3>(3) = s.q[t];
        j[6] = s.f[t];
        j[7] = t < nf ? -1.0 : 1.0;
        a.selfadjointView<Eigen::Lower>().rankUpdate(j, w);
        b += (w * r) * j;
      }
    }, 512);
    Mat8 a8 = Mat8::Zero();
    Vec8 b8 = Vec8::Zero();
    for (std::size_t c = 0; c < chunks; ++c) {
      a8 += ca[c];
      b8 += cb[c];
    }
    a8 = a8.selfadjointView<Eigen::Lower>();
    // The motion (6 unknowns) or the motion and the follow-up map (8), solved over the eigenvectors.
    const int dims = o.fit_intensity_map ? 8 : 6;
    const Eigen::MatrixXd a = a8.topLeftCorner(dims, dims);
    const Eigen::VectorXd b = b8.head(dims);
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(a);
    const double lmax = es.eigenvalues().maxCoeff();
    Eigen::VectorXd z = Eigen::VectorXd::Zero(dims);
    int kept = 0;
    for (int k = 0; k < dims; ++k) {
      const double l = es.eigenvalues()[k];
      if (!(l > o.degenerate_ratio * lmax) || !(lmax > 0)) continue;
      ++kept;
      z -= (es.eigenvectors().col(k).dot(b) / l) * es.eigenvectors().col(k);
    }
    res.constrained_dofs = o.fit_intensity_map ? std::min(kept, 6) : kept;
    if (o.fit_intensity_map) {
      gain += z[6];
      offset += z[7];
    }
    const Vec3 omega = z.head<3>() / len, delta = z.segment<3>(3);
    const double angle = omega.norm();
    RigidTransform inc;  // y ↦ y + ω×(y − m) + δ, exactly: rotation exp([ω]×) about m, then δ
    if (angle > 0) inc.rotation = Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix();
    inc.translation = m + delta - inc.rotation * m;
    inv = compose(inc, inv);
    res.iterations = it + 1;
    history.push_back(inv);
    s = sample(inv, gain, offset);
    const double step = angle * rmax + delta.norm();  // bounds every region voxel's move in this step
    if (step <= o.tolerance_mm) {
      res.converged = true;
      break;
    }
    if (history.size() > 5 && max_move(history[history.size() - 6], inv) <= 10 * o.tolerance_mm) {
      res.converged = true;
      break;
    }
  }
  res.refined = inv.inverse();
  res.gain = gain;
  res.offset = offset;
  res.kernel_scale = scale;
  res.sampled_fraction = double(s.sampled) / double(n);
  res.rms_initial = inlier_rms(s0, scale, nullptr);
  res.rms_final = inlier_rms(s, scale, &res.inlier_fraction);
  res.change_mm = max_move_of(sf.p, sb.p, inv, inv0);  // exact, over the region voxels
  res.change_deg = rotation_angle_deg(res.refined, initial);

  std::vector<std::string> why;
  if (!res.converged) why.push_back("did not converge in " + std::to_string(o.max_iterations) + " iterations");
  if (res.sampled_fraction < 0.5) why.push_back("only " + format_number(100 * res.sampled_fraction) + " % of the region sampled");
  const double c0 = cost_of(s0, scale), c1 = cost_of(s, scale);
  if (!(c1 <= c0 * (1 + 1e-9))) why.push_back("robust cost rose from " + format_number(c0) + " to " + format_number(c1));
  if (o.fit_intensity_map && !(gain > 0)) why.push_back("fitted a non-positive intensity gain (" + format_number(gain) + ")");
  if (!(res.change_mm <= o.max_change_mm))
    why.push_back("moved " + format_number(res.change_mm) + " mm from the initial transform (> " + format_number(o.max_change_mm) + " mm)");
  if (why.empty()) {
    res.ok = true;
    res.status = "ok";
    res.transform = res.refined;
  } else {
    res.status = "failed:";
    for (std::size_t i = 0; i < why.size(); ++i) res.status += (i ? "; " : " ") + why[i];
  }
  return res;
}

}  // namespace osteomap

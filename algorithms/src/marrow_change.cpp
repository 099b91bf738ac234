// Marrow change of one bone between two registered exams: interior voxels compared through the registration,
// smoothed within the interior, normalised by the bone's own noise, connected regions (marrow_change.h).
#include "osteomap/algorithms/marrow_change.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "internal/gaussian_smoothing.h"
#include "internal/loops.h"
#include "internal/point_kdtree.h"
#include "osteomap/algorithms/followup.h"            // robust_noise
#include "osteomap/algorithms/functional_regions.h"  // vertex_areas
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/statistics.h"

namespace osteomap {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kNoiseRounds = 10;

}  // namespace

void check_marrow_change_options(const MarrowChangeOptions& o) {
  auto bad = [](const char* field, const std::string& what) { throw InvalidOption(what, field); };
  if (!(o.depth_mm > 0) || !std::isfinite(o.depth_mm)) bad("marrow.depth_mm", "must be finite and > 0 mm");
  if (!(o.smoothing_mm >= 0) || !std::isfinite(o.smoothing_mm))
    bad("marrow.smoothing_mm", "must be finite and >= 0 mm");
  if (!(o.threshold_z > 0) || !std::isfinite(o.threshold_z))
    bad("marrow.threshold_z", "must be finite and > 0");
  if (!(o.noise_quantile >= 0 && o.noise_quantile <= 1)) bad("marrow.noise_quantile", "must lie in [0, 1]");
  if (!(o.peak_factor >= 0) || !std::isfinite(o.peak_factor))
    bad("marrow.peak_factor", "must be finite and >= 0");
  if (!(o.extent_fraction >= 0 && o.extent_fraction < 1)) bad("marrow.extent_fraction", "must lie in [0, 1)");
  if (!(o.min_volume_mm3 >= 0) || !std::isfinite(o.min_volume_mm3))
    bad("marrow.min_volume_mm3", "must be finite and >= 0 mm3");
  if (!(o.min_sigma > 0) || !std::isfinite(o.min_sigma)) bad("marrow.min_sigma", "must be finite and > 0");
  if (!(o.max_sigma >= o.min_sigma)) bad("marrow.max_sigma", "must be >= marrow.min_sigma");
  if (!(o.vertex_reach_mm > 0) || !std::isfinite(o.vertex_reach_mm))
    bad("marrow.vertex_reach_mm", "must be finite and > 0 mm");
  if (!(o.patch_margin_mm >= 0) || !std::isfinite(o.patch_margin_mm))
    bad("marrow.patch_margin_mm", "must be finite and >= 0 mm");
  if (!std::isfinite(o.followup_scale) || !std::isfinite(o.followup_offset))
    bad("marrow.followup_scale", "the follow-up intensity map must be finite");
}

namespace {

//! Trilinear value of the image at continuous index u; NaN outside the voxel centres' hull.
double trilinear(const ImageVolume& im, const Vec3& u) {
  const Index3& n = im.grid.dims();
  std::int64_t b[3];
  double w[3];
  for (int d = 0; d < 3; ++d) {
    if (!(u[d] >= 0 && u[d] <= double(n[std::size_t(d)] - 1))) return kNaN;
    b[d] = std::min<std::int64_t>(std::int64_t(std::floor(u[d])),
                                  std::max<std::int64_t>(0, n[std::size_t(d)] - 2));
    w[d] = u[d] - double(b[d]);
  }
  double s = 0;
  for (int q = 0; q < 8; ++q) {
    const double wt =
        ((q & 1) ? w[0] : 1 - w[0]) * (((q >> 1) & 1) ? w[1] : 1 - w[1]) * (((q >> 2) & 1) ? w[2] : 1 - w[2]);
    if (wt == 0.0) continue;
    const std::int64_t i = std::min(b[0] + (q & 1), n[0] - 1), j = std::min(b[1] + ((q >> 1) & 1), n[1] - 1),
                       k = std::min(b[2] + ((q >> 2) & 1), n[2] - 1);
    s += wt * double(im.at(i, j, k));
  }
  return s;
}

//! Quantile q ∈ [0, 1] of the values: statistics.h's type-7 quantile, 0 when empty.
double quantile_or_zero(std::vector<double> v, double q) {
  return v.empty() ? 0.0 : quantile(std::move(v), q);
}

}  // namespace

MarrowChangeResult marrow_change(const Mesh& baseline_surface, const Mesh* followup_surface, int label,
                                 const RigidTransform& T, const ImageVolume& base_img,
                                 const LabelVolume& base_labels, const ImageVolume& fu_img,
                                 const MarrowChangeOptions& o) {
  check_marrow_change_options(o);
  if (!base_img.grid.same_as(base_labels.grid))
    throw InvalidInput("the baseline image and mask are on different grids", "baseline_labels");
  if (baseline_surface.num_vertices() == 0)
    throw InvalidInput("label " + std::to_string(label) + ": the baseline surface has no vertex",
                       "baseline_labels");
  const Grid& g = base_labels.grid;
  MarrowChangeResult res;
  if (followup_surface) {
    res.vertex_change.assign(followup_surface->num_vertices(), kNaN);
    res.vertex_region.assign(followup_surface->num_vertices(), 0);
  }

  // The bone's voxels' index box, grown by the smoothing kernel's radius (so the smoothing sees every
  // interior voxel's neighbourhood) and one voxel.
  Index3 lo{g.nx(), g.ny(), g.nz()}, hi{-1, -1, -1};
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i)
        if (base_labels.at(i, j, k) == label) {
          lo = {std::min(lo[0], i), std::min(lo[1], j), std::min(lo[2], k)};
          hi = {std::max(hi[0], i), std::max(hi[1], j), std::max(hi[2], k)};
        }
  if (hi[0] < 0)
    throw InvalidInput("label " + std::to_string(label) + ": not in the baseline mask", "baseline_labels");
  const Vec3 sp = g.spacing();
  Vec3 sigma_vox = Vec3::Zero();
  for (int d = 0; d < 3; ++d) sigma_vox[d] = o.smoothing_mm / sp[d];
  Index3 n{};
  for (int d = 0; d < 3; ++d) {
    const std::int64_t pad = std::int64_t(internal::gaussian_kernel(sigma_vox[d]).size() / 2) + 1;
    lo[d] = std::max<std::int64_t>(0, lo[d] - pad);
    hi[d] = std::min<std::int64_t>(g.dims()[std::size_t(d)], hi[d] + pad + 1);  // exclusive
    n[d] = hi[d] - lo[d];
  }
  const std::size_t nb = std::size_t(n[0] * n[1] * n[2]);
  auto box_index = [&](std::int64_t a, std::int64_t b, std::int64_t c) {
    return std::size_t(a + n[0] * (b + n[1] * c));
  };

  // 1–2. Interior voxels, their depth and change.
  std::vector<Vec3> verts;
  verts.reserve(baseline_surface.num_vertices());
  for (VertexIndex v : baseline_surface.vertices()) {
    const auto& p = baseline_surface.point(v);
    verts.emplace_back(p.x(), p.y(), p.z());
  }
  const internal::PointKdTree tree(std::move(verts));
  std::vector<float> depth(nb, 0.0f), change(nb, 0.0f), mask(nb, 0.0f);
  const Mat4& fu_w2i = fu_img.grid.world_to_index();
  internal::for_each_index(
      std::size_t(n[1] * n[2]), o.parallel,
      [&](std::size_t row) {
        const std::int64_t b = std::int64_t(row) % n[1], c = std::int64_t(row) / n[1];
        for (std::int64_t a = 0; a < n[0]; ++a) {
          if (base_labels.at(lo[0] + a, lo[1] + b, lo[2] + c) != label) continue;
          const Vec3 x = g.to_world(lo[0] + a, lo[1] + b, lo[2] + c);
          const double dep = std::sqrt(tree.nearest_squared(x));
          const std::size_t q = box_index(a, b, c);
          depth[q] = float(dep);
          if (dep < o.depth_mm) continue;
          const Vec3 y = T.apply(x);
          const Vec3 u = fu_w2i.topLeftCorner<3, 3>() * y + fu_w2i.topRightCorner<3, 1>();
          const double f = trilinear(fu_img, u);
          if (!std::isfinite(f)) continue;
          change[q] = float(o.followup_scale * f + o.followup_offset -
                            double(base_img.at(lo[0] + a, lo[1] + b, lo[2] + c)));
          mask[q] = 1.0f;
        }
      },
      8);
  std::vector<std::size_t> interior;
  for (std::size_t q = 0; q < nb; ++q)
    if (mask[q] != 0.0f) interior.push_back(q);
  res.interior_voxels = std::int64_t(interior.size());
  if (interior.empty()) return res;

  // 3. Normalised convolution within the interior.
  std::vector<float> num(nb, 0.0f), den = mask;
  for (std::size_t q : interior) num[q] = change[q];
  internal::gaussian_smooth(num, n, sigma_vox, internal::SmoothingBorder::Zero,
                            internal::SmoothingSum::Double, o.parallel);
  internal::gaussian_smooth(den, n, sigma_vox, internal::SmoothingBorder::Zero,
                            internal::SmoothingSum::Double, o.parallel);
  std::vector<double> cs(interior.size()), raw(interior.size());
  for (std::size_t t = 0; t < interior.size(); ++t) {
    const std::size_t q = interior[t];
    cs[t] = double(num[q]) / std::max(double(den[q]), 1e-12);
    raw[t] = double(change[q]);
  }

  // 4–5. Noise and candidates (6-connected voxels of one sign with |z| ≥ threshold_z, found in box order).
  // The noise is estimated again over the voxels outside the candidates until they no longer change (at most
  // kNoiseRounds): a change over a large share of a small bone's marrow would otherwise inflate its own noise
  // and hide itself.
  std::vector<double> z(nb, 0.0);
  std::vector<int> comp(nb, 0);
  std::vector<std::vector<std::size_t>> comps;
  std::vector<std::size_t> queue;
  CueNoise noise, raw_noise;
  double own_sigma = 0.0;
  std::size_t previous_bg = 0;
  for (int round = 0; round < kNoiseRounds; ++round) {
    std::vector<double> cs_bg, raw_bg;
    for (std::size_t t = 0; t < interior.size(); ++t)
      if (comp[interior[t]] == 0) {
        cs_bg.push_back(cs[t]);
        raw_bg.push_back(raw[t]);
      }
    if (round > 0 && (cs_bg.size() == previous_bg || cs_bg.size() < interior.size() / 4))
      break;  // converged, or most of the marrow changed: keep the last estimate
    previous_bg = cs_bg.size();
    noise = robust_noise(cs_bg, o.min_sigma);
    own_sigma = noise.sigma;
    noise.sigma = std::min(noise.sigma, o.max_sigma);
    raw_noise = robust_noise(raw_bg, o.min_sigma);
    for (std::size_t t = 0; t < interior.size(); ++t) z[interior[t]] = (cs[t] - noise.median) / noise.sigma;
    std::fill(comp.begin(), comp.end(), 0);
    comps.clear();
    for (std::size_t s : interior) {
      if (comp[s] != 0 || std::abs(z[s]) < o.threshold_z) continue;
      const bool positive = z[s] > 0;
      const int id = int(comps.size()) + 1;
      comp[s] = id;
      queue.assign(1, s);
      for (std::size_t h = 0; h < queue.size(); ++h) {
        const std::size_t q = queue[h];
        const std::int64_t a = std::int64_t(q) % n[0], b = (std::int64_t(q) / n[0]) % n[1],
                           c = std::int64_t(q) / (n[0] * n[1]);
        const std::int64_t nbh[6][3] = {{a - 1, b, c}, {a + 1, b, c}, {a, b - 1, c},
                                        {a, b + 1, c}, {a, b, c - 1}, {a, b, c + 1}};
        for (const auto& w : nbh) {
          if (w[0] < 0 || w[1] < 0 || w[2] < 0 || w[0] >= n[0] || w[1] >= n[1] || w[2] >= n[2]) continue;
          const std::size_t r = box_index(w[0], w[1], w[2]);
          if (comp[r] != 0 || mask[r] == 0.0f || std::abs(z[r]) < o.threshold_z || (z[r] > 0) != positive)
            continue;
          comp[r] = id;
          queue.push_back(r);
        }
      }
      comps.push_back(queue);
    }
  }
  res.median = noise.median;
  res.sigma = noise.sigma;
  res.own_sigma = own_sigma;
  res.raw_sigma = raw_noise.sigma;
  res.candidates = std::int64_t(comps.size());
  std::vector<double> bg;
  bg.reserve(interior.size());
  for (std::size_t q : interior)
    if (comp[q] == 0) bg.push_back(std::abs(z[q]));
  res.noise_quantile_z = quantile_or_zero(bg, o.noise_quantile);
  res.peak_threshold_z = std::max(o.threshold_z, o.peak_factor * res.noise_quantile_z);

  const double vv = g.voxel_volume();
  std::vector<std::vector<std::size_t>> members;
  for (const auto& cv : comps) {
    double peak = 0;
    for (std::size_t q : cv)
      if (std::abs(z[q]) > std::abs(peak)) peak = z[q];
    if (std::abs(peak) < res.peak_threshold_z) continue;
    MarrowRegion r;
    r.bone = label;
    r.peak_z = peak;
    r.min_depth_mm = std::numeric_limits<double>::infinity();
    std::vector<std::size_t> core;
    Vec3 sum = Vec3::Zero();
    double sum_c = 0, sum_z = 0;
    std::vector<double> region_raw;
    for (std::size_t q : cv) {
      if (std::abs(z[q]) < o.extent_fraction * std::abs(peak)) continue;
      core.push_back(q);
      const std::int64_t a = std::int64_t(q) % n[0], b = (std::int64_t(q) / n[0]) % n[1],
                         c = std::int64_t(q) / (n[0] * n[1]);
      sum += g.to_world(lo[0] + a, lo[1] + b, lo[2] + c);
      sum_c += double(change[q]) - raw_noise.median;
      region_raw.push_back(double(change[q]) - raw_noise.median);
      sum_z += z[q];
      r.min_depth_mm = std::min(r.min_depth_mm, double(depth[q]));
    }
    r.voxels = std::int64_t(core.size());
    r.volume_mm3 = double(r.voxels) * vv;
    if (core.empty() || r.volume_mm3 < o.min_volume_mm3) continue;
    r.baseline_centre_mm = sum / double(r.voxels);
    r.centre_mm = T.apply(r.baseline_centre_mm);
    r.mean_change = sum_c / double(r.voxels);
    r.median_change = quantile_or_zero(region_raw, 0.5);
    r.mean_z = sum_z / double(r.voxels);
    res.regions.push_back(r);
    members.push_back(std::move(core));
  }
  std::vector<std::size_t> order(res.regions.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) {
    return res.regions[x].volume_mm3 > res.regions[y].volume_mm3;
  });
  std::vector<MarrowRegion> sorted;
  std::vector<int> region_of(nb, 0);
  for (std::size_t i = 0; i < order.size(); ++i) {
    sorted.push_back(res.regions[order[i]]);
    sorted.back().id = int(i + 1);
    for (std::size_t q : members[order[i]]) region_of[q] = int(i + 1);
  }
  res.regions = std::move(sorted);
  if (!followup_surface) return res;

  // 6. The surface: per vertex the largest |z| within vertex_reach_mm below it, and the nearest region whose
  // patch holds it.
  const Mesh& fu = *followup_surface;
  double reach = o.vertex_reach_mm;
  for (const MarrowRegion& r : res.regions) reach = std::max(reach, r.min_depth_mm + o.patch_margin_mm);
  const Mat3 inv = g.linear().inverse();
  std::int64_t w[3];
  for (int a = 0; a < 3; ++a) w[a] = std::int64_t(std::ceil(reach * inv.row(a).norm())) + 1;
  const RigidTransform Ti = T.inverse();
  std::vector<Vec3> pts(fu.num_vertices());
  for (VertexIndex v : fu.vertices()) {
    const auto& p = fu.point(v);
    pts[std::size_t(v)] = Ti.apply(Vec3(p.x(), p.y(), p.z()));
  }
  internal::for_each_index(
      pts.size(), o.parallel,
      [&](std::size_t vi) {
        const Vec3& x = pts[vi];
        const Vec3 u = g.to_index(x);
        double best_z = kNaN, best_abs = -1, best_d = std::numeric_limits<double>::infinity();
        int best_region = 0;
        std::int64_t c0[3], c1[3];
        for (int a = 0; a < 3; ++a) {
          const std::int64_t m = std::int64_t(std::llround(u[a])) - lo[a];
          c0[a] = std::max<std::int64_t>(0, m - w[a]);
          c1[a] = std::min<std::int64_t>(n[a] - 1, m + w[a]);
        }
        for (std::int64_t c = c0[2]; c <= c1[2]; ++c)
          for (std::int64_t b = c0[1]; b <= c1[1]; ++b)
            for (std::int64_t a = c0[0]; a <= c1[0]; ++a) {
              const std::size_t q = box_index(a, b, c);
              if (mask[q] == 0.0f) continue;
              const double d = (g.to_world(lo[0] + a, lo[1] + b, lo[2] + c) - x).norm();
              if (d <= o.vertex_reach_mm && std::abs(z[q]) > best_abs) {
                best_abs = std::abs(z[q]);
                best_z = z[q];
              }
              const int r = region_of[q];
              if (r > 0 && d <= res.regions[std::size_t(r - 1)].min_depth_mm + o.patch_margin_mm &&
                  d < best_d) {
                best_d = d;
                best_region = r;
              }
            }
        res.vertex_change[vi] = best_z;
        res.vertex_region[vi] = best_region;
      },
      64);
  const std::vector<double> area = vertex_areas(fu);
  for (std::size_t vi = 0; vi < pts.size(); ++vi)
    if (res.vertex_region[vi] > 0) {
      MarrowRegion& r = res.regions[std::size_t(res.vertex_region[vi] - 1)];
      r.area_mm2 += area[vi];
      ++r.patch_vertices;
    }
  return res;
}

}  // namespace osteomap

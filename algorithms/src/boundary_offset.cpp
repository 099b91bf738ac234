#include "osteomap/algorithms/boundary_offset.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "internal/loops.h"
#include "internal/smoothed_crop.h"
#include "internal/vertex_normals.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/statistics.h"

namespace osteomap {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
}

BoundaryOffsetResult boundary_offset(const Mesh& mesh, const ImageVolume& image,
                                     const BoundaryOffsetOptions& o) {
  if (!(o.reach_vox > 0) || !(o.step_vox > 0) || o.step_vox > o.reach_vox || !(o.smoothing_sigma_vox >= 0) ||
      !(o.warn_vox > 0))
    throw InvalidInput(
        "boundary_offset: reach, step and warning distance must be positive (step ≤ reach), "
        "smoothing ≥ 0");
  BoundaryOffsetResult r;
  const std::size_t nv = mesh.num_vertices();
  r.offset_vox.assign(nv, kNaN);
  if (mesh.number_of_vertices() == 0) return r;
  const Grid& g = image.grid;
  const double h = std::cbrt(g.voxel_volume());  // one voxel, mm
  const double reach_mm = o.reach_vox * h;

  // The index box of every sample (the vertices ± reach), and the smoothed image on it.
  std::vector<VertexIndex> verts(mesh.vertices().begin(), mesh.vertices().end());
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (VertexIndex v : verts) {
    const auto& p = mesh.point(v);
    const Vec3 u = g.to_index(Vec3(p.x(), p.y(), p.z()));
    if (!u.allFinite()) continue;
    lo = lo.cwiseMin(u);
    hi = hi.cwiseMax(u);
  }
  if (!lo.allFinite() || !hi.allFinite()) return r;
  const Mat3 inv = g.linear().inverse();
  Index3 blo{}, bhi{};
  for (int a = 0; a < 3; ++a) {
    const double grow = reach_mm * inv.row(a).norm() + 2.0;
    const std::int64_t n = g.dims()[std::size_t(a)];
    // Clamped in double first: a vertex far outside the image must not overflow the integer conversion.
    blo[a] = std::int64_t(std::clamp(std::floor(lo[a] - grow), 0.0, double(n - 1)));
    bhi[a] = std::int64_t(std::clamp(std::ceil(hi[a] + grow) + 1.0, double(blo[a] + 1), double(n)));
  }
  const internal::Crop crop =
      internal::smoothed_crop(image, blo, bhi, Vec3::Constant(o.smoothing_sigma_vox), o.parallel);

  const std::vector<Vec3> normals = internal::vertex_normals(mesh);
  const int half = int(std::floor(o.reach_vox / o.step_vox + 1e-9));
  const int ns = 2 * half + 1;
  internal::for_each_index(
      verts.size(), o.parallel,
      [&](std::size_t i) {
        const std::size_t v = std::size_t(verts[i]);
        const Vec3& n = normals[v];
        if (n.squaredNorm() == 0) return;
        const auto& p = mesh.point(verts[i]);
        const Vec3 x(p.x(), p.y(), p.z());
        std::vector<double> f(static_cast<std::size_t>(ns));
        for (int s = 0; s < ns; ++s) {
          const double t = (s - half) * o.step_vox * h;
          f[std::size_t(s)] = internal::trilinear(crop, g.to_index(x + t * n));
          if (!std::isfinite(f[std::size_t(s)])) return;  // the profile leaves the image
        }
        // |dI/dt| by central differences; its first largest value, refined by a parabola.
        int best = -1;
        double bd = -1.0;
        std::vector<double> d(static_cast<std::size_t>(ns), 0.0);
        for (int s = 1; s + 1 < ns; ++s) {
          d[std::size_t(s)] = std::abs(f[std::size_t(s + 1)] - f[std::size_t(s - 1)]);
          if (d[std::size_t(s)] > bd) {
            bd = d[std::size_t(s)];
            best = s;
          }
        }
        // A flat profile (a step below 1e-4 of the grey level: rounding of the smoothing) has no edge.
        double fmax = 0.0;
        for (double x : f) fmax = std::max(fmax, std::abs(x));
        if (best < 0 || !(bd > 1e-4 * fmax)) return;
        double t = double(best - half);
        if (best > 1 && best + 2 < ns) {
          const double a = d[std::size_t(best - 1)], b = d[std::size_t(best)], c = d[std::size_t(best + 1)];
          const double den = a - 2 * b + c;
          if (den < 0) t += std::clamp(0.5 * (a - c) / den, -0.5, 0.5);
        }
        r.offset_vox[v] = t * o.step_vox;
      },
      256);

  std::vector<double> used;
  for (double x : r.offset_vox)
    if (std::isfinite(x)) used.push_back(x);
  r.vertices_profiled = std::int64_t(used.size());
  if (used.empty()) return r;
  r.median_vox = median(used);
  r.median_mm = r.median_vox * h;
  const double side = r.median_vox >= 0 ? 1.0 : -1.0;
  std::int64_t same = 0;
  for (double x : used) same += side * x >= 0.5 * o.warn_vox;
  r.same_side_fraction = double(same) / double(used.size());
  if (std::abs(r.median_vox) >= o.warn_vox) {
    char b[400];
    std::snprintf(
        b, sizeof b,
        "the image's edge lies %.2f voxel (%.2f mm) %s the surface (median over %lld vertices, %.0f %% "
        "on that side): the mask looks %s by about that much; internal and external then read %s",
        std::abs(r.median_vox), std::abs(r.median_mm), r.median_vox > 0 ? "outside" : "inside",
        (long long)used.size(), 100.0 * r.same_side_fraction,
        r.median_vox > 0 ? "too small (eroded)" : "too large (dilated)",
        r.median_vox > 0 ? "the bone's inner layers and its cortex"
                         : "the tissue around the bone and the cortex");
    r.warning = b;
  }
  return r;
}

}  // namespace osteomap

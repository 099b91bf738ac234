// Body centroid from the mask: exact EDT (Felzenszwalb–Huttenlocher), core at a fraction of the maximum
// distance, largest 26-connected component, centroid, refined by the canal method's body region. No CGAL
// here.
#include "osteomap/algorithms/body_centroid.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "osteomap/algorithms/label_checks.h"
#include "osteomap/algorithms/vertebra_regions.h"
#include "osteomap/core/errors.h"

namespace osteomap {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

//! 1-D squared distance transform of the sampled function f (n samples, spacing s mm), in place through
//! the scratch buffers: out[p] = min_q ( (s·(p − q))² + f[q] ). Samples with f = +∞ contribute nothing.
void dt_1d(const double* f, double* out, std::int64_t n, double s, std::vector<std::int64_t>& v,
           std::vector<double>& z) {
  v.resize(std::size_t(n));
  z.resize(std::size_t(n) + 1);
  const double s2 = s * s;
  std::int64_t k = -1;  // index of the rightmost parabola of the lower envelope
  for (std::int64_t q = 0; q < n; ++q) {
    if (!(f[q] < kInf)) continue;
    const double fq = f[q] + s2 * double(q) * double(q);
    while (k >= 0) {
      const std::int64_t p = v[std::size_t(k)];
      const double fp = f[p] + s2 * double(p) * double(p);
      // Abscissa (in index units) where parabola q starts to be below parabola p.
      const double x = (fq - fp) / (2.0 * s2 * double(q - p));
      if (x <= z[std::size_t(k)]) {
        --k;
      } else {
        ++k;
        v[std::size_t(k)] = q;
        z[std::size_t(k)] = x;
        z[std::size_t(k) + 1] = kInf;
        break;
      }
    }
    if (k < 0) {
      k = 0;
      v[0] = q;
      z[0] = -kInf;
      z[1] = kInf;
    }
  }
  if (k < 0) {
    std::fill(out, out + n, kInf);
    return;
  }
  std::int64_t j = 0;
  for (std::int64_t p = 0; p < n; ++p) {
    while (z[std::size_t(j) + 1] < double(p)) ++j;
    const double d = double(p - v[std::size_t(j)]);
    out[p] = s2 * d * d + f[v[std::size_t(j)]];
  }
}

//! One separable pass along `axis` over every grid line of the box (in place on d).
void dt_axis(std::vector<double>& d, const Index3& dims, int axis, double spacing, bool parallel) {
  const std::int64_t n = dims[std::size_t(axis)];
  const std::int64_t stride = axis == 0 ? 1 : axis == 1 ? dims[0] : dims[0] * dims[1];
  const int a1 = axis == 0 ? 1 : 0;
  const int a2 = axis == 2 ? 1 : 2;
  const std::int64_t n1 = dims[std::size_t(a1)];
  const std::int64_t n2 = dims[std::size_t(a2)];
  const std::int64_t s1 = a1 == 0 ? 1 : a1 == 1 ? dims[0] : dims[0] * dims[1];
  const std::int64_t s2 = a2 == 0 ? 1 : a2 == 1 ? dims[0] : dims[0] * dims[1];
  auto run = [&](std::int64_t lo, std::int64_t hi) {
    std::vector<double> in(static_cast<std::size_t>(n)), out(static_cast<std::size_t>(n)), z;
    std::vector<std::int64_t> v;
    for (std::int64_t line = lo; line < hi; ++line) {
      const std::int64_t base = (line % n1) * s1 + (line / n1) * s2;
      for (std::int64_t p = 0; p < n; ++p) in[std::size_t(p)] = d[std::size_t(base + p * stride)];
      dt_1d(in.data(), out.data(), n, spacing, v, z);
      for (std::int64_t p = 0; p < n; ++p) d[std::size_t(base + p * stride)] = out[std::size_t(p)];
    }
  };
  const std::int64_t lines = n1 * n2;
  if (parallel) {
    tbb::parallel_for(tbb::blocked_range<std::int64_t>(0, lines, 64),
                      [&](const tbb::blocked_range<std::int64_t>& r) { run(r.begin(), r.end()); });
  } else {
    run(0, lines);
  }
}

}  // namespace

std::vector<double> squared_distance_transform(const std::vector<std::uint8_t>& mask, const Index3& dims,
                                               const Vec3& spacing_mm, bool parallel) {
  if (dims[0] < 1 || dims[1] < 1 || dims[2] < 1 || std::int64_t(mask.size()) != dims[0] * dims[1] * dims[2])
    throw InvalidInput("distance transform: mask of " + std::to_string(mask.size()) +
                       " voxels does not match dims " + std::to_string(dims[0]) + "×" +
                       std::to_string(dims[1]) + "×" + std::to_string(dims[2]));
  for (int a = 0; a < 3; ++a)
    if (!std::isfinite(spacing_mm[a]) || !(spacing_mm[a] > 0.0))
      throw InvalidInput("distance transform: spacing along axis " + std::to_string(a) +
                         " is not finite and > 0");
  std::vector<double> d(mask.size());
  for (std::size_t i = 0; i < mask.size(); ++i) d[i] = mask[i] ? kInf : 0.0;
  for (int a = 0; a < 3; ++a) dt_axis(d, dims, a, spacing_mm[a], parallel);
  for (std::size_t i = 0; i < mask.size(); ++i)
    if (!mask[i]) d[i] = 0.0;
  return d;
}

BodyCentroidResult estimate_body_centroid(const LabelVolume& labels, int label,
                                          const BodyCentroidOptions& options) {
  return estimate_body_centroid(labels, label, label_box(labels, label), options);
}

BodyCentroidResult estimate_body_centroid(const LabelVolume& labels, int label, const LabelBox& box,
                                          const BodyCentroidOptions& options) {
  if (!(options.core_fraction > 0.0 && options.core_fraction <= 1.0))
    throw InvalidInput("body centroid: core_fraction " + std::to_string(options.core_fraction) +
                       " not in (0, 1]");
  const Grid& g = labels.grid;
  if (labels.data.size() != std::size_t(g.size()))
    throw InvalidInput("body centroid: label volume holds " + std::to_string(labels.data.size()) +
                       " values for a grid of " + g.dims_string());
  const std::int64_t count = box.voxels;
  if (count == 0) throw InvalidInput("label " + std::to_string(label) + ": not present in the mask");
  const Index3& lo = box.lo;
  const Index3& hi = box.hi;

  // Padded box: one voxel of background all around (outside the volume counts as background too).
  const Index3 o{lo[0] - 1, lo[1] - 1, lo[2] - 1};
  const Index3 dims{hi[0] - lo[0] + 3, hi[1] - lo[1] + 3, hi[2] - lo[2] + 3};
  auto box_index = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    return i + dims[0] * (j + dims[1] * k);
  };
  std::vector<std::uint8_t> mask(std::size_t(dims[0] * dims[1] * dims[2]), 0);
  for (std::int64_t k = 1; k + 1 < dims[2]; ++k)
    for (std::int64_t j = 1; j + 1 < dims[1]; ++j)
      for (std::int64_t i = 1; i + 1 < dims[0]; ++i)
        if (labels.at(o[0] + i, o[1] + j, o[2] + k) == label) mask[std::size_t(box_index(i, j, k))] = 1;

  if (options.fill_holes) {
    // Background not 6-connected to the box's border is a hole of the segmentation: count it as bone.
    std::vector<std::uint8_t> outside(mask.size(), 0);
    std::vector<std::int64_t> queue;
    for (std::int64_t k = 0; k < dims[2]; ++k)
      for (std::int64_t j = 0; j < dims[1]; ++j)
        for (std::int64_t i = 0; i < dims[0]; ++i)
          if (i == 0 || j == 0 || k == 0 || i + 1 == dims[0] || j + 1 == dims[1] || k + 1 == dims[2]) {
            const std::int64_t n = box_index(i, j, k);
            outside[std::size_t(n)] = 1;
            queue.push_back(n);
          }
    const std::int64_t step[3] = {1, dims[0], dims[0] * dims[1]};
    for (std::size_t qi = 0; qi < queue.size(); ++qi) {
      const std::int64_t c = queue[qi];
      const std::int64_t ijk[3] = {c % dims[0], (c / dims[0]) % dims[1], c / (dims[0] * dims[1])};
      for (int a = 0; a < 3; ++a)
        for (int s = -1; s <= 1; s += 2) {
          const std::int64_t t = ijk[a] + s;
          if (t < 0 || t >= dims[a]) continue;
          const std::int64_t n = c + s * step[a];
          if (!mask[std::size_t(n)] && !outside[std::size_t(n)]) {
            outside[std::size_t(n)] = 1;
            queue.push_back(n);
          }
        }
    }
    for (std::size_t i = 0; i < mask.size(); ++i)
      if (!outside[i]) mask[i] = 1;
  }

  const std::vector<double> d2 = squared_distance_transform(mask, dims, g.spacing(), options.parallel);
  double max_d2 = 0.0;
  for (std::size_t i = 0; i < d2.size(); ++i)
    if (mask[i]) max_d2 = std::max(max_d2, d2[i]);
  const double max_d = std::sqrt(max_d2);
  // Core and its 26-connected components, labelled in order of their lowest linear index (BFS).
  struct Core {
    std::int64_t voxels = 0, best_size = 0;
    Vec3 best_sum = Vec3::Zero();
    int components = 0;
  };
  std::vector<std::int32_t> comp(mask.size(), -1);
  std::vector<std::uint8_t> core(mask.size(), 0);
  std::vector<std::int64_t> queue;
  auto find_core = [&](double fraction) {
    Core c;
    const double thr = fraction * max_d, thr2 = thr * thr;
    std::fill(comp.begin(), comp.end(), -1);
    for (std::size_t i = 0; i < mask.size(); ++i) {
      core[i] = mask[i] && d2[i] >= thr2;
      c.voxels += core[i];
    }
    for (std::int64_t start = 0; start < std::int64_t(mask.size()); ++start) {
      if (!core[std::size_t(start)] || comp[std::size_t(start)] >= 0) continue;
      const int id = c.components++;
      queue.assign(1, start);
      comp[std::size_t(start)] = id;
      Vec3 sum = Vec3::Zero();
      for (std::size_t qi = 0; qi < queue.size(); ++qi) {
        const std::int64_t v = queue[qi];
        const std::int64_t ci = v % dims[0], cj = (v / dims[0]) % dims[1], ck = v / (dims[0] * dims[1]);
        sum += Vec3(double(ci), double(cj), double(ck));
        // The core lies strictly inside the padded box (border voxels are background): no bounds checks.
        for (int dk = -1; dk <= 1; ++dk)
          for (int dj = -1; dj <= 1; ++dj)
            for (int di = -1; di <= 1; ++di) {
              const std::int64_t n = box_index(ci + di, cj + dj, ck + dk);
              if (core[std::size_t(n)] && comp[std::size_t(n)] < 0) {
                comp[std::size_t(n)] = id;
                queue.push_back(n);
              }
            }
      }
      if (std::int64_t(queue.size()) > c.best_size) {
        c.best_size = std::int64_t(queue.size());
        c.best_sum = sum;
      }
    }
    return c;
  };
  // A flattened (e.g. compressed) body may be no thicker than the arch: the core at core_fraction then
  // splits into small pieces. Lower the fraction in steps of 0.1 (not below 0.5) until the largest piece
  // holds at least min_component_share of the core.
  double fraction = options.core_fraction;
  Core best = find_core(fraction);
  for (double f = fraction - 0.1;
       f >= 0.5 - 1e-9 && double(best.best_size) < options.min_component_share * double(best.voxels);
       f -= 0.1) {
    const Core c = find_core(f);
    if (double(c.best_size) >= options.min_component_share * double(c.voxels)) {
      best = c;
      fraction = f;
    }
  }
  const std::int64_t best_size = best.best_size, core_voxels = best.voxels;
  const Vec3 best_sum = best.best_sum;
  const int ncomp = best.components;

  BodyCentroidResult r;
  const Vec3 mean_box = best_sum / double(best_size);
  r.centroid_voxel = mean_box + Vec3(double(o[0]), double(o[1]), double(o[2]));
  r.centroid_mm = g.to_world(r.centroid_voxel);
  r.max_distance_mm = max_d;
  r.label_voxels = count;
  r.core_voxels = core_voxels;
  r.centroid_voxels = best_size;
  r.core_components = ncomp;
  r.core_fraction = fraction;
  r.core_centroid_mm = r.centroid_mm;
  if (options.refine) {
    VertebraRegionsOptions ro;
    ro.parallel = options.parallel;
    ro.prepared = prepare_vertebra(labels, label, ro, &box);
    const BodyRegionCentroid b = body_region_centroid(labels, label, r.core_centroid_mm, ro);
    if (b.refined) {
      r.refined = true;
      r.centroid_mm = b.centroid_mm;
      r.centroid_voxel = g.to_index(b.centroid_mm);
    }
  }
  return r;
}

}  // namespace osteomap

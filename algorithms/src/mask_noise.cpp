#include "osteomap/algorithms/mask_noise.h"

#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <tuple>
#include <utility>

#include "internal/counter_random.h"
#include "internal/loops.h"
#include "internal/point_kdtree.h"
#include "internal/smooth_field.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"

namespace osteomap {

namespace {

using internal::counter_bits;
using internal::counter_uniform;
using internal::for_each_index;
using internal::format_number;

//! The random stream of a model (part of every counter key).
std::uint64_t stream_of(MaskNoiseModel m) {
  return 0x6d61736b6e6f6973ull + std::uint64_t(m);  // "masknois" + model
}

const std::array<Index3, 6> kFace{{{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}}};

std::vector<Index3> neighbour_offsets(bool conn26) {
  if (!conn26) return {kFace.begin(), kFace.end()};
  std::vector<Index3> out;
  for (std::int64_t dk = -1; dk <= 1; ++dk)
    for (std::int64_t dj = -1; dj <= 1; ++dj)
      for (std::int64_t di = -1; di <= 1; ++di)
        if (di != 0 || dj != 0 || dk != 0) out.push_back({di, dj, dk});
  return out;
}

//! Inclusive index box and voxel count of one label.
struct Box {
  Index3 lo{std::numeric_limits<std::int64_t>::max(), std::numeric_limits<std::int64_t>::max(),
            std::numeric_limits<std::int64_t>::max()};
  Index3 hi{-1, -1, -1};
  std::int64_t count = 0;
};

std::map<int, Box> label_boxes(const LabelVolume& m) {
  std::map<int, Box> out;
  const Grid& g = m.grid;
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j) {
      const std::int32_t* row = &m.data[std::size_t(g.linear_index(0, j, k))];
      for (std::int64_t i = 0; i < g.nx(); ++i) {
        if (row[i] == 0) continue;
        Box& b = out[row[i]];
        const Index3 p{i, j, k};
        for (std::size_t a = 0; a < 3; ++a) {
          b.lo[a] = std::min(b.lo[a], p[a]);
          b.hi[a] = std::max(b.hi[a], p[a]);
        }
        ++b.count;
      }
    }
  return out;
}

//! Norms of the rows of the inverse linear part: a world displacement w moves index a by at most
//! |w| · row_norm[a].
Vec3 index_row_norms(const Grid& g) {
  const Mat3 inv = g.world_to_index().topLeftCorner<3, 3>();
  return Vec3(inv.row(0).norm(), inv.row(1).norm(), inv.row(2).norm());
}

//! Index reach per axis of a world distance r_mm (+ `extra` voxels).
Index3 reach(const Grid& g, double r_mm, std::int64_t extra) {
  const Vec3 rn = index_row_norms(g);
  Index3 k{};
  for (int a = 0; a < 3; ++a)
    k[std::size_t(a)] = std::int64_t(std::ceil(std::max(0.0, r_mm) * rn[a])) + extra;
  return k;
}

//! The reach of a surface at distance ≤ r_mm from a voxel centre c, per axis: the surface lies in the cubes
//! (of 8 voxel centres) that hold a voxel of the label and one of another value, so some corner x of such a
//! cube has |c_a − x_a| ≤ r_mm · row_norm[a] + 1, an integer bound: floor(r_mm · row_norm[a]) + 1 (with a
//! relative 1e-9 against the rounding of an exact integer product).
Index3 surface_reach(const Grid& g, double r_mm) {
  const Vec3 rn = index_row_norms(g);
  Index3 k{};
  for (int a = 0; a < 3; ++a) {
    const double x = std::max(0.0, r_mm) * rn[a];
    k[std::size_t(a)] = std::int64_t(std::floor(x * (1.0 + 1e-9) + 1e-9)) + 1;
  }
  return k;
}

//! The index box [lo, hi) of an inclusive box padded by `pad`, clamped to the grid.
std::pair<Index3, Index3> padded_box(const Grid& g, const Box& b, const Index3& pad) {
  Index3 lo{}, hi{};
  for (std::size_t a = 0; a < 3; ++a) {
    lo[a] = std::max<std::int64_t>(0, b.lo[a] - pad[a]);
    hi[a] = std::min<std::int64_t>(g.dims()[a], b.hi[a] + 1 + pad[a]);
  }
  return {lo, hi};
}

//! Separable box dilation on a dims-sized 0/1 array: out[v] = 1 when some voxel within |Δ_a| ≤ k[a] (per
//! axis) is 1; positions beyond the array count as `outside`.
std::vector<std::uint8_t> box_near(const std::vector<std::uint8_t>& src, const Index3& dims, const Index3& k,
                                   bool outside) {
  std::vector<std::uint8_t> cur = src, next(src.size());
  const std::array<std::int64_t, 3> stride{1, dims[0], dims[0] * dims[1]};
  for (std::size_t a = 0; a < 3; ++a) {
    const std::int64_t n = dims[a], r = k[a];
    const std::size_t b = (a + 1) % 3, c = (a + 2) % 3;
    std::vector<std::int64_t> prefix(std::size_t(n + 1));
    for (std::int64_t v = 0; v < dims[c]; ++v)
      for (std::int64_t u = 0; u < dims[b]; ++u) {
        const std::int64_t base = u * stride[b] + v * stride[c];
        prefix[0] = 0;
        for (std::int64_t t = 0; t < n; ++t)
          prefix[std::size_t(t + 1)] = prefix[std::size_t(t)] + cur[std::size_t(base + t * stride[a])];
        for (std::int64_t t = 0; t < n; ++t) {
          const std::int64_t l = t - r, h = t + r;
          bool any = (l < 0 || h >= n) && outside;
          if (!any)
            any = prefix[std::size_t(std::min(h, n - 1) + 1)] -
                      prefix[std::size_t(std::max<std::int64_t>(l, 0))] >
                  0;
          next[std::size_t(base + t * stride[a])] = any ? 1 : 0;
        }
      }
    std::swap(cur, next);
  }
  return cur;
}

struct Context {
  const LabelVolume& in;
  const MaskNoiseOptions& opt;
  std::vector<int> labels;  // listed, increasing
  double voxel = 1.0;       // cube root of the voxel volume, mm
  bool listed(std::int32_t v) const { return v != 0 && std::binary_search(labels.begin(), labels.end(), v); }
};

// ---------------------------------------------------------------------------------------------------------
// Boundary flips.

void boundary_flips(const Context& c, LabelVolume& out) {
  const Grid& g = c.in.grid;
  const std::uint64_t stream = stream_of(MaskNoiseModel::BoundaryFlips);
  const double p = c.opt.level;
  auto allowed = [&](std::int32_t a) { return a == 0 || c.listed(a); };
  for_each_index(
      std::size_t(g.nz()), c.opt.parallel,
      [&](std::size_t ks) {
        const auto k = std::int64_t(ks);
        std::array<std::int32_t, 6> cand{};
        for (std::int64_t j = 0; j < g.ny(); ++j)
          for (std::int64_t i = 0; i < g.nx(); ++i) {
            const std::int64_t idx = g.linear_index(i, j, k);
            const std::int32_t a = c.in.data[std::size_t(idx)];
            if (!allowed(a)) continue;
            int n = 0;
            for (const Index3& d : kFace) {
              const std::int64_t x = i + d[0], y = j + d[1], z = k + d[2];
              if (!g.contains(x, y, z)) continue;
              const std::int32_t b = c.in.at(x, y, z);
              if (b != a && allowed(b) && (a != 0 || b != 0)) cand[std::size_t(n++)] = b;
            }
            if (n == 0) continue;
            if (counter_uniform(c.opt.seed, stream, a, idx, 0) >= p) continue;
            const int pick = std::min(n - 1, int(counter_uniform(c.opt.seed, stream, a, idx, 1) * n));
            out.data[std::size_t(idx)] = cand[std::size_t(pick)];
          }
      },
      1);
}

// ---------------------------------------------------------------------------------------------------------
// Dilation / erosion.

void morphology(const Context& c, LabelVolume& out, int iterations, bool conn26, bool dilate) {
  const Grid& g = c.in.grid;
  const std::vector<Index3> nb = neighbour_offsets(conn26);
  // Work box: the listed labels' union box, padded by the iteration count for a dilation.
  Box u;
  for (const auto& [l, b] : label_boxes(c.in)) {
    if (!c.listed(l)) continue;
    for (std::size_t a = 0; a < 3; ++a) {
      u.lo[a] = std::min(u.lo[a], b.lo[a]);
      u.hi[a] = std::max(u.hi[a], b.hi[a]);
    }
  }
  const std::int64_t pad = dilate ? iterations : 0;
  const auto [lo, hi] = padded_box(g, u, {pad, pad, pad});
  LabelVolume cur = c.in;
  for (int it = 0; it < iterations; ++it) {
    LabelVolume next = cur;
    for_each_index(
        std::size_t(hi[2] - lo[2]), c.opt.parallel,
        [&](std::size_t ks) {
          const std::int64_t k = lo[2] + std::int64_t(ks);
          for (std::int64_t j = lo[1]; j < hi[1]; ++j)
            for (std::int64_t i = lo[0]; i < hi[0]; ++i) {
              const std::int32_t v = cur.at(i, j, k);
              if (dilate) {
                if (v != 0) continue;
                std::int32_t best = 0;
                for (const Index3& d : nb) {
                  const std::int64_t x = i + d[0], y = j + d[1], z = k + d[2];
                  if (!g.contains(x, y, z)) continue;
                  const std::int32_t b = cur.at(x, y, z);
                  if (c.listed(b) && (best == 0 || b < best)) best = b;
                }
                if (best != 0) next.at(i, j, k) = best;
              } else {
                if (!c.listed(v)) continue;
                for (const Index3& d : nb) {
                  const std::int64_t x = i + d[0], y = j + d[1], z = k + d[2];
                  if (g.contains(x, y, z) && cur.at(x, y, z) != v) {
                    next.at(i, j, k) = 0;
                    break;
                  }
                }
              }
            }
        },
        1);
    cur = std::move(next);
  }
  out = std::move(cur);
}

// ---------------------------------------------------------------------------------------------------------
// Signed-distance thresholds (SurfaceOffset, SmoothDisplacement): the label becomes {d < t(x)}.

struct DistanceChange {
  std::int64_t index = 0;
  double dist = 0.0;
  std::int32_t label = 0;
  bool join = false;  // background → label (else label → background)
};

using AabbPrimitive = CGAL::AABB_face_graph_triangle_primitive<Mesh>;
using AabbTree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, AabbPrimitive>>;

//! The changes of one label. `threshold(i, j, k)` is t in mm at a voxel (global indices), |t| ≤ r_mm.
template <class Threshold>
std::vector<DistanceChange> distance_threshold_label(const Context& c, int label, const Box& box, double r_mm,
                                                     const Threshold& threshold) {
  const Grid& g = c.in.grid;
  const Index3 k_near = surface_reach(g, r_mm);
  const auto [lo, hi] = padded_box(g, box, {k_near[0] + 2, k_near[1] + 2, k_near[2] + 2});
  const LabelVolume crop_mask = crop(c.in, lo, hi);
  ExtractSurfacesOptions eo;
  eo.labels = {label};
  // The whole mask, not the crop: extract_surfaces splits quads by comparing diagonals in absolute index
  // coordinates, so exact ties can go the other way on a crop (up to 0.09 mm on a ball of radius 7) and the
  // crop's surface would not be the pipeline's. It crops to the label's box itself.
  const ExtractSurfacesResult surf = extract_surfaces(c.in, eo);
  const Mesh& mesh = *surf.surfaces.front().mesh;
  AabbTree tree(faces(mesh).first, faces(mesh).second, mesh);
  tree.build();
  tree.accelerate_distance_queries();

  const Index3 cd = crop_mask.grid.dims();
  std::vector<std::uint8_t> in_label(crop_mask.data.size()), not_label(crop_mask.data.size());
  for (std::size_t v = 0; v < crop_mask.data.size(); ++v) {
    in_label[v] = crop_mask.data[v] == label;
    not_label[v] = !in_label[v];
  }
  const std::vector<std::uint8_t> near_label = box_near(in_label, cd, k_near, false);
  const std::vector<std::uint8_t> near_other = box_near(not_label, cd, k_near, true);

  struct Candidate {
    std::int64_t index;
    Vec3 world;
    double t;
    bool join;
  };
  std::vector<Candidate> cand;
  for (std::int64_t k = 0; k < cd[2]; ++k)
    for (std::int64_t j = 0; j < cd[1]; ++j)
      for (std::int64_t i = 0; i < cd[0]; ++i) {
        const auto v = std::size_t(crop_mask.grid.linear_index(i, j, k));
        const std::int32_t val = crop_mask.data[v];
        const bool join = val == 0 && near_label[v];
        const bool leave = val == label && near_other[v];
        if (!join && !leave) continue;
        const std::int64_t gi = i + lo[0], gj = j + lo[1], gk = k + lo[2];
        const double t = threshold(gi, gj, gk);
        if (join ? !(t > 0.0) : !(t < 0.0)) continue;
        cand.push_back({g.linear_index(gi, gj, gk), g.to_world(gi, gj, gk), t, join});
      }
  std::vector<double> dist(cand.size());
  for_each_index(
      cand.size(), c.opt.parallel,
      [&](std::size_t n) {
        const Vec3& p = cand[n].world;
        dist[n] = std::sqrt(double(tree.squared_distance(Point3(p[0], p[1], p[2]))));
      },
      64);
  std::vector<DistanceChange> out;
  for (std::size_t n = 0; n < cand.size(); ++n) {
    // Signed distance d = +dist outside, −dist inside; the voxel is in the new label iff d < t.
    const bool change = cand[n].join ? dist[n] < cand[n].t : -dist[n] >= cand[n].t;
    if (change) out.push_back({cand[n].index, dist[n], label, cand[n].join});
  }
  return out;
}

template <class Threshold>
void distance_threshold(const Context& c, LabelVolume& out, double r_mm, const Threshold& threshold) {
  const std::map<int, Box> boxes = label_boxes(c.in);
  std::vector<std::vector<DistanceChange>> per_label(c.labels.size());
  for_each_index(
      c.labels.size(), c.opt.parallel,
      [&](std::size_t n) {
        per_label[n] = distance_threshold_label(c, c.labels[n], boxes.at(c.labels[n]), r_mm, threshold);
      },
      1);
  std::vector<DistanceChange> joins;
  for (const auto& changes : per_label)
    for (const DistanceChange& ch : changes) {
      if (ch.join)
        joins.push_back(ch);
      else
        out.data[std::size_t(ch.index)] = 0;
    }
  std::sort(joins.begin(), joins.end(), [](const DistanceChange& a, const DistanceChange& b) {
    return std::tie(a.index, a.dist, a.label) < std::tie(b.index, b.dist, b.label);
  });
  for (std::size_t n = 0; n < joins.size(); ++n)
    if (n == 0 || joins[n].index != joins[n - 1].index)
      out.data[std::size_t(joins[n].index)] = joins[n].label;
}

// ---------------------------------------------------------------------------------------------------------
// Islands and cavities.

//! Index offsets of the ball of radius r_mm around a voxel centre (world distances through the affine).
std::vector<Index3> ball_offsets(const Grid& g, double r_mm) {
  const Index3 k = reach(g, r_mm, 0);
  const Mat3 a = g.linear();
  std::vector<Index3> out;
  for (std::int64_t dk = -k[2]; dk <= k[2]; ++dk)
    for (std::int64_t dj = -k[1]; dj <= k[1]; ++dj)
      for (std::int64_t di = -k[0]; di <= k[0]; ++di)
        if ((a * Vec3(double(di), double(dj), double(dk))).norm() <= r_mm) out.push_back({di, dj, dk});
  return out;
}

//! World centres of a label's boundary voxels within an index box: label voxels with a 6-neighbour of
//! another value (and, when `border_counts`, on the grid's border).
std::vector<Vec3> boundary_centres(const LabelVolume& m, int label, const Index3& lo, const Index3& hi,
                                   bool border_counts) {
  const Grid& g = m.grid;
  std::vector<Vec3> out;
  for (std::int64_t k = lo[2]; k < hi[2]; ++k)
    for (std::int64_t j = lo[1]; j < hi[1]; ++j)
      for (std::int64_t i = lo[0]; i < hi[0]; ++i) {
        if (m.at(i, j, k) != label) continue;
        bool b = false;
        for (const Index3& d : kFace) {
          const std::int64_t x = i + d[0], y = j + d[1], z = k + d[2];
          if (!g.contains(x, y, z) ? border_counts : m.at(x, y, z) != label) {
            b = true;
            break;
          }
        }
        if (b) out.push_back(g.to_world(i, j, k));
      }
  return out;
}

struct Keyed {
  std::uint64_t key;
  std::int64_t index;
  bool operator<(const Keyed& o) const { return std::tie(key, index) < std::tie(o.key, o.index); }
};

//! Candidate centres of one label, in random-key order.
std::vector<Keyed> blob_pool(const Context& c, int label, const Box& box, bool islands) {
  const Grid& g = c.in.grid;
  const Vec3 sp = g.spacing();
  const double r_mm = c.opt.blob_radius_vox * c.voxel, inner = r_mm + sp.maxCoeff();
  const double outer = inner + c.opt.shell_vox * c.voxel;
  const std::uint64_t stream = stream_of(islands ? MaskNoiseModel::Islands : MaskNoiseModel::Cavities);
  std::vector<Keyed> pool;
  if (islands) {
    const Index3 kr = reach(g, outer, 1);
    const auto [lo, hi] = padded_box(g, box, kr);
    const internal::PointKdTree tree(boundary_centres(c.in, label, {box.lo[0], box.lo[1], box.lo[2]},
                                                      {box.hi[0] + 1, box.hi[1] + 1, box.hi[2] + 1}, false));
    const Index3 cd{hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
    std::vector<std::uint8_t> in_label(std::size_t(cd[0] * cd[1] * cd[2]));
    std::vector<std::int64_t> idx;
    for (std::int64_t k = lo[2]; k < hi[2]; ++k)
      for (std::int64_t j = lo[1]; j < hi[1]; ++j)
        for (std::int64_t i = lo[0]; i < hi[0]; ++i)
          in_label[std::size_t((i - lo[0]) + cd[0] * ((j - lo[1]) + cd[1] * (k - lo[2])))] =
              c.in.at(i, j, k) == label;
    const std::vector<std::uint8_t> near = box_near(in_label, cd, kr, false);
    for (std::int64_t k = lo[2]; k < hi[2]; ++k)
      for (std::int64_t j = lo[1]; j < hi[1]; ++j)
        for (std::int64_t i = lo[0]; i < hi[0]; ++i)
          if (c.in.at(i, j, k) == 0 &&
              near[std::size_t((i - lo[0]) + cd[0] * ((j - lo[1]) + cd[1] * (k - lo[2])))])
            idx.push_back(g.linear_index(i, j, k));
    std::vector<std::uint8_t> keep(idx.size());
    for_each_index(
        idx.size(), c.opt.parallel,
        [&](std::size_t n) {
          const Index3 p = g.index3(idx[n]);
          const double d = std::sqrt(tree.nearest_squared(g.to_world(p[0], p[1], p[2])));
          keep[n] = d > inner && d <= outer;
        },
        64);
    for (std::size_t n = 0; n < idx.size(); ++n)
      if (keep[n]) pool.push_back({counter_bits(c.opt.seed, stream, label, idx[n]), idx[n]});
  } else {
    const Index3 lo{box.lo[0], box.lo[1], box.lo[2]}, hi{box.hi[0] + 1, box.hi[1] + 1, box.hi[2] + 1};
    const internal::PointKdTree tree(boundary_centres(c.in, label, lo, hi, true));
    std::vector<std::int64_t> idx;
    for (std::int64_t k = lo[2]; k < hi[2]; ++k)
      for (std::int64_t j = lo[1]; j < hi[1]; ++j)
        for (std::int64_t i = lo[0]; i < hi[0]; ++i)
          if (c.in.at(i, j, k) == label) idx.push_back(g.linear_index(i, j, k));
    std::vector<std::uint8_t> keep(idx.size());
    for_each_index(
        idx.size(), c.opt.parallel,
        [&](std::size_t n) {
          const Index3 p = g.index3(idx[n]);
          keep[n] = std::sqrt(tree.nearest_squared(g.to_world(p[0], p[1], p[2]))) > inner;
        },
        256);
    for (std::size_t n = 0; n < idx.size(); ++n)
      if (keep[n]) pool.push_back({counter_bits(c.opt.seed, stream, label, idx[n]), idx[n]});
  }
  std::sort(pool.begin(), pool.end());
  return pool;
}

void blobs(const Context& c, LabelVolume& out, MaskNoiseResult& res, bool islands) {
  const Grid& g = c.in.grid;
  const int wanted = int(c.opt.level);
  const std::vector<Index3> ball = ball_offsets(g, c.opt.blob_radius_vox * c.voxel);
  // Lookup of the ball's offsets in their bounding box (for the cavities' ring test).
  const Index3 kb = reach(g, c.opt.blob_radius_vox * c.voxel, 0);
  const Index3 bd{2 * kb[0] + 1, 2 * kb[1] + 1, 2 * kb[2] + 1};
  std::vector<std::uint8_t> in_ball(std::size_t(bd[0] * bd[1] * bd[2]), 0);
  auto ball_slot = [&](const Index3& d) -> long {
    for (std::size_t a = 0; a < 3; ++a)
      if (d[a] < -kb[a] || d[a] > kb[a]) return -1;
    return long((d[0] + kb[0]) + bd[0] * ((d[1] + kb[1]) + bd[1] * (d[2] + kb[2])));
  };
  for (const Index3& d : ball) in_ball[std::size_t(ball_slot(d))] = 1;
  const std::vector<Index3> ring = neighbour_offsets(true);

  const std::map<int, Box> boxes = label_boxes(c.in);
  std::vector<std::vector<Keyed>> pools(c.labels.size());
  for_each_index(
      c.labels.size(), c.opt.parallel,
      [&](std::size_t n) { pools[n] = blob_pool(c, c.labels[n], boxes.at(c.labels[n]), islands); }, 1);

  for (std::size_t n = 0; n < c.labels.size(); ++n) {
    const int label = c.labels[n];
    int placed = 0;
    for (const Keyed& cand : pools[n]) {
      if (placed == wanted) break;
      const Index3 p = g.index3(cand.index);
      bool ok = true;
      for (std::size_t b = 0; b < ball.size() && ok; ++b) {
        const Index3 q{p[0] + ball[b][0], p[1] + ball[b][1], p[2] + ball[b][2]};
        if (!g.contains(q[0], q[1], q[2])) {
          ok = false;
          break;
        }
        if (islands) {
          if (out.at(q[0], q[1], q[2]) != 0) ok = false;
          for (const Index3& d : kFace) {
            const std::int64_t x = q[0] + d[0], y = q[1] + d[1], z = q[2] + d[2];
            if (ok && g.contains(x, y, z) && out.at(x, y, z) == label) ok = false;
          }
        } else {
          if (out.at(q[0], q[1], q[2]) != label) ok = false;
          for (const Index3& d : ring) {
            if (!ok) break;
            const Index3 e{ball[b][0] + d[0], ball[b][1] + d[1], ball[b][2] + d[2]};
            const long s = ball_slot(e);
            if (s >= 0 && in_ball[std::size_t(s)]) continue;
            const std::int64_t x = p[0] + e[0], y = p[1] + e[1], z = p[2] + e[2];
            if (!g.contains(x, y, z) || out.at(x, y, z) != label) ok = false;
          }
        }
      }
      if (!ok) continue;
      for (const Index3& d : ball) out.at(p[0] + d[0], p[1] + d[1], p[2] + d[2]) = islands ? label : 0;
      ++placed;
    }
    if (placed < wanted)
      res.notes.push_back("label " + std::to_string(label) + ": " + std::to_string(placed) + " of " +
                          std::to_string(wanted) + (islands ? " islands" : " cavities") + " placed: no room");
  }
}

// ---------------------------------------------------------------------------------------------------------
// Contact swaps.

void contact_swaps(const Context& c, LabelVolume& out) {
  const Grid& g = c.in.grid;
  const double d_mm = c.opt.level * c.voxel;
  const std::uint64_t stream = stream_of(MaskNoiseModel::ContactSwaps);
  // Contact faces of each touching pair (a < b): the midpoints of 6-adjacent voxel centres of a and b, and
  // the index box of the voxels on either side.
  struct Contact {
    std::vector<Vec3> midpoints;
    Box box;
  };
  std::map<std::pair<int, int>, Contact> contacts;
  const std::array<Index3, 3> forward{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i) {
        const std::int32_t a = c.in.at(i, j, k);
        if (!c.listed(a)) continue;
        for (const Index3& d : forward) {
          const std::int64_t x = i + d[0], y = j + d[1], z = k + d[2];
          if (!g.contains(x, y, z)) continue;
          const std::int32_t b = c.in.at(x, y, z);
          if (b == a || !c.listed(b)) continue;
          Contact& ct = contacts[{std::min(a, b), std::max(a, b)}];
          ct.midpoints.push_back(
              g.to_world(Vec3(double(i) + 0.5 * double(d[0]), double(j) + 0.5 * double(d[1]),
                              double(k) + 0.5 * double(d[2]))));
          for (const Index3& p : {Index3{i, j, k}, Index3{x, y, z}})
            for (std::size_t ax = 0; ax < 3; ++ax) {
              ct.box.lo[ax] = std::min(ct.box.lo[ax], p[ax]);
              ct.box.hi[ax] = std::max(ct.box.hi[ax], p[ax]);
            }
        }
      }
  // For each pair (a, b): a voxel of either within d_mm of a contact face may go to the other.
  std::vector<std::pair<std::pair<int, int>, const Contact*>> pairs;
  for (const auto& [key, ct] : contacts) pairs.push_back({key, &ct});
  std::vector<std::vector<DistanceChange>> found(pairs.size());
  const Index3 kr = reach(g, d_mm, 1);
  for_each_index(
      pairs.size(), c.opt.parallel,
      [&](std::size_t n) {
        const int la = pairs[n].first.first, lb = pairs[n].first.second;
        const internal::PointKdTree tree(pairs[n].second->midpoints);
        const auto [lo, hi] = padded_box(g, pairs[n].second->box, kr);
        for (std::int64_t k = lo[2]; k < hi[2]; ++k)
          for (std::int64_t j = lo[1]; j < hi[1]; ++j)
            for (std::int64_t i = lo[0]; i < hi[0]; ++i) {
              const std::int32_t v = c.in.at(i, j, k);
              if (v != la && v != lb) continue;
              const double dist = std::sqrt(tree.nearest_squared(g.to_world(i, j, k)));
              if (dist <= d_mm) found[n].push_back({g.linear_index(i, j, k), dist, v == la ? lb : la, false});
            }
      },
      1);
  std::vector<DistanceChange> all;
  for (const auto& f : found) all.insert(all.end(), f.begin(), f.end());
  std::sort(all.begin(), all.end(), [](const DistanceChange& a, const DistanceChange& b) {
    return std::tie(a.index, a.dist, a.label) < std::tie(b.index, b.dist, b.label);
  });
  for (std::size_t n = 0; n < all.size(); ++n) {
    if (n > 0 && all[n].index == all[n - 1].index) continue;
    const std::int32_t own = c.in.data[std::size_t(all[n].index)];
    if (counter_uniform(c.opt.seed, stream, own, all[n].index) < 0.5)
      out.data[std::size_t(all[n].index)] = all[n].label;
  }
}

// ---------------------------------------------------------------------------------------------------------
// Slice drop-outs.

void slice_dropout(const Context& c, LabelVolume& out) {
  const Grid& g = c.in.grid;
  const int axis = slice_dropout_axis(g);
  const std::uint64_t stream = stream_of(MaskNoiseModel::SliceDropout);
  const std::int64_t ns = g.dims()[std::size_t(axis)];
  std::vector<std::uint8_t> drop(static_cast<std::size_t>(ns), 0);
  for (std::int64_t s = 0; s < ns; ++s)
    drop[std::size_t(s)] = counter_uniform(c.opt.seed, stream, 0, s) < c.opt.level;
  for_each_index(
      std::size_t(g.nz()), c.opt.parallel,
      [&](std::size_t ks) {
        const auto k = std::int64_t(ks);
        for (std::int64_t j = 0; j < g.ny(); ++j)
          for (std::int64_t i = 0; i < g.nx(); ++i) {
            const std::int64_t s = axis == 0 ? i : axis == 1 ? j : k;
            if (!drop[std::size_t(s)]) continue;
            std::int32_t& v = out.at(i, j, k);
            if (c.listed(v)) v = 0;
          }
      },
      1);
}

// ---------------------------------------------------------------------------------------------------------
// Validation.

[[noreturn]] void bad_level(MaskNoiseModel m, double level, const std::string& why) {
  throw InvalidOption(std::string(to_string(m)) + ": level " + format_number(level, "%.6g") + " " + why,
                      "level");
}
[[noreturn]] void bad_option(MaskNoiseModel m, double level, const char* option, double value,
                             const std::string& why) {
  throw InvalidOption(std::string(to_string(m)) + " (level " + format_number(level, "%.6g") + "): " + option +
                          " " + format_number(value, "%.6g") + " " + why,
                      option);
}

void validate(const MaskNoiseOptions& o) {
  const MaskNoiseModel m = o.model;
  const double x = o.level;
  if (!std::isfinite(x)) bad_level(m, x, "is not finite");
  auto integer_in = [&](double hi, const char* what) {
    if (x < 0 || x > hi || x != std::floor(x))
      bad_level(m, x,
                std::string("is not ") + what + " (an integer in [0, " + format_number(hi, "%.0f") + "])");
  };
  switch (m) {
    case MaskNoiseModel::BoundaryFlips:
    case MaskNoiseModel::SliceDropout:
      if (x < 0 || x > 1) bad_level(m, x, "is not a probability in [0, 1]");
      break;
    case MaskNoiseModel::SurfaceOffset:
      if (std::abs(x) > 10) bad_level(m, x, "is outside [-10, 10] voxels");
      break;
    case MaskNoiseModel::Dilate6:
    case MaskNoiseModel::Dilate26:
    case MaskNoiseModel::Erode6:
    case MaskNoiseModel::Erode26:
      integer_in(1000, "an iteration count");
      break;
    case MaskNoiseModel::Islands:
    case MaskNoiseModel::Cavities:
      integer_in(1000000, "a count");
      if (!(o.blob_radius_vox > 0 && o.blob_radius_vox <= 50))
        bad_option(m, x, "blob_radius_vox", o.blob_radius_vox, "is outside (0, 50] voxels");
      if (m == MaskNoiseModel::Islands && !(o.shell_vox > 0 && o.shell_vox <= 100))
        bad_option(m, x, "shell_vox", o.shell_vox, "is outside (0, 100] voxels");
      break;
    case MaskNoiseModel::SmoothDisplacement:
      if (x < 0 || x > 10) bad_level(m, x, "is outside [0, 10] voxels (an amplitude)");
      if (!(o.wavelength_mm > 0 && std::isfinite(o.wavelength_mm)))
        bad_option(m, x, "wavelength_mm", o.wavelength_mm, "is not a positive length");
      if (o.field_modes < 1 || o.field_modes > 64)
        bad_option(m, x, "field_modes", o.field_modes, "is outside [1, 64]");
      break;
    case MaskNoiseModel::ContactSwaps:
      if (x < 0 || x > 10) bad_level(m, x, "is outside [0, 10] voxels (a depth)");
      break;
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------

MaskNoiseModel parse_mask_noise_model(const std::string& name) {
  return parse_enum<MaskNoiseModel>(name);
}

std::vector<MaskNoiseModel> all_mask_noise_models() {
  return enum_values<MaskNoiseModel>();
}

int slice_dropout_axis(const Grid& grid) {
  const Vec3 sp = grid.spacing();
  int axis = 0;
  for (int a = 1; a < 3; ++a)
    if (sp[a] >= sp[axis] * (1.0 - 1e-9)) axis = a;
  return axis;
}

MaskNoiseResult perturb_mask(const LabelVolume& mask, const MaskNoiseOptions& options) {
  validate(options);
  if (mask.grid.size() == 0 || mask.data.size() != std::size_t(mask.grid.size()))
    throw InvalidInput("mask noise: the mask has no voxels");
  const std::vector<int> present = labels_present(mask);
  if (present.empty()) throw InvalidInput("mask noise: the mask has no label (every voxel is 0)");
  Context c{mask, options, {}, std::cbrt(mask.grid.voxel_volume())};
  if (options.labels.empty()) {
    c.labels = present;
  } else {
    c.labels = options.labels;
    std::sort(c.labels.begin(), c.labels.end());
    c.labels.erase(std::unique(c.labels.begin(), c.labels.end()), c.labels.end());
    for (int l : c.labels) {
      if (l == 0)
        throw InvalidInput("mask noise: label 0 is the background, not a label to perturb", "label 0");
      if (!std::binary_search(present.begin(), present.end(), l))
        throw InvalidInput("mask noise: absent from the mask", "label " + std::to_string(l));
    }
  }

  MaskNoiseResult res;
  const MaskNoiseModel m = options.model;
  const double x = options.level;
  switch (m) {
    case MaskNoiseModel::SurfaceOffset:
    case MaskNoiseModel::Dilate6:
    case MaskNoiseModel::Dilate26:
    case MaskNoiseModel::Erode6:
    case MaskNoiseModel::Erode26:
    case MaskNoiseModel::SmoothDisplacement:
    case MaskNoiseModel::ContactSwaps:
      res.strength_vox = x;
      break;
    case MaskNoiseModel::Islands:
    case MaskNoiseModel::Cavities:
      res.strength_vox = options.blob_radius_vox;
      break;
    case MaskNoiseModel::BoundaryFlips:
    case MaskNoiseModel::SliceDropout:
      res.strength_vox = 0.0;
      break;
  }
  res.strength_mm = res.strength_vox * c.voxel;
  res.mask = mask;
  if (x == 0.0) return res;

  switch (m) {
    case MaskNoiseModel::BoundaryFlips:
      boundary_flips(c, res.mask);
      break;
    case MaskNoiseModel::SurfaceOffset: {
      const double t = x * c.voxel;
      distance_threshold(c, res.mask, std::abs(t),
                         [t](std::int64_t, std::int64_t, std::int64_t) { return t; });
      break;
    }
    case MaskNoiseModel::Dilate6:
    case MaskNoiseModel::Dilate26:
    case MaskNoiseModel::Erode6:
    case MaskNoiseModel::Erode26:
      morphology(c, res.mask, int(x), m == MaskNoiseModel::Dilate26 || m == MaskNoiseModel::Erode26,
                 m == MaskNoiseModel::Dilate6 || m == MaskNoiseModel::Dilate26);
      break;
    case MaskNoiseModel::Islands:
    case MaskNoiseModel::Cavities:
      blobs(c, res.mask, res, m == MaskNoiseModel::Islands);
      break;
    case MaskNoiseModel::SmoothDisplacement: {
      const internal::SmoothField field(mask.grid, options.seed, stream_of(m), options.field_modes,
                                        options.wavelength_mm, options.parallel);
      const double amp = x * c.voxel;
      distance_threshold(c, res.mask, amp, [&](std::int64_t i, std::int64_t j, std::int64_t k) {
        return amp * field.value(i, j, k);
      });
      break;
    }
    case MaskNoiseModel::ContactSwaps:
      contact_swaps(c, res.mask);
      break;
    case MaskNoiseModel::SliceDropout:
      slice_dropout(c, res.mask);
      break;
  }
  for (std::size_t v = 0; v < mask.data.size(); ++v) res.voxels_changed += res.mask.data[v] != mask.data[v];
  return res;
}

// ---------------------------------------------------------------------------------------------------------

MaskAgreement mask_agreement(const LabelVolume& a, const LabelVolume& b, int label) {
  if (!a.grid.same_as(b.grid))
    throw InvalidInput("mask_agreement: the masks' grids differ (" + a.grid.describe_difference(b.grid) + ")",
                       "label " + std::to_string(label));
  MaskAgreement r;
  r.label = label;
  std::int64_t both = 0;
  for (std::size_t v = 0; v < a.data.size(); ++v) {
    const bool in_a = a.data[v] == label, in_b = b.data[v] == label;
    r.voxels_a += in_a;
    r.voxels_b += in_b;
    both += in_a && in_b;
  }
  if (r.voxels_a == 0 && r.voxels_b == 0) return r;
  const Index3 all_lo{0, 0, 0};
  const std::vector<Vec3> ba = boundary_centres(a, label, all_lo, a.grid.dims(), true);
  const std::vector<Vec3> bb = boundary_centres(b, label, all_lo, b.grid.dims(), true);
  r.boundary_voxels_a = std::int64_t(ba.size());
  r.boundary_voxels_b = std::int64_t(bb.size());
  r.dice = 2.0 * double(both) / double(r.voxels_a + r.voxels_b);
  if (r.voxels_a == 0 || r.voxels_b == 0) {
    r.hausdorff_mm = r.mean_surface_distance_mm = std::numeric_limits<double>::infinity();
    return r;
  }
  const internal::PointKdTree ta(ba), tb(bb);
  std::vector<double> d(ba.size() + bb.size());
  for_each_index(
      d.size(), true,
      [&](std::size_t n) {
        d[n] = n < ba.size() ? std::sqrt(tb.nearest_squared(ba[n]))
                             : std::sqrt(ta.nearest_squared(bb[n - ba.size()]));
      },
      256);
  double sum = 0.0, mx = 0.0;
  for (double x : d) {
    sum += x;
    mx = std::max(mx, x);
  }
  r.hausdorff_mm = mx;
  r.mean_surface_distance_mm = sum / double(d.size());
  return r;
}

}  // namespace osteomap

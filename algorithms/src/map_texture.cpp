#include "osteomap/algorithms/map_texture.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/SVD>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <numeric>

#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"

namespace osteomap {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Nearest candidate so far. Squared distances within a relative 1e-10 count as equal (exact ties, such as
// a vertex midway between voxel centres, come out of the affine with rounding noise) and then the lower
// linear index wins, so the choice does not depend on how the distance was rounded.
struct Best {
  double d2 = std::numeric_limits<double>::infinity();
  std::int64_t lin = -1;
  void offer(double d, std::int64_t l) {
    if (lin < 0) {
      d2 = d;
      lin = l;
      return;
    }
    const double tol = 1e-10 * std::max(d, d2);
    if (d < d2 - tol || (d <= d2 + tol && l < lin)) {
      d2 = d;
      lin = l;
    }
  }
};

// Per-voxel side of the search box: precomputed by row walks (exact) or computed on first use (winding).
class SideCache {
 public:
  SideCache(const VoxelClassifier& cls, const Index3& lo, const Index3& hi) : cls_(cls), lo_(lo) {
    for (int d = 0; d < 3; ++d) n_[d] = hi[std::size_t(d)] - lo[std::size_t(d)];
    if (cls.method() == InsideMethod::Exact) {
      exact_.reset(new std::uint8_t[std::size_t(n_[0] * n_[1] * n_[2])]);  // every byte is written below
      cls.classify_rows(lo, hi, exact_.get());
    } else {
      lazy_ = std::make_unique<std::atomic<std::uint8_t>[]>(std::size_t(n_[0] * n_[1] * n_[2]));
      for (std::int64_t t = 0; t < n_[0] * n_[1] * n_[2]; ++t) lazy_[std::size_t(t)].store(255, std::memory_order_relaxed);
    }
  }
  VoxelSide operator()(std::int64_t i, std::int64_t j, std::int64_t k) const {
    const std::int64_t a = i - lo_[0], b = j - lo_[1], c = k - lo_[2];
    if (a < 0 || b < 0 || c < 0 || a >= n_[0] || b >= n_[1] || c >= n_[2]) return cls_.side(i, j, k);
    const std::size_t t = std::size_t(c + n_[2] * (a + n_[0] * b));  // classify_rows order: k fastest
    if (exact_) return VoxelSide(exact_[t]);
    std::uint8_t s = lazy_[t].load(std::memory_order_relaxed);
    if (s == 255) {
      s = std::uint8_t(cls_.side(i, j, k));  // deterministic: every thread computes the same value
      lazy_[t].store(s, std::memory_order_relaxed);
    }
    return VoxelSide(s);
  }

 private:
  const VoxelClassifier& cls_;
  Index3 lo_;
  std::int64_t n_[3];
  std::unique_ptr<std::uint8_t[]> exact_;
  std::unique_ptr<std::atomic<std::uint8_t>[]> lazy_;
};

// Trilinear interpolation at continuous index u; voxels beyond the border are clamped to it (u must lie
// within half a voxel of the grid). NaN when u is farther out.
double trilinear(const ImageVolume& img, const Vec3& u) {
  const auto& g = img.grid;
  double w[3];
  std::int64_t b[3];
  for (int d = 0; d < 3; ++d) {
    const double n = double(g.dims()[std::size_t(d)]);
    if (!(u[d] >= -0.5 && u[d] <= n - 0.5)) return kNaN;
    const double x = std::clamp(u[d], 0.0, n - 1.0);
    b[d] = std::min<std::int64_t>(std::int64_t(std::floor(x)), std::int64_t(n) - 1);
    w[d] = x - double(b[d]);
  }
  double s = 0.0;
  for (int c = 0; c < 8; ++c) {
    const std::int64_t i = std::min(b[0] + (c & 1), g.nx() - 1), j = std::min(b[1] + ((c >> 1) & 1), g.ny() - 1),
                       k = std::min(b[2] + ((c >> 2) & 1), g.nz() - 1);
    const double wt = ((c & 1) ? w[0] : 1 - w[0]) * (((c >> 1) & 1) ? w[1] : 1 - w[1]) * (((c >> 2) & 1) ? w[2] : 1 - w[2]);
    if (wt != 0.0) s += wt * double(img.at(i, j, k));
  }
  return s;
}

bool inside_volume(const Grid& g, const Vec3& u) {
  for (int d = 0; d < 3; ++d)
    if (!(u[d] >= -0.5 && u[d] <= double(g.dims()[std::size_t(d)]) - 0.5)) return false;
  return true;
}

std::vector<Vec3> vertex_normals(const Mesh& mesh) {
  std::vector<Vec3> n(mesh.num_vertices(), Vec3::Zero());
  for (auto f : mesh.faces()) {
    std::vector<VertexIndex> vs;
    for (auto v : vertices_around_face(mesh.halfedge(f), mesh)) vs.push_back(v);
    const auto& p0 = mesh.point(vs[0]);
    for (std::size_t t = 1; t + 1 < vs.size(); ++t) {
      const auto& p1 = mesh.point(vs[t]);
      const auto& p2 = mesh.point(vs[t + 1]);
      const Vec3 a(p1.x() - p0.x(), p1.y() - p0.y(), p1.z() - p0.z()), b(p2.x() - p0.x(), p2.y() - p0.y(), p2.z() - p0.z());
      const Vec3 fn = a.cross(b);  // twice the area times the unit normal: area weighting
      n[std::size_t(vs[0])] += fn;
      n[std::size_t(vs[t])] += fn;
      n[std::size_t(vs[t + 1])] += fn;
    }
  }
  for (auto& x : n) {
    const double l = x.norm();
    x = l > 0 ? Vec3(x / l) : Vec3::Zero();
  }
  return n;
}

// Per-vertex results of one criterion, in the types of their properties (float grey level and distance,
// int voxel index).
struct Column {
  std::vector<float> hu, dist;
  std::vector<std::int32_t> voxel;
  void resize(std::size_t n) {
    hu.assign(n, std::numeric_limits<float>::quiet_NaN());
    dist.assign(n, std::numeric_limits<float>::quiet_NaN());
    voxel.assign(n, -1);
  }
};

const char* hu_name(MapCriterion c) {
  switch (c) {
    case MapCriterion::Euclidean: return prop::hu_euclidean;
    case MapCriterion::Internal: return prop::hu_internal;
    case MapCriterion::External: return prop::hu_external;
    case MapCriterion::Normal: return prop::hu_normal;
  }
  return "";
}
std::string dist_name(MapCriterion c) { return std::string("v:dist_") + to_string(c) + "_mm"; }
std::string voxel_name(MapCriterion c) { return std::string("v:voxel_") + to_string(c); }

void validate(const Mesh& mesh, const ImageVolume& image, const MapTextureOptions& o) {
  if (mesh.number_of_faces() == 0 || mesh.number_of_vertices() == 0) throw InvalidInput("mesh is empty");
  if (image.grid.size() == 0 || image.data.size() != std::size_t(image.grid.size()))
    throw InvalidInput("image is empty or its data does not match its grid");
  if (image.grid.size() >= (std::int64_t(1) << 31))
    throw InvalidInput("image has 2^31 voxels or more: voxel indices would not fit the int properties");
  if (o.criteria.empty()) throw InvalidInput("no mapping criterion requested");
  if (!(o.search_radius_mm > 0 && std::isfinite(o.search_radius_mm)))
    throw InvalidInput("search radius must be a positive number of mm");
  const auto& n = o.normal;
  if (!std::isfinite(n.depth_min_mm) || !std::isfinite(n.depth_max_mm) || !(n.step_mm > 0) ||
      n.depth_max_mm < n.depth_min_mm || (n.depth_max_mm - n.depth_min_mm) / n.step_mm > 10000)
    throw InvalidInput("normal profile needs finite depths, depth_min ≤ depth_max and a positive step");
  for (auto v : mesh.vertices()) {
    const auto& p = mesh.point(v);
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.z()))
      throw InvalidInput("mesh vertex " + std::to_string(std::size_t(v)) + " has non-finite coordinates");
  }
}

}  // namespace

const char* to_string(MapCriterion c) {
  switch (c) {
    case MapCriterion::Euclidean: return "euclidean";
    case MapCriterion::Internal: return "internal";
    case MapCriterion::External: return "external";
    case MapCriterion::Normal: return "normal";
  }
  return "?";
}

std::vector<MapCriterion> parse_criteria(const std::string& list) {
  std::vector<MapCriterion> out;
  std::size_t start = 0;
  while (start <= list.size()) {
    const auto end = std::min(list.find(',', start), list.size());
    const std::string w = list.substr(start, end - start);
    if (w == "euclidean") out.push_back(MapCriterion::Euclidean);
    else if (w == "internal") out.push_back(MapCriterion::Internal);
    else if (w == "external") out.push_back(MapCriterion::External);
    else if (w == "normal") out.push_back(MapCriterion::Normal);
    else throw InvalidInput("unknown mapping criterion '" + w + "' (expected euclidean, internal, external, normal)");
    if (std::find(out.begin(), out.end() - 1, out.back()) != out.end() - 1)
      throw InvalidInput("mapping criterion '" + w + "' is listed twice");
    start = end + 1;
  }
  return out;
}

CriterionStats describe_values(std::vector<double> values) {
  CriterionStats s;
  const auto total = values.size();
  values.erase(std::remove_if(values.begin(), values.end(), [](double x) { return std::isnan(x); }), values.end());
  s.valid = std::int64_t(values.size());
  s.missing = std::int64_t(total - values.size());
  if (values.empty()) {
    s.mean = s.median = s.std = s.p5 = s.p95 = kNaN;
    return s;
  }
  double sum = 0;
  for (double x : values) sum += x;  // in vertex order: deterministic
  s.mean = sum / double(values.size());
  double ss = 0;
  for (double x : values) ss += (x - s.mean) * (x - s.mean);
  s.std = values.size() > 1 ? std::sqrt(ss / double(values.size() - 1)) : 0.0;
  // Percentiles with linear interpolation between order statistics (numpy's default), by selection: the
  // median first, then p5 and p95 inside the two halves it leaves, each upper neighbour being the minimum of
  // the stretch up to the next selected position.
  const std::size_t n = values.size();
  auto at = [&](double p) {
    const double pos = p / 100.0 * double(n - 1);
    return std::pair<std::size_t, double>(std::size_t(std::floor(pos)), pos - std::floor(pos));
  };
  const auto [a5, f5] = at(5);
  const auto [a50, f50] = at(50);
  const auto [a95, f95] = at(95);
  const auto b = values.begin();
  auto ptr = [&](std::size_t i) { return b + std::ptrdiff_t(i); };
  std::nth_element(b, ptr(a50), values.end());
  if (a5 < a50) std::nth_element(b, ptr(a5), ptr(a50));
  if (a95 > a50) std::nth_element(ptr(a50 + 1), ptr(a95), values.end());
  // The smallest value after position a, looking no farther than position `last` (inclusive).
  auto next_value = [&](std::size_t a, std::size_t last) {
    if (a + 1 >= n) return values[a];
    last = std::min(std::max(last, a + 1), n - 1);
    return *std::min_element(ptr(a + 1), ptr(last + 1));
  };
  const std::size_t after50 = a95 > a50 ? a95 : n - 1;  // the stretch after a50 whose minimum follows v[a50]
  s.p5 = values[a5] + f5 * (next_value(a5, a5 < a50 ? a50 : after50) - values[a5]);
  s.median = values[a50] + f50 * (next_value(a50, after50) - values[a50]);
  s.p95 = values[a95] + f95 * (next_value(a95, n - 1) - values[a95]);
  return s;
}

MapTextureResult map_texture(Mesh& mesh, const ImageVolume& image, const MapTextureOptions& o) {
  validate(mesh, image, o);
  if (mesh.has_garbage()) mesh.collect_garbage();
  const Grid& g = image.grid;
  const Mat3 L = g.linear();
  const double smin = Eigen::JacobiSVD<Mat3>(L).singularValues().minCoeff();
  const Vec3 L0 = L.col(0), L1 = L.col(1), L2 = L.col(2), sp = g.spacing();
  const bool orthogonal = std::abs(L0.dot(L1)) <= 1e-12 * sp[0] * sp[1] && std::abs(L0.dot(L2)) <= 1e-12 * sp[0] * sp[2] &&
                          std::abs(L1.dot(L2)) <= 1e-12 * sp[1] * sp[2];
  const std::size_t nv = mesh.num_vertices();
  auto has = [&](MapCriterion c) { return std::find(o.criteria.begin(), o.criteria.end(), c) != o.criteria.end(); };
  const bool need_side = has(MapCriterion::Internal) || has(MapCriterion::External);

  std::vector<Vec3> P(nv), U(nv);
  tbb::parallel_for(std::size_t(0), nv, [&](std::size_t v) {
    const auto& p = mesh.point(VertexIndex(Mesh::size_type(v)));
    P[v] = Vec3(p.x(), p.y(), p.z());
    U[v] = g.to_index(P[v]);
  });
  const std::int64_t rmax = std::int64_t(std::ceil(o.search_radius_mm / smin)) + 1;

  MapTextureResult result;
  result.vertices = std::int64_t(nv);
  result.inside_method = InsideMethod::None;
  result.inside_reason = "not needed (no internal or external criterion)";
  std::unique_ptr<VoxelClassifier> cls;
  std::unique_ptr<SideCache> side;
  if (need_side) {
    cls = std::make_unique<VoxelClassifier>(mesh, g, o.inside);
    result.inside_method = cls->method();
    result.inside_reason = cls->reason();
    // Cached box: the vertices' index box padded by two voxels (the search nearly always ends within one
    // voxel; farther queries are answered by the classifier directly), within the image.
    Index3 lo{g.nx(), g.ny(), g.nz()}, hi{0, 0, 0};
    for (const auto& u : U)
      for (int d = 0; d < 3; ++d) {
        const auto c = std::int64_t(std::floor(u[d] + 0.5));
        lo[std::size_t(d)] = std::min(lo[std::size_t(d)], c - 2);
        hi[std::size_t(d)] = std::max(hi[std::size_t(d)], c + 3);
      }
    for (int d = 0; d < 3; ++d) {
      lo[std::size_t(d)] = std::max<std::int64_t>(0, lo[std::size_t(d)]);
      hi[std::size_t(d)] = std::min(g.dims()[std::size_t(d)], hi[std::size_t(d)]);
    }
    if (lo[0] < hi[0] && lo[1] < hi[1] && lo[2] < hi[2]) side = std::make_unique<SideCache>(*cls, lo, hi);
  }
  std::vector<Vec3> normals;
  if (has(MapCriterion::Normal)) normals = vertex_normals(mesh);

  Column colE, colI, colX, colN;
  if (has(MapCriterion::Euclidean)) colE.resize(nv);
  if (has(MapCriterion::Internal)) colI.resize(nv);
  if (has(MapCriterion::External)) colX.resize(nv);
  if (has(MapCriterion::Normal)) colN.resize(nv);
  std::vector<int> status(nv, kMapOk);
  const double r2max = o.search_radius_mm * o.search_radius_mm;

  auto work = [&](std::size_t v) {
    const Vec3& u = U[v];
    if (!inside_volume(g, u)) {
      status[v] |= kMapOutsideVolume;
      return;
    }
    const Index3 c{std::min(std::int64_t(std::floor(u[0] + 0.5)), g.nx() - 1),
                   std::min(std::int64_t(std::floor(u[1] + 0.5)), g.ny() - 1),
                   std::min(std::int64_t(std::floor(u[2] + 0.5)), g.nz() - 1)};
    const bool wantE = has(MapCriterion::Euclidean), wantI = has(MapCriterion::Internal) && side,
               wantX = has(MapCriterion::External) && side;
    const Vec3 d0 = L * (Vec3(double(c[0]), double(c[1]), double(c[2])) - u);
    Best bE, bI, bX;
    bool doneE = !wantE, doneI = !wantI, doneX = !wantX;
    auto bound2 = [&](std::int64_t r) {
      // Every voxel outside the cube of half-width r around c is at least σ_min·(r + ½) mm away; on grids
      // with orthogonal axes, at least min_d s_d·(r + 1 − |u_d − c_d|).
      double bound = smin * (double(r) + 0.5);
      if (orthogonal) {
        double ob = std::numeric_limits<double>::infinity();
        for (int d = 0; d < 3; ++d) ob = std::min(ob, sp[d] * (double(r) + 1 - std::abs(u[d] - double(c[std::size_t(d)]))));
        bound = std::max(bound, ob);
      }
      return bound * bound;
    };
    auto update_done = [&](std::int64_t r) {
      const double b2 = bound2(r);
      doneE = doneE || bE.d2 <= b2;
      doneI = doneI || bI.d2 <= b2 || b2 > r2max;
      doneX = doneX || bX.d2 <= b2 || b2 > r2max;
    };
    std::int64_t r0 = 0;
    if (orthogonal && rmax >= 1) {
      // Fast path, the 3×3×3 cube at once: on orthogonal grids |L·δ|² = Σ_d s_d² δ_d², separable.
      double w[3][3];
      std::int64_t lo3[3], hi3[3];
      for (int d = 0; d < 3; ++d) {
        lo3[d] = std::max<std::int64_t>(0, c[std::size_t(d)] - 1);
        hi3[d] = std::min(g.dims()[std::size_t(d)] - 1, c[std::size_t(d)] + 1);
        for (std::int64_t x = lo3[d]; x <= hi3[d]; ++x) {
          const double e = sp[d] * (double(x) - u[d]);
          w[d][x - c[std::size_t(d)] + 1] = e * e;
        }
      }
      const bool sides = wantI || wantX;
      for (std::int64_t k = lo3[2]; k <= hi3[2]; ++k)
        for (std::int64_t j = lo3[1]; j <= hi3[1]; ++j) {
          const double wjk = w[1][j - c[1] + 1] + w[2][k - c[2] + 1];
          for (std::int64_t i = lo3[0]; i <= hi3[0]; ++i) {
            const double d2 = wjk + w[0][i - c[0] + 1];
            const std::int64_t lin = g.linear_index(i, j, k);
            bE.offer(d2, lin);
            if (sides && d2 <= r2max) {
              const VoxelSide sd = (*side)(i, j, k);
              if (sd == VoxelSide::Inside) bI.offer(d2, lin);
              else if (sd == VoxelSide::Outside) bX.offer(d2, lin);
            }
          }
        }
      if (!wantI) bI = Best{};
      if (!wantX) bX = Best{};
      update_done(1);
      r0 = 2;
    }
    for (std::int64_t r = r0; r <= rmax && !(doneE && doneI && doneX); ++r) {
      for (std::int64_t k = std::max<std::int64_t>(0, c[2] - r); k <= std::min(g.nz() - 1, c[2] + r); ++k)
        for (std::int64_t j = std::max<std::int64_t>(0, c[1] - r); j <= std::min(g.ny() - 1, c[1] + r); ++j) {
          const Vec3 djk = d0 + double(k - c[2]) * L2 + double(j - c[1]) * L1;  // L·((c0, j, k) − u)
          // Shell r of the cube around c: whole rows on its faces in j/k, else only the two ends in i.
          const bool face = std::abs(k - c[2]) == r || std::abs(j - c[1]) == r;
          const std::int64_t ia = std::max<std::int64_t>(0, c[0] - r), ib = std::min(g.nx() - 1, c[0] + r);
          for (std::int64_t i = ia; i <= ib; ++i) {
            if (!face && i != c[0] - r && i != c[0] + r) {
              i = std::max(i, c[0] + r - 1);  // jump to the far end
              continue;
            }
            const double d2 = (djk + double(i - c[0]) * L0).squaredNorm();
            const std::int64_t lin = g.linear_index(i, j, k);
            if (!doneE) bE.offer(d2, lin);
            if ((!doneI || !doneX) && d2 <= r2max) {
              const VoxelSide s = (*side)(i, j, k);
              if (!doneI && s == VoxelSide::Inside) bI.offer(d2, lin);
              if (!doneX && s == VoxelSide::Outside) bX.offer(d2, lin);
            }
          }
        }
      update_done(r);
    }
    auto store = [&](Column& col, const Best& b, int missing_bit) {
      if (b.lin < 0 || b.d2 > r2max) {
        status[v] |= missing_bit;
        return;
      }
      col.hu[v] = image.data[std::size_t(b.lin)];
      col.dist[v] = float(std::sqrt(b.d2));
      col.voxel[v] = std::int32_t(b.lin);
    };
    if (wantE) {
      if (o.trilinear_euclidean) {
        colE.hu[v] = float(trilinear(image, u));
        colE.dist[v] = 0.f;
        colE.voxel[v] = std::int32_t(g.linear_index(c[0], c[1], c[2]));
      } else {
        store(colE, bE, kMapNoEuclidean);
      }
    }
    if (has(MapCriterion::Internal)) store(colI, bI, kMapNoInternal);
    if (has(MapCriterion::External)) store(colX, bX, kMapNoExternal);
    if (has(MapCriterion::Normal)) {
      const auto& np = o.normal;
      const Vec3& n = normals[v];
      std::vector<double> depths;
      if (np.reduce == NormalProfileOptions::Reduce::At) {
        depths.push_back(np.depth_min_mm);
      } else {
        const int steps = int(std::ceil((np.depth_max_mm - np.depth_min_mm) / np.step_mm - 1e-9));
        for (int s = 0; s <= steps; ++s) depths.push_back(std::min(np.depth_min_mm + s * np.step_mm, np.depth_max_mm));
      }
      double acc = 0, best = -std::numeric_limits<double>::infinity(), best_t = 0, sum_t = 0;
      int cnt = 0;
      for (double t : depths) {
        const double val = trilinear(image, g.to_index(Vec3(P[v] + t * n)));
        if (std::isnan(val)) continue;
        ++cnt;
        acc += val;
        sum_t += t;
        if (val > best) {
          best = val;
          best_t = t;
        }
      }
      if (cnt == 0) {
        status[v] |= kMapNormalOutside;
      } else {
        const bool mx = np.reduce == NormalProfileOptions::Reduce::Max;
        const double t_used = mx ? best_t : sum_t / cnt;
        colN.hu[v] = float(mx ? best : acc / cnt);
        colN.dist[v] = float(t_used);
        const auto q = g.nearest_voxel(Vec3(P[v] + t_used * n));
        colN.voxel[v] = g.contains(q[0], q[1], q[2]) ? std::int32_t(g.linear_index(q[0], q[1], q[2])) : -1;
      }
    }
  };
  if (o.parallel)
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nv, 256), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t v = r.begin(); v < r.end(); ++v) work(v);
    });
  else
    for (std::size_t v = 0; v < nv; ++v) work(v);

  // Properties (vertex indices are 0..nv−1 after collect_garbage) and statistics, criteria in parallel.
  auto status_map = mesh.add_property_map<VertexIndex, int>(prop::map_status, 0).first;
  for (std::size_t v = 0; v < nv; ++v) {
    status_map[VertexIndex(Mesh::size_type(v))] = status[v];
    result.vertices_outside_volume += (status[v] & kMapOutsideVolume) != 0;
  }
  if (result.vertices_outside_volume == result.vertices)
    throw InvalidInput("every vertex lies outside the image: is the mesh in the image's world frame (mm)?");
  struct Maps {
    Mesh::Property_map<VertexIndex, float> hu, dist;
    Mesh::Property_map<VertexIndex, int> vox;
  };
  std::vector<Maps> maps;
  std::vector<const Column*> cols;
  for (MapCriterion c : o.criteria) {
    cols.push_back(c == MapCriterion::Euclidean ? &colE
                   : c == MapCriterion::Internal ? &colI
                   : c == MapCriterion::External ? &colX
                                                 : &colN);
    maps.push_back({mesh.add_property_map<VertexIndex, float>(hu_name(c), std::numeric_limits<float>::quiet_NaN()).first,
                    mesh.add_property_map<VertexIndex, float>(dist_name(c), std::numeric_limits<float>::quiet_NaN()).first,
                    mesh.add_property_map<VertexIndex, int>(voxel_name(c), -1).first});
  }
  result.stats.resize(o.criteria.size());
  tbb::parallel_for(std::size_t(0), o.criteria.size(), [&](std::size_t q) {
    const Column& col = *cols[q];
    for (std::size_t v = 0; v < nv; ++v) {
      const VertexIndex vi{static_cast<Mesh::size_type>(v)};
      maps[q].hu[vi] = col.hu[v];
      maps[q].dist[vi] = col.dist[v];
      maps[q].vox[vi] = col.voxel[v];
    }
    result.stats[q] = describe_values(std::vector<double>(col.hu.begin(), col.hu.end()));
    result.stats[q].criterion = o.criteria[q];
  });
  if (!normals.empty()) {
    auto nm = mesh.add_property_map<VertexIndex, Vector3>(prop::vertex_normal, Vector3(0, 0, 0)).first;
    for (auto v : mesh.vertices()) {
      const Vec3& n = normals[std::size_t(v)];
      nm[v] = Vector3(n[0], n[1], n[2]);
    }
  }
  return result;
}

ImageVolume normalize_intensities(const ImageVolume& image, const NormalizeOptions& o) {
  std::vector<float> v;
  v.reserve(image.data.size());
  for (float x : image.data)
    if (std::isfinite(x)) v.push_back(x);
  if (v.empty()) throw InvalidInput("image has no finite voxel");
  double lo, hi;
  if (o.method == NormalizeOptions::Method::MinMax) {
    const auto [a, b] = std::minmax_element(v.begin(), v.end());
    lo = *a;
    hi = *b;
  } else {
    if (!(o.low_percentile >= 0 && o.high_percentile <= 100 && o.low_percentile < o.high_percentile))
      throw InvalidInput("percentile window must satisfy 0 ≤ low < high ≤ 100");
    auto pct = [&](double p) {
      const std::size_t idx = std::size_t(std::llround(p / 100.0 * double(v.size() - 1)));
      std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(idx), v.end());
      return double(v[idx]);
    };
    lo = pct(o.low_percentile);
    hi = pct(o.high_percentile);
  }
  if (!(hi > lo)) throw InvalidInput("image intensities are constant over the normalisation window");
  ImageVolume out(image.grid);
  for (std::size_t t = 0; t < image.data.size(); ++t)
    out.data[t] = float(std::clamp((double(image.data[t]) - lo) / (hi - lo), 0.0, 1.0));
  return out;
}

}  // namespace osteomap

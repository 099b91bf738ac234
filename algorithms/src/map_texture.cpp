#include "osteomap/algorithms/map_texture.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/SVD>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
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

// Per-voxel side of the search box for the winding number, computed on first use.
class SideCache {
 public:
  SideCache(const VoxelClassifier& cls, const Index3& lo, const Index3& hi) : cls_(cls), lo_(lo) {
    for (int d = 0; d < 3; ++d) n_[d] = hi[std::size_t(d)] - lo[std::size_t(d)];
    lazy_ = std::make_unique<std::atomic<std::uint8_t>[]>(std::size_t(n_[0] * n_[1] * n_[2]));
    for (std::int64_t t = 0; t < n_[0] * n_[1] * n_[2]; ++t)
      lazy_[std::size_t(t)].store(255, std::memory_order_relaxed);
  }
  VoxelSide operator()(std::int64_t i, std::int64_t j, std::int64_t k) const {
    const std::int64_t a = i - lo_[0], b = j - lo_[1], c = k - lo_[2];
    if (a < 0 || b < 0 || c < 0 || a >= n_[0] || b >= n_[1] || c >= n_[2]) return cls_.side(i, j, k);
    const std::size_t t = std::size_t(c + n_[2] * (a + n_[0] * b));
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
  std::unique_ptr<std::atomic<std::uint8_t>[]> lazy_;
};

// Sides of the voxels of an index box for the exact classifier, two bits per voxel (bit 0 inside, bit 1
// outside, neither for a voxel centre on the surface), in rows along k as classify_rows makes them. Every
// row starts with a margin byte (four voxels of "neither") and ends with one, and the box has a margin row
// on every side, so that the 3×3×3 cube around any voxel of the box is read without bounds checks. A byte
// holds four voxels, so the band the search walks stays in cache.
class SideBits {
 public:
  SideBits(const VoxelClassifier& cls, const Index3& lo, const Index3& hi) : cls_(cls), lo_(lo) {
    for (int d = 0; d < 3; ++d) n_[d] = hi[std::size_t(d)] - lo[std::size_t(d)];
    row_bytes_ = 2 + (n_[2] + 3) / 4;
    bytes_.assign(std::size_t(row_bytes_ * (n_[0] + 2) * (n_[1] + 2) + 8), 0);  // +8: 64-bit reads at the end
    tbb::parallel_for(
        tbb::blocked_range<std::int64_t>(0, n_[1], 4), [&](const tbb::blocked_range<std::int64_t>& r) {
          std::vector<std::uint8_t> rows(std::size_t(n_[0] * n_[2]));
          for (std::int64_t jj = r.begin(); jj < r.end(); ++jj) {
            cls.classify_rows({lo[0], lo[1] + jj, lo[2]}, {hi[0], lo[1] + jj + 1, hi[2]}, rows.data());
            for (std::int64_t ii = 0; ii < n_[0]; ++ii)
              pack(rows.data() + ii * n_[2], row(ii + 1, jj + 1) + 1);
          }
        });
  }
  // The bits of voxels (i, j, k − 1), (i, j, k), (i, j, k + 1), two each (lowest first); (i, j, k) in the box
  // or one voxel beyond it in i or j.
  unsigned triple(std::int64_t i, std::int64_t j, std::int64_t k) const {
    const std::int64_t bit = 2 * (k - lo_[2] + 3);  // voxel k − 1 sits at position k − lo_k + 3 in its row
    std::uint64_t w;
    std::memcpy(&w, row(i - lo_[0] + 1, j - lo_[1] + 1) + (bit >> 3), 8);
    return unsigned(w >> (bit & 7)) & 63u;
  }
  // Side of any voxel (i, j, k): from the bits inside the box, from the classifier beyond it.
  VoxelSide side(std::int64_t i, std::int64_t j, std::int64_t k) const {
    const std::int64_t a = i - lo_[0], b = j - lo_[1], c = k - lo_[2];
    if (a < 0 || b < 0 || c < 0 || a >= n_[0] || b >= n_[1] || c >= n_[2]) return cls_.side(i, j, k);
    const unsigned s = unsigned(row(a + 1, b + 1)[1 + (c >> 2)] >> (2 * (c & 3))) & 3u;
    return s == 1 ? VoxelSide::Inside : s == 2 ? VoxelSide::Outside : VoxelSide::Boundary;
  }

 private:
  // One row of VoxelSide bytes (Outside 0, Inside 1, Boundary 2) to codes 2 − side, four per byte.
  void pack(const std::uint8_t* in, std::uint8_t* out) const {
    std::int64_t k = 0;
    for (; k + 8 <= n_[2]; k += 8) {
      std::uint64_t x;
      std::memcpy(&x, in + k, 8);
      x = 0x0202020202020202ull - x;                // per byte: the code, 0..2 (no borrows)
      x = (x | (x >> 6)) & 0x000F000F000F000Full;   // two codes per 16 bits
      x = (x | (x >> 12)) & 0x000000FF000000FFull;  // four per 32
      x = (x | (x >> 24)) & 0xFFFFull;              // eight
      out[k / 4] = std::uint8_t(x);
      out[k / 4 + 1] = std::uint8_t(x >> 8);
    }
    for (; k < n_[2]; ++k) out[k / 4] = std::uint8_t(out[k / 4] | ((2u - in[k]) << (2 * (k & 3))));
  }
  std::uint8_t* row(std::int64_t a, std::int64_t b) {
    return bytes_.data() + (a + (n_[0] + 2) * b) * row_bytes_;
  }
  const std::uint8_t* row(std::int64_t a, std::int64_t b) const {
    return bytes_.data() + (a + (n_[0] + 2) * b) * row_bytes_;
  }
  const VoxelClassifier& cls_;
  Index3 lo_;
  std::int64_t n_[3];
  std::int64_t row_bytes_ = 0;
  std::vector<std::uint8_t> bytes_;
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
    const std::int64_t i = std::min(b[0] + (c & 1), g.nx() - 1),
                       j = std::min(b[1] + ((c >> 1) & 1), g.ny() - 1),
                       k = std::min(b[2] + ((c >> 2) & 1), g.nz() - 1);
    const double wt =
        ((c & 1) ? w[0] : 1 - w[0]) * (((c >> 1) & 1) ? w[1] : 1 - w[1]) * (((c >> 2) & 1) ? w[2] : 1 - w[2]);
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
      const Vec3 a(p1.x() - p0.x(), p1.y() - p0.y(), p1.z() - p0.z()),
          b(p2.x() - p0.x(), p2.y() - p0.y(), p2.z() - p0.z());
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

// Per-vertex results of one criterion, written straight into its properties (float grey level and
// distance, int voxel index).
struct Column {
  Mesh::Property_map<VertexIndex, float> hu_map, dist_map;
  Mesh::Property_map<VertexIndex, int> voxel_map;
  float* hu = nullptr;  // the maps' storage, indexed by vertex (null: criterion not requested)
  float* dist = nullptr;
  int* voxel = nullptr;
  void clear(std::size_t v) const {  // nothing found (yet)
    if (!hu) return;
    hu[v] = dist[v] = std::numeric_limits<float>::quiet_NaN();
    voxel[v] = -1;
  }
};

std::string dist_name(MapCriterion c) {
  return std::string("v:dist_") + to_string(c) + "_mm";
}
std::string voxel_name(MapCriterion c) {
  return std::string("v:voxel_") + to_string(c);
}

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

// The values of ranks r[0..5] (0-based, ascending order) of `v` (no NaN), exactly, in O(n): the values are
// counted into buckets by a monotone map of their value (so every bucket is a range of values, and ranks
// map to buckets through the counts), then each rank is selected within its bucket. False (nothing done)
// when the values span no finite, non-empty range.
bool order_statistics(const std::vector<double>& v, const std::size_t (&r)[6], double (&out)[6]) {
  const auto [mn, mx] = std::minmax_element(v.begin(), v.end());
  const double lo = *mn, range = *mx - *mn;
  constexpr std::size_t kBuckets = 4096;
  const double scale = double(kBuckets) / range;
  if (!(range > 0) || !std::isfinite(range) || !std::isfinite(scale)) return false;
  auto bucket = [&](double x) { return std::min(kBuckets - 1, std::size_t((x - lo) * scale)); };
  std::vector<std::uint32_t> first(kBuckets + 1, 0);  // counts, then the first rank of every bucket
  for (double x : v) ++first[bucket(x) + 1];
  for (std::size_t b = 1; b <= kBuckets; ++b) first[b] += first[b - 1];
  std::size_t rb[6];
  std::vector<std::int8_t> slot(kBuckets, -1);  // bucket → index into `members`
  std::vector<std::vector<double>> members;
  for (int q = 0; q < 6; ++q) {
    rb[q] =
        std::size_t(std::upper_bound(first.begin(), first.end(), std::uint32_t(r[q])) - first.begin()) - 1;
    if (slot[rb[q]] < 0) {
      slot[rb[q]] = std::int8_t(members.size());
      members.emplace_back();
      members.back().reserve(first[rb[q] + 1] - first[rb[q]]);
    }
  }
  for (double x : v) {
    const std::int8_t m = slot[bucket(x)];
    if (m >= 0) members[std::size_t(m)].push_back(x);
  }
  for (int q = 0; q < 6; ++q) {
    auto& m = members[std::size_t(slot[rb[q]])];
    const auto at = m.begin() + std::ptrdiff_t(r[q] - first[rb[q]]);
    std::nth_element(m.begin(), at, m.end());
    out[q] = *at;
  }
  return true;
}

}  // namespace

const char* to_string(MapCriterion c) {
  switch (c) {
    case MapCriterion::Euclidean:
      return "euclidean";
    case MapCriterion::Internal:
      return "internal";
    case MapCriterion::External:
      return "external";
    case MapCriterion::Normal:
      return "normal";
  }
  return "?";
}

const char* hu_property(MapCriterion c) {
  switch (c) {
    case MapCriterion::Euclidean:
      return prop::hu_euclidean;
    case MapCriterion::Internal:
      return prop::hu_internal;
    case MapCriterion::External:
      return prop::hu_external;
    case MapCriterion::Normal:
      return prop::hu_normal;
  }
  return "";
}

std::vector<MapCriterion> parse_criteria(const std::string& list) {
  std::vector<MapCriterion> out;
  std::size_t start = 0;
  while (start <= list.size()) {
    const auto end = std::min(list.find(',', start), list.size());
    const std::string w = list.substr(start, end - start);
    if (w == "euclidean")
      out.push_back(MapCriterion::Euclidean);
    else if (w == "internal")
      out.push_back(MapCriterion::Internal);
    else if (w == "external")
      out.push_back(MapCriterion::External);
    else if (w == "normal")
      out.push_back(MapCriterion::Normal);
    else
      throw InvalidInput("unknown mapping criterion '" + w +
                         "' (expected euclidean, internal, external, normal)");
    if (std::find(out.begin(), out.end() - 1, out.back()) != out.end() - 1)
      throw InvalidInput("mapping criterion '" + w + "' is listed twice");
    start = end + 1;
  }
  return out;
}

CriterionStats describe_values(std::vector<double> values) {
  CriterionStats s;
  const auto total = values.size();
  values.erase(std::remove_if(values.begin(), values.end(), [](double x) { return std::isnan(x); }),
               values.end());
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
  // Percentiles with linear interpolation between order statistics (numpy's default).
  const std::size_t n = values.size();
  auto at = [&](double p) {
    const double pos = p / 100.0 * double(n - 1);
    return std::pair<std::size_t, double>(std::size_t(std::floor(pos)), pos - std::floor(pos));
  };
  const auto [a5, f5] = at(5);
  const auto [a50, f50] = at(50);
  const auto [a95, f95] = at(95);
  // Large samples: the six order statistics (each rank and the next) by bucket selection.
  double os[6];
  const std::size_t ranks[6] = {a5,  std::min(a5 + 1, n - 1), a50, std::min(a50 + 1, n - 1),
                                a95, std::min(a95 + 1, n - 1)};
  if (n >= 4096 && order_statistics(values, ranks, os)) {
    s.p5 = os[0] + f5 * (os[1] - os[0]);
    s.median = os[2] + f50 * (os[3] - os[2]);
    s.p95 = os[4] + f95 * (os[5] - os[4]);
    return s;
  }
  // Else by selection: the median first, then p5 and p95 inside the two halves it leaves, each upper
  // neighbour being the minimum of the stretch up to the next selected position.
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
  const bool orthogonal = std::abs(L0.dot(L1)) <= 1e-12 * sp[0] * sp[1] &&
                          std::abs(L0.dot(L2)) <= 1e-12 * sp[0] * sp[2] &&
                          std::abs(L1.dot(L2)) <= 1e-12 * sp[1] * sp[2];
  const std::size_t nv = mesh.num_vertices();
  auto has = [&](MapCriterion c) {
    return std::find(o.criteria.begin(), o.criteria.end(), c) != o.criteria.end();
  };
  const bool need_side = has(MapCriterion::Internal) || has(MapCriterion::External);

  auto point = [&](std::size_t v) {
    const auto& p = mesh.point(VertexIndex(Mesh::size_type(v)));
    return Vec3(p.x(), p.y(), p.z());
  };
  std::vector<Vec3> U(nv);  // continuous voxel index of every vertex
  tbb::parallel_for(std::size_t(0), nv, [&](std::size_t v) { U[v] = g.to_index(point(v)); });
  const std::int64_t rmax = std::int64_t(std::ceil(o.search_radius_mm / smin)) + 1;

  MapTextureResult result;
  result.vertices = std::int64_t(nv);
  result.inside_method = InsideMethod::None;
  result.inside_reason = "not needed (no internal or external criterion)";
  std::unique_ptr<VoxelClassifier> cls;
  std::unique_ptr<SideCache> side;  // winding: computed on first use
  std::unique_ptr<SideBits> bits;   // exact: the whole box, two bits per voxel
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
    if (lo[0] < hi[0] && lo[1] < hi[1] && lo[2] < hi[2]) {
      if (cls->method() == InsideMethod::Exact)
        bits = std::make_unique<SideBits>(*cls, lo, hi);
      else
        side = std::make_unique<SideCache>(*cls, lo, hi);
    }
  }
  std::vector<Vec3> normals;
  if (has(MapCriterion::Normal)) normals = vertex_normals(mesh);

  // The properties (vertex indices are 0..nv−1 after collect_garbage), written in place by the search: the
  // status first and, when not every vertex is outside the image, one triple per criterion.
  auto status_map = mesh.add_property_map<VertexIndex, int>(prop::map_status, 0).first;
  int* const status = &*status_map.begin();
  for (std::size_t v = 0; v < nv; ++v) result.vertices_outside_volume += !inside_volume(g, U[v]);
  if (result.vertices_outside_volume == result.vertices) {
    std::fill(status, status + nv, int(kMapOutsideVolume));
    throw InvalidInput("every vertex lies outside the image: is the mesh in the image's world frame (mm)?");
  }
  Column colE, colI, colX, colN;
  for (MapCriterion c : o.criteria) {
    Column& col = c == MapCriterion::Euclidean  ? colE
                  : c == MapCriterion::Internal ? colI
                  : c == MapCriterion::External ? colX
                                                : colN;
    col.hu_map =
        mesh.add_property_map<VertexIndex, float>(hu_property(c), std::numeric_limits<float>::quiet_NaN())
            .first;
    col.dist_map =
        mesh.add_property_map<VertexIndex, float>(dist_name(c), std::numeric_limits<float>::quiet_NaN())
            .first;
    col.voxel_map = mesh.add_property_map<VertexIndex, int>(voxel_name(c), -1).first;
    col.hu = &*col.hu_map.begin();
    col.dist = &*col.dist_map.begin();
    col.voxel = &*col.voxel_map.begin();
  }
  const double r2max = o.search_radius_mm * o.search_radius_mm;

  const bool wantE = has(MapCriterion::Euclidean), wantI = has(MapCriterion::Internal) && (side || bits),
             wantX = has(MapCriterion::External) && (side || bits);
  const bool searchE = wantE && !o.trilinear_euclidean;  // trilinear: no nearest voxel to find
  auto side_at = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    return bits ? bits->side(i, j, k) : (*side)(i, j, k);
  };
  constexpr double kInf = std::numeric_limits<double>::infinity();

  // Search only: the voxels found and their distances. The grey levels are read afterwards, in one pass.
  auto work = [&](std::size_t v) {
    const Vec3& u = U[v];
    for (const Column* col : {&colE, &colI, &colX, &colN}) col->clear(v);
    status[v] = kMapOk;
    if (!inside_volume(g, u)) {
      status[v] |= kMapOutsideVolume;
      return;
    }
    const Index3 c{std::min(std::int64_t(std::floor(u[0] + 0.5)), g.nx() - 1),
                   std::min(std::int64_t(std::floor(u[1] + 0.5)), g.ny() - 1),
                   std::min(std::int64_t(std::floor(u[2] + 0.5)), g.nz() - 1)};
    const Vec3 d0 = L * (Vec3(double(c[0]), double(c[1]), double(c[2])) - u);
    Best bE, bI, bX;
    bool doneE = !searchE, doneI = !wantI, doneX = !wantX;
    auto bound2 = [&](std::int64_t r) {
      // Every voxel outside the cube of half-width r around c is at least σ_min·(r + ½) mm away; on grids
      // with orthogonal axes, at least min_d s_d·(r + 1 − |u_d − c_d|).
      double bound = smin * (double(r) + 0.5);
      if (orthogonal) {
        double ob = std::numeric_limits<double>::infinity();
        for (int d = 0; d < 3; ++d)
          ob = std::min(ob, sp[d] * (double(r) + 1 - std::abs(u[d] - double(c[std::size_t(d)]))));
        bound = std::max(bound, ob);
      }
      return bound * bound;
    };
    auto update_done = [&](std::int64_t r) {
      // Done when nothing beyond the cube can be nearer *or tied* (a tie within the relative 1e-10 of
      // Best::offer would win on a lower index): the best must be clear of the bound by more than that.
      const double b2 = bound2(r);
      auto clear = [&](const Best& b) { return b.d2 * (1.0 + 4e-10) < b2; };
      doneE = doneE || clear(bE);
      doneI = doneI || clear(bI) || b2 > r2max;
      doneX = doneX || clear(bX) || b2 > r2max;
    };
    std::int64_t r0 = 0;
    if (orthogonal && rmax >= 1 && (bits || !(wantI || wantX))) {
      // Fast path, the 3×3×3 cube at once: on orthogonal grids |L·δ|² = Σ_d s_d² δ_d², separable. Candidate
      // t = ii + 3·jj + 9·kk is voxel c + (ii, jj, kk) − 1: t grows with the linear index. Positions beyond
      // the image are +∞ away.
      double w[3][3];
      for (int d = 0; d < 3; ++d)
        for (int t = 0; t < 3; ++t) {
          const std::int64_t x = c[std::size_t(d)] + t - 1;
          const double e = sp[d] * (double(x) - u[d]);
          w[d][t] = x >= 0 && x < g.dims()[std::size_t(d)] ? e * e : kInf;
        }
      // Squared distance of candidate t (the same sums, in the same order, as the loops over the cube).
      auto dist2 = [&](int t) { return (w[1][(t / 3) % 3] + w[2][t / 9]) + w[0][t % 3]; };
      double d2[27];  // all of them, for the full decision
      bool all_d2 = false;
      auto fill_d2 = [&] {
        if (all_d2) return;
        for (int kk = 0; kk < 3; ++kk)
          for (int jj = 0; jj < 3; ++jj) {
            const double wjk = w[1][jj] + w[2][kk];
            for (int ii = 0; ii < 3; ++ii) d2[ii + 3 * jj + 9 * kk] = wjk + w[0][ii];
          }
        all_d2 = true;
      };
      auto lin_of = [&](int t) {
        return g.linear_index(c[0] + t % 3 - 1, c[1] + (t / 3) % 3 - 1, c[2] + t / 9 - 1);
      };
      // What offering the candidates of `mask` in the order of t gives (the full decision).
      auto best_of = [&](std::uint32_t mask) {
        fill_d2();
        Best b;
        for (int t = 0; t < 27; ++t)
          if ((mask >> t) & 1u) b.offer(d2[t], lin_of(t));
        return b;
      };
      auto masks = [&](std::uint32_t& valid, std::uint32_t& in_radius) {
        fill_d2();
        valid = in_radius = 0;
        for (int t = 0; t < 27; ++t) {
          valid |= std::uint32_t(d2[t] < kInf) << t;
          in_radius |= std::uint32_t(d2[t] <= r2max) << t;
        }
      };
      // Nearest first. d2 grows with each axis's squared distance, so in "rank space" (per axis, the three
      // positions ordered by distance) no candidate is nearer than one with lower ranks: the origin o (rank
      // 0 on every axis) is nearest of all, any other candidate is at least lb1 away (one axis at rank 1),
      // any candidate off o on two or more axes at least lb2, on all three at least lb3. The nearest member
      // of a set is thus settled from o, its 6 face neighbours and, if need be, its 12 edge neighbours
      // whenever it is clear of every other member by more than the tie tolerance (4e-10 > 1e-10
      // relative, with margin for rounding): the sequence of offers would end on it whatever their order.
      // Otherwise (ties) the offers are made.
      int ord[3][3];  // ord[d][rank]: position 0..2 on axis d
      for (int d = 0; d < 3; ++d) {
        int a0 = 0, a1 = 1, a2 = 2;
        if (w[d][a1] < w[d][a0]) std::swap(a0, a1);
        if (w[d][a2] < w[d][a1]) std::swap(a1, a2);
        if (w[d][a1] < w[d][a0]) std::swap(a0, a1);
        ord[d][0] = a0;
        ord[d][1] = a1;
        ord[d][2] = a2;
      }
      const int o0 = ord[0][0] + 3 * ord[1][0] + 9 * ord[2][0];
      int delta[3][2];  // move along axis d from rank 0 to rank 1 or 2, in t
      for (int d = 0, step = 1; d < 3; ++d, step *= 3)
        for (int r = 1; r <= 2; ++r) delta[d][r - 1] = step * (ord[d][r] - ord[d][0]);
      int face[6];
      for (int d = 0; d < 3; ++d)
        for (int r = 0; r < 2; ++r) face[2 * d + r] = o0 + delta[d][r];
      const double d2o = dist2(o0);
      const double lb1 = std::min({dist2(face[0]), dist2(face[2]), dist2(face[4])});
      const double lb2 =
          std::min({dist2(o0 + delta[0][0] + delta[1][0]), dist2(o0 + delta[0][0] + delta[2][0]),
                    dist2(o0 + delta[1][0] + delta[2][0])});
      auto tol = [](double m) { return m * (1.0 + 4e-10); };
      if (searchE) {
        if (lb1 > tol(d2o)) {
          bE.d2 = d2o;
          bE.lin = lin_of(o0);
        } else {
          std::uint32_t valid, in_radius;
          masks(valid, in_radius);
          bE = best_of(valid);
        }
      }
      if (wantI || wantX) {
        unsigned tri[9];
        for (int jj = 0; jj < 3; ++jj)
          for (int ii = 0; ii < 3; ++ii) tri[ii + 3 * jj] = bits->triple(c[0] + ii - 1, c[1] + jj - 1, c[2]);
        auto code = [&](int t) { return (tri[t % 9] >> (2 * (t / 9))) & 3u; };  // 1 inside, 2 outside
        // The 6 face and (when needed) 12 edge neighbours of o: index, squared distance (+∞ beyond the
        // radius, where they do not count) and side code, shared by both criteria.
        int near_t[18];
        double near_d2[18];
        unsigned near_code[18];
        int listed = 0;
        auto list = [&](int t) {
          const double e = dist2(t);
          near_t[listed] = t;
          near_d2[listed] = e <= r2max ? e : kInf;
          near_code[listed] = code(t);
          ++listed;
        };
        // Nearest of the first n listed candidates that are of side `want` (1 or 2) and within the radius,
        // if it is clear of them all and of `bound` (a lower bound on every candidate not listed).
        auto settle = [&](int n, unsigned want, double bound, Best& b) {
          double m = kInf;
          int arg = -1;
          for (int q = 0; q < n; ++q)
            if (near_code[q] == want && near_d2[q] < m) {
              m = near_d2[q];
              arg = q;
            }
          if (arg < 0) return bound > r2max;  // nothing listed; settled (empty) when nothing else can be
          if (!(bound > tol(m))) return false;
          int near = 0;
          for (int q = 0; q < n; ++q) near += near_code[q] == want && near_d2[q] <= tol(m);
          if (near != 1) return false;
          b.d2 = m;
          b.lin = lin_of(near_t[arg]);
          return true;
        };
        auto nearest = [&](unsigned want) {
          Best b;
          if (code(o0) == want && d2o <= r2max) {
            if (lb1 > tol(d2o)) {
              b.d2 = d2o;
              b.lin = lin_of(o0);
              return b;
            }
          } else {
            if (listed == 0)
              for (int f = 0; f < 6; ++f) list(face[f]);
            if (settle(6, want, lb2, b)) return b;
            if (listed == 6)
              for (int d = 0; d < 3; ++d)
                for (int e = d + 1; e < 3; ++e)
                  for (int r = 0; r < 2; ++r)
                    for (int q = 0; q < 2; ++q) list(o0 + delta[d][r] + delta[e][q]);
            const double lb3 = dist2(o0 + delta[0][0] + delta[1][0] + delta[2][0]);
            if (settle(18, want, lb3, b)) return b;
          }
          std::uint32_t valid, in_radius, set = 0;
          masks(valid, in_radius);
          for (int t = 0; t < 27; ++t) set |= std::uint32_t(code(t) == want) << t;
          return best_of(set & in_radius);
        };
        if (wantI) bI = nearest(1);
        if (wantX) bX = nearest(2);
      }
      update_done(1);
      r0 = 2;
    } else if (orthogonal && rmax >= 1) {
      // The same cube, offered one voxel at a time (winding: sides are computed on first use).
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
            if (searchE) bE.offer(d2, lin);
            if (sides && d2 <= r2max) {
              const VoxelSide sd = side_at(i, j, k);
              if (wantI && sd == VoxelSide::Inside)
                bI.offer(d2, lin);
              else if (wantX && sd == VoxelSide::Outside)
                bX.offer(d2, lin);
            }
          }
        }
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
              const VoxelSide s = side_at(i, j, k);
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
      col.dist[v] = float(std::sqrt(b.d2));
      col.voxel[v] = int(b.lin);  // col.hu: read in the gather pass
    };
    if (wantE) {
      if (o.trilinear_euclidean) {
        colE.hu[v] = float(trilinear(image, u));
        colE.dist[v] = 0.f;
        colE.voxel[v] = int(g.linear_index(c[0], c[1], c[2]));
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
        for (int s = 0; s <= steps; ++s)
          depths.push_back(std::min(np.depth_min_mm + s * np.step_mm, np.depth_max_mm));
      }
      double acc = 0, best = -std::numeric_limits<double>::infinity(), best_t = 0, sum_t = 0;
      int cnt = 0;
      for (double t : depths) {
        const double val = trilinear(image, g.to_index(Vec3(point(v) + t * n)));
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
        const auto q = g.nearest_voxel(Vec3(point(v) + t_used * n));
        colN.voxel[v] = g.contains(q[0], q[1], q[2]) ? int(g.linear_index(q[0], q[1], q[2])) : -1;
      }
    }
  };
  if (o.parallel)
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nv, 256),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                        for (std::size_t v = r.begin(); v < r.end(); ++v) work(v);
                      });
  else
    for (std::size_t v = 0; v < nv; ++v) work(v);
  // The grey levels of the voxels found, in one pass of independent loads (the search would wait for each).
  const bool gatherE = wantE && !o.trilinear_euclidean, gatherI = has(MapCriterion::Internal),
             gatherX = has(MapCriterion::External);
  auto gather = [&](std::size_t b, std::size_t e) {
    for (std::size_t v = b; v < e; ++v) {
      if (gatherE && colE.voxel[v] >= 0) colE.hu[v] = image.data[std::size_t(colE.voxel[v])];
      if (gatherI && colI.voxel[v] >= 0) colI.hu[v] = image.data[std::size_t(colI.voxel[v])];
      if (gatherX && colX.voxel[v] >= 0) colX.hu[v] = image.data[std::size_t(colX.voxel[v])];
    }
  };
  if (o.parallel)
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nv, 4096),
                      [&](const tbb::blocked_range<std::size_t>& r) { gather(r.begin(), r.end()); });
  else
    gather(0, nv);

  // Statistics, criteria in parallel.
  result.stats.resize(o.criteria.size());
  tbb::parallel_for(std::size_t(0), o.criteria.size(), [&](std::size_t q) {
    const MapCriterion c = o.criteria[q];
    const Column& col = c == MapCriterion::Euclidean  ? colE
                        : c == MapCriterion::Internal ? colI
                        : c == MapCriterion::External ? colX
                                                      : colN;
    result.stats[q] = describe_values(std::vector<double>(col.hu, col.hu + nv));
    result.stats[q].criterion = c;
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

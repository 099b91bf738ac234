// The texture mapper (internal/texture_mapper.h): one method per stage and per nearest-voxel search path.
#include "internal/texture_mapper.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "internal/loops.h"
#include "internal/vertex_normals.h"
#include "osteomap/algorithms/boundary_offset.h"
#include "osteomap/algorithms/mesh_checks.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/property_names.h"

namespace osteomap::internal {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();

// A squared distance m widened by the tie tolerance of Best::offer (4e-10 > 1e-10 relative, with margin for
// rounding): a candidate farther than this from the best cannot tie with it.
double tol(double m) {
  return m * (1.0 + 4e-10);
}

// Euclidean ties: nearest voxel centres whose distances agree within 1e-9 relative, i.e. squared distances
// within (1 + 1e-9)² − 1 ≈ 2e-9 relative.
constexpr double kTie2 = 2e-9;

std::string percent(double x) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f %%", 100.0 * x);
  return b;
}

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

// σ_min of the grid's linear part: every index step is at least this many mm.
double smallest_singular_value(const Mat3& L) {
  const Eigen::JacobiSVD<Mat3> svd(L);
  const Vec3 s = svd.singularValues();
  return std::min({s[0], s[1], s[2]});
}

bool inside_volume(const Grid& g, const Vec3& u) {
  for (int d = 0; d < 3; ++d)
    if (!(u[d] >= -0.5 && u[d] <= double(g.dims()[std::size_t(d)]) - 0.5)) return false;
  return true;
}

std::string dist_name(MapCriterion c) {
  return std::string("v:dist_") + to_string(c) + "_mm";
}
std::string voxel_name(MapCriterion c) {
  return std::string("v:voxel_") + to_string(c);
}

template <class T>
void remove_if_present(Mesh& mesh, const std::string& name) {
  auto pm = mesh.property_map<VertexIndex, T>(name);
  if (pm.second) mesh.remove_property_map(pm.first);
}

}  // namespace

// --- the 3×3×3 cube around the nearest voxel, orthogonal grids ------------------------------------------

// On orthogonal grids |L·δ|² = Σ_d s_d² δ_d², separable. Candidate t = ii + 3·jj + 9·kk is voxel
// c + (ii, jj, kk) − 1: t grows with the linear index. Positions beyond the image are +∞ away.
//
// Nearest first: d2 grows with each axis's squared distance, so in "rank space" (per axis, the three
// positions ordered by distance) no candidate is nearer than one with lower ranks: the origin o (rank 0 on
// every axis) is nearest of all, any other candidate is at least lb1 away (one axis at rank 1), any candidate
// off o on two or more axes at least lb2, on all three at least lb3. The nearest member of a set is thus
// settled from o, its 6 face neighbours and, if need be, its 12 edge neighbours whenever it is clear of every
// other member by more than the tie tolerance: the sequence of offers would end on it whatever their order.
// Otherwise (ties) the offers are made, in the order of t (the full decision).
struct Cube {
  const Grid& g;
  Index3 c;
  double w[3][3];  // w[d][t]: squared world distance along axis d of position c_d + t − 1
  double d2[27];   // every candidate's squared distance, filled on demand
  bool all_d2 = false;
  int o0 = 0;       // the origin o
  int delta[3][2];  // move along axis d from rank 0 to rank 1 or 2, in t
  int face[6];      // o's face neighbours
  double d2o, lb1, lb2;

  Cube(const Grid& grid, const Vec3& sp, const Index3& centre, const Vec3& u) : g(grid), c(centre) {
    for (int d = 0; d < 3; ++d)
      for (int t = 0; t < 3; ++t) {
        const std::int64_t x = c[std::size_t(d)] + t - 1;
        const double e = sp[d] * (double(x) - u[d]);
        w[d][t] = x >= 0 && x < g.dims()[std::size_t(d)] ? e * e : kInf;
      }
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
    o0 = ord[0][0] + 3 * ord[1][0] + 9 * ord[2][0];
    for (int d = 0, step = 1; d < 3; ++d, step *= 3)
      for (int r = 1; r <= 2; ++r) delta[d][r - 1] = step * (ord[d][r] - ord[d][0]);
    for (int d = 0; d < 3; ++d)
      for (int r = 0; r < 2; ++r) face[2 * d + r] = o0 + delta[d][r];
    d2o = dist2(o0);
    lb1 = std::min({dist2(face[0]), dist2(face[2]), dist2(face[4])});
    lb2 = std::min({dist2(o0 + delta[0][0] + delta[1][0]), dist2(o0 + delta[0][0] + delta[2][0]),
                    dist2(o0 + delta[1][0] + delta[2][0])});
  }
  // Squared distance of candidate t (the same sums, in the same order, as fill_d2).
  double dist2(int t) const { return (w[1][(t / 3) % 3] + w[2][t / 9]) + w[0][t % 3]; }
  double lb3() const { return dist2(o0 + delta[0][0] + delta[1][0] + delta[2][0]); }
  std::int64_t lin_of(int t) const {
    return g.linear_index(c[0] + t % 3 - 1, c[1] + (t / 3) % 3 - 1, c[2] + t / 9 - 1);
  }
  void fill_d2() {
    if (all_d2) return;
    for (int kk = 0; kk < 3; ++kk)
      for (int jj = 0; jj < 3; ++jj) {
        const double wjk = w[1][jj] + w[2][kk];
        for (int ii = 0; ii < 3; ++ii) d2[ii + 3 * jj + 9 * kk] = wjk + w[0][ii];
      }
    all_d2 = true;
  }
  // What offering the candidates of `mask` in the order of t gives (the full decision).
  Best best_of(std::uint32_t mask) {
    fill_d2();
    Best b;
    for (int t = 0; t < 27; ++t)
      if ((mask >> t) & 1u) b.offer(d2[t], lin_of(t));
    return b;
  }
  std::uint32_t valid_mask() {  // candidates within the image
    fill_d2();
    std::uint32_t m = 0;
    for (int t = 0; t < 27; ++t) m |= std::uint32_t(d2[t] < kInf) << t;
    return m;
  }
  std::uint32_t radius_mask(double r2max) {  // candidates within the search radius
    fill_d2();
    std::uint32_t m = 0;
    for (int t = 0; t < 27; ++t) m |= std::uint32_t(d2[t] <= r2max) << t;
    return m;
  }
};

// The packed sides of the cube (SideBits) and o's face and edge neighbours as listed so far: index, squared
// distance (+∞ beyond the radius, where they do not count) and side code, shared by both criteria.
struct CubeSides {
  unsigned tri[9];
  int near_t[18];
  double near_d2[18];
  unsigned near_code[18];
  int listed = 0;

  CubeSides(const SideBits& bits, const Index3& c) {
    for (int jj = 0; jj < 3; ++jj)
      for (int ii = 0; ii < 3; ++ii) tri[ii + 3 * jj] = bits.triple(c[0] + ii - 1, c[1] + jj - 1, c[2]);
  }
  unsigned code(int t) const { return (tri[t % 9] >> (2 * (t / 9))) & 3u; }  // 1 inside, 2 outside
  void list(const Cube& cube, int t, double r2max) {
    const double e = cube.dist2(t);
    near_t[listed] = t;
    near_d2[listed] = e <= r2max ? e : kInf;
    near_code[listed] = code(t);
    ++listed;
  }
  void list_faces(const Cube& cube, double r2max) {
    for (int f = 0; f < 6; ++f) list(cube, cube.face[f], r2max);
  }
  void list_edges(const Cube& cube, double r2max) {
    for (int d = 0; d < 3; ++d)
      for (int e = d + 1; e < 3; ++e)
        for (int r = 0; r < 2; ++r)
          for (int q = 0; q < 2; ++q) list(cube, cube.o0 + cube.delta[d][r] + cube.delta[e][q], r2max);
  }
  // Nearest of the first n listed candidates of side `want` (1 or 2) within the radius, if it is clear of
  // them all and of `bound` (a lower bound on every candidate not listed); b is set only then.
  bool settle(const Cube& cube, int n, unsigned want, double bound, double r2max, Best& b) const {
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
    b.lin = cube.lin_of(near_t[arg]);
    return true;
  }
};

// --- stage 1: set-up and checks -------------------------------------------------------------------------

TextureMapper::TextureMapper(Mesh& mesh, const ImageVolume& image, const MapTextureOptions& options)
    : mesh_(mesh), image_(image), grid_(image.grid), o_(options) {
  check_inputs();
  if (mesh_.has_garbage()) mesh_.collect_garbage();  // vertex indices 0..nv−1 from here on
  nv_ = mesh_.num_vertices();
  L_ = grid_.linear();
  smin_ = smallest_singular_value(L_);
  L0_ = L_.col(0);
  L1_ = L_.col(1);
  L2_ = L_.col(2);
  spacing_ = grid_.spacing();
  const Vec3& sp = spacing_;
  orthogonal_ = std::abs(L0_.dot(L1_)) <= 1e-12 * sp[0] * sp[1] &&
                std::abs(L0_.dot(L2_)) <= 1e-12 * sp[0] * sp[2] &&
                std::abs(L1_.dot(L2_)) <= 1e-12 * sp[1] * sp[2];
  rmax_ = std::int64_t(std::ceil(o_.search_radius_mm / smin_)) + 1;
  r2max_ = o_.search_radius_mm * o_.search_radius_mm;
  want_euclidean_ = has(MapCriterion::Euclidean);
  search_euclidean_ = want_euclidean_ && !o_.trilinear_euclidean;  // trilinear: no nearest voxel to find
  ties_inside_ = search_euclidean_ && o_.euclidean_ties == EuclideanTies::Inside;
  if (has(MapCriterion::InternalDeep) || has(MapCriterion::ExternalDeep)) {
    deep_ = o_.deep_offset_mm > 0 ? o_.deep_offset_mm : spacing_.maxCoeff();
    if (!(deep_ < o_.search_radius_mm))
      throw InvalidInput("the deep criteria's offset (" + std::to_string(deep_) +
                         " mm) must be smaller than the search radius (" +
                         std::to_string(o_.search_radius_mm) + " mm)");
    result_.deep_offset_mm = deep_;
  }
  result_.vertices = std::int64_t(nv_);
  result_.inside_method = InsideMethod::None;
  result_.inside_reason = "not needed (no internal or external criterion)";
  index_positions();
  if (result_.vertices_outside_volume == result_.vertices)
    throw InvalidInput("every vertex lies outside the image: is the mesh in the image's world frame (mm)?");
}

TextureMapper::~TextureMapper() = default;

bool TextureMapper::has(MapCriterion c) const {
  return std::find(o_.criteria.begin(), o_.criteria.end(), c) != o_.criteria.end();
}

Vec3 TextureMapper::point(std::size_t v) const {
  const auto& p = mesh_.point(VertexIndex(Mesh::size_type(v)));
  return Vec3(p.x(), p.y(), p.z());
}

void TextureMapper::check_inputs() const {
  const Mesh& mesh = mesh_;
  const MapTextureOptions& o = o_;
  if (mesh.number_of_faces() == 0 || mesh.number_of_vertices() == 0) throw InvalidInput("mesh is empty");
  if (image_.grid.size() == 0 || image_.data.size() != std::size_t(image_.grid.size()))
    throw InvalidInput("image is empty or its data does not match its grid");
  if (image_.grid.size() >= (std::int64_t(1) << 31))
    throw InvalidInput("image has 2^31 voxels or more: voxel indices would not fit the int properties");
  if (o.criteria.empty()) throw InvalidInput("no mapping criterion requested");
  if (!(o.search_radius_mm > 0 && std::isfinite(o.search_radius_mm)))
    throw InvalidInput("search radius must be a positive number of mm");
  if (!(o.deep_offset_mm >= 0 && std::isfinite(o.deep_offset_mm)))
    throw InvalidInput("deep offset must be a non-negative number of mm (0: one voxel)");
  if (!(o.tie_rate_warning >= 0 && o.tie_rate_warning <= 1))
    throw InvalidInput("tie rate warning threshold must lie in [0, 1]");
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

// The continuous voxel index of every vertex, and how many lie outside the image.
void TextureMapper::index_positions() {
  U_.resize(nv_);
  for_each_index(
      nv_, o_.parallel, [&](std::size_t v) { U_[v] = grid_.to_index(point(v)); }, 1024);
  for (std::size_t v = 0; v < nv_; ++v) {
    if (!index_in_range(U_[v]))  // the world → index guard (core/volume.h): no cast of a double beyond int64
      throw InvalidInput("mesh vertex " + std::to_string(v) + " lies beyond 2^40 voxels of the image's grid");
    result_.vertices_outside_volume += !inside_volume(grid_, U_[v]);
  }
}

// --- stages 2–7 -----------------------------------------------------------------------------------------

MapTextureResult TextureMapper::run() {
  build_side_lookup();
  if (has(MapCriterion::Normal)) prepare_normal_profile();
  add_columns();
  for_each_index(
      nv_, o_.parallel, [&](std::size_t v) { search_vertex(v); }, 256);
  gather();
  statistics();
  warnings();
  write_normals();
  return std::move(result_);
}

// The inside classifier and, over the vertices' index box padded by two voxels (the search nearly always
// ends within one voxel; farther queries are answered by the classifier directly), the side look-up.
void TextureMapper::build_side_lookup() {
  const bool deep = has(MapCriterion::InternalDeep) || has(MapCriterion::ExternalDeep);
  if (!has(MapCriterion::Internal) && !has(MapCriterion::External) && !deep && !ties_inside_) return;
  classifier_ = std::make_unique<VoxelClassifier>(mesh_, grid_, o_.inside);
  if (deep) surface_distance_ = std::make_unique<SurfaceDistance>(mesh_);
  result_.inside_method = classifier_->method();
  result_.inside_reason = classifier_->reason();
  const Grid& g = grid_;
  Index3 lo{g.nx(), g.ny(), g.nz()}, hi{0, 0, 0};
  for (const auto& u : U_)
    for (int d = 0; d < 3; ++d) {
      const auto c = floor_index(u[d] + 0.5);
      lo[std::size_t(d)] = std::min(lo[std::size_t(d)], c - 2);
      hi[std::size_t(d)] = std::max(hi[std::size_t(d)], c + 3);
    }
  for (int d = 0; d < 3; ++d) {
    lo[std::size_t(d)] = std::max<std::int64_t>(0, lo[std::size_t(d)]);
    hi[std::size_t(d)] = std::min(g.dims()[std::size_t(d)], hi[std::size_t(d)]);
  }
  if (lo[0] < hi[0] && lo[1] < hi[1] && lo[2] < hi[2]) {
    if (classifier_->method() == InsideMethod::Exact)
      side_bits_ = std::make_unique<SideBits>(*classifier_, lo, hi, o_.parallel);
    else
      side_cache_ = std::make_unique<SideCache>(*classifier_, lo, hi);
  }
  const bool lookup = side_bits_ || side_cache_;
  want_inside_ = has(MapCriterion::Internal) && lookup;
  want_outside_ = has(MapCriterion::External) && lookup;
  want_deep_in_ = has(MapCriterion::InternalDeep);
  want_deep_out_ = has(MapCriterion::ExternalDeep);
}

Column& TextureMapper::column(MapCriterion c) {
  switch (c) {
    case MapCriterion::Euclidean:
      return col_euclidean_;
    case MapCriterion::Internal:
      return col_internal_;
    case MapCriterion::External:
      return col_external_;
    case MapCriterion::InternalDeep:
      return col_internal_deep_;
    case MapCriterion::ExternalDeep:
      return col_external_deep_;
    case MapCriterion::Normal:
      break;
  }
  return col_normal_;
}

// The properties, written in place by the search: the status first, then one triple per criterion in the
// order requested. The triples of criteria not requested, left by an earlier call, are removed (they would
// disagree with the new status).
void TextureMapper::add_columns() {
  for (MapCriterion c : all_criteria()) {
    if (has(c)) continue;
    remove_if_present<float>(mesh_, hu_property(c));
    remove_if_present<float>(mesh_, dist_name(c));
    remove_if_present<int>(mesh_, voxel_name(c));
  }
  auto status_map = mesh_.add_property_map<VertexIndex, int>(prop::map_status, 0).first;
  status_ = &*status_map.begin();
  for (MapCriterion c : o_.criteria) {
    Column& col = column(c);
    col.hu = &*mesh_.add_property_map<VertexIndex, float>(hu_property(c), kNaNf).first.begin();
    col.dist = &*mesh_.add_property_map<VertexIndex, float>(dist_name(c), kNaNf).first.begin();
    col.voxel = &*mesh_.add_property_map<VertexIndex, int>(voxel_name(c), -1).first.begin();
  }
  if (search_euclidean_) tie_.assign(nv_, 0);
}

// Stage 4 for one vertex: the voxels found and their distances (the grey levels are read by gather), and the
// normal profile.
void TextureMapper::search_vertex(std::size_t v) {
  const Vec3& u = U_[v];
  for (const Column* col : {&col_euclidean_, &col_internal_, &col_external_, &col_normal_,
                            &col_internal_deep_, &col_external_deep_})
    col->clear(v);
  status_[v] = kMapOk;
  if (!inside_volume(grid_, u)) {
    status_[v] |= kMapOutsideVolume;
    return;
  }
  const Grid& g = grid_;
  VertexSearch s;
  s.u = u;
  s.c = {std::min(std::int64_t(std::floor(u[0] + 0.5)), g.nx() - 1),
         std::min(std::int64_t(std::floor(u[1] + 0.5)), g.ny() - 1),
         std::min(std::int64_t(std::floor(u[2] + 0.5)), g.nz() - 1)};
  s.d0 = L_ * (Vec3(double(s.c[0]), double(s.c[1]), double(s.c[2])) - u);
  s.done_any = !search_euclidean_;
  s.done_inside = !want_inside_;
  s.done_outside = !want_outside_;
  search_nearest(s);
  if (want_euclidean_) {
    if (o_.trilinear_euclidean) {
      col_euclidean_.hu[v] = float(trilinear(image_, u));
      col_euclidean_.dist[v] = 0.f;
      col_euclidean_.voxel[v] = int(g.linear_index(s.c[0], s.c[1], s.c[2]));
    } else {
      euclidean_tie(s);
      tie_[v] = s.tie;
      store(col_euclidean_, s.any, kMapNoEuclidean, v);
    }
  }
  if (col_internal_deep_.hu)
    store(col_internal_deep_, search_deep(s, VoxelSide::Inside), kMapNoInternalDeep, v);
  if (col_external_deep_.hu)
    store(col_external_deep_, search_deep(s, VoxelSide::Outside), kMapNoExternalDeep, v);
  if (col_internal_.hu) store(col_internal_, s.inside, kMapNoInternal, v);  // requested: a column
  if (col_external_.hu) store(col_external_, s.outside, kMapNoExternal, v);
  if (col_normal_.hu) normal_profile(v);
}

void TextureMapper::store(const Column& col, const Best& b, int missing_bit, std::size_t v) const {
  if (b.lin < 0 || b.d2 > r2max_) {
    status_[v] |= missing_bit;
    return;
  }
  col.dist[v] = float(std::sqrt(b.d2));
  col.voxel[v] = int(b.lin);  // col.hu: read by gather
}

// The search paths: on orthogonal grids the 3×3×3 cube first (packed sides or none needed: search_cube_bits;
// the winding cache: search_cube_offers), then the shells of half-width 2, 3, … up to rmax on any grid, until
// every criterion is settled.
void TextureMapper::search_nearest(VertexSearch& s) const {
  std::int64_t r0 = 0;
  if (orthogonal_ && rmax_ >= 1) {
    if (side_bits_ || !(want_inside_ || want_outside_))
      search_cube_bits(s);
    else
      search_cube_offers(s);
    update_done(s, 1);
    r0 = 2;
  }
  search_shells(s, r0);
}

// Every voxel outside the cube of half-width r around c is at least σ_min·(r + ½) mm away; on grids with
// orthogonal axes, at least min_d s_d·(r + 1 − |u_d − c_d|). The square of the larger bound.
double TextureMapper::bound2(const VertexSearch& s, std::int64_t r) const {
  double bound = smin_ * (double(r) + 0.5);
  if (orthogonal_) {
    double ob = kInf;
    for (int d = 0; d < 3; ++d)
      ob = std::min(ob, spacing_[d] * (double(r) + 1 - std::abs(s.u[d] - double(s.c[std::size_t(d)]))));
    bound = std::max(bound, ob);
  }
  return bound * bound;
}

// Done when nothing beyond the cube of half-width r can be nearer *or tied* (a tie within the relative 1e-10
// of Best::offer would win on a lower index): the best must be clear of the bound by more than that.
void TextureMapper::update_done(VertexSearch& s, std::int64_t r) const {
  const double b2 = bound2(s, r);
  auto clear = [&](const Best& b) { return b.d2 * (1.0 + 4e-10) < b2; };
  s.done_any = s.done_any || clear(s.any);
  s.done_inside = s.done_inside || clear(s.inside) || b2 > r2max_;
  s.done_outside = s.done_outside || clear(s.outside) || b2 > r2max_;
}

VoxelSide TextureMapper::side_at(std::int64_t i, std::int64_t j, std::int64_t k) const {
  return side_bits_ ? side_bits_->side(i, j, k) : (*side_cache_)(i, j, k);
}

// Fast path: the whole cube at once, nearest first (see Cube), sides from the packed bits.
void TextureMapper::search_cube_bits(VertexSearch& s) const {
  Cube cube(grid_, spacing_, s.c, s.u);
  if (search_euclidean_) {
    if (cube.lb1 > tol(cube.d2o)) {
      s.any.d2 = cube.d2o;
      s.any.lin = cube.lin_of(cube.o0);
    } else {
      s.any = cube.best_of(cube.valid_mask());
    }
  }
  if (want_inside_ || want_outside_) {
    CubeSides sides(*side_bits_, s.c);
    if (want_inside_) s.inside = nearest_in_cube(cube, sides, 1);
    if (want_outside_) s.outside = nearest_in_cube(cube, sides, 2);
  }
}

// The nearest candidate of side code `want` within the radius: o alone, o's face neighbours, its edge
// neighbours, or else the full decision over the cube.
Best TextureMapper::nearest_in_cube(Cube& cube, CubeSides& sides, unsigned want) const {
  Best b;
  if (sides.code(cube.o0) == want && cube.d2o <= r2max_) {
    if (cube.lb1 > tol(cube.d2o)) {
      b.d2 = cube.d2o;
      b.lin = cube.lin_of(cube.o0);
      return b;
    }
  } else {
    if (sides.listed == 0) sides.list_faces(cube, r2max_);
    if (sides.settle(cube, 6, want, cube.lb2, r2max_, b)) return b;
    if (sides.listed == 6) sides.list_edges(cube, r2max_);
    if (sides.settle(cube, 18, want, cube.lb3(), r2max_, b)) return b;
  }
  std::uint32_t set = 0;
  for (int t = 0; t < 27; ++t) set |= std::uint32_t(sides.code(t) == want) << t;
  return cube.best_of(set & cube.radius_mask(r2max_));
}

// The same cube, offered one voxel at a time (winding: sides are computed on first use).
void TextureMapper::search_cube_offers(VertexSearch& s) const {
  const Grid& g = grid_;
  const Index3& c = s.c;
  double w[3][3];
  std::int64_t lo3[3], hi3[3];
  for (int d = 0; d < 3; ++d) {
    lo3[d] = std::max<std::int64_t>(0, c[std::size_t(d)] - 1);
    hi3[d] = std::min(g.dims()[std::size_t(d)] - 1, c[std::size_t(d)] + 1);
    for (std::int64_t x = lo3[d]; x <= hi3[d]; ++x) {
      const double e = spacing_[d] * (double(x) - s.u[d]);
      w[d][x - c[std::size_t(d)] + 1] = e * e;
    }
  }
  for (std::int64_t k = lo3[2]; k <= hi3[2]; ++k)
    for (std::int64_t j = lo3[1]; j <= hi3[1]; ++j) {
      const double wjk = w[1][j - c[1] + 1] + w[2][k - c[2] + 1];
      for (std::int64_t i = lo3[0]; i <= hi3[0]; ++i) {
        const double d2 = wjk + w[0][i - c[0] + 1];
        const std::int64_t lin = g.linear_index(i, j, k);
        if (search_euclidean_) s.any.offer(d2, lin);
        if (d2 <= r2max_) {
          const VoxelSide sd = side_at(i, j, k);
          if (want_inside_ && sd == VoxelSide::Inside)
            s.inside.offer(d2, lin);
          else if (want_outside_ && sd == VoxelSide::Outside)
            s.outside.offer(d2, lin);
        }
      }
    }
}

// Shells r0, r0 + 1, … ≤ rmax of the cube around c, any grid: whole rows on the faces in j/k, else only the
// two ends in i; stops when every criterion is settled.
void TextureMapper::search_shells(VertexSearch& s, std::int64_t r0) const {
  const Grid& g = grid_;
  const Index3& c = s.c;
  for (std::int64_t r = r0; r <= rmax_ && !(s.done_any && s.done_inside && s.done_outside); ++r) {
    for (std::int64_t k = std::max<std::int64_t>(0, c[2] - r); k <= std::min(g.nz() - 1, c[2] + r); ++k)
      for (std::int64_t j = std::max<std::int64_t>(0, c[1] - r); j <= std::min(g.ny() - 1, c[1] + r); ++j) {
        const Vec3 djk = s.d0 + double(k - c[2]) * L2_ + double(j - c[1]) * L1_;  // L·((c0, j, k) − u)
        const bool face = std::abs(k - c[2]) == r || std::abs(j - c[1]) == r;
        const std::int64_t ia = std::max<std::int64_t>(0, c[0] - r), ib = std::min(g.nx() - 1, c[0] + r);
        for (std::int64_t i = ia; i <= ib; ++i) {
          if (!face && i != c[0] - r && i != c[0] + r) {
            i = std::max(i, c[0] + r - 1);  // jump to the far end
            continue;
          }
          const double d2 = (djk + double(i - c[0]) * L0_).squaredNorm();
          const std::int64_t lin = g.linear_index(i, j, k);
          if (!s.done_any) s.any.offer(d2, lin);
          if ((!s.done_inside || !s.done_outside) && d2 <= r2max_) {
            const VoxelSide sd = side_at(i, j, k);
            if (!s.done_inside && sd == VoxelSide::Inside) s.inside.offer(d2, lin);
            if (!s.done_outside && sd == VoxelSide::Outside) s.outside.offer(d2, lin);
          }
        }
      }
    update_done(s, r);
  }
}

// The outward vertex normals and the sample depths of the normal profile (the last one at depth_max).
void TextureMapper::prepare_normal_profile() {
  normals_ = vertex_normals(mesh_);
  const auto& np = o_.normal;
  if (np.reduce == NormalProfileOptions::Reduce::At) {
    depths_.push_back(np.depth_min_mm);
    return;
  }
  const int steps = int(std::ceil((np.depth_max_mm - np.depth_min_mm) / np.step_mm - 1e-9));
  for (int t = 0; t <= steps; ++t)
    depths_.push_back(std::min(np.depth_min_mm + t * np.step_mm, np.depth_max_mm));
}

// Trilinear samples at p + t·n, t from depth_min to depth_max; their mean, their max, or the single depth.
void TextureMapper::normal_profile(std::size_t v) {
  const auto& np = o_.normal;
  const Grid& g = grid_;
  const Vec3& n = normals_[v];
  double acc = 0, best = -kInf, best_t = 0, sum_t = 0;
  int cnt = 0;
  for (double t : depths_) {
    const double val = trilinear(image_, g.to_index(Vec3(point(v) + t * n)));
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
    status_[v] |= kMapNormalOutside;
    return;
  }
  const bool mx = np.reduce == NormalProfileOptions::Reduce::Max;
  const double t_used = mx ? best_t : sum_t / cnt;
  col_normal_.hu[v] = float(mx ? best : acc / cnt);
  col_normal_.dist[v] = float(t_used);
  const auto q = g.nearest_voxel(Vec3(point(v) + t_used * n));
  col_normal_.voxel[v] = g.contains(q[0], q[1], q[2]) ? int(g.linear_index(q[0], q[1], q[2])) : -1;
}

// Stage 5: the grey levels of the voxels found, in one pass of independent loads (the search would wait for
// each).
void TextureMapper::gather() {
  const float* data = image_.data.data();
  const Column none;
  const Column& e = search_euclidean_ ? col_euclidean_ : none;  // trilinear: the value is already there
  const Column& i = col_internal_;
  const Column& x = col_external_;
  for_each_index(
      nv_, o_.parallel,
      [&](std::size_t v) {
        if (e.voxel && e.voxel[v] >= 0) e.hu[v] = data[std::size_t(e.voxel[v])];
        if (i.voxel && i.voxel[v] >= 0) i.hu[v] = data[std::size_t(i.voxel[v])];
        if (x.voxel && x.voxel[v] >= 0) x.hu[v] = data[std::size_t(x.voxel[v])];
        for (const Column* d : {&col_internal_deep_, &col_external_deep_})
          if (d->voxel && d->voxel[v] >= 0) d->hu[v] = data[std::size_t(d->voxel[v])];
      },
      4096);
}

// Stage 6: describe_values per criterion, criteria in parallel.
void TextureMapper::statistics() {
  result_.stats.resize(o_.criteria.size());
  for_each_index(
      o_.criteria.size(), o_.parallel,
      [&](std::size_t q) {
        const MapCriterion c = o_.criteria[q];
        const float* hu = column(c).hu;
        result_.stats[q] = describe_values(std::vector<double>(hu, hu + nv_));
        result_.stats[q].criterion = c;
      },
      1);
  if (!tie_.empty()) {
    std::int64_t valid = 0;
    for (std::size_t v = 0; v < nv_; ++v) {
      const bool found = col_euclidean_.voxel[v] >= 0;
      valid += found;
      result_.euclidean_ties += found && tie_[v];
    }
    result_.euclidean_tie_rate = valid > 0 ? double(result_.euclidean_ties) / double(valid) : kNaN;
  }
}

// --- euclidean ties --------------------------------------------------------------------------------------

// Whether the euclidean nearest of s is tied and, with the Inside rule, the tied voxel inside the surface.
// Orthogonal grids: the nearest centre is c and a tie partner differs from it on axes where the vertex lies
// midway, so the test is per axis (three comparisons: the default path stays as fast). Other grids: the
// 5×5×5 cube around c is scanned for candidates within the tie tolerance of the nearest.
void TextureMapper::euclidean_tie(VertexSearch& s) const {
  if (s.any.lin < 0) return;
  const Grid& g = grid_;
  const double m = s.any.d2, lim = m * (1.0 + kTie2);
  std::int64_t half = 2;
  if (orthogonal_) {
    for (int d = 0; d < 3 && !s.tie; ++d) {
      const double e = std::abs(s.u[d] - double(s.c[std::size_t(d)]));
      const std::int64_t partner = s.c[std::size_t(d)] + (s.u[d] > double(s.c[std::size_t(d)]) ? 1 : -1);
      const double gap = spacing_[d] * spacing_[d] * (1.0 - 2.0 * e);  // partner's d2 − nearest's d2
      s.tie = gap <= kTie2 * m && partner >= 0 && partner < g.dims()[std::size_t(d)];
    }
    if (!s.tie || !ties_inside_) return;
    half = 1;
  }
  Best in;
  bool tie = false;
  for (std::int64_t k = std::max<std::int64_t>(0, s.c[2] - half); k <= std::min(g.nz() - 1, s.c[2] + half);
       ++k)
    for (std::int64_t j = std::max<std::int64_t>(0, s.c[1] - half); j <= std::min(g.ny() - 1, s.c[1] + half);
         ++j)
      for (std::int64_t i = std::max<std::int64_t>(0, s.c[0] - half);
           i <= std::min(g.nx() - 1, s.c[0] + half); ++i) {
        const double d2 =
            (s.d0 + double(i - s.c[0]) * L0_ + double(j - s.c[1]) * L1_ + double(k - s.c[2]) * L2_)
                .squaredNorm();
        if (!(d2 <= lim)) continue;
        const std::int64_t lin = g.linear_index(i, j, k);
        tie = tie || lin != s.any.lin;
        if (ties_inside_ && (in.lin < 0 || lin < in.lin) &&
            (side_bits_ || side_cache_ ? side_at(i, j, k) : classifier_->side(i, j, k)) ==
                VoxelSide::Inside) {
          in.d2 = d2;
          in.lin = lin;
        }
      }
  if (!orthogonal_) s.tie = tie;
  if (s.tie && in.lin >= 0) s.any = in;
}

// --- the deep criteria ----------------------------------------------------------------------------------

// The nearest voxel centre of side `want` at least δ from the surface, within the search radius: shells of
// half-width 0, 1, … around c (any grid); each shell's candidates join a queue ordered by distance, and the
// queue is consumed nearest first as far as the shell's bound guarantees that no unseen voxel is nearer. A
// candidate is tested (side, then the distance to the surface) only when it can still beat or tie the best,
// so few AABB queries are made. Ties as Best::offer.
Best TextureMapper::search_deep(const VertexSearch& s, VoxelSide want) const {
  struct Cand {
    double d2;
    std::int64_t lin, i, j, k;
    bool operator<(const Cand& o) const { return d2 > o.d2 || (d2 == o.d2 && lin > o.lin); }  // min-heap
  };
  thread_local std::vector<Cand> heap;
  heap.clear();
  const Grid& g = grid_;
  const Index3& c = s.c;
  auto qualifies = [&](const Cand& t) {
    const VoxelSide sd =
        side_bits_ || side_cache_ ? side_at(t.i, t.j, t.k) : classifier_->side(t.i, t.j, t.k);
    return sd == want && (*surface_distance_)(g.to_world(t.i, t.j, t.k)) >= deep_;
  };
  Best best;
  for (std::int64_t r = 0; r <= rmax_ + 1; ++r) {
    double b2 = kInf;
    if (r <= rmax_) {
      for (std::int64_t k = std::max<std::int64_t>(0, c[2] - r); k <= std::min(g.nz() - 1, c[2] + r); ++k)
        for (std::int64_t j = std::max<std::int64_t>(0, c[1] - r); j <= std::min(g.ny() - 1, c[1] + r); ++j) {
          const Vec3 djk = s.d0 + double(k - c[2]) * L2_ + double(j - c[1]) * L1_;
          const bool face = std::abs(k - c[2]) == r || std::abs(j - c[1]) == r;
          const std::int64_t ia = std::max<std::int64_t>(0, c[0] - r), ib = std::min(g.nx() - 1, c[0] + r);
          for (std::int64_t i = ia; i <= ib; ++i) {
            if (!face && i != c[0] - r && i != c[0] + r) {
              i = std::max(i, c[0] + r - 1);
              continue;
            }
            const double d2 = (djk + double(i - c[0]) * L0_).squaredNorm();
            if (d2 > r2max_) continue;
            heap.push_back({d2, g.linear_index(i, j, k), i, j, k});
            std::push_heap(heap.begin(), heap.end());
          }
        }
      b2 = bound2(s, r);
    }
    while (!heap.empty()) {
      const Cand t = heap.front();
      if (best.lin >= 0 && t.d2 > tol(best.d2)) break;  // neither nearer nor tied
      if (!(tol(t.d2) < b2)) break;                     // an unseen voxel could come first or tie
      std::pop_heap(heap.begin(), heap.end());
      heap.pop_back();
      if (qualifies(t)) best.offer(t.d2, t.lin);
    }
    if (best.lin >= 0 && tol(best.d2) < b2 && (heap.empty() || heap.front().d2 > tol(best.d2))) return best;
    if (b2 > r2max_ && heap.empty()) return best;  // every voxel within the radius seen and tested
  }
  return best;
}

// --- warnings -------------------------------------------------------------------------------------------

// What makes this call's values doubtful: the mesh's orientation under the inside test, a criterion without
// any value, a high euclidean tie rate.
void TextureMapper::warnings() {
  auto& w = result_.warnings;
  if (classifier_) {
    if (classifier_->inverted())
      w.push_back("inverted mesh: its faces point inward (signed volume " +
                  std::to_string(classifier_->signed_volume_mm3()) + " mm^3); " +
                  (classifier_->method() == InsideMethod::Exact
                       ? "the exact parity test does not depend on it"
                       : "the winding numbers were negated") +
                  "; reorient the mesh");
    // Components pointing inward fool only the winding number (w = −1 inside them); the exact parity test
    // does not depend on the orientation, so the O(faces) check is made for the winding test alone.
    const ComponentOrientation co = classifier_->method() == InsideMethod::Winding
                                        ? component_orientation(mesh_)
                                        : ComponentOrientation{};
    if (co.signed_volume_mm3 > 0 && co.inward > 0)
      w.push_back(
          std::to_string(co.inward) + " of " + std::to_string(co.components) +
          " components of the mesh point inward (" + std::to_string(co.inward_faces) + " faces, " +
          percent(double(co.inward_faces) / double(co.faces)) +
          "): closed cavities (right when nested in the bone) or inverted parts (where internal and external "
          "swap)");
  }
  for (const auto& st : result_.stats)
    if (st.valid == 0 && st.missing > 0)
      w.push_back(std::string(to_string(st.criterion)) + ": no vertex has a value (" +
                  std::to_string(st.missing) + " vertices)");
  if (std::isfinite(result_.euclidean_tie_rate) && result_.euclidean_tie_rate > o_.tie_rate_warning)
    w.push_back("euclidean tie rate " + percent(result_.euclidean_tie_rate) + " above " +
                percent(o_.tie_rate_warning) +
                ": vertices midway between voxel centres (raw marching cubes?) take the tie rule's voxel (" +
                to_string(o_.euclidean_ties) + ")");
  if (o_.boundary_check) {
    BoundaryOffsetOptions bo = o_.boundary;
    bo.parallel = o_.parallel;
    const BoundaryOffsetResult b = boundary_offset(mesh_, image_, bo);
    result_.boundary_offset_vox = b.median_vox;
    if (!b.warning.empty()) w.push_back(b.warning);
  }
}

// Stage 7: v:normal_out, when the normal criterion computed the normals.
void TextureMapper::write_normals() {
  if (normals_.empty()) return;
  auto nm = mesh_.add_property_map<VertexIndex, Vector3>(prop::vertex_normal, Vector3(0, 0, 0)).first;
  for (auto v : mesh_.vertices()) {
    const Vec3& n = normals_[std::size_t(v)];
    nm[v] = Vector3(n[0], n[1], n[2]);
  }
}

}  // namespace osteomap::internal

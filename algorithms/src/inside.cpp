#include "osteomap/algorithms/inside.h"

#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Polygon_mesh_processing/manifoldness.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Side_of_triangle_mesh.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <iterator>
#include <mutex>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"

namespace osteomap {

namespace {

using P2 = Kernel::Point_2;
using P3 = Kernel::Point_3;

// Exact orientation of (a, b, q), answering the degenerate cases that marching-cubes meshes produce all the
// time (points on a common lattice line, coinciding points) without the filter's slow exact fallback.
CGAL::Orientation orient2(const P2& a, const P2& b, const P2& q) {
  if ((a.x() == b.x() && a.x() == q.x()) || (a.y() == b.y() && a.y() == q.y()) || q == a || q == b)
    return CGAL::COLLINEAR;
  return CGAL::orientation(a, b, q);
}

// Orientation of (a, b, q + (ε, ε²)) for infinitesimal ε > 0, given o = orient2(a, b, q): never collinear
// unless a and b project to the same point (then the caller's triangle has zero projected area and was
// skipped).
int orient2d_sos(CGAL::Orientation o, const P2& a, const P2& b) {
  if (o != CGAL::COLLINEAR) return int(o);
  // det[b − a, q − a + (ε, ε²)] = o + (bx − ax)·ε² − (by − ay)·ε
  if (b.y() != a.y()) return a.y() > b.y() ? 1 : -1;
  return b.x() > a.x() ? 1 : (b.x() < a.x() ? -1 : 0);
}

struct Crossing {
  double z;    // depth along axis k (index units), approximate
  double err;  // bound on |z − exact depth|
  std::uint32_t tri;
  std::int8_t sigma;  // +1: triangle faces +k (normal's k-component > 0), −1 otherwise
};

// ---------------------------------------------------------------------------------------------------------
// Bounding volume hierarchy for the generalised winding number.
struct WindingTree {
  struct Node {
    Vec3 lo, hi;                       // box
    Vec3 centre;                       // area-weighted centroid
    Vec3 normal_area;                  // Σ ½ (b − a) × (c − a)
    double radius = 0;                 // max distance from centre to the box corners
    std::uint32_t begin = 0, end = 0;  // triangle range (leaves), children otherwise
    std::int32_t left = -1, right = -1;
  };
  std::vector<Node> nodes;
  std::vector<std::array<Vec3, 3>> tris;  // reordered
  double beta = 2.0;

  void build(std::vector<std::array<Vec3, 3>> t, double b) {
    tris = std::move(t);
    beta = b;
    nodes.clear();
    nodes.reserve(2 * tris.size() / 4 + 1);
    std::vector<Vec3> c(tris.size());
    for (std::size_t i = 0; i < tris.size(); ++i) c[i] = (tris[i][0] + tris[i][1] + tris[i][2]) / 3.0;
    std::vector<std::uint32_t> order(tris.size());
    for (std::uint32_t i = 0; i < order.size(); ++i) order[i] = i;
    build_node(order, c, 0, std::uint32_t(order.size()));
    std::vector<std::array<Vec3, 3>> re(tris.size());
    for (std::size_t i = 0; i < order.size(); ++i) re[i] = tris[order[i]];
    tris.swap(re);
  }

  std::int32_t build_node(std::vector<std::uint32_t>& order, const std::vector<Vec3>& c, std::uint32_t b,
                          std::uint32_t e) {
    const std::int32_t id = std::int32_t(nodes.size());
    nodes.emplace_back();
    Node n;
    n.lo = Vec3::Constant(std::numeric_limits<double>::infinity());
    n.hi = -n.lo;
    double area = 0;
    Vec3 wc = Vec3::Zero();
    n.normal_area = Vec3::Zero();
    for (std::uint32_t i = b; i < e; ++i) {
      const auto& t = tris[order[i]];
      for (const auto& p : t) {
        n.lo = n.lo.cwiseMin(p);
        n.hi = n.hi.cwiseMax(p);
      }
      const Vec3 na = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]);
      n.normal_area += na;
      const double a = na.norm();
      area += a;
      wc += a * c[order[i]];
    }
    n.centre = area > 0 ? Vec3(wc / area) : Vec3(0.5 * (n.lo + n.hi));
    for (int k = 0; k < 8; ++k) {
      const Vec3 corner((k & 1) ? n.hi[0] : n.lo[0], (k & 2) ? n.hi[1] : n.lo[1],
                        (k & 4) ? n.hi[2] : n.lo[2]);
      n.radius = std::max(n.radius, (corner - n.centre).norm());
    }
    if (e - b <= 8) {
      n.begin = b;
      n.end = e;
    } else {
      int axis;
      (n.hi - n.lo).maxCoeff(&axis);
      const std::uint32_t mid = b + (e - b) / 2;
      std::nth_element(order.begin() + b, order.begin() + mid, order.begin() + e,
                       [&](std::uint32_t x, std::uint32_t y) {
                         return c[x][axis] < c[y][axis] || (c[x][axis] == c[y][axis] && x < y);
                       });
      n.left = build_node(order, c, b, mid);
      n.right = build_node(order, c, mid, e);
    }
    nodes[std::size_t(id)] = n;
    return id;
  }

  // Signed solid angle of triangle (a, b, c) seen from q (Van Oosterom & Strackee 1983).
  static double solid_angle(const Vec3& a, const Vec3& b, const Vec3& c) {
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    const double num = a.dot(b.cross(c));
    const double den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    return 2.0 * std::atan2(num, den);
  }

  double winding(const Vec3& q) const {
    if (nodes.empty()) return 0.0;
    double w = 0.0;
    std::int32_t stack[128];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const Node& n = nodes[std::size_t(stack[--top])];
      const Vec3 d = n.centre - q;
      const double dist = d.norm();
      if (dist > beta * n.radius) {
        w += n.normal_area.dot(d) / (dist * dist * dist);  // dipole: Ω ≈ N·(c − q)/|c − q|³
      } else if (n.left < 0) {
        for (std::uint32_t i = n.begin; i < n.end; ++i)
          w += solid_angle(tris[i][0] - q, tris[i][1] - q, tris[i][2] - q);
      } else {
        stack[top++] = n.left;
        stack[top++] = n.right;
      }
    }
    return w / (4.0 * M_PI);
  }
};

//! "(1.5, -2, 1e+20)" with 6 significant digits: short, whatever the magnitude.
std::string point_text(const P3& p) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "(%.6g, %.6g, %.6g)", p.x(), p.y(), p.z());
  return buf;
}

std::string short_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

std::int64_t valence(const Mesh& mesh, VertexIndex v) {
  std::int64_t d = 0;
  for (auto h : CGAL::halfedges_around_target(mesh.halfedge(v), mesh)) {
    (void)h;
    ++d;
  }
  return d;
}

//! Σ over vertices of C(valence, 2): a lower bound of the face pairs CGAL's self-intersection test compares.
std::int64_t shared_vertex_pairs(const Mesh& mesh) {
  std::int64_t pairs = 0;
  for (auto v : mesh.vertices()) {
    if (mesh.halfedge(v) == Mesh::null_halfedge()) continue;
    const std::int64_t d = valence(mesh, v);
    pairs += d * (d - 1) / 2;
  }
  return pairs;
}

std::int64_t max_valence(const Mesh& mesh) {
  std::int64_t m = 0;
  for (auto v : mesh.vertices())
    if (mesh.halfedge(v) != Mesh::null_halfedge()) m = std::max(m, valence(mesh, v));
  return m;
}

//! Calls f(a, b, c) (world points) for every triangle of the faces' fans, in face order: a face
//! (v0, v1, …, vk) gives (v0, v1, v2), (v0, v2, v3), …
template <class F>
void for_each_fan_triangle(const Mesh& mesh, F&& f) {
  for (auto fc : mesh.faces()) {
    const HalfedgeIndex h0 = mesh.halfedge(fc);
    const P3& a = mesh.point(mesh.source(h0));
    for (HalfedgeIndex h = h0; mesh.next(h) != mesh.prev(h0); h = mesh.next(h))
      f(a, mesh.point(mesh.target(h)), mesh.point(mesh.target(mesh.next(h))));
  }
}

Vec3 to_vec3(const P3& p) {
  return Vec3(p.x(), p.y(), p.z());
}

//! Signed volume (mm³) enclosed by the faces (fan-triangulated), about the area centroid of the surface (for
//! a closed mesh the reference point does not matter). Serial sum in face order: deterministic.
double mesh_signed_volume(const Mesh& mesh) {
  Vec3 c = Vec3::Zero();
  double area = 0.0;
  auto fan = [&](auto&& f) {
    for_each_fan_triangle(
        mesh, [&](const P3& a, const P3& b, const P3& d) { f(to_vec3(a), to_vec3(b), to_vec3(d)); });
  };
  fan([&](const Vec3& a, const Vec3& b, const Vec3& d) {
    const double w = 0.5 * (b - a).cross(d - a).norm();
    area += w;
    c += w * (a + b + d) / 3.0;
  });
  if (area > 0) c /= area;
  double v6 = 0.0;
  fan([&](const Vec3& a, const Vec3& b, const Vec3& d) { v6 += (a - c).dot((b - c).cross(d - c)); });
  return v6 / 6.0;
}

}  // namespace

std::int64_t self_intersection_pair_budget(std::int64_t faces) {
  return 32 * faces + 1000000;
}

// -------------------------------------------------------------------------------------------------------------
struct VoxelClassifier::Impl {
  Grid grid;
  InsideOptions options;
  InsideMethod method = InsideMethod::Exact;
  std::string reason;
  double signed_volume = 0.0;
  bool inverted = false;
  double winding_sign = 1.0;  // −1 for an inverted mesh
  // Exact: triangles in index coordinates and the crossings of every row (i, j) of the mesh's index box.
  std::vector<P3> uvert;  // vertices in continuous index coordinates (Exact)
  std::array<P3, 3> utri(std::size_t t) const {
    return {uvert[tris[t][0]], uvert[tris[t][1]], uvert[tris[t][2]]};
  }
  std::int64_t i0 = 0, j0 = 0, ni = 0, nj = 0;
  std::vector<std::uint32_t> row_begin;  // CSR, size ni·nj + 1
  std::vector<Crossing> crossings;
  std::vector<double> row_err;  // max err per row
  // Triangles parallel to the rays (zero projected area): never crossed, but a voxel centre can lie on
  // them; per row, the ones whose projection (a segment) contains the row, with their depth range.
  struct Vertical {
    double zlo, zhi;
    std::uint32_t tri;
  };
  std::vector<std::uint32_t> vrow_begin;
  std::vector<Vertical> verticals;
  // Winding: the tree is built on first use (always for the Winding method).
  mutable std::vector<Vec3> wvert;
  std::vector<std::array<std::uint32_t, 3>> tris;
  mutable std::once_flag tree_once;
  mutable WindingTree tree;
  const WindingTree& winding_tree() const {
    std::call_once(tree_once, [this] {
      if (wvert.empty()) {  // Exact mode: back from index coordinates (rounding is harmless for w)
        wvert.resize(uvert.size());
        for (std::size_t v = 0; v < uvert.size(); ++v)
          wvert[v] = grid.to_world(Vec3(uvert[v].x(), uvert[v].y(), uvert[v].z()));
      }
      std::vector<std::array<Vec3, 3>> t(tris.size());
      for (std::size_t f = 0; f < tris.size(); ++f)
        t[f] = {wvert[tris[f][0]], wvert[tris[f][1]], wvert[tris[f][2]]};
      tree.build(std::move(t), options.winding_accuracy);
    });
    return tree;
  }

  void build_exact();
  template <class Emit>
  void walk_row(std::int64_t i, std::int64_t j, std::int64_t k0, std::int64_t k1,
                std::vector<std::int64_t>& events, Emit&& emit) const;
  VoxelSide side_exact(std::int64_t i, std::int64_t j, std::int64_t k) const;
};

void VoxelClassifier::Impl::build_exact() {
  double lo[2] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
  double hi[2] = {-lo[0], -lo[1]};
  for (const auto& p : uvert)
    for (int d = 0; d < 2; ++d) {
      lo[d] = std::min(lo[d], p[d]);
      hi[d] = std::max(hi[d], p[d]);
    }
  // The vertices passed the index guard (constructor): these conversions are within ±2^40.
  i0 = ceil_index(lo[0]);
  j0 = ceil_index(lo[1]);
  ni = std::max<std::int64_t>(0, floor_index(hi[0]) - i0 + 1);
  nj = std::max<std::int64_t>(0, floor_index(hi[1]) - j0 + 1);
  if (double(ni) * double(nj) > 4e8)
    throw InvalidInput("mesh spans too many voxel rows for the exact classifier");
  const std::size_t nrows = std::size_t(ni * nj);

  // One pass over the lattice points (i, j) under every triangle's projection, in triangle order
  // (deterministic). A point strictly inside the projection, or on its boundary and claimed by the
  // symbolic perturbation, is a crossing; a point on the boundary of the projection (or on the segment of a
  // triangle parallel to the rays) is also a "touch": the voxel centre might lie on that triangle.
  // Blocks of triangles in parallel, each into its own lists, concatenated in block order.
  constexpr std::size_t kBlock = 4096;
  const std::size_t nblocks = (tris.size() + kBlock - 1) / kBlock;
  std::vector<std::vector<std::pair<std::uint32_t, Crossing>>> cross_blocks(nblocks);  // (row, crossing)
  std::vector<std::vector<std::pair<std::uint32_t, Vertical>>> touch_blocks(nblocks);
  tbb::parallel_for(std::size_t(0), nblocks, [&](std::size_t blk) {
    auto& cross = cross_blocks[blk];
    auto& touch = touch_blocks[blk];
    const std::uint32_t t_end = std::uint32_t(std::min(tris.size(), (blk + 1) * kBlock));
    for (std::uint32_t t = std::uint32_t(blk * kBlock); t < t_end; ++t) {
      const P3& u0 = uvert[tris[t][0]];
      const P3& u1 = uvert[tris[t][1]];
      const P3& u2 = uvert[tris[t][2]];
      // Most triangles hold no lattice point of the (i, j) plane: rejected on their box alone.
      const std::int64_t ia = std::max<std::int64_t>(i0, ceil_index(std::min({u0.x(), u1.x(), u2.x()})));
      const std::int64_t ib =
          std::min<std::int64_t>(i0 + ni - 1, floor_index(std::max({u0.x(), u1.x(), u2.x()})));
      if (ia > ib) continue;
      const std::int64_t ja = std::max<std::int64_t>(j0, ceil_index(std::min({u0.y(), u1.y(), u2.y()})));
      const std::int64_t jb =
          std::min<std::int64_t>(j0 + nj - 1, floor_index(std::max({u0.y(), u1.y(), u2.y()})));
      if (ja > jb) continue;
      const P2 a(u0.x(), u0.y()), b(u1.x(), u1.y()), c(u2.x(), u2.y());
      const auto sigma = CGAL::orientation(a, b, c);
      const double zlo = std::min({u0.z(), u1.z(), u2.z()}), zhi = std::max({u0.z(), u1.z(), u2.z()});
      const Vec3 p0(u0.x(), u0.y(), u0.z()), p1(u1.x(), u1.y(), u1.z()), p2(u2.x(), u2.y(), u2.z());
      const Vec3 n = (p1 - p0).cross(p2 - p0);
      const double span = (p1 - p0).cwiseAbs().maxCoeff() + (p2 - p0).cwiseAbs().maxCoeff();
      const double amp = n.norm() / std::abs(n[2]);  // 1/|cos| of the normal's angle to the rays
      // A touch only matters to voxel centres (integer k) within its depth range: others are not kept.
      auto touches_centre = [](double lo, double hi) { return ceil_index(lo) <= floor_index(hi); };
      for (std::int64_t j = ja; j <= jb; ++j)
        for (std::int64_t i = ia; i <= ib; ++i) {
          const P2 q(static_cast<double>(i), static_cast<double>(j));
          const auto o0 = orient2(a, b, q), o1 = orient2(b, c, q), o2 = orient2(c, a, q);
          const std::uint32_t row = std::uint32_t((i - i0) + ni * (j - j0));
          if (sigma == CGAL::COLLINEAR) {  // parallel to the rays: never crossed, maybe touched
            if (o0 == CGAL::COLLINEAR && o1 == CGAL::COLLINEAR && o2 == CGAL::COLLINEAR &&
                touches_centre(zlo, zhi))
              touch.push_back({row, Vertical{zlo, zhi, t}});
            continue;
          }
          const bool on_edge = o0 == CGAL::COLLINEAR || o1 == CGAL::COLLINEAR || o2 == CGAL::COLLINEAR;
          const auto ok = [&](CGAL::Orientation o) { return o == CGAL::COLLINEAR || o == sigma; };
          if (!(ok(o0) && ok(o1) && ok(o2))) continue;  // outside the closed projection
          const double dx = double(i) - p0[0], dy = double(j) - p0[1];
          // Within the triangle's depth range (rounding of a nearly vertical triangle could leave it).
          const double z = std::clamp(p0[2] - (n[0] * dx + n[1] * dy) / n[2], zlo, zhi);
          // Generous bound on the rounding error of z (a few ulps of each term, amplified by 1/|n_k|).
          // (NaN or inf for a nearly vertical triangle: capped to its depth range, then every voxel centre in
          // that range is decided exactly.)
          double err = 1e-9 * (1.0 + std::abs(p0[2]) + span + std::abs(dx) + std::abs(dy)) * amp;
          if (!(err <= zhi - zlo + 1.0)) err = zhi - zlo + 1.0;
          if (on_edge) {
            // The row meets the closed triangle in one point, at depth z: only a voxel centre there can lie
            // on it.
            if (touches_centre(z - err, z + err)) touch.push_back({row, Vertical{z - err, z + err, t}});
            const int s = int(sigma);
            if (orient2d_sos(o0, a, b) != s || orient2d_sos(o1, b, c) != s || orient2d_sos(o2, c, a) != s)
              continue;
          }
          cross.push_back({row, Crossing{z, err, t, std::int8_t(int(sigma))}});
        }
    }
  });
  std::vector<std::pair<std::uint32_t, Crossing>> cross;
  std::vector<std::pair<std::uint32_t, Vertical>> touch;
  for (std::size_t b = 0; b < nblocks; ++b) {
    cross.insert(cross.end(), cross_blocks[b].begin(), cross_blocks[b].end());
    touch.insert(touch.end(), touch_blocks[b].begin(), touch_blocks[b].end());
  }
  // Counting sort into rows (stable: triangle order within a row), then each row by depth.
  auto to_csr = [nrows](auto& items, std::vector<std::uint32_t>& begin, auto& out) {
    begin.assign(nrows + 1, 0);
    for (const auto& it : items) ++begin[it.first + 1];
    for (std::size_t r = 1; r <= nrows; ++r) begin[r] += begin[r - 1];
    std::vector<std::uint32_t> fill(begin.begin(), begin.end() - 1);
    out.resize(items.size());
    for (const auto& it : items) out[fill[it.first]++] = it.second;
  };
  to_csr(cross, row_begin, crossings);
  to_csr(touch, vrow_begin, verticals);
  row_err.assign(nrows, 0.0);
  tbb::parallel_for(std::size_t(0), nrows, [&](std::size_t r) {
    auto b = crossings.begin() + row_begin[r], e = crossings.begin() + row_begin[r + 1];
    std::sort(b, e, [](const Crossing& x, const Crossing& y) {
      return x.z < y.z || (x.z == y.z && x.tri < y.tri);
    });
    double m = 0;
    for (auto it = b; it != e; ++it) m = std::max(m, it->err);
    row_err[r] = m;
  });
}

// Sides of the voxel centres k0 ≤ k < k1 of row (i, j), emitted in order as runs emit(k_begin, k_end,
// side). Between the "events" — voxels within the error bound of a crossing, or in the depth range of a
// touching triangle — the side is the parity of the crossings below; at events it is decided exactly.
template <class Emit>
void VoxelClassifier::Impl::walk_row(std::int64_t i, std::int64_t j, std::int64_t k0, std::int64_t k1,
                                     std::vector<std::int64_t>& events, Emit&& emit) const {
  if (i < i0 || j < j0 || i >= i0 + ni || j >= j0 + nj) {
    emit(k0, k1, VoxelSide::Outside);
    return;
  }
  const std::size_t r = std::size_t((i - i0) + ni * (j - j0));
  const Crossing* cb = crossings.data() + row_begin[r];
  const Crossing* ce = crossings.data() + row_begin[r + 1];
  events.clear();
  for (const Crossing* c = cb; c != ce; ++c)
    for (std::int64_t k = std::max(k0, ceil_index(c->z - c->err));
         k <= std::min(k1 - 1, floor_index(c->z + c->err)); ++k)
      events.push_back(k);
  for (std::uint32_t v = vrow_begin[r]; v < vrow_begin[r + 1]; ++v)
    for (std::int64_t k = std::max(k0, ceil_index(verticals[v].zlo));
         k <= std::min(k1 - 1, floor_index(verticals[v].zhi)); ++k)
      events.push_back(k);
  std::sort(events.begin(), events.end());
  events.erase(std::unique(events.begin(), events.end()), events.end());
  events.push_back(k1);  // sentinel
  const Crossing* c = cb;
  std::size_t below = 0;
  std::int64_t k = k0;
  for (const std::int64_t ev : events) {
    // Run [k, ev): no crossing is within its error bound of these voxels, so comparing depths suffices.
    while (k < ev) {
      while (c != ce && c->z < double(k)) {
        ++below;
        ++c;
      }
      std::int64_t stop = ev;
      if (c != ce) stop = std::min(stop, ceil_index(c->z));  // next crossing ends the run
      stop = std::max(stop, k + 1);
      emit(k, stop, (below & 1) ? VoxelSide::Inside : VoxelSide::Outside);
      k = stop;
    }
    if (ev == k1) break;
    emit(ev, ev + 1, side_exact(i, j, ev));
    k = ev + 1;
  }
}

VoxelSide VoxelClassifier::Impl::side_exact(std::int64_t i, std::int64_t j, std::int64_t k) const {
  if (i < i0 || j < j0 || i >= i0 + ni || j >= j0 + nj) return VoxelSide::Outside;
  const std::size_t r = std::size_t((i - i0) + ni * (j - j0));
  const Crossing* b = crossings.data() + row_begin[r];
  const Crossing* e = crossings.data() + row_begin[r + 1];
  const double kz = double(k), m = row_err[r];
  const P3 q(double(i), double(j), kz);
  for (std::uint32_t v = vrow_begin[r]; v < vrow_begin[r + 1]; ++v) {
    const Vertical& vt = verticals[v];
    if (kz < vt.zlo || kz > vt.zhi) continue;
    const auto u = utri(vt.tri);
    if (Kernel::Triangle_3(u[0], u[1], u[2]).has_on(q)) return VoxelSide::Boundary;
  }
  // Crossings with z < k − m are certainly below the voxel centre, those with z > k + m above it; the
  // ones in between are decided by the exact orientation of the centre against the triangle's plane.
  const Crossing* lo = std::lower_bound(b, e, kz - m, [](const Crossing& c, double v) { return c.z < v; });
  std::size_t below = std::size_t(lo - b);
  for (const Crossing* c = lo; c != e && c->z <= kz + m; ++c) {
    if (c->z + c->err < kz) {
      ++below;
      continue;
    }
    if (c->z - c->err > kz) continue;
    const auto u = utri(c->tri);
    const auto o = CGAL::orientation(u[0], u[1], u[2], q);
    if (o == CGAL::COPLANAR) return VoxelSide::Boundary;
    if (int(o) == c->sigma) ++below;  // q lies on the side the normal points to: the crossing is below q
  }
  return (below & 1) ? VoxelSide::Inside : VoxelSide::Outside;
}

// -------------------------------------------------------------------------------------------------------------
InsideMethod parse_inside_method(const std::string& s) {
  if (s == "none") throw InvalidOption("unknown inside method 'none' (one of auto, exact or winding)");
  return parse_enum<InsideMethod>(s);
}

VoxelClassifier::VoxelClassifier(const Mesh& mesh, const Grid& grid, const InsideOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& im = *impl_;
  im.grid = grid;
  im.options = options;
  if (mesh.number_of_faces() == 0) throw InvalidInput("mesh has no faces");
  // The world → index guard (volume.h): every vertex must have finite coordinates and a continuous index
  // within ±kMaxIndex, so that no conversion below can overflow.
  for (auto v : mesh.vertices()) {
    const auto& p = mesh.point(v);
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.z()))
      throw InvalidInput("mesh vertex " + std::to_string(std::size_t(v)) + " has non-finite coordinates");
    if (!index_in_range(grid.to_index(Vec3(p.x(), p.y(), p.z()))))
      throw InvalidInput("mesh vertex " + std::to_string(std::size_t(v)) + " at " + point_text(p) +
                         " mm lies beyond the image's index range (more than 2^40 voxels away)");
  }
  // Counts over the faces and halfedges (integer sums: deterministic in parallel).
  const bool compact = !mesh.has_garbage();
  bool triangles = true;
  std::int64_t border = 0;
  if (compact) {
    const std::size_t nf = mesh.number_of_faces(), nh = mesh.number_of_halfedges();
    triangles = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, nf), true,
        [&](const tbb::blocked_range<std::size_t>& r, bool ok) {
          for (std::size_t f = r.begin(); f < r.end() && ok; ++f)
            ok = mesh.degree(FaceIndex(Mesh::size_type(f))) == 3;
          return ok;
        },
        [](bool a, bool b) { return a && b; });
    border = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, nh), std::int64_t(0),
        [&](const tbb::blocked_range<std::size_t>& r, std::int64_t n) {
          for (std::size_t h = r.begin(); h < r.end(); ++h)
            n += mesh.is_border(HalfedgeIndex(Mesh::size_type(h)));
          return n;
        },
        std::plus<std::int64_t>());
  } else {
    for (auto f : mesh.faces()) triangles &= mesh.degree(f) == 3;
    for (auto h : mesh.halfedges()) border += mesh.is_border(h);
  }
  if (!(options.winding_accuracy >= 1.0)) throw InvalidInput("winding accuracy β must be ≥ 1");

  // Decide the method.
  if (options.method == InsideMethod::Exact) {
    if (!triangles) throw TopologyError("exact inside test needs a triangle mesh");
    if (border > 0)
      throw TopologyError("exact inside test needs a closed mesh: " + std::to_string(border) +
                          " border edges (use --inside winding or auto)");
    im.method = InsideMethod::Exact;
    im.reason = "requested";
  } else if (options.method == InsideMethod::None) {
    throw InvalidInput("inside method 'none' cannot classify voxels");
  } else if (options.method == InsideMethod::Winding) {
    im.method = InsideMethod::Winding;
    im.reason = "requested";
  } else {
    std::vector<HalfedgeIndex> nm;
    CGAL::Polygon_mesh_processing::non_manifold_vertices(mesh, std::back_inserter(nm));
    const std::int64_t pairs = shared_vertex_pairs(mesh);
    const std::int64_t budget = self_intersection_pair_budget(std::int64_t(mesh.number_of_faces()));
    if (!triangles) {
      im.method = InsideMethod::Winding;
      im.reason = "not a triangle mesh";
    } else if (border > 0) {
      im.method = InsideMethod::Winding;
      im.reason = "open mesh: " + std::to_string(border) + " border edges";
    } else if (!nm.empty()) {
      im.method = InsideMethod::Winding;
      im.reason = std::to_string(nm.size()) + " non-manifold vertices";
    } else if (options.check_self_intersections && pairs > budget) {
      // CGAL's test compares every pair of faces sharing a vertex: quadratic in the valence (a vertex of
      // valence 20 000 took 51 s). Winding numbers need no such test.
      im.method = InsideMethod::Winding;
      im.reason = "self-intersections not tested (" + std::to_string(pairs) +
                  " pairs of faces share a vertex, over the budget of " + std::to_string(budget) +
                  "; maximum valence " + std::to_string(max_valence(mesh)) + ")";
    } else if (options.check_self_intersections &&
               CGAL::Polygon_mesh_processing::does_self_intersect<CGAL::Parallel_if_available_tag>(mesh)) {
      im.method = InsideMethod::Winding;
      im.reason = "self-intersecting mesh";
    } else {
      im.method = InsideMethod::Exact;
      im.reason = options.check_self_intersections ? "closed 2-manifold, no self-intersections"
                                                   : "closed 2-manifold (self-intersections not checked)";
    }
  }

  // Vertices (world mm for Winding, index coordinates for Exact, each transformed once) and triangles as
  // vertex triples (polygons fan-triangulated).
  const std::size_t nv = mesh.num_vertices();
  auto world = [&](std::size_t v) {
    const auto& p = mesh.point(VertexIndex(Mesh::size_type(v)));
    return Vec3(p.x(), p.y(), p.z());
  };
  if (im.method == InsideMethod::Exact) {
    im.uvert.resize(nv);
    tbb::parallel_for(std::size_t(0), nv, [&](std::size_t v) {
      const Vec3 x = grid.to_index(world(v));
      im.uvert[v] = P3(x[0], x[1], x[2]);
    });
  } else {
    im.wvert.resize(nv);
    for (std::size_t v = 0; v < nv; ++v) im.wvert[v] = world(v);
  }
  if (compact && triangles) {
    im.tris.resize(mesh.number_of_faces());
    tbb::parallel_for(std::size_t(0), im.tris.size(), [&](std::size_t f) {
      const HalfedgeIndex h = mesh.halfedge(FaceIndex(Mesh::size_type(f)));
      im.tris[f] = {std::uint32_t(mesh.source(h)), std::uint32_t(mesh.target(h)),
                    std::uint32_t(mesh.target(mesh.next(h)))};
    });
  } else {
    im.tris.reserve(mesh.number_of_faces());
    for (auto f : mesh.faces()) {
      const HalfedgeIndex h0 = mesh.halfedge(f);
      const auto a = std::uint32_t(mesh.source(h0));
      for (HalfedgeIndex h = h0; mesh.next(h) != mesh.prev(h0); h = mesh.next(h))
        im.tris.push_back({a, std::uint32_t(mesh.target(h)), std::uint32_t(mesh.target(mesh.next(h)))});
    }
  }
  // Orientation: a mesh whose faces point inward has w = −1 inside. Its signed volume (closed: the enclosed
  // volume; open: about the surface's area centroid) is negative; the winding numbers are then negated. The
  // ray parity of Exact does not depend on the orientation.
  im.signed_volume = mesh_signed_volume(mesh);
  im.inverted = im.signed_volume < 0;
  if (im.inverted) {
    im.winding_sign = -1.0;
    im.reason += "; inverted mesh (faces point inward, signed volume " + short_number(im.signed_volume) +
                 " mm^3): " +
                 (im.method == InsideMethod::Exact ? std::string("the parity test does not depend on it")
                                                   : std::string("winding numbers negated"));
  }
  if (im.method == InsideMethod::Exact) im.build_exact();
  if (im.method == InsideMethod::Winding) im.winding_tree();
}

VoxelClassifier::~VoxelClassifier() = default;
VoxelClassifier::VoxelClassifier(VoxelClassifier&&) noexcept = default;
VoxelClassifier& VoxelClassifier::operator=(VoxelClassifier&&) noexcept = default;

VoxelSide VoxelClassifier::side(std::int64_t i, std::int64_t j, std::int64_t k) const {
  if (impl_->method == InsideMethod::Exact) return impl_->side_exact(i, j, k);
  return winding_number(i, j, k) >= impl_->options.winding_threshold ? VoxelSide::Inside : VoxelSide::Outside;
}

double VoxelClassifier::winding_number(std::int64_t i, std::int64_t j, std::int64_t k) const {
  return impl_->winding_sign * impl_->winding_tree().winding(impl_->grid.to_world(i, j, k));
}

Volume<std::uint8_t> VoxelClassifier::classify_box(const Index3& lo, const Index3& hi) const {
  Volume<std::uint8_t> out(Grid(impl_->grid).crop(lo, hi));
  const auto& n = out.grid.dims();
  if (impl_->method != InsideMethod::Exact) {
    tbb::parallel_for(std::int64_t(0), n[2], [&](std::int64_t k) {
      for (std::int64_t j = 0; j < n[1]; ++j)
        for (std::int64_t i = 0; i < n[0]; ++i)
          out.at(i, j, k) = std::uint8_t(side(lo[0] + i, lo[1] + j, lo[2] + k));
    });
    return out;
  }
  // Exact: walk each row (i, j) along k once, O(voxels + crossings).
  tbb::parallel_for(std::int64_t(0), n[1], [&](std::int64_t jj) {
    std::vector<std::int64_t> events;
    for (std::int64_t ii = 0; ii < n[0]; ++ii)
      impl_->walk_row(lo[0] + ii, lo[1] + jj, lo[2], hi[2], events,
                      [&](std::int64_t ka, std::int64_t kb, VoxelSide s) {
                        for (std::int64_t k = ka; k < kb; ++k) out.at(ii, jj, k - lo[2]) = std::uint8_t(s);
                      });
  });
  return out;
}

void VoxelClassifier::classify_rows(const Index3& lo, const Index3& hi, std::uint8_t* out) const {
  const std::int64_t n0 = hi[0] - lo[0], n1 = hi[1] - lo[1], n2 = hi[2] - lo[2];
  tbb::parallel_for(std::int64_t(0), n1, [&](std::int64_t jj) {
    std::vector<std::int64_t> events;
    for (std::int64_t ii = 0; ii < n0; ++ii) {
      std::uint8_t* row = out + (ii + n0 * jj) * n2 - lo[2];
      if (impl_->method == InsideMethod::Exact) {
        impl_->walk_row(lo[0] + ii, lo[1] + jj, lo[2], hi[2], events,
                        [&](std::int64_t ka, std::int64_t kb, VoxelSide s) {
                          std::fill(row + ka, row + kb, std::uint8_t(s));
                        });
      } else {
        for (std::int64_t k = lo[2]; k < hi[2]; ++k) row[k] = std::uint8_t(side(lo[0] + ii, lo[1] + jj, k));
      }
    }
  });
}

InsideMethod VoxelClassifier::method() const {
  return impl_->method;
}
bool VoxelClassifier::inverted() const {
  return impl_->inverted;
}
double VoxelClassifier::signed_volume_mm3() const {
  return impl_->signed_volume;
}
const std::string& VoxelClassifier::reason() const {
  return impl_->reason;
}

// -------------------------------------------------------------------------------------------------------------
struct SurfaceDistance::Impl {
  using Triangle = Kernel::Triangle_3;
  using Primitive = CGAL::AABB_triangle_primitive<Kernel, std::vector<Triangle>::const_iterator>;
  using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;
  std::vector<Triangle> triangles;
  Tree tree;
};

SurfaceDistance::SurfaceDistance(const Mesh& mesh) : impl_(std::make_unique<Impl>()) {
  for_each_fan_triangle(
      mesh, [&](const P3& a, const P3& b, const P3& c) { impl_->triangles.emplace_back(a, b, c); });
  if (impl_->triangles.empty()) throw InvalidInput("surface distance: the mesh has no faces");
  impl_->tree.insert(impl_->triangles.cbegin(), impl_->triangles.cend());
  impl_->tree.build();
  impl_->tree.accelerate_distance_queries();
  (void)impl_->tree.squared_distance(impl_->triangles.front().vertex(0));  // builds the search tree now
}

SurfaceDistance::~SurfaceDistance() = default;

double SurfaceDistance::operator()(const Vec3& p) const {
  return std::sqrt(CGAL::to_double(impl_->tree.squared_distance(P3(p[0], p[1], p[2]))));
}

// -------------------------------------------------------------------------------------------------------------
struct PointWinding::Impl {
  WindingTree tree;
};

PointWinding::PointWinding(const Mesh& mesh, double accuracy) : impl_(std::make_unique<Impl>()) {
  if (!(accuracy >= 1.0)) throw InvalidOption("winding accuracy β must be ≥ 1", "winding_accuracy");
  std::vector<std::array<Vec3, 3>> tris;
  for_each_fan_triangle(mesh, [&](const P3& a, const P3& b, const P3& c) {
    tris.push_back({to_vec3(a), to_vec3(b), to_vec3(c)});
  });
  if (tris.empty()) throw InvalidInput("winding number: the mesh has no faces");
  for (const auto& t : tris)
    for (const Vec3& p : t)
      if (!p.allFinite()) throw InvalidInput("winding number: the mesh has a non-finite vertex");
  impl_->tree.build(std::move(tris), accuracy);
}

PointWinding::~PointWinding() = default;

double PointWinding::operator()(const Vec3& p) const {
  return impl_->tree.winding(p);
}

// -------------------------------------------------------------------------------------------------------------
struct PointSide::Impl {
  explicit Impl(const Mesh& m) : side(m) {}
  CGAL::Side_of_triangle_mesh<Mesh, Kernel> side;
};

PointSide::PointSide(const Mesh& mesh) {
  std::int64_t border = 0;
  for (auto h : mesh.halfedges()) border += mesh.is_border(h);
  if (border > 0)
    throw TopologyError("point side test needs a closed mesh: " + std::to_string(border) + " border edges");
  impl_ = std::make_unique<Impl>(mesh);
}

PointSide::~PointSide() = default;

VoxelSide PointSide::operator()(const Vec3& p) const {
  switch (impl_->side(P3(p[0], p[1], p[2]))) {
    case CGAL::ON_BOUNDED_SIDE:
      return VoxelSide::Inside;
    case CGAL::ON_BOUNDARY:
      return VoxelSide::Boundary;
    default:
      return VoxelSide::Outside;
  }
}

}  // namespace osteomap

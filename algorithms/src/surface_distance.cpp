#include "osteomap/algorithms/surface_distance.h"

// The kernel first: CGAL 5.5's distance.h calls CGAL::midpoint(Point_3, Point_3) without declaring it.
// clang-format off
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
// clang-format on
#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Polygon_mesh_processing/distance.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Search_traits_adapter.h>
#include <CGAL/Side_of_triangle_mesh.h>
#include <CGAL/property_map.h>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <memory>
#include <optional>
#include <utility>

#include "internal/loops.h"
#include "internal/surface_arrays.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"

namespace osteomap {

using internal::ClosestHint;
using internal::FaceTree;
using internal::SurfaceArrays;
using internal::to_point;
using internal::to_vec;

namespace {

using internal::for_each_index;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Exact nearest vertex (CGAL kd-tree over the vertex positions, compact indices).
class NearestVertex {
  using PointMap = CGAL::Pointer_property_map<Point3>::type;
  using Base = CGAL::Search_traits_3<Kernel>;
  using Traits = CGAL::Search_traits_adapter<std::size_t, PointMap, Base>;
  using Search = CGAL::Orthogonal_k_neighbor_search<Traits>;
  using Tree = Search::Tree;

 public:
  explicit NearestVertex(const std::vector<Vec3>& pts) : pts_(pts.size()) {
    for (std::size_t i = 0; i < pts.size(); ++i) pts_[i] = to_point(pts[i]);
    pm_ = CGAL::make_property_map(pts_);
    tree_ = std::make_unique<Tree>(boost::counting_iterator<std::size_t>(0),
                                   boost::counting_iterator<std::size_t>(pts_.size()), Tree::Splitter(),
                                   Traits(pm_));
    tree_->build();  // before any concurrent query
  }
  NearestVertex(const NearestVertex&) = delete;  // the tree points into pts_
  NearestVertex& operator=(const NearestVertex&) = delete;
  //! Compact index of the vertex nearest to q (exact search).
  std::size_t operator()(const Vec3& q) const {
    Search s(*tree_, to_point(q), 1, 0.0, true, Search::Distance(pm_));
    return s.begin()->first;
  }

 private:
  std::vector<Point3> pts_;
  PointMap pm_;
  std::unique_ptr<Tree> tree_;
};

std::unique_ptr<FaceTree> make_tree(const Mesh& m) {
  auto t = std::make_unique<FaceTree>(m.faces().begin(), m.faces().end(), m);
  t->build();
  t->accelerate_distance_queries();
  return t;
}

// Angle-weighted vertex normals (compact indices), Bærentzen & Aanæs 2005.
std::vector<Vec3> angle_weighted_normals(const SurfaceArrays& s) {
  std::vector<Vec3> n(s.point.size(), Vec3::Zero());
  for (std::size_t f = 0; f < s.tri.size(); ++f) {
    const Vec3& fn = s.face_normal[std::size_t(s.face[f])];
    if (fn.squaredNorm() == 0) continue;
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t i = s.tri[f][std::size_t(k)];
      const Vec3 e1 = s.point[s.tri[f][std::size_t((k + 1) % 3)]] - s.point[i];
      const Vec3 e2 = s.point[s.tri[f][std::size_t((k + 2) % 3)]] - s.point[i];
      const double angle = std::atan2(e1.cross(e2).norm(), e1.dot(e2));
      n[i] += angle * fn;
    }
  }
  for (auto& v : n) {
    const double l = v.norm();
    if (l > 0) v /= l;
  }
  return n;
}

// The pseudonormal at the closest point q of face f: face, edge or vertex feature by the barycentric
// coordinates of q (a coordinate below 1e-9 is zero).
Vec3 pseudonormal(const Mesh& m, const SurfaceArrays& s, const std::vector<Vec3>& vn, FaceIndex f,
                  const Vec3& q) {
  const HalfedgeIndex h0 = m.halfedge(f);
  const HalfedgeIndex hs[3] = {h0, m.next(h0), m.next(m.next(h0))};  // edges (a,b), (b,c), (c,a)
  const std::uint32_t ia = s.compact[std::size_t(m.source(h0))], ib = s.compact[std::size_t(m.target(h0))],
                      ic = s.compact[std::size_t(m.target(hs[1]))];
  const Vec3 &a = s.point[ia], &b = s.point[ib], &c = s.point[ic];
  const Vec3& fn = s.face_normal[std::size_t(f)];
  const Vec3 v0 = b - a, v1 = c - a, v2 = q - a;
  const double d00 = v0.dot(v0), d01 = v0.dot(v1), d11 = v1.dot(v1), d20 = v2.dot(v0), d21 = v2.dot(v1);
  const double den = d00 * d11 - d01 * d01;
  if (fn.squaredNorm() == 0 || !(den > 0)) {  // degenerate face: the nearest of its vertices
    const double da = (q - a).squaredNorm(), db = (q - b).squaredNorm(), dc = (q - c).squaredNorm();
    return vn[da <= db && da <= dc ? ia : (db <= dc ? ib : ic)];
  }
  const double lb = (d11 * d20 - d01 * d21) / den, lc = (d00 * d21 - d01 * d20) / den, la = 1.0 - lb - lc;
  constexpr double eps = 1e-9;
  const bool za = la <= eps, zb = lb <= eps, zc = lc <= eps;
  if (za + zb + zc >= 2) return vn[!za ? ia : (!zb ? ib : ic)];
  auto edge = [&](HalfedgeIndex h) {
    const HalfedgeIndex o = m.opposite(h);
    Vec3 n = fn;
    if (!m.is_border(o)) n += s.face_normal[std::size_t(m.face(o))];
    return n;
  };
  if (zc) return edge(hs[0]);  // on (a, b)
  if (za) return edge(hs[1]);  // on (b, c)
  if (zb) return edge(hs[2]);  // on (c, a)
  return fn;
}

OneSidedHausdorff one_sided_discrete(const SurfaceArrays& from, const std::vector<double>& d,
                                     const std::vector<Vec3>& to_pt) {
  OneSidedHausdorff h;
  std::size_t best = 0;
  for (std::size_t i = 1; i < d.size(); ++i)
    if (d[i] > d[best]) best = i;
  h.distance_mm = d[best];
  h.from_mm = from.point[best];
  h.to_mm = to_pt[best];
  h.from_vertex = std::int64_t(std::size_t(from.vertex[best]));
  return h;
}

OneSidedHausdorff one_sided(const Mesh& from_mesh, const SurfaceArrays& from, const Mesh& to_mesh,
                            const SurfaceArrays& to, const HausdorffOptions& o) {
  const std::size_t n = from.point.size();
  std::vector<double> d(n);
  std::vector<Vec3> q(n);
  if (o.method == HausdorffMethod::VertexToVertex) {
    const NearestVertex nn(to.point);
    for_each_index(n, o.parallel, [&](std::size_t i) {
      q[i] = to.point[nn(from.point[i])];
      d[i] = (from.point[i] - q[i]).norm();
    });
    return one_sided_discrete(from, d, q);
  }
  if (o.method == HausdorffMethod::VertexToSurface) {
    const auto tree = make_tree(to_mesh);
    for_each_index(n, o.parallel, [&](std::size_t i) {
      q[i] = to_vec(tree->closest_point(to_point(from.point[i])));
      d[i] = (from.point[i] - q[i]).norm();
    });
    return one_sided_discrete(from, d, q);
  }
  // Bounded error (CGAL): the value and the face of `from` where it is attained.
  std::vector<std::pair<FaceIndex, FaceIndex>> faces;
  namespace PMP = CGAL::Polygon_mesh_processing;
  OneSidedHausdorff h;
  h.distance_mm = PMP::bounded_error_Hausdorff_distance<CGAL::Sequential_tag>(
      from_mesh, to_mesh, o.error_bound_mm, CGAL::parameters::output_iterator(std::back_inserter(faces)));
  h.to_mm = Vec3::Constant(kNaN);
  h.from_mm = Vec3::Constant(kNaN);
  if (!faces.empty() && faces.front().first != Mesh::null_face()) {
    const HalfedgeIndex e = from_mesh.halfedge(faces.front().first);
    h.from_mm = (to_vec(from_mesh.point(from_mesh.source(e))) + to_vec(from_mesh.point(from_mesh.target(e))) +
                 to_vec(from_mesh.point(from_mesh.target(from_mesh.next(e))))) /
                3.0;
  }
  return h;
}

}  // namespace

// --- Hausdorff
// -----------------------------------------------------------------------------------------------
HausdorffResult hausdorff_distance(const Mesh& a, const Mesh& b, const HausdorffOptions& o) {
  if (o.method == HausdorffMethod::BoundedError && !(o.error_bound_mm > 0))
    throw InvalidInput("hausdorff_distance: error bound must be > 0 mm");
  const SurfaceArrays sa = internal::make_surface_arrays(a, "hausdorff_distance: mesh a");
  const SurfaceArrays sb = internal::make_surface_arrays(b, "hausdorff_distance: mesh b");
  HausdorffResult r;
  r.method = o.method;
  r.a_to_b = one_sided(a, sa, b, sb, o);
  r.b_to_a = one_sided(b, sb, a, sa, o);
  r.symmetric_mm = std::max(r.a_to_b.distance_mm, r.b_to_a.distance_mm);
  return r;
}

// --- signed distance
// -----------------------------------------------------------------------------------------
SurfaceDistanceResult surface_distance(Mesh& followup, const Mesh& baseline,
                                       const SurfaceDistanceOptions& o) {
  const SurfaceArrays fu = internal::make_surface_arrays(followup, "surface_distance: follow-up mesh");
  const SurfaceArrays bl = internal::make_surface_arrays(baseline, "surface_distance: baseline mesh");
  SurfaceDistanceResult res;
  res.vertices = std::int64_t(fu.point.size());
  switch (o.sign) {
    case SignMethod::Auto:
      if (bl.border_edges == 0) {
        res.sign_used = SignMethod::InsideTest;
        res.sign_reason = "closed baseline";
      } else {
        res.sign_used = SignMethod::PseudoNormal;
        res.sign_reason = "open baseline: " + std::to_string(bl.border_edges) + " border edges";
      }
      break;
    case SignMethod::InsideTest:
      if (bl.border_edges > 0)
        throw TopologyError("surface_distance: inside test needs a closed baseline: " +
                            std::to_string(bl.border_edges) + " border edges (use the pseudonormal sign)");
      res.sign_used = SignMethod::InsideTest;
      res.sign_reason = "requested";
      break;
    default:
      res.sign_used = o.sign;
      res.sign_reason = "requested";
  }

  std::unique_ptr<FaceTree> tree;
  if (o.method == DistanceMethod::PointToSurface || res.sign_used == SignMethod::InsideTest)
    tree = make_tree(baseline);
  std::optional<NearestVertex> nearest;
  if (o.method == DistanceMethod::VertexToVertex) nearest.emplace(bl.point);
  std::vector<Vec3> vn;
  if (res.sign_used == SignMethod::PseudoNormal) vn = angle_weighted_normals(bl);
  using Side = CGAL::Side_of_triangle_mesh<Mesh, Kernel, CGAL::Default, FaceTree>;
  std::optional<Side> side;
  if (res.sign_used == SignMethod::InsideTest) side.emplace(*tree);

  const std::size_t n = fu.point.size();
  std::vector<double> d(n);
  for_each_index(n, o.parallel, [&](std::size_t i) {
    const Vec3& p = fu.point[i];
    Vec3 q;
    FaceIndex f;
    std::size_t nv = 0;
    if (o.method == DistanceMethod::PointToSurface) {
      const ClosestHint c = tree->closest_point_and_primitive(to_point(p));
      q = to_vec(c.first);
      f = c.second;
    } else {
      nv = (*nearest)(p);
      q = bl.point[nv];
    }
    const double dist = (p - q).norm();
    double sign = 1.0;
    if (res.sign_used == SignMethod::InsideTest) {
      sign = (*side)(to_point(p)) == CGAL::ON_BOUNDED_SIDE ? -1.0 : 1.0;
    } else if (res.sign_used == SignMethod::PseudoNormal) {
      const Vec3 nrm =
          o.method == DistanceMethod::PointToSurface ? pseudonormal(baseline, bl, vn, f, q) : vn[nv];
      sign = (p - q).dot(nrm) < 0 ? -1.0 : 1.0;
    }
    d[i] = sign * dist;
  });

  auto map = followup.add_property_map<VertexIndex, float>(prop::dist_followup_mm, 0.0f).first;
  res.min_mm = std::numeric_limits<double>::infinity();
  res.max_mm = -res.min_mm;
  double s = 0.0, sa = 0.0, s2 = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    map[fu.vertex[i]] = float(d[i]);
    res.min_mm = std::min(res.min_mm, d[i]);
    res.max_mm = std::max(res.max_mm, d[i]);
    s += d[i];
    sa += std::abs(d[i]);
    s2 += d[i] * d[i];
    res.inside_vertices += d[i] < 0;
    if (res.hausdorff_vertex < 0 || std::abs(d[i]) > res.hausdorff_mm) {
      res.hausdorff_mm = std::abs(d[i]);
      res.hausdorff_vertex = std::int64_t(std::size_t(fu.vertex[i]));
    }
  }
  res.mean_mm = s / double(n);
  res.mean_abs_mm = sa / double(n);
  res.rms_mm = std::sqrt(s2 / double(n));
  return res;
}

// --- normalisation
// -------------------------------------------------------------------------------------------
NormaliseResult normalise_distances(Mesh& mesh, const NormaliseOptions& o) {
  if (mesh.number_of_vertices() == 0) throw InvalidInput("normalise_distances: mesh has no vertices");
  if (o.method == NormaliseMethod::FixedCap && !(o.cap_mm > 0))
    throw InvalidInput("normalise_distances: cap must be > 0 mm");
  const auto dm = mesh.property_map<VertexIndex, float>(prop::dist_followup_mm);
  if (!dm.second)
    throw InvalidInput(std::string("normalise_distances: mesh has no float property ") +
                       prop::dist_followup_mm + " (run surface_distance first)");
  std::vector<double> x;
  x.reserve(mesh.number_of_vertices());
  for (VertexIndex v : mesh.vertices()) {
    const double d = double(dm.first[v]);
    if (!std::isfinite(d))
      throw InvalidInput("normalise_distances: vertex " + std::to_string(std::size_t(v)) +
                         " has a non-finite distance");
    switch (o.quantity) {
      case NormaliseQuantity::Absolute:
        x.push_back(std::abs(d));
        break;
      case NormaliseQuantity::Loss:
        x.push_back(std::max(0.0, -d));
        break;
      case NormaliseQuantity::Gain:
        x.push_back(std::max(0.0, d));
        break;
      case NormaliseQuantity::Signed:
        x.push_back(d);
        break;
    }
  }
  NormaliseResult r;
  std::vector<double> g(x.size());
  if (o.method == NormaliseMethod::MinMax) {
    r.lo = *std::min_element(x.begin(), x.end());
    r.hi = *std::max_element(x.begin(), x.end());
    const double span = r.hi - r.lo;
    for (std::size_t i = 0; i < x.size(); ++i)
      g[i] = span > 0 ? std::clamp((x[i] - r.lo) / span, 0.0, 1.0) : 0.0;
  } else {
    const bool sgn = o.quantity == NormaliseQuantity::Signed;
    r.lo = sgn ? -o.cap_mm : 0.0;
    r.hi = o.cap_mm;
    for (std::size_t i = 0; i < x.size(); ++i) {
      const double u = sgn ? 0.5 * (x[i] / o.cap_mm + 1.0) : x[i] / o.cap_mm;
      r.clamped += u < 0.0 || u > 1.0;
      g[i] = std::clamp(u, 0.0, 1.0);
    }
  }
  auto gm = mesh.add_property_map<VertexIndex, float>(prop::geom_norm, 0.0f).first;
  std::size_t i = 0;
  for (VertexIndex v : mesh.vertices()) gm[v] = float(g[i++]);
  return r;
}

}  // namespace osteomap

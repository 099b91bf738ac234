#include "osteomap/algorithms/mesh_checks.h"

#include <CGAL/Polygon_mesh_processing/manifoldness.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Polygon_mesh_processing/shape_predicates.h>
#include <CGAL/tags.h>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <sstream>
#include <vector>

#include "internal/union_find.h"
#include "osteomap/algorithms/inside.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/volume.h"

namespace osteomap {

namespace PMP = CGAL::Polygon_mesh_processing;

std::string MeshCheckReport::describe() const {
  if (valid()) return self_intersections_checked ? "valid" : "valid (self-intersections not checked)";
  std::ostringstream s;
  const char* sep = "";
  auto item = [&](bool bad, const std::string& what) {
    if (!bad) return;
    s << sep << what;
    sep = ", ";
  };
  item(!triangle_mesh, "not a triangle mesh");
  item(border_edges > 0, std::to_string(border_edges) + " border edges");
  item(non_manifold_vertices > 0, std::to_string(non_manifold_vertices) + " non-manifold vertices");
  item(degenerate_faces > 0, std::to_string(degenerate_faces) + " degenerate faces");
  item(self_intersecting, "self-intersecting");
  item(!outward, "inward-oriented");
  return s.str();
}

MeshCheckReport check_mesh(const Mesh& mesh, const MeshCheckOptions& options) {
  MeshCheckReport r;
  for (auto h : mesh.halfedges())
    if (mesh.is_border(h)) ++r.border_edges;
  for (auto f : mesh.faces()) {
    if (mesh.degree(f) != 3) {
      r.triangle_mesh = false;
      continue;
    }
    if (PMP::is_degenerate_triangle_face(f, mesh)) ++r.degenerate_faces;
  }
  std::vector<HalfedgeIndex> nm;
  PMP::non_manifold_vertices(mesh, std::back_inserter(nm));
  r.non_manifold_vertices = std::int64_t(nm.size());
  if (options.self_intersections && r.triangle_mesh) {
    std::int64_t pairs = 0;
    for (auto v : mesh.vertices()) {
      if (mesh.halfedge(v) == Mesh::null_halfedge()) continue;
      const std::int64_t d = std::int64_t(CGAL::halfedges_around_target(mesh.halfedge(v), mesh).size());
      pairs += d * (d - 1) / 2;
    }
    if (pairs <= self_intersection_pair_budget(std::int64_t(mesh.number_of_faces()))) {
      r.self_intersecting = PMP::does_self_intersect<CGAL::Parallel_if_available_tag>(mesh);
      r.self_intersections_checked = true;
    }
  }
  if (r.closed() && r.triangle_mesh) {
    // Signed enclosed volume (divergence theorem), positive for outward faces.
    double v6 = 0.0;
    for (auto f : mesh.faces()) {
      auto h = mesh.halfedge(f);
      const auto& a = mesh.point(mesh.source(h));
      const auto& b = mesh.point(mesh.target(h));
      const auto& c = mesh.point(mesh.target(mesh.next(h)));
      v6 += CGAL::determinant(a - CGAL::ORIGIN, b - CGAL::ORIGIN, c - CGAL::ORIGIN);
    }
    r.outward = v6 > 0.0;
  }
  return r;
}

ComponentOrientation component_orientation(const Mesh& mesh) {
  ComponentOrientation r;
  const std::size_t nf = mesh.num_faces();
  if (nf == 0) return r;
  internal::UnionFind uf(nf);
  std::vector<char> border(nf, 0);
  for (auto h : mesh.halfedges()) {
    if (mesh.is_removed(h)) continue;
    const auto f = mesh.face(h);
    if (f == Mesh::null_face()) continue;
    const auto g = mesh.face(mesh.opposite(h));
    if (g == Mesh::null_face())
      border[std::size_t(f)] = 1;
    else
      uf.unite(std::size_t(f), std::size_t(g));
  }
  Vec3 c(0, 0, 0);
  std::size_t nv = 0;
  for (auto v : mesh.vertices()) {
    const auto& p = mesh.point(v);
    c += Vec3(p.x(), p.y(), p.z());
    ++nv;
  }
  if (nv) c /= double(nv);
  std::vector<double> vol(nf, 0.0);
  std::vector<std::int64_t> count(nf, 0);
  std::vector<char> open(nf, 0), used(nf, 0);
  for (auto f : mesh.faces()) {
    const auto h0 = mesh.halfedge(f);
    auto P = [&](VertexIndex v) -> Vec3 {
      const auto& p = mesh.point(v);
      return Vec3(p.x(), p.y(), p.z()) - c;
    };
    const Vec3 a = P(mesh.source(h0));
    double v6 = 0;
    for (auto h = mesh.next(h0); mesh.next(h) != h0; h = mesh.next(h))
      v6 += a.dot(P(mesh.source(h)).cross(P(mesh.target(h))));
    const std::size_t root = uf.find(std::size_t(f));
    vol[root] += v6 / 6.0;
    r.signed_volume_mm3 += v6 / 6.0;
    ++count[root];
    open[root] |= border[std::size_t(f)];
    used[root] = 1;
    ++r.faces;
  }
  for (std::size_t t = 0; t < nf; ++t) {
    if (!used[t]) continue;
    ++r.components;
    if (open[t]) continue;
    ++r.closed;
    r.largest_volume_mm3 = std::max(r.largest_volume_mm3, std::abs(vol[t]));
    if (vol[t] < 0) {
      ++r.inward;
      r.inward_faces += count[t];
    }
  }
  return r;
}

}  // namespace osteomap

#pragma once
// Shared by register_rigid.cpp and surface_distance.cpp (CGAL: include from .cpp files only): a triangle
// mesh checked at entry and copied into compact arrays, and the AABB tree type over its faces.
#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "internal/mesh_measures.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/volume.h"

namespace osteomap::internal {

using FacePrimitive = CGAL::AABB_face_graph_triangle_primitive<Mesh>;
using FaceTraits = CGAL::AABB_traits<Kernel, FacePrimitive>;
using FaceTree = CGAL::AABB_tree<FaceTraits>;
using ClosestHint = FaceTree::Point_and_primitive_id;  // (closest point, face)

inline Vec3 to_vec(const Point3& p) {
  return Vec3(p.x(), p.y(), p.z());
}
inline Point3 to_point(const Vec3& v) {
  return Point3(v[0], v[1], v[2]);
}

//! A triangle mesh as compact arrays (vertices in mesh.vertices() order, faces in mesh.faces() order).
struct SurfaceArrays {
  std::vector<VertexIndex> vertex;     // compact i → vertex descriptor
  std::vector<Vec3> point;             // compact i → position (mm)
  std::vector<double> vertex_area;     // compact i → one third of the incident face areas (mm²)
  std::vector<std::uint32_t> compact;  // std::size_t(vertex descriptor) → compact i
  std::vector<Vec3> face_normal;       // std::size_t(face descriptor) → unit normal (0: degenerate)
  std::vector<Triangle> tri;           // faces as compact vertex triples, FirstCorner::Source
  std::vector<FaceIndex> face;         // compact face → descriptor
  double area_mm2 = 0.0;
  std::int64_t border_edges = 0;
};

//! Checks the mesh (vertices, faces when need_faces, triangles, finite coordinates) and fills the arrays.
//! Messages start with `what` ("register_rigid: moving mesh").
//! \throw InvalidInput
inline SurfaceArrays make_surface_arrays(const Mesh& m, const std::string& what, bool need_faces = true) {
  SurfaceArrays s;
  if (m.number_of_vertices() == 0) throw InvalidInput(what + ": mesh has no vertices");
  if (need_faces && m.number_of_faces() == 0) throw InvalidInput(what + ": mesh has no faces");
  s.compact.assign(m.num_vertices(), std::uint32_t(-1));
  s.vertex.reserve(m.number_of_vertices());
  s.point.reserve(m.number_of_vertices());
  for (VertexIndex v : m.vertices()) {
    const Point3& p = m.point(v);
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.z()))
      throw InvalidInput(what + ": vertex " + std::to_string(std::size_t(v)) + " has non-finite coordinates");
    s.compact[std::size_t(v)] = std::uint32_t(s.vertex.size());
    s.vertex.push_back(v);
    s.point.push_back(to_vec(p));
  }
  s.vertex_area.assign(s.vertex.size(), 0.0);
  s.face_normal.assign(m.num_faces(), Vec3::Zero());
  s.tri.reserve(m.number_of_faces());
  s.face.reserve(m.number_of_faces());
  for (FaceIndex f : m.faces()) {
    const std::array<VertexIndex, 3> v = face_triangle(m, f, FirstCorner::Source, what);
    const Triangle t{s.compact[std::size_t(v[0])], s.compact[std::size_t(v[1])],
                     s.compact[std::size_t(v[2])]};
    const Vec3 n = (s.point[t[1]] - s.point[t[0]]).cross(s.point[t[2]] - s.point[t[0]]);
    const double a = triangle_area(s.point[t[0]], s.point[t[1]], s.point[t[2]]);  // ½|n|
    if (a > 0.0) s.face_normal[std::size_t(f)] = n / (2.0 * a);
    s.tri.push_back(t);
    s.face.push_back(f);
  }
  s.area_mm2 = add_vertex_areas(s.point, s.tri, s.vertex_area);
  for (HalfedgeIndex h : m.halfedges()) s.border_edges += m.is_border(h);
  return s;
}

}  // namespace osteomap::internal

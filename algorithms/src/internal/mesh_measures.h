#pragma once
// Triangle areas, per-vertex areas and enclosed volumes: the one implementation of the algorithm sources
// (vertex_areas of functional_regions.h, the SurfaceArrays of register_rigid and surface_distance,
// surface_stats and the volume matching of extract_surfaces). Includes core/mesh.h (CGAL): include from
// .cpp files only.
//
// A face is taken as the vertex triple (a, b, c); which corner comes first moves the rounding of its area
// and volume terms (not their value), so each caller states it (FirstCorner) and keeps the order its
// results have always been computed in. With FirstCorner::Source, triangle_area is, to the last bit,
// CGAL::Polygon_mesh_processing::face_area (same products and sums: ½√s = √(s/4) exactly) and the sum over
// faces() is PMP::area; PMP::volume divides each tetrahedron by 6 and expands the determinant differently,
// so it differs from enclosed_volume by rounding (both checked in tests/algorithms/test_mesh_measures.cpp).
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/volume.h"

namespace osteomap::internal {

using Triangle = std::array<std::uint32_t, 3>;

//! First corner of a face's triple, h = halfedge(f): Target → (target(h), target(next(h)), source(h)),
//! the order of CGAL::vertices_around_face; Source → (source(h), target(h), target(next(h))), PMP's.
enum class FirstCorner { Target, Source };

//! Area of the triangle (a, b, c), mm².
inline double triangle_area(const Vec3& a, const Vec3& b, const Vec3& c) {
  return 0.5 * (b - a).cross(c - a).norm();
}

//! Six times the signed volume of the tetrahedron (0, a, b, c): a · (b × c), mm³.
inline double signed_volume6(const Vec3& a, const Vec3& b, const Vec3& c) {
  return a.dot(b.cross(c));
}

//! The vertices of face f, first corner as asked. \throw InvalidInput ("<what>: face N is not a triangle").
inline std::array<VertexIndex, 3> face_triangle(const Mesh& m, FaceIndex f, FirstCorner first,
                                                const std::string& what) {
  const HalfedgeIndex h = m.halfedge(f);
  if (m.next(m.next(m.next(h))) != h)
    throw InvalidInput(what + ": face " + std::to_string(std::size_t(f)) + " is not a triangle");
  if (first == FirstCorner::Target) return {m.target(h), m.target(m.next(h)), m.source(h)};
  return {m.source(h), m.target(h), m.target(m.next(h))};
}

//! Adds one third of each triangle's area to its three vertices' entries of `area` (sized by the caller),
//! triangle after triangle; returns the total area (the triangle areas summed in order), mm².
inline double add_vertex_areas(const std::vector<Vec3>& point, const std::vector<Triangle>& tri,
                               std::vector<double>& area) {
  double total = 0.0;
  for (const Triangle& t : tri) {
    const double a = triangle_area(point[t[0]], point[t[1]], point[t[2]]);
    for (std::uint32_t i : t) area[i] += a / 3.0;
    total += a;
  }
  return total;
}

//! Enclosed (signed) volume of a closed, outward-oriented triangle surface, mm³:
//! Σ (a − ref)·((b − ref) × (c − ref)) / 6 over the triangles in order. Every ref gives the same volume up
//! to rounding; a point of the surface conditions the sum better than the origin far away.
inline double enclosed_volume(const std::vector<Vec3>& point, const std::vector<Triangle>& tri,
                              const Vec3& ref) {
  double v6 = 0.0;
  for (const Triangle& t : tri) v6 += signed_volume6(point[t[0]] - ref, point[t[1]] - ref, point[t[2]] - ref);
  return v6 / 6.0;
}

//! A mesh as arrays: positions indexed by vertex index (num_vertices() entries; removed vertices stay at
//! the origin, in no triangle) and the faces as vertex-index triples in faces() order.
struct MeshTriangles {
  std::vector<Vec3> point;
  std::vector<Triangle> tri;
};

//! \throw InvalidInput ("<what>: face N is not a triangle").
inline MeshTriangles mesh_triangles(const Mesh& m, FirstCorner first, const std::string& what) {
  MeshTriangles out;
  out.point.assign(m.num_vertices(), Vec3::Zero());
  for (VertexIndex v : m.vertices()) {
    const Point3& p = m.point(v);
    out.point[std::size_t(v)] = Vec3(p.x(), p.y(), p.z());
  }
  out.tri.reserve(m.number_of_faces());
  for (FaceIndex f : m.faces()) {
    const auto t = face_triangle(m, f, first, what);
    out.tri.push_back({std::uint32_t(t[0]), std::uint32_t(t[1]), std::uint32_t(t[2])});
  }
  return out;
}

}  // namespace osteomap::internal

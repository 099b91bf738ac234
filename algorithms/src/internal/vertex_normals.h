#pragma once
// Outward vertex normals of a mesh (CGAL: include from .cpp files only): the texture mapper's normal
// criterion and the follow-up's texture change share this one definition.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "osteomap/core/mesh.h"
#include "osteomap/core/volume.h"

namespace osteomap::internal {

//! Outward unit vertex normals (area-weighted face normals; zero for an isolated vertex), indexed by
//! std::size_t(vertex).
inline std::vector<Vec3> vertex_normals(const Mesh& mesh) {
  std::vector<Vec3> n(mesh.num_vertices(), Vec3::Zero());
  std::vector<VertexIndex> vs;
  for (auto f : mesh.faces()) {
    vs.clear();
    for (auto v : vertices_around_face(mesh.halfedge(f), mesh)) vs.push_back(v);
    const auto& p0 = mesh.point(vs[0]);
    for (std::size_t t = 1; t + 1 < vs.size(); ++t) {
      const auto& p1 = mesh.point(vs[t]);
      const auto& p2 = mesh.point(vs[t + 1]);
      const Vec3 a(p1.x() - p0.x(), p1.y() - p0.y(), p1.z() - p0.z());
      const Vec3 b(p2.x() - p0.x(), p2.y() - p0.y(), p2.z() - p0.z());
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

}  // namespace osteomap::internal

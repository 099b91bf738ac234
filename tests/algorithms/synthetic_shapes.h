#pragma once
// Closed analytic test surfaces for the registration and surface-distance tests (world mm): star-shaped
// surfaces r(u)·u over an equal-angle cube sphere (6·n² + 2 vertices, every vertex exactly on the analytic
// surface), and an erosion-like dent carved into one.
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <map>
#include <numeric>
#include <vector>

#include "osteomap/core/mesh.h"
#include "osteomap/core/volume.h"

namespace osteomap::test {

//! Radius (mm) of a star-shaped surface in unit direction u.
using RadiusFunction = std::function<double(const Vec3& u)>;

//! Closed, outward-oriented triangle mesh of {centre + r(u)·u}: the cube [-1,1]³ with n×n quads per face
//! (tangent-warped for even angles), each split into two triangles, projected on the unit sphere.
inline Mesh star_mesh(int n, const RadiusFunction& r, const Vec3& centre = Vec3::Zero()) {
  Mesh m;
  std::map<std::array<int, 3>, VertexIndex> ids;
  auto vertex = [&](std::array<int, 3> ijk) {
    auto it = ids.find(ijk);
    if (it != ids.end()) return it->second;
    Vec3 c;
    for (int k = 0; k < 3; ++k) c[k] = std::tan(M_PI / 4.0 * (2.0 * ijk[std::size_t(k)] / n - 1.0));
    const Vec3 u = c.normalized();
    const Vec3 p = centre + r(u) * u;
    const VertexIndex v = m.add_vertex(Point3(p[0], p[1], p[2]));
    ids.emplace(ijk, v);
    return v;
  };
  for (int a = 0; a < 3; ++a)
    for (int side = 0; side <= n; side += n) {
      const int b = (a + 1) % 3, c = (a + 2) % 3;
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          auto at = [&](int di, int dj) {
            std::array<int, 3> q{};
            q[std::size_t(a)] = side;
            q[std::size_t(b)] = i + di;
            q[std::size_t(c)] = j + dj;
            return vertex(q);
          };
          // (b, c) is counter-clockwise seen from +a: outward on the +a face, reversed on the −a face.
          VertexIndex v00 = at(0, 0), v10 = at(1, 0), v11 = at(1, 1), v01 = at(0, 1);
          if (side == 0) std::swap(v10, v01);
          m.add_face(v00, v10, v11);
          m.add_face(v00, v11, v01);
        }
    }
  return m;
}

inline RadiusFunction sphere_radius(double r) {
  return [r](const Vec3&) { return r; };
}

//! Ellipsoid with semi-axes (a, b, c) along x, y, z.
inline RadiusFunction ellipsoid_radius(double a, double b, double c) {
  return [=](const Vec3& u) {
    return 1.0 / std::sqrt(u[0] * u[0] / (a * a) + u[1] * u[1] / (b * b) + u[2] * u[2] / (c * c));
  };
}

//! A lunate-sized (≈ 22 × 17 × 14 mm) bone-like blob without any symmetry: an ellipsoid with two bumps and
//! a concave facet.
inline RadiusFunction bone_radius() {
  const auto e = ellipsoid_radius(11.0, 8.0, 6.5);
  const Vec3 d1 = Vec3(0.6, 0.5, 0.6).normalized(), d2 = Vec3(-0.5, 0.7, -0.3).normalized(),
             d3 = Vec3(0.2, -0.8, 0.4).normalized();
  return [=](const Vec3& u) {
    return e(u) *
           (1.0 + 0.25 * std::exp(-(u - d1).squaredNorm() / 0.3) -
            0.12 * std::exp(-(u - d2).squaredNorm() / 0.2) + 0.15 * std::exp(-(u - d3).squaredNorm() / 0.15));
  };
}

//! One third of the incident face areas per vertex (mm²), by vertex index.
inline std::vector<double> vertex_area_weights(const Mesh& m) {
  std::vector<double> a(m.num_vertices(), 0.0);
  for (FaceIndex f : m.faces()) {
    const HalfedgeIndex h = m.halfedge(f);
    const VertexIndex v[3] = {m.source(h), m.target(h), m.target(m.next(h))};
    const double area = std::sqrt(CGAL::squared_area(m.point(v[0]), m.point(v[1]), m.point(v[2])));
    for (VertexIndex u : v) a[std::size_t(u)] += area / 3.0;
  }
  return a;
}

//! Carves an erosion-like dent: the vertices within angle θ0 of direction `dir` (seen from `centre`),
//! θ0 chosen so that they carry `area_fraction` of the surface area, move toward the centre by
//! depth·profile(θ/θ0): flat bottom to 0.6 θ0, then a cosine taper to 0 at θ0. Returns the vertices moved
//! (by at least 1e-6 mm; those barely inside the rim stay).
inline std::vector<VertexIndex> carve_dent(Mesh& m, const Vec3& dir, double area_fraction, double depth_mm,
                                           const Vec3& centre = Vec3::Zero()) {
  const Vec3 d = dir.normalized();
  const auto area = vertex_area_weights(m);
  double total = 0.0;
  std::vector<std::pair<double, VertexIndex>> by_angle;
  for (VertexIndex v : m.vertices()) {
    const Vec3 p = Vec3(m.point(v).x(), m.point(v).y(), m.point(v).z()) - centre;
    by_angle.emplace_back(std::acos(std::clamp(p.normalized().dot(d), -1.0, 1.0)), v);
    total += area[std::size_t(v)];
  }
  std::sort(by_angle.begin(), by_angle.end());
  double acc = 0.0, theta0 = 0.0;
  for (const auto& [t, v] : by_angle) {
    acc += area[std::size_t(v)];
    theta0 = t;
    if (acc >= area_fraction * total) break;
  }
  std::vector<VertexIndex> moved;
  for (const auto& [t, v] : by_angle) {
    if (t >= theta0) break;
    const double s = t / theta0;
    const double prof = s <= 0.6 ? 1.0 : 0.5 * (1.0 + std::cos(M_PI * (s - 0.6) / 0.4));
    if (depth_mm * prof < 1e-6) continue;  // a move below rounding would leave the vertex on the surface
    const Vec3 p = Vec3(m.point(v).x(), m.point(v).y(), m.point(v).z());
    const Vec3 q = p - depth_mm * prof * (p - centre).normalized();
    m.point(v) = Point3(q[0], q[1], q[2]);
    moved.push_back(v);
  }
  return moved;
}

//! Moves every vertex by offset_mm along its unit vertex normal (sum of the incident faces' area-weighted
//! normals): a uniform dilation (> 0) or erosion (< 0) of a smooth closed surface, to O(edge² · curvature).
inline void offset_along_normals(Mesh& m, double offset_mm) {
  std::vector<Vec3> n(m.num_vertices(), Vec3::Zero());
  auto pos = [&](VertexIndex v) { return Vec3(m.point(v).x(), m.point(v).y(), m.point(v).z()); };
  for (FaceIndex f : m.faces()) {
    const HalfedgeIndex h = m.halfedge(f);
    const VertexIndex v[3] = {m.source(h), m.target(h), m.target(m.next(h))};
    const Vec3 fn = (pos(v[1]) - pos(v[0])).cross(pos(v[2]) - pos(v[0]));
    for (VertexIndex u : v) n[std::size_t(u)] += fn;
  }
  for (VertexIndex v : m.vertices()) {
    const Vec3 q = pos(v) + offset_mm * n[std::size_t(v)].normalized();
    m.point(v) = Point3(q[0], q[1], q[2]);
  }
}

//! Vertex positions (mm) in vertex order.
inline std::vector<Vec3> positions(const Mesh& m) {
  std::vector<Vec3> p;
  for (VertexIndex v : m.vertices()) p.emplace_back(m.point(v).x(), m.point(v).y(), m.point(v).z());
  return p;
}

}  // namespace osteomap::test

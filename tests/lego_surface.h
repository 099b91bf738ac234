#pragma once
// Voxel-boundary ("Lego") surfaces of voxel sets on a 1 mm grid, as triangle soups, and the files they make
// (ASCII PLY, binary STL): the known-image construction of the foreign-mesh tests (issue 15 part 4). Every
// face lies on a voxel boundary, half a voxel from every voxel centre, so the inside test is unambiguous:
// in an image where the set's voxels are 1000 and the others 0, every vertex has internal = 1000 and
// external = 0 exactly, for the clean surface and for every damaged copy once repaired.
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "osteomap/core/mesh.h"
#include "osteomap/core/volume.h"
#include "support.h"

namespace osteomap::test::lego {

constexpr int kN = 24;  //!< grid of kN³ voxels, 1 mm, voxel (i, j, k) centred at (i, j, k)

struct Soup {
  std::vector<Point3> points;
  std::vector<std::array<std::size_t, 3>> tris;
};

//! Voxel-boundary surface of the voxels with set[i] (grid 1 mm, voxel (i, j, k) centred at (i, j, k)): each
//! exposed voxel face as two outward triangles; corners shared by position.
inline Soup lego(const std::vector<char>& set) {
  auto in = [&](int i, int j, int k) {
    return i >= 0 && j >= 0 && k >= 0 && i < kN && j < kN && k < kN &&
           set[std::size_t(i + kN * (j + kN * k))];
  };
  Soup s;
  std::map<std::array<int, 3>, std::size_t> corner;  // doubled coordinates
  auto vid = [&](int x2, int y2, int z2) {
    const auto [it, added] = corner.emplace(std::array<int, 3>{x2, y2, z2}, s.points.size());
    if (added) s.points.emplace_back(0.5 * x2, 0.5 * y2, 0.5 * z2);
    return it->second;
  };
  for (int k = 0; k < kN; ++k)
    for (int j = 0; j < kN; ++j)
      for (int i = 0; i < kN; ++i) {
        if (!in(i, j, k)) continue;
        for (int axis = 0; axis < 3; ++axis)
          for (const int side : {-1, 1}) {
            int n[3] = {i, j, k};
            n[axis] += side;
            if (in(n[0], n[1], n[2])) continue;
            // Face at c[axis] + side/2; corners in the two other axes, counter-clockwise seen from outside.
            const int u = (axis + 1) % 3, w = (axis + 2) % 3;
            std::array<std::size_t, 4> q{};
            const int du[4] = {-1, 1, 1, -1}, dw[4] = {-1, -1, 1, 1};
            for (int c = 0; c < 4; ++c) {
              int p2[3] = {2 * i, 2 * j, 2 * k};
              p2[axis] += side;
              p2[u] += du[c];
              p2[w] += dw[c];
              q[std::size_t(c)] = vid(p2[0], p2[1], p2[2]);
            }
            if (side > 0) {
              s.tris.push_back({q[0], q[1], q[2]});
              s.tris.push_back({q[0], q[2], q[3]});
            } else {
              s.tris.push_back({q[0], q[2], q[1]});
              s.tris.push_back({q[0], q[3], q[2]});
            }
          }
      }
  return s;
}

inline std::string ply(const Soup& s) {
  std::string t = "ply\nformat ascii 1.0\ncomment SPACE=RAS\nelement vertex " +
                  std::to_string(s.points.size()) +
                  "\nproperty double x\nproperty double y\nproperty double z\nelement face " +
                  std::to_string(s.tris.size()) + "\nproperty list uchar int vertex_indices\nend_header\n";
  for (const Point3& p : s.points)
    t += std::to_string(p.x()) + " " + std::to_string(p.y()) + " " + std::to_string(p.z()) + "\n";
  for (const auto& f : s.tris)
    t += "3 " + std::to_string(f[0]) + " " + std::to_string(f[1]) + " " + std::to_string(f[2]) + "\n";
  return t;
}

inline std::string stl(const Soup& s) {
  std::string b(80, ' ');
  const auto n = std::uint32_t(s.tris.size());
  b.append(reinterpret_cast<const char*>(&n), 4);
  for (const auto& f : s.tris) {
    const float zero[3] = {0, 0, 0};
    b.append(reinterpret_cast<const char*>(zero), 12);
    for (const std::size_t v : f) {
      const float p[3] = {float(s.points[v].x()), float(s.points[v].y()), float(s.points[v].z())};
      b.append(reinterpret_cast<const char*>(p), 12);
    }
    b.append(2, '\0');
  }
  return b;
}

inline void write(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), std::streamsize(bytes.size()));
}

inline std::vector<char> ball() {
  std::vector<char> set(std::size_t(kN) * kN * kN, 0);
  for (int k = 0; k < kN; ++k)
    for (int j = 0; j < kN; ++j)
      for (int i = 0; i < kN; ++i) {
        const double x = i - 11, y = j - 11, z = k - 11;
        set[std::size_t(i + kN * (j + kN * k))] = x * x + y * y + z * z < 6.5 * 6.5;
      }
  return set;
}

//! A background voxel that touches the ball only at one corner (`edge`: only along one edge).
inline std::array<int, 3> touching_voxel(const std::vector<char>& set, bool edge) {
  auto in = [&](int i, int j, int k) {
    return i >= 0 && j >= 0 && k >= 0 && i < kN && j < kN && k < kN &&
           set[std::size_t(i + kN * (j + kN * k))];
  };
  for (int k = 1; k < kN - 1; ++k)
    for (int j = 1; j < kN - 1; ++j)
      for (int i = 1; i < kN - 1; ++i) {
        if (in(i, j, k)) continue;
        int faces = 0, edges = 0, corners = 0;
        for (int dk = -1; dk <= 1; ++dk)
          for (int dj = -1; dj <= 1; ++dj)
            for (int di = -1; di <= 1; ++di) {
              const int order = std::abs(di) + std::abs(dj) + std::abs(dk);
              if (order == 0 || !in(i + di, j + dj, k + dk)) continue;
              (order == 1 ? faces : order == 2 ? edges : corners)++;
            }
        // Along an edge: the two voxels sharing the edge's ends with it may touch q at corners too.
        if (faces == 0 && (edge ? edges == 1 : (edges == 0 && corners == 1))) return {i, j, k};
      }
  FAIL("no touching voxel");
  return {0, 0, 0};
}

inline ImageVolume image_of(const std::vector<char>& set) {
  ImageVolume img(Grid::axis_aligned({kN, kN, kN}, Vec3(1, 1, 1)));
  for (std::size_t i = 0; i < set.size(); ++i) img.data[i] = set[i] ? 1000.f : 0.f;
  return img;
}

//! The soup with faces f0, f0 + step, … (n of them) reversed.
inline Soup with_flipped(Soup s, std::size_t n, std::size_t f0 = 7, std::size_t step = 97) {
  for (std::size_t k = 0; k < n; ++k) std::swap(s.tris[f0 + step * k][1], s.tris[f0 + step * k][2]);
  return s;
}
//! The soup with every face reversed (inside-out).
inline Soup inverted(Soup s) {
  for (auto& t : s.tris) std::swap(t[1], t[2]);
  return s;
}

}  // namespace osteomap::test::lego

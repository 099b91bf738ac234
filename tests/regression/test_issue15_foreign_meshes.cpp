// Regression (issue 15 part 4, issue 17): `--inside winding|auto` refused the meshes they exist for (a PLY
// with non-manifold edges or ten flipped faces exited 2 under every mode, the same triangles as STL were
// repaired silently), and an inverted mesh gave 100 % NaN internal values with exit 0.
//
// Known image: voxels of a digital ball (and of one extra voxel touching it at a corner or along an edge)
// are 1000, all others 0. The mesh is the voxel-boundary ("Lego") surface of that set: every face lies on a
// voxel boundary, half a voxel from every voxel centre, so the inside test is unambiguous and the exact
// expectation at every vertex is internal = 1000, external = 0, status 0 — for the clean mesh, and for each
// damaged copy read in the repair mode.
#include <CGAL/boost/graph/helpers.h>

#include <array>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/mesh_io.h"
#include "support.h"

using namespace osteomap;
using osteomap::test::TempDir;

namespace {

constexpr int kN = 24;

struct Soup {
  std::vector<Point3> points;
  std::vector<std::array<std::size_t, 3>> tris;
};

//! Voxel-boundary surface of the voxels with set[i] (grid 1 mm, voxel (i, j, k) centred at (i, j, k)): each
//! exposed voxel face as two outward triangles; corners shared by position.
Soup lego(const std::vector<char>& set) {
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

std::string ply(const Soup& s) {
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

std::string stl(const Soup& s) {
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

void write(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), std::streamsize(bytes.size()));
}

std::vector<char> ball() {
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
std::array<int, 3> touching_voxel(const std::vector<char>& set, bool edge) {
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

ImageVolume image_of(const std::vector<char>& set) {
  ImageVolume img(Grid::axis_aligned({kN, kN, kN}, Vec3(1, 1, 1)));
  for (std::size_t i = 0; i < set.size(); ++i) img.data[i] = set[i] ? 1000.f : 0.f;
  return img;
}

//! Every vertex: internal 1000, external 0, status 0 — under the winding and the auto inside test.
void require_exact_values(const std::string& path, const ImageVolume& img,
                          io::MeshReadReport* out = nullptr) {
  io::MeshReadOptions o;
  o.topology = io::MeshReadOptions::Topology::Repair;
  o.inverted = io::MeshReadOptions::Inverted::Reorient;
  Mesh read;
  io::MeshReadReport rep;
  io::read_mesh(path, read, o, &rep);
  if (out) *out = rep;
  for (const InsideMethod method : {InsideMethod::Winding, InsideMethod::Auto}) {
    INFO(path << " inside " << to_string(method));
    Mesh m = read;
    MapTextureOptions mo;
    mo.criteria = {MapCriterion::Internal, MapCriterion::External};
    mo.inside.method = method;
    const MapTextureResult r = map_texture(m, img, mo);
    const auto in = m.property_map<VertexIndex, float>(prop::hu_internal).first;
    const auto ex = m.property_map<VertexIndex, float>(prop::hu_external).first;
    const auto st = m.property_map<VertexIndex, int>(prop::map_status).first;
    std::int64_t wrong = 0;
    for (const VertexIndex v : m.vertices()) wrong += !(in[v] == 1000.f && ex[v] == 0.f && st[v] == 0);
    CHECK(wrong == 0);
    CHECK(r.vertices == std::int64_t(m.number_of_vertices()));
  }
}

}  // namespace

TEST_CASE("regression: damaged copies of a sphere map to the exact values of the clean one",
          "[regression][map]") {
  TempDir d("foreign15");
  const std::vector<char> set = ball();
  const ImageVolume img = image_of(set);
  const Soup clean = lego(set);
  REQUIRE(clean.tris.size() > 1000);

  write(d.str("clean.ply"), ply(clean));
  {  // the clean surface is a closed 2-manifold as it is
    Mesh m;
    io::read_mesh(d.str("clean.ply"), m);
    REQUIRE(CGAL::is_closed(m));
  }
  require_exact_values(d.str("clean.ply"), img);

  SECTION("ten flipped faces") {
    Soup s = clean;
    for (std::size_t k = 0; k < 10; ++k) std::swap(s.tris[7 + 97 * k][1], s.tris[7 + 97 * k][2]);
    write(d.str("flipped.ply"), ply(s));
    Mesh m;
    REQUIRE_THROWS_AS(io::read_mesh(d.str("flipped.ply"), m), InvalidInput);
    io::MeshReadReport rep;
    require_exact_values(d.str("flipped.ply"), img, &rep);
    CHECK(rep.faces_reversed == 10);
  }
  SECTION("inverted sphere") {
    Soup s = clean;
    for (auto& t : s.tris) std::swap(t[1], t[2]);
    write(d.str("inverted.ply"), ply(s));
    Mesh m;
    REQUIRE_THROWS_WITH(io::read_mesh(d.str("inverted.ply"), m), Catch::Contains("inside-out"));
    io::MeshReadReport rep;
    require_exact_values(d.str("inverted.ply"), img, &rep);
    CHECK(rep.reoriented);
    // Without the reorientation, the winding test itself negates an inverted mesh's winding numbers.
    io::MeshReadOptions o;
    o.topology = io::MeshReadOptions::Topology::Repair;
    o.inverted = io::MeshReadOptions::Inverted::Refuse;
    CHECK_THROWS_AS(io::read_mesh(d.str("inverted.ply"), m, o, nullptr), InvalidInput);
  }
  SECTION("the same triangles as a binary STL soup") {
    write(d.str("clean.stl"), stl(clean));
    io::MeshReadReport rep;
    require_exact_values(d.str("clean.stl"), img, &rep);
    CHECK(rep.repaired);
    Soup s = clean;
    for (auto& t : s.tris) std::swap(t[1], t[2]);
    write(d.str("inverted.stl"), stl(s));
    require_exact_values(d.str("inverted.stl"), img, &rep);
    CHECK(rep.reoriented);
  }
  for (const bool edge : {false, true}) {
    SECTION(edge ? "a voxel touching along an edge (non-manifold edge)"
                 : "a voxel touching at a corner (non-manifold vertex)") {
      std::vector<char> with = set;
      const auto q = touching_voxel(set, edge);
      with[std::size_t(q[0] + kN * (q[1] + kN * q[2]))] = 1;
      const Soup s = lego(with);
      write(d.str("nonmanifold.ply"), ply(s));
      Mesh m;
      REQUIRE_THROWS_WITH(io::read_mesh(d.str("nonmanifold.ply"), m),
                          Catch::Contains(edge ? "non-manifold edge" : "non-manifold vertex"));
      io::MeshReadReport rep;
      require_exact_values(d.str("nonmanifold.ply"), image_of(with), &rep);
      CHECK(rep.repaired);
      if (edge)
        CHECK(rep.vertices_duplicated >= 2);
      else
        CHECK(rep.vertices_duplicated == 1);
    }
  }
}

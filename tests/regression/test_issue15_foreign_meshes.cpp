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

#include "lego_surface.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/mesh_io.h"
#include "support.h"

using namespace osteomap;
using osteomap::test::TempDir;
using namespace osteomap::test::lego;

namespace {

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

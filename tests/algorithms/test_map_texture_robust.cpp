// The robust criteria (internal_deep, external_deep), euclidean ties and the texture's warnings (issue 15
// parts 2 and 3), against brute-force oracles on known images.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "algorithms/synthetic_shapes.h"
#include "lego_surface.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/algorithms/mesh_checks.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "support.h"

using namespace osteomap;

namespace {

constexpr int kGrid = 32;
const Vec3 kCentre(15, 15, 15);  // a voxel centre: every r² of a voxel centre is an integer
constexpr double kR = 7.3;       // the true bone surface

//! The known image: 1000 inside the true sphere (r < kR), 0 outside; 1 mm voxels centred at (i, j, k).
ImageVolume shell_image() {
  ImageVolume img(Grid::axis_aligned({kGrid, kGrid, kGrid}, Vec3(1, 1, 1)));
  for (int k = 0; k < kGrid; ++k)
    for (int j = 0; j < kGrid; ++j)
      for (int i = 0; i < kGrid; ++i) img.at(i, j, k) = (Vec3(i, j, k) - kCentre).norm() < kR ? 1000.f : 0.f;
  return img;
}

//! Brute force: the voxel nearest to p (ties: lowest linear index) among those whose centre's radius r
//! satisfies keep(r), within `radius` mm; -1 when none.
template <class Keep>
std::int64_t oracle(const Grid& g, const Vec3& p, double radius, Keep keep) {
  double best = std::numeric_limits<double>::infinity();
  std::int64_t arg = -1;
  for (int k = 0; k < kGrid; ++k)
    for (int j = 0; j < kGrid; ++j)
      for (int i = 0; i < kGrid; ++i) {
        const Vec3 c(i, j, k);
        if (std::abs(c[0] - p[0]) > radius + 1 || std::abs(c[1] - p[1]) > radius + 1 ||
            std::abs(c[2] - p[2]) > radius + 1)
          continue;
        const double d2 = (c - p).squaredNorm();
        if (d2 > radius * radius || !keep((c - kCentre).norm())) continue;
        if (d2 < best * (1 - 1e-10)) {  // in increasing index order: a tie keeps the lower index
          best = d2;
          arg = g.linear_index(i, j, k);
        }
      }
  return arg;
}

std::vector<int> int_prop(const Mesh& m, const char* name) {
  const auto pm = m.property_map<VertexIndex, int>(name);
  REQUIRE(pm.second);
  std::vector<int> out;
  for (auto v : m.vertices()) out.push_back(pm.first[v]);
  return out;
}
std::vector<float> float_prop(const Mesh& m, const char* name) {
  const auto pm = m.property_map<VertexIndex, float>(name);
  REQUIRE(pm.second);
  std::vector<float> out;
  for (auto v : m.vertices()) out.push_back(pm.first[v]);
  return out;
}

bool has_warning(const MapTextureResult& r, const std::string& what) {
  return std::any_of(r.warnings.begin(), r.warnings.end(),
                     [&](const std::string& w) { return w.find(what) != std::string::npos; });
}

}  // namespace

TEST_CASE("deep criteria keep the shell value under a +-1 voxel mask offset where internal/external switch",
          "[map][robust]") {
  // The mask's surface is the true one offset by o (a dilation for o > 0, an erosion for o < 0): a sphere of
  // radius kR + o. No voxel centre lies within 0.09 mm² (in r²) of the radii kR + o and kR + o ± 1, farther
  // than the polygon's deviation from the sphere (< 0.003 mm), so the analytic sides and depths are the
  // mesh's: internal = nearest voxel with r < kR + o, internal_deep = nearest with r ≤ kR + o − 1 (δ = one
  // voxel), external / external_deep likewise outside.
  const ImageVolume img = shell_image();
  const Grid& g = img.grid;
  for (const double o : {-1.0, -0.5, 0.0, 0.5, 1.0}) {
    INFO("offset " << o << " voxel");
    const double rm = kR + o;
    Mesh m = test::star_mesh(48, test::sphere_radius(rm), kCentre);
    MapTextureOptions mo;
    mo.criteria = {MapCriterion::Internal, MapCriterion::External, MapCriterion::InternalDeep,
                   MapCriterion::ExternalDeep};
    mo.inside.method = InsideMethod::Exact;
    const MapTextureResult r = map_texture(m, img, mo);
    CHECK(r.deep_offset_mm == 1.0);
    const auto vi = int_prop(m, prop::voxel_internal), ve = int_prop(m, prop::voxel_external);
    const auto vid = int_prop(m, prop::voxel_internal_deep), ved = int_prop(m, prop::voxel_external_deep);
    const auto hi = float_prop(m, prop::hu_internal), he = float_prop(m, prop::hu_external);
    const auto hid = float_prop(m, prop::hu_internal_deep), hed = float_prop(m, prop::hu_external_deep);
    const auto st = int_prop(m, prop::map_status);
    std::int64_t mismatch = 0, internal_soft = 0, external_bone = 0, deep_wrong = 0, status = 0;
    std::size_t v = 0;
    for (auto vx : m.vertices()) {
      const auto& q = m.point(vx);
      const Vec3 p(q.x(), q.y(), q.z());
      mismatch += vi[v] != oracle(g, p, 5.0, [&](double r) { return r < rm; });
      mismatch += ve[v] != oracle(g, p, 5.0, [&](double r) { return r > rm; });
      mismatch += vid[v] != oracle(g, p, 5.0, [&](double r) { return r <= rm - 1; });
      mismatch += ved[v] != oracle(g, p, 5.0, [&](double r) { return r >= rm + 1; });
      internal_soft += hi[v] == 0.f;
      external_bone += he[v] == 1000.f;
      deep_wrong += !(hid[v] == 1000.f && hed[v] == 0.f);
      status += st[v] != 0;
      ++v;
    }
    CHECK(mismatch == 0);
    CHECK(status == 0);
    // The deep criteria return the true shell's value at every vertex, for every offset up to one voxel.
    CHECK(deep_wrong == 0);
    const auto n = std::int64_t(m.number_of_vertices());
    if (o >= 1.0) CHECK(internal_soft > n / 2);  // a 1-voxel dilation: internal reads soft tissue
    if (o <= 0.0) CHECK(internal_soft == 0);
    if (o <= -1.0) CHECK(external_bone > n / 2);  // a 1-voxel erosion: external reads bone
    if (o >= 0.0) CHECK(external_bone == 0);
    // The only warning is the mask boundary check's (boundary_offset.h): none on the true surface, and the
    // offset said with its direction at a whole voxel.
    std::size_t edge = 0;
    for (const auto& w : r.warnings) edge += w.find("image's edge") != std::string::npos;
    CHECK(edge == r.warnings.size());
    if (o == 0.0) CHECK(r.warnings.empty());
    if (std::abs(o) >= 1.0) {
      REQUIRE(edge == 1);
      CHECK(r.warnings[0].find(o > 0 ? "too large" : "too small") != std::string::npos);
    }
  }
}

TEST_CASE("deep criteria: the offset option, its checks, serial = parallel", "[map][robust]") {
  const ImageVolume img = shell_image();
  Mesh m0 = test::star_mesh(16, test::sphere_radius(kR), kCentre);
  MapTextureOptions mo;
  mo.criteria = {MapCriterion::InternalDeep, MapCriterion::ExternalDeep};
  mo.deep_offset_mm = 2.0;
  Mesh a = m0, b = m0;
  const MapTextureResult ra = map_texture(a, img, mo);
  mo.parallel = false;
  map_texture(b, img, mo);
  CHECK(ra.deep_offset_mm == 2.0);
  CHECK(int_prop(a, prop::voxel_internal_deep) == int_prop(b, prop::voxel_internal_deep));
  CHECK(int_prop(a, prop::voxel_external_deep) == int_prop(b, prop::voxel_external_deep));
  // Every voxel used lies at least 2 mm inside / outside (analytic, with the polygon's deviation).
  const auto vid = int_prop(a, prop::voxel_internal_deep), ved = int_prop(a, prop::voxel_external_deep);
  for (std::size_t v = 0; v < vid.size(); ++v) {
    REQUIRE(vid[v] >= 0);
    REQUIRE(ved[v] >= 0);
    const auto ci = img.grid.index3(vid[v]), ce = img.grid.index3(ved[v]);
    CHECK((Vec3(double(ci[0]), double(ci[1]), double(ci[2])) - kCentre).norm() <= kR - 2 + 1e-9);
    CHECK((Vec3(double(ce[0]), double(ce[1]), double(ce[2])) - kCentre).norm() >= kR + 2 - 0.05);
  }
  CHECK(parse_criteria("internal_deep,euclidean,external_deep") ==
        std::vector<MapCriterion>{MapCriterion::InternalDeep, MapCriterion::Euclidean,
                                  MapCriterion::ExternalDeep});
  CHECK_THROWS_AS(parse_criteria("internal_deeper"), InvalidInput);
  mo.deep_offset_mm = 6.0;  // not below the 5 mm search radius
  Mesh c = m0;
  CHECK_THROWS_WITH(map_texture(c, img, mo), Catch::Contains("smaller than the search radius"));
  mo.deep_offset_mm = -1;
  CHECK_THROWS_AS(map_texture(c, img, mo), InvalidInput);
  // A thin shell has no voxel 3 mm deep within a 3.5 mm radius at most vertices: NaN and the status bit.
  mo.deep_offset_mm = 3.0;
  mo.search_radius_mm = 3.5;
  mo.criteria = {MapCriterion::ExternalDeep};
  Mesh d = m0;
  map_texture(d, img, mo);
  const auto st = int_prop(d, prop::map_status);
  const auto hu = float_prop(d, prop::hu_external_deep);
  for (std::size_t v = 0; v < st.size(); ++v) CHECK((st[v] == kMapNoExternalDeep) == std::isnan(hu[v]));
}

TEST_CASE("euclidean ties on voxel-aligned meshes: tie rate 1, the inside rule never reads outside",
          "[map][robust]") {
  using namespace osteomap::test::lego;
  const std::vector<char> set = ball();
  const ImageVolume img = image_of(set);
  const Grid& g = img.grid;
  auto in_set = [&](std::int64_t lin) { return lin >= 0 && set[std::size_t(lin)]; };

  // (a) The voxel-boundary surface: every vertex a voxel corner, equidistant to 8 centres.
  const Soup s = lego(set);
  Mesh corner;
  {
    std::vector<VertexIndex> ids;
    for (const auto& p : s.points) ids.push_back(corner.add_vertex(p));
    for (const auto& t : s.tris) corner.add_face(ids[t[0]], ids[t[1]], ids[t[2]]);
  }
  // (b) Raw marching cubes (no smoothing, no relaxation, iso ½): every vertex an edge midpoint, equidistant
  // to an inside and an outside centre.
  LabelVolume labels(g);
  for (std::size_t i = 0; i < set.size(); ++i) labels.data[i] = set[i];
  ExtractSurfacesOptions eo;
  eo.smoothing_sigma_vox = 0;
  eo.relax_iterations = 0;
  eo.preserve_volume = false;
  Mesh midpoint = *extract_surfaces(labels, eo).surfaces.at(0).mesh;

  for (Mesh* base : {&corner, &midpoint}) {
    INFO((base == &corner ? "voxel corners" : "edge midpoints"));
    MapTextureOptions mo;
    mo.criteria = {MapCriterion::Euclidean};
    Mesh low = *base, ins = *base;
    const MapTextureResult rl = map_texture(low, img, mo);
    CHECK(rl.euclidean_tie_rate == 1.0);
    CHECK(rl.euclidean_ties == std::int64_t(base->number_of_vertices()));
    CHECK(has_warning(rl, "euclidean tie rate 100.0 %"));
    mo.euclidean_ties = EuclideanTies::Inside;
    const MapTextureResult ri = map_texture(ins, img, mo);
    CHECK(ri.euclidean_tie_rate == 1.0);
    const auto hl = float_prop(low, prop::hu_euclidean), hi = float_prop(ins, prop::hu_euclidean);
    const auto vl = int_prop(low, prop::voxel_euclidean), vi = int_prop(ins, prop::voxel_euclidean);
    std::int64_t inside_wrong = 0, low_wrong = 0, low_outside = 0;
    std::size_t v = 0;
    for (auto vx : base->vertices()) {
      const auto& q = base->point(vx);
      // The lowest-index rule: the tied centre with the lowest index = the one with every coordinate rounded
      // down among those at the minimal distance.
      const Vec3 p(q.x(), q.y(), q.z());
      std::int64_t lowest = -1;
      double best = 1e300;
      for (int k = 0; k < kN; ++k)
        for (int j = 0; j < kN; ++j)
          for (int i = 0; i < kN; ++i) {
            const double d2 = (Vec3(i, j, k) - p).squaredNorm();
            if (d2 < best * (1 - 1e-9)) {
              best = d2;
              lowest = g.linear_index(i, j, k);
            }
          }
      low_wrong += vl[v] != lowest || hl[v] != (in_set(lowest) ? 1000.f : 0.f);
      low_outside += !in_set(vl[v]);
      inside_wrong += hi[v] != 1000.f || !in_set(vi[v]);
      ++v;
    }
    CHECK(low_wrong == 0);
    CHECK(low_outside > 0);    // the lowest-index rule reads outside at some vertices …
    CHECK(inside_wrong == 0);  // … the inside rule never
  }
  // A generic mesh (the cube sphere off the lattice): no ties, no warning.
  Mesh sphere = test::star_mesh(16, test::sphere_radius(6.3), Vec3(11.13, 10.91, 11.07));
  MapTextureOptions mo;
  mo.criteria = {MapCriterion::Euclidean};
  const MapTextureResult r = map_texture(sphere, img, mo);
  CHECK(r.euclidean_ties == 0);
  CHECK(r.warnings.empty());
  CHECK(parse_euclidean_ties("inside") == EuclideanTies::Inside);
  CHECK_THROWS_AS(parse_euclidean_ties("outside"), InvalidInput);
}

TEST_CASE("texture warnings: inverted mesh, inward components, a criterion without values", "[map][robust]") {
  using namespace osteomap::test::lego;
  const std::vector<char> set = ball();
  const ImageVolume img = image_of(set);
  auto build = [](const Soup& s) {
    Mesh m;
    std::vector<VertexIndex> ids;
    for (const auto& p : s.points) ids.push_back(m.add_vertex(p));
    for (const auto& t : s.tris) m.add_face(ids[t[0]], ids[t[1]], ids[t[2]]);
    return m;
  };
  MapTextureOptions mo;
  mo.criteria = {MapCriterion::Internal, MapCriterion::External};
  {
    Mesh m = build(lego(set));
    const MapTextureResult r = map_texture(m, img, mo);
    CHECK(r.warnings.empty());
  }
  {  // inverted: the values are still right (negated winding / parity), and it is said
    Mesh m = build(inverted(lego(set)));
    mo.inside.method = InsideMethod::Winding;
    const MapTextureResult r = map_texture(m, img, mo);
    CHECK(has_warning(r, "inverted mesh"));
    CHECK(r.stats.at(0).mean == 1000.0);
    CHECK(r.stats.at(1).mean == 0.0);
  }
  {  // a hollow ball: the inner shell is a closed component pointing inward
    std::vector<char> hollow = set;
    for (int k = 0; k < kN; ++k)
      for (int j = 0; j < kN; ++j)
        for (int i = 0; i < kN; ++i) {
          const double x = i - 11, y = j - 11, z = k - 11;
          if (x * x + y * y + z * z < 2.5 * 2.5) hollow[std::size_t(i + kN * (j + kN * k))] = 0;
        }
    Mesh m = build(lego(hollow));
    mo.inside.method = InsideMethod::Exact;  // the parity test does not depend on orientation: no check
    Mesh e = m;
    CHECK(map_texture(e, image_of(hollow), mo).warnings.empty());
    mo.inside.method = InsideMethod::Winding;
    const MapTextureResult r = map_texture(m, image_of(hollow), mo);
    const ComponentOrientation co = component_orientation(m);
    CHECK(co.components == 2);
    CHECK(co.closed == 2);
    CHECK(co.inward == 1);
    CHECK(co.signed_volume_mm3 > 0);
    CHECK(has_warning(r, "1 of 2 components of the mesh point inward"));
  }
  {  // every vertex outside the search radius's reach of any inside voxel: internal has no value
    Mesh m = build(lego(set));
    mo.criteria = {MapCriterion::Internal};
    mo.search_radius_mm = 0.1;  // voxel centres are ≥ 0.87 mm from a voxel corner
    const MapTextureResult r = map_texture(m, img, mo);
    CHECK(has_warning(r, "internal: no vertex has a value"));
  }
}

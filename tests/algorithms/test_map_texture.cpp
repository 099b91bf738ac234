// Tests of algorithms/map_texture against brute force (exhaustive search with Side_of_triangle_mesh) and an
// analytic cortical-shell sphere.
#include <CGAL/Side_of_triangle_mesh.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <random>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/parallel.h"
#include "osteomap/core/property_names.h"
#include "support.h"

using namespace osteomap;

namespace {

ImageVolume random_image(const Grid& g, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  ImageVolume img(g);
  for (auto& x : img.data) x = float(int(rng() % 2000) - 1000);
  return img;
}

LabelVolume ball_mask(const Grid& g, const Vec3& c, double r) {
  LabelVolume v(g, 0);
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i) v.at(i, j, k) = (g.to_world(i, j, k) - c).norm() < r ? 1 : 0;
  return v;
}

// Exhaustive nearest voxel (ties → lowest linear index) among those accepted by `ok`, within radius.
std::int64_t brute_nearest(const Grid& g, const Vec3& p, double radius,
                           const std::function<bool(std::int64_t)>& ok) {
  // Distances within a relative 1e-10 are ties (rounding noise of exact ties), won by the lowest index.
  std::vector<std::pair<double, std::int64_t>> c;
  for (std::int64_t lin = 0; lin < g.size(); ++lin) {
    const auto ijk = g.index3(lin);
    const double d2 = (g.to_world(ijk[0], ijk[1], ijk[2]) - p).squaredNorm();
    if (d2 <= radius * radius && ok(lin)) c.emplace_back(d2, lin);
  }
  if (c.empty()) return -1;
  double m = c[0].first;
  for (const auto& x : c) m = std::min(m, x.first);
  std::int64_t arg = -1;
  for (const auto& x : c)
    if (x.first <= m * (1 + 1e-10) && (arg < 0 || x.second < arg)) arg = x.second;
  return arg;
}

void require_matches_brute_force(Mesh mesh, const ImageVolume& img, double radius) {
  MapTextureOptions o;
  o.search_radius_mm = radius;
  o.inside.method = InsideMethod::Exact;
  map_texture(mesh, img, o);
  const Grid& g = img.grid;
  CGAL::Side_of_triangle_mesh<Mesh, Kernel> side(mesh);
  std::vector<CGAL::Bounded_side> cls(std::size_t(g.size()));
  for (std::int64_t lin = 0; lin < g.size(); ++lin) {
    const auto ijk = g.index3(lin);
    const Vec3 w = g.to_world(ijk[0], ijk[1], ijk[2]);
    cls[std::size_t(lin)] = side(Point3(w[0], w[1], w[2]));
  }
  auto vE = mesh.property_map<VertexIndex, int>("v:voxel_euclidean").first;
  auto vI = mesh.property_map<VertexIndex, int>("v:voxel_internal").first;
  auto vX = mesh.property_map<VertexIndex, int>("v:voxel_external").first;
  auto hI = mesh.property_map<VertexIndex, float>(prop::hu_internal).first;
  auto dI = mesh.property_map<VertexIndex, float>(prop::dist_internal_mm).first;
  std::int64_t checked = 0;
  for (auto v : mesh.vertices()) {
    const auto& q = mesh.point(v);
    const Vec3 p(q.x(), q.y(), q.z());
    const Vec3 u = g.to_index(p);
    bool in_volume = true;
    for (int d = 0; d < 3; ++d) in_volume &= u[d] >= -0.5 && u[d] <= double(g.dims()[std::size_t(d)]) - 0.5;
    if (!in_volume) continue;
    ++checked;
    const auto e = brute_nearest(g, p, 1e9, [](std::int64_t) { return true; });
    const auto i = brute_nearest(
        g, p, radius, [&](std::int64_t l) { return cls[std::size_t(l)] == CGAL::ON_BOUNDED_SIDE; });
    const auto x = brute_nearest(
        g, p, radius, [&](std::int64_t l) { return cls[std::size_t(l)] == CGAL::ON_UNBOUNDED_SIDE; });
    REQUIRE(vE[v] == e);
    REQUIRE(vI[v] == i);
    REQUIRE(vX[v] == x);
    if (i >= 0) {
      REQUIRE(hI[v] == img.data[std::size_t(i)]);
      const auto ijk = g.index3(i);
      REQUIRE(dI[v] == Approx((g.to_world(ijk[0], ijk[1], ijk[2]) - p).norm()).epsilon(1e-6));
    } else {
      REQUIRE(std::isnan(hI[v]));
    }
  }
  REQUIRE(checked > 0);
}

}  // namespace

TEST_CASE("map_texture: nearest inside/outside/any voxel equals exhaustive search", "[algorithms][map]") {
  Mat4 oblique = Mat4::Identity();
  oblique.topLeftCorner<3, 3>() << 0.9, 0.2, 0.0, -0.15, 0.8, 0.1, 0.05, 0.0, 1.7;  // sheared, anisotropic
  oblique.topRightCorner<3, 1>() = Vec3(-6, -5, -9);
  const std::vector<Grid> grids = {Grid::axis_aligned({14, 13, 12}, Vec3(1, 1, 1), Vec3(-6.5, -6, -5.5)),
                                   Grid::axis_aligned({16, 15, 5}, Vec3(0.8, 0.8, 3.0), Vec3(-6, -5.6, -6)),
                                   Grid({14, 14, 11}, oblique)};
  for (std::size_t gi = 0; gi < grids.size(); ++gi) {
    INFO("grid " << gi);
    const Grid& g = grids[gi];
    const auto img = random_image(g, 7 + gi);
    // Surfaces from masks on the image grid itself and on a finer, shifted grid (vertices off the lattice).
    const Grid fine = Grid::axis_aligned({30, 30, 30}, Vec3(0.45, 0.45, 0.45), Vec3(-6.7, -6.6, -6.5));
    for (const Grid* mg : {&g, &fine}) {
      std::mt19937_64 rng(gi);
      LabelVolume mask(*mg, 0);
      for (std::int64_t k = 0; k < mg->nz(); ++k)
        for (std::int64_t j = 0; j < mg->ny(); ++j)
          for (std::int64_t i = 0; i < mg->nx(); ++i) {
            const Vec3 w = mg->to_world(i, j, k);
            mask.at(i, j, k) = (w.norm() < 4.5 || (w - Vec3(3, 2, 1)).norm() < 2.5) && rng() % 8 != 0;
          }
      const auto res = extract_surfaces(mask);
      for (double radius : {2.0, 6.0}) require_matches_brute_force(*res.surfaces[0].mesh, img, radius);
    }
  }
}

// Vertices exactly on voxel centres and midway between them: equidistant voxels everywhere, so the tie rule
// (lowest linear index) decides most choices; voxel centres on the faces y = 3 and y = 11 are on the surface.
TEST_CASE("map_texture: exact ties on a closed lattice box equal exhaustive search", "[algorithms][map]") {
  Mesh m;
  std::map<std::array<long, 3>, VertexIndex> vid;
  auto vtx = [&](double x, double y, double z) {
    const std::array<long, 3> key{std::lround(x * 4), std::lround(y * 4), std::lround(z * 4)};
    const auto it = vid.find(key);
    return it != vid.end() ? it->second : (vid[key] = m.add_vertex(Point3(x, y, z)));
  };
  const double lo[3] = {2.5, 3.0, 4.5}, hi[3] = {9.5, 11.0, 8.5};  // world mm = index on the unit grid
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side) {
      const int a = (axis + 1) % 3, b = (axis + 2) % 3;
      const int na = int(std::lround((hi[a] - lo[a]) / 0.5)), nb = int(std::lround((hi[b] - lo[b]) / 0.5));
      for (int ib = 0; ib < nb; ++ib)
        for (int ia = 0; ia < na; ++ia) {
          VertexIndex q[4];
          const int da[4] = {0, 1, 1, 0}, db[4] = {0, 0, 1, 1};
          for (int c = 0; c < 4; ++c) {
            double p[3];
            p[axis] = side ? hi[axis] : lo[axis];
            p[a] = lo[a] + 0.5 * (ia + da[c]);
            p[b] = lo[b] + 0.5 * (ib + db[c]);
            q[c] = vtx(p[0], p[1], p[2]);
          }
          if (side) {  // counter-clockwise in (a, b) faces +axis: outward
            m.add_face(q[0], q[1], q[2]);
            m.add_face(q[0], q[2], q[3]);
          } else {
            m.add_face(q[0], q[2], q[1]);
            m.add_face(q[0], q[3], q[2]);
          }
        }
    }
  REQUIRE(CGAL::is_closed(m));
  // Radius 1.2 mm keeps the search in the 3×3×3 cube; 3 mm takes it beyond, where a voxel tied at exactly
  // the cube's bound must still be looked at (regression: the search used to stop on "nothing beyond can be
  // nearer" and missed such a tie with a lower index).
  for (const Grid& g : {Grid::axis_aligned({13, 14, 12}, Vec3(1, 1, 1)),
                        Grid::axis_aligned({13, 14, 12}, Vec3(1, 1, 1), Vec3(0.25, 0, 0)),
                        Grid::axis_aligned({13, 14, 10}, Vec3(1, 1, 1.25))})
    for (double radius : {1.2, 3.0}) require_matches_brute_force(m, random_image(g, 5), radius);
}

TEST_CASE("map_texture: cortical-shell sphere — internal sees the shell, external the tissue",
          "[algorithms][map]") {
  Mat4 oblique = Mat4::Identity();
  const double a = 0.5, b = 0.3;
  Mat3 rot;
  rot = Eigen::AngleAxisd(a, Vec3::UnitZ()) * Eigen::AngleAxisd(b, Vec3::UnitX());
  oblique.topLeftCorner<3, 3>() = rot * Vec3(0.6, 0.6, 0.9).asDiagonal();
  oblique.topRightCorner<3, 1>() = Vec3(-20, -21, -19);
  struct Case {
    Grid grid;
    double shell_mm;
  };
  const std::vector<Case> cases = {
      {Grid::axis_aligned({60, 60, 60}, Vec3(0.5, 0.5, 0.5), Vec3(-14.75, -14.75, -14.75)), 1.5},
      {Grid::axis_aligned({60, 60, 12}, Vec3(0.5, 0.5, 3.0), Vec3(-14.75, -14.75, -16.5)), 3.5},
      {Grid({70, 70, 50}, oblique), 1.5},
  };
  const double R = 10.0;
  for (const auto& cs : cases) {
    const Grid& g = cs.grid;
    const Vec3 centre =
        g.to_world(Vec3(0.5 * double(g.nx() - 1), 0.5 * double(g.ny() - 1), 0.5 * double(g.nz() - 1)));
    ImageVolume img(g);
    for (std::int64_t lin = 0; lin < g.size(); ++lin) {
      const auto ijk = g.index3(lin);
      const double r = (g.to_world(ijk[0], ijk[1], ijk[2]) - centre).norm();
      img.data[std::size_t(lin)] = r < R - cs.shell_mm ? 220.f : r < R ? 1000.f : 40.f;
    }
    const auto res = extract_surfaces(ball_mask(g, centre, R));
    Mesh mesh = *res.surfaces[0].mesh;
    MapTextureOptions o;
    o.criteria = {MapCriterion::Euclidean, MapCriterion::Internal, MapCriterion::External,
                  MapCriterion::Normal};
    o.normal.depth_min_mm = 2.0;
    o.normal.depth_max_mm = 4.0;
    const auto r = map_texture(mesh, img, o);
    INFO("spacing " << g.spacing().transpose());
    REQUIRE(r.stats.size() == 4);
    const auto& sE = r.stats[0];
    const auto& sI = r.stats[1];
    const auto& sX = r.stats[2];
    const auto& sN = r.stats[3];
    CHECK(r.inside_method == InsideMethod::Exact);
    CHECK(sI.missing == 0);
    CHECK(sX.missing == 0);
    CHECK(sI.mean == Approx(1000.0));  // every nearest inside voxel lies in the shell
    CHECK(sX.mean == Approx(40.0));    // every nearest outside voxel in the tissue
    CHECK(sE.mean > sX.mean);
    CHECK(sE.mean < sI.mean);
    CHECK(sN.median == Approx(40.0));  // 2–4 mm outside along the normal
    CHECK(r.vertices_outside_volume == 0);
  }
}

TEST_CASE("map_texture: open meshes, meshes partly outside the volume, thread independence",
          "[algorithms][map]") {
  const Grid g = Grid::axis_aligned({30, 30, 30}, Vec3(1, 1, 1), Vec3(-14.5, -14.5, -14.5));
  const auto img = random_image(g, 3);
  const auto res = extract_surfaces(ball_mask(g, Vec3(0, 0, 0), 8.0));
  Mesh closed = *res.surfaces[0].mesh;

  SECTION("open mesh: exact refuses, auto uses the winding number") {
    Mesh open = closed;
    std::vector<FaceIndex> cap;
    for (auto f : open.faces())
      if (open.point(open.target(open.halfedge(f))).z() > 7.0) cap.push_back(f);
    for (auto f : cap) CGAL::Euler::remove_face(open.halfedge(f), open);
    open.collect_garbage();
    MapTextureOptions o;
    o.inside.method = InsideMethod::Exact;
    REQUIRE_THROWS_AS(map_texture(open, img, o), TopologyError);
    o.inside.method = InsideMethod::Auto;
    const auto r = map_texture(open, img, o);
    CHECK(r.inside_method == InsideMethod::Winding);
    CHECK_THAT(r.inside_reason, Catch::Contains("border"));
    // Far from the hole the internal voxels are the ones the closed mesh gives.
    Mesh ref = closed;
    map_texture(ref, img);
    auto a = open.property_map<VertexIndex, int>("v:voxel_internal").first;
    std::map<std::array<double, 3>, int> ref_by_point;
    auto b = ref.property_map<VertexIndex, int>("v:voxel_internal").first;
    for (auto v : ref.vertices()) ref_by_point[{ref.point(v).x(), ref.point(v).y(), ref.point(v).z()}] = b[v];
    std::int64_t compared = 0, same = 0;
    for (auto v : open.vertices()) {
      const auto& p = open.point(v);
      if (p.z() > 4.0) continue;
      ++compared;
      same += ref_by_point.at({p.x(), p.y(), p.z()}) == a[v];
    }
    CHECK(compared > 100);
    CHECK(same == compared);
  }

  SECTION("vertices outside the image get NaN and a status") {
    Mesh shifted = closed;
    for (auto v : shifted.vertices()) {
      const auto& p = shifted.point(v);
      shifted.point(v) = Point3(p.x() + 12.0, p.y(), p.z());  // half the sphere leaves the image (x > 15)
    }
    const auto r = map_texture(shifted, img);
    CHECK(r.vertices_outside_volume > 0);
    CHECK(r.vertices_outside_volume < r.vertices);
    auto st = shifted.property_map<VertexIndex, int>(prop::map_status).first;
    auto hu = shifted.property_map<VertexIndex, float>(prop::hu_external).first;
    std::int64_t nan_outside = 0;
    for (auto v : shifted.vertices())
      if (st[v] & kMapOutsideVolume) nan_outside += std::isnan(hu[v]);
    CHECK(nan_outside == r.vertices_outside_volume);
    CHECK(r.stats[2].missing >= r.vertices_outside_volume);
  }

  SECTION("1 and 2 threads give identical bytes") {
    auto run = [&](int threads) {
      ThreadLimit limit(threads);
      Mesh m = closed;
      MapTextureOptions o;
      o.criteria = {MapCriterion::Euclidean, MapCriterion::Internal, MapCriterion::External,
                    MapCriterion::Normal};
      map_texture(m, img, o);
      std::vector<float> out;
      for (const char* name : {prop::hu_euclidean, prop::hu_internal, prop::hu_external, prop::hu_normal,
                               prop::dist_internal_mm, prop::dist_external_mm}) {
        auto pm = m.property_map<VertexIndex, float>(name).first;
        for (auto v : m.vertices()) out.push_back(pm[v]);
      }
      return out;
    };
    const auto a = run(1), b = run(2);
    REQUIRE(a.size() == b.size());
    CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
  }
}

TEST_CASE("map_texture: percentiles by selection equal those of a sorted copy", "[algorithms][map]") {
  std::mt19937_64 rng(17);
  for (std::size_t n = 1; n <= 60; ++n)
    for (int rep = 0; rep < 5; ++rep) {
      std::vector<double> v(n);
      for (auto& x : v) x = double(rng() % 20);  // many ties
      std::vector<double> sorted = v;
      std::sort(sorted.begin(), sorted.end());
      auto pct = [&](double p) {
        const double pos = p / 100.0 * double(n - 1);
        const std::size_t a = std::size_t(std::floor(pos));
        const std::size_t b = std::min(a + 1, n - 1);
        return sorted[a] + (pos - double(a)) * (sorted[b] - sorted[a]);
      };
      const auto s = describe_values(v);
      INFO("n " << n);
      REQUIRE(s.p5 == Approx(pct(5)).margin(1e-12));
      REQUIRE(s.median == Approx(pct(50)).margin(1e-12));
      REQUIRE(s.p95 == Approx(pct(95)).margin(1e-12));
    }
}

// From 4096 values on the percentiles come from a bucket selection: the same values, exactly.
TEST_CASE("map_texture: percentiles of large samples equal those of a sorted copy", "[algorithms][map]") {
  std::mt19937_64 rng(23);
  auto check = [](std::vector<double> v) {
    std::vector<double> sorted;
    for (double x : v)
      if (!std::isnan(x)) sorted.push_back(x);
    std::sort(sorted.begin(), sorted.end());
    const std::size_t n = sorted.size();
    auto pct = [&](double p) {
      const double pos = p / 100.0 * double(n - 1);
      const std::size_t a = std::size_t(std::floor(pos));
      const std::size_t b = std::min(a + 1, n - 1);
      return sorted[a] + (pos - double(a)) * (sorted[b] - sorted[a]);
    };
    const auto s = describe_values(std::move(v));
    REQUIRE(s.valid == std::int64_t(n));
    REQUIRE(s.p5 == pct(5));
    REQUIRE(s.median == pct(50));
    REQUIRE(s.p95 == pct(95));
  };
  for (std::size_t n : {4095, 4096, 4097, 10000, 140935}) {
    INFO("n " << n);
    std::vector<double> hu(n), cont(n), skew(n), two(n);
    for (std::size_t i = 0; i < n; ++i) {
      hu[i] = double(int(rng() % 1400) - 200);                                  // CT grey levels: many ties
      cont[i] = std::ldexp(double(rng() >> 11), -53) * 3.0 - 1.0;               // continuous
      skew[i] = i == n / 2 ? 1e12 : (i % 3 == 0 ? -7.25 : double(rng() % 50));  // one far outlier
      two[i] = i % 2 ? 1.0 : 0.0;
    }
    hu[7] = std::nan("");
    check(hu);
    check(cont);
    check(skew);
    check(two);
    std::vector<double> with_inf = cont;
    with_inf[3] = std::numeric_limits<double>::infinity();
    check(with_inf);
    check(std::vector<double>(n, 42.0));
  }
}

TEST_CASE("map_texture: statistics and intensity normalisation", "[algorithms][map]") {
  const auto s = describe_values({4, 1, std::nan(""), 3, 2, 5});
  CHECK(s.valid == 5);
  CHECK(s.missing == 1);
  CHECK(s.mean == Approx(3.0));
  CHECK(s.median == Approx(3.0));
  CHECK(s.p5 == Approx(1.2));
  CHECK(s.p95 == Approx(4.8));
  CHECK(s.std == Approx(std::sqrt(2.5)));
  const Grid g = Grid::axis_aligned({101, 1, 1}, Vec3(1, 1, 1));
  ImageVolume ramp(g);
  for (int i = 0; i <= 100; ++i) ramp.data[std::size_t(i)] = float(10 * i + 50);
  NormalizeOptions mm{NormalizeOptions::Method::MinMax};
  const auto n = normalize_intensities(ramp, mm);
  CHECK(n.data.front() == 0.f);
  CHECK(n.data.back() == 1.f);
  CHECK(n.data[50] == Approx(0.5));
  NormalizeOptions pc;
  pc.low_percentile = 10;
  pc.high_percentile = 90;
  const auto p = normalize_intensities(ramp, pc);
  CHECK(p.data[5] == 0.f);
  CHECK(p.data[95] == 1.f);
  CHECK(p.data[50] == Approx(0.5));
  REQUIRE_THROWS_AS(normalize_intensities(ImageVolume(g, 3.f)), InvalidInput);
  REQUIRE_THROWS_AS(parse_criteria("euclidean,bogus"), InvalidInput);
}

// The percentile window is type 7 (linear interpolation between order statistics), as describe_values: on
// 0, 10, 20, 40, …, 100 the 5th and 95th percentiles are 4.5 and 95.5 (the nearest order statistic gave 0
// and 100).
TEST_CASE("map_texture: normalisation window by interpolated percentiles", "[algorithms][map]") {
  const Grid g = Grid::axis_aligned({11, 1, 1}, Vec3(1, 1, 1));
  ImageVolume ramp(g);
  for (int i = 0; i <= 10; ++i) ramp.data[std::size_t(i)] = float(10 * i);
  ramp.data[3] = std::nanf("");  // not counted, and NaN in the output
  NormalizeOptions pc;
  pc.low_percentile = 5;
  pc.high_percentile = 95;
  // Finite values 0, 10, 20, 40, …, 100 (n = 10): h = 0.05·9 = 0.45 → 4.5; h = 0.95·9 = 8.55 → 95.5.
  const auto n = normalize_intensities(ramp, pc);
  const double lo = 4.5, hi = 95.5;
  for (int i : {0, 1, 2, 4, 5, 9, 10}) {
    INFO("voxel " << i);
    CHECK(n.data[std::size_t(i)] == Approx(std::clamp((10.0 * i - lo) / (hi - lo), 0.0, 1.0)).margin(1e-6));
  }
  CHECK(std::isnan(n.data[3]));
  CHECK(n.data[0] == 0.f);
  CHECK(n.data[10] == 1.f);
}

// What map_texture leaves on a mesh (exactly the properties map_texture.h documents, for every criterion
// set; nothing when it throws) and that parallel = false runs on the calling thread with the same bytes.
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <tbb/task_scheduler_observer.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/parallel.h"
#include "osteomap/core/property_names.h"
#include "support.h"

using namespace osteomap;

namespace {

struct Case {
  ImageVolume image;
  Mesh mesh;
};

// A noisy ball of radius 6 mm in a 1 mm image, and its surface.
const Case& ball_case() {
  static const Case c = [] {
    const Grid g = Grid::axis_aligned({24, 22, 20}, Vec3(1, 1, 1.2), Vec3(-11.5, -10.5, -11.4));
    LabelVolume mask(g, 0);
    ImageVolume img(g);
    std::mt19937_64 rng(9);
    for (std::int64_t lin = 0; lin < g.size(); ++lin) {
      const auto ijk = g.index3(lin);
      const double r = g.to_world(ijk[0], ijk[1], ijk[2]).norm();
      mask.data[std::size_t(lin)] = r < 6.0 ? 1 : 0;
      img.data[std::size_t(lin)] = float(r < 5 ? 220 : r < 6.5 ? 1000 : 40) + float(rng() % 11);
    }
    return Case{std::move(img), *extract_surfaces(mask).surfaces.at(0).mesh};
  }();
  return c;
}

std::vector<std::string> vertex_properties(const Mesh& m) {
  return m.properties<VertexIndex>();
}

// The documented list (map_texture.h), appended to the properties the mesh had before.
std::vector<std::string> documented(std::vector<std::string> before,
                                    const std::vector<MapCriterion>& criteria) {
  auto add = [&](const std::string& n) {
    if (std::find(before.begin(), before.end(), n) == before.end()) before.push_back(n);
  };
  add(prop::map_status);
  bool normal = false;
  for (MapCriterion c : criteria) {
    add(std::string("v:hu_") + to_string(c));
    add(std::string("v:dist_") + to_string(c) + "_mm");
    add(std::string("v:voxel_") + to_string(c));
    normal |= c == MapCriterion::Normal;
  }
  if (normal) add(prop::vertex_normal);
  return before;
}

// Every non-empty criterion set, in two orders.
std::vector<std::vector<MapCriterion>> criterion_sets() {
  const MapCriterion all[4] = {MapCriterion::Euclidean, MapCriterion::Internal, MapCriterion::External,
                               MapCriterion::Normal};
  std::vector<std::vector<MapCriterion>> out;
  for (int mask = 1; mask < 16; ++mask) {
    std::vector<MapCriterion> s;
    for (int b = 0; b < 4; ++b)
      if (mask >> b & 1) s.push_back(all[b]);
    out.push_back(s);
    if (s.size() > 1) out.emplace_back(s.rbegin(), s.rend());
  }
  return out;
}

std::string names(const std::vector<MapCriterion>& s) {
  std::string out;
  for (MapCriterion c : s) out += std::string(out.empty() ? "" : ",") + to_string(c);
  return out;
}

// Every byte of every vertex property of the mesh (float, int, Vector_3), in property order.
std::vector<unsigned char> property_bytes(const Mesh& m) {
  std::vector<unsigned char> out;
  auto put = [&](const void* p, std::size_t n) {
    out.insert(out.end(), static_cast<const unsigned char*>(p), static_cast<const unsigned char*>(p) + n);
  };
  for (const auto& name : vertex_properties(m)) {
    put(name.data(), name.size());
    if (auto f = m.property_map<VertexIndex, float>(name); f.second) {
      for (auto v : m.vertices()) put(&f.first[v], sizeof(float));
    } else if (auto i = m.property_map<VertexIndex, int>(name); i.second) {
      for (auto v : m.vertices()) put(&i.first[v], sizeof(int));
    } else if (auto n = m.property_map<VertexIndex, Vector3>(name); n.second) {
      for (auto v : m.vertices()) {
        const double x[3] = {n.first[v].x(), n.first[v].y(), n.first[v].z()};
        put(x, sizeof x);
      }
    }
  }
  return out;
}

// Counts the worker threads that join an arena.
class WorkerCount : public tbb::task_scheduler_observer {
 public:
  explicit WorkerCount(tbb::task_arena& a) : tbb::task_scheduler_observer(a) { observe(true); }
  ~WorkerCount() override { observe(false); }
  void on_scheduler_entry(bool is_worker) override { workers_ += is_worker; }
  int workers() const { return workers_; }

 private:
  std::atomic<int> workers_{0};
};

}  // namespace

TEST_CASE("map_texture: the mesh carries exactly the documented properties", "[algorithms][map]") {
  const Case& c = ball_case();
  for (const auto& criteria : criterion_sets()) {
    INFO("criteria " << names(criteria));
    Mesh m = c.mesh;
    m.add_property_map<VertexIndex, int>(prop::label, 7);  // a property of the caller's: kept
    const auto before = vertex_properties(m);
    const auto faces_before = m.properties<FaceIndex>(), halfedges_before = m.properties<HalfedgeIndex>();
    MapTextureOptions o;
    o.criteria = criteria;
    map_texture(m, c.image, o);
    CHECK(vertex_properties(m) == documented(before, criteria));
    CHECK(m.properties<FaceIndex>() == faces_before);
    CHECK(m.properties<HalfedgeIndex>() == halfedges_before);
    CHECK(m.property_map<VertexIndex, int>(prop::map_status).second);
    for (MapCriterion q : criteria) {
      CHECK(m.property_map<VertexIndex, float>(hu_property(q)).second);
      CHECK(m.property_map<VertexIndex, int>(std::string("v:voxel_") + to_string(q)).second);
    }
  }
}

TEST_CASE("map_texture: a second call removes the stale criteria of the first", "[algorithms][map]") {
  const Case& c = ball_case();
  Mesh m = c.mesh;
  const auto before = vertex_properties(m);
  MapTextureOptions first;
  first.criteria = {MapCriterion::Normal, MapCriterion::Internal, MapCriterion::Euclidean};
  map_texture(m, c.image, first);
  MapTextureOptions second;
  second.criteria = {MapCriterion::External, MapCriterion::Internal};
  map_texture(m, c.image, second);
  // v:normal_out stays (it may be the caller's; it is still the normal of this geometry), the normal and
  // euclidean triples go; the internal triple keeps its place, the external one is appended.
  std::vector<std::string> want = before;
  for (const char* n : {prop::map_status, prop::hu_internal, "v:dist_internal_mm", "v:voxel_internal",
                        prop::vertex_normal, prop::hu_external, "v:dist_external_mm", "v:voxel_external"})
    want.push_back(n);
  CHECK(vertex_properties(m) == want);
  // The same values as a single call with the second criteria.
  Mesh once = c.mesh;
  map_texture(once, c.image, second);
  for (const char* n : {prop::hu_internal, prop::hu_external, "v:dist_external_mm"}) {
    const auto a = m.property_map<VertexIndex, float>(n).first,
               b = once.property_map<VertexIndex, float>(n).first;
    std::int64_t differ = 0;
    for (auto v : m.vertices()) differ += std::memcmp(&a[v], &b[v], sizeof(float)) != 0;
    CHECK(differ == 0);
  }
}

TEST_CASE("map_texture: a call that throws leaves the mesh's properties as they were", "[algorithms][map]") {
  const Case& c = ball_case();
  Mesh m = c.mesh;
  MapTextureOptions o;
  o.criteria = {MapCriterion::External, MapCriterion::Normal};
  map_texture(m, c.image, o);  // earlier results that must survive the failing calls
  const auto props = vertex_properties(m);
  const auto bytes = property_bytes(m);
  SECTION("every vertex outside the image") {
    Mesh far = m;
    for (auto v : far.vertices()) {
      const auto& p = far.point(v);
      far.point(v) = Point3(p.x() + 500.0, p.y(), p.z());
    }
    REQUIRE_THROWS_AS(map_texture(far, c.image), InvalidInput);
    CHECK(vertex_properties(far) == props);
    CHECK(property_bytes(far) == bytes);
  }
  SECTION("exact inside test on an open mesh") {
    Mesh open = m;
    CGAL::Euler::remove_face(open.halfedge(*open.faces().begin()), open);
    MapTextureOptions exact;
    exact.inside.method = InsideMethod::Exact;
    REQUIRE_THROWS_AS(map_texture(open, c.image, exact), TopologyError);
    CHECK(vertex_properties(open) == props);
    CHECK(property_bytes(open) == bytes);
  }
}

// The observer sees the workers of its arena: two tasks that wait (up to 10 s) for each other to run.
TEST_CASE("map_texture: the worker observer of the tests sees workers", "[algorithms][map]") {
  if (hardware_threads() < 2) return;
  tbb::task_arena arena(2);
  WorkerCount count(arena);
  std::atomic<int> running{0};
  arena.execute([&] {
    tbb::parallel_for(
        0, 2,
        [&](int) {
          ++running;
          const auto t0 = std::chrono::steady_clock::now();
          while (running < 2 && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(10))
            std::this_thread::yield();
        },
        tbb::simple_partitioner());
  });
  CHECK(count.workers() > 0);
}

// Regression (issue 11): parallel = false was ignored (the index positions, the side bits, the statistics and
// the inside classifier ran on TBB's workers).
TEST_CASE("map_texture: parallel = false runs on the calling thread, same bytes", "[algorithms][map]") {
  const Case& c = ball_case();
  for (InsideMethod method : {InsideMethod::Exact, InsideMethod::Winding}) {
    INFO("inside " << to_string(method));
    MapTextureOptions o;
    o.criteria = {MapCriterion::Euclidean, MapCriterion::Internal, MapCriterion::External,
                  MapCriterion::Normal};
    o.inside.method = method;
    auto run = [&](bool parallel, int& workers) {
      tbb::task_arena arena(2);
      WorkerCount count(arena);
      Mesh m = c.mesh;
      MapTextureOptions oo = o;
      oo.parallel = parallel;
      MapTextureResult r;
      arena.execute([&] { r = map_texture(m, c.image, oo); });
      workers = count.workers();
      auto bytes = property_bytes(m);
      for (const auto& s : r.stats) {
        const double x[5] = {s.mean, s.median, s.std, s.p5, s.p95};
        bytes.insert(bytes.end(), reinterpret_cast<const unsigned char*>(x),
                     reinterpret_cast<const unsigned char*>(x) + sizeof x);
      }
      return bytes;
    };
    int serial_workers = -1, parallel_workers = -1;  // the latter may be 0 on a loaded machine
    const auto serial = run(false, serial_workers);
    const auto parallel = run(true, parallel_workers);
    CHECK(serial_workers == 0);
    CHECK(serial == parallel);
  }
}

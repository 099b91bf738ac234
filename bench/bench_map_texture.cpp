// Performance of map_texture: the three criteria (euclidean, internal, external) onto a ≈140k-vertex closed
// mesh in a 256³ volume, inside classification included.
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/parallel.h"

using namespace osteomap;

namespace {

struct Case {
  ImageVolume image;
  std::shared_ptr<Mesh> mesh;
};

const Case& sphere_case() {
  static const Case c = [] {
    const Grid g = Grid::axis_aligned({256, 256, 256}, Vec3(0.8, 0.8, 0.8));
    const Vec3 centre = g.to_world(Vec3(127.3, 128.1, 127.7));
    LabelVolume mask(g, 0);
    ImageVolume img(g);
    std::mt19937_64 rng(1);
    for (std::int64_t k = 0; k < 256; ++k)
      for (std::int64_t j = 0; j < 256; ++j)
        for (std::int64_t i = 0; i < 256; ++i) {
          const double r = (g.to_world(i, j, k) - centre).norm();
          // A bumpy ball (r ≈ 62 mm, ≈ 140k vertices) so that the surface is not a perfect sphere.
          const Vec3 d = g.to_world(i, j, k) - centre;
          const double bump = 3.0 * std::sin(d[0] / 9.0) * std::cos(d[1] / 11.0);
          mask.at(i, j, k) = r < 62.0 + bump ? 1 : 0;
          img.at(i, j, k) = float(r < 58 ? 220 : r < 64 ? 1000 : 40) + float(int(rng() % 41) - 20);
        }
    Case out{std::move(img), extract_surfaces(mask).surfaces.at(0).mesh};
    return out;
  }();
  return c;
}

void BM_map_three_criteria_256_nocopy(benchmark::State& state) {
  const Case& c = sphere_case();
  ThreadLimit limit(int(state.range(0)));
  MapTextureOptions o;
  o.inside.method = InsideMethod::Exact;
  Mesh m = *c.mesh;
  for (auto _ : state) {
    auto r = map_texture(m, c.image, o);
    benchmark::DoNotOptimize(r);
  }
  state.counters["vertices"] = double(c.mesh->number_of_vertices());
}

void BM_map_auto_inside_256(benchmark::State& state) {
  const Case& c = sphere_case();
  ThreadLimit limit(int(state.range(0)));
  MapTextureOptions o;  // auto: checks closedness, manifoldness and self-intersections first
  Mesh m = *c.mesh;
  for (auto _ : state) {
    auto r = map_texture(m, c.image, o);
    benchmark::DoNotOptimize(r);
  }
}

// The robust criteria (issue 15): internal_deep and external_deep (δ = one voxel), their own search and an
// AABB distance query per candidate tested.
void BM_map_deep_criteria_256(benchmark::State& state) {
  const Case& c = sphere_case();
  ThreadLimit limit(int(state.range(0)));
  MapTextureOptions o;
  o.inside.method = InsideMethod::Exact;
  o.criteria = {MapCriterion::InternalDeep, MapCriterion::ExternalDeep};
  Mesh m = *c.mesh;
  for (auto _ : state) {
    auto r = map_texture(m, c.image, o);
    benchmark::DoNotOptimize(r);
  }
}

// Euclidean alone, ties broken toward the inside (needs the inside test).
void BM_map_euclidean_ties_inside_256(benchmark::State& state) {
  const Case& c = sphere_case();
  ThreadLimit limit(int(state.range(0)));
  MapTextureOptions o;
  o.inside.method = InsideMethod::Exact;
  o.criteria = {MapCriterion::Euclidean};
  o.euclidean_ties = state.range(1) ? EuclideanTies::Inside : EuclideanTies::LowestIndex;
  Mesh m = *c.mesh;
  for (auto _ : state) {
    auto r = map_texture(m, c.image, o);
    benchmark::DoNotOptimize(r);
  }
}

}  // namespace

BENCHMARK(BM_map_deep_criteria_256)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_map_euclidean_ties_inside_256)
    ->Args({2, 0})
    ->Args({2, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_map_three_criteria_256_nocopy)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinWarmUpTime(0.3);
BENCHMARK(BM_map_auto_inside_256)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_MAIN();

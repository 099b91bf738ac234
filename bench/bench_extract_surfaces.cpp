// Performance of extract_surfaces: every label of a 512×512×300 label map holding 20 bone-sized labels
// (ellipsoids with a through-hole and a process, 0.5–1 mm voxels), default settings.
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/core/parallel.h"

using namespace osteomap;

namespace {

const LabelVolume& big_label_map() {
  static const LabelVolume v = [] {
    const Grid g = Grid::axis_aligned({512, 512, 300}, Vec3(0.7, 0.7, 1.0));
    LabelVolume out(g, 0);
    std::mt19937_64 rng(5);
    for (int l = 1; l <= 20; ++l) {
      // 4 × 5 layout in the x–y plane, staggered in z; radii 14–22 voxels.
      const Vec3 c(60.0 + 100.0 * ((l - 1) % 4), 50.0 + 100.0 * ((l - 1) / 4 % 5), 60.0 + 9.0 * l);
      const Vec3 r(14.0 + double(rng() % 8), 12.0 + double(rng() % 8), 16.0 + double(rng() % 10));
      for (std::int64_t k = std::int64_t(c[2] - r[2] - 1); k <= std::int64_t(c[2] + r[2] + 1); ++k)
        for (std::int64_t j = std::int64_t(c[1] - r[1] - 25); j <= std::int64_t(c[1] + r[1] + 1); ++j)
          for (std::int64_t i = std::int64_t(c[0] - r[0] - 1); i <= std::int64_t(c[0] + r[0] + 1); ++i) {
            const Vec3 d = (Vec3(double(i), double(j), double(k)) - c).cwiseQuotient(r);
            const bool body = d.squaredNorm() <= 1.0 && std::hypot(d[0], d[2]) > 0.25;  // hole along y
            const bool process =
                std::abs(d[0]) < 0.2 && std::abs(d[2]) < 0.3 && d[1] < 0 && d[1] > -(r[1] + 24) / r[1];
            if (body || process) out.at(i, j, k) = l;
          }
    }
    return out;
  }();
  return v;
}

void BM_extract_20_labels_512x512x300(benchmark::State& state) {
  const auto& v = big_label_map();
  ThreadLimit limit(int(state.range(0)));
  std::int64_t faces = 0;
  for (auto _ : state) {
    auto res = extract_surfaces(v);
    faces = 0;
    for (auto& s : res.surfaces) faces += s.stats.faces;
    benchmark::DoNotOptimize(res);
  }
  state.counters["faces"] = double(faces);
}

}  // namespace

BENCHMARK(BM_extract_20_labels_512x512x300)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinWarmUpTime(0.5);
BENCHMARK_MAIN();

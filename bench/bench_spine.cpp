// Performance of `osteomap spine`, from files to vertebrae.csv:
// - BM_spine_phantom_cli/<threads>: the spine phantom (L1–L5, 0.5×0.5×1 mm, 219×240×170 voxels, fractured L2,
//   osteoporotic L4; generated and written once, untimed) through the `osteomap spine` program, as a user
//   runs it: read CT and mask, surfaces, estimated body centroids, texture mapping (euclidean, internal,
//   external), densities and T1–T3, region statistics, outliers, then every output (vertebrae.csv,
//   regions.csv, summary.json, 5 meshes as PLY + VTK, 8 SVG plots);
// - BM_spine_phantom_library/<threads>: the same in-process without the outputs, split into phases
//   (read_ms, analyse_ms; counters in ms per iteration).
// The VerSe-sized case (512×512×600, 20 vertebrae) is bench_map_verse_sized's BM_verse_spine_cli.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/spine.h"
#include "osteomap/algorithms/spine_dataset.h"
#include "osteomap/algorithms/spine_outliers.h"
#include "osteomap/core/parallel.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/phantom_io.h"

using namespace osteomap;
namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

struct PhantomFiles {
  fs::path dir;
  std::string ct, mask;
  ~PhantomFiles() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

const PhantomFiles& phantom_files() {
  static const PhantomFiles f = [] {
    PhantomFiles p;
    p.dir = fs::temp_directory_path() / ("osteomap_bench_spine_" + std::to_string(::getpid()));
    fs::remove_all(p.dir);
    SpinePhantomOptions o;
    o.fractured = {"L2"};
    o.osteoporotic = {"L4"};
    io::write_spine_phantom(make_spine_phantom(o), (p.dir / "phantom").string());
    p.ct = (p.dir / "phantom" / "phantom_ct.nii.gz").string();
    p.mask = (p.dir / "phantom" / "phantom_seg-vert_msk.nii.gz").string();
    return p;
  }();
  return f;
}

void BM_spine_phantom_cli(benchmark::State& state) {
  const PhantomFiles& f = phantom_files();
  const std::string out = (f.dir / "out").string();
  const std::string cmd = std::string("\"") + OSTEOMAP_EXE + "\" --quiet --threads " +
                          std::to_string(state.range(0)) + " spine --image \"" + f.ct + "\" --labels \"" +
                          f.mask + "\" --out \"" + out + "\" >/dev/null";
  if (std::system(cmd.c_str()) != 0) state.SkipWithError("osteomap spine failed");  // warm-up
  for (auto _ : state)
    if (std::system(cmd.c_str()) != 0) state.SkipWithError("osteomap spine failed");
}

void BM_spine_phantom_library(benchmark::State& state) {
  const PhantomFiles& f = phantom_files();
  ThreadLimit limit(int(state.range(0)));
  double read_ms = 0, analyse_ms = 0;
  auto once = [&] {
    auto t = Clock::now();
    const ImageVolume ct = io::read_image(f.ct);
    const LabelVolume mask = io::read_labels(f.mask);
    const double r = ms_since(t);
    t = Clock::now();
    const SpineAnalysis a = analyse_spine(ct, mask);
    std::vector<SpineCaseResult> cases(1);
    cases[0].analysis = a;
    score_spine_outliers(cases, {}, a.criteria, LabelConvention::Verse);
    benchmark::DoNotOptimize(cases);
    return std::pair<double, double>(r, ms_since(t));
  };
  once();  // warm-up
  for (auto _ : state) {
    const auto [r, a] = once();
    read_ms += r;
    analyse_ms += a;
  }
  state.counters["read_ms"] = benchmark::Counter(read_ms, benchmark::Counter::kAvgIterations);
  state.counters["analyse_ms"] = benchmark::Counter(analyse_ms, benchmark::Counter::kAvgIterations);
}

}  // namespace

BENCHMARK(BM_spine_phantom_cli)->Arg(1)->Arg(2)->Iterations(3)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_spine_phantom_library)
    ->Arg(1)
    ->Arg(2)
    ->Iterations(3)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_MAIN();

// Performance of `osteomap followup`, from files to outputs, on ten bone pairs of the wrist phantom
// (default options: 245×127×131 voxels of 0.4×0.4×0.8 mm per exam, labels 1–10 = the eight carpals, radius
// and ulna, four erosion sites and one healing site among them; generated and written once, untimed):
// - BM_followup_cli/<threads>: the `osteomap followup --only 1,…,10` program as a user runs it: read both
//   exams, extract 2 × 10 surfaces, district alignment, per-bone registration, Hausdorff distance, signed
//   distances, both texture mappings, integration, sites, then bones.csv, sites.csv, summary.json and
//   10 meshes as PLY + VTK;
// - BM_followup_library/<threads>: analyse_followup in-process on the images in memory (no reading, no
//   writing), with the vertices of the 10 follow-up surfaces as a counter;
// - BM_intensity_refinement/<threads>: refine_rigid_intensity alone for the 10 bones, from their surface
//   ICP transforms (computed once, untimed), with the region voxels as a counter; its share of the above.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "osteomap/algorithms/followup.h"
#include "osteomap/algorithms/register_intensity.h"
#include "osteomap/algorithms/wrist_phantom.h"
#include "osteomap/core/parallel.h"
#include "osteomap/io/phantom_io.h"

using namespace osteomap;
namespace fs = std::filesystem;

namespace {

struct WristFiles {
  fs::path dir;
  WristPhantom phantom;
  ~WristFiles() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

const WristFiles& wrist_files() {
  static const WristFiles f = [] {
    WristFiles w;
    w.dir = fs::temp_directory_path() / ("osteomap_bench_followup_" + std::to_string(::getpid()));
    fs::remove_all(w.dir);
    w.phantom = make_wrist_phantom();
    io::write_wrist_phantom(w.phantom, w.dir.string());
    return w;
  }();
  return f;
}

void BM_followup_cli(benchmark::State& state) {
  const WristFiles& f = wrist_files();
  const std::string d = f.dir.string();
  const std::string cmd =
      std::string("\"") + OSTEOMAP_EXE + "\" --quiet --threads " + std::to_string(state.range(0)) +
      " followup --baseline-image \"" + d + "/baseline_image.nii.gz\" --baseline-labels \"" + d +
      "/baseline_labels.nii.gz\" --followup-image \"" + d + "/followup_image.nii.gz\" --followup-labels \"" +
      d + "/followup_labels.nii.gz\" --only 1,2,3,4,5,6,7,8,9,10 --out \"" + d + "/out\" >/dev/null";
  if (std::system(cmd.c_str()) != 0) state.SkipWithError("osteomap followup failed");  // warm-up
  for (auto _ : state)
    if (std::system(cmd.c_str()) != 0) state.SkipWithError("osteomap followup failed");
}

void BM_followup_library(benchmark::State& state) {
  const WristPhantom& p = wrist_files().phantom;
  ThreadLimit limit(int(state.range(0)));
  FollowupOptions o;
  o.only = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  auto once = [&] {
    return analyse_followup(p.baseline_image, p.baseline_labels, p.followup_image, p.followup_labels, o);
  };
  std::int64_t vertices = 0;
  for (const auto& b : once().bones) vertices += b.followup_surface.vertices;  // warm-up
  for (auto _ : state) benchmark::DoNotOptimize(once());
  state.counters["vertices"] = double(vertices);
}

void BM_intensity_refinement(benchmark::State& state) {
  const WristPhantom& p = wrist_files().phantom;
  FollowupOptions o;
  o.only = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  o.intensity_refinement = false;
  static const FollowupResult surface =
      analyse_followup(p.baseline_image, p.baseline_labels, p.followup_image, p.followup_labels, o);
  ThreadLimit limit(int(state.range(0)));
  std::int64_t voxels = 0;
  for (auto _ : state) {
    voxels = 0;
    for (const auto& b : surface.bones) {
      const auto r = refine_rigid_intensity(p.baseline_image, p.baseline_labels, p.followup_image,
                                            p.followup_labels, b.label, b.registration.transform);
      if (!r.ok()) state.SkipWithError(("refinement failed: " + r.reason).c_str());
      voxels += r.voxels;
      benchmark::DoNotOptimize(r.transform);
    }
  }
  state.counters["voxels"] = double(voxels);
}

}  // namespace

BENCHMARK(BM_intensity_refinement)
    ->Arg(1)
    ->Arg(2)
    ->Iterations(5)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_followup_cli)->Arg(1)->Arg(2)->Iterations(3)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_followup_library)->Arg(1)->Arg(2)->Iterations(3)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_MAIN();

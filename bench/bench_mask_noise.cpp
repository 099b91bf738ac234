// Performance of perturb_mask (every model at one level) and mask_agreement, on a 256³ mask holding 10
// labels (ellipsoids, 0.8 × 0.8 × 1 mm, stacked in pairs that touch) and on the spine phantom's mask
// (0.5 × 0.5 × 1 mm, L1–L5 touching nothing), and on two real masks of ../shared/data (or
// $OSTEOMAP_SHARED_DATA; skipped when absent): TotalSegmentator's 3 mm vertebrae and VerSe sub-verse004.
// Counters: voxels changed, the mean Dice and the largest Hausdorff distance (mm) of the perturbed labels
// against the clean mask.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <random>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/mask_noise.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/core/parallel.h"
#include "osteomap/io/nifti.h"

using namespace osteomap;

namespace {

const LabelVolume& ten_labels_256() {
  static const LabelVolume v = [] {
    const Grid g = Grid::axis_aligned({256, 256, 256}, Vec3(0.8, 0.8, 1.0));
    LabelVolume out(g, 0);
    std::mt19937_64 rng(3);
    for (int l = 1; l <= 10; ++l) {
      // Five columns of two labels: label 2c+1 above 2c+2, touching along a plane (each voxel to the
      // nearer ellipsoid).
      const int col = (l - 1) / 2;
      const Vec3 c(45.0 + 50.0 * (col % 4), 60.0 + 110.0 * (col / 4), 128.0 + ((l % 2) ? -22.0 : 22.0));
      const Vec3 r(16.0 + double(rng() % 8), 14.0 + double(rng() % 8), 26.0);
      for (std::int64_t k = std::int64_t(c[2] - r[2] - 1); k <= std::int64_t(c[2] + r[2] + 1); ++k)
        for (std::int64_t j = std::int64_t(c[1] - r[1] - 1); j <= std::int64_t(c[1] + r[1] + 1); ++j)
          for (std::int64_t i = std::int64_t(c[0] - r[0] - 1); i <= std::int64_t(c[0] + r[0] + 1); ++i) {
            if (!g.contains(i, j, k)) continue;
            const Vec3 d = (Vec3(double(i), double(j), double(k)) - c).cwiseQuotient(r);
            const bool nearer = (l % 2) ? k < 128 : k >= 128;
            if (d.squaredNorm() <= 1.0 && nearer) out.at(i, j, k) = l;
          }
    }
    return out;
  }();
  return v;
}

const LabelVolume& phantom_mask() {
  static const LabelVolume v = make_spine_phantom().labels;
  return v;
}

//! A real mask of ../shared/data (empty when absent): 0 = TotalSegmentator 3 mm vertebrae, 1 = VerSe
//! sub-verse004 (1 × 1 × 2 mm, PIR, oblique).
const LabelVolume& real_mask(int which) {
  static const std::array<LabelVolume, 2> v = [] {
    std::string d;
    if (const char* e = std::getenv("OSTEOMAP_SHARED_DATA")) d = e;
    for (const char* c : {"../shared/data", "../../shared/data", "/work/shared/data"})
      if (d.empty() && std::filesystem::is_directory(c)) d = c;
    std::array<LabelVolume, 2> out;
    const char* files[2] = {"/totalsegmentator/example_ct_vertebrae.nii.gz",
                            "/verse/sub-verse004_seg-vert_msk.nii.gz"};
    for (int i = 0; i < 2; ++i) try {
        out[std::size_t(i)] = io::read_labels(d + files[i]);
      } catch (const std::exception&) {
      }
    return out;
  }();
  return v[std::size_t(which)];
}

double level_of(MaskNoiseModel m) {
  switch (m) {
    case MaskNoiseModel::BoundaryFlips:
      return 0.2;
    case MaskNoiseModel::SurfaceOffset:
      return 0.5;
    case MaskNoiseModel::Dilate6:
    case MaskNoiseModel::Dilate26:
    case MaskNoiseModel::Erode6:
    case MaskNoiseModel::Erode26:
      return 1;
    case MaskNoiseModel::Islands:
    case MaskNoiseModel::Cavities:
      return 3;
    case MaskNoiseModel::SmoothDisplacement:
      return 1.0;
    case MaskNoiseModel::ContactSwaps:
      return 2.0;
    case MaskNoiseModel::SliceDropout:
      return 0.1;
  }
  return 0;
}

void run(benchmark::State& state, const LabelVolume& mask) {
  const auto model = MaskNoiseModel(state.range(0));
  ThreadLimit limit(int(state.range(1)));
  MaskNoiseOptions o;
  o.model = model;
  o.level = level_of(model);
  MaskNoiseResult r;
  for (auto _ : state) {
    r = perturb_mask(mask, o);
    benchmark::DoNotOptimize(r.mask.data.data());
  }
  double dice = 0.0, hd = 0.0;
  const std::vector<int> labels = labels_present(mask);
  for (int l : labels) {
    const MaskAgreement a = mask_agreement(mask, r.mask, l);
    dice += a.dice / double(labels.size());
    hd = std::max(hd, a.hausdorff_mm);
  }
  state.counters["changed"] = double(r.voxels_changed);
  state.counters["dice_mean"] = dice;
  state.counters["hausdorff_max_mm"] = hd;
  state.SetLabel(std::string(to_string(model)) + " " + std::to_string(o.level).substr(0, 4));
}

void BM_perturb_256cube_10labels(benchmark::State& state) {
  run(state, ten_labels_256());
}
void BM_perturb_spine_phantom(benchmark::State& state) {
  run(state, phantom_mask());
}

void BM_perturb_real_totalseg_3mm(benchmark::State& state) {
  if (real_mask(0).data.empty()) return state.SkipWithError("../shared/data absent");
  run(state, real_mask(0));
}
void BM_perturb_real_verse004(benchmark::State& state) {
  if (real_mask(1).data.empty()) return state.SkipWithError("../shared/data absent");
  run(state, real_mask(1));
}

void BM_mask_agreement(benchmark::State& state) {
  const LabelVolume& mask = state.range(0) == 0 ? ten_labels_256() : phantom_mask();
  ThreadLimit limit(int(state.range(1)));
  MaskNoiseOptions o;
  o.level = 0.2;  // boundary flips
  const LabelVolume noisy = perturb_mask(mask, o).mask;
  const std::vector<int> labels = labels_present(mask);
  for (auto _ : state)
    for (int l : labels) benchmark::DoNotOptimize(mask_agreement(mask, noisy, l));
  state.SetLabel(state.range(0) == 0 ? "256^3, 10 labels, all labels" : "spine phantom, 5 labels");
}

void model_args(benchmark::internal::Benchmark* b) {
  for (int m = 0; m < int(all_mask_noise_models().size()); ++m) b->Args({m, 2});
}

}  // namespace

BENCHMARK(BM_perturb_256cube_10labels)
    ->Apply(model_args)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(2);
BENCHMARK(BM_perturb_spine_phantom)
    ->Apply(model_args)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(2);
BENCHMARK(BM_perturb_real_totalseg_3mm)
    ->Apply(model_args)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(2);
BENCHMARK(BM_perturb_real_verse004)
    ->Apply(model_args)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(2);
BENCHMARK(BM_mask_agreement)
    ->Args({0, 2})
    ->Args({1, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(2);
BENCHMARK_MAIN();

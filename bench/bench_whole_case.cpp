// Whole cases from files to results (issue 16): `osteomap map` and `osteomap spine` run as a user runs them
// (the program, one process per run), on real anatomy at several resolutions, with the stage profile of each
// run (summary.json `stages_ms`) as counters, the peak memory of the process, and the floors the stages are
// judged against (inflating the inputs, writing the outputs' bytes).
//
// The cases are built once from ../shared/data/totalsegmentator (or $OSTEOMAP_SHARED_DATA): example_ct (HU,
// 122×101×112 at 3 mm) resampled trilinearly, and its masks by nearest neighbour, to 3/f mm for f = 2, 3, 4,
// 6 (1.5, 1.0, 0.75, 0.5 mm; f = 4 is the large case, 488×404×448). The CT is written as INT16
// .nii.gz, the masks as UINT8 .nii.gz: `bones` = the bone labels of example_seg_fast_force_split (vertebrae,
// sacrum, hips, femora, ribs; its organs dropped), `vertebrae` = example_ct_vertebrae. The grids keep the
// extent of the 3 mm grid: voxel i of the fine grid is at index (i + 0.5)/f − 0.5 of the coarse one. Without
// the data every benchmark is skipped. OSTEOMAP_BENCH_DIR=DIR keeps the cases there (they are reused), else a
// temporary folder.
//
// Benchmarks (Args: f, threads):
//   BM_map_whole_case     osteomap --threads T map --image CT --labels BONES --out DIR
//   BM_spine_whole_case   osteomap --threads T spine --image CT --labels VERTEBRAE --convention totalseg
//   BM_floor_inflate_*    the inputs' gzip streams inflated into memory, nothing else (zlib, libdeflate)
//   BM_floor_touch        fresh memory for the command's voxels (8 bytes per voxel), written once
//   BM_floor_write        the map command's output bytes written to new files (one write per file)
#include <benchmark/benchmark.h>
#ifdef OSTEOMAP_HAVE_LIBDEFLATE
#include <libdeflate.h>
#endif
#include <fcntl.h>
#include <malloc.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "osteomap/io/nifti.h"

using namespace osteomap;
namespace fs = std::filesystem;

namespace {

fs::path shared_data() {
  if (const char* env = std::getenv("OSTEOMAP_SHARED_DATA")) return env;
  return fs::path(OSTEOMAP_SOURCE_DIR) / ".." / "shared" / "data";
}

fs::path work_dir() {
  static const fs::path dir = [] {
    if (const char* env = std::getenv("OSTEOMAP_BENCH_DIR")) {
      fs::create_directories(env);
      return fs::path(env);
    }
    char tmpl[] = "/tmp/osteomap_whole_case_XXXXXX";
    const char* d = ::mkdtemp(tmpl);
    return fs::path(d ? d : "/tmp");
  }();
  return dir;
}

//! The grid of `g` refined f times along each axis, over the same extent.
Grid refine(const Grid& g, int f) {
  Mat4 t = Mat4::Identity();
  for (int a = 0; a < 3; ++a) {
    t(a, a) = 1.0 / f;
    t(a, 3) = 0.5 / f - 0.5;
  }
  return Grid(Index3{g.nx() * f, g.ny() * f, g.nz() * f}, g.index_to_world() * t);
}

double coarse_index(std::int64_t i, int f) {
  return (double(i) + 0.5) / f - 0.5;
}

ImageVolume resample_trilinear(const ImageVolume& v, int f) {
  ImageVolume out(refine(v.grid, f));
  const std::int64_t n[3] = {v.grid.nx(), v.grid.ny(), v.grid.nz()};
  auto axis = [&](std::int64_t i, int a, std::int64_t& i0, std::int64_t& i1, double& w) {
    const double x = std::clamp(coarse_index(i, f), 0.0, double(n[a] - 1));
    i0 = std::int64_t(std::floor(x));
    i1 = std::min(i0 + 1, n[a] - 1);
    w = x - double(i0);
  };
  tbb::parallel_for(std::int64_t(0), out.grid.nz(), [&](std::int64_t k) {
    std::int64_t k0, k1, j0, j1, i0, i1;
    double wk, wj, wi;
    axis(k, 2, k0, k1, wk);
    for (std::int64_t j = 0; j < out.grid.ny(); ++j) {
      axis(j, 1, j0, j1, wj);
      for (std::int64_t i = 0; i < out.grid.nx(); ++i) {
        axis(i, 0, i0, i1, wi);
        auto lerp_i = [&](std::int64_t jj, std::int64_t kk) {
          return (1 - wi) * v.at(i0, jj, kk) + wi * v.at(i1, jj, kk);
        };
        const double a = (1 - wj) * lerp_i(j0, k0) + wj * lerp_i(j1, k0);
        const double b = (1 - wj) * lerp_i(j0, k1) + wj * lerp_i(j1, k1);
        out.at(i, j, k) = float((1 - wk) * a + wk * b);
      }
    }
  });
  return out;
}

LabelVolume resample_nearest(const LabelVolume& v, int f, const std::set<int>& keep) {
  LabelVolume out(refine(v.grid, f));
  auto near = [&](std::int64_t i, std::int64_t n) {
    return std::clamp<std::int64_t>(std::llround(coarse_index(i, f)), 0, n - 1);
  };
  tbb::parallel_for(std::int64_t(0), out.grid.nz(), [&](std::int64_t k) {
    for (std::int64_t j = 0; j < out.grid.ny(); ++j)
      for (std::int64_t i = 0; i < out.grid.nx(); ++i) {
        const int l = v.at(near(i, v.grid.nx()), near(j, v.grid.ny()), near(k, v.grid.nz()));
        out.at(i, j, k) = keep.empty() || keep.count(l) ? l : 0;
      }
  });
  return out;
}

struct CaseFiles {
  std::string ct, bones, vertebrae;
  double voxels = 0;
  bool ok = false;
};

//! The case refined f times (built on first use, reused when already in the work folder).
const CaseFiles& whole_case(int f) {
  static std::map<int, CaseFiles> cache;
  auto it = cache.find(f);
  if (it != cache.end()) return it->second;
  CaseFiles c;
  const fs::path src = shared_data() / "totalsegmentator";
  if (fs::exists(src / "example_ct.nii.gz")) {
    const fs::path dir = work_dir() / ("f" + std::to_string(f));
    fs::create_directories(dir);
    c.ct = (dir / "ct.nii.gz").string();
    c.bones = (dir / "bones.nii.gz").string();
    c.vertebrae = (dir / "vertebrae.nii.gz").string();
    const ImageVolume ct = io::read_image((src / "example_ct.nii.gz").string());
    c.voxels = double(ct.grid.size()) * f * f * f;
    if (!fs::exists(c.ct)) io::write_image(c.ct, resample_trilinear(ct, f), io::NiftiDatatype::Int16);
    // TotalSegmentator v2 `total` bone ids: 25–50 sacrum and vertebrae, 69/70 humeri, 75–78 femora and hips,
    // 92–116 ribs and sternum.
    std::set<int> bones;
    for (int l = 25; l <= 50; ++l) bones.insert(l);
    for (int l : {69, 70, 75, 76, 77, 78}) bones.insert(l);
    for (int l = 92; l <= 116; ++l) bones.insert(l);
    if (!fs::exists(c.bones))
      io::write_labels(
          c.bones,
          resample_nearest(io::read_labels((src / "example_seg_fast_force_split.nii.gz").string()), f, bones),
          io::NiftiDatatype::UInt8);
    if (!fs::exists(c.vertebrae))
      io::write_labels(
          c.vertebrae,
          resample_nearest(io::read_labels((src / "example_ct_vertebrae.nii.gz").string()), f, {}),
          io::NiftiDatatype::UInt8);
    c.ok = true;
  }
  return cache.emplace(f, c).first->second;
}

struct RunResult {
  int status = -1;
  double wall_ms = 0;
  double peak_rss_mb = 0;
};

//! Runs argv (stdout and stderr to /dev/null), returning its exit status, wall time and peak memory. A
//! child's peak resident size starts at what its address space held before exec (Linux records the old
//! address space's high-water mark at exec: for a fork, this process's resident size at the fork), so the
//! memory this process freed after building a case is first returned to the system (malloc_trim).
RunResult run(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  RunResult r;
  ::malloc_trim(0);
  const auto t0 = std::chrono::steady_clock::now();
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int null = ::open("/dev/null", O_WRONLY);
    ::dup2(null, 1);
    ::dup2(null, 2);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  if (pid > 0) {
    int status = 0;
    struct rusage ru {};
    if (::wait4(pid, &status, 0, &ru) == pid) {
      r.status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      r.peak_rss_mb = double(ru.ru_maxrss) / 1024.0;
    }
  }
  r.wall_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

//! summary.json's stages_ms of the last run, as counters.
void stage_counters(benchmark::State& state, const fs::path& out) {
  std::ifstream in(out / "summary.json");
  if (!in) return;
  const auto j = nlohmann::json::parse(in, nullptr, false);
  if (j.is_discarded() || !j.contains("provenance")) return;
  for (const auto& [stage, ms] : j["provenance"]["stages_ms"].items())
    state.counters[stage + "_ms"] = ms.get<double>();
}

void run_command(benchmark::State& state, const std::vector<std::string>& tail, const std::string& name) {
  const int f = int(state.range(0)), threads = int(state.range(1));
  const CaseFiles& c = whole_case(f);
  if (!c.ok) return state.SkipWithError("../shared/data/totalsegmentator absent");
  const fs::path out = work_dir() / (name + "_out_f" + std::to_string(f) + "_t" + std::to_string(threads));
  std::vector<std::string> args{OSTEOMAP_EXE, "--quiet", "--threads", std::to_string(threads)};
  for (const auto& t : tail)
    args.push_back(t == "CT" ? c.ct : t == "BONES" ? c.bones : t == "VERTEBRAE" ? c.vertebrae : t);
  args.insert(args.end(), {"--out", out.string()});
  fs::remove_all(out);
  RunResult warm = run(args);  // warm-up: the page cache holds the inputs, as for the runs timed
  if (warm.status != 0) return state.SkipWithError(("osteomap " + name + " failed").c_str());
  double peak = 0;
  for (auto _ : state) {
    state.PauseTiming();
    fs::remove_all(out);
    state.ResumeTiming();
    const RunResult r = run(args);
    if (r.status != 0) return state.SkipWithError(("osteomap " + name + " failed").c_str());
    state.SetIterationTime(r.wall_ms / 1000.0);
    peak = std::max(peak, r.peak_rss_mb);
  }
  stage_counters(state, out);
  state.counters["peak_rss_MB"] = peak;
  state.counters["voxels_M"] = c.voxels / 1e6;
}

void BM_map_whole_case(benchmark::State& state) {
  run_command(state, {"map", "--image", "CT", "--labels", "BONES"}, "map");
}

void BM_spine_whole_case(benchmark::State& state) {
  run_command(state, {"spine", "--image", "CT", "--labels", "VERTEBRAE", "--convention", "totalseg"},
              "spine");
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

//! The uncompressed size of a one-member gzip file (its ISIZE trailer, mod 2^32).
std::size_t gzip_isize(const std::string& gz) {
  const auto* p = reinterpret_cast<const unsigned char*>(gz.data() + gz.size() - 4);
  return std::size_t(p[0]) | std::size_t(p[1]) << 8 | std::size_t(p[2]) << 16 | std::size_t(p[3]) << 24;
}

void floor_inflate(benchmark::State& state, bool libdeflate) {
  const CaseFiles& c = whole_case(int(state.range(0)));
  if (!c.ok) return state.SkipWithError("../shared/data/totalsegmentator absent");
  std::vector<std::string> gz;
  if (state.range(1) != 1) gz.push_back(slurp(c.ct));
  if (state.range(1) != 0) gz.push_back(slurp(c.bones));
  std::size_t bytes = 0;
  for (const auto& g : gz) bytes += gzip_isize(g);
  std::size_t largest = 0;
  for (const auto& g : gz) largest = std::max(largest, gzip_isize(g));
  std::vector<unsigned char> out(largest);
#ifdef OSTEOMAP_HAVE_LIBDEFLATE
  libdeflate_decompressor* d = libdeflate_alloc_decompressor();
#else
  if (libdeflate) return state.SkipWithError("built without libdeflate");
#endif
  for (auto _ : state) {
    for (const auto& g : gz) {
      const std::size_t n = gzip_isize(g);
      if (libdeflate) {
#ifdef OSTEOMAP_HAVE_LIBDEFLATE
        if (libdeflate_gzip_decompress(d, g.data(), g.size(), out.data(), n, nullptr) != LIBDEFLATE_SUCCESS)
          return state.SkipWithError("libdeflate failed");
#endif
      } else {
        z_stream s{};
        inflateInit2(&s, 16 + MAX_WBITS);
        s.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(g.data()));
        s.avail_in = uInt(g.size());
        s.next_out = out.data();
        s.avail_out = uInt(n);
        const int rc = inflate(&s, Z_FINISH);
        inflateEnd(&s);
        if (rc != Z_STREAM_END) return state.SkipWithError("zlib failed");
      }
    }
    benchmark::DoNotOptimize(out.data());
  }
#ifdef OSTEOMAP_HAVE_LIBDEFLATE
  libdeflate_free_decompressor(d);
#endif
  state.SetBytesProcessed(std::int64_t(state.iterations()) * std::int64_t(bytes));
}

void BM_floor_inflate_zlib(benchmark::State& state) {
  floor_inflate(state, false);
}
void BM_floor_inflate_libdeflate(benchmark::State& state) {
  floor_inflate(state, true);
}

//! Fresh memory for the voxels the map command holds (the float image and the int32 labels: 8 bytes per
//! voxel), allocated and written once, page by page: the other part of the read stage's floor. On a VM
//! this is the host's page faults as much as the guest's zeroing, and it varies from run to run.
void BM_floor_touch(benchmark::State& state) {
  const CaseFiles& c = whole_case(int(state.range(0)));
  if (!c.ok) return state.SkipWithError("../shared/data/totalsegmentator absent");
  const std::size_t bytes = std::size_t(c.voxels) * 8;
  for (auto _ : state) {
    std::vector<unsigned char> v(bytes);
    benchmark::DoNotOptimize(v.data());
  }
  state.SetBytesProcessed(std::int64_t(state.iterations()) * std::int64_t(bytes));
}

//! Writing the map command's outputs (its last run's files, read back into memory) to new files: the floor
//! of the write stage (the page cache, not the disk, at these sizes).
void BM_floor_write(benchmark::State& state) {
  const int f = int(state.range(0));
  const fs::path out = work_dir() / ("map_out_f" + std::to_string(f) + "_t2");
  if (!fs::exists(out)) return state.SkipWithError("run BM_map_whole_case first");
  std::vector<std::string> files;
  std::size_t bytes = 0;
  for (const auto& e : fs::recursive_directory_iterator(out))
    if (e.is_regular_file()) {
      files.push_back(slurp(e.path().string()));
      bytes += files.back().size();
    }
  const fs::path dst = work_dir() / "floor_write";
  for (auto _ : state) {
    state.PauseTiming();
    fs::remove_all(dst);
    fs::create_directories(dst);
    state.ResumeTiming();
    for (std::size_t i = 0; i < files.size(); ++i) {
      std::FILE* fp = std::fopen((dst / std::to_string(i)).c_str(), "wb");
      std::fwrite(files[i].data(), 1, files[i].size(), fp);
      std::fclose(fp);
    }
  }
  state.SetBytesProcessed(std::int64_t(state.iterations()) * std::int64_t(bytes));
  state.counters["files"] = double(files.size());
}

void whole_args(benchmark::internal::Benchmark* b) {
  for (int f : {2, 3, 4, 6})
    for (int t : {1, 2}) b->Args({f, t});
  b->Iterations(3)->UseManualTime()->Unit(benchmark::kMillisecond);
}

}  // namespace

BENCHMARK(BM_map_whole_case)->Apply(whole_args);
BENCHMARK(BM_spine_whole_case)->Apply(whole_args);
// Args: f, which input (0 the CT, 1 the bones mask, 2 both one after the other).
BENCHMARK(BM_floor_inflate_zlib)->Args({4, 0})->Args({4, 1})->Args({4, 2})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_floor_inflate_libdeflate)
    ->Args({4, 0})
    ->Args({4, 1})
    ->Args({4, 2})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_floor_touch)->Arg(4)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_floor_write)->Arg(4)->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();

// Performance of NIfTI reading and writing on a VerSe-sized volume: 512×512×600 INT16 (314.6 MB of voxels),
// a CT-like image (noise ±30 HU on 40 HU, spheres of 220 HU with a 1000 HU shell: ≈150 MB as .nii.gz) and a
// label mask of the same grid (20 balls; 0.3 MB as .nii.gz at zlib's level 6, 1.4 MB at osteomap's level 2),
// generated once (TBB over slices, one seeded engine per slice: the bytes do not depend on the thread count).
// Timed: io::read_image / io::read_labels of the .nii.gz and of the uncompressed .nii, io::write_image /
// io::write_labels as .nii.gz, and, as the floor any reader of the format pays, zlib inflating the image file
// alone (gzread into one buffer, like `zcat`). OSTEOMAP_BENCH_DIR=DIR writes the case there and keeps it;
// when the files are already there they are reused (so two builds can be compared on the same bytes), else a
// temporary folder.
#include <benchmark/benchmark.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <unistd.h>
#include <zlib.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "osteomap/core/parallel.h"
#include "osteomap/core/volume.h"
#include "osteomap/io/nifti.h"

using namespace osteomap;
namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

struct IoCase {
  fs::path dir;
  std::string ct_gz, mask_gz, ct_raw;
  bool keep = false;
  ~IoCase() {
    std::error_code ec;
    if (!keep) fs::remove_all(dir, ec);
  }
};

Grid case_grid() {
  Mat4 A = Mat4::Identity();
  A.topLeftCorner<3, 3>() = Vec3(-0.8, -0.8, 1.0).asDiagonal();
  A.topRightCorner<3, 1>() = Vec3(204.4, 174.4, -299.5);
  return Grid({512, 512, 600}, A);
}

void generate(ImageVolume& img, LabelVolume& mask) {
  const Grid& g = img.grid;
  tbb::parallel_for(
      tbb::blocked_range<std::int64_t>(0, g.nz()), [&](const tbb::blocked_range<std::int64_t>& r) {
        for (std::int64_t k = r.begin(); k < r.end(); ++k) {
          std::mt19937 rng(std::uint32_t(1000003 * k + 17));
          for (std::int64_t j = 0; j < g.ny(); ++j)
            for (std::int64_t i = 0; i < g.nx(); ++i) {
              float v = 40.0f + float(int(rng() % 61) - 30);
              std::int32_t lab = 0;
              for (int n = 0; n < 20; ++n) {  // 20 balls of radius 14 voxels along k, 30 slices apart
                const double di = double(i) - 256.0, dj = double(j) - 240.0,
                             dk = double(k) - (15.0 + 30.0 * n);
                const double r2 = di * di + dj * dj + dk * dk;
                if (r2 < 14.0 * 14.0) {
                  lab = 5 + n;
                  v += r2 > 12.5 * 12.5 ? 960.0f : 180.0f;
                }
              }
              img.at(i, j, k) = v;
              mask.at(i, j, k) = lab;
            }
        }
      });
}

const IoCase& io_case() {
  static const IoCase c = [] {
    IoCase out;
    if (const char* d = std::getenv("OSTEOMAP_BENCH_DIR"); d && *d) {
      out.dir = d;
      out.keep = true;
    } else {
      out.dir = fs::temp_directory_path() / ("osteomap_bench_nifti_" + std::to_string(::getpid()));
      fs::remove_all(out.dir);
    }
    fs::create_directories(out.dir);
    out.ct_gz = (out.dir / "nifti_io_ct.nii.gz").string();
    out.mask_gz = (out.dir / "nifti_io_msk.nii.gz").string();
    out.ct_raw = (out.dir / "nifti_io_ct.nii").string();
    if (fs::exists(out.ct_gz) && fs::exists(out.mask_gz) && fs::exists(out.ct_raw)) {
      std::fprintf(stderr, "nifti io case: reusing the files in %s\n", out.dir.string().c_str());
      return out;
    }
    const Grid g = case_grid();
    ImageVolume img(g);
    LabelVolume mask(g, 0);
    auto t = Clock::now();
    generate(img, mask);
    const double gen_ms = ms_since(t);
    t = Clock::now();
    io::write_image(out.ct_gz, img, io::NiftiDatatype::Int16);
    const double ct_ms = ms_since(t);
    t = Clock::now();
    io::write_labels(out.mask_gz, mask, io::NiftiDatatype::Int16);
    const double mask_ms = ms_since(t);
    io::write_image(out.ct_raw, img, io::NiftiDatatype::Int16);
    std::fprintf(
        stderr,
        "nifti io case: 512x512x600 int16, generated in %.0f ms; CT .nii.gz %.1f MB written in %.0f ms, "
        "mask .nii.gz %.2f MB in %.0f ms, to %s\n",
        gen_ms, double(fs::file_size(out.ct_gz)) / 1e6, ct_ms, double(fs::file_size(out.mask_gz)) / 1e6,
        mask_ms, out.dir.string().c_str());
    return out;
  }();
  return c;
}

void BM_read_image_gz(benchmark::State& state) {
  const IoCase& c = io_case();
  ThreadLimit limit(int(state.range(0)));
  benchmark::DoNotOptimize(io::read_image(c.ct_gz));  // warm-up (page cache)
  for (auto _ : state) benchmark::DoNotOptimize(io::read_image(c.ct_gz));
  state.counters["file_MB"] = double(fs::file_size(c.ct_gz)) / 1e6;
}

void BM_read_labels_gz(benchmark::State& state) {
  const IoCase& c = io_case();
  ThreadLimit limit(int(state.range(0)));
  benchmark::DoNotOptimize(io::read_labels(c.mask_gz));
  for (auto _ : state) benchmark::DoNotOptimize(io::read_labels(c.mask_gz));
  state.counters["file_MB"] = double(fs::file_size(c.mask_gz)) / 1e6;
}

void BM_read_image_raw(benchmark::State& state) {
  const IoCase& c = io_case();
  ThreadLimit limit(int(state.range(0)));
  benchmark::DoNotOptimize(io::read_image(c.ct_raw));
  for (auto _ : state) benchmark::DoNotOptimize(io::read_image(c.ct_raw));
}

//! The floor: zlib inflating the CT file into one preallocated buffer, 1 MB reads (what `zcat` does).
void BM_inflate_only_gz(benchmark::State& state) {
  const IoCase& c = io_case();
  std::vector<unsigned char> buf(std::size_t(512) * 512 * 600 * 2 + (1 << 20));
  auto inflate_all = [&] {
    gzFile f = gzopen(c.ct_gz.c_str(), "rb");
    gzbuffer(f, 1u << 20);
    std::size_t got = 0;
    for (int n;
         (n = gzread(f, buf.data() + got, unsigned(std::min<std::size_t>(buf.size() - got, 1 << 20)))) > 0;)
      got += std::size_t(n);
    gzclose(f);
    return got;
  };
  inflate_all();
  for (auto _ : state) benchmark::DoNotOptimize(inflate_all());
}

void BM_write_image_gz(benchmark::State& state) {
  const IoCase& c = io_case();
  ThreadLimit limit(int(state.range(0)));
  static const ImageVolume img = io::read_image(c.ct_gz);
  const std::string out = (c.dir / "nifti_io_write_ct.nii.gz").string();
  io::write_image(out, img, io::NiftiDatatype::Int16);  // warm-up
  for (auto _ : state) io::write_image(out, img, io::NiftiDatatype::Int16);
  state.counters["file_MB"] = double(fs::file_size(out)) / 1e6;
  fs::remove(out);
}

void BM_write_labels_gz(benchmark::State& state) {
  const IoCase& c = io_case();
  ThreadLimit limit(int(state.range(0)));
  static const LabelVolume mask = io::read_labels(c.mask_gz);
  const std::string out = (c.dir / "nifti_io_write_msk.nii.gz").string();
  io::write_labels(out, mask, io::NiftiDatatype::Int16);  // warm-up
  for (auto _ : state) io::write_labels(out, mask, io::NiftiDatatype::Int16);
  state.counters["file_MB"] = double(fs::file_size(out)) / 1e6;
  fs::remove(out);
}

}  // namespace

BENCHMARK(BM_inflate_only_gz)->Iterations(3)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_read_image_gz)->Arg(1)->Arg(2)->Iterations(3)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_read_labels_gz)->Arg(1)->Arg(2)->Iterations(3)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_read_image_raw)->Arg(1)->Arg(2)->Iterations(3)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_write_image_gz)->Arg(2)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_write_labels_gz)->Arg(2)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_MAIN();

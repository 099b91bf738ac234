// Performance of the whole mapping pipeline on a VerSe-sized case, from files to mapped meshes: a 512×512×600
// INT16 CT (0.8×0.8×1 mm, LPS-stored like most DICOM conversions) and a mask of 20 vertebra-like labels
// (VerSe ids 5–24, C5–L5), both .nii.gz, generated once into a temporary folder. Timed: io::read_image +
// io::read_labels + extract_surfaces (every label) + map_texture (euclidean, internal, external; inside test
// auto) for every label, as `osteomap map` runs them; per-phase times are counters (ms per iteration).
// map_texture alone (auto vs exact inside test) and writing the mapped meshes (PLY + VTK) are timed
// separately, and `osteomap spine` on the case (BM_verse_spine_cli). One untimed warm-up run before each
// benchmark. OSTEOMAP_BENCH_DIR=DIR writes the case there and keeps it (for peer comparisons), else a
// temporary folder.
#include <benchmark/benchmark.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/parallel.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"

using namespace osteomap;
namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// One vertebra in world mm: a body (superellipsoid, flat endplates), a posterior arch ring (torus around the
// canal), a spinous process and two transverse processes (boxes). depth() is an approximate depth below the
// surface (> 0 inside, mm), enough to give a cortical shell of about the right thickness.
struct Vertebra {
  int label = 0;
  Vec3 c;          // body centre
  double a, b, h;  // body semi-axes: lateral, antero-posterior, half height
  Vec3 ring_c;     // arch ring centre (posterior of the body)
  double ring_r, tube_r;
  double box_depth(const Vec3& p, const Vec3& lo, const Vec3& hi) const {
    double d = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 3; ++k) d = std::min({d, p[k] - lo[k], hi[k] - p[k]});
    return d;
  }
  double depth(const Vec3& p) const {
    const Vec3 q = p - c;
    const double rho = std::sqrt(std::pow(q[0] / a, 2) + std::pow(q[1] / b, 2)) + std::pow(q[2] / h, 4);
    double d = (1.0 - rho) * std::min({a, b, h});
    const Vec3 r = p - ring_c;
    d = std::max(d, tube_r - std::hypot(std::hypot(r[0], r[1]) - ring_r, r[2]));
    const double back = ring_c[1] - ring_r;  // posterior end of the ring (−y is posterior)
    d = std::max(
        d, box_depth(p, Vec3(c[0] - 2.5, back - 22.0, c[2] - 6.0), Vec3(c[0] + 2.5, back + 2.0, c[2] + 3.0)));
    for (const double side : {-1.0, 1.0}) {
      const double x0 = ring_c[0] + side * (ring_r - 1.0), x1 = ring_c[0] + side * (ring_r + 20.0);
      d = std::max(d, box_depth(p, Vec3(std::min(x0, x1), ring_c[1] - 3.0, ring_c[2] - 3.5),
                                Vec3(std::max(x0, x1), ring_c[1] + 3.0, ring_c[2] + 3.5)));
    }
    return d;
  }
  //! World-space bounding box (mm).
  std::array<Vec3, 2> bounds() const {
    const double back = ring_c[1] - ring_r - 22.0;
    return {Vec3(ring_c[0] - ring_r - 21.0, back - 1.0, c[2] - h - 1.0),
            Vec3(ring_c[0] + ring_r + 21.0, c[1] + b + 1.0, c[2] + h + 1.0)};
  }
};

struct VerseFiles {
  fs::path dir;
  std::string ct, mask;
  std::int64_t label_voxels = 0;
  double generate_ms = 0, write_ms = 0;
  double ct_mb = 0, mask_mb = 0;
  bool keep = false;  // OSTEOMAP_BENCH_DIR given: the files stay there
  ~VerseFiles() {
    std::error_code ec;
    if (!keep) fs::remove_all(dir, ec);
  }
};

const VerseFiles& verse_files() {
  static const VerseFiles f = [] {
    VerseFiles out;
    if (const char* d = std::getenv("OSTEOMAP_BENCH_DIR"); d && *d) {
      out.dir = d;
      out.keep = true;
    } else {
      out.dir = fs::temp_directory_path() / ("osteomap_bench_verse_" + std::to_string(::getpid()));
      fs::remove_all(out.dir);
    }
    fs::create_directories(out.dir);
    const auto t0 = Clock::now();
    Mat4 A = Mat4::Identity();
    A.topLeftCorner<3, 3>() = Vec3(-0.8, -0.8, 1.0).asDiagonal();  // LPS storage: i → left, j → posterior
    A.topRightCorner<3, 1>() = Vec3(204.4, 204.4 - 30.0, -299.5);
    const Grid g({512, 512, 600}, A);
    std::vector<Vertebra> vs;
    for (int n = 0; n < 20; ++n) {
      Vertebra v;
      v.label = 24 - n;  // L5 at the bottom, C5 at the top (VerSe ids grow caudally)
      const double f = double(v.label - 5) / 19.0;  // 0 for C5, 1 for L5: lumbar bodies are larger
      v.a = 15.0 + 9.0 * f;
      v.b = 11.0 + 6.0 * f;
      v.h = 8.0 + 4.5 * f;
      // Along z at 30 mm per level, with a gentle lordosis/kyphosis in y.
      v.c = Vec3(0.0, 8.0 * std::sin(double(n) / 19.0 * 3.14159265358979), -285.0 + 30.0 * double(n));
      v.ring_r = 8.0 + 2.0 * f;
      v.tube_r = 3.0 + 1.0 * f;
      v.ring_c = v.c - Vec3(0.0, v.b + v.ring_r - 1.5, 0.0);
      vs.push_back(v);
    }
    // Slices in parallel, each with its own engine seeded by its index: the bytes do not depend on threads.
    ImageVolume img(g);
    LabelVolume mask(g, 0);
    std::vector<std::int64_t> per_slice(std::size_t(g.nz()), 0);
    tbb::parallel_for(
        tbb::blocked_range<std::int64_t>(0, g.nz()), [&](const tbb::blocked_range<std::int64_t>& r) {
          for (std::int64_t k = r.begin(); k < r.end(); ++k) {
            std::mt19937 rng(std::uint32_t(1000003 * k + 17));
            float* slice = img.data.data() + std::size_t(k * g.nx() * g.ny());
            for (std::int64_t t = 0; t < g.nx() * g.ny(); ++t) slice[t] = 40.0f + float(int(rng() % 61) - 30);
            for (const Vertebra& v : vs) {
              const auto bb = v.bounds();
              Vec3 lo = g.to_index(bb[0]), hi = g.to_index(bb[1]);
              for (int d = 0; d < 3; ++d)
                if (lo[d] > hi[d]) std::swap(lo[d], hi[d]);
              if (double(k) < lo[2] - 1 || double(k) > hi[2] + 1) continue;
              const auto i0 = std::max<std::int64_t>(0, std::int64_t(std::floor(lo[0])) - 1),
                         i1 = std::min<std::int64_t>(g.nx() - 1, std::int64_t(std::ceil(hi[0])) + 1),
                         j0 = std::max<std::int64_t>(0, std::int64_t(std::floor(lo[1])) - 1),
                         j1 = std::min<std::int64_t>(g.ny() - 1, std::int64_t(std::ceil(hi[1])) + 1);
              for (std::int64_t j = j0; j <= j1; ++j)
                for (std::int64_t i = i0; i <= i1; ++i) {
                  const double d = v.depth(g.to_world(i, j, k));
                  if (d <= 0) continue;
                  mask.at(i, j, k) = v.label;
                  img.at(i, j, k) += (d < 1.5 ? 1000.0f : 220.0f) - 40.0f;  // cortical shell, cancellous bone
                  ++per_slice[std::size_t(k)];
                }
            }
          }
        });
    for (auto n : per_slice) out.label_voxels += n;
    out.generate_ms = ms_since(t0);
    const auto t1 = Clock::now();
    out.ct = (out.dir / "verse_sized_ct.nii.gz").string();
    out.mask = (out.dir / "verse_sized_seg-vert_msk.nii.gz").string();
    io::write_image(out.ct, img, io::NiftiDatatype::Int16);
    io::write_labels(out.mask, mask, io::NiftiDatatype::Int16);
    out.write_ms = ms_since(t1);
    out.ct_mb = double(fs::file_size(out.ct)) / 1e6;
    out.mask_mb = double(fs::file_size(out.mask)) / 1e6;
    std::fprintf(
        stderr,
        "verse-sized case: 512x512x600 int16, 20 labels, %lld label voxels; generated in %.0f ms, written in "
        "%.0f ms (%.1f MB CT, %.1f MB mask) to %s\n",
        static_cast<long long>(out.label_voxels), out.generate_ms, out.write_ms, out.ct_mb, out.mask_mb,
        out.dir.string().c_str());
    return out;
  }();
  return f;
}

struct Phases {
  double read_image_ms = 0, read_labels_ms = 0, extract_ms = 0, map_ms = 0;
  std::int64_t vertices = 0;
  std::vector<LabelSurface> surfaces;
};

//! Files → mapped meshes, as `osteomap map --image --labels` does it (bones mapped one after the other,
//! each in parallel over its vertices).
Phases run_pipeline(const VerseFiles& f) {
  Phases p;
  auto t = Clock::now();
  const ImageVolume img = io::read_image(f.ct);
  p.read_image_ms = ms_since(t);
  t = Clock::now();
  const LabelVolume labels = io::read_labels(f.mask);
  io::require_same_grid(img.grid, f.ct, labels.grid, f.mask);
  p.read_labels_ms = ms_since(t);
  t = Clock::now();
  p.surfaces = extract_surfaces(labels).surfaces;
  p.extract_ms = ms_since(t);
  t = Clock::now();
  MapTextureOptions o;  // euclidean, internal, external; auto inside test
  for (auto& s : p.surfaces) {
    auto r = map_texture(*s.mesh, img, o);
    benchmark::DoNotOptimize(r);
    p.vertices += r.vertices;
  }
  p.map_ms = ms_since(t);
  return p;
}

void BM_verse_files_to_mapped_meshes(benchmark::State& state) {
  const VerseFiles& f = verse_files();
  ThreadLimit limit(int(state.range(0)));
  run_pipeline(f);  // warm-up (page cache, allocator, TBB workers)
  Phases sum;
  std::size_t labels = 0;
  for (auto _ : state) {
    Phases p = run_pipeline(f);
    sum.read_image_ms += p.read_image_ms;
    sum.read_labels_ms += p.read_labels_ms;
    sum.extract_ms += p.extract_ms;
    sum.map_ms += p.map_ms;
    sum.vertices = p.vertices;
    labels = p.surfaces.size();
  }
  const auto avg = benchmark::Counter::kAvgIterations;
  state.counters["read_image_ms"] = benchmark::Counter(sum.read_image_ms, avg);
  state.counters["read_labels_ms"] = benchmark::Counter(sum.read_labels_ms, avg);
  state.counters["extract_ms"] = benchmark::Counter(sum.extract_ms, avg);
  state.counters["map_ms"] = benchmark::Counter(sum.map_ms, avg);
  state.counters["vertices"] = double(sum.vertices);
  state.counters["labels"] = double(labels);
}

//! map_texture alone on the 20 extracted surfaces (files read and surfaces extracted once, untimed), with the
//! inside test auto (checks closedness, manifoldness and self-intersections first, as the CLI's default) or
//! exact (`--inside exact`).
void BM_verse_map_only(benchmark::State& state) {
  const VerseFiles& f = verse_files();
  ThreadLimit limit(int(state.range(0)));
  static const ImageVolume img = io::read_image(f.ct);
  static const std::vector<LabelSurface> surfaces = extract_surfaces(io::read_labels(f.mask)).surfaces;
  MapTextureOptions o;
  o.inside.method = state.range(1) ? InsideMethod::Exact : InsideMethod::Auto;
  std::vector<Mesh> meshes;
  for (const auto& s : surfaces) meshes.push_back(*s.mesh);
  auto map_all = [&] {
    std::int64_t n = 0;
    for (auto& m : meshes) n += map_texture(m, img, o).vertices;
    return n;
  };
  map_all();  // warm-up
  std::int64_t vertices = 0;
  for (auto _ : state) vertices = map_all();
  state.counters["vertices"] = double(vertices);
  state.SetLabel(state.range(1) ? "inside exact" : "inside auto");
}

void BM_verse_write_mapped_meshes(benchmark::State& state) {
  const VerseFiles& f = verse_files();
  ThreadLimit limit(int(state.range(0)));
  const Phases p = run_pipeline(f);
  const fs::path out = f.dir / "meshes";
  fs::create_directories(out);
  auto write_all = [&] {
    std::uintmax_t bytes = 0;
    for (const auto& s : p.surfaces)
      for (const char* ext : {".ply", ".vtk"}) {
        const std::string path = (out / ("label_" + std::to_string(s.label) + ext)).string();
        io::write_mesh(path, *s.mesh);
        bytes += fs::file_size(path);
      }
    return bytes;
  };
  write_all();  // warm-up
  std::uintmax_t bytes = 0;
  for (auto _ : state) bytes = write_all();
  state.counters["MB"] = double(bytes) / 1e6;
  state.counters["files"] = double(2 * p.surfaces.size());
}

//! `osteomap spine` on the case, from files to vertebrae.csv (and every other output: meshes, plots,
//! summary.json), as a user runs it; centroids estimated from the mask.
void BM_verse_spine_cli(benchmark::State& state) {
  const VerseFiles& f = verse_files();
  const std::string cmd = std::string("\"") + OSTEOMAP_EXE + "\" --quiet --threads " +
                          std::to_string(state.range(0)) + " spine --image \"" + f.ct + "\" --labels \"" +
                          f.mask + "\" --out \"" + (f.dir / "spine").string() + "\" >/dev/null";
  if (std::system(cmd.c_str()) != 0) state.SkipWithError("osteomap spine failed");  // warm-up
  for (auto _ : state)
    if (std::system(cmd.c_str()) != 0) state.SkipWithError("osteomap spine failed");
}

}  // namespace

BENCHMARK(BM_verse_spine_cli)->Arg(2)->Iterations(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_verse_files_to_mapped_meshes)
    ->Arg(1)
    ->Arg(2)
    ->Iterations(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_verse_map_only)
    ->Args({2, 0})
    ->Args({2, 1})
    ->Args({1, 1})
    ->MinWarmUpTime(0)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_verse_write_mapped_meshes)->Arg(2)->Iterations(3)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_MAIN();

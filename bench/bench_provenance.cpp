// Cost of the provenance record (io/provenance.h): SHA-256 of the inputs, which every command hashes once
// after reading them. Timed: sha256_hex on 110 MiB in memory (the hash alone), sha256_file on a 110 MiB file
// (the size of the large case of issue 16, random bytes, page cache warm after the first pass), on the real
// example_ct.nii.gz (2.2 MB), and describe_inputs on the real 20-file DICOM folder example_ct_dicom/ (hashed
// file by file in sorted order, in parallel) — the real files from ../shared/data, skipped when absent.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "osteomap/io/provenance.h"

using namespace osteomap;
namespace fs = std::filesystem;

namespace {

constexpr std::size_t kBig = std::size_t(110) << 20;

const std::vector<char>& big_bytes() {
  static const std::vector<char> v = [] {
    std::vector<char> b(kBig);
    std::mt19937_64 rng(7);
    for (std::size_t i = 0; i + 8 <= b.size(); i += 8) {
      const std::uint64_t x = rng();
      for (int k = 0; k < 8; ++k) b[i + k] = char(x >> (8 * k));
    }
    return b;
  }();
  return v;
}

//! A 110 MiB file in a temporary folder, removed at exit.
const std::string& big_file() {
  static const std::string path = [] {
    const fs::path p =
        fs::temp_directory_path() / ("osteomap_bench_provenance_" + std::to_string(::getpid()));
    std::ofstream f(p, std::ios::binary);
    f.write(big_bytes().data(), std::streamsize(big_bytes().size()));
    std::atexit([] {
      std::error_code ec;
      fs::remove(fs::temp_directory_path() / ("osteomap_bench_provenance_" + std::to_string(::getpid())), ec);
    });
    return p.string();
  }();
  return path;
}

std::string shared(const std::string& rel) {
  const char* env = std::getenv("OSTEOMAP_SHARED_DATA");
  const fs::path root = env ? fs::path(env) : fs::path(OSTEOMAP_SOURCE_DIR) / ".." / "shared" / "data";
  return (root / rel).string();
}

void BM_sha256_memory_110MiB(benchmark::State& state) {
  const auto& b = big_bytes();
  for (auto _ : state) benchmark::DoNotOptimize(io::sha256_hex(b.data(), b.size()));
  state.SetBytesProcessed(std::int64_t(state.iterations()) * std::int64_t(b.size()));
}
BENCHMARK(BM_sha256_memory_110MiB)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_sha256_file_110MiB(benchmark::State& state) {
  const std::string& p = big_file();
  for (auto _ : state) benchmark::DoNotOptimize(io::sha256_file(p));
  state.SetBytesProcessed(std::int64_t(state.iterations()) * std::int64_t(kBig));
}
BENCHMARK(BM_sha256_file_110MiB)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_describe_inputs_example_ct(benchmark::State& state) {
  const std::string ct = shared("totalsegmentator/example_ct.nii.gz");
  if (!fs::exists(ct)) return state.SkipWithError("real data absent");
  for (auto _ : state) benchmark::DoNotOptimize(io::describe_inputs({{"image", ct}}));
  state.SetBytesProcessed(std::int64_t(state.iterations()) * std::int64_t(fs::file_size(ct)));
}
BENCHMARK(BM_describe_inputs_example_ct)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_describe_inputs_dicom_folder(benchmark::State& state) {
  const std::string dir = shared("totalsegmentator/example_ct_dicom");
  if (!fs::is_directory(dir)) return state.SkipWithError("real data absent");
  std::int64_t bytes = 0;
  for (auto _ : state) {
    const auto in = io::describe_inputs({{"image", dir}});
    bytes = std::int64_t(in.at(0).size_bytes);
    benchmark::DoNotOptimize(in);
  }
  state.SetBytesProcessed(std::int64_t(state.iterations()) * bytes);
}
BENCHMARK(BM_describe_inputs_dicom_folder)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();

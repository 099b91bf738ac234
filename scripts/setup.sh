#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine (as root), builds osteomap in Release, then runs one job:
#   scripts/setup.sh demo   → osteomap demo on the built-in phantom (outputs and report.html in ./demo_out)
#   scripts/setup.sh test   → the whole test suite (ctest), then the readers' sanitizer run (scripts/sanitize.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
job=${1:-demo}
packages=(cmake g++ make pkg-config libcgal-dev libeigen3-dev libboost-dev libgmp-dev libmpfr-dev libtbb-dev
  libnifti2-dev zlib1g-dev libdeflate-dev libgdcm-dev libcli11-dev nlohmann-json3-dev catch2 libbenchmark-dev libssl-dev git)
# The Python module (python/, built with the program) and its tests (pytest, run by ctest).
packages+=(pybind11-dev python3-pybind11 python3-dev python3-numpy python3-pytest)
# The HTML report: three.js is inlined into each report.html; chromium runs the report's browser test.
packages+=(libjs-three chromium)
# The test job's sanitizer run of the readers (scripts/sanitize.sh --readers): clang with libFuzzer and the
# ASan/UBSan runtimes.
packages+=(clang libclang-rt-14-dev)
# The test job's style check (scripts/check_format.sh): clang-format 14 against .clang-format.
packages+=(clang-format)
# Cohorts: workflow/Snakefile (Snakemake 7) and its tests.
packages+=(snakemake)
missing=()
for p in "${packages[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
jobs=$(nproc)
# The test job leaves the Google Benchmark programs out (bench/ is built by the demo job and by a plain
# build): they are not tests, and compiling them took ~2 of the CI's 20 minutes.
bench=ON
[ "$job" = test ] && bench=OFF
# The test job (CI) treats compiler warnings as errors; the demo job does not, so that a newer compiler's new
# warning cannot stop a user's first build.
werror=OFF
[ "$job" = test ] && werror=ON
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DOSTEOMAP_BUILD_BENCH="$bench" -DOSTEOMAP_WERROR="$werror"
cmake --build build -j "$jobs"
case "$job" in
  demo) ./build/osteomap demo --out demo_out --report ;;
  test)
    ctest --test-dir build -j "$jobs" --output-on-failure
    # Then the readers under AddressSanitizer + UndefinedBehaviorSanitizer: their tests and 6 s of libFuzzer
    # per reader on its seed corpus (fuzz/README.md; the whole library: scripts/sanitize.sh without --readers).
    SANITIZE_FUZZ_SECONDS=${SANITIZE_FUZZ_SECONDS:-6} SANITIZE_JOBS="$jobs" bash scripts/sanitize.sh --readers ;;
  *) echo "usage: scripts/setup.sh demo|test" >&2; exit 2 ;;
esac

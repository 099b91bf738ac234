#!/usr/bin/env bash
# Sanitizer run for CI (not wired into scripts/setup.sh; see fuzz/README.md for its time on 2 cores):
#   1. builds the libraries, the program, the fast tests and the fuzz targets with clang and
#      -fsanitize=address,undefined -fno-sanitize-recover=all (RelWithDebInfo, own build folder, no benchmarks);
#   2. runs the fast tests (Catch2 "~[slow]", and no real-data or CLI tests unless SANITIZE_ALL_TESTS=1);
#   3. runs each fuzz target for a fixed budget on its seed corpus (fuzz/make_corpus.cpp).
# Any sanitizer report, escaped exception or crash fails the script.
#   scripts/sanitize.sh            # everything
#   SANITIZE_JOBS=2 SANITIZE_FUZZ_SECONDS=20 scripts/sanitize.sh
#   SANITIZE_SKIP_TESTS=1 scripts/sanitize.sh   # build + fuzz only
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=${SANITIZE_JOBS:-$(nproc)}
fuzz_seconds=${SANITIZE_FUZZ_SECONDS:-30}
build=${SANITIZE_BUILD_DIR:-build-sanitize}
tests_filter=${SANITIZE_TESTS:-"~[slow]~[realdata]~[real]~[cli]"}
[ "${SANITIZE_ALL_TESTS:-0}" = 1 ] && tests_filter="~[slow]"
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:strict_string_checks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
flags="-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer"
start=$(date +%s)
t() { echo "[sanitize $(( $(date +%s) - start )) s] $*"; }

t "configure ($build)"
CC=clang CXX=clang++ cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DOSTEOMAP_BUILD_TESTS=ON -DOSTEOMAP_BUILD_BENCH=OFF -DOSTEOMAP_BUILD_FUZZ=ON \
  "-DCMAKE_CXX_FLAGS=$flags -fsanitize=fuzzer-no-link" "-DCMAKE_EXE_LINKER_FLAGS=$flags" \
  ${SANITIZE_LAUNCHER:+-DCMAKE_CXX_COMPILER_LAUNCHER=$SANITIZE_LAUNCHER} >/dev/null
t "build"
targets="fuzz_nifti fuzz_nifti_gz fuzz_ply fuzz_vtk fuzz_obj fuzz_off fuzz_stl fuzz_verse fuzz_map osteomap_fuzz_corpus"
[ "${SANITIZE_SKIP_TESTS:-0}" = 1 ] || targets="$targets osteomap osteomap_tests"
cmake --build "$build" -j "$jobs" --target $targets >/dev/null
t "built"

if [ "${SANITIZE_SKIP_TESTS:-0}" != 1 ]; then
  t "fast tests: $tests_filter"
  "$build/tests/osteomap_tests" "$tests_filter" --order lex
  t "tests passed"
fi

corpus="$build/fuzz/corpus"
rm -rf "$corpus"
"$build/fuzz/osteomap_fuzz_corpus" "$corpus"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for target in nifti nifti_gz ply vtk obj off stl verse map; do
  seeds="$corpus/$target"
  mkdir -p "$work/$target" "$work/artifacts"
  t "fuzz_$target for ${fuzz_seconds} s on $(ls "$seeds" | wc -l) seeds"
  # The committed regression inputs (tests/regression/fuzz/<target>/, if any) are replayed first.
  extra=""
  [ -d "tests/regression/fuzz/$target" ] && extra="tests/regression/fuzz/$target"
  TMPDIR="$work" "$build/fuzz/fuzz_$target" -max_total_time="$fuzz_seconds" -timeout=20 -rss_limit_mb=2560 \
    -malloc_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$work/artifacts/" \
    "$work/$target" "$seeds" $extra 2>"$work/$target.log" || { tail -60 "$work/$target.log"; exit 1; }
  grep -E "stat::number_of_executed_units|stat::peak_rss_mb" "$work/$target.log" | tr '\n' ' '
  echo
done
t "done"

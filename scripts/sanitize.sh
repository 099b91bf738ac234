#!/usr/bin/env bash
# Sanitizer runs (clang, -fsanitize=address,undefined -fno-sanitize-recover=all, -O1 (readers alone: -O0) with line tables, own
# build folder, no benchmarks). Any sanitizer report, escaped exception, crash or failed test fails the script.
#   scripts/sanitize.sh --readers  # what CI runs (scripts/setup.sh test): the readers alone (core/ and the
#                                  # io/ readers: NIfTI, DICOM, label folders, meshes, VerSe), their Catch2
#                                  # tests, then each reader's fuzz target for a fixed budget on its seeds
#   scripts/sanitize.sh            # everything: the whole library, the program, the fast tests (Catch2
#                                  # "~[slow]", no real-data or CLI tests unless SANITIZE_ALL_TESTS=1) and
#                                  # every fuzz target, fuzz_map included (~14 min of CPU to build)
#   SANITIZE_JOBS=2 SANITIZE_FUZZ_SECONDS=20 scripts/sanitize.sh
#   SANITIZE_SKIP_TESTS=1 scripts/sanitize.sh   # build + fuzz only
# Inputs under tests/regression/fuzz/<target>/ are replayed first. Times: fuzz/README.md.
set -euo pipefail
cd "$(dirname "$0")/.."
scope=all
[ "${1:-}" = --readers ] && scope=readers
jobs=${SANITIZE_JOBS:-$(nproc)}
fuzz_seconds=${SANITIZE_FUZZ_SECONDS:-30}
build=${SANITIZE_BUILD_DIR:-build-sanitize}
tests_filter=${SANITIZE_TESTS:-"~[slow]~[realdata]~[real]~[cli]"}
[ "${SANITIZE_ALL_TESTS:-0}" = 1 ] && tests_filter="~[slow]"
# The readers' tests without the real-data ones (ManskeLab meshes: 50 s at -O0 under ASan); the Release
# suite runs them.
[ $scope = readers ] && tests_filter=${SANITIZE_TESTS:-"~[slow]~[realdata]"}
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:strict_string_checks=1}
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/fuzz/lsan.supp:print_suppressions=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
flags="-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer"
start=$(date +%s)
t() { echo "[sanitize $(( $(date +%s) - start )) s] $*"; }

t "configure ($build)"
# -O1 for the whole library (its tests run CGAL-heavy methods); -O0 for the readers alone, which halves
# their compile time (CGAL's mesh types in mesh_io.cpp: 58 → 26 s of CPU) at little cost in run time.
opt=-O1
[ $scope = readers ] && opt=-O0
CC=clang CXX=clang++ cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=$opt -gline-tables-only -DNDEBUG" \
  -DOSTEOMAP_BUILD_TESTS=ON -DOSTEOMAP_BUILD_BENCH=OFF -DOSTEOMAP_BUILD_FUZZ=ON \
  "-DCMAKE_CXX_FLAGS=$flags -fsanitize=fuzzer-no-link" "-DCMAKE_EXE_LINKER_FLAGS=$flags" \
  ${SANITIZE_LAUNCHER:+-DCMAKE_CXX_COMPILER_LAUNCHER=$SANITIZE_LAUNCHER} >/dev/null
t "build"
readers="nifti nifti_gz ply vtk obj off stl verse"
fuzzers="$readers map"
[ $scope = readers ] && fuzzers="$readers"
targets="osteomap_fuzz_corpus"
for f in $fuzzers; do targets="$targets fuzz_$f"; done
if [ "${SANITIZE_SKIP_TESTS:-0}" != 1 ]; then
  if [ $scope = readers ]; then targets="$targets osteomap_reader_tests"; else targets="$targets osteomap osteomap_tests"; fi
fi
cmake --build "$build" -j "$jobs" --target $targets >"$build/build.log" 2>&1 || { tail -40 "$build/build.log"; exit 1; }
t "built"

if [ "${SANITIZE_SKIP_TESTS:-0}" != 1 ]; then
  t "fast tests: $tests_filter"
  tests_exe="$build/tests/osteomap_tests"
  [ $scope = readers ] && tests_exe="$build/fuzz/osteomap_reader_tests"
  if [ $scope = readers ] && [ "$jobs" -ge 2 ]; then
    # Two processes, about 20 s each at -O0 (one took 44 s): the NIfTI chunk round trip and the mesh tests,
    # then the rest. -# gives every case its file's tag, [#test_mesh_io].
    big="nifti: volumes of several read and write chunks*"
    "$tests_exe" -# "$big,[#test_mesh_io]$tests_filter" --order lex >"$build/tests_1.log" 2>&1 &
    pid=$!
    "$tests_exe" -# "$tests_filter~[#test_mesh_io]~$big" --order lex >"$build/tests_2.log" 2>&1 || {
      cat "$build/tests_2.log"; exit 1; }
    wait $pid || { cat "$build/tests_1.log"; exit 1; }
    tail -n 2 "$build/tests_1.log" "$build/tests_2.log"
  else
    "$tests_exe" "$tests_filter" --order lex
  fi
  t "tests passed"
fi

corpus="$build/fuzz/corpus"
rm -rf "$corpus"
"$build/fuzz/osteomap_fuzz_corpus" "$corpus"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# One target per core at a time, each for the same budget.
fuzz_one() {
  local target=$1 seeds="$corpus/$1" extra=""
  mkdir -p "$work/$target" "$work/artifacts_$target"
  # The committed regression inputs (tests/regression/fuzz/<target>/, if any) are replayed first.
  [ -d "tests/regression/fuzz/$target" ] && extra="tests/regression/fuzz/$target"
  if ! TMPDIR="$work" "$build/fuzz/fuzz_$target" -max_total_time="$fuzz_seconds" -timeout=20 -rss_limit_mb=2560 \
      -malloc_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$work/artifacts_$target/" \
      "$work/$target" "$seeds" $extra 2>"$work/$target.log"; then
    echo "fuzz_$target FAILED:"; tail -60 "$work/$target.log"; return 1
  fi
  echo "fuzz_$target: $(ls "$seeds" | wc -l) seeds, $(grep -E "stat::number_of_executed_units|stat::peak_rss_mb" \
    "$work/$target.log" | tr '\n' ' ')"
}
t "fuzz targets, ${fuzz_seconds} s each, $jobs at a time: $fuzzers"
running=0 failed=0
for target in $fuzzers; do
  fuzz_one "$target" &
  running=$((running + 1))
  if [ $running -ge "$jobs" ]; then wait -n || failed=1; running=$((running - 1)); fi
done
while [ $running -gt 0 ]; do wait -n || failed=1; running=$((running - 1)); done
[ $failed = 0 ] || exit 1
t "done"

#!/usr/bin/env bash
# Every C++ source and header of the repository is formatted by .clang-format (clang-format 14, Debian's
# clang-format package): prints the files that are not, and exits 1 when there is one. Run `clang-format -i`
# on them to fix. Exit 77 (ctest: skipped) without clang-format or outside a git checkout.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v clang-format >/dev/null || { echo "skipped: clang-format not installed"; exit 77; }
git rev-parse --is-inside-work-tree >/dev/null 2>&1 || { echo "skipped: not a git checkout"; exit 77; }
# One clang-format process for all files; its warnings start with the file's path.
if ! out=$(git ls-files -z '*.cpp' '*.h' | xargs -0 clang-format --dry-run -Werror 2>&1); then
  echo "not formatted by .clang-format (clang-format -i FILE):"
  printf '%s\n' "$out" | grep -E '^[^ ]+:[0-9]+:[0-9]+: (error|warning)' | cut -d: -f1 | sort -u
  exit 1
fi
echo "every C++ file is formatted"

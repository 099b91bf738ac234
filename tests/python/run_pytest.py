"""ctest's entry to the Python module's tests: pytest on the given files or folder; exit 77 (ctest: skipped)
without python3-pytest, or, with --realdata, when ../shared/data is absent (real-data tests report skipped,
not passed)."""
import os
import sys

try:
    import pytest
except ImportError:
    print("skipped: python3-pytest not installed")
    sys.exit(77)

args = sys.argv[1:]
if args and args[0] == "--realdata":
    args = args[1:]
    here = os.path.dirname(os.path.abspath(__file__))
    data = os.environ.get("OSTEOMAP_SHARED_DATA", os.path.join(here, "..", "..", "..", "shared", "data"))
    if not os.path.isdir(os.path.join(data, "totalsegmentator")):
        print("skipped: real data ../shared/data not found")
        sys.exit(77)
sys.exit(pytest.main(["-q", "-p", "no:cacheprovider", "-rs", *args]))

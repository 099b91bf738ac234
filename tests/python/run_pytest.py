"""ctest's entry to the Python module's tests: pytest on this folder, exit 77 (skipped) without pytest."""
import sys

try:
    import pytest
except ImportError:
    print("skipped: python3-pytest not installed")
    sys.exit(77)

sys.exit(pytest.main(["-q", "-p", "no:cacheprovider", "-rs", sys.argv[1]]))

"""Make tests/builders.py importable as `builders` (pytest runs with --import-mode=importlib)."""

import sys
from pathlib import Path

_TESTS = str(Path(__file__).resolve().parents[2])
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_cli_reference_is_current():
    """docs/CLI.md must be what scripts/make_cli_docs.py generates from the commands' --help."""
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "make_cli_docs.py"), "--check"], cwd=ROOT)
    assert proc.returncode == 0, "docs/CLI.md is stale: run scripts/make_cli_docs.py"


def test_schema_tables_are_current():
    """docs/SCHEMA.md's key, ground-truth and manifest tables must be what scripts/make_schema_docs.py generates."""
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "make_schema_docs.py"), "--check"], cwd=ROOT)
    assert proc.returncode == 0, "docs/SCHEMA.md tables are stale: run scripts/make_schema_docs.py"

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_cli_reference_is_current():
    """docs/CLI.md must be what scripts/make_cli_docs.py generates from the commands' --help."""
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "make_cli_docs.py"), "--check"], cwd=ROOT)
    assert proc.returncode == 0, "docs/CLI.md is stale: run scripts/make_cli_docs.py"

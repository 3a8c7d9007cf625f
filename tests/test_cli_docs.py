"""Generated documentation is current: docs/CLI.md, the tables of docs/SCHEMA.md, the README's pictures script."""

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


def test_readme_pictures_script_in_its_cheap_mode(tmp_path):
    """scripts/make_doc_images.py (which draws docs/images/) works: synthetic scene, untrained model, scale 1."""
    from PIL import Image

    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "make_doc_images.py"), "--cheap", "--out",
                           str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["prediction_real.gif", "prediction_real.png", "prediction_real_filmstrip.png",
                     "sample_real_paper.png"]
    assert Image.open(tmp_path / "prediction_real.gif").n_frames == 8
    for name in names:  # the README links each of these names
        assert f"docs/images/{name}" in (ROOT / "README.md").read_text(), name

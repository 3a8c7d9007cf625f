"""Regenerate occflow_data/readers/protos/*_pb2.py from the .proto files next to them (grpcio-tools' protoc).

Run from anywhere:  python scripts/generate_protos.py  [--check]
The .proto files import each other by repository-relative path, so the generated modules import each other as
`occflow_data.readers.protos.<name>_pb2`. With --check nothing is written; the exit status says whether the
committed modules match what protoc generates now.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PROTO_DIR = REPO / "occflow_data" / "readers" / "protos"


def generate(out_root: Path) -> list[Path]:
    """Compile every .proto under PROTO_DIR into `out_root` (mirroring the repo layout); returns the _pb2 paths."""
    protos = sorted(PROTO_DIR.glob("*.proto"))
    if not protos:
        raise SystemExit(f"no .proto files in {PROTO_DIR}")
    cmd = [
        sys.executable,
        "-m",
        "grpc_tools.protoc",
        f"--proto_path={REPO}",
        f"--python_out={out_root}",
        *[str(p.relative_to(REPO)) for p in protos],
    ]
    subprocess.run(cmd, check=True, cwd=REPO)
    rel = PROTO_DIR.relative_to(REPO)
    return [out_root / rel / f"{p.stem}_pb2.py" for p in protos]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the committed modules, write nothing")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        generated = generate(Path(tmp))
        stale = []
        for path in generated:
            target = PROTO_DIR / path.name
            if args.check:
                if not target.exists() or target.read_bytes() != path.read_bytes():
                    stale.append(target.name)
            else:
                shutil.copyfile(path, target)
                print(f"wrote {target.relative_to(REPO)}")
    if stale:
        print(f"out of date: {', '.join(stale)} (run scripts/generate_protos.py)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

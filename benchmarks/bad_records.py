"""The cost of refusing crafted records, of the checks on good ones, and of input fingerprints.

1. Crafted records (the real Scenario / tf.Example record plus millions of tiny parts, as tests/occflow_data/readers/
   test_bad_records.py builds them): each read by `iter_scenarios` in a fresh process, reporting the CPU time, the
   peak resident memory of that process above its baseline after imports, and the reason given.
2. The limit checks on the real records: `_count_problem` (the wire count done before parsing) per record.
3. Input fingerprints (pipelines/rasterize.input_fingerprint: size, mtime_ns, SHA-256 of the first and last MiB)
   against hashing the whole file (SHA-256, CRC-32C), on a file of --file-mb MB.

Usage:
    .venv/bin/python benchmarks/bad_records.py [--file-mb 512] [--json out.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
WOMD = REPO / ".." / "shared" / "data" / "womd"

_CHILD = r"""
import resource, sys, time
from occflow_data.readers import iter_scenarios
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
errors = []
c = time.process_time()
n = sum(1 for _ in iter_scenarios(sys.argv[1], on_error=errors.append))
cpu = time.process_time() - c
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(repr((n, cpu, (peak - base) / 1024, errors[0].reason if errors else "")))
"""


def _ld(field: int, body: bytes) -> bytes:
    key, n, out = (field << 3) | 2, len(body), bytearray()
    out.append(key)
    while True:
        out.append(n & 0x7F | (0x80 if n > 0x7F else 0))
        n >>= 7
        if not n:
            return bytes(out) + body


def crafted(sc: bytes, ex: bytes) -> dict[str, tuple[str, bytes]]:
    return {
        "6 MB of empty map features": ("scenario", sc + b"\x42\x00" * 3_000_000),
        "12 MB of empty map features": ("scenario", sc + b"\x42\x00" * 6_000_000),
        "6 MB of empty tracks": ("scenario", sc + b"\x12\x00" * 3_000_000),
        "6 MB of unknown fields": ("scenario", sc + b"\xf8\x01\x00" * 2_000_000),
        "a track of 3 M empty states (6 MB)": ("scenario", sc + _ld(2, b"\x1a\x00" * 3_000_000)),
        "a track of 6 M empty states (12 MB)": ("scenario", sc + _ld(2, b"\x1a\x00" * 6_000_000)),
        "a lane of 3 M empty points (6 MB)": ("scenario", sc + _ld(8, _ld(3, b"\x42\x00" * 3_000_000))),
        "1.5 M timestamps (12 MB)": ("scenario", sc + _ld(1, b"\x00" * 8 * 1_500_000)),
        "6 MB of empty tf.Example features": ("tf_example", _ld(1, _ld(1, b"") * 3_000_000)),
        "3 M roadgraph ids (3 MB)": ("tf_example", ex + _ld(1, _ld(1, _ld(1, b"roadgraph_samples/id")
                                                                  + _ld(2, _ld(3, _ld(1, b"\x01" * 3_000_000)))))),
    }


def bench_crafted(tmp: Path) -> list[dict]:
    from occflow_data.readers import iter_records
    from occflow_data.readers.tfrecord import TFRecordWriter

    sc = next(iter_records(WOMD / "motion_data_one_scenario.tfrecord")).data
    ex = next(iter_records(WOMD / "motion_data_one_example.tfrecord")).data
    rows = []
    for name, (fmt, data) in crafted(sc, ex).items():
        path = tmp / "crafted.tfrecord"
        with TFRecordWriter(path) as w:
            w.write(data)
        out = subprocess.run([sys.executable, "-c", _CHILD, str(path)], capture_output=True, text=True, check=True,
                             cwd=REPO)
        n, cpu, mb, reason = eval(out.stdout.strip().splitlines()[-1])  # noqa: S307 - our own child's repr
        rows.append({"record": name, "format": fmt, "bytes": len(data), "scenarios": n, "cpu_s": round(cpu, 3),
                     "peak_mb_above_baseline": round(mb, 1), "reason": reason})
    return rows


def _min_time(fn, repeats: int = 30) -> float:
    best = float("inf")
    for _ in range(repeats):
        c = time.process_time()
        fn()
        best = min(best, time.process_time() - c)
    return best


def bench_checks() -> dict:
    from occflow_data.readers import iter_records
    from occflow_data.readers.womd import _count_problem

    out = {}
    for fmt, name in (("scenario", "motion_data_one_scenario.tfrecord"), ("tf_example", "motion_data_one_example.tfrecord")):
        data = next(iter_records(WOMD / name)).data
        out[fmt] = round(_min_time(lambda: _count_problem(data, fmt)) * 1e3, 3)
    return out


def bench_fingerprint(tmp: Path, mb: int) -> dict:
    import google_crc32c

    from pipelines.rasterize import input_fingerprint

    path = tmp / "big.bin"
    block = os.urandom(1 << 20)
    with open(path, "wb") as f:
        for _ in range(mb):
            f.write(block)

    def full(h) -> None:
        with open(path, "rb") as f:
            while chunk := f.read(8 << 20):
                h.update(chunk)

    def full_crc() -> None:
        c = google_crc32c.Checksum()
        full(c)

    res = {
        "file_mb": mb,
        "fingerprint_ms": round(_min_time(lambda: input_fingerprint(path), 10) * 1e3, 2),
        "full_sha256_s": round(_min_time(lambda: full(hashlib.sha256()), 3), 2),
        "full_crc32c_s": round(_min_time(full_crc, 3), 2),
    }
    path.unlink()
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file-mb", type=int, default=512)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    load = open("/proc/loadavg").read().split()[0]
    with tempfile.TemporaryDirectory() as d:
        doc = {"load_1min": float(load), "crafted": bench_crafted(Path(d)), "count_check_ms": bench_checks(),
               "fingerprint": bench_fingerprint(Path(d), args.file_mb)}
    print(f"load {doc['load_1min']}")
    for r in doc["crafted"]:
        print(f"{r['record']:<40} {r['bytes'] / 1e6:6.1f} MB  {r['cpu_s']:6.3f} s CPU  "
              f"{r['peak_mb_above_baseline']:7.1f} MB  {r['reason'][:90]}")
    print(f"count check on the real records (ms CPU): {doc['count_check_ms']}")
    print(f"fingerprint: {doc['fingerprint']}")
    if args.json:
        args.json.write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()

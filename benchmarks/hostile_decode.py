"""What crafted shards and blobs cost the decoders: peak memory and CPU of each of issue 27's crafted inputs, of the
fuzz corpus (tests/fixtures/hostile_blobs) and of a seeded mutation fuzz bigger than the test suite's.

    .venv/bin/python benchmarks/hostile_decode.py [--mutants N] [--seeds S] [--only crafted|corpus|fuzz] [--json F]

- crafted: each input decoded through one door in a fresh interpreter (so its peak RSS is its own; RLIMIT_AS 8
  GiB, killed after --timeout s): CPU (user + sys) and peak RSS beyond the interpreter's after its imports.
  Uses only what the decoders of main had too, so `PYTHONPATH=/path/to/older/checkout` gives the old figures.
- corpus: every corpus file through every door, one fresh interpreter per file: the worst peak RSS increment and
  CPU, and the worst traced peak per decode (tracemalloc) as a multiple of the bytes of the array its door allows.
- fuzz: --mutants mutants of every real blob per seed (--seeds), every door, traced peak and CPU per decode; the
  outcome counts, the worst traced peak (MiB, and as a multiple of the array) and the worst CPU.

The load average is printed with the figures (CPU time is the figure to compare under load).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import occflow_data.storage  # noqa: F401  (first: tests/, which joins sys.path below, has a folder of that name)

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "fixtures" / "hostile_blobs"

# The child: decode one input through one door, print {outcome, error, cpu_s, rss_mb, start_mb}.
CHILD = textwrap.dedent("""
    import json, resource, sys, time
    resource.setrlimit(resource.RLIMIT_AS, (8 << 30, 8 << 30))
    import numpy as np
    import occflow_data.storage
    from occflow_data.format.members import decode_member
    from occflow_data.format.read_plan import ReadPlan
    from occflow_data.format.zarr_codec import decode_chunk
    from occflow_data.storage import occflow_decoder, open_webdataset
    from occflow_data.dataset import validate_dataset
    import webdataset as wds  # (imports torch when it is installed: before the baseline, like the rest)
    door, path, arg = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
    def usage():
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime, r.ru_maxrss / 1024
    data = open(path, "rb").read() if door not in ("validate", "webdataset", "webdataset_default",
                                                   "open_webdataset") else None
    cpu0, start = usage()
    outcome, error = "ok", ""
    try:
        if door == "zarr":
            decode_chunk(data, tuple(arg["shape"]), np.dtype(arg["dtype"]))
        elif door == "handler":
            occflow_decoder("." + arg["member"], data)
        elif door == "packed":
            decode_member(arg["member"], data, ReadPlan(packed=True))
        elif door == "validate":
            report = validate_dataset(path)
            outcome = f"{len(report.faults)} faults"
            error = report.faults[0].reason if report.faults else ""
        elif door in ("webdataset", "webdataset_default"):
            kw = {"pre": [], "post": []} if door == "webdataset" else {}
            for _ in wds.WebDataset([path], shardshuffle=False).decode(occflow_decoder, **kw):
                pass
        elif door == "open_webdataset":
            for _ in open_webdataset([path]):
                pass
    except BaseException as e:
        cause = e.__cause__ if type(e).__name__ == "DecodingError" and e.__cause__ is not None else e
        outcome, error = type(cause).__name__, str(cause)[:160]
    cpu, rss = usage()
    print(json.dumps({"outcome": outcome, "error": error, "cpu_s": cpu - cpu0, "rss_mb": rss, "start_mb": start}))
""")


def run_child(door: str, path: Path, arg: dict, timeout: float) -> dict:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [os.environ.get("PYTHONPATH"), str(ROOT)]))}
    t0 = time.monotonic()
    try:
        proc = subprocess.run([sys.executable, "-c", CHILD, door, str(path), json.dumps(arg)], capture_output=True,
                              text=True, timeout=timeout, env=env, cwd=path.parent)  # (not the checkout: PYTHONPATH)
    except subprocess.TimeoutExpired:
        return {"outcome": f"killed after {timeout:.0f} s", "error": "", "cpu_s": None, "rss_mb": None,
                "start_mb": None}
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return {"outcome": f"exit {proc.returncode}", "error": tail[:160], "cpu_s": None, "rss_mb": None,
                "start_mb": None, "wall_s": time.monotonic() - t0}
    return json.loads(lines[-1])


def crafted_inputs(tmp: Path) -> list[tuple[str, str, Path, dict]]:
    """(name, door, file, door argument) of every crafted input of issue 27."""
    sys.path.append(str(ROOT / "tests"))
    from occflow_testing import hostile

    out = []

    def blob(name: str, data: bytes) -> Path:
        p = tmp / f"{name}.ofb"
        p.write_bytes(data)
        return p

    f = blob("repeated_rows", hostile.repeated_rows_blob(repeats=200_000))
    out.append(("input_2d: a bits group listing channel 0 200,000 times", "zarr", f,
                {"shape": [1, 98, 256, 256], "dtype": "float32"}))
    out.append(("  the same, packed (Dataset packed=True)", "packed", f, {"member": "input_2d.ofb"}))
    f = blob("row_scan", hostile.row_scan_blob(25_000))
    out.append(("25,000 one-row groups of a 25,000-channel raster", "zarr", f,
                {"shape": [1, 25_000, 1], "dtype": "float32"}))
    f = blob("wide", hostile.wide_channel_blob(1 << 27))
    out.append(("2^27 channels and no groups (101 bytes)", "zarr", f, {"shape": [1, 1 << 27, 1], "dtype": "float32"}))
    out.append(("  the same, webdataset handler (no metadata)", "handler", f, {"member": "extra.ofb"}))
    f = blob("planes", hostile.repeated_planes_blob(repeats=100_000))
    out.append(("input_2d: an ids mask union of plane 0 x 100,000", "handler", f, {"member": "input_2d.ofb"}))
    f = blob("voxels", hostile.voxel_bomb_blob(4, 8192))
    out.append((f"a {f.stat().st_size / 1024:.0f} KB voxel chunk of 4 x 8192 x 8192, every agent bit set", "zarr", f,
                {"shape": [1, 4, 8192, 8192], "dtype": "uint8"}))
    ds = crafted_dataset(tmp / "crafted_ds")
    size = sum(p.stat().st_size for p in ds.rglob("*") if p.is_file())
    out.append((f"a {size / 1e6:.1f} MB paper-grid dataset: ids masks repeating a plane", "validate", ds, {}))
    gz = hostile.gz_member_tar(tmp / "gz.tar", inflated=2 << 30)
    out.append((f"a {gz.stat().st_size / 1e6:.1f} MB tar: input_2d.ofb.gz inflating to 2 GiB", "webdataset", gz, {}))
    out.append(("  the same, with webdataset's default pre-handlers (the old documented call)", "webdataset_default",
                gz, {}))
    first = hostile.gz_member_tar(tmp / "gz_first.tar", inflated=2 << 30, gz_first=True)
    out.append(("  the same, .gz first, with the default pre-handlers", "webdataset_default", first, {}))
    out.append(("  the same, open_webdataset", "open_webdataset", first, {}))
    big = hostile.big_member_tar(tmp / "gzipped.tar", inflated=2 << 30)
    out.append((f"a {big.stat().st_size / 1e6:.1f} MB gzip-compressed '.tar' of one 2 GiB member", "open_webdataset",
                big, {}))
    return out


def crafted_dataset(root: Path) -> Path:
    """A paper-grid webdataset dataset of 3 synthetic scenes whose input_2d ids groups repeat a mask plane (the
    decoded arrays unchanged; manifest and checksums consistent): occflow_testing.hostile.trusted_planes_dataset."""
    sys.path.append(str(ROOT / "tests"))
    from occflow_data.schema import PAPER
    from occflow_testing import hostile

    return hostile.trusted_planes_dataset(root, PAPER, 3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mutants", type=int, default=100, help="mutants per real blob and seed (fuzz)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--only", choices=["crafted", "corpus", "fuzz"])
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    results: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        if args.only in (None, "crafted"):
            rows = []
            print(f"\n{'crafted input':<66} {'door':<18} {'outcome':<22} {'RSS+ MB':>8} {'CPU s':>7}")
            for name, door, path, arg in crafted_inputs(Path(tmp)):
                got = run_child(door, path, arg, args.timeout)
                rss = None if got["rss_mb"] is None else got["rss_mb"] - got["start_mb"]
                rows.append({"input": name, "door": door, **got, "rss_increment_mb": rss})
                rss_text = "-" if rss is None else f"{rss:.0f}"
                cpu_text = "-" if got["cpu_s"] is None else f"{got['cpu_s']:.2f}"
                print(f"{name:<66} {door:<18} {got['outcome'][:22]:<22} {rss_text:>8} {cpu_text:>7}  "
                      f"{got['error'][:70]}", flush=True)
            results["crafted"] = rows
        if args.only in (None, "corpus"):
            results["corpus"] = corpus(args.timeout)
        if args.only in (None, "fuzz"):
            results["fuzz"] = fuzz_run(args.mutants, args.seeds)
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


CORPUS_CHILD = textwrap.dedent("""
    import gzip, json, resource, sys, tracemalloc, time
    resource.setrlimit(resource.RLIMIT_AS, (8 << 30, 8 << 30))
    import occflow_data.storage
    sys.path.append(sys.argv[2])
    from occflow_testing import fuzz
    name, path = sys.argv[3], sys.argv[1]
    data = gzip.decompress(open(path, "rb").read())
    start = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    tracemalloc.start()
    out = [fuzz.run_one(door, dec, name, data).__dict__ for door, dec in fuzz.doors().items()]
    tracemalloc.stop()
    r = resource.getrusage(resource.RUSAGE_SELF)
    print(json.dumps({"decodes": out, "rss_mb": r.ru_maxrss / 1024, "start_mb": start}))
""")


def corpus(timeout: float) -> dict:
    index = json.loads((CORPUS / "index.json").read_text())
    worst_rss, worst_cpu, worst_ratio, results = 0.0, 0.0, 0.0, {}
    for entry in index:
        proc = subprocess.run([sys.executable, "-c", CORPUS_CHILD, str(CORPUS / entry["file"]), str(ROOT / "tests"),
                               entry["member"]], capture_output=True, text=True, timeout=timeout)
        got = json.loads(proc.stdout.strip().splitlines()[-1])
        rss = got["rss_mb"] - got["start_mb"]
        worst_rss = max(worst_rss, rss)
        for d in got["decodes"]:
            worst_cpu = max(worst_cpu, d["cpu"])
            worst_ratio = max(worst_ratio, d["peak"] / array_bytes(d["door"], d["member"]))
            results[d["result"]] = results.get(d["result"], 0) + 1
    print(f"\ncorpus: {len(index)} files x 6 doors: outcomes {results}; worst RSS increment of a file's decodes "
          f"{worst_rss:.0f} MB, worst CPU of one decode {worst_cpu:.3f} s, worst traced peak {worst_ratio:.2f} x "
          "the array its door allows")
    return {"files": len(index), "outcomes": results, "worst_rss_increment_mb": worst_rss, "worst_cpu_s": worst_cpu,
            "worst_peak_over_array": worst_ratio}


def array_bytes(door: str, member: str) -> float:
    sys.path.append(str(ROOT / "tests"))
    from occflow_testing import fuzz

    return (fuzz.limit_of(door, member) - fuzz.MEM_SLACK) / fuzz.MEM_FACTOR


def fuzz_run(mutants: int, seeds: int) -> dict:
    sys.path.append(str(ROOT / "tests"))
    from occflow_testing import fuzz
    from occflow_testing.hostile import real_blobs

    t0 = time.process_time()
    out = []
    for members in real_blobs(0).values():
        blobs = {n: b for n, b in members.items() if n.endswith(".ofb")}
        out += fuzz.fuzz(blobs, range(1, 1 + seeds), mutants)
    cpu = time.process_time() - t0
    counts: dict[str, int] = {}
    for o in out:
        counts[o.result] = counts.get(o.result, 0) + 1
    peak = max(out, key=lambda o: o.peak)
    ratio = max(out, key=lambda o: o.peak / array_bytes(o.door, o.member))
    slow = max(out, key=lambda o: o.cpu)
    bad = [o for o in out if o.bad]
    print(f"\nfuzz: {len(out)} decodes ({mutants} mutants x {seeds} seeds x 21 blobs x 6 doors) in {cpu:.0f} s CPU: "
          f"{counts}; {len(bad)} over budget or not a BlobError")
    print(f"  worst traced peak {peak.peak / 2**20:.1f} MiB ({peak.door} {peak.member}: {peak.what[:60]}); worst "
          f"multiple of the array {ratio.peak / array_bytes(ratio.door, ratio.member):.2f} ({ratio.door} "
          f"{ratio.member}); worst CPU {slow.cpu:.3f} s ({slow.door} {slow.member}: {slow.what[:60]})")
    for o in bad[:10]:
        print(f"  BAD {o.door} {o.member} [{o.what}]: {o.result} {o.error[:120]}")
    return {"decodes": len(out), "outcomes": counts, "bad": len(bad), "cpu_s": cpu, "worst_peak_mib": peak.peak / 2**20,
            "worst_peak_over_array": ratio.peak / array_bytes(ratio.door, ratio.member), "worst_cpu_s": slow.cpu}


if __name__ == "__main__":
    main()

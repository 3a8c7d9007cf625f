"""Reading a dataset from an object store vs local disk: hope-train's loader (ShardBatchStream, packed, in this
process) over `s3://bench/ds` on a loopback S3 server (moto's, its own process) and over the same files on disk,
and the bytes and requests a sample costs for a full read and for a channel-subset read.

Input: the two real WOMD records repeated --copies times (benchmarks/end_to_end.py's make_copies), rasterized at
the paper preset (zarr and webdataset), the dataset directory then uploaded object by object. Measured per format:
samples/s and CPU ms per sample of this process (the server's CPU apart, reported on its own), median of --runs
epochs; and, counted at occflow's one remote read call (urls.read_range), the bytes and GETs per sample of
open_dataset(...)[i] with every column, and with columns=["input_2d"], channels="vehicle_occupancy" (11 of the
98 channels). A manifest member is read whole: a channel subset saves the other members' bytes (3D input, ground
truth), not the other channel groups of input_2d, which occflow stores as one member per sample.

Usage:
    .venv/bin/python benchmarks/remote_reads.py [--copies 8] [--runs 3] [--json F]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from end_to_end import CLI, make_copies
from remote_inputs import _proc_cpu
from remote_outputs import start_server


def _cpu() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    return me.ru_utime + me.ru_stime


def time_epoch(root: str) -> tuple[float, float, int]:
    """(wall s, CPU s of this process, samples) of one packed epoch of ShardBatchStream, batch 2, no workers."""
    from occflow_data.torch_adapters import ShardBatchStream

    n, c0, t0 = 0, _cpu(), time.perf_counter()
    for batch in ShardBatchStream(root, batch_size=2, seed=0, epoch=0, packed=True, drop_last=False):
        n += len(batch["scenario_id"])
    return time.perf_counter() - t0, _cpu() - c0, n


def bytes_per_sample(url: str, n: int, **kw) -> tuple[float, float]:
    """(bytes, GETs) per sample read through urls.read_range by open_dataset(url, **kw)[i], i < n."""
    from occflow_data import urls
    from occflow_data.dataset import bucket_reader, open_dataset

    got = []
    real = urls.read_range

    def counting(u, offset, size, policy=None):
        got.append(size)
        return real(u, offset, size, policy)

    bucket_reader.urls.read_range = counting
    try:
        ds = open_dataset(url, **kw)
        for i in range(n):
            ds[i]
    finally:
        bucket_reader.urls.read_range = real
    return sum(got) / n, len(got) / n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=8)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    import subprocess

    server, env, client = start_server()
    os.environ.update({k: v for k, v in env.items() if k.startswith(("AWS_", "NO_PROXY", "no_proxy"))})
    report: dict[str, object] = {"copies": args.copies, "load_1min": [round(os.getloadavg()[0], 2)]}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            files = [str(p) for p in make_copies(tmp / "in", args.copies)]
            for fmt in ("zarr", "webdataset"):
                local = tmp / f"ds-{fmt}"
                subprocess.run([str(CLI), "-q", "rasterize", *files, "--out", str(local), "--format", fmt, "--grid",
                                "paper", "--samples-per-shard", "8"], check=True, env=env)
                for p in sorted(local.rglob("*")):
                    if p.is_file() and not p.name.startswith("."):
                        client.upload_file(str(p), "bench", f"ds-{fmt}/{p.relative_to(local).as_posix()}")
                url = f"s3://bench/ds-{fmt}"
                rows = {}
                for name, root in (("local", str(local)), ("s3", url)):
                    time_epoch(root)  # warm-up (imports, connections)
                    runs = []
                    for _ in range(args.runs):
                        s0 = _proc_cpu(server.pid)
                        wall, cpu, n = time_epoch(root)
                        runs.append((wall, cpu, n, _proc_cpu(server.pid) - s0))
                    runs.sort()
                    wall, cpu, n, server_cpu = runs[len(runs) // 2]
                    rows[name] = {"samples_per_s": round(n / wall, 2), "cpu_ms_per_sample": round(cpu / n * 1e3, 1),
                                  "server_cpu_ms_per_sample": round(server_cpu / n * 1e3, 1) if name == "s3" else None,
                                  "samples": n}
                full = bytes_per_sample(url, 4)
                sub = bytes_per_sample(url, 4, columns=["input_2d"], channels="vehicle_occupancy")
                rows["bytes_per_sample_all_columns"] = round(full[0])
                rows["gets_per_sample_all_columns"] = full[1]
                rows["bytes_per_sample_vehicle_occupancy_only"] = round(sub[0])
                rows["gets_per_sample_vehicle_occupancy_only"] = sub[1]
                report[fmt] = rows
                report["load_1min"].append(round(os.getloadavg()[0], 2))
    finally:
        server.terminate()
        server.wait(10)
    text = json.dumps(report, indent=1)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

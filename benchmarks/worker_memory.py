"""Peak RSS of one rasterize worker against the length of its input file: does memory grow with the file?

A real WOMD file holds about 500 scenarios (~150 MB). This script writes WOMD files of each size asked
(--records, default 50 and 500) by repeating the real sample records with distinct scenario ids (the Scenario
record is 950 KB, so 500 of them make a 475 MB file, three times a real one), optionally their test-split cut,
and runs the rasterize job's per-file task (`occflow_data.jobs.task.run_task`, what every local or Ray worker runs)
on each in a fresh process. That process reports its peak RSS (getrusage ru_maxrss), its RSS (/proc/self/status
VmRSS) every 25 records, and its wall and CPU time.

Usage:
    .venv/bin/python benchmarks/worker_memory.py [--records 50 500] [--grid paper] [--formats scenario tf_example]
        [--test-split] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

WOMD = REPO / ".." / "shared" / "data" / "womd"
SOURCES = {
    "scenario": WOMD / "motion_data_one_scenario.tfrecord",
    "tf_example": WOMD / "motion_data_one_example.tfrecord",
}


def write_repeated(fmt: str, n: int, path: Path, test_split: bool) -> int:
    """`n` copies of the real record of `fmt` with ids <first 12 hex digits><4 hex digits of i>; returns bytes."""
    from occflow_data.readers.protos import example_pb2, scenario_pb2
    from occflow_data.readers.tfrecord import TFRecordWriter, iter_records
    from occflow_data.synth import example_record_to_test_split, scenario_record_to_test_split

    data = next(iter_records(SOURCES[fmt])).data
    if test_split:
        data = (scenario_record_to_test_split if fmt == "scenario" else example_record_to_test_split)(data)
    if fmt == "scenario":
        msg = scenario_pb2.Scenario.FromString(data)
        stem = msg.scenario_id[:12]
    else:
        msg = example_pb2.Example.FromString(data)
        stem = msg.features.feature["scenario/id"].bytes_list.value[0].decode()[:12]
    with TFRecordWriter(path) as w:
        for i in range(n):
            sid = f"{stem}{i:04x}"
            if fmt == "scenario":
                msg.scenario_id = sid
            else:
                msg.features.feature["scenario/id"].bytes_list.value[0] = sid.encode()
            w.write(msg.SerializeToString())
    return path.stat().st_size


def worker(path: str, out_dir: str, grid: str, fmt: str) -> None:
    """Run one rasterize task in this process and print what it cost (JSON)."""
    from occflow_data.raster.config import RasterConfig
    from occflow_data.jobs import RasterizeJobConfig
    from occflow_data.jobs.driver import _dataset_meta
    from occflow_data.jobs.inputs import inputs_have_future
    from occflow_data.jobs.lock import DirectoryLock
    from occflow_data.jobs.task import RasterizeTask, run_task

    config = RasterizeJobConfig(inputs=(path,), out=out_dir, format=fmt, grid=grid, progress=False)
    samples: dict[int, int] = {}

    def rss_now() -> int:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmRSS:"))

    def report(n: int) -> None:
        if n % 25 == 0 or n == 1:
            samples[n] = rss_now()

    start_rss = rss_now()
    task = RasterizeTask(name="bench", input_path=path, out_dir=out_dir, format=fmt, grid=grid, raster=RasterConfig(),
                         samples_per_shard=config.samples_per_shard, strict=False,
                         dataset_meta=_dataset_meta(config, inputs_have_future([Path(path)])), reporter=report)
    t0, c0 = time.perf_counter(), time.process_time()
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    with DirectoryLock(out_dir) as lock:  # a task writes only while its run holds the directory's lock (jobs.lock)
        lock.share()
        res = run_task(task)
    print(json.dumps({
        "samples": res.num_samples, "rejects": len(res.rejects), "shards": len(res.shards),
        "seconds": round(time.perf_counter() - t0, 1), "cpu_seconds": round(time.process_time() - c0, 1),
        "rss_before_mb": round(start_rss / 2**20, 1),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "rss_mb_at_record": {n: round(v / 2**20, 1) for n, v in sorted(samples.items())},
    }))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--records", type=int, nargs="+", default=[50, 500])
    ap.add_argument("--formats", nargs="+", default=["scenario", "tf_example"], choices=list(SOURCES))
    ap.add_argument("--grid", default="paper")
    ap.add_argument("--shard-format", default="zarr")
    ap.add_argument("--test-split", action="store_true", help="cut the records to the test-split layout first")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args.worker[0], args.worker[1], args.grid, args.shard_format)
        return
    if not all(p.is_file() for p in SOURCES.values()):
        raise SystemExit(f"the real WOMD sample files are not in {WOMD.resolve()}")
    rows = []
    with tempfile.TemporaryDirectory(prefix="occflow-worker-mem-") as tmp:
        for fmt in args.formats:
            for n in args.records:
                path = Path(tmp) / f"{fmt}-{n}.tfrecord"
                size = write_repeated(fmt, n, path, args.test_split)
                load = Path("/proc/loadavg").read_text().split()[:3]
                proc = subprocess.run(
                    [sys.executable, __file__, "--grid", args.grid, "--shard-format", args.shard_format,
                     "--worker", str(path), str(Path(tmp) / f"out-{fmt}-{n}")],
                    capture_output=True, text=True, check=True, cwd=REPO)
                row = {
                    "format": fmt,
                    "records": n,
                    "file_mb": round(size / 1e6, 1),
                    "test_split": args.test_split,
                    "grid": args.grid,
                    "load_before": load,
                    "load_after": Path("/proc/loadavg").read_text().split()[:3],
                    **json.loads(proc.stdout.strip().splitlines()[-1]),
                }
                rows.append(row)
                print(f"{fmt:10s} {n:4d} records {row['file_mb']:7.1f} MB: peak RSS {row['peak_rss_mb']:7.1f} MB "
                      f"(before {row['rss_before_mb']} MB), {row['samples']} samples, {row['seconds']} s wall, "
                      f"{row['cpu_seconds']} s CPU, load {' '.join(load)} -> {' '.join(row['load_after'])}", flush=True)
                print(f"           RSS (MB) after record n: {row['rss_mb_at_record']}", flush=True)
                os.remove(path)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

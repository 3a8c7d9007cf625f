"""Rasterizing from an object store vs local disk: `occflow-data rasterize s3://...` against a loopback S3 server.

Input: the two real WOMD records, each repeated --copies times with distinct scenario ids (benchmarks/end_to_end.py's
make_copies): two TFRecord files of ~95 and ~120 MB at 100 copies, on local disk and uploaded to moto's S3 server
(`python -m moto.server`, its own process on 127.0.0.1, objects in memory).

Measured, alternating local and s3 runs of the same command (`--grid paper --workers 1 --format F -q`, a child
process each): the child's wall and CPU time (os.wait4), per scene, as the median of --runs and their range, and
its peak RSS; the job start-up of each source (the same command on one copy of each file, minimum of
--startup-runs) and so the steady per-scene cost; the S3 server's own CPU time per scene (what a real store spends
on its machines, here on the same 2 vCPUs); that both datasets hold the same shard bytes; and, in this process,
the cost of streaming the records alone (framing and CRC, no parsing) of the Scenario file from disk and from the
server, per MB.

The loopback server has no network latency: this measures occflow's cost of reading through fsspec/s3fs (ranged
GETs of 8 MiB, one prefetched ahead, CRC checks as for files), not a WAN.

Usage:
    .venv/bin/python benchmarks/remote_inputs.py [--copies 100] [--runs 3] [--startup-runs 3] [--format zarr]
        [--json F]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from end_to_end import CLI, make_copies

SECRET = "benchmark-dummy-secret"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _proc_cpu(pid: int) -> float:
    """utime + stime of a running process, seconds (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_cli(inputs: list[str], out: Path, fmt: str, env: dict[str, str]) -> dict[str, float]:
    """One rasterize run in a child process: its wall and CPU seconds (from wait4: that child alone)."""
    if out.exists():
        shutil.rmtree(out)
    cmd = [str(CLI), "rasterize", *inputs, "--out", str(out), "--format", fmt, "--grid", "paper", "--workers", "1",
           "--quiet"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed with {proc.returncode}")
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "peak_rss_mb": usage.ru_maxrss / 1024}


def read_cost(local: str, url: str, repeats: int) -> dict[str, float]:
    """CPU and wall ms per MB of streaming a file's records (framing + CRC, no parsing) in this process: local file
    vs the object (the minimum of `repeats`, after one warm-up read of each)."""
    from occflow_data.readers.tfrecord import iter_records

    out = {}
    for name, src in (("local", local), ("s3", url)):
        best_cpu = best_wall = float("inf")
        for i in range(repeats + 1):
            t0, w0 = time.process_time(), time.perf_counter()
            nbytes = sum(len(r.data) for r in iter_records(src))
            cpu, wall = time.process_time() - t0, time.perf_counter() - w0
            if i:
                best_cpu, best_wall = min(best_cpu, cpu), min(best_wall, wall)
        mb = nbytes / 1e6
        out[f"{name}_read_cpu_ms_per_mb"] = round(best_cpu / mb * 1e3, 2)
        out[f"{name}_read_wall_ms_per_mb"] = round(best_wall / mb * 1e3, 2)
    return out


def shard_digest(out: Path) -> list[str]:
    return [hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted((out / "shards").rglob("*")) if p.is_file()]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=100, help="copies of each real record (scenes = 2 x copies)")
    ap.add_argument("--runs", type=int, default=3, help="runs of the whole job per source (median and range)")
    ap.add_argument("--startup-runs", type=int, default=3, help="runs of the one-copy job per source (minimum)")
    ap.add_argument("--format", default="zarr", choices=("zarr", "webdataset"))
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()

    port = _free_port()
    endpoint = f"http://127.0.0.1:{port}"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "AWS_ACCESS_KEY_ID": "benchmark", "AWS_SECRET_ACCESS_KEY": SECRET,
           "AWS_DEFAULT_REGION": "us-east-1", "AWS_EC2_METADATA_DISABLED": "true", "AWS_ENDPOINT_URL": endpoint,
           "AWS_CONFIG_FILE": "/nonexistent", "AWS_SHARED_CREDENTIALS_FILE": "/nonexistent",
           "NO_PROXY": "127.0.0.1", "no_proxy": "127.0.0.1"}
    for var in ("HTTP_PROXY", "HTTPS_PROXY", "http_proxy", "https_proxy", "AWS_PROFILE"):
        env.pop(var, None)
    server = subprocess.Popen([sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:
        for _ in range(100):
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                time.sleep(0.1)
        import boto3

        s3 = boto3.client("s3", endpoint_url=endpoint, region_name="us-east-1", aws_access_key_id="benchmark",
                          aws_secret_access_key=SECRET)
        s3.create_bucket(Bucket="bench")
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            sources = {"local": {}, "s3": {}}
            for copies in (1, args.copies):
                files = make_copies(tmp / f"in{copies}", copies)
                sources["local"][copies] = [str(p) for p in files]
                urls = []
                for p in files:
                    key = f"womd{copies}/{p.name}"
                    s3.upload_file(str(p), "bench", key)
                    urls.append(f"s3://bench/{key}")
                sources["s3"][copies] = urls
            scenes = 2 * args.copies
            results: dict[str, dict] = {k: {"full": [], "startup": [], "server_cpu_s": []} for k in sources}
            load = [os.getloadavg()[0]]
            for _ in range(args.startup_runs):
                for name, by_copies in sources.items():
                    results[name]["startup"].append(run_cli(by_copies[1], tmp / f"out-{name}-1", args.format, env))
            for _ in range(args.runs):
                for name, by_copies in sources.items():
                    server0 = _proc_cpu(server.pid)
                    results[name]["full"].append(run_cli(by_copies[args.copies], tmp / f"out-{name}", args.format,
                                                         env))
                    results[name]["server_cpu_s"].append(_proc_cpu(server.pid) - server0)
                    load.append(os.getloadavg()[0])
            same = shard_digest(tmp / "out-local") == shard_digest(tmp / "out-s3")
            os.environ.update({k: v for k, v in env.items() if k.startswith("AWS_")})
            reads = read_cost(sources["local"][args.copies][0], sources["s3"][args.copies][0], args.runs)
    finally:
        server.terminate()
        server.wait(10)

    def median(xs: list[float]) -> float:
        return sorted(xs)[len(xs) // 2]

    report: dict[str, object] = {"scenes": scenes, "format": args.format, "runs": args.runs,
                                 "load_1min": [round(x, 2) for x in load], "same_shard_bytes": same,
                                 "records_only_scenario_file": reads}
    for name, r in results.items():
        start_cpu = min(x["cpu_s"] for x in r["startup"])
        start_wall = min(x["wall_s"] for x in r["startup"])
        cpu = [x["cpu_s"] for x in r["full"]]
        wall = [x["wall_s"] for x in r["full"]]
        report[name] = {
            "whole_cpu_ms_per_scene": round(median(cpu) / scenes * 1e3, 1),
            "whole_wall_ms_per_scene": round(median(wall) / scenes * 1e3, 1),
            "steady_cpu_ms_per_scene": round((median(cpu) - start_cpu) / (scenes - 2) * 1e3, 1),
            "steady_cpu_range_ms": [round((c - start_cpu) / (scenes - 2) * 1e3, 1) for c in (min(cpu), max(cpu))],
            "steady_wall_ms_per_scene": round((median(wall) - start_wall) / (scenes - 2) * 1e3, 1),
            "startup_cpu_s": round(start_cpu, 2),
            "peak_rss_mb": round(max(x["peak_rss_mb"] for x in r["full"])),
            "startup_wall_s": round(start_wall, 2),
        }
        if name == "s3":
            report[name]["server_cpu_ms_per_scene"] = round(median(r["server_cpu_s"]) / scenes * 1e3, 1)
    loc, rem = report["local"], report["s3"]
    for k in ("whole_cpu_ms_per_scene", "whole_wall_ms_per_scene", "steady_cpu_ms_per_scene",
              "steady_wall_ms_per_scene"):
        report[f"s3_overhead_{k.replace('_ms_per_scene', '')}_pct"] = round((rem[k] / loc[k] - 1) * 100, 1)
    text = json.dumps(report, indent=1)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())

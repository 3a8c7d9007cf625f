"""Rasterizing to an object store vs local disk: `occflow-data rasterize ... --out s3://bucket/prefix` against a
loopback S3 server (moto's, its own process), with the commit protocol of occflow_data.jobs.remote.

Input: the two real WOMD records, each repeated --copies times with distinct scenario ids (benchmarks/end_to_end.py's
make_copies), on local disk for both runs, so only the output side differs. Measured, alternating local and s3
runs of the same command (`--grid paper --workers 1 --format F -q`, a child process each, a fresh directory or
prefix each time): the child's wall and CPU time (os.wait4), per scene, median of --runs with their range; the
job start-up of each (the same command on one copy of each file, minimum of --startup-runs), and so the steady
per-scene cost; the S3 server's own CPU per scene (what a real store spends on its machines, here on the same
vCPUs); and that every object of the bucket's dataset is the local run's file (but resolved_config.json's `out`
and its entry in checksums.json).

The loopback server has no network latency: this is occflow's own cost of writing through fsspec/s3fs (staging a
shard in a temp directory, one PUT per file, the lock and its probe, the mirror of the small files), not a WAN's.

Usage:
    .venv/bin/python benchmarks/remote_outputs.py [--copies 50] [--runs 3] [--startup-runs 2] [--format zarr]
        [--json F]
"""

from __future__ import annotations

import argparse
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
from remote_inputs import _free_port, _proc_cpu

SECRET = "benchmark-dummy-secret"


def start_server() -> tuple[subprocess.Popen, dict[str, str], object]:
    """moto's S3 server in its own process on 127.0.0.1; (process, environment for clients, boto3 client)."""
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
    for _ in range(200):
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            time.sleep(0.1)
    import boto3

    client = boto3.client("s3", endpoint_url=endpoint, region_name="us-east-1", aws_access_key_id="benchmark",
                          aws_secret_access_key=SECRET)
    client.create_bucket(Bucket="bench")
    return server, env, client


def run_cli(inputs: list[str], out: str, fmt: str, env: dict[str, str]) -> dict[str, float]:
    """One rasterize run in a child process: its wall and CPU seconds (from wait4: that child alone)."""
    cmd = [str(CLI), "rasterize", *inputs, "--out", out, "--format", fmt, "--grid", "paper", "--workers", "1",
           "--quiet"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd)} failed with {os.waitstatus_to_exitcode(status)}")
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "peak_rss_mb": usage.ru_maxrss / 1024}


def _normalized(rel: str, data: bytes) -> bytes:
    if rel == "resolved_config.json":
        doc = json.loads(data)
        doc["config"].pop("out")
        return json.dumps(doc, sort_keys=True).encode()
    if rel == "checksums.json":
        return json.dumps([f for f in json.loads(data)["files"] if f[0] != "resolved_config.json"]).encode()
    return data


def same_dataset(local: Path, client, prefix: str) -> bool:
    """Whether every object under the prefix is the local file of the same name (and no file is missing)."""
    want = {p.relative_to(local).as_posix(): _normalized(p.relative_to(local).as_posix(), p.read_bytes())
            for p in local.rglob("*") if p.is_file() and not p.name.startswith(".")}
    pages = client.get_paginator("list_objects_v2").paginate(Bucket="bench", Prefix=prefix + "/")
    keys = [o["Key"] for page in pages for o in page.get("Contents", [])]
    got = {k[len(prefix) + 1:]: _normalized(k[len(prefix) + 1:], client.get_object(Bucket="bench", Key=k)["Body"]
                                            .read()) for k in keys}
    return got == want


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=50, help="copies of each real record (scenes = 2 x copies)")
    ap.add_argument("--runs", type=int, default=3, help="runs of the whole job per destination (median, range)")
    ap.add_argument("--startup-runs", type=int, default=2, help="runs of the one-copy job per destination (min)")
    ap.add_argument("--format", default="zarr", choices=("zarr", "webdataset"))
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()

    server, env, client = start_server()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            inputs = {c: [str(p) for p in make_copies(tmp / f"in{c}", c)] for c in (1, args.copies)}
            scenes = 2 * args.copies
            results: dict[str, dict] = {k: {"full": [], "startup": [], "server_cpu_s": []} for k in ("local", "s3")}
            load = [os.getloadavg()[0]]
            n = 0

            def out_of(name: str) -> str:
                nonlocal n
                n += 1
                if name == "local":
                    shutil.rmtree(tmp / "out-local", ignore_errors=True)
                    return str(tmp / "out-local")
                return f"s3://bench/out-{n}"

            for _ in range(args.startup_runs):
                for name in results:
                    results[name]["startup"].append(run_cli(inputs[1], out_of(name), args.format, env))
            last = None
            for _ in range(args.runs):
                for name in results:
                    server0 = _proc_cpu(server.pid)
                    out = out_of(name)
                    results[name]["full"].append(run_cli(inputs[args.copies], out, args.format, env))
                    results[name]["server_cpu_s"].append(_proc_cpu(server.pid) - server0)
                    load.append(os.getloadavg()[0])
                    if name == "s3":
                        last = out.split("/", 3)[3]
            same = same_dataset(tmp / "out-local", client, last)
    finally:
        server.terminate()
        server.wait(10)

    def median(xs: list[float]) -> float:
        return sorted(xs)[len(xs) // 2]

    report: dict[str, object] = {"scenes": scenes, "format": args.format, "runs": args.runs,
                                 "load_1min": [round(x, 2) for x in load], "same_objects_as_local_files": same}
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
            "startup_wall_s": round(start_wall, 2),
            "peak_rss_mb": round(max(x["peak_rss_mb"] for x in r["full"])),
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

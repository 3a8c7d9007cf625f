"""Reader speed: ms per record to frame, parse and convert WOMD records into canonical Scenarios.

Files: the real WOMD samples (read in place from ../shared/data/womd when present) and synthetic files of both
formats written to a temp dir. For each: `framing` = iter_records (both CRC-32Cs), `parse` = protobuf
FromString, `convert` = scenario_from_proto / scenario_from_example, `read` = iter_scenarios end to end
(detection and validation included), and for Scenario protos `convert_objects` = the same conversion forced
through protobuf's message objects (the fallback of readers/wire.py). Minimum and median over --repeats runs,
wall clock and CPU time.

Usage:
    .venv/bin/python benchmarks/readers.py [--repeats 20] [--synthetic 4] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from occflow_data.readers import iter_records, iter_scenarios  # noqa: E402
from occflow_data.readers import scenario_proto  # noqa: E402
from occflow_data.readers.protos import example_pb2, scenario_pb2  # noqa: E402
from occflow_data.readers.tf_example import scenario_from_example  # noqa: E402
from occflow_data.readers.womd import detect_format  # noqa: E402
from occflow_data.synth import generate_scenarios, write_example_tfrecord, write_scenario_tfrecord  # noqa: E402

WOMD = REPO / ".." / "shared" / "data" / "womd"


def _time(fn, repeats: int) -> dict:
    """Wall and CPU (process) time; on a shared machine the CPU time is the steadier number."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return {"min_ms": round(min(wall) * 1e3, 3), "median_ms": round(statistics.median(wall) * 1e3, 3),
            "cpu_min_ms": round(min(cpu) * 1e3, 3), "cpu_median_ms": round(statistics.median(cpu) * 1e3, 3)}


def bench_file(path: Path, repeats: int) -> dict:
    fmt = detect_format(path)
    records = [r.data for r in iter_records(path)]
    n = len(records)
    parse = scenario_pb2.Scenario.FromString if fmt == "scenario" else example_pb2.Example.FromString
    if fmt == "scenario":
        convert = lambda m, d: scenario_proto.scenario_from_proto(m, raw=d)  # noqa: E731 - as iter_scenarios does
    else:
        convert = lambda m, d: scenario_from_example(m)  # noqa: E731
    msgs = [parse(d) for d in records]
    out = {
        "file": path.name, "format": fmt, "records": n, "bytes_per_record": sum(map(len, records)) // n,
        "framing": _time(lambda: list(iter_records(path)), repeats),
        "parse": _time(lambda: [parse(d) for d in records], repeats),
        "convert": _time(lambda: [convert(m, d) for m, d in zip(msgs, records)], repeats),
        "read": _time(lambda: list(iter_scenarios(path)), repeats),
    }
    if fmt == "scenario":
        with mock.patch.object(scenario_proto, "_state_values_bulk", lambda *a: None), \
                mock.patch.object(scenario_proto, "_points_bulk", lambda *a: None):
            out["convert_objects"] = _time(lambda: [convert(m, d) for m, d in zip(msgs, records)], repeats)
    for key in ("framing", "parse", "convert", "read", "convert_objects"):
        if key in out:
            out[key] = {k: round(v / n, 3) for k, v in out[key].items()}  # per record
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--synthetic", type=int, default=4, help="synthetic scenes per format")
    ap.add_argument("--json", type=Path, help="also write the results here")
    args = ap.parse_args()
    files = [p for p in (WOMD / "motion_data_one_scenario.tfrecord", WOMD / "motion_data_one_example.tfrecord")
             if p.is_file()]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        if args.synthetic:
            scenes = generate_scenarios(args.synthetic, seed=0)
            write_scenario_tfrecord(Path(tmp) / "synth_scenario.tfrecord", scenes)
            write_example_tfrecord(Path(tmp) / "synth_tf_example.tfrecord", scenes)
            files += [Path(tmp) / "synth_scenario.tfrecord", Path(tmp) / "synth_tf_example.tfrecord"]
        for path in files:
            r = bench_file(path, args.repeats)
            results.append(r)
            extra = f", objects-only convert {r['convert_objects']['cpu_min_ms']}" if "convert_objects" in r else ""
            print(f"{r['file']} [{r['format']}] {r['records']} x {r['bytes_per_record']} B, CPU ms/record (min): "
                  f"framing {r['framing']['cpu_min_ms']}, parse {r['parse']['cpu_min_ms']}, "
                  f"convert {r['convert']['cpu_min_ms']}, read {r['read']['cpu_min_ms']} "
                  f"(wall min {r['read']['min_ms']}, median {r['read']['median_ms']}){extra}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()

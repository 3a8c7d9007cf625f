"""Every command of every tool (enumerated from the click groups, so a new command cannot be forgotten) driven through
its error paths: one "Error:" line on stderr, no traceback, the documented non-zero exit code."""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from hope_model.cli import main as hope_main
from hope_model.cli import predict_main, train_main
from occflow_data.cli.errors import EXIT_BAD_INPUT, EXIT_SYSTEM, EXIT_USAGE
from occflow_data.cli.main import cli as occflow_cli
from occflow_data.readers.tfrecord import iter_records

TOOLS = {"occflow-data": occflow_cli, "hope": hope_main}
SCRIPTS = {("hope", "train"): train_main, ("hope", "predict"): predict_main}  # hope-train, hope-predict
_LOG_LINE = re.compile(r"^(DEBUG|INFO|WARNING|ERROR|CRITICAL) [\w.]+: ")
_PROGRESS = re.compile(r"\d+%\|.*\| \d+/\d+ \[")  # a progress bar (its updates end in carriage returns)


def leaf_commands(group: click.Group, prefix: tuple[str, ...]) -> list[tuple[str, ...]]:
    out = []
    for name, cmd in sorted(group.commands.items()):
        out += leaf_commands(cmd, prefix + (name,)) if isinstance(cmd, click.Group) else [prefix + (name,)]
    return out


def all_commands() -> list[tuple[str, ...]]:
    return [c for tool, group in TOOLS.items() for c in leaf_commands(group, (tool,))]


@dataclasses.dataclass(frozen=True)
class Files:
    """Real inputs built once: a synth file, its dataset, and broken things of every kind."""

    root: Path
    synth: Path
    dataset: Path
    swapped: Path  # the dataset with two manifest scenario ids swapped
    twice: Path  # the dataset with one scenario listed twice
    manifest_dir: Path  # a dataset whose manifest.parquet is a directory
    fifo: Path
    junk: Path  # bytes that are no TFRecord, no proto, no text
    first_bad: Path  # the synth file with record 0's data checksum broken
    a_file: Path  # a regular file (a path below it cannot be created)
    bad_zarr: Path  # a "shard" directory of junk
    junk_json: Path
    no_shard: Path  # the dataset without its shard file


def _with_manifest(src: Path, dst: Path, change) -> Path:
    from occflow_data.dataset import read_manifest, write_manifest

    shutil.copytree(src, dst)
    rows = read_manifest(dst).to_pylist()
    for row, sid in zip(rows, change([r["scenario_id"] for r in rows])):
        row["scenario_id"] = sid
    write_manifest(dst, rows)
    return dst


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Files:
    root = tmp_path_factory.mktemp("cli_errors")
    runner = CliRunner()
    synth = root / "synth.tfrecord"
    assert runner.invoke(occflow_cli, ["synth", "--out", str(synth), "--scenarios", "3"]).exit_code == 0
    dataset = root / "ds"
    res = runner.invoke(occflow_cli, ["-q", "rasterize", str(synth), "--out", str(dataset), "--grid", "challenge",
                                      "--format", "webdataset"])
    assert res.exit_code == 0, res.output
    swapped = _with_manifest(dataset, root / "swapped", lambda ids: [ids[1], ids[0], *ids[2:]])
    twice = _with_manifest(dataset, root / "twice", lambda ids: [ids[0], ids[0], *ids[2:]])
    manifest_dir = root / "manifest_dir"
    shutil.copytree(dataset, manifest_dir)
    (manifest_dir / "manifest.parquet").unlink()
    (manifest_dir / "manifest.parquet").mkdir()
    fifo = root / "pipe"
    os.mkfifo(fifo)
    junk = root / "junk.bin"
    junk.write_bytes(bytes(range(256)) * 4)
    first_bad = root / "first_bad.tfrecord"
    raw = bytearray(synth.read_bytes())
    raw[12 + len(next(iter_records(synth)).data) // 2] ^= 0x40
    first_bad.write_bytes(bytes(raw))
    a_file = root / "a_file"
    a_file.write_text("a file")
    bad_zarr = root / "bad.zarr"
    bad_zarr.mkdir()
    (bad_zarr / "zarr.json").write_text("{ not json")
    junk_json = root / "junk.json"
    junk_json.write_text("{ not json")
    no_shard = root / "no_shard"
    shutil.copytree(dataset, no_shard)
    for shard in (no_shard / "shards").iterdir():
        shard.unlink()
    return Files(root, synth, dataset, swapped, twice, manifest_dir, fifo, junk, first_bad, a_file, bad_zarr,
                 junk_json, no_shard)


def _ds(f: Files) -> list[str]:
    return ["--shards", str(f.dataset)]


def _method(f: Files) -> list[str]:
    """The submission fields a leaderboard run (--scenario-ids) requires."""
    return ["--account-name", "me@example.com", "--authors", "A. Author", "--affiliation", "Lab",
            "--method-link", "https://example.com/method"]


# command -> case -> (arguments from the files, exit code, a fragment of the error line)
CASES = {
    ("occflow-data", "synth"): {
        "out is a directory": (lambda f: ["--out", str(f.root)], EXIT_USAGE, "is a directory"),
        "out below a file": (lambda f: ["--out", str(f.a_file / "x.tfrecord")], EXIT_SYSTEM, "a_file"),
        "no scenes": (lambda f: ["--out", str(f.root / "s.tfrecord"), "--scenarios", "0"], EXIT_USAGE, "--scenarios"),
    },
    ("occflow-data", "read"): {
        "a FIFO": (lambda f: [str(f.fifo)], EXIT_BAD_INPUT, "not a regular file (a FIFO)"),
        "junk bytes": (lambda f: [str(f.junk)], EXIT_BAD_INPUT, "length checksum mismatch"),
        "a bad first record": (lambda f: [str(f.first_bad)], EXIT_BAD_INPUT, "record 0, byte offset 0: data checksum"),
        "missing file": (lambda f: [str(f.root / "nope")], EXIT_USAGE, "does not exist"),
    },
    ("occflow-data", "rasterize"): {
        "no inputs": (lambda f: ["--out", str(f.root / "o1")], EXIT_USAGE, "give INPUT files"),
        "a FIFO input": (lambda f: [str(f.fifo), "--out", str(f.root / "o2")], EXIT_BAD_INPUT, "is not a regular file"),
        "out below a file": (lambda f: [str(f.synth), "--out", str(f.a_file / "ds")], EXIT_SYSTEM, "a_file"),
        "nothing to rasterize": (
            lambda f: [str(f.junk), "--out", str(f.root / "o3")],
            EXIT_BAD_INPUT,
            "no sample: the 1 input file(s) gave 1 rejected record(s)",
        ),
        "strict and a bad record": (
            lambda f: [str(f.first_bad), "--out", str(f.root / "o4"), "--strict"],
            EXIT_BAD_INPUT,
            "--strict: ",
        ),
        "a config that is not JSON": (
            lambda f: ["--config", str(f.junk_json)],
            EXIT_BAD_INPUT,
            "cannot read config file",
        ),
        "a FIFO config": (lambda f: ["--config", str(f.fifo)], EXIT_BAD_INPUT, "is not a regular file"),
        "bad workers": (
            lambda f: [str(f.synth), "--out", str(f.root / "o5"), "--workers", "0"],
            EXIT_USAGE,
            "rasterize --help')",
        ),
    },
    ("occflow-data", "inspect"): {
        "neither dataset nor shard": (lambda f: [str(f.root)], EXIT_BAD_INPUT, "neither a dataset directory"),
        "the older 'inspect shard' form": (lambda f: ["shard", str(f.root)], EXIT_BAD_INPUT,
                                           "neither a dataset directory"),
        "a damaged zarr shard": (lambda f: [str(f.bad_zarr)], EXIT_BAD_INPUT, "zarr.json is not JSON"),
        "a manifest that is a directory": (lambda f: [str(f.manifest_dir)], EXIT_BAD_INPUT, "manifest"),
        "render below a file": (lambda f: [str(f.dataset), "--render", str(f.a_file / "x.png")], EXIT_SYSTEM, "a_file"),
        "index out of range": (
            lambda f: [str(f.dataset), "--render", str(f.root / "x.png"), "--index", "99"],
            EXIT_USAGE,
            "--index 99 outside",
        ),
    },
    ("occflow-data", "validate"): {
        "not a dataset": (lambda f: [str(f.root)], EXIT_BAD_INPUT, "dataset has no metadata.json"),
        "a missing shard": (lambda f: [str(f.no_shard)], EXIT_BAD_INPUT, "shard listed in the manifest is missing"),
        "a manifest that is a directory": (lambda f: [str(f.manifest_dir)], EXIT_BAD_INPUT, "manifest"),
    },
    ("occflow-data", "evaluate"): {
        "binary scenario ids": (
            lambda f: [*_ds(f), "--predictions", str(f.junk), "--scenario-ids", str(f.junk)],
            EXIT_BAD_INPUT,
            "line 1: scenario id",
        ),
        "FIFO scenario ids": (
            lambda f: [*_ds(f), "--predictions", str(f.junk), "--scenario-ids", str(f.fifo)],
            EXIT_BAD_INPUT,
            "must be a regular file, this is a FIFO",
        ),
        "FIFO predictions": (
            lambda f: [*_ds(f), "--predictions", str(f.fifo)],
            EXIT_BAD_INPUT,
            "must be a regular file, this is a FIFO",
        ),
        "junk predictions": (
            lambda f: [*_ds(f), "--predictions", str(f.junk)],
            EXIT_BAD_INPUT,
            "not a ChallengeSubmission proto",
        ),
        "shards not a dataset": (
            lambda f: ["--shards", str(f.root), "--predictions", str(f.junk)],
            EXIT_BAD_INPUT,
            "dataset has no metadata.json",
        ),
        "a manifest that is a directory": (
            lambda f: ["--shards", str(f.manifest_dir), "--predictions", str(f.root / "sub")],
            EXIT_BAD_INPUT,
            "manifest",
        ),
        "manifest and shards disagree": (
            lambda f: ["--shards", str(f.swapped), "--predictions", str(f.root / "sub"), "--workers", "1"],
            EXIT_BAD_INPUT,
            "disagree",
        ),
    },
    ("hope", "train"): {
        "no shards": (lambda f: ["--out", str(f.root / "run")], EXIT_USAGE, "missing --shards"),
        "shards not a dataset": (
            lambda f: ["--shards", str(f.root), "--out", str(f.root / "run1"), "--device", "cpu"],
            EXIT_BAD_INPUT,
            "dataset has no metadata.json",
        ),
        "a FIFO config": (lambda f: ["--config", str(f.fifo)], EXIT_USAGE, "not a regular file"),
        "a config that is not JSON": (lambda f: ["--config", str(f.junk_json)], EXIT_USAGE, "not valid JSON"),
        "an unknown model option": (
            lambda f: [
                *_ds(f),
                "--out",
                str(f.root / "run2"),
                "--model-option",
                "nope=1",
                "--device",
                "cpu",
                "--max-steps",
                "1",
            ],
            EXIT_BAD_INPUT,
            "nope",
        ),
    },
    ("hope", "predict"): {
        "a checkpoint that is not one": (
            lambda f: ["--checkpoint", str(f.junk), *_ds(f), "--out", str(f.root / "p1"), "--device", "cpu"],
            EXIT_BAD_INPUT,
            "not a readable checkpoint",
        ),
        "a missing checkpoint": (
            lambda f: [
                "--checkpoint",
                str(f.root / "nope.pt"),
                *_ds(f),
                "--out",
                str(f.root / "p2"),
                "--device",
                "cpu",
            ],
            EXIT_SYSTEM,
            "no checkpoint at",
        ),
        "a scenario listed twice": (
            lambda f: ["--checkpoint", str(f.junk), "--shards", str(f.twice), "--out", str(f.root / "p3")],
            EXIT_BAD_INPUT,
            "in manifest rows 0 and 1",
        ),
        "binary scenario ids": (
            lambda f: [
                "--checkpoint",
                str(f.junk),
                *_ds(f),
                "--out",
                str(f.root / "p4"),
                "--scenario-ids",
                str(f.junk),
                *_method(f),
            ],
            EXIT_BAD_INPUT,
            "line 1: scenario id",
        ),
        "FIFO scenario ids": (
            lambda f: [
                "--checkpoint",
                str(f.junk),
                *_ds(f),
                "--out",
                str(f.root / "p5"),
                "--scenario-ids",
                str(f.fifo),
                *_method(f),
            ],
            EXIT_BAD_INPUT,
            "this is a FIFO",
        ),
        "bad weights": (
            lambda f: ["--checkpoint", str(f.junk), *_ds(f), "--out", str(f.root / "p6"), "--weights", "a,b"],
            EXIT_USAGE,
            "--weights",
        ),
        "shards not a dataset": (
            lambda f: ["--checkpoint", str(f.junk), "--shards", str(f.root), "--out", str(f.root / "p7")],
            EXIT_BAD_INPUT,
            "dataset has no metadata.json",
        ),
    },
}


def test_every_command_has_error_cases():
    assert sorted(CASES) == sorted(all_commands()), "add error cases for the new command to CASES"


def _assert_one_error_line(res, code: int, fragment: str) -> None:
    assert "Traceback" not in res.output, res.output
    assert res.exit_code == code, res.output
    lines = res.stderr.splitlines()
    errors = [line for line in lines if line.startswith("Error: ")]
    assert len(errors) == 1 and lines[-1] == errors[0], res.stderr
    others = [line for line in lines if line not in errors and line.strip()]  # a progress bar clears its line
    assert all(_LOG_LINE.match(line) or _PROGRESS.search(line) for line in others), res.stderr
    assert fragment in errors[0], errors[0]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("command, case", [(c, k) for c, cases in CASES.items() for k in cases],
                         ids=lambda v: " ".join(v) if isinstance(v, tuple) else v)
def test_error_paths_give_one_line_and_an_exit_code(command, case, files: Files):
    make_args, code, fragment = CASES[command][case]
    if command == ("occflow-data", "evaluate") and not (files.root / "sub").is_dir():
        _write_submission(files)
    tool, *path = command
    args = make_args(files)
    res = CliRunner().invoke(TOOLS[tool], [*path, *args])
    _assert_one_error_line(res, code, fragment)
    if tuple(command) in SCRIPTS:  # the installed script (hope-train, hope-predict) says the same
        res = CliRunner().invoke(SCRIPTS[tuple(command)], args)
        _assert_one_error_line(res, code, fragment)


def _write_submission(files: Files) -> None:
    from occflow_data.metrics.evaluate import GT_COLUMNS
    from occflow_data.metrics.submission import ScenarioPredictionArrays, SubmissionInfo, write_submission_files
    from occflow_data.dataset import open_dataset

    info = SubmissionInfo("me@example.com", "t", ("A",), "a", "d", "https://example.com", False, False, False, "1M")
    gt = list(open_dataset(files.dataset, columns=list(GT_COLUMNS)))
    preds = [ScenarioPredictionArrays(s["scenario_id"], s["gt_vehicles_observed_occupancy"],
                                      s["gt_vehicles_occluded_occupancy"], s["gt_vehicles_flow"]) for s in gt]
    write_submission_files(files.root / "sub", preds, info, num_shards=1)


def test_debug_shows_the_traceback(files: Files):
    res = CliRunner().invoke(occflow_cli, ["--debug", "inspect", "shard", str(files.manifest_dir)])
    assert res.exit_code == EXIT_BAD_INPUT and "Traceback" in res.stderr
    assert res.stderr.splitlines()[-1].startswith("Error: ")
    res = CliRunner(env={"OCCFLOW_DEBUG": "1"}).invoke(predict_main, [
        "--checkpoint", str(files.junk), "--shards", str(files.dataset), "--out", str(files.root / "p")])
    assert res.exit_code == EXIT_BAD_INPUT and "Traceback" in res.stderr


def _aborted_by(exc: BaseException) -> click.Abort:
    """What click makes of a KeyboardInterrupt (a stop signal is one) when not in standalone mode."""
    abort = click.Abort()
    abort.__cause__ = exc
    return abort


def test_every_kind_of_exception_maps_to_one_line_and_its_code():
    import errno
    import signal
    from concurrent.futures.process import BrokenProcessPool

    from occflow_data.parallel import Terminated

    from occflow_data.cli.errors import EXIT_INTERNAL, EXIT_INTERRUPTED, tool_error
    from occflow_data.errors import ShardError

    cases = [
        (ShardError("bad\nthing", "/d/m.parquet"), EXIT_BAD_INPUT, "/d/m.parquet: bad thing"),
        (OSError(errno.ENOSPC, "No space left on device", "/d/x.tar"), EXIT_SYSTEM,
         "/d/x.tar: No space left on device"),
        (MemoryError(), EXIT_SYSTEM, "out of memory"),
        (RuntimeError("[enforce fail at alloc_cpu.cpp:127] DefaultCPUAllocator: can't allocate memory: you tried to "
                      "allocate 96000000000 bytes."), EXIT_SYSTEM, "out of memory ([enforce fail"),
        (KeyboardInterrupt(), EXIT_INTERRUPTED, "interrupted"),
        (Terminated(signal.SIGINT), EXIT_INTERRUPTED, "interrupted"),
        (Terminated(signal.SIGTERM), 143, "stopped by SIGTERM"),
        (click.Abort().with_traceback(None), EXIT_INTERRUPTED, "interrupted"),
        (_aborted_by(Terminated(signal.SIGHUP)), 129, "stopped by SIGHUP"),
        (BrokenProcessPool("A process in the process pool was terminated abruptly"), EXIT_SYSTEM,
         "a worker process ended abruptly"),
        (RuntimeError("boom"), EXIT_INTERNAL, "internal error (a bug, please report it): RuntimeError: boom"),
        (ValueError("a bug here"), EXIT_INTERNAL, "ValueError: a bug here"),
        (ShardError("Caught ShardError in DataLoader worker process 0.\nOriginal Traceback (most recent call "
                    "last):\n  File \"w.py\", line 1\nShardError: /d/x.tar: sample 3: fails its CRC-32C"),
         EXIT_BAD_INPUT, "/d/x.tar: sample 3: fails its CRC-32C"),
    ]
    for exc, code, message in cases:
        err = tool_error(exc)
        assert (err.exit_code, "\n" in err.message) == (code, False), exc
        assert message in err.message and "Traceback" not in err.message, err.message
    assert tool_error(ValueError("bad weights"), user_errors=(ValueError,)).exit_code == EXIT_BAD_INPUT

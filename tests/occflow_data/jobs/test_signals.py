"""`occflow-data rasterize --workers 2` stopped by SIGTERM or killed outright: no process of it
survives (its workers, the forkserver, the resource tracker, the progress manager), nothing is written into the
dataset directory after it is gone, a graceful stop leaves no temporary file and no lock, and a rerun completes."""

from __future__ import annotations

import dataclasses
import signal
import time
from pathlib import Path

import pytest

from occflow_data.dataset import validate_dataset
from occflow_testing.processes import command, kill_group, start, survivors, tree, wait_for

GRACEFUL = {signal.SIGTERM: 143, signal.SIGINT: 130, signal.SIGHUP: 129}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> list[Path]:
    """Four files of 6 synthetic scenes: a job of 24 samples, long enough to be stopped in the middle."""
    from occflow_data.synth import generate_scenarios, write_scenario_tfrecord

    d = tmp_path_factory.mktemp("signal_inputs")
    scenes = generate_scenarios(6, seed=5)
    paths = []
    for k in range(4):
        paths.append(d / f"part-{k}.tfrecord")
        write_scenario_tfrecord(paths[-1], [dataclasses.replace(s, scenario_id=f"{s.scenario_id}-{k}") for s in scenes])
    return paths


def _started_writing(out: Path) -> bool:
    shards = out / "shards"
    return shards.is_dir() and any(e.name.endswith(".zarr") for e in shards.iterdir())


# SIGINT and SIGHUP take the same path as SIGTERM (lifetime.stop_signals_raise); tests/occflow_data/parallel/
# test_lifetime.py runs all four on the pool itself, cheaply, and test_cli_errors their exit codes.
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=lambda s: signal.Signals(s).name)
def test_a_stopped_rasterize_leaves_no_process_and_no_late_write(inputs, tmp_path: Path, sig):
    out = tmp_path / "ds"
    argv = command("occflow-data") + ["rasterize", *map(str, inputs), "--out", str(out), "--workers", "2",
                                      "--samples-per-shard", "1", "--grid", "challenge"]
    proc = start(argv)  # not -q: the progress manager process runs too
    try:
        assert wait_for(lambda: _started_writing(out) or proc.poll() is not None, 120), "no shard written"
        assert proc.poll() is None, f"the job ended before it could be stopped: {proc.communicate()}"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        left = survivors(proc.pid, timeout=10)
        assert not left, f"processes of the stopped job still run: {left}"
        before = tree(out)
        time.sleep(0.5)
        assert tree(out) == before, "files changed after the job and all its processes were gone"
    finally:
        kill_group(proc.pid)
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == GRACEFUL[sig], err
        assert err.strip().splitlines()[-1] == ("Error: interrupted" if sig == signal.SIGINT else
                                                f"Error: stopped by {signal.Signals(sig).name}")
        hidden = [p for p in before if Path(p).name.startswith(".")]
        assert hidden == [], f"a graceful stop left temporaries or its lock: {hidden}"
        return
    # killed outright: its lock file is left (nothing could remove it), and a rerun takes over and completes
    rerun = start(argv + ["-q"])
    _, err = rerun.communicate(timeout=300)
    assert rerun.returncode == 0, err
    assert not (out / ".rasterize.lock").exists()
    assert validate_dataset(out).ok

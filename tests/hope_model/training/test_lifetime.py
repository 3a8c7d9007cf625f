"""DataLoader workers of hope-train and hope-predict (hope_model.runtime.worker_init) end with their process: a
process iterating a real loader over real shards is stopped by SIGTERM (exit 143, the loader shut down as the stop
unwinds), and none of its workers survives it. Killed outright (SIGKILL), idle workers end by torch's own means
too (their queue's pipe closes), so a test of that could not tell worker_init's PR_SET_PDEATHSIG and pid watch
(which end busy workers as well) from torch alone: the watch itself is tested on the pool's workers
(tests/occflow_data/parallel/test_lifetime.py), where nothing else would end them."""

from __future__ import annotations

import os
import signal
import sys
import textwrap
from pathlib import Path

import pytest

from occflow_testing import train_data
from occflow_testing.processes import group_members, kill_group, start, survivors, wait_for

TESTS = Path(__file__).resolve().parents[2]

SCRIPT = """
import sys, time
import torch
from hope_model.training.distributed import DistInfo
from hope_model.training.loaders import make_eval_loader
from hope_model.training.train_config import DataConfig
from occflow_data.parallel import Terminated, stop_signals_raise

data = DataConfig(shards=sys.argv[1], val_shards=sys.argv[1], num_workers=2, batch_size=1)
loader = make_eval_loader(data, 0, DistInfo(0, 1, 0, torch.device("cpu")), ["scenario_id", "input_2d"])
with stop_signals_raise():
    try:
        for _ in range(10_000):
            for batch in loader:
                time.sleep(0.5)  # the workers have prefetched and wait
    except Terminated as e:
        sys.exit(e.exit_code)
"""


@pytest.fixture(scope="module")
def shards(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("lifetime")
    return train_data.write_dataset(root / "ds", train_data.rasterized_samples(4, seed=5), "zarr", per_shard=2)


@pytest.mark.parametrize("sig", [signal.SIGTERM], ids=lambda s: signal.Signals(s).name)  # SIGKILL: see the docstring
def test_dataloader_workers_end_with_their_process(shards: Path, sig):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    proc = start([sys.executable, "-c", textwrap.dedent(SCRIPT), str(shards)], env=env)
    try:
        assert wait_for(lambda: len(group_members(proc.pid)) >= 3 or proc.poll() is not None, 120), "no workers"
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == (-sig if sig == signal.SIGKILL else 143), err
        left = survivors(proc.pid, timeout=3)
        assert not left, left
    finally:
        kill_group(proc.pid)

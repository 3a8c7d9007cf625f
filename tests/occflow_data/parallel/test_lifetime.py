"""Worker processes end with the command that started them (occflow_data.parallel.lifetime), on real processes: a
command running `map_completed` is stopped by a signal or killed outright, and no worker survives it; the workers'
own cleanup (removing what they had half written) runs either way. DataLoader workers (hope-train, hope-predict)
are in tests/hope_model/training/test_lifetime.py; the rasterize command itself in
tests/occflow_data/jobs/test_signals.py."""

from __future__ import annotations

import os
import signal
import sys
import textwrap
from pathlib import Path

import pytest

from occflow_testing.processes import kill_group, start, survivors, wait_for

TESTS = Path(__file__).resolve().parents[2]

SCRIPT = """
import sys
from occflow_data.parallel import Terminated, map_completed, stop_signals_raise
from occflow_testing.workers import hold_a_temp_file

with stop_signals_raise():
    try:
        for _ in map_completed(hold_a_temp_file, [(sys.argv[1], i) for i in range(4)], 2):
            pass
    except Terminated as e:
        sys.exit(e.exit_code)
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT, signal.SIGKILL],
                         ids=lambda s: signal.Signals(s).name)
def test_no_worker_outlives_its_command(tmp_path: Path, sig):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    proc = start([sys.executable, "-c", textwrap.dedent(SCRIPT), str(tmp_path)], env=env)
    try:
        assert wait_for(lambda: len(list(tmp_path.glob(".work-*.tmp"))) == 2 or proc.poll() is not None, 60), \
            proc.communicate()
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == (-sig if sig == signal.SIGKILL else 128 + sig), err
        left = survivors(proc.pid, timeout=10)  # killed outright: the workers notice within moments
        assert not left, left
    finally:
        kill_group(proc.pid)
    assert list(tmp_path.glob(".work-*")) == []  # each worker unwound its task: its temporary is gone

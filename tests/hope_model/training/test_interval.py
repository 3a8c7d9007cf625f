"""Each metrics.jsonl line: the means over its logging interval, throughput and peak memory."""

from __future__ import annotations

import time

import pytest
import torch

from hope_model.training.interval import IntervalMeans, peak_memory_mb


def test_flush_gives_the_interval_means_and_starts_over():
    iv = IntervalMeans(torch.device("cpu"), samples_per_step=4)
    for total, flow in ((150.0, 2.0), (350.0, 4.0), (250.0, 3.0)):
        iv.add({"total": total, "flow": flow})
    time.sleep(0.05)
    rec = iv.flush()
    assert rec["loss"] == rec["total"] == pytest.approx(250.0) and rec["flow"] == pytest.approx(3.0)
    assert rec["steps_in_interval"] == 3
    assert 0 < rec["steps_per_s"] < 3 / 0.05 and rec["samples_per_s"] == pytest.approx(4 * rec["steps_per_s"])
    assert rec["memory_measure"] == "cpu_peak_rss" and rec["peak_memory_mb"] > 10
    iv.add({"total": 10.0, "flow": 1.0})
    rec = iv.flush(reduce=lambda m: {k: 2 * v for k, v in m.items()})  # e.g. a mean across ranks
    assert rec["loss"] == 20.0 and rec["flow"] == 2.0 and rec["steps_in_interval"] == 1


def test_cpu_peak_is_the_process_high_water_mark():
    x = torch.ones(64 * 2**20)  # 256 MiB, touched
    got, kind = peak_memory_mb(torch.device("cpu"))
    status = dict(line.split(":", 1) for line in open("/proc/self/status").read().splitlines() if ":" in line)
    vm_hwm_mb = int(status["VmHWM"].split()[0]) / 1024  # kB
    assert kind == "cpu_peak_rss" and got == pytest.approx(vm_hwm_mb, abs=8) and got > 256 and float(x[-1]) == 1.0

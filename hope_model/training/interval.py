"""What one metrics.jsonl line of hope-train says about its logging interval: means, throughput and peak memory.

A single step's loss swings by a factor of two between batches of real scenes, so each line carries the mean of
every loss part over the steps since the previous line, the interval's samples/s and steps/s, and the peak memory
(torch.cuda.max_memory_allocated over the interval on a GPU; the process's peak RSS so far on a CPU).
"""

from __future__ import annotations

import resource
import sys
import time

import torch


def peak_memory_mb(device: torch.device) -> tuple[float, str]:
    """(peak memory in MiB, what it measures): CUDA allocated since the last reset, or this process's peak RSS."""
    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 2**20, "cuda_max_allocated"
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
    return rss / (2**20 if sys.platform == "darwin" else 2**10), "cpu_peak_rss"


class IntervalMeans:
    """Accumulates per-step loss parts and counts; `flush()` returns the interval's record and starts a new one.

    Args:
        device: where the model runs (picks the memory measure; CUDA peaks are reset at each flush).
        samples_per_step: samples of one optimizer step over all ranks (batch size x world size).
    """

    def __init__(self, device: torch.device, samples_per_step: int) -> None:
        self.device = device
        self.samples_per_step = samples_per_step
        self._reset()

    def _reset(self) -> None:
        self.sums: dict[str, float] = {}
        self.steps = 0
        self.t0 = time.perf_counter()
        if self.device.type == "cuda":
            torch.cuda.reset_peak_memory_stats(self.device)

    def add(self, parts: dict[str, float]) -> None:
        """One optimizer step's loss parts (floats, as `hope_loss` returns them)."""
        for k, v in parts.items():
            self.sums[k] = self.sums.get(k, 0.0) + float(v)
        self.steps += 1

    def flush(self, reduce=None) -> dict[str, float]:
        """The interval's means (each part, `loss` = the mean total), samples/s, steps/s and peak memory.

        Args:
            reduce: optional callable mapping the dict of means to the same dict averaged across ranks.
        """
        n = max(1, self.steps)
        means = {k: v / n for k, v in self.sums.items()}
        if reduce is not None:
            means = reduce(means)
        dt = max(time.perf_counter() - self.t0, 1e-9)
        mem, kind = peak_memory_mb(self.device)
        record = {"loss": means.get("total", 0.0), **means, "steps_in_interval": self.steps,
                  "steps_per_s": self.steps / dt, "samples_per_s": self.steps * self.samples_per_step / dt,
                  "peak_memory_mb": mem, "memory_measure": kind}
        self._reset()
        return record

"""Where hope-train and hope-predict run, shared by both: the values of their device option and the DataLoader
workers' start (workers that end with their process)."""

from __future__ import annotations

import functools
import os
import re

from occflow_data.parallel.lifetime import end_with_parent_worker

DEVICE_PATTERN = re.compile(r"auto|cpu|cuda(:\d{1,3})?")


def check_device(device: str, what: str) -> None:
    """ValueError naming `what` (e.g. "config") unless `device` is auto, cpu, cuda or cuda:N."""
    if not DEVICE_PATTERN.fullmatch(device):
        raise ValueError(f"{what} device: {device!r} is not auto, cpu, cuda or cuda:N")


def worker_init(num_workers: int):
    """The DataLoader `worker_init_fn`: its workers end with this process, even when it is killed outright
    (occflow_data.parallel.lifetime)."""
    return functools.partial(end_with_parent_worker, os.getpid()) if num_workers else None

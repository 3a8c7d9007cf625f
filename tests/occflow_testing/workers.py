"""Task functions for executor tests, in an importable module so that worker processes can unpickle them."""

from __future__ import annotations

import os
import time
from pathlib import Path


def pid_and_square(x: int) -> tuple[int, int]:
    return os.getpid(), x * x


def sleep_then_echo(item: tuple[float, int]) -> int:
    seconds, value = item
    time.sleep(seconds)
    return value


def fail_on_three(x: int) -> int:
    if x == 3:
        raise ValueError(f"item {x} is bad")
    return x


def touch_after(item: tuple[str, float]) -> str:
    path, seconds = item
    time.sleep(seconds)
    Path(path).touch()
    return path


def put_progress(item: tuple[object, int]) -> int:
    queue, n = item
    for i in range(1, n + 1):
        queue.put(("task", i))
    return n


def touch_or_fail(item: tuple[str, float, bool]) -> str:
    """Raise at once if told to; else touch `path` after `seconds` (a file shows the item really ran)."""
    path, seconds, fail = item
    if fail:
        raise ValueError(f"{Path(path).name} failed on purpose")
    time.sleep(seconds)
    Path(path).touch()
    return path


_tag: str | None = None


def set_tag(tag: str) -> None:
    """A pool initializer: remember `tag` in this worker process."""
    global _tag
    _tag = tag


def tagged(x: int) -> tuple[str | None, int]:
    return _tag, x


def hold_a_temp_file(item: tuple[str, int]) -> int:
    """Write DIR/.work-<i>.tmp, spin until stopped, and remove it on the way out (as every writer's cleanup does)."""
    directory, i = item
    tmp = Path(directory) / f".work-{i}.tmp"
    tmp.write_text(str(os.getpid()))
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            sum(range(1000))  # busy in Python, as a rasterizing worker is
        return i
    finally:
        tmp.unlink()

"""A reaper for process trees started through a library (a local Ray instance): they end when the command does.

`start_reaper(roots)` starts a small process (`python -m occflow_data.parallel.reaper`) that watches this process and,
once a second, the trees below `roots` (their descendants found in /proc). When this process ends, however it ends
(a SIGKILL included), the reaper SIGKILLs every process of the trees it last saw that is still the same process
(its start time checked, so a reused pid is left alone), then exits. If the trees are gone already (the command shut
them down itself), it has nothing to do. Linux only (/proc); elsewhere `start_reaper` starts nothing.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterable
from pathlib import Path

POLL_S = 1.0


def _stat(pid: int) -> tuple[int, int] | None:
    """(parent pid, start time in clock ticks) of `pid`, or None if it is gone or a zombie."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    if fields[0] in ("Z", "X"):
        return None
    return int(fields[1]), int(fields[19])


def descendants(roots: Iterable[int]) -> dict[int, int]:
    """pid -> start time of every live process in the trees below `roots` (the roots included)."""
    parents: dict[int, list[int]] = {}
    starts: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (st := _stat(int(entry))) is not None:
            parents.setdefault(st[0], []).append(int(entry))
            starts[int(entry)] = st[1]
    out: dict[int, int] = {}
    todo = [r for r in roots if r in starts]
    while todo:
        pid = todo.pop()
        if pid not in out:
            out[pid] = starts[pid]
            todo.extend(parents.get(pid, ()))
    return out


def start_reaper(roots: Iterable[int]) -> subprocess.Popen | None:
    """Start the reaper of the trees below `roots` for this process (see the module docstring); None off Linux."""
    roots = [int(r) for r in roots]
    if not sys.platform.startswith("linux") or not roots:
        return None
    return subprocess.Popen([sys.executable, "-m", "occflow_data.parallel.reaper", str(os.getpid()), *map(str, roots)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            close_fds=True)


def _watch(watched: int, roots: list[int]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a terminal's Ctrl-C is the command's to handle
    try:
        fd = os.pidfd_open(watched)
    except OSError:
        fd = None
    seen: dict[int, int] = {}
    while True:
        seen.update(descendants(roots))
        if fd is not None:
            import select

            ready, _, _ = select.select([fd], [], [], POLL_S)
            gone = bool(ready)
        else:
            time.sleep(POLL_S)
            gone = _stat(watched) is None
        if gone:
            break
        seen = {pid: start for pid, start in seen.items() if _stat(pid) is not None}
    seen.update(descendants(roots))
    for pid, start in seen.items():
        st = _stat(pid)
        if st is not None and st[1] == start:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass


if __name__ == "__main__":
    _watch(int(sys.argv[1]), [int(a) for a in sys.argv[2:]])

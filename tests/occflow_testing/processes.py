"""Real commands started in their own process group, signalled, and checked for survivors and late writes (/proc)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

BIN = Path(sys.executable).parent


def command(name: str) -> list[str]:
    """The argv of a console script of this environment (occflow-data, hope-train, ...)."""
    return [str(BIN / name)]


def start(argv: list[str], **kw) -> subprocess.Popen:
    """`argv` in a new session (sid = its pid), which holds it and every process it starts, even those that make
    process groups of their own (Ray's workers)."""
    return subprocess.Popen(argv, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kw)


def wait_while_running(cond: Callable[[], bool], proc: subprocess.Popen, timeout: float = 120.0) -> bool:
    """Poll cond() every few ms until true (True) or the process ends first (False); TimeoutError after `timeout`."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.005)
    raise TimeoutError("condition not met")


def group_members(sid: int) -> dict[int, str]:
    """pid -> command line of the live (not zombie) processes of session `sid`."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) "
            if int(fields[3]) != sid or fields[0] in ("Z", "X"):
                continue
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, ValueError, IndexError):
            continue  # it ended meanwhile
        out[int(entry)] = cmd.strip()
    return out


def wait_for(condition: Callable[[], bool], timeout: float, step: float = 0.05) -> bool:
    """Poll `condition` until it holds (True) or `timeout` seconds pass (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(step)
    return condition()


def survivors(sid: int, timeout: float) -> dict[int, str]:
    """The processes of session `sid` still alive after waiting up to `timeout` s for all of them to end."""
    wait_for(lambda: not group_members(sid), timeout)
    return group_members(sid)


def kill_group(sid: int) -> None:
    """Clean up after a failed check: SIGKILL whatever is left of the session."""
    for pid in group_members(sid):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def tree(root: Path) -> dict[str, tuple[int, int]]:
    """relative path -> (size, mtime_ns) of every file and directory below `root`, hidden ones included."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            try:
                st = p.lstat()
            except FileNotFoundError:
                continue
            out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out

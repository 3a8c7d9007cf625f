"""Argoverse 2 scenario directories as rasterize inputs: finding them, grouping them into tasks, fingerprints.

A WOMD input is a file of hundreds of scenes; an AV2 scene is a directory of its own, and a split holds 250,000 of
them. So that a job stays a few hundred tasks (each writing whole shards and one manifest part), the scenario
directories a job is given are grouped: per parent directory, in sorted order, SCENARIOS_PER_TASK at a time. A
group is one task, named after its first directory; its scenes are its records 0, 1, ... in that order. Groups
depend only on the set of directories, so a rerun with the same inputs finds the same tasks.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from pathlib import Path

from ..errors import OccflowError
from .av2 import is_scenario_dir, scenario_files

SCENARIOS_PER_TASK = 256


def scenario_dirs_in(path: Path) -> list[Path]:
    """`path` itself if it is an AV2 scenario directory, else its scenario subdirectories (a split directory such as
    val/), sorted; [] if neither."""
    if is_scenario_dir(path):
        return [path]
    try:
        return sorted(p for p in path.iterdir() if is_scenario_dir(p))
    except OSError:
        return []


def group_scenario_dirs(dirs: Iterable[Path], per_task: int = SCENARIOS_PER_TASK) -> dict[Path, tuple[Path, ...]]:
    """{first directory: the group's directories} of AV2 scenario directories (module docstring), sorted by first."""
    by_parent: dict[Path, list[Path]] = {}
    for d in sorted(set(dirs)):
        by_parent.setdefault(d.parent, []).append(d)
    groups = {}
    for members in by_parent.values():
        for i in range(0, len(members), per_task):
            chunk = tuple(members[i : i + per_task])
            groups[chunk[0]] = chunk
    return dict(sorted(groups.items()))


def scenarios_fingerprint(dirs: Iterable[str | os.PathLike]) -> dict | None:
    """What tells a changed group cheaply: its directories and the size and mtime_ns of each one's parquet and map
    file (SHA-256 of them all; a directory lacking its files counts as "missing", and its task rejects it)."""
    h = hashlib.sha256()
    count = 0
    for d in dirs:
        try:
            for f in scenario_files(d):
                st = os.stat(f)
                h.update(f"{f}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
        except (OSError, OccflowError):
            h.update(f"{d}\0missing\n".encode())
        count += 1
    return {"scenario_dirs": count, "sha256_stats": h.hexdigest()}

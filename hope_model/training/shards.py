"""hope-train's training directories: one or several rasterized datasets, read as one.

Several directories (e.g. WOMD training and validation, as the report trains its final models) are read as one
dataset, in the order given (`occflow_data.torch_adapters.ShardBatchStream` over their plan, a fixed `fraction` of
them if asked): they must share the schema version and grid preset and hold every column the model reads
(`check_shard_dirs`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from occflow_data.errors import SchemaMismatchError
from occflow_data.dataset.metadata import dataset_grid


def shard_dirs(value: str | Sequence[str]) -> list[str]:
    """The dataset directories of a `data.shards` value (one path, or a list of paths)."""
    dirs = [value] if isinstance(value, (str, os.PathLike)) else list(value)
    return [str(d) for d in dirs if str(d)]


def check_shard_dirs(dirs: Sequence[str], columns: Sequence[str] | None = None) -> str:
    """The common grid preset of `dirs`; SchemaMismatchError naming the directory that differs or lacks a column."""
    from occflow_data.dataset import open_dataset

    if not dirs:
        raise ValueError("no training dataset directory given (--shards)")
    grids = [dataset_grid(d) for d in dirs]
    for d, g in zip(dirs[1:], grids[1:]):
        if g != grids[0]:
            raise SchemaMismatchError(
                f"dataset is at grid preset {g!r} but {dirs[0]} is at {grids[0]!r}; every --shards directory must "
                "be of the same preset", path=str(Path(d) / "metadata.json"))
    if columns is not None:
        from occflow_data.format.arrays import member_keys

        for d in dirs:
            known = {k for m in open_dataset(d).member_names for k in member_keys(m)} | {"scenario_id"}
            missing = sorted(set(columns) - known)
            if missing:
                raise SchemaMismatchError(f"dataset lacks {missing}, which the model reads", path=str(d))
    return grids[0]

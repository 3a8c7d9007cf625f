"""ShardDataset: the map-style torch view of a dataset directory, opened lazily in each process."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from torch.utils.data import Dataset

from ..urls import is_url


class LazyDataset:
    """An occflow_data.dataset Dataset opened on first use in each process (a forked or spawned worker reopens it)."""

    def __init__(self, root: Path, columns: Sequence[str] | None, channels=None, zero_others: bool = False):
        self.root = root if is_url(str(root)) else Path(root)  # a dataset prefix URL stays a str
        self.columns = None if columns is None else list(columns)
        self.channels = channels
        self.zero_others = zero_others
        self._ds = None
        self._pid = None

    def get(self):
        if self._ds is None or self._pid != os.getpid():
            from ..dataset import open_dataset

            self._ds = open_dataset(self.root, columns=self.columns, channels=self.channels,
                                    zero_others=self.zero_others)
            self._pid = os.getpid()
        return self._ds

    def __getstate__(self) -> dict:
        return {"root": self.root, "columns": self.columns, "channels": self.channels,
                "zero_others": self.zero_others, "_ds": None, "_pid": None}


class ShardDataset(Dataset):
    """Map-style dataset over a rasterized dataset directory (either format); item i = sample i of open_dataset.

    Works with `DistributedSampler` (its length is the manifest's row count, known without reading a sample) and
    with `collate_samples` as the DataLoader's collate_fn. `packed`: the raster keys come as `PackedRaster`s and
    the 3D input as `PackedVoxels` (dataset.Dataset.get).
    `channels` / `zero_others`: the input_2d channels to read, as dataset.open_dataset takes them (only their
    channel groups are read and decoded).
    """

    def __init__(self, root: str | Path, columns: Sequence[str] | None = None, packed: bool = False,
                 channels=None, zero_others: bool = False):
        self.root = root if is_url(str(root)) else Path(root)  # a dataset prefix URL stays a str
        self._store = LazyDataset(self.root, columns, channels, zero_others)
        self._len = len(self._store.get())
        self.packed = bool(packed)

    def __len__(self) -> int:
        return self._len

    def __getitem__(self, index: int) -> dict:
        if not -self._len <= index < self._len:
            raise IndexError(f"{self.root}: index {index} out of range for {self._len} samples")
        return self._store.get().get(index % self._len, packed=self.packed)

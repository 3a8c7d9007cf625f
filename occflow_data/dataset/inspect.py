"""Text summaries of a shard or a dataset directory: counts, schema, per-channel occupancy and value ranges, sizes."""

from __future__ import annotations

import json
import tarfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from ..schema.channels import INPUT_2D_CHANNELS, INPUT_2D_UNITS, INPUT_3D_FEATURES
from ..schema.info import has_ground_truth_from_metadata
from ..storage.shard import iter_shard, iter_shard_members, shard_format
from .names import METADATA_NAME
from .reader import open_dataset


def is_dataset_dir(path: Path) -> bool:
    return (Path(path) / METADATA_NAME).is_file()


def iter_samples(path: Path, columns=None) -> Iterator[dict]:
    """Samples of a dataset directory or of a single shard."""
    return iter(open_dataset(path, columns)) if is_dataset_dir(path) else iter_shard(path, columns)


def _file_sizes(path: Path) -> dict[str, int]:
    """relative path (to the shard's parent, '/') -> size of every file of a shard, from stat (nothing is read)."""
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path] if path.exists() else []
    return {p.relative_to(path.parent).as_posix(): p.stat().st_size for p in files}


def tar_end_fault(path: Path) -> str | None:
    """Why a tar shard is cut short (None when it is whole): its members are read through, but tar's end-of-archive
    blocks (1024 zero bytes, which every shard writer closes with) are missing after the last one, as when a copy or
    a write stopped between two members. A cut inside a member is an error of the tar reader itself."""
    try:
        with tarfile.open(path, mode="r:") as tar:
            members = list(tar)
        last = members[-1] if members else None
    except tarfile.TarError as e:
        return f"cut short or damaged ({e})"
    end = 0 if last is None else last.offset_data + -(-last.size // tarfile.BLOCKSIZE) * tarfile.BLOCKSIZE
    with open(path, "rb") as f:
        f.seek(end)
        tail = f.read(2 * tarfile.BLOCKSIZE)
    if len(tail) < 2 * tarfile.BLOCKSIZE or tail.count(0) != len(tail):
        after = f"member {last.name!r}" if last is not None else "its start"
        return (f"truncated: it ends after {after} (byte {end}) without tar's end-of-archive blocks, so samples "
                "after it may be missing")
    return None


def _sample_members_fault(path: Path) -> str | None:
    """A sample of a lone shard holding other members than its first (a cut between a sample's members)."""
    first = None
    for index, members, _ in iter_shard_members(path):
        names = sorted(members)
        if first is None:
            first = names
        elif names != first:
            missing = sorted(set(first) - set(names))
            return f"truncated: sample {index} lacks {missing or 'none'} of the members sample 0 has"
    return None


def truncation_faults(path: Path) -> list[str]:
    """Shards cut short or changed in size, as "<shard>: <why>" (an empty list when none): of a dataset, every
    shard file's size against the one the manifest recorded when it was written (stat only; `occflow-data
    validate` checks every byte); of a lone tar shard, its end-of-archive blocks and its samples' members."""
    path = Path(path)
    if is_dataset_dir(path):
        ds = open_dataset(path)
        table = ds.manifest
        faults = []
        recorded: dict[str, dict[str, int]] = {}
        if "shard_files" in table.column_names:
            for shard, doc in zip(table.column("shard").to_pylist(), table.column("shard_files").to_pylist()):
                if shard not in recorded and doc:
                    recorded[shard] = {rel: int(size) for rel, size, *_ in json.loads(doc)}
        for shard, files in recorded.items():
            on_disk = _file_sizes(path / shard)
            for rel, size in files.items():
                have = on_disk.get(rel)
                if have != size:
                    state = "missing" if have is None else f"{have} bytes on disk, {size} when written"
                    what = "truncated" if have is not None and have < size else "changed"
                    faults.append(f"{path / Path(shard).parent / rel}: {state}"
                                  + (f" ({what})" if have is not None else ""))
        return faults
    if shard_format(path) != "webdataset":
        return []
    fault = tar_end_fault(path) or _sample_members_fault(path)
    return [] if fault is None else [f"{path}: {fault}"]


def _channel_stats(a: np.ndarray, names: list[str]) -> list[tuple[str, float, float, float]]:
    """(name, fraction non-zero, min, max) per channel of a channels-first array."""
    flat = a.reshape(a.shape[0], -1)
    nz = np.count_nonzero(flat, axis=1) / max(flat.shape[1], 1)
    with np.errstate(invalid="ignore"):
        lo, hi = (np.nanmin(flat, axis=1), np.nanmax(flat, axis=1)) if flat.size else (np.zeros(len(flat)),) * 2
    return [(n, float(f), float(x), float(y)) for n, f, x, y in zip(names, nz, lo, hi)]


def _schema_lines(meta: dict) -> list[str]:
    """The sample keys with dtype, shape and units at the metadata's grid (nothing is decoded)."""
    from ..schema.fields import describe_sample_keys
    from ..schema.grids import grid_from_metadata
    from ..schema.info import gt_classes_from_metadata

    keys = describe_sample_keys(grid_from_metadata(meta), gt_classes_from_metadata(meta))
    lines = ["schema (docs/SCHEMA.md):"]
    for k, v in keys.items():
        shape = (
            "" if v.get("dtype") == "str" else " [" + ", ".join("N" if d is None else str(d) for d in v["shape"]) + "]"
        )
        units = f"  ({v['units']})" if v.get("units") else ""
        lines.append(f"  {k}: {v.get('dtype')}{shape}{units}")
    return lines


def summarize(path: Path, max_samples: int | None = None, stats: bool = False,
              progress: Callable[[int, int | None], None] | None = None) -> str:
    """A multi-line description of a shard or dataset: counts, grid, sizes and schema without decoding anything
    (a lone shard: its first sample); with `stats`, per-channel statistics over the first `max_samples` samples
    (all by default), calling `progress(done, total)` after each."""
    path = Path(path)
    lines = [f"{path}"] + [f"FAULT {fault}" for fault in truncation_faults(path)]
    first: dict | None = None
    if is_dataset_dir(path):
        ds = open_dataset(path)
        meta = ds.metadata
        g = meta.get("grid", {})
        lines += [
            f"dataset: format {ds.format}, schema v{meta.get('schema_version')}, code {meta.get('code_version')}, "
            f"encoding {meta.get('encoding', {}).get('name')} v{meta.get('encoding', {}).get('version')}",
            f"grid: {g.get('name')} {g.get('input_size')}x{g.get('input_size')} px at {g.get('pixels_per_meter')} px/m"
            f" ({g.get('extent_m')} m); ground truth 256x256 at 3.2 px/m (80 m)"
            if isinstance(g, dict)
            else f"grid: {g}",
            f"samples: {len(ds)} in {len(ds.shards)} shards; counts {meta.get('counts')}",
            "ground truth: "
            + (
                ", ".join(meta.get("gt_classes") or ["vehicles"])
                if has_ground_truth_from_metadata(meta)
                else "none (test split: inputs only)"
            ),
        ]
        sizes = ds.manifest["byte_size"].to_numpy()
        disk = sum(size for s in ds.shards for size in _file_sizes(path / s).values())
        total = len(ds)
        schema = _schema_lines(meta)
    else:
        sizes = np.array([sum(len(b) for b in m.values()) for _, m, _ in iter_shard_members(path)])
        disk = sum(_file_sizes(path).values())
        lines.append(f"shard: {len(sizes)} samples")
        total = len(sizes)
        first = next(iter_shard(path), None)
        if first is not None and not any(k.startswith("gt_") for k in first):
            lines.append("ground truth: none (inputs only)")
        schema = ["schema (first sample):"] + [
            f"  {k}: {type(v).__name__}" if not isinstance(v, np.ndarray) else f"  {k}: {v.dtype} {list(v.shape)}"
            for k, v in (first or {}).items()]
    if len(sizes):
        lines.append(f"size: {disk} bytes on disk, {sizes.mean() / 1e6:.3f} MB/sample encoded "
                     f"(min {sizes.min() / 1e6:.3f}, max {sizes.max() / 1e6:.3f})")
    lines += schema
    if not stats:
        lines.append("(per-channel statistics: --stats, which decodes the samples)")
        return "\n".join(lines)
    total = total if max_samples is None else min(total, max_samples)
    acc: dict[str, list] = {}
    n = 0
    for s in iter_samples(path):
        if n >= total:
            break
        n += 1
        if isinstance(s.get("input_2d"), np.ndarray):
            names = list(INPUT_2D_CHANNELS) if len(s["input_2d"]) == len(INPUT_2D_CHANNELS) else [
                f"ch{i}" for i in range(len(s["input_2d"]))]
            acc.setdefault("input_2d", []).append(_channel_stats(s["input_2d"], names))
        if isinstance(s.get("input_3d_feats"), np.ndarray) and s["input_3d_feats"].ndim == 2:
            acc.setdefault("input_3d_feats", []).append(
                _channel_stats(s["input_3d_feats"].T, list(INPUT_3D_FEATURES)[: s["input_3d_feats"].shape[1]]))
            acc.setdefault("voxels", []).append(len(s["input_3d_feats"]))
        for k, v in s.items():
            if k.startswith("gt_") and isinstance(v, np.ndarray):
                acc.setdefault(k, []).append(_channel_stats(v.reshape(1, -1), [k]))
        if progress is not None:
            progress(n, total)
    lines.append(f"statistics over {n} samples: the fraction of non-zero cells, the smallest and largest value, in "
                 "the channel's units (1: dimensionless, output cells: 0.3125 m):")
    lines.append(f"    {'channel':<34} {'non-zero':>8} {'min':>10} {'max':>10}  units")
    if "voxels" in acc:
        lines.append(f"  input_3d voxels per sample: mean {np.mean(acc.pop('voxels')):.0f}")
    for key, per_sample in acc.items():
        lines.append(f"  {key}:")
        for c in range(len(per_sample[0])):
            name = per_sample[0][c][0]
            frac = np.mean([p[c][1] for p in per_sample])
            lo = np.nanmin([p[c][2] for p in per_sample])
            hi = np.nanmax([p[c][3] for p in per_sample])
            lines.append(f"    {name:<34} {frac:8.5f} {lo:10.4g} {hi:10.4g}  {_units(key, name)}")
    return "\n".join(lines)


_INPUT_2D_UNIT = dict(zip(INPUT_2D_CHANNELS, INPUT_2D_UNITS))


def _units(key: str, channel: str) -> str:
    """The units of a statistics row: the channel table's for input_2d (m, m/s, or 1: dimensionless, e.g. an
    occupancy or a direction's cosine), 1 for the voxel features and occupancies, output cells for the flow."""
    if key == "input_2d":
        return _INPUT_2D_UNIT.get(channel, "?")
    if key.endswith("_flow"):
        return "output cells"
    return "1"

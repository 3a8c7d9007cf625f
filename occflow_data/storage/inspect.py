"""Text summaries of a shard or a dataset directory: counts, schema, per-channel occupancy and value ranges, sizes."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from ..schema.channels import INPUT_2D_CHANNELS, INPUT_3D_FEATURES
from .checksums import shard_files
from .dataset import open_dataset
from .metadata import METADATA_NAME, has_ground_truth_from_metadata
from .shard import iter_shard, iter_shard_members


def is_dataset_dir(path: Path) -> bool:
    return (Path(path) / METADATA_NAME).is_file()


def iter_samples(path: Path, columns=None) -> Iterator[dict]:
    """Samples of a dataset directory or of a single shard."""
    return iter(open_dataset(path, columns)) if is_dataset_dir(path) else iter_shard(path, columns)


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
    from .metadata import grid_from_metadata, gt_classes_from_metadata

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
    lines = [f"{path}"]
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
        disk = sum(f[1] for s in ds.shards for f in shard_files(path / s))
        total = len(ds)
        schema = _schema_lines(meta)
    else:
        sizes = np.array([sum(len(b) for b in m.values()) for _, m, _ in iter_shard_members(path)])
        disk = sum(f[1] for f in shard_files(path))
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
    lines.append(f"statistics over {n} samples (fraction non-zero, min, max):")
    if "voxels" in acc:
        lines.append(f"  input_3d voxels per sample: mean {np.mean(acc.pop('voxels')):.0f}")
    for key, per_sample in acc.items():
        lines.append(f"  {key}:")
        for c in range(len(per_sample[0])):
            name = per_sample[0][c][0]
            frac = np.mean([p[c][1] for p in per_sample])
            lo = np.nanmin([p[c][2] for p in per_sample])
            hi = np.nanmax([p[c][3] for p in per_sample])
            lines.append(f"    {name:<34} {frac:8.5f} {lo:10.4g} {hi:10.4g}")
    return "\n".join(lines)

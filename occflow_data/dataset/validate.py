"""validate_dataset: re-read a dataset directory and report every fault, naming the shard and the sample."""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import OccflowError
from ..schema import check_sample
from ..schema.grids import grid_from_metadata
from ..schema.info import gt_classes_from_metadata, has_ground_truth_from_metadata
from ..storage.crc32c import crc32c_concat, shard_files
from ..storage.formats import SHARD_SUFFIXES
from ..storage.shard import iter_shard_members, layout_member_files
from .checksums import check_dataset_checksums
from .names import SHARDS_DIR
from .reader import Dataset, confined

_REQUIRED = ("scenario_id", "shard", "index_in_shard", "checksum", "member_names", "member_files", "member_offsets",
             "member_sizes", "member_checksums", "shard_files")


@dataclass(frozen=True)
class Fault:
    """One problem found: where (shard path relative to the dataset, sample index in it) and why."""

    reason: str
    shard: str | None = None
    sample: int | None = None

    def __str__(self) -> str:
        where = "" if self.shard is None else self.shard + ("" if self.sample is None else f" sample {self.sample}")
        return f"{where}: {self.reason}" if where else self.reason


@dataclass
class ValidationReport:
    """What validate_dataset checked and found; `ok` when there are no faults."""

    root: Path
    num_samples: int = 0
    num_shards: int = 0
    samples_checked: int = 0
    has_ground_truth: bool | None = None  # from metadata.json; None if it could not be read
    faults: list[Fault] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.faults

    def summary(self) -> str:
        """Human-readable report, one fault per line."""
        kind = {True: "", False: " (inputs only: no ground truth)", None: ""}[self.has_ground_truth]
        head = (f"{self.root}: {self.num_samples} samples{kind} in {self.num_shards} shards, "
                f"{self.samples_checked} checked, {len(self.faults)} faults")
        return "\n".join([head, *(f"FAULT {f}" for f in self.faults), *(f"warning: {w}" for w in self.warnings)])


def _check_manifest(ds: Dataset, report: ValidationReport) -> bool:
    """Manifest-only checks; False if the manifest is too broken to check the shards against it."""
    m = ds.manifest
    missing = [c for c in _REQUIRED if c not in m.column_names]
    if missing:
        report.faults.append(Fault(f"manifest lacks columns {missing}"))
        return False
    pairs = Counter(zip(m["shard"].to_pylist(), m["index_in_shard"].to_pylist()))
    report.faults += [Fault("listed more than once in the manifest", s, i) for (s, i), c in pairs.items() if c > 1]
    ids = Counter(m["scenario_id"].to_pylist())
    report.faults += [Fault(f"scenario {sid} appears {c} times in the manifest") for sid, c in ids.items() if c > 1]
    counts = ds.metadata.get("counts") or {}
    for key in ("samples", "num_samples"):
        if key in counts and counts[key] != len(m):
            report.faults.append(Fault(f"metadata counts {key}={counts[key]} but the manifest has {len(m)} rows"))
    names = m["member_names"].to_pylist()
    if any(n != names[0] for n in names):
        report.faults.append(Fault("manifest rows list different members"))
        return False
    return True


def _check_disk(root: Path, shards: list[str], report: ValidationReport) -> None:
    listed = set(shards)
    dirs = {str(Path(s).parent) for s in shards} | {SHARDS_DIR}
    for d in sorted(dirs):
        for p in sorted((root / d).glob("*")) if (root / d).is_dir() else []:
            rel = p.relative_to(root).as_posix()
            if p.name.startswith("."):
                report.warnings.append(f"{rel}: leftover temporary file (not part of the dataset)")
            elif p.name.endswith(SHARD_SUFFIXES):
                if rel not in listed:
                    report.faults.append(Fault("shard on disk is not in the manifest", rel))
            elif not (p.name == "zarr.json" and p.is_file() and not p.is_symlink()):
                report.faults.append(Fault("file is not part of any shard", rel))


def _check_files(root: Path, shard: str, recorded: str, report: ValidationReport) -> None:
    try:
        want = {f[0]: tuple(f[1:]) for f in json.loads(recorded)}
    except (TypeError, ValueError, IndexError):
        report.faults.append(Fault("manifest shard_files is not a JSON list of [path, size, crc32c]", shard))
        return
    links = [p for p in ([root / shard] + list((root / shard).rglob("*"))) if p.is_symlink()]
    if links:
        report.faults.append(Fault(f"shard holds symlinks ({links[0].relative_to(root).as_posix()}, ...)", shard))
        return
    got = {f[0]: tuple(f[1:]) for f in shard_files(root / shard)}
    base = Path(shard).parent
    for name in sorted(set(want) | set(got)):
        rel = (base / name).as_posix()
        if name not in got:
            report.faults.append(Fault(f"file {rel} is missing", shard))
        elif name not in want:
            report.faults.append(Fault(f"file {rel} is not recorded in the manifest", shard))
        elif got[name][0] != want[name][0]:
            report.faults.append(Fault(f"file {rel} has {got[name][0]} bytes, manifest says {want[name][0]}", shard))
        elif got[name][1] != want[name][1]:
            report.faults.append(Fault(f"file {rel} fails its CRC-32C (content changed)", shard))


def _check_structure(root: Path, shard: str, rows: dict[int, dict], report: ValidationReport) -> None:
    """Walk the shard on its own (tar headers / zarr index) and compare every sample with its manifest row."""
    seen, last = 0, -1
    try:
        for index, members, offsets in iter_shard_members(root / shard):
            last = index
            seen += 1
            row = rows.get(index)
            if row is None:
                report.faults.append(Fault("sample in the shard but not in the manifest", shard, index))
                continue
            if list(members) != row["member_names"]:
                report.faults.append(Fault(f"members {list(members)} != manifest {row['member_names']}", shard, index))
                continue
            if [offsets[n] for n in members] != row["member_offsets"]:
                report.faults.append(Fault("member offsets differ from the manifest", shard, index))
            if [len(b) for b in members.values()] != row["member_sizes"]:
                report.faults.append(Fault("member sizes differ from the manifest", shard, index))
            if crc32c_concat(members.values()) != row["checksum"]:
                report.faults.append(Fault("sample checksum differs from the manifest", shard, index))
    except OccflowError as e:
        report.faults.append(Fault(f"unreadable after sample {last}: {e.reason}", shard, last + 1))
        return
    except Exception as e:  # a corrupt store can break zarr itself
        report.faults.append(Fault(f"unreadable after sample {last}: {type(e).__name__}: {e}", shard, last + 1))
        return
    if seen != len(rows):
        report.faults.append(Fault(f"shard holds {seen} samples, the manifest lists {len(rows)}", shard))


def validate_dataset(root: Path, progress: Callable[[int, int], None] | None = None) -> ValidationReport:
    """Re-read every sample: metadata, manifest agreement, whole-file and per-sample checksums, schema.

    `progress(done, total)` is called after each sample (e.g. to move a progress bar).

    Returns:
        A ValidationReport; `report.ok` is False if anything is wrong (each fault names shard and sample).
    """
    root = Path(root)
    report = ValidationReport(root)
    report.faults += [Fault(f) for f in check_dataset_checksums(root)]
    try:
        ds = Dataset(root)
        grid, classes = grid_from_metadata(ds.metadata), gt_classes_from_metadata(ds.metadata)
        with_gt = has_ground_truth_from_metadata(ds.metadata)
    except (OccflowError, ValueError, KeyError) as e:
        report.faults.append(Fault(str(e)))
        return report
    report.num_samples, report.num_shards = len(ds), len(ds.shards)
    report.has_ground_truth = with_gt
    if not _check_manifest(ds, report):
        return report
    _check_disk(root, ds.shards, report)
    table = ds.manifest.to_pylist()
    by_shard: dict[str, dict[int, dict]] = {}
    for row in table:
        by_shard.setdefault(row["shard"], {})[row["index_in_shard"]] = row
    present = set()
    for shard, rows in by_shard.items():
        try:
            confined(root, shard)
        except OccflowError as e:
            report.faults.append(Fault(e.reason, shard))
            continue
        if not (root / shard).exists():
            report.faults.append(Fault("shard listed in the manifest is missing", shard))
            continue
        present.add(shard)
        _check_files(root, shard, next(iter(rows.values()))["shard_files"], report)
        _check_structure(root, shard, rows, report)
    for i, row in enumerate(table):
        if progress is not None:
            progress(i, len(table))
        if row["shard"] not in present:
            continue
        where = (row["shard"], row["index_in_shard"])
        if row.get("has_ground_truth") not in (None, with_gt):
            report.faults.append(Fault(f"manifest has_ground_truth={row['has_ground_truth']} but metadata.json says "
                                       f"has_ground_truth={with_gt}", *where))
        try:
            sample = ds[i]
            check_sample(sample, grid, classes)
        except (OccflowError, ValueError) as e:
            report.faults.append(Fault(getattr(e, "reason", str(e)), *where))
            continue
        except Exception as e:
            report.faults.append(Fault(f"{type(e).__name__}: {e}", *where))
            continue
        report.samples_checked += 1
        if sample["scenario_id"] != row["scenario_id"]:
            report.faults.append(
                Fault(f"scenario_id {sample['scenario_id']!r} != manifest {row['scenario_id']!r}", *where)
            )
        expected = [f"{row['shard']}/{f}" if f else row["shard"]
                    for f in layout_member_files(root / row["shard"], row["member_names"], row["member_files"],
                                                 row["index_in_shard"])]
        if row["member_files"] != expected:
            report.faults.append(Fault("member files differ from the shard's layout", *where))
        coords = sample.get("input_3d_coords")
        if isinstance(coords, np.ndarray) and row.get("num_voxels", -1) not in (-1, len(coords)):
            report.faults.append(Fault(f"{len(coords)} voxels, manifest says {row['num_voxels']}", *where))
    ds.close()
    if progress is not None:
        progress(len(table), len(table))
    return report

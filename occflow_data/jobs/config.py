"""The rasterize job's configuration: RasterizeJobConfig (from flags, a JSON file, or resolved_config.json)."""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..dataclass_dicts import Range, check_known_keys, check_values, dataclass_from_dict
from ..raster.config import RasterConfig
from ..schema import GRID_PRESETS, GT_CLASSES
from .executors import EXECUTORS


class JobConfigError(ValueError):
    """The job cannot start as configured: missing inputs, bad options, or an output dir written differently."""


# Every value of a job config is of its field's type and inside these ranges (far beyond real jobs), whatever file
# it comes from (--config, resolved_config.json): one line naming the key and the value otherwise.
JOB_RANGES = {"workers": Range(1, 4096), "samples_per_shard": Range(1, 10**6), "window_stride": Range(0, 1000)}
RASTER_RANGES = {"line_width_m": Range(0.0, 10.0, lo_open=True), "stop_sign_radius_m": Range(0.0, 100.0, lo_open=True)}


@dataclass(frozen=True)
class RasterizeJobConfig:
    """Everything `rasterize_dataset` needs.

    Fields:
        inputs: input files or glob patterns (either WOMD record format, detected per file).
        out: output dataset directory.
        format: shard format, one of occflow_data.storage.FORMATS ("zarr", "webdataset").
        grid: input grid preset name ("paper", "challenge").
        workers: worker processes (local) or CPUs of a local Ray instance (ray without address).
        executor: "local" or "ray".
        address: Ray head "HOST:PORT" to connect to (ray executor only).
        strict: stop at the first bad record instead of rejecting it and going on.
        samples_per_shard: a task starts a new shard every this many samples.
        raster: the rasterizer's options (ground-truth classes, line widths, ...).
        progress: show a progress bar.
        window_stride: 0 = reject scenes longer than 91 steps; N >= 1 = rasterize each as the 91-step windows
            starting at steps 0, N, 2N, ... (occflow_data.scenario.steps.windows: window steps start..start+9 are
            history, start+10 the current step, start+11..start+90 the future; sample id "<id>-w<start:03d>").
    """

    inputs: tuple[str, ...]
    out: str
    format: str = "zarr"
    grid: str = "paper"
    workers: int = 1
    executor: str = "local"
    address: str | None = None
    strict: bool = False
    samples_per_shard: int = 32
    raster: RasterConfig = field(default_factory=RasterConfig)
    progress: bool = True
    window_stride: int = 0

    def __post_init__(self) -> None:
        from occflow_data.storage import FORMATS

        if isinstance(self.inputs, (list, tuple)):
            object.__setattr__(self, "inputs", tuple(str(p) if isinstance(p, os.PathLike) else p for p in self.inputs))
        if isinstance(self.out, os.PathLike):
            object.__setattr__(self, "out", str(self.out))
        check_values(self, "job config ", JOB_RANGES, JobConfigError)
        if not self.inputs:
            raise JobConfigError("no INPUT files given")
        if self.format not in FORMATS:
            raise JobConfigError(f"unknown format {self.format!r}; choose one of {FORMATS}")
        if self.grid not in GRID_PRESETS:
            raise JobConfigError(f"unknown grid preset {self.grid!r}; choose one of {tuple(GRID_PRESETS)}")
        if self.executor not in EXECUTORS:
            raise JobConfigError(f"unknown executor {self.executor!r}; choose one of {EXECUTORS}")
        if self.address is not None and self.executor != "ray":
            raise JobConfigError(
                f"address {self.address!r} is only used by the ray executor (executor={self.executor!r})"
            )
        bad = [c for c in self.raster.gt_classes if c not in GT_CLASSES]
        if bad or not self.raster.gt_classes:
            raise JobConfigError(f"unknown ground-truth classes {bad or '(none given)'}; choose from {GT_CLASSES}")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RasterizeJobConfig:
        """Build from a JSON-like dict (as written to resolved_config.json); unknown keys are an error."""
        check_known_keys(cls, d, "job config", JobConfigError)
        d = dict(d)
        if "raster" in d:
            d["raster"] = raster_config_from_dict(d["raster"])
        if isinstance(d.get("inputs"), str):
            d["inputs"] = (d["inputs"],)
        return dataclass_from_dict(cls, d, "job config", JobConfigError)

    @classmethod
    def from_json_file(cls, path: str | os.PathLike, **overrides: Any) -> RasterizeJobConfig:
        """Read a JSON config file; `overrides` (e.g. command-line flags that were given) replace its values."""
        d = read_json_file(path, "config file")
        if not isinstance(d, dict):
            raise JobConfigError(f"config file {path} must hold a JSON object, got {type(d).__name__}")
        return cls.from_dict({**d, **overrides})

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form; from_dict(to_dict()) == self."""
        d = dataclasses.asdict(self)
        d["inputs"] = list(self.inputs)
        d["raster"] = self.raster.to_metadata()
        return d

    def output_settings(self) -> dict[str, Any]:
        """The options that decide the bytes written: a directory is only ever extended with the same ones."""
        return output_settings(self.format, self.grid, self.samples_per_shard, self.raster, self.window_stride)


def output_settings(fmt: str, grid: str, samples_per_shard: int, raster: RasterConfig,
                    window_stride: int) -> dict[str, Any]:
    """The options that decide a task's bytes, as JSON types: what resolved_config.json and every task record hold,
    so a directory is only ever extended, and a finished task only ever kept, with the same ones."""
    return json.loads(json.dumps({"format": fmt, "grid": grid, "samples_per_shard": samples_per_shard,
                                  "raster": raster.to_metadata(), "window_stride": window_stride}))


MAX_JSON_BYTES = 16 << 20  # a job config is ~1 KB; resolved_config.json lists the inputs (~100 bytes each)


def read_json_file(path: str | os.PathLike, what: str) -> Any:
    """The JSON document in `path`; JobConfigError naming the file for anything else: not a regular file, too
    large, not UTF-8, not JSON, nested too deeply."""
    path = Path(path)
    if not path.is_file():  # a FIFO would block the read
        raise JobConfigError(f"{what} {path} is not a regular file")
    try:
        if path.stat().st_size > MAX_JSON_BYTES:
            raise JobConfigError(f"{what} {path} is {path.stat().st_size} bytes, more than such a file holds")
        return json.loads(path.read_text(encoding="utf-8"))
    except RecursionError:
        raise JobConfigError(f"cannot read {what} {path}: JSON nested too deeply") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise JobConfigError(f"cannot read {what} {path}: {e}") from None


def raster_config_from_dict(d: Mapping[str, Any] | RasterConfig) -> RasterConfig:
    """RasterConfig from a JSON-like dict; unknown keys are an error."""
    if isinstance(d, RasterConfig):
        return d
    if not isinstance(d, Mapping):
        raise JobConfigError(f"raster config must be an object, got {type(d).__name__}")
    check_known_keys(RasterConfig, d, "raster config", JobConfigError)
    d = dict(d)
    if "gt_classes" in d:
        gt = d["gt_classes"]
        d["gt_classes"] = tuple(gt.split(",")) if isinstance(gt, str) else tuple(gt) if isinstance(gt, list) else gt
    raster = RasterConfig(**d)
    check_values(raster, "raster config ", RASTER_RANGES, JobConfigError)
    return raster

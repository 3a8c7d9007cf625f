"""DatasetInfo: what a model needs from a dataset's metadata.json (grid, channel names, classes), as a public API."""

from __future__ import annotations

import fnmatch
from collections.abc import Mapping
from dataclasses import dataclass

from .channels import INPUT_2D_CHANNELS, INPUT_3D_FEATURES
from .grids import GridPreset, grid_from_metadata
from .sample import GT_CLASSES, GT_FIELDS, gt_key


@dataclass(frozen=True)
class DatasetInfo:
    """A dataset's grid, channel names and ground-truth classes, read from its metadata document.

    Attributes:
        grid: the input grid preset (input_2d is [98, grid.input_size, grid.input_size]; its timeline gives the
            waypoint count, `num_waypoints`).
        input_2d_channels: name of every input_2d channel, in order.
        input_3d_features: name of every input_3d_feats column, in order.
        gt_classes: agent classes with ground truth.
        format: "zarr" or "webdataset".
    """

    grid: GridPreset
    input_2d_channels: tuple[str, ...] = INPUT_2D_CHANNELS
    input_3d_features: tuple[str, ...] = INPUT_3D_FEATURES
    gt_classes: tuple[str, ...] = ("vehicles",)
    format: str | None = None

    @classmethod
    def from_metadata(cls, meta: Mapping) -> DatasetInfo:
        """From a metadata.json document (ValueError if its grid or classes are unknown)."""
        grid = grid_from_metadata(meta)
        channels = meta.get("channels") or {}
        classes = tuple(meta.get("gt_classes") or (meta.get("raster_config") or {}).get("gt_classes") or ("vehicles",))
        unknown = [c for c in classes if c not in GT_CLASSES]
        if unknown:
            raise ValueError(f"metadata gt_classes {unknown} unknown; known {GT_CLASSES}")
        return cls(
            grid=grid,
            input_2d_channels=tuple(channels.get("input_2d") or INPUT_2D_CHANNELS),
            input_3d_features=tuple(channels.get("input_3d_features") or INPUT_3D_FEATURES),
            gt_classes=classes,
            format=meta.get("format"),
        )

    @property
    def num_waypoints(self) -> int:
        """Waypoints of the ground truth (and of a prediction for it): 8 for WOMD, 6 for Argoverse 2."""
        return self.grid.num_waypoints

    def channels(self, *names: str) -> list[int]:
        """Indices of input_2d channels by name or glob, in the order asked, e.g. channels("vehicle_occupancy_t*").

        Raises:
            KeyError: a name or pattern that matches no channel (with the closest names).
        """
        out: list[int] = []
        for name in names:
            hits = [i for i, c in enumerate(self.input_2d_channels) if fnmatch.fnmatchcase(c, name)]
            if not hits:
                import difflib

                close = difflib.get_close_matches(name, self.input_2d_channels, n=3)
                raise KeyError(f"no input_2d channel matches {name!r}" + (f"; did you mean {close}?" if close else ""))
            out += hits
        return out

    def gt_keys(self, agent_class: str = "vehicles") -> list[str]:
        """The four ground-truth sample keys of `agent_class` (observed, occluded, flow-origin occupancy; flow)."""
        if agent_class not in self.gt_classes:
            raise KeyError(f"this dataset has ground truth for {list(self.gt_classes)}, not {agent_class!r}")
        return [gt_key(agent_class, f) for f in GT_FIELDS]


def has_ground_truth_from_metadata(meta: dict) -> bool:
    """Whether the dataset's samples carry ground truth (False: test split, inputs only; absent = True)."""
    value = meta.get("has_ground_truth", True)
    if not isinstance(value, bool):
        raise ValueError(f"metadata has_ground_truth must be true or false, got {value!r}")
    return value


def gt_classes_from_metadata(meta: dict) -> tuple[str, ...]:
    """Agent classes with ground truth in this dataset; () for a dataset without ground truth."""
    if not has_ground_truth_from_metadata(meta):
        return ()
    classes = meta.get("gt_classes") or (meta.get("raster_config") or {}).get("gt_classes") or ["vehicles"]
    bad = [c for c in classes if c not in GT_CLASSES]
    if bad:
        raise ValueError(f"metadata gt_classes {bad} unknown; known {GT_CLASSES}")
    return tuple(classes)

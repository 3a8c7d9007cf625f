"""Scene: what the pictures of one scenario draw from (input planes, 3D voxels, ground truth), from a sample or parts.

Masks come at the input raster's resolution, either for the whole input grid or cropped to the output region, so
that the road under the ground truth keeps the input's detail.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..schema import channels as ch
from ..schema.grids import GRID_PRESETS, GridPreset
from ..schema.sample import GT_FIELDS, gt_key

# input_2d channels the context under ground truth and predictions needs (road, road edges, agents over time).
ROAD_EDGE_CHANNELS = tuple(ch.ROAD_TYPES.start + i for i, t in enumerate(ch.ROAD_TYPE_CHANNELS)
                           if t.name.startswith("ROAD_EDGE"))
CONTEXT_CHANNELS: tuple[int, ...] = (tuple(range(ch.VEHICLE_OCCUPANCY.start, ch.PED_CYCLIST_OCCUPANCY.stop))
                                     + (ch.ROAD_ALL,) + ROAD_EDGE_CHANNELS)
TRUTH_KEYS = GT_FIELDS  # observed_occupancy, occluded_occupancy, flow_origin_occupancy, flow


def grid_for_size(size: int) -> GridPreset | None:
    """A grid preset whose input rasters are size x size, if all such presets draw alike (the WOMD and Argoverse 2
    presets of one geometry differ only in their timelines, which no picture of the inputs depends on)."""
    hits = [g for g in GRID_PRESETS.values() if g.input_size == size]
    return hits[0] if hits and all(g.same_geometry(hits[0]) for g in hits) else None


@dataclass
class Scene:
    """One scenario to draw.

    Attributes:
        scenario_id: its id (shown in titles; file names go through schema.ids.id_filename).
        grid: the input grid preset; None when there are no input planes (then nothing but the ground truth).
        planes: input_2d as [98, H, W], or a mapping channel index -> [H, W] of some channels (CONTEXT_CHANNELS
            for the context under predictions); None without input.
        voxels: (input_3d_coords [N, 3], input_3d_feats [N, 6]) or None.
        truth: observed_occupancy, occluded_occupancy, flow_origin_occupancy [K, 256, 256] and flow
            [K, 256, 256, 2] of one agent class (K waypoints: 8 for WOMD, 6 for Argoverse 2), or None.
        agent_class: the class of `truth`.
    """

    scenario_id: str
    grid: GridPreset | None = None
    planes: np.ndarray | Mapping[int, np.ndarray] | None = None
    voxels: tuple[np.ndarray, np.ndarray] | None = None
    truth: dict[str, np.ndarray] | None = None
    agent_class: str = "vehicles"
    _cache: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_sample(cls, sample: Mapping, agent_class: str = "vehicles", grid: GridPreset | None = None) -> Scene:
        """From a sample dict (any subset of the schema's keys)."""
        x = sample.get("input_2d")
        planes = x if isinstance(x, np.ndarray) and x.ndim == 3 and x.shape[0] == len(ch.INPUT_2D_CHANNELS) else None
        if planes is not None and grid is None:
            grid = grid_for_size(planes.shape[-1])
        coords, feats = sample.get("input_3d_coords"), sample.get("input_3d_feats")
        voxels = (coords, feats) if isinstance(coords, np.ndarray) and isinstance(feats, np.ndarray) else None
        truth = {f: np.asarray(sample[gt_key(agent_class, f)]) for f in TRUTH_KEYS if gt_key(agent_class, f) in sample}
        return cls(str(sample.get("scenario_id", "?")), grid, planes, voxels, truth or None, agent_class)

    @property
    def num_waypoints(self) -> int | None:
        """The waypoints of the truth (its first axis), else of the grid's timeline; None with neither."""
        if self.truth:
            return int(np.shape(next(iter(self.truth.values())))[0])
        return None if self.grid is None else self.grid.num_waypoints

    @property
    def has_input(self) -> bool:
        return self.planes is not None and self.grid is not None

    def plane(self, c: int, region: str = "input") -> np.ndarray | None:
        """input_2d channel c over the whole input grid ("input") or its output region ("output"); None if absent."""
        if self.planes is None or self.grid is None:
            return None
        try:
            p = np.asarray(self.planes[c])
        except (KeyError, IndexError):
            return None
        return self.grid.crop_to_output(p) if region == "output" else p

    def _any(self, cs, region: str) -> np.ndarray | None:
        planes = [p for p in (self.plane(c, region) for c in cs) if p is not None]
        return None if not planes else np.logical_or.reduce([p != 0 for p in planes])

    def road(self, region: str = "input") -> tuple[np.ndarray | None, np.ndarray | None]:
        """(every road element, road edges) as bool masks."""
        key = ("road", region)
        if key not in self._cache:
            self._cache[key] = (self._any([ch.ROAD_ALL], region), self._any(ROAD_EDGE_CHANNELS, region))
        return self._cache[key]

    def history_stack(self, region: str = "input") -> np.ndarray | None:
        """bool [11, H, W]: any agent (vehicle, pedestrian, cyclist) at history step t."""
        key = ("history", region)
        if key not in self._cache:
            veh = [self.plane(ch.VEHICLE_OCCUPANCY.start + t, region) for t in ch.HISTORY]
            ped = [self.plane(ch.PED_CYCLIST_OCCUPANCY.start + t, region) for t in ch.HISTORY]
            if any(p is None for p in veh + ped):
                self._cache[key] = None
            else:
                self._cache[key] = np.stack([(v != 0) | (p != 0) for v, p in zip(veh, ped)])
        return self._cache[key]

    def footprints(self, region: str = "input") -> np.ndarray | None:
        """bool [H, W]: the agents at the current step (where the attribute channels are defined)."""
        t = ch.HISTORY[-1]
        return self._any([ch.VEHICLE_OCCUPANCY.start + t, ch.PED_CYCLIST_OCCUPANCY.start + t], region)


def context_planes(input_2d) -> dict[int, np.ndarray]:
    """The CONTEXT_CHANNELS of one sample's input_2d [98, H, W] (numpy or anything indexable), as a Scene's planes."""
    return {c: np.asarray(input_2d[c]) for c in CONTEXT_CHANNELS}

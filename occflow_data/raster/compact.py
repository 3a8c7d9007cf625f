"""The sample as the rasterizer draws it, before it becomes SPEC §5 arrays: small id maps, bit masks and tables.

The dense input_2d is 231 MB of float32 at the paper grid, almost all of it zero or repeated: attribute channels
are constant over each agent's footprint, road channels are 0/1 masks, lane direction takes one value per lane
segment. `rasterize_compact` draws that structure directly (one id map per history step instead of four float
rasters, uint8 masks instead of float channels), so the shard writer can encode a sample without ever making or
scanning the dense raster; `CompactSample.to_dense()` gives exactly what `rasterize_sample` returns (the tests
hold the two equal, bit for bit, on real and synthetic scenes).

Layers (H = W = grid.input_size, A = drawn agents, agent a has id a + 1, 0 = none):
- agent ids: [11, H, W] per history step, the agent whose attribute values a pixel holds (the nearest one, the
  overlap rule of inputs_2d); box ids [H, W] likewise for the box-size channels.
- attributes float32 [A + 1, 11, 4] = (z, vx', vy', speed) of agent a at step t in row a + 1 (row 0 and steps an
  agent is not drawn at are 0); sizes float32 [A + 1, 3] = (width, height, length).
- occupancy uint8 [3, 11, H, W] 0/1 union masks of vehicles, pedestrians, cyclists (`occupancy_drawn` [3, 11]
  says which were drawn; the others are empty and may hold stale bytes when buffers are reused).
- road uint8 [27, H, W] masks of channels 69..95 (`road_drawn` [27] likewise), road groups uint8 [3, H, W]
  (lanes, road edges, other elements: the 3D input's road features), lane segments (ids + cos/sin tables).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from ..schema import channels as ch
from ..schema.grids import NUM_HISTORY_STEPS, GridPreset
from ..scenario import Scenario
from ..scenario.steps import has_future
from . import drawing
from .compact_encoding import encode_compact
from .config import RasterConfig
from .ground_truth import ground_truth_with_fractions
from .inputs_2d import (
    AGENT_CLASSES,
    InputLayers,
    LaneSegments,
    agent_boxes,
    agent_frame,
    draw_road,
    lane_segments,
    road_geometry,
)
from .inputs_3d import input_3d_from_layers
from .sample import check_grid_timeline
from ..memory import scratch

NUM_ROAD_MASKS = ch.LANE_DIR_COS - ch.ROAD_ALL  # channels 69..95
_generation = threading.local()


def _next_generation() -> int:
    g = getattr(_generation, "value", 0) + 1
    _generation.value = g
    return g


def id_dtype(count: int) -> np.dtype:
    """The smallest id-map dtype OpenCV draws into that holds ids 0..count."""
    return np.dtype(np.uint8 if count < 1 << 8 else np.uint16 if count < 1 << 16 else np.int32)


@dataclass(frozen=True)
class CompactAgents:
    """Agent layers (module docstring)."""

    ids: np.ndarray
    box_ids: np.ndarray
    attributes: np.ndarray
    sizes: np.ndarray
    classes: np.ndarray  # uint8 [A + 1]: 0 none, then 1 + index into AGENT_CLASSES
    occupancy: np.ndarray
    occupancy_drawn: np.ndarray
    num_current: int = 0  # agents drawn at the current step


@dataclass(frozen=True)
class CompactRoad:
    """Road layers (module docstring); `lane` is None when no lane segment reaches the raster."""

    masks: np.ndarray
    drawn: np.ndarray
    groups: np.ndarray
    lane: LaneSegments | None


@dataclass(frozen=True)
class CompactSample:
    """One scenario's sample in compact layers; see the module docstring.

    Fields:
        scenario_id, sdc_pose: as in SPEC §5.
        size: H = W of the input grid.
        agents, road: the input layers, or None when config switched both inputs off.
        with_input_2d, with_input_3d: which inputs the sample has.
        ground_truth: the gt_* arrays (compute_ground_truth); flow_fractions: each flow as integer fractions
            (ground_truth_with_fractions), what the shard encoder stores.
        reused: the layers live in this thread's scratch buffers (valid until its next rasterize_compact(reuse=True)).
    """

    scenario_id: str
    sdc_pose: np.ndarray
    size: int
    agents: CompactAgents | None
    road: CompactRoad | None
    with_input_2d: bool
    with_input_3d: bool
    ground_truth: dict[str, np.ndarray]
    flow_fractions: dict = field(default_factory=dict, compare=False)
    reused: bool = False
    generation: int = field(default=0, compare=False)
    cache: dict = field(default_factory=dict, compare=False, repr=False)  # what encoders derive, kept once

    def check_current(self) -> None:
        """RuntimeError if the scratch buffers this sample lives in were reused by a later rasterize_compact."""
        if self.reused and self.generation != getattr(_generation, "value", 0):
            raise RuntimeError(f"compact sample {self.scenario_id!r} was overwritten by a later rasterize_compact "
                               "(reuse=True keeps only the latest sample of a thread)")

    @property
    def has_ground_truth(self) -> bool:
        """Whether the sample carries ground truth (False: a test-split scene, inputs only)."""
        return bool(self.ground_truth)

    def encode(self, size: int | None = None):
        """The sample as a shard writer takes it (an occflow_data.format.members.EncodedSample), from its compact
        layers: the dense input_2d is never made (compact_encoding). `size` is the grid's, which it knows."""
        return encode_compact(self)

    def keys(self) -> list[str]:
        """The SPEC §5 keys this sample stands for, in sample order."""
        keys = ["scenario_id", "sdc_pose"]
        keys += ["input_2d"] if self.with_input_2d else []
        keys += ["input_3d_coords", "input_3d_feats"] if self.with_input_3d else []
        return keys + list(self.ground_truth)

    def input_2d(self) -> np.ndarray:
        """The dense float32 [98, H, W] input (what rasterize_input_2d draws)."""
        self.check_current()
        a, r, size = self.agents, self.road, self.size
        out = np.zeros((len(ch.INPUT_2D_CHANNELS), size, size), np.float32)
        for t in range(NUM_HISTORY_STEPS):
            for c, start in ((0, ch.VEHICLE_OCCUPANCY.start), (1, ch.PED_CYCLIST_OCCUPANCY.start),
                             (2, ch.PED_CYCLIST_OCCUPANCY.start)):
                if a.occupancy_drawn[c, t]:
                    out[start + t][a.occupancy[c, t] != 0] = 1.0
            ids = a.ids[t]
            for k, group in enumerate((ch.Z, ch.VELOCITY_X, ch.VELOCITY_Y, ch.SPEED)):
                out[group.start + t] = a.attributes[:, t, k][ids]
        for k, c in enumerate((ch.WIDTH, ch.HEIGHT, ch.LENGTH)):
            out[c] = a.sizes[:, k][a.box_ids]
        for k in np.flatnonzero(r.drawn):
            out[ch.ROAD_ALL + k][r.masks[k] != 0] = 1.0
        if r.lane is not None:
            out[ch.LANE_DIR_COS] = r.lane.cos[r.lane.ids]
            out[ch.LANE_DIR_SIN] = r.lane.sin[r.lane.ids]
        return out

    def occupancy_layers(self) -> np.ndarray:
        """uint8 [3, 11, H, W] 0/1 occupancy with undrawn masks zero."""
        self.check_current()
        occ = self.agents.occupancy.copy()
        occ[~self.agents.occupancy_drawn] = 0
        return occ

    def to_dense(self) -> dict:
        """The SPEC §5 sample, bit for bit what rasterize_sample returns for the same scenario, grid and config."""
        self.check_current()
        sample: dict = {"scenario_id": self.scenario_id, "sdc_pose": self.sdc_pose}
        if self.with_input_2d:
            sample["input_2d"] = self.input_2d()
        if self.with_input_3d:
            layers = InputLayers(None, self.occupancy_layers(), self.road.groups.copy())
            sample["input_3d_coords"], sample["input_3d_feats"] = input_3d_from_layers(layers)
        sample.update(self.ground_truth)
        return sample


def _buffer(name: str, shape: tuple[int, ...], dtype, reuse: bool) -> np.ndarray:
    """A work array: this thread's scratch buffer when `reuse`, else a fresh one (not zeroed either way)."""
    return scratch(f"compact.{name}", shape, dtype) if reuse else np.empty(shape, dtype)


def _draw_agents(scenario: Scenario, grid: GridPreset, reuse: bool) -> CompactAgents:
    boxes = agent_boxes(scenario, grid, agent_frame(scenario))
    size, n = grid.input_size, len(boxes.rows)
    dtype = id_dtype(n)
    ids = _buffer("ids", (NUM_HISTORY_STEPS, size, size), dtype, reuse)
    box_ids = _buffer("box_ids", (size, size), dtype, reuse)
    occ = _buffer("occupancy", (len(AGENT_CLASSES), NUM_HISTORY_STEPS, size, size), np.uint8, reuse)
    ids.fill(0)
    box_ids.fill(0)
    attributes = np.zeros((n + 1, NUM_HISTORY_STEPS, 4), np.float32)
    drawn = np.zeros((len(AGENT_CLASSES), NUM_HISTORY_STEPS), bool)
    label = np.arange(1, n + 1, dtype=np.float64)
    for t, order in enumerate(boxes.orders):
        fixed = boxes.fixed[order, t]
        drawing.fill_boxes([ids[t]], fixed, label[order, None])
        attributes[order + 1, t] = boxes.values[order, t]  # float64 -> float32 rounds as OpenCV's fill does
        for c in range(len(AGENT_CLASSES)):
            of_class = boxes.classes[order] == c
            if of_class.any():
                occ[c, t].fill(0)
                drawing.fill_boxes([occ[c, t]], fixed[of_class], 1.0)
                drawn[c, t] = True
    sizes = np.zeros((n + 1, 3), np.float32)
    sizes[boxes.size_order + 1] = boxes.sizes
    drawing.fill_boxes([box_ids], boxes.fixed[boxes.size_order, boxes.size_at], label[boxes.size_order, None])
    classes = np.concatenate([[0], boxes.classes + 1]).astype(np.uint8)
    return CompactAgents(ids, box_ids, attributes, sizes, classes, occ, drawn, len(boxes.orders[-1]))


def _draw_road(scenario: Scenario, grid: GridPreset, config: RasterConfig, reuse: bool) -> CompactRoad:
    size = grid.input_size
    geom, thickness, disc_px = road_geometry(scenario, grid, config, agent_frame(scenario))
    masks = _buffer("road", (NUM_ROAD_MASKS, size, size), np.uint8, reuse)
    groups = _buffer("road_groups", (3, size, size), np.uint8, reuse)
    groups.fill(0)
    # Only drawn channels are cleared (draw_road reports which); the others are never read.
    drawn = np.asarray(draw_road(scenario, geom, thickness, disc_px, _ClearOnFirstUse(masks), groups), bool)
    lane_ids = scratch("compact.lane_ids", (size, size), np.uint16) if reuse else None
    lane = lane_segments(scenario, geom, thickness, size, ids=lane_ids)
    return CompactRoad(masks, drawn, groups, lane)


class _ClearOnFirstUse:
    """The road masks as draw_road indexes them, each zeroed when first handed out."""

    def __init__(self, masks: np.ndarray):
        self.masks = masks
        self.cleared: set[int] = set()

    def __getitem__(self, k: int) -> np.ndarray:
        if k not in self.cleared:
            self.masks[k].fill(0)
            self.cleared.add(k)
        return self.masks[k]


def rasterize_compact(
    scenario: Scenario, grid: GridPreset, config: RasterConfig = RasterConfig(), reuse: bool = False
) -> CompactSample:
    """The sample of `scenario` as compact layers (rasterize_sample's arrays, not yet dense; see to_dense).

    Args:
        reuse: draw into this thread's scratch buffers (no fresh pages per sample; what the shard writer uses). The
            sample is then valid only until this thread's next rasterize_compact(reuse=True); using it later raises.

    Raises:
        ScenarioValidationError: as rasterize_sample.
    """
    check_grid_timeline(scenario, grid)
    with_inputs = config.with_input_2d or config.with_input_3d
    agents = _draw_agents(scenario, grid, reuse) if with_inputs else None
    road = _draw_road(scenario, grid, config, reuse) if with_inputs else None
    # a scene without a future (the test split) gives an input-only sample, as rasterize_sample
    gt, fractions = (
        ground_truth_with_fractions(scenario, classes=config.gt_classes) if has_future(scenario) else ({}, {})
    )
    return CompactSample(
        scenario_id=scenario.scenario_id, sdc_pose=scenario.sdc_pose(), size=grid.input_size, agents=agents,
        road=road, with_input_2d=config.with_input_2d, with_input_3d=config.with_input_3d, ground_truth=gt,
        flow_fractions=fractions,
        reused=reuse, generation=_next_generation() if reuse else 0,
    )

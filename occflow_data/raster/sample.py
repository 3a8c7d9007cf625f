"""One training sample per scenario (SPEC §5): inputs drawn once, ground truth, and the dataset metadata they imply.

A scene without a future (the test split's 11-step layout, scenario/steps.py) gives an input-only sample: the
same inputs, no gt_* keys.
"""

from __future__ import annotations


from .._version import __version__
from ..schema.channels import INPUT_2D_CHANNELS, INPUT_3D_FEATURES
from ..schema.grids import GridPreset
from ..schema.av2 import source_metadata as av2_source_metadata
from ..schema.sample import SCHEMA_VERSION, sample_keys
from ..schema.timeline import AV2
from ..scenario import Scenario
from ..errors import ScenarioValidationError
from ..scenario.steps import has_future, timeline_problem
from .config import RasterConfig
from .ground_truth import compute_ground_truth, resolve_gt_classes
from .inputs_2d import render_input_layers
from .inputs_3d import input_3d_from_layers


def rasterize_sample(scenario: Scenario, grid: GridPreset, config: RasterConfig = RasterConfig()) -> dict:
    """Every SPEC §5 key of one scenario.

    Returns:
        dict with scenario_id (str), sdc_pose (float64 [4]: x, y, z, yaw, world frame), input_2d (float32
        [98, H, W]), input_3d_coords (int32 [N, 3]), input_3d_feats (float32 [N, 6]) and, when the scene has a
        future (`has_future`), the gt_* arrays of compute_ground_truth for config.gt_classes. Inputs switched off
        in `config` are left out. Inputs read only the history and current steps.

    Raises:
        ScenarioValidationError: no valid SDC at the current step, too few history steps, non-finite values, a
            scene of another dataset than the grid preset's (its timeline).
    """
    check_grid_timeline(scenario, grid)
    sample: dict = {"scenario_id": scenario.scenario_id, "sdc_pose": scenario.sdc_pose()}
    if config.with_input_2d or config.with_input_3d:
        layers = render_input_layers(scenario, grid, config)
        if config.with_input_2d:
            sample["input_2d"] = layers.input_2d
        if config.with_input_3d:
            sample["input_3d_coords"], sample["input_3d_feats"] = input_3d_from_layers(layers)
    if has_future(scenario):
        sample.update(compute_ground_truth(scenario, classes=config.gt_classes))
    return sample


def check_grid_timeline(scenario: Scenario, grid: GridPreset) -> None:
    """ScenarioValidationError (naming the source) unless the scene has the step layout of `grid`'s dataset."""
    problem = timeline_problem(scenario, grid.timeline)
    if problem is not None:
        src = scenario.source
        raise ScenarioValidationError(problem, *(src.location() if src else ()))


def raster_metadata(grid: GridPreset, config: RasterConfig, ground_truth: bool = True) -> dict:
    """What a dataset of rasterize_sample outputs needs to be read back: schema, grid numbers, channels, config.

    `ground_truth` False: the samples are input-only (test split); `has_ground_truth` says so and `keys` lists
    no gt_* key.
    """
    keys = sample_keys(grid, resolve_gt_classes(config.gt_classes) if ground_truth else ())
    meta = {
        "schema_version": SCHEMA_VERSION,
        "code_version": __version__,
        "grid": grid.to_metadata(),
        "raster_config": config.to_metadata(),
        "input_2d_channels": list(INPUT_2D_CHANNELS),
        "input_3d_features": list(INPUT_3D_FEATURES),
        "input_3d_coords": ["t", "row", "col"],
        "has_ground_truth": bool(ground_truth),
        "keys": {
            k: {"dtype": s.dtype, "shape": [d if d is not None else -1 for d in s.shape]} for k, s in keys.items()
        },
        "conventions": {
            "axes": "input_2d [channel, row, col]; row down, col right; the SDC faces up (-row)",
            "history_channel_t": "scenario step current_time_index - 10 + t (t = 10 is the current step)",
            "agents": "VEHICLE -> vehicle channels; PEDESTRIAN, CYCLIST -> pedestrian+cyclist channels; "
            "UNSET, OTHER not drawn",
            "overlap": "attribute channels: the agent nearest the SDC wins a pixel; equal distance: higher track index",
            "units": "z relative to the SDC's current z (m); velocity in the SDC frame (m/s); sizes (m); unclipped",
        },
    }
    if grid.timeline == AV2:  # what each Argoverse 2 type became, the default sizes, the channels left zero
        meta["source_dataset"] = av2_source_metadata()
    return meta

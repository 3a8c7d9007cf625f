"""The sample sheet: the panels asked for, every panel at one scale, units under the value panels."""

import numpy as np
import pytest
from PIL import Image

from occflow_data.schema import channels as ch
from occflow_data.viz import PANELS, Scene, render_sample, style
from occflow_data.viz.panels import MPS_PER_CELL, speed, truth_flow_max


def _rgb(c):
    return np.array([int(round(v * 255)) for v in c])


def test_default_sheet_of_a_paper_sample(paper_sample):
    im = render_sample(paper_sample)
    assert isinstance(im, Image.Image) and 1500 < im.width <= 2200 + 20


def test_inputs_are_drawn_at_the_scale_of_the_ground_truth(paper_sample):
    scene = Scene.from_sample(paper_sample)
    assert scene.grid.name == "paper"
    inp = PANELS["vehicles"].draw(scene, 1.0)[0]
    gt = PANELS["gt_occupancy"].draw(scene, 1.0)
    assert inp.image.shape[:2] == (384, 384) and gt[0].image.shape[:2] == (256, 256) and len(gt) == 8
    # the same agent cells: ground-truth waypoint 1 lies inside the dashed crop of the 120 m view, so the crop
    # square on the input panel is exactly one ground-truth panel large
    assert PANELS["gt_flow"].draw(scene, 2.0)[0].image.shape[:2] == (512, 512)


def test_ground_truth_occupancy_colours_and_road_under_them(challenge_sample):
    scene = Scene.from_sample(challenge_sample)
    panel = PANELS["gt_occupancy"].draw(scene, 1.0)[0]
    img = panel.image.astype(int)
    obs = challenge_sample["gt_vehicles_observed_occupancy"][0] > 0
    occ = challenge_sample["gt_vehicles_occluded_occupancy"][0] > 0
    road = (challenge_sample["input_2d"][ch.ROAD_ALL] != 0) & ~obs & ~occ
    blue = np.abs(img - _rgb(style.OBSERVED)).max(axis=-1) <= 1
    assert blue[obs].mean() > 0.8 and not blue[~obs].any()
    grey = np.abs(img - _rgb(style.ROAD)).max(axis=-1) <= 1
    assert grey[road].mean() > 0.6  # the road layer under the ground truth (edges are darker)
    assert panel.legends  # observed / occluded / SDC swatches


def test_value_panels_carry_a_colour_bar_in_physical_units(challenge_sample):
    scene = Scene.from_sample(challenge_sample)
    p = speed(scene, 1.0)[0]
    assert p.legends and p.legends[0].shape[1] == 256
    top = float(challenge_sample["input_2d"][ch.SPEED.start + 10].max())
    assert top > 0
    flow = challenge_sample["gt_vehicles_flow"]
    assert truth_flow_max(scene.truth) >= np.hypot(flow[..., 0], flow[..., 1]).max() * MPS_PER_CELL


def test_panel_choice_and_unknown_panels(challenge_sample):
    small = render_sample(challenge_sample, panels=["road"])
    assert small.height < 420
    only_truth = render_sample({k: v for k, v in challenge_sample.items() if k.startswith("gt_")},
                               panels=["vehicles", "gt_flow"])  # no input: the input panel is left out
    assert only_truth.width > 8 * 256 and only_truth.height < 500
    with pytest.raises(ValueError, match="unknown panels \\['speedd'\\]"):
        render_sample(challenge_sample, panels=["speedd"])


def test_every_channel_of_a_group(paper_sample):
    from occflow_data.viz import render_channels
    from occflow_data.viz.panels import channel_panels

    panels = channel_panels(Scene.from_sample(paper_sample), "speed", 1.0)
    assert [p.title for p in panels] == [f"{55 + t}: speed_t{t}" for t in range(11)]
    assert panels[0].legends and not panels[1].legends  # one colour bar for the group
    assert render_channels(paper_sample, ["road_types"]).width > 4 * 384
    with pytest.raises(ValueError, match="unknown channel groups"):
        render_channels(paper_sample, ["roads"])

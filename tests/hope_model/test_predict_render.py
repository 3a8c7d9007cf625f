"""Pictures: colour-wheel flow, occupancy colours, PNG per waypoint and an 8-frame GIF."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from hope_model.render import flow_to_rgb, occupancy_to_rgb, save_prediction_pictures


def test_flow_colour_wheel():
    f = np.zeros((1, 4, 2), np.float32)
    f[0, 0] = (16, 0)  # +x (right): hue 0 = red, full brightness
    f[0, 1] = (0, 16)  # +y (down): hue 90 deg
    f[0, 2] = (-8, 0)  # left, half length: cyan at half brightness
    rgb = flow_to_rgb(f, max_flow=16)
    assert rgb[0, 0].tolist() == [255, 0, 0]
    assert rgb[0, 3].tolist() == [0, 0, 0]  # no flow: black
    r, g, b = rgb[0, 2].tolist()
    assert r == 0 and abs(g - 128) <= 1 and abs(b - 128) <= 1
    assert rgb[0, 1, 0] > 100 and rgb[0, 1, 1] > 100 and rgb[0, 1, 2] == 0  # 90 deg: yellow-green
    assert flow_to_rgb(f, 16, weight=np.zeros((1, 4)))[0, 0].tolist() == [0, 0, 0]


def test_occupancy_colours():
    o = np.array([[1.0, 0.0]])
    c = np.array([[0.0, 1.0]])
    assert occupancy_to_rgb(o, c).tolist() == [[[0, 255, 255], [255, 0, 0]]]


def test_pictures_per_waypoint_and_gif(tmp_path):
    pred = {
        "observed_occupancy": np.zeros((8, 256, 256), np.float32),
        "occluded_occupancy": np.zeros((8, 256, 256), np.float32),
        "flow": np.zeros((8, 256, 256, 2), np.float32),
    }
    truth = {k: v.copy() for k, v in pred.items()}
    for k in range(8):
        truth["observed_occupancy"][k, 100:110, 100 + 5 * k : 110 + 5 * k] = 1
        truth["flow"][k, 100:110, 100 + 5 * k : 110 + 5 * k] = (-5, 0)
    pred["observed_occupancy"][:] = truth["observed_occupancy"] * 0.5
    pred["flow"][:] = truth["flow"]
    paths = save_prediction_pictures(tmp_path, "abc", pred, truth, scale=1)
    assert [p.name for p in paths] == [f"abc_wp{k}.png" for k in range(8)] + ["abc.gif"]
    im = np.asarray(Image.open(paths[3]).convert("RGB"))
    assert im.shape == (14 + 512, 512, 3)
    top = 14
    # truth occupancy (top left) is cyan where the agent is at waypoint 3, prediction (top right) half as bright
    assert im[top + 105, 120].tolist() == [0, 255, 255]
    assert im[top + 105, 256 + 120].tolist() == [0, 128, 128]
    # flow (bottom row): (-5, 0) is hue 180 deg = cyan; prediction dimmed by its occupancy 0.5
    assert im[top + 256 + 105, 120, 0] == 0 and im[top + 256 + 105, 120, 1] > 0
    gif = Image.open(paths[-1])
    assert gif.n_frames == 8


@pytest.mark.parametrize("sid", ["../../escape", "/tmp/abs/escape", "a/../../b", "..", "x\\..\\y"])
def test_an_id_never_names_a_path_outside_the_directory(tmp_path, sid):
    from occflow_data.schema.ids import id_filename

    pred = {"observed_occupancy": np.zeros((8, 256, 256), np.float32),
            "occluded_occupancy": np.zeros((8, 256, 256), np.float32), "flow": np.zeros((8, 256, 256, 2), np.float32)}
    out = tmp_path / "deep" / "pics"
    paths = save_prediction_pictures(out, sid, pred, scale=1)
    assert all(p.parent == out and p.name.startswith(id_filename(sid)) for p in paths)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deep"] and sorted(p.name for p in (tmp_path / "deep").iterdir()) == ["pics"]

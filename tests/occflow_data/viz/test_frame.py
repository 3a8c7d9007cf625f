"""Frames: one scale for every panel (120 m inputs 1.5x as wide as the 80 m output), SDC and crop positions."""

import numpy as np
import pytest

from occflow_data.schema import CHALLENGE, PAPER
from occflow_data.viz.frame import Frame, fit


def test_sizes_follow_metres():
    assert Frame.input(PAPER, 1).size == 384 and Frame.output(1).size == 256
    assert Frame.input(PAPER, 2).size == 768 and Frame.input(CHALLENGE, 2).size == 512
    assert Frame.input(PAPER, 1).extent_m == pytest.approx(120)
    assert Frame.output(3).pixels_per_meter == pytest.approx(9.6)


def test_sdc_and_output_region_positions():
    f = Frame.input(PAPER, 2)
    assert f.sdc_px == (2 * (128 + 64) + 1, 2 * (192 + 64) + 1)
    assert f.output_region_px() == (128, 128, 639, 639)
    assert Frame.output(1).sdc_px == (128.5, 192.5)


def test_fit_keeps_thin_lines_of_masks_and_cells_crisp():
    m = np.zeros((768, 768), bool)
    m[101, :] = True  # a one-pixel line
    down = fit(m, 384, masks=True)
    assert down.dtype == bool and down[50].all() and down.sum() == 384
    up = fit(np.eye(2, dtype=np.float32), 4)
    assert up.tolist() == [[1, 1, 0, 0], [1, 1, 0, 0], [0, 0, 1, 1], [0, 0, 1, 1]]


def test_fit_to_a_non_integer_scale():
    m = np.zeros((256, 256), bool)
    m[10:20, 30:40] = True
    big = fit(m, 384, masks=True)  # scale 1.5
    assert big.dtype == bool and big.sum() == pytest.approx(100 * 2.25, rel=0.1)
    small = fit(m.astype(np.float32), 200)
    assert small.dtype == np.float32 and small.sum() == pytest.approx(100 * (200 / 256) ** 2, rel=0.05)

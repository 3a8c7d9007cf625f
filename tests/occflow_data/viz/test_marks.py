"""Marks: one motion arrow per moving blob, drawn from where it was 1 s earlier; SDC triangle; dashed crop."""

import numpy as np

from occflow_data.schema import PAPER
from occflow_data.viz import marks, style
from occflow_data.viz.frame import Frame

DARK = 80


def test_one_arrow_per_blob_from_its_position_one_second_ago():
    frame = Frame.output(1)
    weight = np.zeros((256, 256), np.float32)
    flow = np.zeros((256, 256, 2), np.float32)
    weight[100:104, 150:160] = 1  # a car at rows 100-103, cols 150-159 ...
    flow[100:104, 150:160] = (-20, 0)  # ... that was 20 cells to the left 1 s ago: it moves right
    weight[200:204, 20:30] = 1  # a standing car: no arrow
    img = np.full((256, 256, 3), 255, np.uint8)
    marks.flow_arrows(img, frame, flow, weight)
    dark = img.max(axis=-1) < DARK
    rows, cols = np.nonzero(dark)
    assert dark.any() and rows.min() >= 96 and rows.max() <= 107  # only around the moving car
    assert cols.min() <= 136 and cols.max() <= 156  # tail 20 cells left of the centroid (col 154.5)
    assert not dark[190:215].any()


def test_sdc_marker_and_dashed_crop_on_a_paper_input_view():
    frame = Frame.input(PAPER, 1)
    img = np.full((frame.size, frame.size, 3), 255, np.uint8)
    marks.sdc(img, frame)
    marks.crop(img, frame)
    x, y = frame.sdc_px
    assert img[int(y), int(x)].tolist() == [int(round(c * 255)) for c in style.SDC_FILL]  # filled triangle
    assert (img[int(y) - 9 : int(y) + 9, int(x) - 9 : int(x) + 9].max(axis=-1) < DARK).any()  # with its edge
    x0, y0, x1, y1 = frame.output_region_px()
    assert (x0, x1) == (64, 319)
    top = img[y0, x0:x1].max(axis=-1) < 128
    assert 0.3 < top.mean() < 0.7  # dashed, not solid
    assert (img[y0 + 5 : y1 - 5, x0 + 5 : x1 - 5].max(axis=-1) < 128).sum() < 100  # inside: only the SDC marker

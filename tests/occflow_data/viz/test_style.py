"""Colours: maps end where they say, and no map for flow or speed shares a hue with the occupancy colours."""

import colorsys

import numpy as np
import pytest

from occflow_data.viz import style


def _hue(rgb) -> float:
    return colorsys.rgb_to_hsv(*rgb)[0] * 360


def test_colormap_ends_and_clipping():
    lut = style.colormap_lut("speed")
    got = style.apply_colormap(np.array([-5.0, 0.0, 10.0, 99.0]), "speed", 0.0, 10.0)
    assert np.allclose(got[0], lut[0]) and np.allclose(got[1], lut[0]) and np.allclose(got[2], lut[-1])
    assert np.allclose(got[3], lut[-1])
    assert np.allclose(lut[0], style.hex_rgb("#e5f5a0"), atol=1e-6)
    mid = style.apply_colormap(np.array([0.0]), "signed", -1.0, 1.0)[0]
    assert np.allclose(mid, style.hex_rgb("#f0f0f0"), atol=2 / 255)  # zero is the neutral grey


@pytest.mark.parametrize("occupancy", [style.OBSERVED, style.OCCLUDED])
def test_speed_and_flow_colours_avoid_the_occupancy_hues(occupancy):
    """The flow panels sit next to occupancy panels: no flow colour may read as observed (blue) or occluded (red)."""
    h_occ = _hue(occupancy)
    for rgb in style.colormap_lut("speed")[::16]:
        d = abs(_hue(rgb) - h_occ)
        assert min(d, 360 - d) > 40, (rgb, occupancy)
    assert colorsys.rgb_to_hsv(*style.HISTORY_NOW)[1] == 0 and colorsys.rgb_to_hsv(*style.ROAD)[1] == 0  # greys


def test_nice_max():
    from occflow_data.viz.legends import nice_max

    assert [nice_max(v) for v in (0.3, 3.1, 7, 19.9, 21, 130)] == [1, 5, 10, 20, 25, 200]
    assert nice_max(2, floor=5) == 5


def test_the_pictures_need_no_torch():
    import subprocess
    import sys

    code = "import sys, occflow_data.viz, occflow_data.cli.inspect; assert 'torch' not in sys.modules, 'torch'"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0

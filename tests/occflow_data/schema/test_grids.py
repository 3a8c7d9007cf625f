import numpy as np
import pytest

from occflow_data.schema import CHALLENGE, PAPER, get_grid
from occflow_data.schema.grids import OUTPUT_PIXELS_PER_METER, OUTPUT_SIZE, SDC_COL, SDC_ROW


def test_presets_numbers():
    assert PAPER.input_size == 768 and PAPER.pixels_per_meter == pytest.approx(6.4)
    assert PAPER.extent_m == pytest.approx(120.0)
    assert PAPER.crop == (128, 640)
    assert CHALLENGE.input_size == 256 and CHALLENGE.crop == (0, 256)


@pytest.mark.parametrize("grid", [PAPER, CHALLENGE])
def test_affine_maps_output_cell_centres_to_block_centres(grid):
    # The centre of output cell (r, c) must land at the centre of its s x s block of input pixels.
    s, m = grid.supersample, grid.margin
    aff = grid.sdc_frame_to_pixel()
    for r, c in [(SDC_ROW, SDC_COL), (0, 0), (255, 255), (10, 200)]:
        x = (c - SDC_COL) / OUTPUT_PIXELS_PER_METER
        y = -(r - SDC_ROW) / OUTPUT_PIXELS_PER_METER
        col, row = aff @ np.array([x, y, 1.0])
        assert col == pytest.approx((c + m) * s + (s - 1) / 2)
        assert row == pytest.approx((r + m) * s + (s - 1) / 2)


@pytest.mark.parametrize("grid", [PAPER, CHALLENGE])
def test_pixel_centres_agree_with_affine(grid):
    xs, ys = grid.pixel_centers_m()
    aff = grid.sdc_frame_to_pixel()
    idx = np.array([0, 5, grid.input_size - 1])
    cols = aff[0, 0] * xs[idx] + aff[0, 2]
    rows = aff[1, 1] * ys[idx] + aff[1, 2]
    np.testing.assert_allclose(cols, idx, atol=1e-9)
    np.testing.assert_allclose(rows, idx, atol=1e-9)
    # cropping the input gives exactly the output region
    a, b = grid.crop
    assert (b - a) == OUTPUT_SIZE * grid.supersample


def test_get_grid_unknown_names_choices():
    with pytest.raises(ValueError, match="challenge"):
        get_grid("nope")


def test_metadata_is_json_serializable():
    import json

    d = json.loads(json.dumps(PAPER.to_metadata()))
    assert d["input_size"] == 768 and d["supersample"] == 2


def test_pool_to_output_takes_the_crop_and_one_block_per_output_cell():
    x = np.zeros((2, PAPER.input_size, PAPER.input_size), np.float32)
    a = PAPER.crop[0]
    x[0, a + 2 * 5 + 1, a + 2 * 7] = 3.0  # inside output cell (5, 7)
    x[1, a + 2 * 9, a + 2 * 9 : a + 2 * 9 + 2] = (1.0, 2.0)  # cell (9, 9): mean 0.75 over its 4 pixels
    x[0, a - 1, a - 1] = 9.0  # in the margin: cropped away
    pooled = PAPER.pool_to_output(x)
    assert pooled.shape == (2, OUTPUT_SIZE, OUTPUT_SIZE)
    assert pooled[0, 5, 7] == 3.0 and pooled[0].sum() == 3.0 and pooled[1, 9, 9] == 2.0
    assert PAPER.pool_to_output(x, "mean")[1, 9, 9] == pytest.approx(0.75)
    assert PAPER.crop_to_output(x).shape == (2, 512, 512)
    assert CHALLENGE.pool_to_output(x[:, :256, :256]) is not None
    with pytest.raises(ValueError, match=r"\[\.\.\., 768, 768\]"):
        PAPER.pool_to_output(x[:, :256, :256])


def test_pool_to_output_on_torch_tensors_equals_numpy():
    torch = pytest.importorskip("torch")
    x = np.random.default_rng(0).random((1, 3, PAPER.input_size, PAPER.input_size), dtype=np.float32)
    for reduce in ("max", "mean"):
        got = PAPER.pool_to_output(torch.from_numpy(x), reduce).numpy()
        assert np.allclose(got, PAPER.pool_to_output(x, reduce), atol=1e-6)

"""TTA: rotating by π about the raster centre maps the output grid onto itself; flow-only averaging as specified."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hope_model import create_model
from hope_model.inference import tta
from occflow_data.schema import CHALLENGE, PAPER
from occflow_data.schema import channels as ch
from occflow_data.schema.grids import OUTPUT_SIZE, SDC_COL, SDC_ROW


@pytest.mark.parametrize("grid", [PAPER, CHALLENGE], ids=lambda g: g.name)
def test_input_grid_is_concentric_with_output_grid(grid):
    # The π rotation of the input (flip both axes) must carry the output crop onto itself.
    a, b = grid.crop
    assert a == grid.input_size - b
    x = torch.arange(grid.input_size, dtype=torch.float64)
    img = x[:, None] * 10_000 + x[None, :]
    rotated_then_cropped = tta.rotate_grid(img)[a:b, a:b]
    cropped_then_rotated = tta.rotate_grid(img[a:b, a:b])
    assert torch.equal(rotated_then_cropped, cropped_then_rotated)
    # ... and the SDC cell (row 192, col 128) goes to (63, 127): not a fixed point, but inside the output grid.
    out = torch.zeros(OUTPUT_SIZE, OUTPUT_SIZE)
    out[SDC_ROW, SDC_COL] = 1
    assert torch.nonzero(tta.rotate_grid(out)).tolist() == [[255 - SDC_ROW, 255 - SDC_COL]]


def test_rotate_input_2d_moves_pixels_and_negates_vectors():
    h = w = 8
    x = torch.zeros(1, 98, h, w)
    x[0, :, 1, 2] = torch.arange(1, 99, dtype=torch.float32)
    r = tta.rotate_input_2d(x)
    assert torch.count_nonzero(r[0, :, h - 2, w - 3]) == 98 and torch.count_nonzero(r) == 98
    v = r[0, :, h - 2, w - 3]
    negated = set(range(ch.VELOCITY_X.start, ch.VELOCITY_Y.stop)) | {ch.LANE_DIR_COS, ch.LANE_DIR_SIN}
    for c in range(98):
        assert v[c].item() == (-(c + 1) if c in negated else c + 1), c
    assert torch.equal(tta.rotate_input_2d(r), x)


def test_rotate_sparse_coords_matches_dense_rotation():
    rng = np.random.default_rng(0)
    size = 16
    dense = (rng.random((2, 11, size, size)) < 0.1).astype(np.float32)
    idx = np.argwhere(dense > 0)  # (b, t, row, col), sorted
    coords = torch.from_numpy(idx.astype(np.int32))
    feats = torch.from_numpy(np.stack([dense[tuple(i)] * (k + 1) for k, i in enumerate(idx)])[:, None].repeat(6, 1))
    rc, rf = tta.rotate_sparse_coords(coords, feats, size)
    expected = np.argwhere(dense[:, :, ::-1, ::-1] > 0)
    assert rc.numpy().tolist() == expected.tolist()  # rotated and re-sorted by (b, t, row, col)
    # features travel with their voxels
    original_of = {tuple(i): f for i, f in zip(idx.tolist(), feats[:, 0].tolist())}
    for (b, t, r, c), f in zip(rc.tolist(), rf[:, 0].tolist()):
        assert original_of[(b, t, size - 1 - r, size - 1 - c)] == f


def test_rotate_flow_negates_and_moves_vectors():
    f = torch.zeros(1, 8, 4, 4, 2)
    f[0, 3, 0, 1] = torch.tensor([2.0, -5.0])
    r = tta.rotate_flow(f)
    assert r[0, 3, 3, 2].tolist() == [-2.0, 5.0]
    assert torch.count_nonzero(r) == 2
    assert torch.equal(tta.rotate_flow(r), f)


def _batch(seed: int, grid=CHALLENGE) -> dict:
    g = torch.Generator().manual_seed(seed)
    s = grid.input_size
    x = torch.zeros(1, 98, s, s)
    x[:, ch.VEHICLE_OCCUPANCY, 100:110, 60:66] = 1.0  # a vehicle left of and ahead of the SDC, all history steps
    x[:, ch.VELOCITY_Y, 100:110, 60:66] = 5.0
    x[:, ch.ROAD_ALL, :, 50:80] = 1.0
    x += 0.01 * torch.rand(x.shape, generator=g)
    coords = torch.tensor([[0, t, r, c] for t in range(11) for r in (100, 101) for c in (60, 61)], dtype=torch.int32)
    feats = torch.zeros(len(coords), 6)
    feats[:, 0] = 1
    return {"input_2d": x, "input_3d_coords": coords, "input_3d_feats": feats}


@pytest.mark.parametrize("variant", ["swin", "3d"])
def test_tta_prediction_is_original_occupancy_and_weighted_flow(variant):
    torch.manual_seed(0)
    model = create_model(variant, "tiny", "challenge").eval()
    batch = _batch(1)
    with torch.no_grad():
        plain = tta.probabilities(model(batch))
        rotated = tta.probabilities(model(tta.rotate_batch(batch, CHALLENGE.input_size)))
    out = tta.predict(model, batch, tta=True, input_size=CHALLENGE.input_size)
    assert torch.equal(out["observed_occupancy"], plain["observed_occupancy"])
    assert torch.equal(out["occluded_occupancy"], plain["occluded_occupancy"])
    expected = 0.75 * plain["flow"] + 0.25 * (-torch.flip(rotated["flow"], dims=(2, 3)))
    torch.testing.assert_close(out["flow"], expected, rtol=0, atol=1e-6)
    assert not torch.allclose(out["flow"], plain["flow"])  # the rotated pass did contribute
    no_tta = tta.predict(model, batch, tta=False, input_size=CHALLENGE.input_size)
    assert torch.equal(no_tta["flow"], plain["flow"])

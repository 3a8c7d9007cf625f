"""The compact layers the shard writer encodes give exactly rasterize_sample's arrays (real and synthetic scenes)."""

from __future__ import annotations

import numpy as np
import pytest

from occflow_data.raster import RasterConfig, rasterize_sample
from occflow_data.raster.compact import rasterize_compact
from occflow_data.schema import CHALLENGE, PAPER


def _same(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        if isinstance(a[k], np.ndarray):
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
            assert a[k].tobytes() == b[k].tobytes(), k
        else:
            assert a[k] == b[k], k


@pytest.fixture(scope="module")
def scenes(womd_dir):
    from occflow_data.readers.womd import read_scenarios
    from occflow_data.synth import generate_scenarios

    real = [read_scenarios(womd_dir / f)[0] for f in ("motion_data_one_scenario.tfrecord", "motion_data_one_example.tfrecord")]
    return real + generate_scenarios(3, seed=5)


@pytest.mark.parametrize("grid", [PAPER, CHALLENGE], ids=["paper", "challenge"])
def test_compact_to_dense_equals_the_dense_rasterizer(scenes, grid):
    for scene in scenes:
        dense = rasterize_sample(scene, grid)
        for reuse in (False, True):
            compact = rasterize_compact(scene, grid, reuse=reuse)
            _same(dense, compact.to_dense())
            assert compact.keys() == list(dense)


def test_compact_keeps_config_switches_and_classes(scenes):
    config = RasterConfig(with_input_2d=False, gt_classes=("vehicles", "pedestrians"))
    compact = rasterize_compact(scenes[2], CHALLENGE, config)
    _same(rasterize_sample(scenes[2], CHALLENGE, config), compact.to_dense())
    assert "gt_pedestrians_flow" in compact.flow_fractions


def test_flow_fractions_are_the_flow(scenes):
    compact = rasterize_compact(scenes[1], PAPER)
    cells, den, num = compact.flow_fractions["gt_vehicles_flow"]
    flow = compact.ground_truth["gt_vehicles_flow"].reshape(-1, 2)
    assert len(cells) > 1000 and (den >= 1).all() and (num == np.rint(num)).all()
    np.testing.assert_array_equal(flow[cells].view(np.uint32), (num / den).T.astype(np.float32).view(np.uint32))
    assert np.count_nonzero(flow.view(np.uint32)) == np.count_nonzero((num / den).astype(np.float32))


def test_reused_buffers_refuse_a_stale_sample(scenes):
    first = rasterize_compact(scenes[2], CHALLENGE, reuse=True)
    rasterize_compact(scenes[3], CHALLENGE, reuse=True)
    with pytest.raises(RuntimeError, match="overwritten by a later rasterize_compact"):
        first.to_dense()

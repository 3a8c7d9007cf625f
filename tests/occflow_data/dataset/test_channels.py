"""Channel selection: only the requested input_2d channel groups are read and decoded, in both formats."""

from __future__ import annotations

import numpy as np
import pytest

from occflow_data.schema import INPUT_2D_CHANNELS
from occflow_data.dataset import open_dataset, resolve_channels


def test_resolve_channels_takes_names_groups_indices_and_slices():
    assert resolve_channels(None) is None
    assert resolve_channels("occupancy") == list(range(22))
    assert resolve_channels(["speed_t10", 3, slice(96, 98), "road_all"]) == [65, 3, 96, 97, 69]
    assert resolve_channels(["vehicle_occupancy", "vehicle_occupancy_t0"]) == list(range(11))
    with pytest.raises(ValueError, match="unknown input_2d channel"):
        resolve_channels("nope")
    with pytest.raises(ValueError, match="outside"):
        resolve_channels(98)


def test_selected_channels_equal_the_full_decode(dataset_dir, challenge_samples):
    sel = ["speed_t10", "occupancy", "lane_direction_sin"]
    ds = open_dataset(dataset_dir, channels=sel)
    idx = resolve_channels(sel)
    assert ds.channel_names == [INPUT_2D_CHANNELS[i] for i in idx]
    for s, expected in zip(ds, challenge_samples, strict=True):
        x = s["input_2d"]
        assert x.shape == (len(idx), *expected["input_2d"].shape[1:])
        assert x.tobytes() == expected["input_2d"][idx].tobytes()
        np.testing.assert_array_equal(s["gt_vehicles_flow"], expected["gt_vehicles_flow"])
    full = open_dataset(dataset_dir, channels=sel, zero_others=True)[1]["input_2d"]
    want = np.zeros_like(challenge_samples[1]["input_2d"])
    want[idx] = challenge_samples[1]["input_2d"][idx]
    assert full.tobytes() == want.tobytes()
    packed = open_dataset(dataset_dir, channels=sel, zero_others=True).get(1, packed=True)["input_2d"]
    assert packed.dense().tobytes() == want.tobytes()
    packed = open_dataset(dataset_dir, channels=sel).get(1, packed=True)["input_2d"]
    assert packed.dense().tobytes() == challenge_samples[1]["input_2d"][idx].tobytes()


def test_occupancy_only_decodes_no_attribute_group(dataset_dir, monkeypatch):
    """The groups of unselected channels are never parsed: their decoder is not even called."""
    from occflow_data.format import groups as codecs

    seen = []
    real = codecs.group_rows

    def spy(desc, parts, rows, **kw):
        seen.append(desc.rows[0])
        return real(desc, parts, rows, **kw)

    monkeypatch.setattr(codecs, "group_rows", spy)
    open_dataset(dataset_dir, columns=["input_2d"], channels="occupancy")[0]
    assert seen and all(r < 22 for r in seen), seen

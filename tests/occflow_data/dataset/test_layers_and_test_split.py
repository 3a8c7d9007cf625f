"""Install layers (the data toolkit without torch), samples without ground truth, and partial decoding in plain
zarr."""

from __future__ import annotations

import subprocess
import sys

import numpy as np


def test_the_data_toolkit_imports_without_torch():
    code = ("import sys, occflow_data, occflow_data.storage, occflow_data.dataset, occflow_data.raster, "
            "occflow_data.metrics, occflow_data.readers, occflow_data.cli.main, occflow_data.jobs; "
            "print(sorted(m for m in ('torch', 'torchvision', 'timm') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]"


def test_samples_without_ground_truth_store_and_read_no_gt_keys(tmp_path, builders, challenge_samples, fmt):
    import zarr

    from occflow_data.dataset import open_dataset

    no_gt = [{k: v for k, v in s.items() if not k.startswith("gt_")} for s in challenge_samples[:3]]
    root = builders.write_dataset(tmp_path / "ds", fmt, no_gt, per_shard=2)
    ds = open_dataset(root)
    for expected, got in zip(no_gt, ds, strict=True):
        builders.assert_same_sample(expected, got)
    assert not any(m.startswith("gt_") for m in ds.member_names)
    if fmt == "zarr":
        g = zarr.open_group(str(root / "shards" / "t-0.zarr"), mode="r")
        assert sorted(g.array_keys()) == ["channel", "input_2d", "input_3d", "scenario_id", "sdc_pose"]


def test_plain_zarr_decodes_only_the_selected_channel_groups(tmp_path, builders, challenge_samples, monkeypatch):
    import zarr

    from occflow_data.format import groups as codecs

    root = builders.write_dataset(tmp_path / "ds", "zarr", challenge_samples[:2], per_shard=2)
    arr = zarr.open_group(str(root / "shards" / "t-0.zarr"), mode="r")["input_2d"]
    seen = []
    real = codecs.group_rows

    def spy(desc, parts, rows, **kw):
        seen.append(desc.rows[0])
        return real(desc, parts, rows, **kw)

    monkeypatch.setattr(codecs, "group_rows", spy)
    x = arr[1, 11:22]
    assert seen and all(r < 22 for r in seen), seen  # only the occupancy group was decoded
    np.testing.assert_array_equal(x, challenge_samples[1]["input_2d"][11:22])
    seen.clear()
    y = arr[0, 60:62, 5:9]  # speed of two steps, rows 5..8: only those two attribute groups
    assert sorted(set(seen)) == [27, 28], seen
    np.testing.assert_array_equal(y, challenge_samples[0]["input_2d"][60:62, 5:9])

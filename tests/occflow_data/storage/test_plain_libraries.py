"""Shards in their libraries' own terms: plain zarr (fresh interpreter, no occflow import), xarray, webdataset."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from occflow_data.schema import INPUT_2D_CHANNELS


def _run(code: str) -> dict:
    """Run `code` in a fresh interpreter; it prints one JSON object last."""
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_plain_zarr_reads_the_exact_arrays_without_importing_occflow(tmp_path, builders, challenge_samples):
    root = builders.write_dataset(tmp_path / "ds", "zarr", challenge_samples, per_shard=2)
    np.save(tmp_path / "expected_occupancy.npy", challenge_samples[1]["input_2d"][0:22])
    np.save(tmp_path / "expected_flow.npy", challenge_samples[1]["gt_vehicles_flow"])
    got = _run(f"""
        import json, sys
        import numpy as np, zarr
        g = zarr.open_group({str(root / "shards" / "t-0.zarr")!r}, mode="r")
        occ = g["input_2d"][1, 0:22]                  # decodes only the occupancy channel group
        assert "occflow_data.format.zarr_codec" in sys.modules  # loaded by zarr through the entry point, not by us
        assert "occflow_data.raster" not in sys.modules and "cv2" not in sys.modules  # the format alone
        ok_occ = occ.tobytes() == np.load({str(tmp_path / "expected_occupancy.npy")!r}).tobytes()
        ok_flow = g["gt_vehicles_flow"][1].tobytes() == np.load({str(tmp_path / "expected_flow.npy")!r}).tobytes()
        a = g["input_2d"]
        ds = zarr.open_group({str(root)!r}, mode="r")
        print(json.dumps({{"ok_occ": ok_occ, "ok_flow": ok_flow, "shape": list(a.shape),
                          "dims": list(a.metadata.dimension_names), "channels": a.attrs["channels"],
                          "ids": list(g["scenario_id"][:]), "pose": g["sdc_pose"][1].tolist(),
                          "shards": sorted(ds["shards"].group_keys()), "codes": list(g["input_3d"].shape)}}))
    """)
    assert got["ok_occ"] and got["ok_flow"]
    assert got["shape"] == [2, 98, 256, 256] and got["dims"] == ["sample", "channel", "row", "col"]
    assert got["channels"] == list(INPUT_2D_CHANNELS)
    assert got["ids"] == [s["scenario_id"] for s in challenge_samples[:2]]
    assert got["pose"] == challenge_samples[1]["sdc_pose"].tolist()
    assert got["shards"] == ["t-0.zarr", "t-1.zarr", "t-2.zarr"] and got["codes"] == [2, 11, 256, 256]


def test_zarr_voxel_codes_are_the_3d_input(tmp_path, builders, challenge_samples):
    import zarr

    root = builders.write_dataset(tmp_path / "ds", "zarr", challenge_samples[:2], per_shard=2)
    codes = zarr.open_group(str(root / "shards" / "t-0.zarr"), mode="r")["input_3d"][1]
    coords = np.argwhere(codes).astype(np.int32)  # (t, row, col), sorted: SPEC order
    feats = ((codes[tuple(coords.T)][:, None] >> np.arange(6)) & 1).astype(np.float32)
    np.testing.assert_array_equal(coords, challenge_samples[1]["input_3d_coords"])
    np.testing.assert_array_equal(feats, challenge_samples[1]["input_3d_feats"])


def test_a_shard_records_the_identity_of_its_samples_not_the_dataset_documentation(tmp_path, builders,
                                                                                     challenge_samples):
    import zarr

    from occflow_data.storage.shard import SHARD_METADATA_KEYS

    root = builders.write_dataset(tmp_path / "ds", "zarr", challenge_samples[:1], per_shard=1)
    meta = json.loads((root / "metadata.json").read_text())
    group_json = root / "shards" / "t-0.zarr" / "zarr.json"
    attrs = zarr.open_group(str(group_json.parent), mode="r").attrs["occflow_shard"]
    assert attrs["dataset"] == {k: meta[k] for k in SHARD_METADATA_KEYS}  # the same values as metadata.json
    assert attrs["dataset"]["grid"]["name"] == "challenge" and attrs["count"] == 1
    assert "sample_keys" in meta and "manifest_columns" in meta  # the documentation stays in metadata.json
    assert group_json.stat().st_size < 3000, group_json.stat().st_size  # was 11.5 KB with the whole metadata


def test_plain_zarr_writes_with_the_codec_too(tmp_path):
    import zarr

    from occflow_data.format.zarr_codec import OccflowCodec

    a = np.zeros((3, 5, 16, 16), np.float32)
    a[1, 2, 3:7, 4:9] = 1.0
    a[2, 4] = np.linspace(-1, 1, 256, dtype=np.float32).reshape(16, 16)
    z = zarr.create_array(str(tmp_path / "x.zarr"), shape=a.shape, chunks=(1, 5, 16, 16), dtype="float32",
                          serializer=OccflowCodec(), compressors=None, fill_value=0.0)
    z[:] = a
    back = zarr.open_array(str(tmp_path / "x.zarr"), mode="r")
    assert back[:].tobytes() == a.tobytes()
    assert back[2, 4:5].tobytes() == a[2, 4:5].tobytes()


def test_xarray_shows_named_dimensions(tmp_path, builders, challenge_samples):
    xr = pytest.importorskip("xarray")
    root = builders.write_dataset(tmp_path / "ds", "zarr", challenge_samples[:2], per_shard=2)
    ds = xr.open_zarr(str(root / "shards" / "t-0.zarr"), consolidated=False, chunks=None)
    assert ds["input_2d"].dims == ("sample", "channel", "row", "col")
    assert ds["gt_vehicles_flow"].dims == ("sample", "waypoint", "out_row", "out_col", "flow_axis")
    assert list(ds["channel"].values[:2]) == ["vehicle_occupancy_t0", "vehicle_occupancy_t1"]
    speed = ds["input_2d"].sel(channel="speed_t10").isel(sample=1).values
    np.testing.assert_array_equal(speed, challenge_samples[1]["input_2d"][INPUT_2D_CHANNELS.index("speed_t10")])


def test_plain_webdataset_decodes_with_the_exported_handler(tmp_path, builders, challenge_samples):
    root = builders.write_dataset(tmp_path / "ds", "webdataset", challenge_samples, per_shard=2)
    urls = sorted(str(p) for p in (root / "shards").glob("*.tar"))
    got = _run(f"""
        import json, numpy as np, webdataset as wds
        from occflow_data.storage import occflow_decoder
        out = []
        for s in wds.WebDataset({urls!r}, shardshuffle=False).decode(occflow_decoder, pre=[], post=[]):
            out.append({{"key": s["__key__"], "id": s["scenario_id.json"], "pose": s["sdc_pose.npy"].tolist(),
                        "x": [str(s["input_2d.ofb"].dtype), list(s["input_2d.ofb"].shape),
                              float(s["input_2d.ofb"].sum())],
                        "n3d": len(s["input_3d.ofb"]["input_3d_coords"]),
                        "flow": float(np.abs(s["gt_vehicles_flow.ofb"]).sum())}})
        print(json.dumps(out))
    """)
    assert [g["key"] for g in got] == [s["scenario_id"] for s in challenge_samples]  # unique keys: the scenario ids
    for g, s in zip(got, challenge_samples):
        assert g["id"] == s["scenario_id"] and g["pose"] == s["sdc_pose"].tolist()
        assert g["x"][:2] == ["float32", list(s["input_2d"].shape)]
        assert g["x"][2] == pytest.approx(float(s["input_2d"].astype(np.float64).sum()), nan_ok=True, rel=1e-5)
        assert g["n3d"] == len(s["input_3d_coords"])


def test_webdataset_handler_gives_spec_arrays_and_splits_by_worker(tmp_path, builders, challenge_samples):
    wds = pytest.importorskip("webdataset")
    from occflow_data.storage import occflow_decoder, sample_from_webdataset

    root = builders.write_dataset(tmp_path / "ds", "webdataset", challenge_samples, per_shard=2)
    urls = sorted(str(p) for p in (root / "shards").glob("*.tar"))
    ds = wds.WebDataset(urls, shardshuffle=False).decode(occflow_decoder, pre=[], post=[])
    samples = [sample_from_webdataset(s) for s in ds]
    for s, expected in zip(samples, challenge_samples, strict=True):
        builders.assert_same_sample(expected, s)
    # node splitting: each node reads its own shards, together all of them once
    parts = []
    for rank in range(2):
        node = lambda src, rank=rank: (u for i, u in enumerate(src) if i % 2 == rank)  # noqa: E731
        ds = wds.WebDataset(urls, shardshuffle=False, nodesplitter=node).decode(occflow_decoder, pre=[], post=[])
        parts.append([s["__key__"] for s in ds])
    assert sorted(parts[0] + parts[1]) == sorted(s["scenario_id"] for s in challenge_samples)
    assert not set(parts[0]) & set(parts[1])


def test_webdataset_handler_refuses_pickles():
    from occflow_data.storage import occflow_decoder

    with pytest.raises(ValueError, match="no pickles"):
        occflow_decoder(".evil.pyd", b"\x80\x04K\x01.")


def test_open_webdataset_yields_schema_dicts(tmp_path, builders, challenge_samples):
    pytest.importorskip("webdataset")
    from occflow_data.storage import open_webdataset

    root = builders.write_dataset(tmp_path / "ds", "webdataset", challenge_samples[:3], per_shard=2)
    got = list(open_webdataset(sorted(str(p) for p in (root / "shards").glob("*.tar"))))
    for s, expected in zip(got, challenge_samples[:3], strict=True):
        assert s.pop("__key__") == expected["scenario_id"]  # (webdataset's map keeps the key)
        builders.assert_same_sample(expected, s)


def _run_measured(code: str) -> dict:
    """Run `code` in a fresh interpreter; its last stdout line is a JSON object, to which this adds "rss_mb", the
    child's peak resident memory, and "start_mb", its peak after the imports the code's first line makes."""
    wrapped = textwrap.dedent(code)
    first, _, rest = wrapped.partition("\n")
    probe = ("import resource as _r, json as _j\n" + first + "\n_start = _r.getrusage(_r.RUSAGE_SELF).ru_maxrss\n"
             + rest + "\nprint(_j.dumps({**_out, 'rss_mb': _r.getrusage(_r.RUSAGE_SELF).ru_maxrss / 1024, "
             "'start_mb': _start / 1024}))\n")
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_gz_member_is_refused_without_being_inflated(tmp_path):
    """The documented pipeline runs without webdataset's gunzip pre-handler: a .gz member that would inflate to
    256 MiB is refused as a BlobError, the process never holding it (the default pre-handlers inflate it first)."""
    from occflow_testing.hostile import gz_member_tar

    tar = gz_member_tar(tmp_path / "gz.tar", inflated=256 << 20)
    assert tar.stat().st_size < 2 << 20
    got = _run_measured(f"""
        import webdataset as wds; from occflow_data.storage import occflow_decoder, open_webdataset
        from occflow_data.format.blob import BlobError
        _out = {{}}
        try:
            list(wds.WebDataset([{str(tar)!r}], shardshuffle=False).decode(occflow_decoder, pre=[], post=[]))
        except wds.autodecode.DecodingError as e:
            _out["decode"] = [type(e.__cause__).__name__, isinstance(e.__cause__, BlobError), str(e.__cause__)]
        try:
            list(open_webdataset([{str(tar)!r}]))
        except BlobError as e:
            _out["open"] = [type(e).__name__, str(e)]
    """)
    assert got["decode"][:2] == ["BlobError", True] and ".gz" in got["decode"][2], got
    assert got["open"][0] == "BlobError" and "refusing to read it" in got["open"][1], got
    assert got["rss_mb"] - got["start_mb"] < 64, got  # (gunzipped: 256 MiB more)


def test_the_old_decode_call_with_the_gunzip_pre_handler_is_refused(tmp_path, builders, challenge_samples):
    root = builders.write_dataset(tmp_path / "ds", "webdataset", challenge_samples[:1], per_shard=1)
    urls = sorted(str(p) for p in (root / "shards").glob("*.tar"))
    got = _run(f"""
        import json, webdataset as wds
        from occflow_data.storage import occflow_decoder
        try:
            next(iter(wds.WebDataset({urls!r}, shardshuffle=False).decode(occflow_decoder)))
        except wds.autodecode.DecodingError as e:
            print(json.dumps([type(e.__cause__).__name__, str(e.__cause__)]))
    """)
    assert got[0] == "RuntimeError" and "pre=[], post=[]" in got[1], got


def test_open_webdataset_refuses_a_compressed_tar_at_its_first_block(tmp_path):
    """tarfile opens a gzip-compressed '.tar' transparently and reads each member whole: a 1 MB file holding a
    member of 256 MiB of zeros. open_webdataset reads plain tars only."""
    from occflow_testing.hostile import big_member_tar

    tar = big_member_tar(tmp_path / "gzipped.tar", inflated=256 << 20)
    assert tar.stat().st_size < 2 << 20
    got = _run_measured(f"""
        from occflow_data.storage import open_webdataset; from occflow_data.format.blob import ShardBlobError
        _out = {{}}
        try:
            list(open_webdataset([{str(tar)!r}]))
        except ShardBlobError as e:
            _out["error"] = str(e)
    """)
    assert "not a plain (ustar, uncompressed) tar" in got["error"], got
    assert got["rss_mb"] - got["start_mb"] < 64, got


def test_open_webdataset_checks_shapes_against_the_dataset_metadata(tmp_path, builders, challenge_samples):
    from occflow_data.storage import open_webdataset
    from occflow_data.format.blob import ShardBlobError
    from occflow_data.format.arrays import encode_raster

    from occflow_testing.hostile import rewrite_dataset

    root = builders.write_dataset(tmp_path / "ds", "webdataset", challenge_samples[:1], per_shard=1)
    urls = sorted(str(p) for p in (root / "shards").glob("*.tar"))
    # a paper-grid input_2d in a challenge-grid dataset: inside the schema's envelope, not this dataset's shape
    wrong = encode_raster(np.zeros((98, 768, 768), np.float32), channel_axis=0)
    rewrite_dataset(root, {(0, "input_2d.ofb"): wrong})
    assert next(iter(open_webdataset(urls)))["input_2d"].shape == (98, 768, 768)
    with pytest.raises(ShardBlobError, match=r"expected \[98, 256, 256\]"):
        next(iter(open_webdataset(urls, metadata=root)))

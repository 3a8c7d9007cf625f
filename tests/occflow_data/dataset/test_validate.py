import json

import pytest

from occflow_data.dataset import read_manifest, validate_dataset, write_manifest


def _flip(path, offset):
    raw = bytearray(path.read_bytes())
    raw[offset] ^= 0x10
    path.write_bytes(bytes(raw))


def test_clean_dataset_passes(dataset_dir):
    r = validate_dataset(dataset_dir)
    assert r.ok, r.summary()
    assert (r.num_samples, r.num_shards, r.samples_checked) == (5, 3, 5)


@pytest.mark.parametrize("where", ["first", "member", "last_sample_end", "middle", "end"])
def test_one_flipped_byte_anywhere_is_caught(dataset_dir, fmt, where):
    rows = read_manifest(dataset_dir).to_pylist()
    r = rows[1]  # shard t-0, sample 1
    # the tar, or zarr's input_2d chunk file of sample 1; after a sample's last member: the tar's padding, or the
    # index of the zarr shard file that holds that member (a ground-truth array: input_2d has no index)
    k = -1 if where == "last_sample_end" else 2
    target = dataset_dir / r["member_files"][k]
    size = target.stat().st_size
    offset = {
        "first": 0,  # tar: the first header's name; zarr: the start of sample 1's input_2d blob
        "member": r["member_offsets"][2] + r["member_sizes"][2] // 2,  # inside sample 1's input_2d
        "last_sample_end": r["member_offsets"][k] + r["member_sizes"][k],  # tar padding / zarr shard index
        "middle": size // 2,
        "end": size - 1,  # tar end-of-archive block; zarr: the last byte of sample 1's input_2d blob
    }[where]
    _flip(target, offset)
    report = validate_dataset(dataset_dir)
    assert not report.ok
    assert all(f.shard == r["shard"] for f in report.faults), report.summary()
    assert any("CRC-32C" in f.reason for f in report.faults)
    if where == "member":
        assert any(f.sample == 1 and "input_2d" in f.reason for f in report.faults), report.summary()


@pytest.mark.parametrize("name", ["zarr.json", "input_2d/zarr.json", "input_2d/c/0/0/0/0", "scenario_id/c/0"])
def test_flipped_byte_in_zarr_metadata_and_index_is_caught(tmp_path, builders, challenge_samples, name):
    root = builders.write_dataset(tmp_path / "ds", "zarr", challenge_samples[:2], per_shard=2)
    target = root / "shards" / "t-0.zarr" / name
    _flip(target, target.stat().st_size // 2)
    report = validate_dataset(root)
    assert not report.ok and any(name in f.reason for f in report.faults), report.summary()


def test_manifest_disagreements_are_faults(dataset_dir):
    table = read_manifest(dataset_dir)
    rows = table.to_pylist()
    write_manifest(dataset_dir, rows + [dict(rows[0])])  # duplicate row
    report = validate_dataset(dataset_dir)
    assert any("more than once" in f.reason for f in report.faults)
    assert any("appears 2 times" in f.reason for f in report.faults)

    write_manifest(dataset_dir, rows[:4])  # a sample dropped from the manifest
    report = validate_dataset(dataset_dir)
    shard = rows[4]["shard"]
    assert any(f.shard == shard and "not in the manifest" in f.reason for f in report.faults), report.summary()
    assert any("counts samples=5" in f.reason for f in report.faults)


def test_missing_and_unlisted_shards(dataset_dir, fmt):
    import shutil

    rows = read_manifest(dataset_dir).to_pylist()
    shard = dataset_dir / rows[0]["shard"]
    moved = shard.with_name("zz-extra" + shard.suffix)
    shutil.move(shard, moved)
    report = validate_dataset(dataset_dir)
    assert any(f.shard == rows[0]["shard"] and "missing" in f.reason for f in report.faults)
    assert any(f.shard == f"shards/{moved.name}" and "not in the manifest" in f.reason for f in report.faults)
    (dataset_dir / "shards" / ".t-9.tar.tmp-1-abc").write_bytes(b"partial")
    assert any("leftover temporary" in w for w in validate_dataset(dataset_dir).warnings)


def test_schema_faults(dataset_dir):
    meta = json.loads((dataset_dir / "metadata.json").read_text())
    meta["grid"]["margin"] = 3  # the "challenge" preset with other numbers: refused as such
    (dataset_dir / "metadata.json").write_text(json.dumps(meta))
    assert any("the preset has 1 and 0" in f.reason for f in validate_dataset(dataset_dir).faults)
    meta["grid"]["name"] = "challenge-margin-3"  # a grid of its own: samples no longer have its shape
    (dataset_dir / "metadata.json").write_text(json.dumps(meta))
    report = validate_dataset(dataset_dir)
    # every sample's input_2d is refused before decoding: not the shape the recorded grid implies
    assert len([f for f in report.faults if "input_2d" in f.reason and "expected [98, 262, 262]" in f.reason]) == 5
    assert any(f.reason.startswith("file metadata.json ") for f in report.faults)  # and checksums.json saw it
    meta["schema_version"] = 0
    (dataset_dir / "metadata.json").write_text(json.dumps(meta))
    assert "schema version 0" in validate_dataset(dataset_dir).summary()


def test_validate_of_a_crafted_dataset_reports_faults_in_bounded_memory(tmp_path):
    """A dataset whose input_2d masks repeat a plane ~18,000 times each (the decoded arrays unchanged, manifest and
    checksums consistent): an unchecked validate gathered every repeat (GBs at the paper grid) and reported
    "0 faults". validate now reports a fault per sample and inspect fails, exit 1, within a small RSS."""
    import subprocess
    import sys

    from occflow_testing.hostile import trusted_planes_dataset

    root = trusted_planes_dataset(tmp_path / "crafted", n=2, header_bytes=400_000)
    shard = sorted((root / "shards").glob("*.tar"))[0]
    code = ("import json, resource, sys\nfrom occflow_data.cli.main import cli\n"
            "start = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\nrcs = []\n"
            f"for args in (['validate', {str(root)!r}], ['inspect', {str(root)!r}, '--stats'],"
            f" ['inspect', 'shard', {str(shard)!r}]):\n"
            "    try:\n        cli.main(args=args)\n    except SystemExit as e:\n        rcs.append(e.code)\n"
            "print(json.dumps({'rcs': rcs, 'rss_mb': (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - start)"
            " / 1024}))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["rcs"] == [1, 1, 1], (proc.stdout, proc.stderr)
    assert (proc.stdout + proc.stderr).count("repeat") >= 4, proc.stdout + proc.stderr  # validate: 2, inspect: 1 each
    assert got["rss_mb"] < 200, got

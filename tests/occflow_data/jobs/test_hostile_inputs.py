"""rasterize_dataset against hostile and broken inputs: a bad first record, crafted tf.Examples added to a dataset,
duplicate scenario ids (within and across files, any number of workers), changed inputs, jobs that yield nothing,
and a user's files beside the outputs."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import pytest

from occflow_data.errors import DuplicateScenarioError
from occflow_data.readers.protos import example_pb2
from occflow_data.readers.scenario_proto import scenario_to_proto
from occflow_data.readers.tfrecord import TFRecordWriter, iter_records
from occflow_data.dataset import read_dataset_metadata, read_manifest, validate_dataset
from occflow_data.synth import generate_scenarios, write_example_tfrecord, write_scenario_tfrecord
from occflow_data.jobs import EmptyDatasetError, JobConfigError, RasterizeJobConfig, rasterize_dataset
from occflow_data.jobs.inputs import task_name


def run(inputs, out: Path, **kw):
    kw = {"format": "webdataset", "grid": "challenge", **kw}
    return rasterize_dataset(
        RasterizeJobConfig(inputs=tuple(str(p) for p in inputs), out=str(out), progress=False, **kw)
    )


def rejects(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "rejects.jsonl").read_text().splitlines()]


def manifest_keys(out: Path) -> list[tuple[str, str, int]]:
    return [(r["scenario_id"], Path(r["source_file"]).name, r["source_record"]) for r in read_manifest(out).to_pylist()]


def _write(path: Path, payloads: list[bytes]) -> Path:
    with TFRecordWriter(path) as w:
        for p in payloads:
            w.write(p)
    return path


def _renamed(scenes, *ids):
    return [dataclasses.replace(s, scenario_id=i) for s, i in zip(scenes, ids)]


def test_a_bad_first_record_loses_nothing_else(tmp_path: Path):
    path = tmp_path / "first-bad.tfrecord"
    write_scenario_tfrecord(path, generate_scenarios(3, seed=41))
    first = next(iter_records(path))
    raw = bytearray(path.read_bytes())
    raw[12 + len(first.data) // 2] ^= 0x40  # record 0's data fails its checksum
    path.write_bytes(bytes(raw))
    out = tmp_path / "ds"
    res = run([path], out)
    assert (res.num_samples, res.num_rejects) == (2, 1)
    assert [(f, r) for _, f, r in manifest_keys(out)] == [(path.name, 1), (path.name, 2)]
    (rej,) = rejects(out)
    assert (rej["record"], rej["offset"], rej["error"]) == (0, 0, "CorruptRecordError")
    assert validate_dataset(out).ok


def _crafted_examples(example_file: Path) -> list[bytes]:
    """Record 0: every state list empty; 1: NaN where the valid flags belong; 2: every roadgraph sample invalid
    (a scene without a map, fine); 3: the real record."""
    real = next(iter_records(example_file)).data
    out = []
    for case in range(3):
        ex = example_pb2.Example.FromString(real)
        feats = ex.features.feature
        if case == 0:
            for key in [k for k in feats if k.startswith("state/")]:
                del getattr(feats[key], feats[key].WhichOneof("kind")).value[:]
        elif case == 1:
            n = len(feats["state/current/valid"].int64_list.value)
            feats["state/current/valid"].ClearField("int64_list")
            feats["state/current/valid"].float_list.value.extend([float("nan")] * n)
        else:
            v = feats["roadgraph_samples/valid"].int64_list.value
            v[:] = [0] * len(v)
            ex.features.feature["scenario/id"].bytes_list.value[0] = b"no-map"
        out.append(ex.SerializeToString())
    return out + [real]


def test_crafted_tf_examples_added_to_a_dataset_are_rejected_and_the_job_finishes(example_file: Path, tmp_path: Path):
    good = tmp_path / "a-good.tfrecord"
    write_scenario_tfrecord(good, generate_scenarios(2, seed=42))
    out = tmp_path / "ds"
    run([good], out)
    crafted = _write(tmp_path / "b-crafted.tfrecord", _crafted_examples(example_file))
    res = run([good, crafted], out)
    assert (res.tasks_run, res.tasks_skipped, res.num_samples, res.num_rejects) == (1, 1, 4, 2)
    assert (out / "manifest.parquet").is_file() and read_dataset_metadata(out)["counts"]["samples"] == 4
    assert validate_dataset(out).ok
    got = [(r["record"], r["error"]) for r in rejects(out)]
    assert got == [(0, "ScenarioValidationError"), (1, "RecordFormatError")]
    reasons = [r["reason"] for r in rejects(out)]
    assert "no agents" in reasons[0] and "'state/current/valid' is a float_list, expected a int64_list" in reasons[1]
    assert [k for k in manifest_keys(out) if k[1] == crafted.name] == [
        ("no-map", crafted.name, 2), ("a3bb37c25ce56418", crafted.name, 3)]


# --------------------------------------------------------------------------------------------------------------------
# Duplicate scenario ids


@pytest.fixture(scope="module")
def duplicate_inputs(tmp_path_factory) -> list[Path]:
    """a: x, y, x (a repeat within the file); b: z, y; c: w, z. Kept: a's x and y, b's z, c's w."""
    d = tmp_path_factory.mktemp("dups")
    scenes = generate_scenarios(8, seed=43)
    files = []
    for name, ids, part in (("a", ("x", "y", "x"), scenes[0:3]), ("b", ("z", "y"), scenes[3:5]),
                            ("c", ("w", "z"), scenes[5:7])):
        files.append(d / f"{name}.tfrecord")
        write_scenario_tfrecord(files[-1], _renamed(part, *ids))
    return files


@pytest.mark.parametrize("workers", [1, 2])
def test_duplicate_ids_keep_the_first_in_input_order(duplicate_inputs, tmp_path: Path, workers: int, dataset_digest):
    a, b, c = duplicate_inputs
    out = tmp_path / "ds"
    res = run([c, b, a], out, workers=workers)  # the order given does not matter: inputs are sorted by path
    assert (res.num_samples, res.num_rejects) == (4, 3)
    assert manifest_keys(out) == [("x", "a.tfrecord", 0), ("y", "a.tfrecord", 1), ("z", "b.tfrecord", 0),
                                  ("w", "c.tfrecord", 0)]
    dups = [(Path(r["path"]).name, r["record"], r["scenario_id"], r["reason"]) for r in rejects(out)]
    assert [d[:3] for d in dups] == [("a.tfrecord", 2, "x"), ("b.tfrecord", 1, "y"), ("c.tfrecord", 1, "z")]
    assert "the first, kept, is record 0 of this file" in dups[0][3]
    assert f"the first, kept, is {a.resolve()}, record 1 (an earlier input file)" in dups[1][3]
    assert f"the first, kept, is {b.resolve()}, record 0 (an earlier input file)" in dups[2][3]
    assert all(r["error"] == DuplicateScenarioError.__name__ for r in rejects(out))
    assert validate_dataset(out).ok
    again = run([a, b, c], out, workers=workers)
    assert (again.tasks_run, again.num_samples) == (0, 4)
    if workers == 2:
        run([a, b, c], tmp_path / "inline", workers=1)
        assert dataset_digest(out) == dataset_digest(tmp_path / "inline")


def test_an_earlier_file_added_later_takes_the_id_over(duplicate_inputs, tmp_path: Path, dataset_digest):
    a, b, c = duplicate_inputs
    out = tmp_path / "ds"
    run([b, c], out)
    assert ("y", "b.tfrecord", 1) in manifest_keys(out)
    res = run([a, b, c], out)
    assert res.num_samples == 4 and ("y", "b.tfrecord", 1) not in manifest_keys(out)
    run([a, b, c], tmp_path / "fresh")
    assert dataset_digest(out) == dataset_digest(tmp_path / "fresh")


def test_strict_stops_at_a_duplicate(duplicate_inputs, tmp_path: Path):
    with pytest.raises(DuplicateScenarioError, match="scenario x is given again: the first, kept, is record 0"):
        run(duplicate_inputs[:1], tmp_path / "ds", strict=True)


# --------------------------------------------------------------------------------------------------------------------
# Changed inputs, empty jobs, a user's files


def test_a_changed_input_is_redone(tmp_path: Path):
    path = tmp_path / "in.tfrecord"
    write_scenario_tfrecord(path, _renamed(generate_scenarios(2, seed=44), "old-0", "old-1"))
    out = tmp_path / "ds"
    run([path], out)
    write_scenario_tfrecord(path, _renamed(generate_scenarios(3, seed=45), "new-0", "new-1", "new-2"))
    res = run([path], out)
    assert (res.tasks_run, res.tasks_skipped, res.num_samples) == (1, 0, 3)
    assert [k[0] for k in manifest_keys(out)] == ["new-0", "new-1", "new-2"]
    record = json.loads((out / "_parts" / f"{task_name(path)}.json").read_text())
    assert record["fingerprint"]["size"] == path.stat().st_size
    assert record["fingerprint"]["mtime_ns"] == path.stat().st_mtime_ns


def test_a_changed_input_with_the_same_size_and_mtime_is_redone(tmp_path: Path):
    path = tmp_path / "in.tfrecord"
    scenes = generate_scenarios(2, seed=46)
    write_scenario_tfrecord(path, _renamed(scenes, "id-aaaa", "id-bbbb"))
    out = tmp_path / "ds"
    run([path], out)
    st = path.stat()
    write_scenario_tfrecord(path, _renamed(scenes, "id-aaaa", "id-cccc"))  # same bytes but for one id
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert path.stat().st_size == st.st_size
    res = run([path], out)
    assert res.tasks_run == 1 and [k[0] for k in manifest_keys(out)] == ["id-aaaa", "id-cccc"]


def test_a_job_without_any_sample_fails_and_writes_no_dataset(tmp_path: Path):
    junk = _write(tmp_path / "junk.tfrecord", [b"\x08\x01 not a scene", b"\x10\x02 nor this"])
    scenes = generate_scenarios(1, seed=47)
    no_sdc = tmp_path / "no-sdc.tfrecord"
    write_example_tfrecord(no_sdc, [dataclasses.replace(scenes[0], sdc_index=-1)])
    out = tmp_path / "ds"
    with pytest.raises(EmptyDatasetError, match=r"no sample: the 2 input file\(s\) gave 3 rejected record\(s\)"):
        run([junk, no_sdc], out)
    assert not (out / "manifest.parquet").exists() and not (out / "metadata.json").exists()
    assert len(rejects(out)) == 3
    assert not validate_dataset(out).ok
    with pytest.raises(EmptyDatasetError):  # a rerun says the same
        run([junk, no_sdc], out)


def test_a_users_files_beside_the_outputs_survive_a_redone_task(tmp_path: Path):
    path = tmp_path / "in.tfrecord"
    write_scenario_tfrecord(path, generate_scenarios(2, seed=48))
    out = tmp_path / "ds"
    run([path], out, samples_per_shard=1)
    name = task_name(path)
    mine = [out / "shards" / f"{name}-00000.tar.bak", out / "shards" / "notes.txt", out / "shards" / f"{name}.txt",
            out / "_parts" / f"{name}.parquet.orig", out / "shards" / f"{name}-00000.tar.tmp-keep",
            out / "shards" / f".{name}-00000.tar.tmp-mine", out / "_parts" / f".{name}.json.old-mine",
            out / ".manifest.parquet.tmp-keep", out / ".metadata.json.tmp-1-notes"]
    for p in mine:
        p.write_text("a user's file")
    write_scenario_tfrecord(path, generate_scenarios(1, seed=49))  # a changed input: its task is redone
    res = run([path], out, samples_per_shard=1)
    assert (res.tasks_run, res.num_samples) == (1, 1)
    assert all(p.read_text() == "a user's file" for p in mine)
    assert not (out / "shards" / f"{name}-00001.tar").exists()  # the task's own old shard is gone


def test_a_path_as_scenario_id_is_a_plain_id(tmp_path: Path):
    path = tmp_path / "in.tfrecord"
    write_scenario_tfrecord(path, _renamed(generate_scenarios(1, seed=50), "../../escape"))
    out = tmp_path / "ds"
    run([path], out)
    assert [k[0] for k in manifest_keys(out)] == ["../../escape"]
    assert validate_dataset(out).ok
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "in.tfrecord"]


def test_control_characters_in_an_id_are_rejected(tmp_path: Path):
    path = tmp_path / "in.tfrecord"
    scenes = _renamed(generate_scenarios(2, seed=51), "ok", "bad\nid")
    _write(path, [scenario_to_proto(s).SerializeToString() for s in scenes])
    out = tmp_path / "ds"
    res = run([path], out)
    assert (res.num_samples, res.num_rejects) == (1, 1)
    assert "holds the control or unassigned character '\\n'" in rejects(out)[0]["reason"]


def _edit_resolved_config(out: Path, **changes) -> None:
    path = out / "resolved_config.json"
    doc = json.loads(path.read_text())
    doc["config"].update(changes)
    path.write_text(json.dumps(doc))


def test_an_edited_job_record_cannot_mix_settings_in_one_dataset(tmp_path: Path):
    a, b = tmp_path / "a.tfrecord", tmp_path / "b.tfrecord"
    write_scenario_tfrecord(a, generate_scenarios(1, seed=52))
    write_scenario_tfrecord(b, _renamed(generate_scenarios(1, seed=53), "other"))
    out = tmp_path / "ds"
    run([a], out, grid="paper")
    before = sorted(p.name for p in (out / "shards").iterdir())
    _edit_resolved_config(out, grid="challenge")  # resolved_config.json now claims what the shards are not
    with pytest.raises(JobConfigError, match=rf"{out / '_parts' / task_name(a)}\.json: the task of .*a\.tfrecord was "
                       r"rasterized with other settings \(grid: 'paper' there, 'challenge' now\)"):
        run([a, b], out, grid="challenge")
    assert sorted(p.name for p in (out / "shards").iterdir()) == before  # b's task never started
    assert read_dataset_metadata(out)["grid"]["name"] == "paper"


def test_a_task_record_without_settings_is_redone(tmp_path: Path):
    """Records of an older version hold no settings: their tasks are redone with this run's, never trusted."""
    a = tmp_path / "a.tfrecord"
    write_scenario_tfrecord(a, generate_scenarios(1, seed=54))
    out = tmp_path / "ds"
    run([a], out)
    record_path = out / "_parts" / f"{task_name(a)}.json"
    record = json.loads(record_path.read_text())
    assert record["settings"]["grid"] == "challenge"
    del record["settings"]
    record_path.write_text(json.dumps(record))
    assert run([a], out).tasks_run == 1
    assert json.loads(record_path.read_text())["settings"]["grid"] == "challenge"


@pytest.mark.parametrize("content, reason", [
    ("[" * 100_000 + "]" * 100_000, "JSON nested too deeply"),
    ('{"config": 5}', "it holds no job config object"),
    ("[1, 2]", "it holds no job config object"),
    ('{"config": {"inputs": ["x"], "out": "y", "workers": "2"}}', 'job config workers: "2" is not an integer'),
    ("\xff not text", "cannot read the job record"),
])
def test_a_damaged_job_record_is_one_line_exit_1(tmp_path: Path, content: str, reason: str):
    from click.testing import CliRunner

    from occflow_data.cli.main import cli

    a, b = tmp_path / "a.tfrecord", tmp_path / "b.tfrecord"
    write_scenario_tfrecord(a, generate_scenarios(1, seed=55))
    write_scenario_tfrecord(b, _renamed(generate_scenarios(1, seed=56), "other"))
    out = tmp_path / "ds"
    run([a], out)
    (out / "resolved_config.json").write_bytes(content.encode("latin-1"))
    res = CliRunner().invoke(cli, ["-q", "rasterize", str(a), str(b), "--out", str(out), "--grid", "challenge",
                                   "--format", "webdataset"])
    assert res.exit_code == 1, res.output
    (line,) = [x for x in res.output.splitlines() if x.startswith("Error: ")]
    assert f"{out / 'resolved_config.json'} is unreadable" in line and reason in line, line


LONG_IDS = ["a" * 100, "b" * 256, "é" * 256, "c" * 87, "x-" * 50, "637f20cafde22ff8"]


@pytest.mark.parametrize("fmt", ["webdataset", "zarr"])
def test_ids_as_long_as_allowed_are_stored_in_both_formats(tmp_path: Path, fmt: str):
    """Ids up to the 256 characters the readers accept: a tar key that would not fit a tar name (100 bytes, with the
    longest member name, all ground-truth classes) is shortened to a safe name; zarr stores ids in an array."""
    import tarfile

    from occflow_data.jobs.config import raster_config_from_dict
    from occflow_data.dataset import open_dataset

    path = tmp_path / "in.tfrecord"
    write_scenario_tfrecord(path, _renamed(generate_scenarios(len(LONG_IDS), seed=57), *LONG_IDS))
    out = tmp_path / "ds"
    raster = raster_config_from_dict({"gt_classes": ["vehicles", "pedestrians", "cyclists"]})
    res = run([path], out, format=fmt, raster=raster, samples_per_shard=4)
    assert (res.num_samples, res.num_rejects) == (len(LONG_IDS), 0)
    assert [k[0] for k in manifest_keys(out)] == LONG_IDS
    assert [s["scenario_id"] for s in open_dataset(out, columns=["scenario_id"])] == LONG_IDS
    assert validate_dataset(out).ok
    if fmt == "webdataset":
        import webdataset as wds

        names = [n for t in sorted((out / "shards").glob("*.tar")) for n in tarfile.open(t).getnames()]
        assert max(len(n.encode()) for n in names) <= 100
        keys = list(dict.fromkeys(n.split(".")[0] for n in names))
        assert keys[-1] == "637f20cafde22ff8" and len(set(keys)) == len(LONG_IDS)  # WOMD's ids stay the keys
        urls = sorted(str(t) for t in (out / "shards").glob("*.tar"))
        got = [json.loads(s["scenario_id.json"]) for s in wds.WebDataset(urls, shardshuffle=False)]
        assert got == LONG_IDS  # webdataset groups each sample's members by the shortened key

"""hope-predict on the leaderboard's own data: test-split records (the real ones cut to the test layouts, both
formats) rasterized by the job, predicted with a tiny model, written as the upload archive."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from click.testing import CliRunner

from hope_model import create_model
from hope_model.checkpoint import save_checkpoint
from hope_model.cli import predict_main
from occflow_data.cli.main import cli as occflow_cli
from occflow_data.metrics.submission import archive_members, read_submission
from occflow_data.readers.protos import occupancy_flow_submission_pb2 as pb
from occflow_data.dataset import read_manifest
from occflow_data.synth import write_test_split_tfrecord
from occflow_data.jobs import RasterizeJobConfig, rasterize_dataset

METHOD = ["--account-name", "me@example.com", "--authors", "A. Author, B. Author", "--affiliation", "Lab",
          "--method-link", "https://example.com/hope", "--method-name", "hope-test"]


def _rasterize(inputs, out: Path) -> Path:
    rasterize_dataset(RasterizeJobConfig(inputs=tuple(map(str, inputs)), out=str(out), format="webdataset",
                                         grid="challenge", samples_per_shard=2, progress=False))
    return out


@pytest.fixture(scope="module")
def setup(scenario_file, example_file, tmp_path_factory):
    """(root, test-split dataset, full dataset of the same records, checkpoint, scenario ids)."""
    root = tmp_path_factory.mktemp("leaderboard")
    raw = root / "raw"
    raw.mkdir()
    full_files = [scenario_file, example_file]
    test_files = [raw / "testing.tfrecord-00000-of-00002", raw / "testing_tfexample.tfrecord-00001-of-00002"]
    for src, dst in zip(full_files, test_files):
        write_test_split_tfrecord(src, dst)
    test_ds, full_ds = _rasterize(test_files, root / "test_ds"), _rasterize(full_files, root / "full_ds")
    torch.manual_seed(0)
    args = dict(variant="swin", preset="tiny", grid="challenge")
    ckpt = save_checkpoint(root / "tiny.pt", {"model": create_model(**args).state_dict(), "model_args": args})
    ids = [str(s) for s in read_manifest(test_ds).column("scenario_id").to_pylist()]
    assert sorted(ids) == ["637f20cafde22ff8", "a3bb37c25ce56418"]
    return root, test_ds, full_ds, ckpt, ids


def _predict(*args: str):
    return CliRunner().invoke(predict_main, ["--device", "cpu", "--quiet", *args])


def test_leaderboard_submission_from_test_split_records(setup):
    root, test_ds, full_ds, ckpt, ids = setup
    listed = root / "testing_scenario_ids.txt"
    listed.write_text("\n".join(["", f"  {ids[1]}", "", ids[0] + "\t", ""]))
    out = root / "sub"
    out.mkdir()
    stale = out / "occupancy_flow_submission.binproto-00000-of-00007"
    stale.write_bytes(b"an earlier run")
    res = _predict("--checkpoint", str(ckpt), "--shards", str(test_ds), "--out", str(out), "--scenario-ids",
                   str(listed), "--num-shards", "3", "--render", str(root / "pics"), "--render-limit", "1", *METHOD)
    assert res.exit_code == 0, res.output
    archive = out / "submission.tar.gz"
    size = archive.stat().st_size
    lines = res.output.strip().splitlines()
    assert lines[0] == (f"upload archive: {archive} ({size / 1e6:.2f} MB, {size} bytes), 2 scenarios in 3 files "
                        f"(occupancy_flow_submission.binproto-00000-of-00003 ... "
                        f"occupancy_flow_submission.binproto-00002-of-00003) in {out}")
    assert lines[1].startswith("method: 'hope-test' by A. Author, B. Author (Lab), account me@example.com, ")
    # nothing missing, nothing partial; the earlier run's file replaced, and said so
    assert lines[2:] == ["replaced 1 submission file(s) of an earlier run: "
                         "occupancy_flow_submission.binproto-00000-of-00007"]
    assert not stale.exists()  # the directory holds this submission only
    files = sorted(out.glob("occupancy_flow_submission.binproto-*"))
    assert [f.name for f in files] == [f"occupancy_flow_submission.binproto-{k:05d}-of-00003" for k in range(3)]
    assert archive_members(archive) == {f.name: f.read_bytes() for f in files}
    # Every listed id exactly once, with the method description in every file.
    sub = read_submission(files, scenario_ids=ids)
    assert sorted(sub) == sorted(ids)
    per_file = [[s.scenario_id for s in pb.ChallengeSubmission.FromString(f.read_bytes()).scenario_predictions]
                for f in files]
    assert sorted(sum(per_file, [])) == sorted(ids)
    msg = pb.ChallengeSubmission.FromString(files[0].read_bytes())
    assert (msg.account_name, list(msg.authors), msg.affiliation, msg.method_link) == (
        "me@example.com", ["A. Author", "B. Author"], "Lab", "https://example.com/hope")
    assert not msg.uses_lidar_data and not msg.uses_camera_data and msg.num_model_parameters.endswith("M")
    # Pictures without truth (the test split has none).
    assert len(list((root / "pics").glob("*_wp*.png"))) == 8 and len(list((root / "pics").glob("*.gif"))) == 1
    assert len(list((root / "pics").glob("*_overlay.png"))) == 1  # the filmstrip, over the scene's inputs

    # The same model on the full records writes the same bytes: the test split's inputs are the full ones.
    full_out = root / "sub_full"
    res = _predict("--checkpoint", str(ckpt), "--shards", str(full_ds), "--out", str(full_out), "--scenario-ids",
                   str(listed), "--num-shards", "3", *METHOD)
    assert res.exit_code == 0, res.output
    full = read_submission(full_out)
    for sid in ids:
        assert sub.encoded(sid).payloads == full.encoded(sid).payloads, sid
    # ... so the test-split submission can be scored against the full records' ground truth.
    ev = CliRunner().invoke(occflow_cli, ["evaluate", "--shards", str(full_ds), "--predictions", str(out), "--json"])
    assert ev.exit_code == 0, ev.output


def test_a_listed_id_missing_from_the_shards_stops_the_run(setup):
    root, test_ds, _, ckpt, ids = setup
    listed = root / "more_ids.txt"
    listed.write_text("\n".join([ids[0], "0000000000000001", ids[1], "00000000000000aa", "00000000000000bb"]) + "\n")
    out = root / "sub_missing"
    res = _predict("--checkpoint", str(ckpt), "--shards", str(test_ds), "--out", str(out), "--scenario-ids",
                   str(listed), *METHOD)
    assert res.exit_code == 1
    (line,) = res.output.strip().splitlines()
    assert line == (f"Error: {listed}: 3 of the 5 listed scenario ids are not in the dataset {test_ds} (first: "
                    "0000000000000001, 00000000000000aa, 00000000000000bb); rasterize the files that hold them, or "
                    "pass --allow-missing-ids for a partial submission")
    assert not out.exists()  # stopped before anything ran or was written

    res = _predict("--checkpoint", str(ckpt), "--shards", str(test_ds), "--out", str(out), "--scenario-ids",
                   str(listed), "--allow-missing-ids", "--archive", str(root / "partial.tar.gz"), *METHOD)
    assert res.exit_code == 0, res.output
    assert res.output.strip().splitlines()[-1] == (
        "PARTIAL: 3 listed scenario ids are not in the dataset and were not predicted (first: 0000000000000001, "
        "00000000000000aa, 00000000000000bb)")
    members = archive_members(root / "partial.tar.gz")
    assert sorted(read_submission(out)) == sorted([ids[0], ids[1]]) and len(members) == 2  # one per dataset shard


def test_leaderboard_runs_need_the_method_fields_and_a_clean_id_list(setup):
    root, test_ds, _, ckpt, ids = setup
    listed = root / "ids.txt"
    listed.write_text(ids[0] + "\n")
    base = ["--checkpoint", str(ckpt), "--shards", str(test_ds), "--out", str(root / "never"), "--scenario-ids",
            str(listed)]
    res = _predict(*base, "--account-name", "me")
    assert res.exit_code == 2
    assert ("a leaderboard submission (--scenario-ids) needs --authors, --affiliation, --method-link, "
            "--account-name (the e-mail address of the challenge account)") in res.output
    listed.write_bytes(ids[0].encode() + b"\n" + ids[1].encode()[:8] + b"\xc3\x28\n")
    res = _predict(*base, *METHOD)
    assert res.exit_code == 1
    (line,) = res.output.strip().splitlines()
    assert line == f"Error: {listed}: line 2: not UTF-8 text (byte b'\\xc3' at column 9)"
    assert not (root / "never").exists()


def test_without_an_id_list_every_sample_is_predicted_and_placeholders_are_named(setup):
    root, test_ds, _, ckpt, ids = setup
    out = root / "sub_all"
    res = _predict("--checkpoint", str(ckpt), "--shards", str(test_ds), "--out", str(out))
    assert res.exit_code == 0, res.output
    assert sorted(read_submission(out)) == sorted(ids)
    assert res.output.strip().splitlines()[-1] == (
        "not ready to upload: give --account-name, --authors, --affiliation, --method-link (now 'unset')")

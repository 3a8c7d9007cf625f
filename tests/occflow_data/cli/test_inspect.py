"""occflow-data inspect: a dataset, its shards/ directory or one shard; summaries without decoding; pictures."""

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from occflow_data.cli.main import cli
from occflow_data.schema import CHALLENGE
from occflow_testing import samples as builders



@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    b = builders
    samples = [b.realistic_sample(CHALLENGE, seed=i, num_agents=8) for i in range(2)] + [b.tiny_edge_sample(CHALLENGE)]
    root = tmp_path_factory.mktemp("inspect")
    return b.write_dataset(root / "ds", "webdataset", samples, per_shard=2), samples


def invoke(*args):
    return CliRunner().invoke(cli, list(map(str, args)))


def test_summary_reads_metadata_and_manifest_only(dataset, monkeypatch):
    ds, samples = dataset
    import occflow_data.dataset.reader as dsmod

    def no_decoding(*a, **k):
        raise AssertionError("the summary decoded a sample")

    monkeypatch.setattr(dsmod, "decode_members", no_decoding)
    monkeypatch.setattr(dsmod.Dataset, "members", no_decoding)
    res = invoke("inspect", ds)
    assert res.exit_code == 0, res.output
    assert "samples: 3 in 2 shards" in res.output and "input_2d: float32 [98, 256, 256]" in res.output
    assert "gt_vehicles_flow: float32 [8, 256, 256, 2]  (output cells)" in res.output
    assert "--stats" in res.output


def test_stats_decode_and_are_right(dataset):
    ds, samples = dataset
    res = invoke("inspect", ds, "--stats")
    assert res.exit_code == 0, res.output
    occ_t10 = np.mean([(s["input_2d"][10] != 0).mean() for s in samples])
    line = next(x for x in res.output.splitlines() if x.strip().startswith("vehicle_occupancy_t10"))
    assert abs(float(line.split()[1]) - occ_t10) < 1e-5 and line.split()[2:] == ["0", "1", "1"]  # units: 1
    units = {x.split()[0]: x.split()[-1] for x in res.output.splitlines() if x.startswith("    ") and
             x.split()[0] in ("speed_t10", "z_t0", "lane_direction_cos", "gt_vehicles_flow", "vehicle_occupancy")}
    assert units == {"speed_t10": "m/s", "z_t0": "m", "lane_direction_cos": "1", "gt_vehicles_flow": "cells",
                     "vehicle_occupancy": "1"}
    assert "in the channel's units (1: dimensionless, output cells: 0.3125 m)" in res.output
    two = invoke("inspect", ds, "--stats", "--max-samples", "2")
    assert "statistics over 2 samples" in two.output


def test_the_usage_line_names_one_path():
    res = CliRunner().invoke(cli, ["inspect", "--help"], prog_name="occflow-data")
    assert res.output.splitlines()[0] == "Usage: occflow-data inspect [OPTIONS] PATH"


def _tar_cut(src, dst, at):
    dst.write_bytes(src.read_bytes()[:at])
    return dst


@pytest.mark.parametrize("where", ["between two samples", "between two members of a sample", "inside a member"])
def test_a_shard_cut_short_is_reported_and_fails(dataset, tmp_path, where):
    import tarfile

    ds, _ = dataset
    shard = ds / "shards" / "t-0.tar"
    members = tarfile.open(shard).getmembers()
    second_sample = next(i for i, m in enumerate(members) if m.name.split(".")[0] != members[0].name.split(".")[0])
    at = {"between two samples": members[second_sample].offset,
          "between two members of a sample": members[second_sample + 2].offset,
          "inside a member": members[second_sample + 2].offset_data + 100}[where]
    cut = _tar_cut(shard, tmp_path / "cut.tar", at)
    for args in (["inspect", cut], ["inspect", cut, "--stats"]):
        res = invoke(*args)
        assert res.exit_code == 1, res.output
        (line,) = [x for x in res.output.splitlines() if x.startswith("Error: ")]
        assert str(cut) in line and ("truncated" in line or "unexpected end of data" in line), line
        assert "Traceback" not in res.output


def test_a_dataset_with_a_shard_cut_short_fails_its_summary(dataset, tmp_path):
    import shutil

    ds, _ = dataset
    copy = tmp_path / "ds"
    shutil.copytree(ds, copy)
    shard = copy / "shards" / "t-1.tar"
    size = shard.stat().st_size
    shard.write_bytes(shard.read_bytes()[: size // 2])
    res = invoke("inspect", copy)
    assert res.exit_code == 1, res.output
    assert f"FAULT {shard}: {size // 2} bytes on disk, {size} when written (truncated)" in res.output
    assert res.output.splitlines()[-1] == f"Error: {shard}: {size // 2} bytes on disk, {size} when written (truncated)"


def test_dataset_shards_dir_shard_and_the_older_form(dataset, tmp_path):
    ds, _ = dataset
    for form in (["inspect", ds / "shards"], ["inspect", "shard", ds / "shards"], ["inspect", "shard", ds]):
        res = invoke(*form)
        assert res.exit_code == 0 and "samples: 3 in 2 shards" in res.output, (form, res.output)
    assert "is the shards/ directory of" in invoke("inspect", ds / "shards").output
    res = invoke("inspect", ds / "shards" / "t-1.tar", "--render", tmp_path / "e.png")
    assert res.exit_code == 0, res.output
    assert "shard: 1 samples" in res.output and (tmp_path / "e.png").is_file()

    (tmp_path / "womd").mkdir()
    (tmp_path / "womd" / "training.tfrecord-00000-of-00001").write_bytes(b"")
    bad = invoke("inspect", tmp_path / "womd")
    assert bad.exit_code == 1 and "neither a dataset directory" in bad.output and "rasterize them first" in bad.output
    bad = invoke("inspect", ds.parent)
    assert bad.exit_code == 1 and f"e.g. {ds}" in bad.output
    assert invoke("inspect", tmp_path / "nope").exit_code == 2


def test_render_sheet_panels_scale_and_views(dataset, tmp_path):
    ds, _ = dataset
    out = tmp_path / "s.png"
    res = invoke("inspect", ds, "--render", out, "--index", 1, "--panels", "vehicles,gt_occupancy", "--scale", 2)
    assert res.exit_code == 0, res.output
    assert "rendered sample 1" in res.output
    im = Image.open(out)
    assert im.width >= 4 * 512 and im.height > 3 * 512  # 512 px panels at scale 2: 1 input row, 2 rows of 4 GT ...
    small = Image.open(invoke("inspect", ds, "--render", tmp_path / "v.png", "--panels", "vehicles") and
                       tmp_path / "v.png")
    assert small.width < 600  # ... one 256 px panel at the default scale 1

    gif = tmp_path / "o.gif"
    res = invoke("inspect", ds, "--render", gif, "--view", "overlay")
    assert res.exit_code == 0, res.output
    assert Image.open(gif).n_frames == 8
    res = invoke("inspect", ds, "--render", tmp_path / "f.png", "--view", "filmstrip")
    assert res.exit_code == 0 and Image.open(tmp_path / "f.png").width >= 4 * 256

    res = invoke("inspect", ds, "--render", tmp_path / "ch.png", "--view", "channels", "--panels", "speed")
    assert res.exit_code == 0 and Image.open(tmp_path / "ch.png").width > 5 * 256  # 11 speed channels

    for args, msg in ((["--render", tmp_path / "x.png", "--index", 9], "--index"),
                      (["--render", tmp_path / "x.png", "--view", "channels", "--panels", "speedd"], "channel groups"),
                      (["--render", tmp_path / "x.png", "--panels", "speedd"], "unknown panels"),
                      (["--render", tmp_path / "x.gif", "--view", "sheet"], "still picture"),
                      (["--render", tmp_path / "x.jpg"], ".png or .gif"),
                      (["--panels", "road"], "give --render"),
                      (["--render", tmp_path / "x.png", "--scenario-id", "nope"], "scenario nope is not in")):
        res = invoke("inspect", ds, *args)
        assert res.exit_code != 0 and msg in res.output, (args, res.output)


def test_render_any_models_submission(dataset, tmp_path):
    from occflow_data.metrics.submission import ScenarioPredictionArrays, SubmissionInfo, write_submission_files

    ds, samples = dataset
    s = samples[1]
    pred = ScenarioPredictionArrays(s["scenario_id"], s["gt_vehicles_observed_occupancy"] * 0.7,
                                    s["gt_vehicles_occluded_occupancy"], s["gt_vehicles_flow"])
    write_submission_files(tmp_path / "sub", [pred], SubmissionInfo.placeholder("mine"), 1)
    out = tmp_path / "c.png"
    res = invoke("inspect", ds, "--render", out, "--predictions", tmp_path / "sub", "--scenario-id", s["scenario_id"],
                 "--waypoint", 2)
    assert res.exit_code == 0, res.output
    assert "compare view" in res.output and Image.open(out).width >= 3 * 512
    res = invoke("inspect", ds, "--render", tmp_path / "c2.png", "--predictions", tmp_path / "sub", "--index", 0)
    assert res.exit_code != 0 and "is not in the submission" in res.output

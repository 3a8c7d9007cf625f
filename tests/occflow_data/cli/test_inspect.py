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
    import occflow_data.storage.dataset as dsmod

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
    assert abs(float(line.split()[1]) - occ_t10) < 1e-5 and line.split()[2:] == ["0", "1"]
    two = invoke("inspect", ds, "--stats", "--max-samples", "2")
    assert "statistics over 2 samples" in two.output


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

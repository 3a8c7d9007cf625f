
import cv2
import numpy as np
from click.testing import CliRunner

from occflow_data.cli.main import cli
from occflow_data.schema import CHALLENGE


def _builders():
    from occflow_testing import samples

    return samples


def test_inspect_dataset_and_shard_with_render(tmp_path):
    b = _builders()
    samples = [b.realistic_sample(CHALLENGE, seed=i, num_agents=8) for i in range(2)] + [b.tiny_edge_sample(CHALLENGE)]
    ds = b.write_dataset(tmp_path / "ds", "webdataset", samples, per_shard=2)
    res = CliRunner().invoke(cli, ["inspect", "shard", str(ds), "--render", str(tmp_path / "s.png"), "--index", "1"])
    assert res.exit_code == 0, res.output
    out = res.output
    assert "samples: 3 in 2 shards" in out and "input_2d: float32 [98, 256, 256]" in out
    occ_t10 = np.mean([(s["input_2d"][10] != 0).mean() for s in samples])
    line = next(x for x in out.splitlines() if x.strip().startswith("vehicle_occupancy_t10"))
    assert abs(float(line.split()[1]) - occ_t10) < 1e-5 and line.split()[2:] == ["0", "1"]
    img = cv2.imread(str(tmp_path / "s.png"))
    assert img.shape == (18 + 4 * 160, 9 * 160, 3)
    flow_row = img[18 + 3 * 160 : 18 + 4 * 160, : 8 * 160]
    assert flow_row.max() > 100  # flow drawn in colour
    wheel = img[18 + 3 * 160 + 80, 8 * 160 + 150]
    assert wheel.max() > 150  # the legend's +dx side is bright

    res = CliRunner().invoke(
        cli, ["inspect", "shard", str(ds / "shards" / "t-1.tar"), "--render", str(tmp_path / "e.png")]
    )
    assert res.exit_code == 0, res.output
    assert "shard: 1 samples" in res.output and (tmp_path / "e.png").is_file()
    res = CliRunner().invoke(cli, ["inspect", "shard", str(ds), "--render", str(tmp_path / "x.png"), "--index", "9"])
    assert res.exit_code != 0 and "--index" in res.output

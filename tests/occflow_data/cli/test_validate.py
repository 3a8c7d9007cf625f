import json

import pytest
from click.testing import CliRunner

from occflow_data.cli.main import cli
from occflow_data.schema import CHALLENGE
from occflow_testing import samples as builders



@pytest.fixture(params=["zarr", "webdataset"])
def dataset(tmp_path, request):
    b = builders
    samples = [b.realistic_sample(CHALLENGE, seed=i, num_agents=8) for i in range(3)]
    return b.write_dataset(tmp_path / "ds", request.param, samples, per_shard=2)


def test_validate_clean_exits_zero(dataset):
    res = CliRunner().invoke(cli, ["validate", str(dataset)])
    assert res.exit_code == 0, res.output
    assert "3 samples in 2 shards, 3 checked, 0 faults" in res.output
    res = CliRunner().invoke(cli, ["validate", "--json", str(dataset)])
    assert json.loads(res.output)["ok"] is True


def test_validate_flipped_byte_exits_nonzero_naming_shard_and_sample(dataset):
    from occflow_data.dataset import read_manifest

    row = read_manifest(dataset).to_pylist()[1]
    target = dataset / row["member_files"][3]  # the tar, or the zarr shard file of input_3d
    raw = bytearray(target.read_bytes())
    raw[row["member_offsets"][3] + 5] ^= 0x80  # inside sample 1's input_3d member
    target.write_bytes(bytes(raw))
    res = CliRunner().invoke(cli, ["validate", "--json", str(dataset)])
    assert res.exit_code == 1
    faults = json.loads(res.output)["faults"]
    assert any(f["shard"] == row["shard"] and f["sample"] == 1 and "input_3d" in f["reason"] for f in faults), faults

"""The group codecs as classes: one registry, and from_dict / to_dict give a stored header entry back exactly
(field order included: the header bytes are what both encoders have always written)."""

from __future__ import annotations

import numpy as np
import pytest

from occflow_data.format.arrays import encode_gt, encode_raster
from occflow_data.format.blob import BlobError, unpack_blob
from occflow_data.format.groups import CODECS, Bits, GroupCodec, Ids, Parts
from occflow_data.raster.compact import rasterize_compact
from occflow_data.schema import CHALLENGE
from occflow_data.synth import generate_scenarios


def _entries(blob: bytes) -> list[tuple[dict, Parts]]:
    header, parts = unpack_blob(blob)
    shape = header["shape"]
    c = shape[0] if header["channel_axis"] == 0 else shape[-1]
    return [(g, Parts(parts, int(np.prod(shape)) // c, 1 << 30, c)) for g in header["groups"]]


def test_every_stored_group_round_trips_through_its_codec_class():
    compact = rasterize_compact(generate_scenarios(1, seed=3)[0], CHALLENGE)
    values = compact.encode(CHALLENGE.input_size).values
    rng = np.random.default_rng(0)
    dense = np.zeros((7, 64, 64), np.float32)
    dense[0, 2:5, 3:9] = 1.0  # bits
    dense[1:5, 8:40, 8:40] = rng.standard_normal((4, 1, 1))  # one tuple over a block of 4 channels: palette
    dense[1:5, 40:60, 10:30] = rng.standard_normal((4, 1, 1))
    dense[5, :4] = rng.standard_normal((4, 64)).astype(np.float32)  # distinct values: sparse
    groups = [[0], [1, 2, 3, 4], [5], [6]]
    blobs = [values["input_2d"], values["gt_vehicles_flow"], values["gt_vehicles_observed_occupancy"],
             encode_raster(dense, 0, groups), encode_gt("gt_vehicles_observed_occupancy", dense[:2])]
    seen = set()
    for blob in blobs:
        for entry, parts in _entries(blob):
            codec = GroupCodec.from_dict(entry, parts)
            assert type(codec) is CODECS[entry["codec"]]
            assert codec.to_dict() == entry
            if list(codec.to_dict()) != list(entry):  # only the dense writer's bits entries keep their old order
                assert list(entry) == ["rows", "codec", "planes", "nplanes", "part"], entry
            seen.add(entry["codec"])
    assert {"zeros", "bits", "palette", "sparse", "ids", "ratio"} <= seen, seen
    assert set(CODECS) == {"zeros", "bits", "palette", "idmap", "ids", "sparse", "ratio"}


def test_to_dict_writes_fields_in_declared_order_and_flags_only_when_set():
    assert list(Bits([3], 1, [0], 1).to_dict()) == ["rows", "codec", "part", "planes", "nplanes"]
    plain = Ids([0], mask=0, nplanes=1, planes=[0], ids=1, count=2, total=2, table=2, k=3, tn=1, trows=[0])
    assert "table_delta" not in plain.to_dict() and "ids_delta" not in plain.to_dict()
    delta = Ids([0], table_delta=True, ids_delta=True).to_dict()
    assert list(delta)[-2:] == ["table_delta", "ids_delta"]


def test_from_dict_checks_fields_against_the_raster():
    parts = Parts([b""], 64, 1 << 20, 4)
    with pytest.raises(BlobError, match="nplanes"):
        GroupCodec.from_dict({"rows": [0], "codec": "bits", "part": 0, "planes": [0], "nplanes": 5}, parts)
    with pytest.raises(BlobError, match="refers to part"):
        GroupCodec.from_dict({"rows": [0], "codec": "bits", "part": 1, "planes": [0], "nplanes": 1}, parts)
    with pytest.raises(BlobError, match="not a count in \\[0, 64\\]"):
        GroupCodec.from_dict({"rows": [0, 1], "codec": "sparse", "n": 65, "mask": 0, "values": 0}, parts)

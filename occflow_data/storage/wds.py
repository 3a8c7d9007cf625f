"""The webdataset decoder handler: `wds.WebDataset(urls).decode(occflow_decoder)` gives the SPEC §5 arrays.

Members of an occflow tar sample: `<key>.scenario_id.json`, `<key>.sdc_pose.npy`, `<key>.input_2d.ofb`,
`<key>.input_3d.ofb`, `<key>.gt_*.ofb` (key = the scenario id made safe for file names). The handler decodes
`.ofb` to numpy arrays (input_3d.ofb to a dict with the two SPEC keys input_3d_coords and input_3d_feats),
`.json` with json and `.npy` with allow_pickle=False, and refuses any other member: webdataset's own fallback
handlers would unpickle pickled members, which an occflow shard never holds.
"""

from __future__ import annotations

import io
import json

import numpy as np

from .encoding import INPUT_3D, decode_blob


def occflow_decoder(key: str, data: bytes):
    """webdataset handler (key is '.<member>', e.g. '.input_2d.ofb'): the member's decoded value."""
    name = key.lstrip(".")
    field, _, ext = name.rpartition(".")
    if ext == "ofb":
        values = decode_blob(field, data)
        return values if field == INPUT_3D else values[field]
    if ext == "json":
        return json.loads(data)
    if ext == "npy":
        return np.load(io.BytesIO(data), allow_pickle=False)
    raise ValueError(f"occflow shards hold no {name!r} member; refusing to decode it (no pickles)")


def sample_from_webdataset(sample: dict) -> dict:
    """A webdataset sample decoded with occflow_decoder as a SPEC §5 dict (keys without extensions)."""
    out: dict = {}
    for k, v in sample.items():
        if k.startswith("__"):
            continue
        field = k.rpartition(".")[0] or k
        if isinstance(v, dict) and field == INPUT_3D:
            out.update(v)
        else:
            out[field] = v
    return out


def open_webdataset(urls, **kwargs):
    """`webdataset.WebDataset(urls, **kwargs)` yielding SPEC §5 dicts (decoded by occflow_decoder; webdataset's map
    keeps "__key__" too); webdataset's own shard shuffling and node/worker splitting apply (pass
    nodesplitter=webdataset.split_by_node for DDP)."""
    import webdataset

    kwargs.setdefault("shardshuffle", False)
    return webdataset.WebDataset(urls, **kwargs).decode(occflow_decoder).map(sample_from_webdataset)

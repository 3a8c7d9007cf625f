"""webdataset: the handler `occflow_decoder` for `wds.WebDataset(urls).decode(occflow_decoder, pre=[], post=[])`
(the reader that opens tar shards with webdataset, open_webdataset, is occflow_data.storage.webdataset_reader).

Members of an occflow tar sample: `<key>.scenario_id.json`, `<key>.sdc_pose.npy`, `<key>.input_2d.ofb`,
`<key>.input_3d.ofb`, `<key>.gt_*.ofb` (key = the scenario id made safe for file names). The handler decodes
`.ofb` to numpy arrays (input_3d.ofb to a dict with the two SPEC keys input_3d_coords and input_3d_feats),
`.json` with json and `.npy` with allow_pickle=False, and refuses any other member with a BlobError.

Hostile tars (docs/BAD_INPUT.md): webdataset's default pre-handler gunzips every `*.gz` member fully in memory
before any handler sees it, and its default post-handlers unpickle `pyd` and `pickle` members. So the handler runs
without either (`pre=[], post=[]`) and refuses to run inside a decoder that still has the gunzip step, and a `.gz`
member is refused like any member an occflow shard never holds (`occflow_members`: what open_webdataset checks
before a member's bytes are read).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path

from .blob import BlobError
from .budget import INPUT_3D, metadata_shapes
from .members import decode_member, decode_members
from .read_plan import ReadPlan

MEMBER_TYPES = ("ofb", "json", "npy")  # what an occflow tar sample holds


def _refuse_inflating_decoder(caller) -> None:
    """RuntimeError when the calling frame is a webdataset Decoder that still runs webdataset's gunzip pre-handler:
    it has inflated any `.gz` member in memory before this handler could check it."""
    owner = caller.f_locals.get("self") if caller is not None else None
    handlers = getattr(owner, "handlers", None)
    gzfilter = getattr(sys.modules.get("webdataset.autodecode"), "gzfilter", None)
    if gzfilter is not None and isinstance(handlers, list) and any(h is gzfilter for h in handlers):
        raise RuntimeError("occflow_decoder must run without webdataset's default pre-handlers, whose gunzip step "
                           "inflates any .gz member in memory before occflow can check it: use "
                           ".decode(occflow_decoder, pre=[], post=[]) or occflow_data.storage.open_webdataset(urls)")


class OccflowDecoder:
    """The webdataset handler: called with ('.<member>', bytes), e.g. ('.input_2d.ofb', ...), it gives the member's
    value. Stored arrays must have the shapes the dataset's `metadata` gives (a dict, metadata.json or the dataset
    directory), or without it the schema's envelope (format.budget); BlobError for anything else."""

    def __init__(self, metadata: Mapping | str | Path | None = None):
        self.plan = ReadPlan(expect=metadata_shapes(metadata))

    def __call__(self, key: str, data: bytes):
        _refuse_inflating_decoder(sys._getframe(1))
        name = key.lstrip(".")
        field, _, ext = name.rpartition(".")
        if ext not in MEMBER_TYPES or not field or "." in field:
            raise BlobError(f"occflow shards hold no {name[:100]!r} member; refusing to decode it "
                            "(no pickles, no .gz)")
        values = decode_member(name, data, self.plan)
        return values if field == INPUT_3D else values[field]

    def sample(self, sample: dict) -> dict:
        """The decode stage of a webdataset pipeline: a grouped sample (member name -> bytes, "__key__", "__url__")
        as a SPEC §5 dict; ShardBlobError naming the shard and key for bad bytes."""
        return decode_members(sample, self.plan)


occflow_decoder = OccflowDecoder()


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


def occflow_members(fname: str) -> bool:
    """webdataset's `select_files`: True for the members an occflow tar holds, BlobError (before the member's bytes
    are read) for any other (a `.gz`, a pickle)."""
    key, _, rest = fname.partition(".")
    if not key or "/" in fname or rest.rpartition(".")[2] not in MEMBER_TYPES or "." in rest.rpartition(".")[0]:
        raise BlobError(f"tar member {fname[:100]!r} is not a member an occflow shard holds; refusing to read it")
    return True

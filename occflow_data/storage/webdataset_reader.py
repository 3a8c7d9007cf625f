"""webdataset: the handler `occflow_decoder` for `wds.WebDataset(urls).decode(occflow_decoder, pre=[], post=[])`, and
open_webdataset(urls), which yields SPEC §5 dicts.

Members of an occflow tar sample: `<key>.scenario_id.json`, `<key>.sdc_pose.npy`, `<key>.input_2d.ofb`,
`<key>.input_3d.ofb`, `<key>.gt_*.ofb` (key = the scenario id made safe for file names). The handler decodes
`.ofb` to numpy arrays (input_3d.ofb to a dict with the two SPEC keys input_3d_coords and input_3d_feats),
`.json` with json and `.npy` with allow_pickle=False, and refuses any other member with a BlobError.

Hostile tars (docs/BAD_INPUT.md): webdataset's default pre-handler gunzips every `*.gz` member fully in memory
before any handler sees it, and its default post-handlers unpickle `pyd` and `pickle` members. So the handler runs
without either (`pre=[], post=[]`) and refuses to run inside a decoder that still has the gunzip step, and a `.gz`
member is refused like any member an occflow shard never holds. open_webdataset goes further: member names are
checked before their bytes are read, and a shard that is not a plain tar (tarfile would inflate a compressed
stream) is refused at its first block.
"""

from __future__ import annotations

import sys
import tarfile
from collections.abc import Callable, Mapping
from pathlib import Path

from .blob import BlobError, ShardBlobError
from .budget import INPUT_3D, metadata_shapes
from .members import decode_member, decode_members
from .read_plan import ReadPlan

MEMBER_TYPES = ("ofb", "json", "npy")  # what an occflow tar sample holds
TAR_BLOCK = 512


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
        """A grouped webdataset sample (member name -> bytes, "__key__", "__url__") as a SPEC §5 dict; ShardBlobError
        naming the shard and key for bad bytes."""
        members = {k: v for k, v in sample.items() if not k.startswith("__")}
        where = f"{sample.get('__url__')}: sample {sample.get('__key__')!r}"
        return decode_members(members, self.plan, where=where)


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


class _PlainTar:
    """A shard stream that must be a plain tar: its first block must be a ustar header (or the end-of-archive
    zeros), so tarfile never meets a compressed stream, which it would inflate member by member into memory."""

    def __init__(self, raw, url: str):
        self._raw, self._url, self._head = raw, url, None

    def read(self, n: int = -1) -> bytes:
        if self._head is None:
            head = b""
            while len(head) < TAR_BLOCK:
                got = self._raw.read(TAR_BLOCK - len(head))
                if not got:
                    break
                head += got
            if head and not (len(head) == TAR_BLOCK and (head[257:262] == b"ustar" or not any(head))):
                raise ShardBlobError("not a plain (ustar, uncompressed) tar: occflow shards are never compressed",
                                     self._url)
            self._head = head
        if self._head:
            out = self._head if n is None or n < 0 else self._head[:n]
            self._head = self._head[len(out):]
            if n is None or n < 0:
                return out + self._raw.read()
            return out + (self._raw.read(n - len(out)) if len(out) < n else b"")
        return self._raw.read(n)

    def close(self) -> None:
        self._raw.close()

    def __getattr__(self, name: str):
        return getattr(self._raw, name)


def _plain_tars(opener: Callable) -> Callable:
    def stage(urls):
        for source in opener(urls):
            source["stream"] = _PlainTar(source["stream"], source.get("url"))
            yield source

    return stage


def open_webdataset(urls, metadata: Mapping | str | Path | None = None, **kwargs):
    """`webdataset.WebDataset(urls, **kwargs)` yielding SPEC §5 dicts (webdataset's map keeps "__key__" too);
    webdataset's own shard shuffling and node/worker splitting apply (pass nodesplitter=webdataset.split_by_node
    for DDP). With the dataset's `metadata` (a dict, its metadata.json or its directory) every array must have
    its exact shape, else the schema's envelope applies. Bad bytes raise ShardBlobError (a ShardError and a
    BlobError) naming the shard and sample; a member an occflow shard never holds (a `.gz`, a pickle) is refused
    before it is read, and a compressed tar at its first block."""
    import webdataset

    kwargs.setdefault("shardshuffle", False)
    theirs = kwargs.pop("select_files", None)
    select = occflow_members if theirs is None else (lambda f: occflow_members(f) and theirs(f))
    ds = webdataset.WebDataset(urls, select_files=select, **kwargs)
    openers = (webdataset.cache.StreamingOpen, webdataset.cache.FileCache)
    at = [i for i, stage in enumerate(ds.pipeline) if isinstance(stage, openers)]
    if len(at) != 1:
        raise RuntimeError(f"webdataset {webdataset.__version__}: cannot find the stage that opens shards")
    ds.pipeline[at[0]] = _plain_tars(ds.pipeline[at[0]])
    return ds.map(OccflowDecoder(metadata).sample).compose(_tar_errors_as_blob_errors)


def _tar_errors_as_blob_errors(source):
    """The samples of `source`; a malformed tar (tarfile's errors, a tar cut short) as a ShardBlobError."""
    it = iter(source)
    while True:
        try:
            sample = next(it)
        except StopIteration:
            return
        except (tarfile.TarError, EOFError) as e:  # (webdataset appends the shard's url to the message)
            raise ShardBlobError(f"malformed tar: {' '.join(map(str, e.args))[:300]}") from e
        yield sample

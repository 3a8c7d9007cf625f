"""open_webdataset: tar shards streamed by webdataset, yielding SPEC §5 dicts (the reader beside the other shard
readers; the handler it decodes with, `occflow_decoder`, is the format's: occflow_data.format.wds).

Hostile tars (docs/BAD_INPUT.md): member names are checked before their bytes are read (the format's
`occflow_members`), and a shard that is not a plain tar (tarfile would inflate a compressed stream) is refused at its
first block; webdataset's own gunzip and unpickling steps never run.
"""

from __future__ import annotations

import tarfile
from collections.abc import Callable, Mapping
from pathlib import Path

from ..format.blob import ShardBlobError
from ..format.wds import OccflowDecoder, occflow_members

TAR_BLOCK = 512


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

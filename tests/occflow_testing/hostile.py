"""Hostile inputs for the decoders' tests and benchmark: the real blobs they mutate, datasets an attacker rewrites
with consistent manifests and checksums, and the crafted inputs of issue 27 (each a few KB that an unchecked
decoder turned into gigabytes or hours).

Every blob here is generated deterministically (synthetic scenes rasterized as `occflow-data rasterize` does, the
storage tests' sample builders), so the tests need no data from outside the repository.
"""

from __future__ import annotations

import gzip
import io
import json
import os
import tarfile
import zlib
from pathlib import Path

import numpy as np

from occflow_data.schema import CHALLENGE
from occflow_data.format.blob import compress, pack_blob
from occflow_data.format.members import encode_values, tar_members

from .mutations import rle_frame


def real_blobs(seed: int = 0) -> dict[str, dict[str, bytes]]:
    """Member name -> bytes of samples covering every codec and kind, by source:

    - "compact": a synthetic scene rasterized at the challenge grid to compact layers (bits, ids, delta-coded ids
      and tables, ratio flows, voxel_planes) — what rasterize writes;
    - "dense": a realistic SPEC sample through the dense encoders (zeros, bits, palette, sparse; flows by channel);
    - "arbitrary": arbitrary floats (palette, sparse of floats, NaN, -0.0) and non-binary 3D features
      (voxel_table), plus extra keys (raw int16, a float32 raster, a bool raw).
    """
    from occflow_data.raster.compact import rasterize_compact
    from occflow_data.synth import generate_scenario

    from .samples import arbitrary_float_sample, realistic_sample

    compact = rasterize_compact(generate_scenario(seed, 0), CHALLENGE)
    dense = realistic_sample(CHALLENGE, seed=seed, num_agents=12)
    arbitrary = arbitrary_float_sample(CHALLENGE, seed=seed, arbitrary_3d=True)
    arbitrary["weights"] = np.arange(12, dtype=np.int16).reshape(3, 4)
    arbitrary["extra_f4"] = np.linspace(-1, 1, 64, dtype=np.float32).reshape(4, 16)
    arbitrary["mask"] = np.array([True, False, True])
    size = CHALLENGE.input_size
    return {name: tar_members(encode_values(s, size)) for name, s in
            (("compact", compact), ("dense", dense), ("arbitrary", arbitrary))}


def rewrite_dataset(root: Path, replace: dict[tuple[int, str], bytes]) -> Path:
    """Rewrite the dataset at `root` with member bytes replaced ((manifest row, member name) -> bytes), keeping
    manifest, checksums and zarr metadata consistent with the new bytes: what an attacker who crafts a dataset
    does. zarr arrays keep their shapes (those of the original members)."""
    from occflow_data.dataset import read_manifest, write_dataset_checksums, write_manifest
    from occflow_data.storage.crc32c import crc32c_concat, shard_files
    from occflow_data.storage.shard import iter_shard_members, shard_format
    from occflow_data.storage.tar_shard import TarShardWriter
    from occflow_data.storage.zarr_shard import ATTRS_KEY, ZarrShardWriter

    root = Path(root)
    rows = read_manifest(root).to_pylist()
    by_shard: dict[str, list[int]] = {}
    for i, row in enumerate(rows):
        by_shard.setdefault(row["shard"], []).append(i)
    for shard, idx in by_shard.items():
        path = root / shard
        originals = [dict(m) for _, m, _ in iter_shard_members(path)]
        tmp = path.with_name(path.name + ".new")
        if shard_format(path) == "zarr":
            attrs = json.loads((path / "zarr.json").read_text())["attributes"][ATTRS_KEY]
            attrs = {k: v for k, v in attrs.items() if k not in ("count", "members")}
            writer = ZarrShardWriter(tmp, attrs)
            specs = {n: writer._spec(n, bytes(b)) for n, b in originals[0].items()}
            writer._spec = lambda name, data: specs[name]
        else:
            writer = TarShardWriter(tmp)
        for j, members in zip(idx, originals):
            new = {n: replace.get((j, n), bytes(b)) for n, b in members.items()}
            _, offsets = writer.add_members(new, rows[j]["scenario_id"])
            rows[j].update(byte_size=sum(map(len, new.values())), checksum=crc32c_concat(new.values()),
                           member_offsets=offsets, member_sizes=[len(b) for b in new.values()],
                           member_checksums=[crc32c_concat([b]) for b in new.values()])
        writer.close()
        if path.is_dir():
            import shutil

            shutil.rmtree(path)
        else:
            path.unlink()
        os.replace(tmp, path)
        files = json.dumps(shard_files(path))
        for j in idx:
            rows[j]["shard_files"] = files
    write_manifest(root, rows)
    write_dataset_checksums(root)
    return root


# -- the crafted inputs of issue 27 --------------------------------------------------------------------------------


def repeated_rows_blob(size: int = 256, repeats: int = 200_000) -> bytes:
    """input_2d whose bits group lists channel 0 `repeats` times (plane 0 all set): unchecked, every repeat stores
    a whole plane again, and a packed decode holds repeats x P entries."""
    p = size * size
    plane = rle_frame(98 * (p // 8), 255)
    group = {"rows": [0] * repeats, "codec": "bits", "part": 0, "planes": [0] * repeats, "nplanes": 98}
    return pack_blob({"kind": "raster", "dtype": "<f4", "shape": [98, size, size], "channel_axis": 0,
                      "groups": [group]}, [plane])


def row_scan_blob(channels: int = 120_000) -> bytes:
    """A raster of `channels` one-pixel channels, each group one row: unchecked, finding a group's rows among the
    wanted ones scanned the whole channel list per row (quadratic: the 45-minute 1 MB chunk)."""
    groups = [{"rows": [i], "codec": "zeros"} for i in range(channels)]
    return pack_blob({"kind": "raster", "dtype": "<f4", "shape": [channels, 1], "channel_axis": 0,
                      "groups": groups}, [])


def wide_channel_blob(channels: int = 1 << 27) -> bytes:
    """A raster header declaring `channels` channels of one pixel and no groups (a few bytes): unchecked, the
    decoder built Python lists and sets of every channel index."""
    return pack_blob({"kind": "raster", "dtype": "<f4", "shape": [channels, 1], "channel_axis": 0, "groups": []}, [])


def repeated_planes_blob(size: int = 256, repeats: int = 100_000) -> bytes:
    """input_2d with an ids group whose mask union lists plane 0 `repeats` times: unchecked, the union gathered
    repeats x P / 8 bytes first."""
    p = size * size
    group = {"rows": [22], "codec": "ids", "mask": 0, "nplanes": 22, "planes": [0] * repeats, "ids": 1,
             "offset": 0, "count": 0, "total": 0, "id_bytes": 1, "table": 2, "k": 1, "tn": 1, "trows": [0]}
    return pack_blob({"kind": "raster", "dtype": "<f4", "shape": [98, size, size], "channel_axis": 0,
                      "groups": [group]}, [rle_frame(22 * (p // 8), 0), b"", compress(np.zeros(1, np.uint32))])


def voxel_bomb_blob(t: int = 4, side: int = 8192) -> bytes:
    """A voxel_planes blob of a t x side x side grid, every agent plane all set and no road (a few KB of RLE
    frames): unchecked, its decode to codes held int64 lists of every pixel and the gathered bits of every plane,
    ~10 x its output (2.5 GB for the 256 MB of 4 x 8192 x 8192)."""
    packed = side * side // 8
    return pack_blob({"kind": "voxel_planes", "t": t, "h": side, "w": side},
                     [rle_frame(3 * t * packed, 255), rle_frame(3 * packed, 0)])


def trusted_planes_blob(blob: bytes, header_bytes: int = 900_000) -> bytes:
    """A real input_2d blob whose ids groups list their mask's first plane again and again (filling the header to
    about `header_bytes`): the union, and so the decoded array, is unchanged, so an unchecked decoder gave the
    right sample (validate: "0 faults") after gathering every repeat of the plane (~3 GB at the paper grid)."""
    from occflow_data.format.blob import unpack_blob

    header, parts = unpack_blob(blob)
    header = {k: v for k, v in header.items() if k != "parts"}
    ids = [g for g in header["groups"] if g.get("codec") == "ids" and g.get("planes")]
    repeats = max(1, header_bytes // (2 * max(1, len(ids))))
    for g in ids:
        g["planes"] = g["planes"] + [g["planes"][0]] * repeats
    return pack_blob(header, [bytes(p) for p in parts])


def trusted_planes_dataset(root: Path, grid=CHALLENGE, n: int = 3, header_bytes: int = 900_000) -> Path:
    """A webdataset dataset of `n` synthetic scenes whose input_2d blobs are trusted_planes_blob's, with manifest
    and checksums to match (so only decoding can tell)."""
    from occflow_data.raster.compact import rasterize_compact
    from occflow_data.dataset import read_manifest
    from occflow_data.storage.shard import iter_shard_members
    from occflow_data.synth import generate_scenario

    from .samples import write_dataset

    samples = [rasterize_compact(generate_scenario(5, i), grid) for i in range(n)]
    write_dataset(root, "webdataset", samples, per_shard=n, grid=grid)
    shard = read_manifest(root)["shard"][0].as_py()
    blobs = [bytes(m["input_2d.ofb"]) for _, m, _ in iter_shard_members(root / shard)]
    return rewrite_dataset(root, {(i, "input_2d.ofb"): trusted_planes_blob(b, header_bytes)
                                  for i, b in enumerate(blobs)})


def gz_member_tar(path: Path, inflated: int = 1 << 30, sample_key: str = "0000000000000000",
                  gz_first: bool = False) -> Path:
    """A tar whose one sample has a member `input_2d.ofb.gz` that gunzips to `inflated` bytes (a ~1000:1 gzip of
    zeros: 1 GiB from ~1 MB), written streaming; `gz_first` puts it before the sample's scenario_id.json."""
    buf = io.BytesIO()
    comp = zlib.compressobj(9, zlib.DEFLATED, 31)  # gzip container
    chunk = bytes(1 << 20)
    left = inflated
    while left:
        n = min(left, len(chunk))
        buf.write(comp.compress(chunk[:n]))
        left -= n
    buf.write(comp.flush())
    data = buf.getvalue()
    with tarfile.open(path, "w", format=tarfile.USTAR_FORMAT) as tar:
        members = [(f"{sample_key}.scenario_id.json", json.dumps(sample_key).encode()),
                   (f"{sample_key}.input_2d.ofb.gz", data)]
        for name, payload in members[::-1] if gz_first else members:
            info = tarfile.TarInfo(name)
            info.size = len(payload)
            tar.addfile(info, io.BytesIO(payload))
    return path


def gzipped_tar(plain: Path, path: Path) -> Path:
    """`plain` (a tar) gzip-compressed under another name ending in .tar: webdataset's tarfile opens it
    transparently and inflates every member in memory."""
    path.write_bytes(gzip.compress(plain.read_bytes(), 9))
    return path


def big_member_tar(path: Path, inflated: int = 1 << 30, sample_key: str = "0000000000000000") -> Path:
    """A gzip-compressed '.tar' whose one member declares and holds `inflated` zero bytes (~1 MB on disk)."""
    raw = io.BytesIO()
    comp = zlib.compressobj(9, zlib.DEFLATED, 31)
    info = tarfile.TarInfo(f"{sample_key}.input_2d.ofb")
    info.size = inflated
    raw.write(comp.compress(info.tobuf(format=tarfile.USTAR_FORMAT)))
    chunk = bytes(1 << 20)
    left = inflated
    while left:
        n = min(left, len(chunk))
        raw.write(comp.compress(chunk[:n]))
        left -= n
    raw.write(comp.compress(bytes(1024)))  # end of archive
    raw.write(comp.flush())
    path.write_bytes(raw.getvalue())
    return path

"""Lossless codecs for groups of raster channels, working on the raw 32-bit patterns (docs/ENCODING.md).

A group is a uint32 view `x` of shape [C, P] (C channels of P pixels). Every codec reproduces the bit patterns
exactly (so -0.0, NaN payloads and denormals survive); the encoder tries the applicable ones and keeps the smallest:

- ``zeros``:   every value is +0.0; no parts.
- ``bits``:    every value is +0.0 or 1.0; one part: the C*P bits, numpy ``packbits`` order.
- ``palette``: a pixel's C-tuple of values is one of K < 65536 non-zero tuples (piecewise-constant rasters such as
  agent attributes over footprints); parts: an id map (uint8 if K < 256 else uint16, little endian, 0 = all zero)
  and the palette [C, K] of uint32, byte-shuffled.
- ``sparse``:  any input; parts: the bit mask of pixels with a non-zero tuple, and the values [C, n] at those
  pixels in raster order, byte-shuffled.

Each part is compressed with zstd.
"""

from __future__ import annotations

from collections.abc import Iterator

import numcodecs
import numpy as np

ZSTD_LEVEL = 6
ONE_BITS = np.float32(1.0).view(np.uint32)
MAX_PALETTE = 65535

_zstd = numcodecs.Zstd(level=ZSTD_LEVEL)


def compress(data: bytes | np.ndarray) -> bytes:
    """zstd at the project's level (empty input gives empty output)."""
    if isinstance(data, np.ndarray):
        data = np.ascontiguousarray(data)
        empty = data.size == 0
    else:
        empty = len(data) == 0
    return b"" if empty else bytes(_zstd.encode(data))


def decompress(data: bytes | memoryview) -> bytes:
    """Inverse of compress."""
    return bytes(_zstd.decode(data)) if len(data) else b""


def shuffle_bytes(x: np.ndarray) -> np.ndarray:
    """Group the k-th byte of every 4-byte value together (helps zstd on floats)."""
    return np.ascontiguousarray(np.ascontiguousarray(x).view(np.uint8).reshape(-1, 4).T)


def unshuffle_bytes(b: bytes, count: int) -> np.ndarray:
    """Inverse of shuffle_bytes, giving `count` uint32 values."""
    return np.ascontiguousarray(np.frombuffer(b, np.uint8).reshape(4, count).T).view("<u4").reshape(count)


def _pack_mask(mask: np.ndarray) -> bytes:
    return compress(np.packbits(mask.reshape(-1)))


def _unpack_mask(part: bytes, count: int) -> np.ndarray:
    return np.unpackbits(np.frombuffer(decompress(part), np.uint8), count=count).view(bool)


def _encode_bits(x: np.ndarray) -> tuple[dict, list[bytes]] | None:
    ones = x == ONE_BITS
    if np.count_nonzero(ones) != np.count_nonzero(x):
        return None
    return {}, [_pack_mask(ones)]


def _nonzero_pixels(x: np.ndarray) -> np.ndarray:
    # nonzero() over bools is several times faster than over integers
    return np.flatnonzero(x.any(axis=0)) if x.shape[0] > 1 else np.flatnonzero(x[0] != 0)


def _encode_palette(x: np.ndarray, pix: np.ndarray) -> tuple[dict, list[bytes]] | None:
    c, p = x.shape
    tuples = np.ascontiguousarray(x[:, pix].T)  # [n, C]
    keys = tuples.view(np.dtype((np.void, 4 * c))).reshape(-1)
    uniq, inverse = np.unique(keys, return_inverse=True)
    k = len(uniq)
    if k > MAX_PALETTE:
        return None
    id_dtype = np.dtype("u1") if k < 256 else np.dtype("<u2")
    ids = np.zeros(p, id_dtype)
    ids[pix] = inverse.reshape(-1) + 1
    palette = np.frombuffer(uniq.tobytes(), "<u4").reshape(k, c).T  # [C, K]
    return {"k": k, "id_bytes": id_dtype.itemsize}, [compress(ids), compress(shuffle_bytes(palette))]


def _encode_sparse(x: np.ndarray, pix: np.ndarray) -> tuple[dict, list[bytes]]:
    mask = np.zeros(x.shape[1], bool)
    mask[pix] = True
    values = np.ascontiguousarray(x[:, pix])  # [C, n]
    return {"n": int(len(pix))}, [_pack_mask(mask), compress(shuffle_bytes(values))]


def encode_group(x: np.ndarray, codecs: tuple[str, ...] = ("zeros", "bits", "palette", "sparse")) -> tuple[dict, list[bytes]]:
    """Encode a uint32 [C, P] group with the smallest applicable codec of `codecs` (``sparse`` always applies).

    Returns:
        (description with at least "codec", list of part bytes)
    """
    assert x.dtype == np.uint32 and x.ndim == 2, (x.dtype, x.shape)
    pix = _nonzero_pixels(x)
    if len(pix) == 0 and "zeros" in codecs:
        return {"codec": "zeros"}, []
    best: tuple[dict, list[bytes]] | None = None
    for name in codecs:
        if name == "bits":
            got = _encode_bits(x)
        elif name == "palette":
            got = _encode_palette(x, pix)
        elif name == "sparse":
            got = _encode_sparse(x, pix)
        else:
            continue
        if got is not None and (best is None or sum(map(len, got[1])) < sum(map(len, best[1]))):
            best = ({"codec": name, **got[0]}, got[1])
    if best is None:
        meta, parts = _encode_sparse(x, pix)
        best = ({"codec": "sparse", **meta}, parts)
    return best


def group_rows(desc: dict, parts: list[bytes], rows: list[int], p: int) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """The decoded group row by row: (row, pixel indices, uint32 values there; all other pixels are +0.0).

    Pixel indices ascend within a row; values may be one uint32 scalar for all of them (`bits`). The one place
    that parses the codecs: dense decoding scatters these, packed decoding keeps them as flat entries.
    """
    c = len(rows)
    codec = desc["codec"]
    if codec == "zeros":
        return
    if codec == "bits":
        bits = _unpack_mask(parts[0], c * p).reshape(c, p)
        for i, r in enumerate(rows):
            yield r, np.flatnonzero(bits[i]), ONE_BITS
        return
    if codec == "palette":
        k, nbytes = desc["k"], desc["id_bytes"]
        ids = np.frombuffer(decompress(parts[0]), "u1" if nbytes == 1 else "<u2")
        if len(ids) != p:
            raise ValueError(f"palette id map has {len(ids)} pixels, the group has {p}")
        palette = unshuffle_bytes(decompress(parts[1]), c * k).reshape(c, k)
        pix = np.flatnonzero(ids != 0)
        sel = ids[pix].astype(np.intp)  # (fancy indexing is fastest with intp indices)
        if sel.size and int(sel.max()) > k:
            raise ValueError(f"palette id {int(sel.max())} beyond the palette's {k} entries")
        table = np.zeros((c, k + 1), np.uint32)  # entry 0 is the all-zero tuple, entry j palette entry j - 1
        table[:, 1:] = palette
        for i, r in enumerate(rows):
            lut = table[i]
            nonzero = lut != 0
            count = np.count_nonzero(nonzero)
            if count == 0:
                continue
            if count == k:
                yield r, pix, lut[sel]
            else:  # only the non-zero values: fewer scattered stores and untouched zero pages
                keep = np.flatnonzero(nonzero[sel])
                yield r, pix[keep], lut[sel[keep]]
        return
    if codec == "sparse":
        n = desc["n"]
        pix = np.flatnonzero(_unpack_mask(parts[0], p))
        if len(pix) != n:
            raise ValueError(f"sparse group mask has {len(pix)} pixels set, its header says {n}")
        values = unshuffle_bytes(decompress(parts[1]), c * n).reshape(c, n)
        for i, r in enumerate(rows):
            yield r, pix, values[i]
        return
    raise ValueError(f"unknown channel codec {codec!r}; known: zeros, bits, palette, sparse")


def decode_group(desc: dict, parts: list[bytes], out: np.ndarray, rows: list[int]) -> None:
    """Write a group decoded from `parts` into rows `rows` of `out`, a uint32 [R, P] array that is all zero there."""
    for r, pix, values in group_rows(desc, parts, rows, out.shape[1]):
        out[r][pix] = values

"""The `occflow` zarr v3 codec: array -> bytes for `.ofb` blobs, so plain zarr reads occflow shards.

Registered with zarr through the `zarr.codecs` entry point (pyproject.toml), so `zarr.open_group(path)` decodes
the arrays in a fresh interpreter without importing occflow first. A chunk is one sample (leading axis 1). It
decodes partially: a selection of input_2d channels decodes only the channel groups it touches.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from zarr.abc.codec import ArrayBytesCodec, ArrayBytesCodecPartialDecodeMixin
from zarr.core.common import parse_named_configuration
from zarr.registry import register_codec

from .blob import BlobError, blob_errors, unpack_blob
from .arrays import decode_raster, decode_raw, encode_raster, encode_raw, raster_meta, voxel_codes

if TYPE_CHECKING:
    from zarr.core.array_spec import ArraySpec
    from zarr.core.buffer import Buffer, NDBuffer

CODEC_NAME = "occflow"


def decode_chunk(
    data: bytes | memoryview, shape: tuple[int, ...], dtype: np.dtype, channels: Sequence[int] | None = None
) -> np.ndarray:
    """A chunk [1, ...] of `shape` and `dtype` from its blob (with `channels`, only those of axis 1 decoded).

    The chunk shape is what the array's metadata says the array is: the blob must declare exactly that (and its
    dtype) before anything is allocated. Every failure is a BlobError.
    """
    with blob_errors("chunk"):
        return _decode_chunk(data, tuple(shape), np.dtype(dtype), channels)


def _decode_chunk(data, shape: tuple[int, ...], dtype: np.dtype, channels) -> np.ndarray:
    header, parts = unpack_blob(data)
    kind, inner = header["kind"], shape[1:]
    if shape[:1] != (1,):
        raise BlobError(f"an occflow chunk holds one sample, this array's chunks are {list(shape)}")
    if kind == "raster":
        stored, got = raster_meta(header)[1], tuple(header["shape"])
        if stored != dtype or got != inner:
            raise BlobError(f"chunk holds {stored}{list(got)}, the array's chunk is {dtype}{list(inner)}")
        if header.get("channel_axis") != 0:
            channels = None  # channel groups are along axis 1 of the array only for channels-first blobs
        # np.zeros, not lazy_zeros: zarr copies the whole chunk into its own output, so every page is read, and a
        # huge-page zeroed array costs a few hundred faults there instead of 56 k (docs/BENCHMARKS.md, plain zarr).
        out = decode_raster(header, parts, channels=channels, expect_shape=inner, zero_others=channels is not None)
        return out.reshape(shape)
    if kind == "voxel_planes":
        if dtype != np.uint8:
            raise BlobError(f"a voxel chunk holds uint8 codes, this array is {dtype}")
        return voxel_codes(header, parts, expect_shape=inner).reshape(shape)
    if kind == "raw":
        a = decode_raw(header, parts, expect_shape=inner)
        if a.dtype != dtype:
            raise BlobError(f"chunk holds {a.dtype}{list(a.shape)}, the array's chunk is {dtype}{list(inner)}")
        return a.reshape(shape)
    raise BlobError(f"a zarr chunk cannot be a {str(kind)[:80]!r} blob")


def _channels_of(selection, shape: tuple[int, ...]) -> np.ndarray | None:
    """Channels (axis 1) a chunk selection touches, ascending, or None for all."""
    if len(shape) < 3 or len(selection) < 2:
        return None
    return np.unique(np.atleast_1d(np.arange(shape[1])[selection[1]]))


@dataclass(frozen=True)
class OccflowCodec(ArrayBytesCodec, ArrayBytesCodecPartialDecodeMixin):
    """occflow `.ofb` blobs (docs/ENCODING.md) as a zarr v3 array -> bytes codec."""

    is_fixed_size = False
    version: int = 2

    @classmethod
    def from_dict(cls, data: dict) -> OccflowCodec:
        _, config = parse_named_configuration(data, CODEC_NAME, require_configuration=False)
        version = (config or {}).get("version", 2)
        if version != 2:
            raise ValueError(f"occflow codec version {version} unknown (this code reads 2)")
        return cls(version=version)

    def to_dict(self) -> dict:
        return {"name": CODEC_NAME, "configuration": {"version": self.version}}

    def _decode_sync(self, chunk_bytes: Buffer, chunk_spec: ArraySpec) -> NDBuffer:
        arr = decode_chunk(chunk_bytes.as_numpy_array(), chunk_spec.shape, chunk_spec.dtype.to_native_dtype())
        return chunk_spec.prototype.nd_buffer.from_numpy_array(arr)

    async def _decode_single(self, chunk_bytes: Buffer, chunk_spec: ArraySpec) -> NDBuffer:
        return self._decode_sync(chunk_bytes, chunk_spec)

    async def _decode_partial_single(self, byte_getter, selection, chunk_spec: ArraySpec) -> NDBuffer | None:
        data = await byte_getter.get(prototype=chunk_spec.prototype)
        if data is None:
            return None
        shape = chunk_spec.shape
        arr = decode_chunk(
            data.as_numpy_array(), shape, chunk_spec.dtype.to_native_dtype(), _channels_of(selection, shape)
        )
        return chunk_spec.prototype.nd_buffer.from_numpy_array(np.ascontiguousarray(arr[selection]))

    def _encode_sync(self, chunk_array: NDBuffer, chunk_spec: ArraySpec) -> Buffer | None:
        a = np.ascontiguousarray(chunk_array.as_numpy_array())[0]
        blob = (
            encode_raster(a, channel_axis=0 if a.ndim == 3 else None)
            if a.dtype.itemsize == 4 and a.size
            else encode_raw(a)
        )
        return chunk_spec.prototype.buffer.from_bytes(blob)

    async def _encode_single(self, chunk_array: NDBuffer, chunk_spec: ArraySpec) -> Buffer | None:
        return self._encode_sync(chunk_array, chunk_spec)

    def compute_encoded_size(self, input_byte_length: int, chunk_spec: ArraySpec) -> int:
        raise NotImplementedError("occflow blobs are variable-size")


register_codec(CODEC_NAME, OccflowCodec)

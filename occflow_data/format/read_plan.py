"""ReadPlan: what a read of stored samples decodes and in which form, named once instead of loose options.

The dataset, the shard readers, the webdataset handler and the decoders below them (members -> arrays -> groups)
all take one plan; the buffers a single call decodes into (`out`, `written`) stay arguments of that call.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace


@dataclass(frozen=True)
class ReadPlan:
    """What to decode of a sample and how.

    Attributes:
        columns: the sample keys to decode (None: all of them).
        channels: the input_2d channels to decode, in this order (None: all); the others are never decoded.
        zero_others: with `channels`, input_2d keeps all its channels, the unselected ones +0.0 (a model with a
            fixed input layout); without it input_2d holds only the selected channels, in their order.
        packed: the raster keys (input_2d, gt_*) as PackedRaster and the 3D input as PackedVoxels, not dense.
        expect: key -> the shape its stored array must have (budget.schema_shapes of the dataset's metadata: checked
            before decoding); a key without one gets the schema's envelope (budget.expected_shape).
    """

    columns: tuple[str, ...] | None = None
    channels: tuple[int, ...] | None = None
    zero_others: bool = False
    packed: bool = False
    expect: Mapping[str, tuple] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.columns is not None and not isinstance(self.columns, tuple):
            object.__setattr__(self, "columns", tuple(self.columns))
        if self.channels is not None and not isinstance(self.channels, tuple):
            object.__setattr__(self, "channels", tuple(self.channels))
        if not isinstance(self.packed, bool):  # a key list (an old form) would read as True and pack every raster
            raise TypeError(f"packed is True or False, got {self.packed!r}")
        object.__setattr__(self, "zero_others", bool(self.zero_others) and self.channels is not None)

    def with_packed(self, packed: bool) -> ReadPlan:
        """This plan, with rasters packed or dense."""
        return self if packed == self.packed else replace(self, packed=packed)

    def channels_of(self, key: str) -> Sequence[int] | None:
        """The channel selection that applies to array `key` (input_2d only)."""
        return self.channels if key == "input_2d" else None


ALL = ReadPlan()  # every key, every channel, dense, the schema's envelope

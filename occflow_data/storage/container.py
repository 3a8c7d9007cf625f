"""The protocol of a shard container: a writer per format that takes encoded samples and writes their members.

Both writers (zarr_shard.ZarrShardWriter, tar_shard.TarShardWriter) take a sample's stored values
(format.members.EncodedSample.values), turn them into their own member form, keep one member-name rule (a shard's
first sample fixes the member names of all its samples) and report where each member went, so the shard writer
(shard.py) runs one loop for both formats. Writers never see a raster type.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class AddedSample:
    """Where a writer put one sample: its members (name -> bytes, in member order), each member's file relative
    to the shard ("" = the shard file itself) and the offset of the member's bytes in that file."""

    members: dict[str, bytes]
    files: list[str]
    offsets: list[int]


class ShardWriter:
    """A new shard at `path` (a temporary name the caller renames into place): add() each sample, then close()
    (complete and fsynced) or abort() (after a failure: the caller removes what is there)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.member_names: list[str] | None = None

    def members(self, values: Mapping[str, object]) -> dict[str, bytes]:
        """The container's members of a sample's stored values (member name -> bytes)."""
        raise NotImplementedError

    def append(self, members: dict[str, bytes], scenario_id: str) -> tuple[list[str], list[int]]:
        """Write one sample's members; (each member's file relative to the shard, its offset there)."""
        raise NotImplementedError

    def add(self, values: Mapping[str, object]) -> AddedSample:
        """Append one sample (its stored values, format.members.encode_values) to the shard."""
        members = self.members(values)
        files, offsets = self.add_members(members, str(values.get("scenario_id", "")))
        return AddedSample(members, files, offsets)

    def add_members(self, members: dict[str, bytes], scenario_id: str) -> tuple[list[str], list[int]]:
        """Append one sample's members as they are (a rewrite of a shard's bytes), under the one member-name rule:
        the shard's first sample fixes the member names of all its samples."""
        names = list(members)
        if self.member_names is None:
            self.member_names = names
        elif names != self.member_names:
            raise ValueError(f"{self.path}: sample members {names} differ from the shard's {self.member_names}")
        return self.append(members, scenario_id)

    def close(self) -> None:
        """Finish the shard and flush it to disk."""
        raise NotImplementedError

    def abort(self) -> None:
        """Close what is open after a failure."""
        raise NotImplementedError

"""The project's error types: every one names the file, the record and the reason (SPEC §7)."""

from __future__ import annotations


class OccflowError(Exception):
    """Base class of all errors raised on bad input."""

    def __init__(self, reason: str, path: str | None = None, record: int | None = None, offset: int | None = None):
        self.reason = reason
        self.path = None if path is None else str(path)
        self.record = record
        self.offset = offset
        super().__init__(self._message())

    def _message(self) -> str:
        where = []
        if self.path is not None:
            where.append(self.path)
        if self.record is not None:
            where.append(f"record {self.record}")
        if self.offset is not None:
            where.append(f"byte offset {self.offset}")
        return f"{': '.join([', '.join(where)] if where else [])}{': ' if where else ''}{self.reason}"

    def to_dict(self) -> dict:
        """A JSON-friendly description, for rejects files."""
        return {
            "error": type(self).__name__,
            "path": self.path,
            "record": self.record,
            "offset": self.offset,
            "reason": self.reason,
        }


class CorruptRecordError(OccflowError):
    """A TFRecord frame is truncated or fails its CRC-32C."""


class RecordFormatError(OccflowError):
    """A record's payload is neither a Scenario proto nor a tf.Example, or cannot be parsed."""


class ScenarioValidationError(OccflowError):
    """A scenario parsed but breaks an invariant the rasterizer needs (no SDC, non-finite values, ...)."""


class DuplicateScenarioError(OccflowError):
    """A record holds a scenario id an earlier record of the job holds (the first one is kept)."""


class ShardError(OccflowError):
    """A shard or dataset on disk is missing, malformed, or fails its checksums."""


class SchemaMismatchError(OccflowError):
    """A dataset was written with another schema version or grid preset than the reader expects."""


class NoGroundTruthError(OccflowError):
    """A dataset without ground truth (rasterized from test-split records) was given where ground truth is needed."""

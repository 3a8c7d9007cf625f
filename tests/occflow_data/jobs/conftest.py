"""Fixtures of the pipeline tests: small synthetic WOMD files (good and bad) and a digest of a dataset directory."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from collections.abc import Callable

import pytest


@dataclasses.dataclass(frozen=True)
class InputFiles:
    """Input files of a test job and the scene count of each."""

    files: tuple[Path, ...]
    scenes: tuple[int, ...]


@pytest.fixture(scope="session")
def synth_inputs(tmp_path_factory: pytest.TempPathFactory) -> InputFiles:
    """Three synthetic WOMD files: two Scenario-proto files (3 and 2 scenes) and a tf.Example file (2 scenes)."""
    from occflow_data.synth import generate_scenarios, write_example_tfrecord, write_scenario_tfrecord

    d = tmp_path_factory.mktemp("synth_inputs")
    a, b, c = d / "train-a.tfrecord", d / "train-b.tfrecord", d / "train-c_tfexample.tfrecord"
    write_scenario_tfrecord(a, generate_scenarios(3, seed=11))
    write_scenario_tfrecord(b, generate_scenarios(2, seed=12))
    write_example_tfrecord(c, generate_scenarios(2, seed=13))
    return InputFiles((a, b, c), (3, 2, 2))


def _sdc_invalid_now(scenario):
    """The scenario with its SDC's current state marked invalid (validate_scenario must reject it)."""
    valid = scenario.tracks.valid.copy()
    valid[scenario.sdc_index, scenario.current_time_index] = False
    return dataclasses.replace(scenario, tracks=dataclasses.replace(scenario.tracks, valid=valid))


@dataclasses.dataclass(frozen=True)
class BadInputs:
    """Files with one fault each, the good file's scene count, and the faults expected: (file, record, error)."""

    good: Path
    corrupt: Path  # 3 records, record 1's data fails its CRC
    garbage_record: Path  # 3 records, record 1 is framed correctly but no proto
    invalid_scenario: Path  # 2 records, record 1 has no valid SDC at the current step
    not_tfrecord: Path  # plain text
    expected: tuple[tuple[Path, int, str], ...]
    good_samples: int


@pytest.fixture(scope="session")
def bad_inputs(tmp_path_factory: pytest.TempPathFactory) -> BadInputs:
    from occflow_data.readers.tfrecord import TFRecordWriter, iter_records
    from occflow_data.synth import generate_scenarios, write_scenario_tfrecord

    d = tmp_path_factory.mktemp("bad_inputs")
    good = d / "a-good.tfrecord"
    write_scenario_tfrecord(good, generate_scenarios(2, seed=21))
    corrupt = d / "b-corrupt.tfrecord"
    write_scenario_tfrecord(corrupt, generate_scenarios(3, seed=22))
    records = list(iter_records(corrupt))
    raw = bytearray(corrupt.read_bytes())
    raw[records[1].offset + 12 + len(records[1].data) // 2] ^= 0x40  # a byte in the middle of record 1's data
    corrupt.write_bytes(bytes(raw))

    garbage = d / "c-garbage.tfrecord"
    scratch = d / "scratch.tfrecord"
    write_scenario_tfrecord(scratch, generate_scenarios(2, seed=24))
    good_records = [r.data for r in iter_records(scratch)]
    scratch.unlink()
    with TFRecordWriter(garbage) as w:
        w.write(good_records[0])
        w.write(b"\xff\xfe this is not a protocol buffer \x00\x01" * 4)
        w.write(good_records[1])

    invalid = d / "d-invalid.tfrecord"
    s0, s1 = generate_scenarios(2, seed=23)
    write_scenario_tfrecord(invalid, [s0, _sdc_invalid_now(s1)])

    text = d / "e-notes.tfrecord"
    text.write_text("these are notes, not a TFRecord file\n" * 20)
    expected = (
        (corrupt.resolve(), 1, "CorruptRecordError"),
        (garbage.resolve(), 1, "RecordFormatError"),
        (invalid.resolve(), 1, "ScenarioValidationError"),
    )
    return BadInputs(good, corrupt, garbage, invalid, text, expected, good_samples=2 + 2 + 2 + 1)


def _digest(out: Path) -> dict[str, object]:
    """Bytes of every shard file (sha256), the manifest rows, the rejects and the metadata of a dataset dir."""
    import pyarrow.parquet as pq

    shards = {str(p.relative_to(out)): hashlib.sha256(p.read_bytes()).hexdigest()
              for p in sorted((out / "shards").rglob("*")) if p.is_file()}
    return {
        "shards": shards,
        "manifest": pq.read_table(out / "manifest.parquet").to_pylist(),
        "rejects": (out / "rejects.jsonl").read_text(),
        "metadata": json.loads((out / "metadata.json").read_text()),
    }


@pytest.fixture(scope="session")
def dataset_digest() -> Callable[[Path], dict[str, object]]:
    """A function: dataset dir -> digest of its shard bytes, manifest rows, rejects and metadata."""
    return _digest


def _mtimes(out: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(out)): (p.stat().st_mtime_ns, p.stat().st_size) for p in sorted(out.rglob("*"))}


@pytest.fixture(scope="session")
def dataset_mtimes() -> Callable[[Path], dict[str, tuple[int, int]]]:
    """A function: dataset dir -> {relative path: (mtime_ns, size)} of everything under it."""
    return _mtimes

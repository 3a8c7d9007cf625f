"""Challenge submission files (SPEC §4): `ChallengeSubmission` protos, one file per test shard, named
`occupancy_flow_submission.binproto-SSSSS-of-NNNNN`.

Each waypoint stores zlib.compress of C-order bytes: occupancy uint8 round(p * 255) [256, 256] (p clipped to [0, 1]
first), flow int8 clip(round(f), -128, 127) [256, 256, 2] (dx, dy); rounding is numpy's half-to-even, as in the
challenge tutorial. Reading validates every scenario (ids, 8 waypoints, sizes, duplicates across files) up front and
decodes lazily: a full test set dequantized would not fit in memory. Each scenario is kept as its compressed bytes
(`EncodedPrediction`, a few kB), which other processes can decode.
"""

from __future__ import annotations

import logging
import os
import re
import zlib
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from google.protobuf.message import DecodeError

from ..errors import OccflowError
from ..readers.protos import occupancy_flow_submission_pb2 as pb
from ..schema.grids import NUM_WAYPOINTS, OUTPUT_SIZE

log = logging.getLogger(__name__)

FILE_PREFIX = "occupancy_flow_submission.binproto"
_FILE_RE = re.compile(re.escape(FILE_PREFIX) + r"-(\d{5})-of-(\d{5})$")
OCCUPANCY_SHAPE = (OUTPUT_SIZE, OUTPUT_SIZE)
FLOW_SHAPE = (OUTPUT_SIZE, OUTPUT_SIZE, 2)
_WAYPOINT_FIELDS = {
    "observed_vehicles_occupancy": (np.uint8, OCCUPANCY_SHAPE),
    "occluded_vehicles_occupancy": (np.uint8, OCCUPANCY_SHAPE),
    "all_vehicles_flow": (np.int8, FLOW_SHAPE),
}


class SubmissionError(OccflowError):
    """A submission file is not a valid ChallengeSubmission (names the file, the scenario and the reason)."""


@dataclass(frozen=True)
class SubmissionInfo:
    """The method description every submission file carries (all required by the challenge server).

    Attributes:
      account_name: the registered account e-mail.
      unique_method_name: the method's name on the leaderboard.
      authors: at least one author.
      affiliation, description, method_link: free text (method_link a URL).
      uses_lidar_data, uses_camera_data, uses_public_model_pretraining: the challenge's disclosure flags.
      num_model_parameters: e.g. "45.2M".
      public_model_names: names of the public pretrained models used, if any.
    """

    account_name: str
    unique_method_name: str
    authors: tuple[str, ...]
    affiliation: str
    description: str
    method_link: str
    uses_lidar_data: bool
    uses_camera_data: bool
    uses_public_model_pretraining: bool
    num_model_parameters: str
    public_model_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("account_name", "unique_method_name", "affiliation", "description", "method_link",
                     "num_model_parameters"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip():
                raise ValueError(f"SubmissionInfo.{name} must be a non-empty string, got {value!r}")
        if isinstance(self.authors, str) or not self.authors or not all(isinstance(a, str) and a for a in self.authors):
            raise ValueError(f"SubmissionInfo.authors must be a non-empty sequence of names, got {self.authors!r}")
        for name in ("uses_lidar_data", "uses_camera_data", "uses_public_model_pretraining"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"SubmissionInfo.{name} must be a bool, got {getattr(self, name)!r}")
        object.__setattr__(self, "authors", tuple(self.authors))
        object.__setattr__(self, "public_model_names", tuple(self.public_model_names))

    @classmethod
    def placeholder(cls, method_name: str, num_model_parameters: str = "unset") -> "SubmissionInfo":
        """An info with "unset" account, authors and links: enough to score locally, not to upload."""
        return cls(account_name="unset", unique_method_name=method_name, authors=("unset",), affiliation="unset",
                   description=method_name, method_link="unset", uses_lidar_data=False, uses_camera_data=False,
                   uses_public_model_pretraining=False, num_model_parameters=num_model_parameters)


@dataclass(frozen=True)
class ScenarioPredictionArrays:
    """One scenario's prediction.

    Attributes:
      scenario_id: the WOMD scenario id.
      observed_occupancy: float [8, 256, 256] probabilities.
      occluded_occupancy: float [8, 256, 256] probabilities.
      flow: float [8, 256, 256, 2] backward flow (dx, dy) in output pixels.
    """

    scenario_id: str
    observed_occupancy: np.ndarray
    occluded_occupancy: np.ndarray
    flow: np.ndarray

    def __post_init__(self) -> None:
        if not isinstance(self.scenario_id, str) or not self.scenario_id:
            raise ValueError(f"scenario_id must be a non-empty string, got {self.scenario_id!r}")
        for name, shape in (("observed_occupancy", OCCUPANCY_SHAPE), ("occluded_occupancy", OCCUPANCY_SHAPE),
                            ("flow", FLOW_SHAPE)):
            a = np.asarray(getattr(self, name))
            if a.shape != (NUM_WAYPOINTS,) + shape:
                raise ValueError(f"scenario {self.scenario_id}: {name} must have shape "
                                 f"{(NUM_WAYPOINTS,) + shape}, got {a.shape}")
            if not np.isfinite(a).all():
                raise ValueError(f"scenario {self.scenario_id}: {name} holds non-finite values")


def submission_file_name(shard: int, num_shards: int) -> str:
    """`occupancy_flow_submission.binproto-SSSSS-of-NNNNN`."""
    if not 0 <= shard < num_shards:
        raise ValueError(f"shard {shard} outside [0, {num_shards})")
    return f"{FILE_PREFIX}-{shard:05d}-of-{num_shards:05d}"


def quantize_occupancy(p: np.ndarray) -> np.ndarray:
    """uint8 round(clip(p, 0, 1) * 255)."""
    return np.round(np.clip(np.asarray(p, dtype=np.float32), 0.0, 1.0) * np.float32(255)).astype(np.uint8)


def quantize_flow(f: np.ndarray) -> np.ndarray:
    """int8 clip(round(f), -128, 127)."""
    return np.clip(np.round(np.asarray(f, dtype=np.float32)), -128, 127).astype(np.int8)


def _fill_info(msg: pb.ChallengeSubmission, info: SubmissionInfo) -> None:
    msg.account_name = info.account_name
    msg.unique_method_name = info.unique_method_name
    msg.authors.extend(info.authors)
    msg.affiliation = info.affiliation
    msg.description = info.description
    msg.method_link = info.method_link
    msg.uses_lidar_data = info.uses_lidar_data
    msg.uses_camera_data = info.uses_camera_data
    msg.uses_public_model_pretraining = info.uses_public_model_pretraining
    msg.public_model_names.extend(info.public_model_names)
    msg.num_model_parameters = info.num_model_parameters


def _add_scenario(msg: pb.ChallengeSubmission, pred: ScenarioPredictionArrays) -> None:
    sp = msg.scenario_predictions.add()
    sp.scenario_id = pred.scenario_id
    obs, occ, flow = quantize_occupancy(pred.observed_occupancy), quantize_occupancy(pred.occluded_occupancy), \
        quantize_flow(pred.flow)
    for k in range(NUM_WAYPOINTS):
        wp = sp.waypoints.add()
        wp.observed_vehicles_occupancy = zlib.compress(np.ascontiguousarray(obs[k]).tobytes())
        wp.occluded_vehicles_occupancy = zlib.compress(np.ascontiguousarray(occ[k]).tobytes())
        wp.all_vehicles_flow = zlib.compress(np.ascontiguousarray(flow[k]).tobytes())


def read_scenario_ids(path: Path) -> list[str]:
    """Scenario ids of a `testing_scenario_ids.txt`-style file: one per line (blank lines and commas ignored)."""
    text = Path(path).read_text()
    return [t for t in re.split(r"[\s,]+", text) if t]


def write_submission_files(
    out_dir: Path,
    predictions: Iterable[ScenarioPredictionArrays],
    info: SubmissionInfo,
    num_shards: int,
    scenario_ids: Iterable[str] | None = None,
) -> list[Path]:
    """Write `num_shards` submission files; scenario i (in iteration order, after filtering) goes to shard i % num_shards.

    Args:
      out_dir: created if needed; each file is written to a temporary name, then renamed.
      predictions: one ScenarioPredictionArrays per scenario; a repeated id raises.
      info: the method description copied into every file.
      num_shards: number of files (the challenge uses one per test shard).
      scenario_ids: if given, only these scenarios are written (others are dropped and counted in the log).

    Returns:
      The paths written, in shard order.
    """
    if num_shards < 1:
        raise ValueError(f"num_shards must be >= 1, got {num_shards}")
    allowed = None if scenario_ids is None else set(scenario_ids)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    messages = [pb.ChallengeSubmission() for _ in range(num_shards)]
    for m in messages:
        _fill_info(m, info)
    seen: set[str] = set()
    written = dropped = 0
    for pred in predictions:
        if pred.scenario_id in seen:
            raise ValueError(f"scenario {pred.scenario_id} is predicted twice")
        seen.add(pred.scenario_id)
        if allowed is not None and pred.scenario_id not in allowed:
            dropped += 1
            continue
        _add_scenario(messages[written % num_shards], pred)
        written += 1
    if dropped:
        log.info("dropped %d predicted scenarios not in the scenario-id list", dropped)
    paths = []
    for s, m in enumerate(messages):
        path = out_dir / submission_file_name(s, num_shards)
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        tmp.write_bytes(m.SerializeToString())
        os.replace(tmp, path)
        paths.append(path)
    return paths


@dataclass(frozen=True)
class EncodedPrediction:
    """One scenario's waypoints as its file stores them (zlib bytes): small and picklable, decoded where needed.

    Attributes:
      scenario_id: the scenario.
      path, index: the file and the index in its scenario_predictions (for error messages).
      payloads: per waypoint, the (observed, occluded, flow) zlib bytes.
    """

    scenario_id: str
    path: Path
    index: int
    payloads: tuple[tuple[bytes, bytes, bytes], ...]

    def _inflate(self, k: int, field: int, dtype: type, shape: tuple) -> np.ndarray:
        fname = _FIELD_NAMES[field]
        try:
            raw = zlib.decompress(self.payloads[k][field])
        except zlib.error as e:
            raise SubmissionError(f"scenario {self.scenario_id}: waypoint {k} {fname} is not zlib data ({e})",
                                  path=self.path, record=self.index) from None
        nbytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
        if len(raw) != nbytes:
            raise SubmissionError(
                f"scenario {self.scenario_id}: waypoint {k} {fname} holds {len(raw)} bytes, expected {nbytes} "
                f"({np.dtype(dtype).name} {list(shape)})", path=self.path, record=self.index)
        return np.frombuffer(raw, dtype).reshape(shape)

    def check(self) -> None:
        """Inflate every payload once and check its size (SubmissionError naming the file, scenario and field)."""
        for k in range(len(self.payloads)):
            for field, (dtype, shape) in enumerate(_WAYPOINT_FIELDS.values()):
                self._inflate(k, field, dtype, shape)

    def decode(self, out: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """{"observed_occupancy", "occluded_occupancy": float32 [8, 256, 256] q / 255,
        "flow": float32 [8, 256, 256, 2]}, into the arrays of `out` when given (e.g. reused buffers)."""
        if out is None:
            out = empty_prediction()
        obs, occ, flow = out["observed_occupancy"], out["occluded_occupancy"], out["flow"]
        scale = np.float32(255)
        for k in range(NUM_WAYPOINTS):
            np.divide(self._inflate(k, 0, np.uint8, OCCUPANCY_SHAPE), scale, out=obs[k])  # float32(q) / 255
            np.divide(self._inflate(k, 1, np.uint8, OCCUPANCY_SHAPE), scale, out=occ[k])
            np.copyto(flow[k], self._inflate(k, 2, np.int8, FLOW_SHAPE))
        return {"observed_occupancy": obs, "occluded_occupancy": occ, "flow": flow}


def empty_prediction() -> dict[str, np.ndarray]:
    """Uninitialized float32 arrays of one scenario's prediction, as `EncodedPrediction.decode` fills them."""
    return {"observed_occupancy": np.empty((NUM_WAYPOINTS,) + OCCUPANCY_SHAPE, np.float32),
            "occluded_occupancy": np.empty((NUM_WAYPOINTS,) + OCCUPANCY_SHAPE, np.float32),
            "flow": np.empty((NUM_WAYPOINTS,) + FLOW_SHAPE, np.float32)}


_FIELD_NAMES = tuple(_WAYPOINT_FIELDS)


def _info_from_message(msg: pb.ChallengeSubmission, path: Path) -> SubmissionInfo:
    try:
        return SubmissionInfo(
            account_name=msg.account_name, unique_method_name=msg.unique_method_name, authors=tuple(msg.authors),
            affiliation=msg.affiliation, description=msg.description, method_link=msg.method_link,
            uses_lidar_data=msg.uses_lidar_data, uses_camera_data=msg.uses_camera_data,
            uses_public_model_pretraining=msg.uses_public_model_pretraining,
            num_model_parameters=msg.num_model_parameters, public_model_names=tuple(msg.public_model_names))
    except ValueError as e:
        raise SubmissionError(f"bad method description: {e}", path=path) from None


def _read_file(path: Path) -> pb.ChallengeSubmission:
    try:
        data = path.read_bytes()
    except OSError as e:
        raise SubmissionError(f"cannot read: {e}", path=path) from None
    msg = pb.ChallengeSubmission()
    try:
        msg.ParseFromString(data)
    except (DecodeError, RuntimeError, ValueError) as e:
        raise SubmissionError(f"not a ChallengeSubmission proto ({e})", path=path) from None
    missing = [f for f in ("account_name", "unique_method_name", "affiliation", "description", "method_link",
                           "uses_lidar_data", "uses_camera_data", "uses_public_model_pretraining",
                           "num_model_parameters") if not msg.HasField(f)]
    if not msg.authors:
        missing.append("authors")
    if missing:
        raise SubmissionError(f"not a complete ChallengeSubmission: missing {missing}", path=path)
    return msg


class SubmissionPredictions(Mapping):
    """scenario_id -> {"observed_occupancy", "occluded_occupancy": float32 [8, 256, 256] in [0, 1],
    "flow": float32 [8, 256, 256, 2]}, decoded on access; validated when read.

    Attributes:
      info: the SubmissionInfo of the first file.
      paths: the files read.
    """

    def __init__(self, entries: dict[str, EncodedPrediction], info: SubmissionInfo, paths: list[Path]):
        self._entries = entries
        self.info = info
        self.paths = paths

    def __getitem__(self, scenario_id: str) -> dict[str, np.ndarray]:
        return self._entries[scenario_id].decode()

    def __contains__(self, scenario_id: object) -> bool:
        return scenario_id in self._entries  # Mapping's default would decode the scenario

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def encoded(self, scenario_id: str) -> EncodedPrediction:
        """The still-compressed prediction of a scenario (to decode in another process)."""
        return self._entries[scenario_id]

    def source(self, scenario_id: str) -> tuple[Path, int]:
        """(file, index in its scenario_predictions) of a scenario."""
        e = self._entries[scenario_id]
        return e.path, e.index


def _expand(paths: Path | str | Iterable[Path | str]) -> list[Path]:
    items = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    out: list[Path] = []
    for p in map(Path, items):
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if _FILE_RE.search(q.name))
            if not found:
                raise SubmissionError(f"no {FILE_PREFIX}-SSSSS-of-NNNNN files in this directory", path=p)
            out.extend(found)
        else:
            out.append(p)
    if not out:
        raise ValueError("no submission files given")
    return out


def read_submission(
    path: Path | str | Iterable[Path | str], scenario_ids: Iterable[str] | None = None, check_payloads: bool = True
) -> SubmissionPredictions:
    """Read and validate one or more submission files (or directories of them).

    Args:
      path: a file, a directory holding `occupancy_flow_submission.binproto-*` files, or several of either.
      scenario_ids: if given, a scenario outside this list is an error.
      check_payloads: inflate every waypoint now to check its size, so that later access cannot fail; False leaves
        that to the first access (`decode` / `check` raise the same SubmissionError), for a caller that decodes
        every scenario anyway.

    Returns:
      A read-only mapping scenario_id -> dequantized arrays (see SubmissionPredictions).

    Raises:
      SubmissionError: naming the file and scenario: not a proto, missing method fields, a scenario without an id,
        not 8 waypoints, a missing or wrongly sized field, an id repeated within or across files, an id outside
        `scenario_ids`.
    """
    allowed = None if scenario_ids is None else set(scenario_ids)
    entries: dict[str, EncodedPrediction] = {}
    info = None
    files = _expand(path)
    for f in files:
        msg = _read_file(f)
        if info is None:
            info = _info_from_message(msg, f)
        for i, sp in enumerate(msg.scenario_predictions):
            sid = sp.scenario_id
            if not sid:
                raise SubmissionError("a scenario prediction has no scenario_id", path=f, record=i)
            if sid in entries:
                first = entries[sid]
                raise SubmissionError(f"scenario {sid} is predicted again (first in {first.path}, "
                                      f"scenario_predictions[{first.index}])", path=f, record=i)
            if allowed is not None and sid not in allowed:
                raise SubmissionError(f"scenario {sid} is not in the scenario-id list", path=f, record=i)
            if len(sp.waypoints) != NUM_WAYPOINTS:
                raise SubmissionError(f"scenario {sid} has {len(sp.waypoints)} waypoints, expected {NUM_WAYPOINTS}",
                                      path=f, record=i)
            for k, wp in enumerate(sp.waypoints):
                for fname in _WAYPOINT_FIELDS:
                    if not wp.HasField(fname):
                        raise SubmissionError(f"scenario {sid}: waypoint {k} lacks {fname}", path=f, record=i)
            entry = EncodedPrediction(sid, f, i, tuple((wp.observed_vehicles_occupancy, wp.occluded_vehicles_occupancy,
                                                        wp.all_vehicles_flow) for wp in sp.waypoints))
            if check_payloads:
                entry.check()
            entries[sid] = entry
    assert info is not None
    return SubmissionPredictions(entries, info, files)

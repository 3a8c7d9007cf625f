"""Challenge submission files (SPEC §4): `ChallengeSubmission` protos, one file per test shard, named
`occupancy_flow_submission.binproto-SSSSS-of-NNNNN`.

Each waypoint stores zlib.compress of C-order bytes: occupancy uint8 round(p * 255) [256, 256] (p clipped to [0, 1]
first), flow int8 clip(round(f), -128, 127) [256, 256, 2] (dx, dy); rounding is numpy's half-to-even, as in the
challenge tutorial. A scenario holds one Waypoint per ground-truth waypoint of its dataset (8 for WOMD, 6 for
Argoverse 2: `waypoints` is a repeated field). Reading validates every scenario (ids, the waypoint count, sizes,
duplicates across files) up front and
decodes lazily: a full test set dequantized would not fit in memory. Each scenario is kept as its compressed bytes
(`EncodedPrediction`, a few kB), which other processes can decode.
"""

from __future__ import annotations

import gzip
import logging
import os
import re
import stat
import tarfile
import zlib
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from google.protobuf.message import DecodeError

from ..atomic import atomic_open, replace_durably, temp_path
from ..errors import OccflowError
from ..readers.protos import occupancy_flow_submission_pb2 as pb
from ..readers.wire import skip_fields_below
from ..schema.grids import OUTPUT_SIZE
from ..schema.ids import check_scenario_id, id_for_log

log = logging.getLogger(__name__)

FILE_PREFIX = "occupancy_flow_submission.binproto"
ARCHIVE_NAME = "submission.tar.gz"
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


class ScenarioIdsError(OccflowError):
    """A scenario-id list (testing_scenario_ids.txt) cannot be read: names the file, the line and the reason."""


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
    def placeholder(cls, method_name: str, num_model_parameters: str = "unset") -> SubmissionInfo:
        """An info with "unset" account, authors and links: enough to score locally, not to upload."""
        return cls(account_name="unset", unique_method_name=method_name, authors=("unset",), affiliation="unset",
                   description=method_name, method_link="unset", uses_lidar_data=False, uses_camera_data=False,
                   uses_public_model_pretraining=False, num_model_parameters=num_model_parameters)


@dataclass(frozen=True)
class ScenarioPredictionArrays:
    """One scenario's prediction.

    Attributes:
      scenario_id: the scenario id.
      observed_occupancy: float [K, 256, 256] probabilities, K = the dataset's waypoint count (8 for WOMD).
      occluded_occupancy: float [K, 256, 256] probabilities.
      flow: float [K, 256, 256, 2] backward flow (dx, dy) in output pixels.
    """

    scenario_id: str
    observed_occupancy: np.ndarray
    occluded_occupancy: np.ndarray
    flow: np.ndarray

    def __post_init__(self) -> None:
        if not isinstance(self.scenario_id, str) or not self.scenario_id:
            raise ValueError(f"scenario_id must be a non-empty string, got {self.scenario_id!r}")
        k = np.shape(self.observed_occupancy)[0] if np.ndim(self.observed_occupancy) else 0
        for name, shape in (("observed_occupancy", OCCUPANCY_SHAPE), ("occluded_occupancy", OCCUPANCY_SHAPE),
                            ("flow", FLOW_SHAPE)):
            a = np.asarray(getattr(self, name))
            if k < 1 or a.shape != (k,) + shape:
                want = (k,) + shape if k >= 1 else ("K >= 1",) + shape
                raise ValueError(f"scenario {self.scenario_id}: {name} must have shape {want} (the waypoints of "
                                 f"observed_occupancy), got {a.shape}")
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
    for k in range(len(obs)):
        wp = sp.waypoints.add()
        wp.observed_vehicles_occupancy = zlib.compress(np.ascontiguousarray(obs[k]).tobytes())
        wp.occluded_vehicles_occupancy = zlib.compress(np.ascontiguousarray(occ[k]).tobytes())
        wp.all_vehicles_flow = zlib.compress(np.ascontiguousarray(flow[k]).tobytes())


def _read_regular_file(path: Path, what: str) -> bytes:
    """The bytes of `path`, a regular file (a FIFO would block the read forever); SubmissionError otherwise."""
    path = Path(path)
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            kind = "a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode) else \
                "not a regular file"
            raise SubmissionError(f"{what} must be a regular file, this is {kind}", path=path)
        return path.read_bytes()
    except OSError as e:
        raise SubmissionError(f"cannot read {what}: {e.strerror}", path=path) from None


def read_scenario_ids(path: Path) -> list[str]:
    """Scenario ids of a `testing_scenario_ids.txt`-style file, in file order: one id per line, surrounding
    whitespace stripped, blank lines ignored.

    Raises:
        ScenarioIdsError: naming the file and line: not a regular file, bytes that are not UTF-8, an id schema.ids
            refuses (control characters, too long), an id listed twice; or no id at all (empty, blank lines only).
    """
    path = Path(path)
    try:
        data = _read_regular_file(path, "the scenario-id list")
    except SubmissionError as e:
        raise ScenarioIdsError(e.reason, path=path) from None
    ids: list[str] = []
    first_line: dict[str, int] = {}
    for n, raw in enumerate(data.split(b"\n"), 1):
        try:
            line = raw.decode("utf-8").strip()
        except UnicodeDecodeError as e:
            raise ScenarioIdsError(f"line {n}: not UTF-8 text (byte {raw[e.start:e.start + 1]!r} at column "
                                   f"{e.start + 1})", path=path) from None
        if not line:
            continue
        problem = check_scenario_id(line)
        if problem is not None:
            raise ScenarioIdsError(f"line {n}: {problem}", path=path)
        if line in first_line:
            raise ScenarioIdsError(f"line {n}: scenario id {id_for_log(line)} is already listed on line "
                                   f"{first_line[line]}", path=path)
        first_line[line] = n
        ids.append(line)
    if not ids:  # an upload of no scenario, or a score of none, is never what was meant
        raise ScenarioIdsError(f"lists no scenario id ({'an empty file' if not data else 'blank lines only'})",
                               path=path)
    return ids


def _info_bytes(info: SubmissionInfo) -> tuple[bytes, bytes]:
    """The serialized method description, split around where scenario_predictions (field 7) go: fields 1-6, 8-12."""
    msg = pb.ChallengeSubmission()
    _fill_info(msg, info)
    data = msg.SerializeToString()  # fields in number order, so those after 7 form the tail
    head = skip_fields_below(data, pb.ChallengeSubmission.SCENARIO_PREDICTIONS_FIELD_NUMBER + 1)
    return data[:head], data[head:]


def _length_delimited(field_number: int, body: bytes) -> bytes:
    out = bytearray()
    for value in ((field_number << 3) | 2, len(body)):
        while value >= 0x80:
            out.append((value & 0x7F) | 0x80)
            value >>= 7
        out.append(value)
    return bytes(out) + body


def write_submission_files(
    out_dir: Path,
    predictions: Iterable[ScenarioPredictionArrays],
    info: SubmissionInfo,
    num_shards: int,
    scenario_ids: Iterable[str] | None = None,
) -> list[Path]:
    """Write `num_shards` submission files; scenario i (in iteration order, after filtering) goes to shard
    i % num_shards.

    Scenarios are streamed to the files as they come (memory does not grow with their number): each file is the
    serialized ChallengeSubmission, its method fields around its scenario_predictions, byte for byte what
    protobuf's SerializeToString gives for the whole message.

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
    head, tail = _info_bytes(info)
    paths = [out_dir / submission_file_name(s, num_shards) for s in range(num_shards)]
    tmps = [temp_path(p) for p in paths]
    try:
        for tmp in tmps:
            tmp.write_bytes(head)
        seen: set[str] = set()
        written = dropped = 0
        for pred in predictions:
            if pred.scenario_id in seen:
                raise ValueError(f"scenario {id_for_log(pred.scenario_id)} is predicted twice")
            seen.add(pred.scenario_id)
            if allowed is not None and pred.scenario_id not in allowed:
                dropped += 1
                continue
            one = pb.ChallengeSubmission()
            _add_scenario(one, pred)
            with open(tmps[written % num_shards], "ab") as f:  # (one handle at a time, whatever num_shards is)
                f.write(_length_delimited(pb.ChallengeSubmission.SCENARIO_PREDICTIONS_FIELD_NUMBER,
                                          one.scenario_predictions[0].SerializeToString()))
            written += 1
        for tmp, path in zip(tmps, paths):
            with open(tmp, "ab") as f:
                f.write(tail)
                f.flush()
                os.fsync(f.fileno())
            replace_durably(tmp, path)
    finally:
        for tmp in tmps:
            tmp.unlink(missing_ok=True)
    if dropped:
        log.info("dropped %d predicted scenarios not in the scenario-id list", dropped)
    return paths


def write_submission_archive(files: Iterable[Path], archive: Path) -> Path:
    """The upload archive: a .tar.gz holding the submission files at its top level (as the challenge tutorial's
    `tar czvf submit.tar.gz -C DIR .` makes it). Written to a temporary name and renamed; byte-identical for the
    same files (fixed mode, owner and times).

    Returns:
        `archive`.
    """
    archive = Path(archive)
    archive.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(archive) as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as gz, \
            tarfile.open(fileobj=gz, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for f in files:
            f = Path(f)
            info = tarfile.TarInfo(f.name)
            info.size, info.mode, info.mtime = f.stat().st_size, 0o644, 0
            with open(f, "rb") as src:
                tar.addfile(info, src)
    return archive


def archive_members(archive: Path) -> dict[str, bytes]:
    """name -> bytes of every file in an upload archive (to check one)."""
    with tarfile.open(archive, "r:gz") as tar:
        return {m.name: tar.extractfile(m).read() for m in tar.getmembers() if m.isfile()}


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
        where = f"scenario {id_for_log(self.scenario_id)}: waypoint {k} {fname}"
        nbytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
        inflater = zlib.decompressobj()
        try:  # never more than one byte past the expected size, so a zlib bomb costs nothing
            raw = inflater.decompress(self.payloads[k][field], nbytes + 1)
        except zlib.error as e:
            raise SubmissionError(f"{where} is not zlib data ({e})", path=self.path, record=self.index) from None
        if len(raw) > nbytes:
            raise SubmissionError(f"{where} inflates to more than {nbytes} bytes ({np.dtype(dtype).name} "
                                  f"{list(shape)})", path=self.path, record=self.index)
        if len(raw) != nbytes:
            raise SubmissionError(
                f"{where} holds {len(raw)} bytes, expected {nbytes} ({np.dtype(dtype).name} {list(shape)})",
                path=self.path, record=self.index)
        if not inflater.eof:
            raise SubmissionError(f"{where} is not zlib data (incomplete or truncated stream)", path=self.path,
                                  record=self.index)
        return np.frombuffer(raw, dtype).reshape(shape)

    def check(self) -> None:
        """Inflate every payload once and check its size (SubmissionError naming the file, scenario and field)."""
        for k in range(len(self.payloads)):
            for field, (dtype, shape) in enumerate(_WAYPOINT_FIELDS.values()):
                self._inflate(k, field, dtype, shape)

    @property
    def num_waypoints(self) -> int:
        return len(self.payloads)

    def decode(self, out: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """{"observed_occupancy", "occluded_occupancy": float32 [K, 256, 256] q / 255,
        "flow": float32 [K, 256, 256, 2]}, into the arrays of `out` when given (e.g. reused buffers of K waypoints)."""
        if out is None:
            out = empty_prediction(self.num_waypoints)
        obs, occ, flow = out["observed_occupancy"], out["occluded_occupancy"], out["flow"]
        if len(obs) != self.num_waypoints:
            raise ValueError(f"decode into buffers of {len(obs)} waypoints, the prediction has {self.num_waypoints}")
        scale = np.float32(255)
        for k in range(self.num_waypoints):
            np.divide(self._inflate(k, 0, np.uint8, OCCUPANCY_SHAPE), scale, out=obs[k])  # float32(q) / 255
            np.divide(self._inflate(k, 1, np.uint8, OCCUPANCY_SHAPE), scale, out=occ[k])
            np.copyto(flow[k], self._inflate(k, 2, np.int8, FLOW_SHAPE))
        return {"observed_occupancy": obs, "occluded_occupancy": occ, "flow": flow}


def empty_prediction(num_waypoints: int) -> dict[str, np.ndarray]:
    """Uninitialized float32 arrays of one scenario's prediction of `num_waypoints` waypoints, as
    `EncodedPrediction.decode` fills them."""
    return {"observed_occupancy": np.empty((num_waypoints,) + OCCUPANCY_SHAPE, np.float32),
            "occluded_occupancy": np.empty((num_waypoints,) + OCCUPANCY_SHAPE, np.float32),
            "flow": np.empty((num_waypoints,) + FLOW_SHAPE, np.float32)}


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
    data = _read_regular_file(path, "a submission file")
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
    """scenario_id -> {"observed_occupancy", "occluded_occupancy": float32 [K, 256, 256] in [0, 1],
    "flow": float32 [K, 256, 256, 2]}, decoded on access; validated when read (K: every scenario's waypoints).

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
            found = sorted(q for q in p.iterdir() if _FILE_RE.fullmatch(q.name) and q.is_file())
            if not found:
                raise SubmissionError(f"no {FILE_PREFIX}-SSSSS-of-NNNNN files in this directory", path=p)
            out.extend(found)
        else:
            out.append(p)
    if not out:
        raise ValueError("no submission files given")
    return out


def read_submission(
    path: Path | str | Iterable[Path | str], scenario_ids: Iterable[str] | None = None, check_payloads: bool = True,
    num_waypoints: int | None = None,
) -> SubmissionPredictions:
    """Read and validate one or more submission files (or directories of them).

    Args:
      path: a file, a directory holding `occupancy_flow_submission.binproto-*` files, or several of either.
      scenario_ids: if given, a scenario outside this list is an error.
      num_waypoints: the waypoints every scenario must hold: the ground truth's (metadata.json
        grid.num_waypoints; 8 for WOMD, 6 for Argoverse 2). None: the first scenario's count, which all others
        must share.
      check_payloads: inflate every waypoint now to check its size, so that later access cannot fail; False leaves
        that to the first access (`decode` / `check` raise the same SubmissionError), for a caller that decodes
        every scenario anyway.

    Returns:
      A read-only mapping scenario_id -> dequantized arrays (see SubmissionPredictions).

    Raises:
      SubmissionError: naming the file and scenario: not a proto, missing method fields, a scenario without an id,
        another waypoint count than `num_waypoints`, a missing or wrongly sized field, an id repeated within or
        across files, an id outside `scenario_ids`.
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
            problem = check_scenario_id(sid)
            if problem is not None:
                raise SubmissionError(problem, path=f, record=i)
            name = id_for_log(sid)
            if sid in entries:
                first = entries[sid]
                raise SubmissionError(f"scenario {name} is predicted again (first in {first.path}, "
                                      f"scenario_predictions[{first.index}])", path=f, record=i)
            if allowed is not None and sid not in allowed:
                raise SubmissionError(f"scenario {name} is not in the scenario-id list", path=f, record=i)
            if num_waypoints is None and sp.waypoints:
                num_waypoints = len(sp.waypoints)
            if len(sp.waypoints) != num_waypoints or not sp.waypoints:
                raise SubmissionError(f"scenario {name} has {len(sp.waypoints)} waypoints, expected {num_waypoints}",
                                      path=f, record=i)
            for k, wp in enumerate(sp.waypoints):
                for fname in _WAYPOINT_FIELDS:
                    if not wp.HasField(fname):
                        raise SubmissionError(f"scenario {name}: waypoint {k} lacks {fname}", path=f, record=i)
            entry = EncodedPrediction(sid, f, i, tuple((wp.observed_vehicles_occupancy, wp.occluded_vehicles_occupancy,
                                                        wp.all_vehicles_flow) for wp in sp.waypoints))
            if check_payloads:
                entry.check()
            entries[sid] = entry
    assert info is not None
    return SubmissionPredictions(entries, info, files)

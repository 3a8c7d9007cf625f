"""hope-predict: challenge submission files from one checkpoint or an ensemble, with optional TTA and pictures.

Each checkpoint brings its own model settings (`model_args`, the HopeConfig it was trained with); the dataset's grid
preset must match every model's. Samples stream through in manifest order, `batch_size` at a time; per batch every model
predicts (with test-time augmentation when `tta` or its config asks, see `hope_model.inference.tta`), the predictions
are averaged with the ensemble weights (`hope_model.inference.ensemble`), and each scenario's arrays go to
`occflow_data.metrics.submission.write_submission_files`; the files then go into the upload archive (a .tar.gz of them,
`write_submission_archive`).

For the leaderboard (`scenario_ids_file`, the challenge's testing_scenario_ids.txt): every listed id is predicted
exactly once. Before any model runs, an id missing from the dataset stops the run (naming how many and the first
few; `allow_missing_ids` lets a partial submission through, for debugging), an id held twice by the dataset
stops it, and so do method fields the challenge needs but that were not given (`UPLOAD_FIELDS`).
"""

from __future__ import annotations

import errno
import logging
import re
from dataclasses import dataclass, field
from functools import cache, partial
from pathlib import Path
from collections.abc import Callable, Iterator

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Subset

from occflow_data import urls
from occflow_data.errors import SchemaMismatchError, ShardError
from occflow_data.parallel.lifetime import pid_alive
from occflow_data.schema import gt_key
from occflow_data.schema.ids import id_for_log
from occflow_data.schema.grids import get_grid
from occflow_data.dataset.metadata import check_waypoints, dataset_grid
from occflow_data.torch_adapters import ShardDataset, collate_samples, to_device

from . import ensemble as ens
from . import tta as tta_mod
from ..checkpoint import load_checkpoint

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PredictConfig:
    """Options of hope-predict.

    Fields:
        checkpoints: one or more checkpoint files (several: an ensemble).
        shards: rasterized test dataset directory, or a dataset prefix URL (s3://, gs://, any fsspec URL).
        out: directory for the submission files, or a prefix URL (each file written whole there).
        tta: test-time augmentation for every model (also on where a checkpoint's config has tta=True).
        scenario_ids_file: text file of scenario ids (one per line) to predict and submit; None = all.
        weights: ensemble weights, one per checkpoint (normalized); None = equal.
        num_shards: submission files to write; None = one per dataset shard.
        render_dir: a local directory: also draw pictures there (occflow_data.viz.save_prediction_pictures: a PNG
            per waypoint, a GIF, an overlay filmstrip) of the first `render_limit` scenarios.
        submission: fields of SubmissionInfo (account_name, unique_method_name, authors, ...).
        archive: the upload archive to write (a path or a URL); None = OUT/submission.tar.gz.
        allow_missing_ids: with scenario_ids_file, go on when listed ids are not in the dataset (a partial
            submission, for debugging) instead of stopping.
    """

    checkpoints: tuple[str, ...]
    shards: str
    out: str
    tta: bool = False
    scenario_ids_file: str | None = None
    weights: tuple[float, ...] | None = None
    device: str = "auto"
    batch_size: int = 2
    num_workers: int = 0
    num_shards: int | None = None
    render_dir: str | None = None
    render_limit: int = 4
    amp: bool = False
    progress: bool = True
    submission: dict = field(default_factory=dict)
    archive: str | None = None
    allow_missing_ids: bool = False

    def __post_init__(self) -> None:
        from occflow_data.dataclass_dicts import Range, check_values

        from ..runtime import check_device

        check_values(self, "hope-predict ", {"batch_size": Range(1, 65536), "num_workers": Range(0, 256),
                                             "num_shards": Range(1, 99999), "render_limit": Range(0, 10**6),
                                             "weights": Range(0.0)})
        check_device(self.device, "hope-predict")


# SubmissionInfo fields the challenge needs from the user (the others have defaults from the models), and their
# hope-predict options.
UPLOAD_FIELDS = {"account_name": "--account-name", "authors": "--authors", "affiliation": "--affiliation",
                 "method_link": "--method-link"}
PLACEHOLDER = "unset"


def missing_upload_fields(submission: dict) -> list[str]:
    """The options of UPLOAD_FIELDS not given (or not usable) in `submission`, as option names."""
    missing = [opt for name, opt in UPLOAD_FIELDS.items() if submission.get(name) in (None, "", (), PLACEHOLDER)]
    account = submission.get("account_name")
    if account and "@" not in str(account) and "--account-name" not in missing:
        missing.append("--account-name (the e-mail address of the challenge account)")
    return missing


@dataclass(frozen=True)
class PredictResult:
    """What hope-predict wrote.

    Fields:
        files: the submission files, in shard order (paths, or URLs where OUT is one).
        archive: the upload archive (a .tar.gz of `files`; a path or a URL).
        archive_bytes: its size.
        num_scenarios: scenarios predicted (each in exactly one file).
        missing_ids: listed ids not in the dataset (only with allow_missing_ids; else the run stops).
        info: the method description in every file.
        replaced: submission files of an earlier run (other -of-NNNNN counts) removed, so OUT holds this one only.
        kept: files in OUT whose names start like a submission file's but are no name hope-predict writes (a
            user's backup, notes): left alone.
    """

    files: tuple[Path | str, ...]
    archive: Path | str
    archive_bytes: int
    num_scenarios: int
    missing_ids: tuple[str, ...]
    info: object
    replaced: tuple[Path | str, ...] = ()
    kept: tuple[Path | str, ...] = ()

    def summary(self) -> str:
        """Readable lines: the archive (path, size, scenario count), the files, the method, what is missing."""
        first, last = _name(self.files[0]), _name(self.files[-1])
        lines = [
            f"upload archive: {_shown(self.archive)} ({self.archive_bytes / 1e6:.2f} MB, {self.archive_bytes} bytes), "
            f"{self.num_scenarios} scenarios in {len(self.files)} files ({first}"
            + (f" ... {last}" if len(self.files) > 1 else "") + f") in {_parent(self.files[0])}",
            f"method: {self.info.unique_method_name!r} by {', '.join(self.info.authors)} ({self.info.affiliation}), "
            f"account {self.info.account_name}, {self.info.num_model_parameters} parameters",
        ]
        placeholders = [opt for name, opt in UPLOAD_FIELDS.items()
                        if PLACEHOLDER in ((getattr(self.info, name),) if name != "authors" else self.info.authors)]
        if placeholders:
            lines.append(f"not ready to upload: give {', '.join(placeholders)} (now {PLACEHOLDER!r})")
        if self.missing_ids:
            lines.append(f"PARTIAL: {len(self.missing_ids)} listed scenario ids are not in the dataset and were not "
                         f"predicted (first: {', '.join(self.missing_ids[:3])})")
        if self.replaced:
            lines.append(f"replaced {len(self.replaced)} submission file(s) of an earlier run: "
                         f"{_names(self.replaced)}")
        if self.kept:
            lines.append(f"left alone {len(self.kept)} file(s) not written by hope-predict: {_names(self.kept)}")
        return "\n".join(lines)


def _name(p: Path | str) -> str:
    return urls.basename(p) if urls.is_url(p) else Path(p).name


def _parent(p: Path | str) -> str:
    return urls.redact(str(p).rsplit("/", 1)[0]) if urls.is_url(p) else str(Path(p).parent)


def _shown(p: Path | str) -> str:
    return urls.redact(p) if urls.is_url(p) else str(p)


def _names(paths: tuple[Path | str, ...]) -> str:
    return ", ".join(_name(p) for p in paths[:3]) + (f" and {len(paths) - 3} more" if len(paths) > 3 else "")


def _join(root: str | Path, name: str) -> str | Path:
    """`name` under a dataset or output directory, or under a prefix URL."""
    return f"{str(root).rstrip('/')}/{name}" if urls.is_url(root) else Path(root) / name


def _where(root: str | Path, name: str) -> str:
    """`name` under `root`, as error messages show it (a URL redacted)."""
    return _shown(_join(root, name))


# The names hope-predict writes in OUT (occflow_data.metrics.submission.submission_file_name), and the temporaries
# they are written under (occflow_data.atomic.temp_path: ".<name>.tmp-<pid>-<8 hex digits>").
_SUBMISSION_NAME = re.compile(r"occupancy_flow_submission\.binproto-\d{5}-of-\d{5}")
_SUBMISSION_TEMP = re.compile(r"\.(occupancy_flow_submission\.binproto-\d{5}-of-\d{5})\.tmp-(\d+)-[0-9a-f]{8}")


def earlier_outputs(out: Path, written: list[Path]) -> tuple[list[Path], list[Path]]:
    """(what to remove, what to leave) of the other entries of OUT named like submission files.

    Removed: regular files (or links) of exactly the names hope-predict writes that this run did not write (an
    earlier run's other -of-NNNNN count), and the temporaries of a killed run (its process gone). Left: everything
    else, however it is named (`...binproto-00000-of-00001.bak`, notes, a directory).
    """
    from occflow_data.metrics.submission import FILE_PREFIX

    remove, keep = [], []
    mine = {p.name for p in written}
    for entry in sorted(out.iterdir()) if out.is_dir() else []:
        name = entry.name
        if name in mine or FILE_PREFIX not in name:
            continue
        is_file = entry.is_symlink() or entry.is_file()
        if is_file and _SUBMISSION_NAME.fullmatch(name):
            remove.append(entry)
        elif is_file and (m := _SUBMISSION_TEMP.fullmatch(name)) and not pid_alive(int(m.group(2))):
            remove.append(entry)
        elif not name.startswith("."):
            keep.append(entry)
    return remove, keep



@dataclass
class LoadedModel:
    """A model rebuilt from its checkpoint, in eval mode."""

    path: Path
    model: nn.Module
    model_args: dict
    hope_cfg: object


def load_model(path: str | Path, device: torch.device | str = "cpu") -> LoadedModel:
    """Rebuild the model a checkpoint was trained as (its stored model_args) and load its weights."""
    from ..model.registry import create_model, model_config, without_pretrained

    ckpt = load_checkpoint(path)
    args = without_pretrained(ckpt["model_args"])  # the weights are the checkpoint's: no pretrained file is read
    model = create_model(**args)
    try:
        model.load_state_dict(ckpt["model"])
    except RuntimeError as e:
        raise ValueError(
            f"{path}: its weights do not fit the model {args} builds with this code version "
            f"(written by another hope_model version, {ckpt.get('code_version', 'unknown')}?): "
            f"{' '.join(str(e).split())[:400]}"
        ) from e
    model.to(device).eval()
    return LoadedModel(Path(path), model, args, model_config(**args))


def _manifest_ids(shards: str | Path) -> list[str]:
    from occflow_data.dataset import open_dataset, read_manifest

    manifest = open_dataset(shards).manifest if urls.is_url(shards) else read_manifest(Path(shards))
    return [str(s) for s in manifest.column("scenario_id").to_pylist()]


def select_rows(cfg: PredictConfig) -> tuple[list[int], list[str]]:
    """Dataset rows to predict (manifest order) and the listed ids the dataset lacks.

    Raises:
        ScenarioIdsError: the id list is unreadable, or names ids the dataset lacks (unless allow_missing_ids).
        ShardError: a selected scenario id is held by more than one sample of the dataset.
    """
    from collections import Counter

    from occflow_data.metrics.submission import ScenarioIdsError, read_scenario_ids
    ids = _manifest_ids(cfg.shards)
    missing: list[str] = []
    if cfg.scenario_ids_file:
        listed = read_scenario_ids(Path(cfg.scenario_ids_file))
        have = set(ids)
        missing = [sid for sid in listed if sid not in have]
        if missing and not cfg.allow_missing_ids:
            raise ScenarioIdsError(
                f"{len(missing)} of the {len(listed)} listed scenario ids are not in the dataset {_shown(cfg.shards)} "
                f"(first: {', '.join(id_for_log(m) for m in missing[:5])}); rasterize the files that hold them, "
                "or pass --allow-missing-ids for a partial submission", path=cfg.scenario_ids_file)
        wanted = set(listed)
        rows = [i for i, sid in enumerate(ids) if sid in wanted]
    else:
        rows = list(range(len(ids)))
    twice = [sid for sid, n in Counter(ids[i] for i in rows).items() if n > 1]
    if twice:
        first = [i for i, sid in enumerate(ids) if sid == twice[0]][:2]
        raise ShardError(f"{len(twice)} scenario id(s) held by more than one sample (first: {id_for_log(twice[0])} in "
                         f"manifest rows {first[0]} and {first[1]}): a dataset must hold each scenario once "
                         "(re-rasterize it)", path=_where(cfg.shards, "manifest.parquet"))
    return rows, missing


def predict_batches(
    models: list[LoadedModel], batch: dict, weights: list[float] | None, tta: bool, input_size: int
) -> dict[str, torch.Tensor]:
    """Ensemble prediction of one batch (already on the models' device): probabilities and flows [B, K, H, W(, 2)]."""
    preds = []
    for m in models:
        use_tta = tta or bool(getattr(m.hope_cfg, "tta", False))
        weight = float(getattr(m.hope_cfg, "tta_weight", tta_mod.TTA_FLOW_WEIGHT))
        preds.append(tta_mod.predict(m.model, batch, tta=use_tta, input_size=input_size, weight=weight))
    return preds[0] if len(preds) == 1 and weights is None else ens.ensemble(preds, weights)


def iter_predictions(
    cfg: PredictConfig, models: list[LoadedModel], device: torch.device, rows: list[int] | None = None
) -> Iterator[tuple[str, dict, dict | None, Callable[[], dict]]]:
    """(scenario_id, prediction arrays [K, ...], truth arrays or None, context) for every selected scenario, in
    order; context() gives the input planes pictures draw under the prediction (road, history), read from the
    dataset for that scenario alone, whatever input channels the models read (see `context_reader`).

    `rows`: the dataset rows to predict (default `select_rows(cfg)`). Truth comes along only for pictures, and
    only where the dataset has it (a test-split dataset has none).
    """
    from tqdm import tqdm

    from occflow_data.dataset import read_dataset_metadata
    from occflow_data.dataset.metadata import has_ground_truth_from_metadata

    from ..model.inputs import TRUTH_FIELDS, input_columns, model_channels, truth_columns
    from ..runtime import worker_init

    grid = get_grid(models[0].model_args["grid"])
    columns = list(dict.fromkeys(c for m in models for c in input_columns(m.hope_cfg)))  # what any model reads
    with_truth = bool(cfg.render_dir) and has_ground_truth_from_metadata(read_dataset_metadata(cfg.shards))
    if with_truth:
        columns += truth_columns()
    wanted = [model_channels(m.hope_cfg) for m in models]
    channels = None if any(w is None for w in wanted) else sorted({c for w in wanted for c in w})
    ds = ShardDataset(cfg.shards, columns=columns, packed=True, channels=channels, zero_others=True)  # see to_device
    if rows is None:
        rows, _ = select_rows(cfg)
    loader = DataLoader(
        Subset(ds, rows), batch_size=cfg.batch_size, shuffle=False, num_workers=cfg.num_workers,
        collate_fn=collate_samples, pin_memory=device.type == "cuda", worker_init_fn=worker_init(cfg.num_workers),
    )
    amp = cfg.amp and device.type == "cuda"
    weights = list(cfg.weights) if cfg.weights is not None else None
    read_context = context_reader(cfg.shards)
    done = 0
    with tqdm(total=len(rows), disable=not cfg.progress, desc="hope-predict", unit="scenario") as bar:
        for batch in loader:
            batch = to_device(batch, device)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp):
                pred = predict_batches(models, batch, weights, cfg.tta, grid.input_size)
            pred = {k: v.float().cpu().numpy() for k, v in pred.items()}
            truth = None
            if with_truth:
                truth = {f: batch[gt_key("vehicles", f)].cpu().numpy() for f in TRUTH_FIELDS}
            for b, sid in enumerate(batch["scenario_id"]):
                yield (sid, {k: v[b] for k, v in pred.items()},
                       None if truth is None else {k: v[b] for k, v in truth.items()},
                       partial(read_context, rows[done + b]))
            done += len(batch["scenario_id"])
            bar.update(len(batch["scenario_id"]))


def context_reader(shards: str | Path) -> Callable[[int], dict[int, np.ndarray]]:
    """read(row): the context planes (occflow_data.viz.CONTEXT_CHANNELS: road, road edges, agents over time) of
    dataset row `row`, read from the shards on demand.

    Not the model's input: a model that reads only some channels (enriched_inputs off) has the others zeroed, and
    its pictures would lose the road. Only the pictured samples are read, only those channel groups, and the
    dataset is opened at the first read (never when nothing is pictured).
    """
    @cache
    def dataset():
        from occflow_data.dataset import open_dataset
        from occflow_data.viz import CONTEXT_CHANNELS

        return CONTEXT_CHANNELS, open_dataset(shards, columns=["input_2d"], channels=list(CONTEXT_CHANNELS))

    def read(row: int) -> dict[int, np.ndarray]:
        channels, ds = dataset()
        return dict(zip(channels, ds[row]["input_2d"]))

    return read


def predict(cfg: PredictConfig) -> PredictResult:
    """Write the submission files of `cfg.checkpoints` on `cfg.shards` into `cfg.out`, and the upload archive
    (`cfg.shards`, `cfg.out` and `cfg.archive` may be URLs: see `_predict_to_url`).

    Submission files of an earlier run left in `cfg.out` (other -of-NNNNN counts: exactly the names this tool
    writes) are removed, so the directory and the archive hold this submission only; any other file is left alone
    (`earlier_outputs`), and the result says what was removed and what was kept.

    Raises:
        SchemaMismatchError: a checkpoint's grid preset differs from the dataset's (or the schema version does).
        ScenarioIdsError: the id list is unreadable or names ids the dataset lacks (see `select_rows`).
        ShardError: a scenario id held twice by the dataset, or no dataset at `cfg.shards`.
        urls.SecretInURLError: a URL given carries a secret (a signed URL, user:password@).
        urls.ObjectStoreError: the bucket of a URL `cfg.out` / `cfg.archive` is not there, or a store's fault.
        ValueError: bad weights, or (with an id list) method fields the challenge needs that were not given.
    """
    from occflow_data.metrics.submission import (
        ARCHIVE_NAME,
        ScenarioPredictionArrays,
        SubmissionInfo,
        write_submission_archive,
        write_submission_files,
    )
    from occflow_data.dataset import open_dataset

    if not cfg.checkpoints:
        raise ValueError("hope-predict needs at least one --checkpoint")
    if cfg.scenario_ids_file and (missing_fields := missing_upload_fields(cfg.submission)):
        raise ValueError(f"a leaderboard submission (--scenario-ids) needs {', '.join(missing_fields)}: the "
                         "challenge reads them from every submission file")
    for where in (cfg.shards, cfg.out, cfg.archive):
        if urls.is_url(where):
            urls.check_url(where)  # a secret in a URL would be printed in every summary and message
    weights = ens.normalized_weights(cfg.weights, len(cfg.checkpoints)) if cfg.weights is not None else None
    device = torch.device("cuda" if cfg.device == "auto" and torch.cuda.is_available() else
                          ("cpu" if cfg.device == "auto" else cfg.device))
    grid = dataset_grid(cfg.shards)
    rows, missing = select_rows(cfg)  # before any model is loaded: a bad id list fails at once
    if missing:
        log.warning("%d listed scenario ids are not in %s: writing a partial submission", len(missing),
                    _shown(cfg.shards))
    for where in (cfg.out, cfg.archive):
        if urls.is_url(where):
            check_out_url(where)  # a missing bucket fails now, not after the predictions
    models = [load_model(p, device) for p in cfg.checkpoints]
    for m in models:
        if m.model_args["grid"] != grid:
            raise SchemaMismatchError(
                f"checkpoint {m.path} is a model for grid preset {m.model_args['grid']!r}, the dataset is at {grid!r}",
                path=_where(cfg.shards, "metadata.json"),
            )
        check_waypoints(cfg.shards, m.hope_cfg.num_waypoints, f"checkpoint {m.path}")
    cfg = PredictConfig(**{**cfg.__dict__, "weights": None if weights is None else tuple(weights)})
    num_shards = cfg.num_shards or max(1, len(open_dataset(cfg.shards).shards))
    rendered = count = 0

    def arrays() -> Iterator:
        nonlocal rendered, count
        for sid, pred, truth, context in iter_predictions(cfg, models, device, rows):
            if cfg.render_dir and rendered < cfg.render_limit:
                from occflow_data.viz import Scene, save_prediction_pictures

                scene = Scene(sid, get_grid(grid), context(), truth=truth)
                save_prediction_pictures(cfg.render_dir, scene, pred)
                rendered += 1
            count += 1
            yield ScenarioPredictionArrays(
                scenario_id=sid,
                observed_occupancy=np.asarray(pred["observed_occupancy"], np.float32),
                occluded_occupancy=np.asarray(pred["occluded_occupancy"], np.float32),
                flow=np.asarray(pred["flow"], np.float32),
            )

    info = SubmissionInfo(**_submission_defaults(cfg, models))
    if urls.is_url(cfg.out):
        return _predict_to_url(cfg, arrays(), info, num_shards, missing, lambda: count)
    out = Path(cfg.out)
    files = write_submission_files(out, arrays(), info, num_shards)
    replaced, kept = earlier_outputs(out, files)
    for stale in replaced:
        log.info("removing %s, a submission file of an earlier run", stale)
        stale.unlink(missing_ok=True)
    for other in kept:
        log.warning("leaving %s alone: not a file hope-predict writes", other)
    archive = cfg.archive or out / ARCHIVE_NAME
    if urls.is_url(archive):
        import tempfile

        with tempfile.TemporaryDirectory(prefix="hope-predict-") as tmp:
            archive = _upload_archive(files, archive, Path(tmp) / ARCHIVE_NAME)
    else:
        archive = write_submission_archive(files, Path(archive))
    return PredictResult(tuple(files), archive, _size(archive), count, tuple(missing), info,
                         tuple(p for p in replaced if not p.name.startswith(".")), tuple(kept))


def check_out_url(out: str) -> None:
    """Fail before any model runs when the bucket of an --out URL is not there (or cannot be listed).

    Raises:
        urls.ObjectNotFoundError: no such bucket (a prefix that does not exist yet is fine: writing makes it).
        urls.ObjectAccessError: no permission or no usable credentials.
    """
    proto, _, rest = out.rsplit("::", 1)[-1].partition("://")
    bucket = f"{proto}://{rest.split('/', 1)[0]}"
    if proto in ("s3", "s3a", "gs", "gcs") and not urls.exists(bucket):
        raise urls.ObjectNotFoundError(errno.ENOENT, f"no such bucket {urls.redact(bucket)} to write to", out)


def earlier_objects(out: str, written: list[str]) -> tuple[list[str], list[str]]:
    """(what to delete, what to leave) of the objects under prefix `out` named like submission files: deleted,
    the objects directly under it of exactly the names hope-predict writes that this run did not write (an earlier
    run's other -of-NNNNN count); left, everything else (`...-00000-of-00001.bak`, objects under a deeper prefix)."""
    from occflow_data.metrics.submission import FILE_PREFIX

    mine = {urls.basename(u) for u in written}
    base = out.rstrip("/") + "/"
    remove, keep = [], []
    for obj in urls.list_prefix(out, name_prefix=FILE_PREFIX):
        rel = obj.url.split(base, 1)[-1] if obj.url.startswith(base) else urls.basename(obj.url)
        if rel in mine:
            continue
        (remove if _SUBMISSION_NAME.fullmatch(rel) else keep).append(obj.url)
    return remove, keep


def _predict_to_url(cfg: PredictConfig, arrays: Iterator, info: object, num_shards: int, missing: list[str],
                    count: Callable[[], int]) -> PredictResult:
    """The submission files written to prefix URL `cfg.out`: made in a local temp directory (they grow scenario by
    scenario), then each uploaded whole (`urls.write_whole`: an object appears whole or not at all, one file in
    memory at a time); then the earlier run's other -of-NNNNN objects deleted, and the archive uploaded last."""
    import tempfile

    from occflow_data.metrics.submission import ARCHIVE_NAME, write_submission_archive, write_submission_files

    with tempfile.TemporaryDirectory(prefix="hope-predict-") as tmp:
        local = write_submission_files(Path(tmp) / "files", arrays, info, num_shards)
        files = [_join(cfg.out, p.name) for p in local]
        for path, url in zip(local, files):
            urls.write_whole(url, path.read_bytes())
        replaced, kept = earlier_objects(cfg.out, files)
        for stale in replaced:
            log.info("removing %s, a submission file of an earlier run", urls.redact(stale))
        urls.delete(replaced)
        for other in kept:
            log.warning("leaving %s alone: not a file hope-predict writes", urls.redact(other))
        archive = cfg.archive or _join(cfg.out, ARCHIVE_NAME)
        if urls.is_url(archive):
            archive = _upload_archive(local, archive, Path(tmp) / ARCHIVE_NAME)
        else:
            archive = write_submission_archive(local, Path(archive))
        return PredictResult(tuple(files), archive, _size(archive), count(), tuple(missing), info, tuple(replaced),
                             tuple(kept))


def _upload_archive(files: list[Path], url: str, local: Path) -> str:
    """The upload archive of local `files`, made at `local` and written whole to `url`."""
    from occflow_data.metrics.submission import write_submission_archive

    urls.write_whole(url, write_submission_archive(files, local).read_bytes())
    return url


def _size(archive: Path | str) -> int:
    return urls.stat(archive).size if urls.is_url(archive) else Path(archive).stat().st_size


def _submission_defaults(cfg: PredictConfig, models: list[LoadedModel]) -> dict:
    """SubmissionInfo fields: what the models tell (name, size, pretraining), placeholders, then cfg.submission."""
    n_params = sum(sum(p.numel() for p in m.model.parameters()) for m in models)
    variants = "+".join(f"{m.hope_cfg.variant}-{m.hope_cfg.preset}" for m in models)  # what the switches built
    pretrained = sorted({str(getattr(m.hope_cfg, name)) for m in models
                         for name in ("regnet_pretrained_file", "swin_pretrained_file") if getattr(m.hope_cfg, name)})
    tta = cfg.tta or any(getattr(m.hope_cfg, "tta", False) for m in models)
    d = {
        "account_name": PLACEHOLDER,
        "unique_method_name": f"HOPE-{variants}{'-TTA' if tta else ''}",
        "authors": (PLACEHOLDER,),
        "affiliation": PLACEHOLDER,
        "description": f"HOPE occupancy-flow model ({len(models)} checkpoint(s): {variants}{', TTA' if tta else ''})",
        "method_link": PLACEHOLDER,
        "uses_lidar_data": False,
        "uses_camera_data": False,
        "uses_public_model_pretraining": bool(pretrained),
        "num_model_parameters": f"{n_params / 1e6:.2f}M",
        "public_model_names": tuple(pretrained),
    }
    d.update({k: v for k, v in cfg.submission.items() if v not in (None, "", ())})
    return d

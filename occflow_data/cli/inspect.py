"""`occflow-data inspect PATH`: summarize a dataset, its shards/ directory or one shard; `--render` draws a scenario.

`inspect shard PATH` (an older form, no longer in the usage line) is still the same command. A shard cut short (a
dataset's shard smaller than when it was written, a lone tar shard without its end blocks) is said in the summary
and makes the command fail (exit 1), whatever could be read before the cut.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import click

from ..errors import OccflowError, ShardError
from ..storage.formats import SHARD_SUFFIXES as _SHARD_SUFFIXES
from .errors import ToolError
from .url_args import PathOrURL, fetched, shown
from .options import Progress, quiet_option

VIEWS = ("sheet", "channels", "overlay", "compare", "filmstrip")


def resolve_path(path: Path) -> tuple[Path | None, Path | None]:
    """(dataset directory, shard) that PATH names: a dataset directory, its shards/ directory, or one shard
    (then also its dataset, when it lies in one's shards/); UsageError saying what to give otherwise."""
    from ..dataset.inspect import is_dataset_dir

    if is_dataset_dir(path):
        return path, None
    if path.name.endswith(_SHARD_SUFFIXES):
        parent = path.parent.parent
        return (parent if is_dataset_dir(parent) else None), path
    if path.is_dir() and is_dataset_dir(path.parent):
        return path.parent, None
    hint = ""
    if path.is_dir():
        datasets = sorted(p for p in path.iterdir() if is_dataset_dir(p))
        shards = sorted(p for p in path.iterdir() if p.name.endswith(_SHARD_SUFFIXES))
        records = sorted(p for p in path.iterdir() if ".tfrecord" in p.name)
        if datasets:
            hint = f"; it holds dataset directories, e.g. {datasets[0]}"
        elif shards:
            hint = f"; it holds shards: give one of them, e.g. {shards[0]}"
        elif records:
            hint = f"; it holds WOMD records: rasterize them first (occflow-data rasterize '{path}/*' --out DIR)"
    raise ToolError(f"{path}: neither a dataset directory (no metadata.json), a dataset's shards/ directory nor a "
                    f"shard (a .zarr directory or .tar file){hint}")


def _columns(view: str, panels: list[str] | None) -> list[str] | None:
    """The sample keys a picture needs (None: all)."""
    from ..metrics.evaluate import GT_COLUMNS
    from ..viz.panels import PANELS

    if view == "channels":
        return ["scenario_id", "input_2d"]
    if view != "sheet":
        return ["input_2d", *GT_COLUMNS]
    if panels is None:
        return None
    kinds = {PANELS[p].kind for p in panels}
    cols = ["scenario_id"]
    cols += ["input_2d"] if kinds & {"input", "truth"} else []
    cols += ["input_3d_coords", "input_3d_feats"] if "input_3d" in kinds else []
    cols += list(GT_COLUMNS[1:]) if "truth" in kinds else []
    return cols


def _pick_sample(dataset: Path | None, shard: Path | None, index: int | None, scenario_id: str | None,
                 columns: list[str] | None) -> tuple[int, dict]:
    """(index, sample) of the scenario to draw, decoding only `columns` of that one sample."""
    from ..dataset import open_dataset
    from ..storage.shard import iter_shard

    if shard is None:
        try:
            ds = open_dataset(dataset, columns=columns)
        except ValueError:  # a dataset without ground truth (the test split): draw its inputs
            ds = open_dataset(dataset, columns=None if columns is None else [c for c in columns
                                                                              if not c.startswith("gt_")])
        if scenario_id is not None:
            ids = ds.manifest.column("scenario_id").to_pylist()
            if scenario_id not in ids:
                raise click.BadParameter(f"scenario {scenario_id} is not in {dataset} ({len(ids)} scenarios)",
                                         param_hint="--scenario-id")
            index = ids.index(scenario_id)
        index = index or 0
        if not 0 <= index < len(ds):
            raise click.BadParameter(f"--index {index} outside 0..{len(ds) - 1}", param_hint="--index")
        return index, ds[index]
    samples = iter_shard(shard, columns)
    if scenario_id is not None:
        for i, s in enumerate(samples):
            if s.get("scenario_id") == scenario_id:
                return i, s
        raise click.BadParameter(f"scenario {scenario_id} is not in {shard}", param_hint="--scenario-id")
    index = index or 0
    sample = next(itertools.islice(samples, index, None), None)
    if sample is None:
        raise click.BadParameter(f"--index {index}: the shard has fewer samples", param_hint="--index")
    return index, sample


def _prediction(paths: tuple[Path, ...], scenario_id: str, num_waypoints: int | None) -> dict:
    from ..metrics.submission import read_submission

    preds = read_submission(list(paths), num_waypoints=num_waypoints)
    if scenario_id not in preds:
        some = ", ".join(itertools.islice(iter(preds), 3))
        raise click.BadParameter(f"scenario {scenario_id} is not in the submission ({len(preds)} scenarios, e.g. "
                                 f"{some}); pick one with --scenario-id", param_hint="--predictions")
    return preds[scenario_id]


def render(sample: dict, out: Path, view: str, panels: list[str] | None, scale: float | None, waypoint: int,
           prediction: dict | None, grid=None) -> Path:
    """Draw `sample` (and a model's `prediction`) as `view` into `out` (.png, or .gif for the waypoint views)."""
    from .. import viz

    scene = viz.Scene.from_sample(sample, grid=grid)
    gif = out.suffix.lower() == ".gif"
    if view == "sheet":
        return viz.save_png(viz.render_sample(scene, panels, scale=scale or 1.0), out)
    if view == "channels":
        return viz.save_png(viz.render_channels(scene, panels or ["vehicle_occupancy"], scale=scale or 1.0), out)
    if view == "filmstrip":
        return viz.save_png(viz.filmstrip(scene, prediction, scale=scale or 1.0), out)
    scale = scale or 2.0
    count = scene.num_waypoints or (len(prediction["observed_occupancy"]) if prediction is not None else 0)
    if waypoint > count:
        raise click.BadParameter(f"{waypoint}: this scenario has {count} waypoints", param_hint="--waypoint")
    if view == "overlay":
        frames = viz.overlay_frames(scene, prediction, scale)
    else:
        frames = [viz.compare_frame(scene, k, prediction, scale) for k in range(count)] if gif else [
            viz.compare_frame(scene, waypoint - 1, prediction, scale)]
    return viz.save_gif(frames, out) if gif else viz.save_png(frames[waypoint - 1 if view == "overlay" else 0], out)


@click.command("inspect")
@click.argument("paths", nargs=-1, required=True, metavar="PATH", type=PathOrURL(exists=False))
@click.option("--stats", is_flag=True, help="Also per-channel occupancy and value ranges (decodes the samples).")
@click.option("--max-samples", type=click.IntRange(min=1), default=None, help="--stats over at most this many samples.")
@click.option("--render", "render_to", type=click.Path(dir_okay=False, path_type=Path),
              help="Draw one scenario to this file: .png, or .gif (its waypoints animated; overlay, compare).")
@click.option("--view", type=click.Choice(VIEWS), default=None,
              help="sheet: the sample's panels (inputs, 3D input, ground truth); channels: every channel of the "
                   "--panels input groups; overlay: road + history + truth "
                   "(+ prediction) in one frame; compare: truth | prediction | overlay, occupancy and flow; "
                   "filmstrip: the overlay at every waypoint.  [default: sheet, or compare with --predictions "
                   "or a .gif]")
@click.option("--panels", help="Comma-separated sheet panels, e.g. vehicles,speed,gt_occupancy; for --view channels, "
                                "input groups, e.g. speed,road_types (docs/PICTURES.md).")
@click.option("--scale", type=click.FloatRange(min=0.25, max=8), default=None,
              help="Image pixels per output cell (1 m = 3.2 x SCALE px).  [default: 1 for sheet and filmstrip, 2 "
                   "for overlay and compare]")
@click.option(
    "--index", type=click.IntRange(min=0), default=None, help="Sample to draw (manifest order).  [default: 0]"
)
@click.option("--scenario-id", help="Draw this scenario instead of --index.")
@click.option("--waypoint", type=click.IntRange(min=1), default=1, show_default=True,
              help="Seconds ahead, for a .png of the overlay or compare view (1..8 for WOMD, 1..6 for Argoverse 2).")
@click.option("--predictions", multiple=True, type=click.Path(exists=True, path_type=Path),
              help="A model's submission file or directory (any model's): draw its prediction for the scenario.")
@quiet_option
def inspect(paths: tuple[Path | str, ...], stats: bool, max_samples: int | None, render_to: Path | None,
            view: str | None, panels: str | None, scale: float | None, index: int | None, scenario_id: str | None,
            waypoint: int, predictions: tuple[Path, ...]) -> None:
    """Summarize PATH (a dataset directory, its shards/ directory, or one shard) and optionally draw a scenario.

    PATH may be a URL (s3://bucket/prefix, gs://...): its objects are copied to a temp directory first.

    The summary reads metadata and manifest only (of a lone shard, its first sample too); --stats decodes
    samples for per-channel statistics, --render decodes the one sample it draws.

    \b
    Examples:
      occflow-data inspect ds
      occflow-data inspect ds --stats --max-samples 10
      occflow-data inspect ds --render sample.png
      occflow-data inspect ds --render sample.png --panels vehicles,road,gt_occupancy --scale 2
      occflow-data inspect ds --render speed.png --view channels --panels speed
      occflow-data inspect ds --render overlay.gif --view overlay
      occflow-data inspect ds --render film.png --view filmstrip --predictions sub/
    """
    if len(paths) == 2 and paths[0] == Path("shard") and not Path(paths[0]).exists():
        paths = paths[1:]
    if len(paths) != 1:
        raise click.UsageError(f"give one PATH (a dataset, its shards/ directory or a shard), got {len(paths)}")
    with fetched(paths[0]) as (path, names):  # a URL: its objects copied to a temp directory first
        if not path.exists():
            raise click.BadParameter(f"{path} does not exist", param_hint="PATH")
        dataset, shard = resolve_path(path)
        try:
            _inspect(path, dataset, shard, stats, max_samples, render_to, view, panels, scale, index, scenario_id,
                     waypoint, predictions, names)
        except (OccflowError, click.ClickException, OSError, MemoryError):
            raise
        except Exception as e:
            raise ShardError(f"cannot read: {type(e).__name__}: {e}", shard or dataset) from e


def _inspect(path: Path, dataset: Path | None, shard: Path | None, stats: bool, max_samples: int | None,
             render_to: Path | None, view: str | None, panels: str | None, scale: float | None, index: int | None,
             scenario_id: str | None, waypoint: int, predictions: tuple[Path, ...],
             names: dict[str, str] | None = None) -> None:
    from ..dataset.inspect import summarize, truncation_faults
    from ..viz.sheet import check_groups, check_panels

    target = shard or dataset
    if target != path:
        click.echo(shown(f"({path} is the shards/ directory of {target}: inspecting the dataset)", names or {}))
    with Progress("inspect", "sample") as bar:
        click.echo(shown(summarize(target, max_samples=max_samples, stats=stats, progress=bar), names or {}))
    faults = truncation_faults(target)  # said in the summary too; a cut shard is no success, whatever was read
    if faults:
        more = f" (and {len(faults) - 1} more faults; occflow-data validate checks every byte)" if len(faults) > 1 \
            else ""
        raise ShardError(f"{faults[0]}{more}")
    if render_to is None:
        for name, given in (("--view", view), ("--panels", panels), ("--predictions", predictions),
                            ("--scale", scale), ("--scenario-id", scenario_id), ("--index", index)):
            if given:
                raise click.UsageError(f"{name} draws a picture: give --render FILE.png too")
        return
    if render_to.suffix.lower() not in (".png", ".gif"):
        raise click.BadParameter(f"{render_to}: give a .png or .gif file name", param_hint="--render")
    view = view or ("compare" if predictions or render_to.suffix.lower() == ".gif" else "sheet")
    if render_to.suffix.lower() == ".gif" and view in ("sheet", "channels", "filmstrip"):
        raise click.BadParameter(f"the {view} view is a still picture: write a .png, or use --view overlay or "
                                 "compare for an animation", param_hint="--render")
    names = None if panels is None else [p.strip() for p in panels.split(",") if p.strip()]
    try:
        if names is not None and view == "sheet":
            check_panels(names)
        elif names is not None and view == "channels":
            check_groups(names)
    except ValueError as e:
        raise click.BadParameter(str(e), param_hint="--panels") from None
    if names is not None and view not in ("sheet", "channels"):
        raise click.UsageError("--panels chooses the panels of the sheet view or the groups of the channels view")
    from ..schema.info import DatasetInfo
    from ..dataset.metadata import read_dataset_metadata

    grid = DatasetInfo.from_metadata(read_dataset_metadata(dataset)).grid if dataset is not None else None
    index, sample = _pick_sample(dataset if shard is None else None, shard, index, scenario_id, _columns(view, names))
    sid = str(sample.get("scenario_id", "?"))
    prediction = _prediction(predictions, sid, grid.num_waypoints if grid is not None else None) \
        if predictions else None
    out = render(sample, render_to, view, names, scale, waypoint, prediction, grid)
    click.echo(f"rendered sample {index} (scenario {sid}, {view} view) to {out}")

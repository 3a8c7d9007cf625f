"""occflow-data rasterize: WOMD record files or Argoverse 2 scenario directories -> a shard dataset (thin: flags ->
RasterizeJobConfig -> library)."""

from __future__ import annotations

from typing import Any

import click

from ..errors import OccflowError
from ..jobs.executors import EXECUTORS
from ..schema import GRID_PRESETS
from ..storage import FORMATS
from .options import is_quiet, quiet_option


def _grid_help() -> str:
    """What each preset is, from the presets themselves (docs/GRIDS.md): 'paper = 768 x 768 px over 120 m, ...'."""
    from ..schema import get_grid

    parts = []
    for name in GRID_PRESETS:
        g = get_grid(name)
        parts.append(f"{name} = {g.input_size} x {g.input_size} px over {g.extent_m:g} m ({g.pixels_per_meter:g} "
                     "px/m)")
    return ", ".join(parts)


GRID_HELP = _grid_help()


@click.command("rasterize")
@click.argument("inputs", nargs=-1)
@click.option("--out", "-o", type=click.Path(file_okay=False),
              help="Output dataset directory, or a dataset prefix URL of an object store (s3://bucket/prefix, gs://...).")
@click.option("--format", "fmt", type=click.Choice(FORMATS), help="Shard format (default zarr).")
@click.option("--grid", type=click.Choice(tuple(GRID_PRESETS)),
              help=f"Input grid preset: {GRID_HELP} (default paper; av2-paper / av2 for Argoverse 2). The "
                   "WOMD presets give the challenge's 256 x 256 ground truth over 80 m; challenge has 9x fewer input "
                   "pixels and trains much faster: the first try.")
@click.option("--workers", type=click.IntRange(min=1), help="Worker processes / local Ray CPUs (default 1: inline).")
@click.option("--executor", type=click.Choice(EXECUTORS), help="Run tasks in local processes or on Ray.")
@click.option("--address", help="Ray head HOST:PORT to connect to (ray executor; default: start a local Ray).")
@click.option("--strict/--no-strict", default=None, help="Stop at the first bad record instead of rejecting it.")
@click.option("--samples-per-shard", type=click.IntRange(min=1), help="Samples per shard (default 32).")
@click.option("--config", "config_file", type=click.Path(exists=True, dir_okay=False),
              help="JSON job config (keys of RasterizeJobConfig); flags given override it.")
@click.option("--gt-classes", help="Comma-separated agent classes that get ground truth: vehicles (always scored), "
              "pedestrians, cyclists (default vehicles).")
@click.option("--window-stride", type=click.IntRange(min=1),
              help="Rasterize scenes longer than 91 steps (training_20s, ~200 steps) as 91-step windows starting at "
                   "steps 0, N, 2N, ...: window steps start..start+10 are history and current, start+11..start+90 "
                   "the future; sample ids <id>-w<start>. Without it such scenes are rejected.")
@quiet_option
@click.pass_context
def rasterize(ctx: click.Context, inputs: tuple[str, ...], out: str | None, fmt: str | None, grid: str | None,
              workers: int | None, executor: str | None, address: str | None, strict: bool | None,
              samples_per_shard: int | None, config_file: str | None, gt_classes: str | None,
              window_stride: int | None) -> None:
    """Rasterize WOMD files (Scenario or tf.Example TFRecords, detected per file) or Argoverse 2 scenario
    directories into a dataset directory.

    INPUT: files, directories or quoted globs, local or in an object store: s3://bucket/key, gs://bucket/key or
    any fsspec URL (pip install 'occflow[cloud]'), streamed record by record; credentials come from the storage
    library's own chain (AWS_* variables, ~/.aws, an instance role; GOOGLE_APPLICATION_CREDENTIALS, gcloud's
    login) and are never written or logged; a URL holding a secret (user:password@, a signed URL) is refused.
    --out is a local directory or a prefix URL of a store that can create an object only if absent (s3://, gs://):
    each shard is uploaded whole as it completes, a task's manifest part last, metadata.json last of all, under a
    leased lock (.rasterize.lock under the prefix) that keeps a second run out (docs/SCALE.md).

    Detection: a file or object is a WOMD TFRecord, its record format taken from its first intact record; a local
    directory holding a scenario_*.parquet (and its log_map_archive_*.json) is an Argoverse 2 scenario; a
    directory of such directories (an AV2 split such as val/) stands for all of them; a glob matches both files
    and scenario directories. Argoverse 2 scenes need --grid av2-paper or av2 (6 waypoints, current step 49),
    WOMD ones paper or challenge; a dataset holds one of the two. An AV2 scene whose parquet stops at step 49
    (the test split: 50 timestamps, or 110 without rows after step 49) gives inputs only; any other step count is
    rejected with the layout expected.

    One task per input file, or per 256 AV2 scenario directories (of one parent, in sorted order); a rerun skips
    finished tasks and redoes unfinished or changed ones (an object's size and ETag / generation), so the command
    is idempotent and resumable after a crash. Bad records go to DIR/rejects.jsonl with their reasons; a scenario
    id given twice is kept from the first file (in path order) and record. A job whose inputs give no sample at
    all writes no dataset and exits 1.
    Test-split files (no future) give a dataset of inputs without ground truth (has_ground_truth false in
    metadata.json), for hope-predict; they cannot share a dataset with training or validation files.
    With --address, every Ray node must see a local --out and local INPUT files at the same paths (a shared
    filesystem); URL inputs and a URL --out each node reads and writes in the store, with its own credentials,
    so the nodes need share no disk.
    With -q, nothing prints but errors (no progress bar, no summary line).

    \b
    Examples:
      occflow-data rasterize 'womd/training.tfrecord-*' --out ds --format zarr --grid paper --workers 8
      occflow-data rasterize 'gs://waymo_open_dataset_motion_v_1_1_0/uncompressed/scenario/training/*' --out ds
      occflow-data rasterize 's3://my-bucket/womd/validation.tfrecord-*' --out val_ds
      occflow-data rasterize 'gs://waymo_open_dataset_motion_v_1_1_0/uncompressed/scenario/validation/*' \
          --out s3://my-bucket/datasets/womd_val --workers 8
      occflow-data rasterize a.tfrecord b.tfrecord --out ds --format webdataset --grid challenge
      occflow-data rasterize 'womd/testing.tfrecord-*' --out test_ds --grid paper --workers 8
      occflow-data rasterize 'womd/training_20s.tfrecord-*' --out ds20 --window-stride 50
      occflow-data rasterize av2/val --out av2_val --grid av2-paper --workers 8
      occflow-data rasterize --config job.json --workers 4 --executor ray --address 10.0.0.1:6379
    """
    from ..jobs import EmptyDatasetError, JobConfigError, RasterizeJobConfig, raster_config_from_dict, rasterize_dataset

    quiet = is_quiet(ctx)
    flags: dict[str, Any] = {
        "inputs": inputs or None, "out": out, "format": fmt, "grid": grid, "workers": workers, "executor": executor,
        "address": address, "strict": strict, "samples_per_shard": samples_per_shard, "window_stride": window_stride,
    }
    overrides = {k: v for k, v in flags.items() if v is not None}
    overrides["progress"] = not quiet
    try:
        if config_file is not None:
            base = RasterizeJobConfig.from_json_file(config_file, **overrides)
        else:
            if "inputs" not in overrides:
                raise click.UsageError("give INPUT files (or --config with inputs)")
            if "out" not in overrides:
                raise click.UsageError("give --out DIR (or --config with out)")
            base = RasterizeJobConfig.from_dict(overrides)
        if gt_classes is not None:
            raster = {**base.raster.to_metadata(), "gt_classes": gt_classes}
            base = RasterizeJobConfig.from_dict({**base.to_dict(), "raster": raster_config_from_dict(raster)})
        result = rasterize_dataset(base)
    except JobConfigError as e:
        raise click.ClickException(str(e)) from None
    except OccflowError as e:
        strict = base.strict and not isinstance(e, EmptyDatasetError)  # the record that stopped a --strict run
        raise click.ClickException(f"{'--strict: ' if strict else ''}{e}") from None
    if not quiet:
        click.echo(
            f"{result.out_dir}: {result.num_samples} samples in {result.num_shards} shards, "
            f"{result.num_rejects} rejected; {result.tasks_run} files rasterized, {result.tasks_skipped} already done; "
            f"{result.num_scenes} scenes in {result.seconds:.1f} s ({result.scenes_per_second:.2f} scenes/s)"
        )

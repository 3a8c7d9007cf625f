"""`occflow-data inspect shard PATH`: summarize a shard or dataset; `--render F.png` draws one sample."""

from __future__ import annotations

import itertools
from pathlib import Path

import click

from ..errors import OccflowError, ShardError
from .errors import ToolError


@click.group("inspect")
def inspect_group() -> None:
    """Look inside rasterized data.

    \b
    Examples:
      occflow-data inspect shard ds
      occflow-data inspect shard ds/shards/training.tfrecord-00000-of-01000-1a2b3c4d-00000.zarr --render s.png --index 3
    """


@inspect_group.command("shard")
@click.argument("path", type=click.Path(exists=True, path_type=Path))
@click.option("--render", "render_to", type=click.Path(dir_okay=False, path_type=Path), help="Draw a sample to this PNG.")
@click.option("--index", default=0, show_default=True, help="Sample to draw.")
@click.option("--max-samples", type=int, default=None, help="Statistics over at most this many samples.")
def shard(path: Path, render_to: Path | None, index: int, max_samples: int | None) -> None:
    """Counts, schema, per-channel occupancy and value ranges and sizes of PATH (a shard or a dataset directory).

    \b
    Examples:
      occflow-data inspect shard ds
      occflow-data inspect shard ds --render sample.png --index 0
    """
    from ..storage.inspect import is_dataset_dir
    from ..storage.shard import shard_format

    if not is_dataset_dir(path):
        try:
            shard_format(path)
        except ValueError:
            raise ToolError(f"{path}: neither a dataset directory (no metadata.json) nor a shard (*.zarr, *.tar)") \
                from None
    try:
        _inspect(path, render_to, index, max_samples)
    except (OccflowError, click.ClickException, OSError, MemoryError):
        raise
    except Exception as e:  # noqa: BLE001 - the zarr / tar / numpy layers tripping over a damaged shard
        raise ShardError(f"cannot read: {type(e).__name__}: {e}", path) from e


def _inspect(path: Path, render_to: Path | None, index: int, max_samples: int | None) -> None:
    from ..storage import open_dataset
    from ..storage.inspect import is_dataset_dir, iter_samples, summarize
    from ..storage.render import render_sample

    click.echo(summarize(path, max_samples=max_samples))
    if render_to is not None:
        if is_dataset_dir(path):
            ds = open_dataset(path)
            if not 0 <= index < len(ds):
                raise click.BadParameter(f"--index {index} outside 0..{len(ds) - 1}", param_hint="--index")
            sample = ds[index]
        else:
            sample = next(itertools.islice(iter_samples(path), index, None), None)
            if sample is None:
                raise click.BadParameter(f"--index {index}: the shard has fewer samples", param_hint="--index")
        click.echo(f"rendered sample {index} to {render_sample(sample, render_to)}")

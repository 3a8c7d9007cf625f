"""occflow-data: the click group; each command lives in its own module and stays thin."""

from __future__ import annotations

import logging

import click

from .._version import __version__
from .errors import Group, debug_option
from .evaluate import evaluate
from .inspect import inspect
from .options import QUIET_HELP
from .rasterize import rasterize
from .read import read
from .synth import synth
from .validate import validate


@click.group(cls=Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="occflow-data")
@click.option("-v", "--verbose", count=True, help="Log INFO messages (-vv: DEBUG); the default is warnings and errors.")
@click.option("-q", "--quiet", is_flag=True, help=QUIET_HELP + " Also accepted after the command name.")
@debug_option
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """Turn Waymo Open Motion Dataset (and Argoverse 2) scenes into occupancy-and-flow shards, check them and score
    predictions.

    Any failure is one line on stderr, "Error: ...", and an exit code: 1 bad input or data (naming file, record
    and reason), 2 usage, 3 a file that cannot be read or written, 70 a bug (docs/BAD_INPUT.md).

    \b
    Examples:
      occflow-data synth --out synth.tfrecord --scenarios 8 --seed 0
      occflow-data rasterize 'data/*.tfrecord*' --out ds --format zarr --grid paper --workers 2
      occflow-data validate ds
      occflow-data inspect ds --render sample.png
      occflow-data evaluate --shards ds --predictions sub/occupancy_flow_submission.binproto-00000-of-00001
    """
    level = logging.ERROR if quiet and not verbose else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger().setLevel(level)
    ctx.ensure_object(dict)
    ctx.obj.update(quiet=quiet, verbose=verbose)


for _command in (synth, read, rasterize, inspect, validate, evaluate):
    cli.add_command(_command)

"""occflow-data: the click group; each command lives in its own module and stays thin."""

from __future__ import annotations

import logging

import click

from .._version import __version__
from .errors import Group, debug_option


@click.group(cls=Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="occflow-data")
@click.option("-v", "--verbose", count=True, help="More log output (-vv for debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors; no progress bars.")
@debug_option
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """Turn Waymo Open Motion Dataset scenes into occupancy-and-flow shards, check them and score predictions.

    Any failure is one line on stderr, "Error: ...", and an exit code: 1 bad input or data (naming file, record
    and reason), 2 usage, 3 a file that cannot be read or written, 70 a bug (docs/BAD_INPUT.md).

    \b
    Examples:
      occflow-data synth --out synth.tfrecord --scenarios 8 --seed 0
      occflow-data rasterize 'data/*.tfrecord*' --out ds --format zarr --grid paper --workers 2
      occflow-data validate ds
      occflow-data inspect shard ds --render sample.png
      occflow-data evaluate --shards ds --predictions sub/occupancy_flow_submission.binproto-00000-of-00001
    """
    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose + 1, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    ctx.ensure_object(dict)
    ctx.obj["quiet"] = quiet


def _register() -> None:
    """Attach each command module's command to the group (modules are optional while under construction)."""
    import importlib

    for mod_name, attr in (
        ("synth", "synth"),
        ("read", "read"),
        ("rasterize", "rasterize"),
        ("inspect", "inspect_group"),
        ("validate", "validate"),
        ("evaluate", "evaluate"),
    ):
        try:
            mod = importlib.import_module(f"{__package__}.{mod_name}")
        except ModuleNotFoundError as e:
            if e.name != f"{__package__}.{mod_name}":
                raise
            continue
        cli.add_command(getattr(mod, attr))


_register()

"""`occflow-data synth`: write synthetic WOMD-like scenes as a TFRecord file."""

from __future__ import annotations

import logging
from pathlib import Path

import click

log = logging.getLogger(__name__)


@click.command("synth")
@click.option("--out", "out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="TFRecord file to write (replaced atomically).")
@click.option("--scenarios", "num", type=click.IntRange(min=1), default=8, show_default=True,
              help="Number of scenes.")
@click.option("--seed", type=int, default=0, show_default=True, help="Scene i of a seed is always the same.")
@click.option("--format", "fmt", type=click.Choice(["scenario", "tf_example"]), default="scenario",
              show_default=True, help="WOMD record format: Scenario protos or the tutorial's tf.Examples.")
def synth(out: Path, num: int, seed: int, fmt: str) -> None:
    """Write NUM synthetic WOMD-like scenes (91 steps, SDC, map, traffic lights) to a TFRecord file.

    \b
    Examples:
      occflow-data synth --out synth.tfrecord --scenarios 8 --seed 0
      occflow-data synth --out synth_tfexample.tfrecord --scenarios 8 --seed 0 --format tf_example
      occflow-data read synth.tfrecord
    """
    from ..synth import FORMAT_WRITERS, generate_scenario

    out.parent.mkdir(parents=True, exist_ok=True)
    n = FORMAT_WRITERS[fmt](out, (generate_scenario(seed, i) for i in range(num)))
    log.info("wrote %d %s records to %s", n, fmt, out)
    click.echo(f"{out}: {n} {fmt} records (seed {seed})")

"""`occflow-data synth`: write synthetic WOMD-like scenes as a TFRecord file, or Argoverse 2 scenario directories."""

from __future__ import annotations

import logging
from pathlib import Path

import click

log = logging.getLogger(__name__)

SPLITS = ("training", "testing", "training_20s")


@click.command("synth")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True,
              help="TFRecord file to write (replaced atomically); for --format av2 the directory to write the "
                   "scenario directories into.")
@click.option("--scenarios", "num", type=click.IntRange(min=1), default=8, show_default=True,
              help="Number of scenes.")
@click.option("--seed", type=int, default=0, show_default=True, help="Scene i of a seed is always the same.")
@click.option("--format", "fmt", type=click.Choice(["scenario", "tf_example", "av2"]), default="scenario",
              show_default=True, help="WOMD record format (Scenario protos or the tutorial's tf.Examples), or av2: "
                                      "Argoverse 2 motion-forecasting scenario directories.")
@click.option("--split", type=click.Choice(SPLITS), default="training", show_default=True,
              help="Record layout of a WOMD split: training (91 steps), testing (the test split: Scenarios of the "
                   "11 history + current steps, tf.Examples with every future field -1), training_20s "
                   "(201-step Scenarios). For av2: training (110 steps), testing (the 50 observed steps).")
def synth(out: Path, num: int, seed: int, fmt: str, split: str) -> None:
    """Write synthetic WOMD-like scenes (--scenarios of them: 91 steps, SDC, map, traffic lights) to a TFRecord
    file, or synthetic Argoverse 2 scenario directories (110 steps, an AV, a lane-segment map) into a directory.

    With --split testing the scenes are cut to what the test split holds (no future, so no ground truth); with
    --split training_20s they run on to 20 s (rasterize them with --window-stride).

    \b
    Examples:
      occflow-data synth --out synth.tfrecord --scenarios 8 --seed 0
      occflow-data synth --out synth_tfexample.tfrecord --scenarios 8 --seed 0 --format tf_example
      occflow-data synth --out synth_testing.tfrecord --scenarios 8 --split testing
      occflow-data synth --out av2_synth --scenarios 8 --format av2
      occflow-data read synth.tfrecord
    """
    from ..scenario.steps import history_only
    from ..synth import FORMAT_WRITERS, generate_long_scenario, generate_scenario

    if fmt == "av2":
        _synth_av2(out, num, seed, split)
        return
    if out.is_dir():
        raise click.BadParameter(f"{out} is a directory; a {fmt} TFRecord file is written there",
                                 param_hint="--out")
    if split == "training_20s" and fmt != "scenario":
        raise click.BadParameter("training_20s scenes exist only as Scenario protos (a tf.Example holds 91 steps)",
                                 param_hint="--split")
    make = {"training": generate_scenario, "testing": lambda s, i: history_only(generate_scenario(s, i)),
            "training_20s": generate_long_scenario}[split]
    out.parent.mkdir(parents=True, exist_ok=True)
    n = FORMAT_WRITERS[fmt](out, (make(seed, i) for i in range(num)))
    log.info("wrote %d %s %s records to %s", n, split, fmt, out)
    layout = "" if split == "training" else f" of the {split} layout"
    click.echo(f"{out}: {n} {fmt} records{layout} (seed {seed})")


def _synth_av2(out: Path, num: int, seed: int, split: str) -> None:
    from ..synth.av2 import SPLITS as AV2_SPLITS
    from ..synth.av2 import as_test_split, generate_av2_scene, write_av2_scenarios

    if split not in AV2_SPLITS:
        raise click.BadParameter(f"Argoverse 2 has no {split} layout; choose one of {AV2_SPLITS}", param_hint="--split")
    if out.exists() and not out.is_dir():
        raise click.BadParameter(f"{out} is a file; --format av2 writes scenario directories into a directory",
                                 param_hint="--out")
    scenes = (generate_av2_scene(seed, i) for i in range(num))
    n = write_av2_scenarios(out, (as_test_split(s) for s in scenes) if split == "testing" else scenes)
    log.info("wrote %d %s av2 scenario directories to %s", n, split, out)
    layout = "" if split == "training" else f" of the {split} layout"
    click.echo(f"{out}: {n} Argoverse 2 scenario directories{layout} (seed {seed})")

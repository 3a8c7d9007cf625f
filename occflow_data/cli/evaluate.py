"""`occflow-data evaluate`: official metrics of challenge submission files against a rasterized dataset."""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

import click

from ..errors import OccflowError

log = logging.getLogger(__name__)


@click.command("evaluate")
@click.option("--shards", "shards", type=click.Path(exists=True, file_okay=False, path_type=Path), required=True,
              help="Rasterized dataset directory (metadata.json, manifest.parquet, shards/).")
@click.option("--predictions", "predictions", multiple=True, required=True,
              type=click.Path(exists=True, path_type=Path),
              help="Submission file, or a directory of occupancy_flow_submission.binproto-* files; more may follow.")
@click.argument("more_predictions", nargs=-1, type=click.Path(exists=True, path_type=Path))
@click.option("--scenario-ids", "scenario_ids", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="Only these scenarios (one id a line, like testing_scenario_ids.txt); predictions outside fail.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object (means and per_scenario) instead.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Processes that decode and score (default: the CPU cores available); "
                   "the numbers do not depend on it.")
def evaluate(shards: Path, predictions: tuple[Path, ...], more_predictions: tuple[Path, ...],
             scenario_ids: Path | None, as_json: bool, workers: int | None) -> None:
    """Score challenge submission files (SPEC §4) against the ground truth in SHARDS.

    Scores each scenario that is both in the submission and in the dataset, reports the others, and prints
    the mean over scenarios of the official per-scenario metrics.

    \b
    Examples:
      occflow-data evaluate --shards ds --predictions sub/occupancy_flow_submission.binproto-00000-of-00001
      occflow-data evaluate --shards ds --predictions sub/ --json > metrics.json
      occflow-data evaluate --shards ds --predictions sub/ --workers 1
    """
    from ..metrics.evaluate import available_workers, evaluate_dataset
    from ..metrics.submission import read_scenario_ids

    try:
        ids = None if scenario_ids is None else read_scenario_ids(scenario_ids)
        result = evaluate_dataset(shards, list(predictions) + list(more_predictions), scenario_ids=ids,
                                  workers=workers or available_workers())
    except (OccflowError, ValueError) as e:
        raise click.ClickException(str(e)) from None
    if result.missing_predictions:
        log.warning("%d ground-truth scenarios have no prediction", len(result.missing_predictions))
    if result.unmatched_predictions:
        log.warning("%d predicted scenarios are not in %s", len(result.unmatched_predictions), shards)
    if as_json:
        json.dump(result.to_json(), sys.stdout)
        sys.stdout.write("\n")
    else:
        click.echo(result.format_table())
    if result.num_scored == 0:
        raise click.ClickException("no scenario of the submission is in the dataset")

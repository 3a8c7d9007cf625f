"""`occflow-data evaluate`: official metrics of challenge submission files against a rasterized dataset."""

from __future__ import annotations

import contextlib
import json
import logging
import sys
from pathlib import Path

import click

from ..errors import OccflowError
from .options import Progress, quiet_option
from .url_args import PathOrURL, fetched, shown

log = logging.getLogger(__name__)


@click.command("evaluate")
@click.option("--shards", "shards", type=PathOrURL(file_okay=False), required=True,
              help="Rasterized dataset directory (metadata.json, manifest.parquet, shards/), or its URL in an "
                   "object store (s3://bucket/prefix: the ground truth read by ranged reads).")
@click.option("--predictions", "predictions", multiple=True, required=True, type=PathOrURL(),
              help="Submission file, or a directory of occupancy_flow_submission.binproto-* files (local or a "
                   "URL); more may follow.")
@click.argument("more_predictions", nargs=-1, type=PathOrURL())
@click.option("--scenario-ids", "scenario_ids", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="Only these scenarios (one id a line, like testing_scenario_ids.txt); predictions outside fail.")
@click.option("--subset", "subset", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="Score only these scenarios (one id a line); the submission may hold more (checked, not scored).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object (means and per_scenario) instead.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Processes that decode and score (default: the CPU cores available); "
                   "the numbers do not depend on it.")
@quiet_option
def evaluate(shards: Path | str, predictions: tuple[Path | str, ...], more_predictions: tuple[Path | str, ...],
             scenario_ids: Path | None, subset: Path | None, as_json: bool, workers: int | None) -> None:
    """Score challenge submission files against the ground truth in SHARDS (docs/METRICS.md).

    Scores each scenario that is both in the submission and in the dataset, reports the others, and prints
    the mean over scenarios of the official per-scenario metrics. --subset scores some of the scenes.

    \b
    Examples:
      occflow-data evaluate --shards ds --predictions sub/occupancy_flow_submission.binproto-00000-of-00001
      occflow-data evaluate --shards ds --predictions sub/ --json > metrics.json
      occflow-data evaluate --shards ds --predictions sub/ --workers 1
      occflow-data evaluate --shards ds --predictions sub/ --subset some_ids.txt
      occflow-data evaluate --shards s3://my-bucket/datasets/womd_val --predictions s3://my-bucket/subs/run1/
    """
    from ..metrics.evaluate import available_workers, evaluate_dataset
    from ..metrics.submission import read_scenario_ids

    try:
        ids = None if scenario_ids is None else read_scenario_ids(scenario_ids)
        only = None if subset is None else read_scenario_ids(subset)
        with contextlib.ExitStack() as stack:
            local = [stack.enter_context(fetched(p)) for p in list(predictions) + list(more_predictions)]
            names = {k: v for _, n in local for k, v in n.items()}
            try:
                with Progress("evaluate", "scenario") as bar:
                    result = evaluate_dataset(shards, [p for p, _ in local], scenario_ids=ids,
                                              workers=workers or available_workers(), progress=bar, subset=only)
            except (OccflowError, ValueError) as e:
                raise click.ClickException(shown(str(e), names)) from None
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

"""`occflow-data read`: check WOMD TFRecord files and print one summary line per record."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click
import numpy as np

from ..errors import OccflowError
from ..schema.ids import id_for_log
from .errors import one_line


def scenario_summary(s) -> dict:
    """Counts that say what a scenario holds (for humans and --json)."""
    tr, cur = s.tracks, s.current_time_index
    types = np.bincount(tr.object_types.astype(np.int64), minlength=5)
    in_history = tr.valid[:, : cur + 1].any(axis=1)
    return {
        "record": s.source.record if s.source else None,
        "offset": s.source.offset if s.source else None,
        "format": s.source.format if s.source else None,
        "scenario_id": s.scenario_id,
        "steps": s.num_steps,
        "tracks": tr.num_objects,
        "valid_now": int(tr.valid[:, cur].sum()) if 0 <= cur < tr.num_steps else 0,
        "vehicles": int(types[1]),
        "pedestrians": int(types[2]),
        "cyclists": int(types[3]),
        "occluded": int((tr.valid.any(axis=1) & ~in_history).sum()),
        "sdc_index": s.sdc_index,
        "map_elements": s.map.num_elements,
        "map_points": s.map.num_points,
        "traffic_light_states": int(s.traffic_lights.valid.sum()),
    }


@click.command("read")
@click.argument("files", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="One JSON object per record (and per error) instead of text.")
@click.option("--no-validate", is_flag=True, help="Skip the scenario checks (SDC, 91 or 11 steps, finite values).")
def read(files: tuple[Path, ...], as_json: bool, no_validate: bool) -> None:
    """Read WOMD TFRecord files (either format, detected per file) or Argoverse 2 scenario directories (a scenario
    directory, or a split directory of them) and summarise every record.

    Exits with status 1 if any record is corrupt, unparseable or fails the scenario checks; each bad record is
    one "Error:" line on stderr naming the file, record, byte offset and reason.

    \b
    Examples:
      occflow-data read training.tfrecord-00000-of-01000
      occflow-data read --json data/*.tfrecord* | jq .tracks
      occflow-data read av2/val
    """
    from ..readers.av2 import iter_av2_scenarios
    from ..readers.av2_inputs import scenario_dirs_in
    from ..readers.womd import iter_scenarios

    failed = False
    for path in files:
        errors: list[OccflowError] = []
        if path.is_dir():
            dirs = scenario_dirs_in(path)
            if not dirs:
                raise click.BadParameter(f"{path} is a directory but no Argoverse 2 scenario directory (one holding "
                                         "a scenario_*.parquet), nor a directory of them", param_hint="FILES")
            scenarios = iter_av2_scenarios(dirs, on_error=errors.append, validate=not no_validate)
        else:
            scenarios = iter_scenarios(path, on_error=errors.append, validate=not no_validate)
        for s in scenarios:
            row = scenario_summary(s)
            where = s.source.path if path.is_dir() and s.source else path  # an AV2 scene: its parquet
            if as_json:
                click.echo(json.dumps({"path": str(where), **row}))
            else:
                click.echo(
                    f"{where} #{row['record']} @{row['offset']} [{row['format']}] {id_for_log(row['scenario_id'])}: "
                    f"{row['tracks']} tracks ({row['vehicles']} veh, {row['pedestrians']} ped, "
                    f"{row['cyclists']} cyc; {row['valid_now']} valid now, {row['occluded']} occluded), "
                    f"{row['steps']} steps, SDC {row['sdc_index']}, {row['map_elements']} map elements "
                    f"({row['map_points']} points), {row['traffic_light_states']} light states"
                )
        for e in errors:
            if as_json:
                click.echo(json.dumps(e.to_dict()))
            else:
                click.echo(f"Error: {one_line(str(e))}", err=True)
        failed = failed or bool(errors)
    if failed:
        sys.exit(1)

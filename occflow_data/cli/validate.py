"""`occflow-data validate DIR`: re-read a dataset and exit non-zero on any fault (naming shard and sample)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from .errors import one_line


@click.command("validate")
@click.argument("directory", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of text.")
def validate(directory: Path, as_json: bool) -> None:
    """Check a dataset DIRECTORY: metadata, manifest, shard checksums, every sample's checksum and schema.

    Exits 1 and names the shard and sample of every fault (one line each); a DIRECTORY that is not a dataset at
    all is one error line.

    \b
    Examples:
      occflow-data validate ds
      occflow-data validate ds --json > report.json
    """
    from ..storage import open_dataset, validate_dataset

    open_dataset(directory).close()  # not a dataset at all (no metadata, another schema): one line, exit 1
    report = validate_dataset(directory)
    if as_json:
        click.echo(json.dumps({
            "ok": report.ok, "samples": report.num_samples, "shards": report.num_shards,
            "checked": report.samples_checked, "has_ground_truth": report.has_ground_truth,
            "warnings": report.warnings,
            "faults": [{"shard": f.shard, "sample": f.sample, "reason": f.reason} for f in report.faults],
        }))
    else:  # the counts on stdout; each fault one "Error:" line on stderr
        head, *rest = report.summary().splitlines()
        click.echo(head)
        for line in rest:
            if line.startswith("FAULT "):
                click.echo(f"Error: {one_line(line[len('FAULT '):])}", err=True)
            else:
                click.echo(one_line(line))
    if not report.ok:
        sys.exit(1)

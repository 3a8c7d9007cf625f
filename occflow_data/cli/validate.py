"""`occflow-data validate DIR`: re-read a dataset and exit non-zero on any fault (naming shard and sample)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from .errors import one_line
from .options import Progress, quiet_option
from .url_args import PathOrURL, fetched, shown


@click.command("validate")
@click.argument("directory", type=PathOrURL(file_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of text.")
@quiet_option
def validate(directory: Path, as_json: bool) -> None:
    """Check a dataset DIRECTORY: metadata, manifest, shard checksums, every sample's checksum and schema.

    DIRECTORY may be a dataset prefix in an object store (s3://bucket/prefix, gs://...): its objects are copied
    to a temp directory first (validate reads every byte anyway), and messages name the URL.

    Exits 1 and names the shard and sample of every fault (one line each); a DIRECTORY that is not a dataset at
    all is one error line.

    \b
    Examples:
      occflow-data validate ds
      occflow-data validate ds --json > report.json
      occflow-data validate s3://my-bucket/datasets/womd_val
    """
    from ..dataset import open_dataset, validate_dataset

    open_dataset(directory).close()  # not a dataset at all (no metadata, another schema): one line, exit 1
    with fetched(directory) as (local, names), Progress("validate", "sample") as bar:
        report = validate_dataset(local, progress=bar)  # a URL: every object copied (validate reads every byte)
    if as_json:
        click.echo(json.dumps({
            "ok": report.ok, "samples": report.num_samples, "shards": report.num_shards,
            "checked": report.samples_checked, "has_ground_truth": report.has_ground_truth,
            "warnings": report.warnings,
            "faults": [{"shard": f.shard, "sample": f.sample, "reason": shown(f.reason, names)}
                       for f in report.faults],
        }))
    else:  # the counts on stdout; each fault one "Error:" line on stderr
        head, *rest = shown(report.summary(), names).splitlines()
        click.echo(head)
        for line in rest:
            if line.startswith("FAULT "):
                click.echo(f"Error: {one_line(line[len('FAULT '):])}", err=True)
            else:
                click.echo(one_line(line))
    if not report.ok:
        sys.exit(1)

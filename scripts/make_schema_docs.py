"""Regenerate the tables of docs/SCHEMA.md from occflow_data.schema.fields (the data metadata.json also carries).

    .venv/bin/python scripts/make_schema_docs.py           # rewrite the generated parts of docs/SCHEMA.md
    .venv/bin/python scripts/make_schema_docs.py --check   # exit 1 if they are stale (a test runs this)

Each generated part sits between `<!-- generated: NAME -->` and `<!-- end generated: NAME -->`; the prose around
them is written by hand.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from occflow_data.schema import CHALLENGE, GROUND_TRUTH, MANIFEST_FIELDS, PAPER
from occflow_data.schema.fields import describe_sample_keys

TARGET = Path(__file__).resolve().parents[1] / "docs" / "SCHEMA.md"


def _shape(shape: list) -> str:
    return "—" if not shape else "[" + ", ".join("N" if d is None else str(d) for d in shape) + "]"


def sample_keys_table() -> str:
    paper, chal = describe_sample_keys(PAPER), describe_sample_keys(CHALLENGE)
    rows = ["| key | dtype | shape (paper / challenge preset) | units | values | meaning |",
            "|---|---|---|---|---|---|"]
    for name, d in paper.items():
        shape = _shape(d["shape"])
        if chal[name]["shape"] != d["shape"]:
            shape += " / " + _shape(chal[name]["shape"])
        rows.append(f"| `{name}` | {d['dtype']} | {shape} | {d.get('units') or '—'} | {d.get('values', '—')} | "
                    f"{d['meaning']} |")
    rows.append("| `gt_pedestrians_*`, `gt_cyclists_*` | | | | | the same four, when rasterized with `--gt-classes` |")
    return "\n".join(rows)


def ground_truth_block() -> str:
    return "```json\n" + json.dumps(GROUND_TRUTH, indent=1) + "\n```"


def manifest_table() -> str:
    rows = ["| column | units | meaning |", "|---|---|---|"]
    rows += [f"| `{name}` | {f.units or '—'} | {f.meaning} |" for name, f in MANIFEST_FIELDS.items()]
    return "\n".join(rows)


PARTS = {"sample-keys": sample_keys_table, "ground-truth": ground_truth_block, "manifest": manifest_table}


def render(text: str) -> str:
    """`text` with every generated part replaced by its current content."""
    for name, fn in PARTS.items():
        pattern = re.compile(rf"(<!-- generated: {name} -->\n).*?(\n<!-- end generated: {name} -->)", re.S)
        if not pattern.search(text):
            raise SystemExit(f"{TARGET}: no '<!-- generated: {name} -->' ... '<!-- end generated: {name} -->' part")
        part = fn()
        text = pattern.sub(lambda m, part=part: m.group(1) + part + m.group(2), text)
    return text


if __name__ == "__main__":
    old = TARGET.read_text()
    new = render(old)
    if "--check" in sys.argv:
        sys.exit(0 if new == old else 1)
    TARGET.write_text(new)
    print(f"wrote {TARGET}")

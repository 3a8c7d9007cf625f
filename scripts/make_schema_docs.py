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
from occflow_data.schema import av2
from occflow_data.schema.fields import AV2_MANIFEST_FIELDS, describe_sample_keys, ground_truth_doc
from occflow_data.schema.grids import AV2_PAPER
from occflow_data.schema.timeline import AV2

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


def av2_keys_table() -> str:
    rows = ["| key | shape (av2-paper / av2 preset) | meaning |", "|---|---|---|"]
    for name, d in describe_sample_keys(AV2_PAPER).items():
        if name.startswith("gt_") or name in ("scenario_id", "input_2d"):
            shape = _shape(d["shape"]) + (" / [98, 256, 256]" if name == "input_2d" else "")
            rows.append(f"| `{name}` | {shape} | {d['meaning']} |")
    return "\n".join(rows)


def av2_ground_truth_block() -> str:
    doc = ground_truth_doc(AV2)
    return "```json\n" + json.dumps({"waypoints": doc["waypoints"], "occupancy": doc["occupancy"]}, indent=1) + \
        "\n```"


def av2_types_table() -> str:
    rows = ["| AV2 `object_type` | canonical type | drawn in / scored as | box length × width (m) | size from |",
            "|---|---|---|---|---|"]
    where = {"VEHICLE": "vehicle channels; `gt_vehicles_*`", "PEDESTRIAN": "pedestrian+cyclist channels; "
             "`gt_pedestrians_*`", "CYCLIST": "pedestrian+cyclist channels; `gt_cyclists_*`",
             "OTHER": "not drawn", "UNSET": "not drawn"}
    for name, t in av2.OBJECT_TYPES.items():
        rows.append(f"| `{name}` | {t.object_type.name} | {where[t.object_type.name]} | "
                    f"{t.length_m:g} × {t.width_m:g} | {t.size_source} |")
    return "\n".join(rows)


def av2_map_table() -> str:
    rows = ["| AV2 map | becomes | roadgraph type (`input_2d` channel) |", "|---|---|---|"]
    for name, t in av2.LANE_TYPES.items():
        rows.append(f"| lane segment, `lane_type` {name} | lane centre (derived from its boundaries) | `{t.name}` |")
    for name, t in av2.LANE_MARKS.items():
        what = "no line (an unpainted boundary)" if t is None else "road line"
        kind = "—" if t is None else ("none (only `road_all`)" if t.name == "UNKNOWN" else f"`{t.name}`")
        rows.append(f"| lane boundary, mark `{name}` | {what} | {kind} |")
    for name, (_, t) in av2.MAP_LAYERS.items():
        what = "road edge (the area's outline)" if name == "drivable_areas" else "crosswalk (edge1, then edge2 back)"
        rows.append(f"| `{name}` | {what} | `{t.name}` |")
    return "\n".join(rows)


def av2_unfilled() -> str:
    return ", ".join(f"`{n}`" for n in av2.unfilled_input_2d_channels())


def av2_manifest_table() -> str:
    rows = ["| column | units | meaning in an Argoverse 2 dataset |", "|---|---|---|"]
    rows += [f"| `{name}` | {f.units or '—'} | {f.meaning} |" for name, f in AV2_MANIFEST_FIELDS.items()]
    return "\n".join(rows)


PARTS = {"sample-keys": sample_keys_table, "ground-truth": ground_truth_block, "manifest": manifest_table,
         "av2-keys": av2_keys_table, "av2-ground-truth": av2_ground_truth_block, "av2-types": av2_types_table,
         "av2-map": av2_map_table, "av2-unfilled": av2_unfilled, "av2-manifest": av2_manifest_table}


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

"""Run one row of the HOPE report's Table 2 (the ablation) with hope-train, or list the rows and their switches.

    .venv/bin/python scripts/table2.py --list
    .venv/bin/python scripts/table2.py ROW --shards TRAIN --val-shards VAL --out RUN [more hope-train options]

ROW is 1..9 or a config name (table2-3-traced). The row's packaged config (hope_model/configs/table2-*.json:
Table 2's setting, 1/10 of the training set, 5 epochs, 80 m inputs = the challenge grid, plus the row's switches)
is handed to `hope-train --config`; every other option goes to hope-train as given and overrides the config (for a
smoke test: --preset tiny --max-steps 2 --batch-size 1 --num-workers 0).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo's packages, also from a bare checkout

from hope_model.config_files import describe, list_configs, load_config

SWITCHES = ("focal", "traced", "enriched_inputs", "latent", "st_decoder", "use_swin", "use_3d", "tta")


def rows() -> dict[int, str]:
    """Row number -> packaged config name."""
    return {int(n.split("-")[1]): n for n in list_configs() if n.startswith("table2-") and n.split("-")[1].isdigit()}


def row_config(row: str) -> str:
    """The config name of ROW (a number or a name); ValueError naming the rows."""
    table = rows()
    if row.isdigit() and int(row) in table:
        return table[int(row)]
    if row in table.values():
        return row
    raise ValueError(f"no Table 2 row {row!r}; rows: {', '.join(f'{k} ({v})' for k, v in sorted(table.items()))}")


def switches(name: str) -> dict[str, bool]:
    """The Table 2 switches of a row's resolved model."""
    from hope_model.model.registry import model_config

    model = load_config(name)["model"]
    cfg = model_config(model["variant"], model.get("preset", "paper"), model.get("grid") or "paper",
                       **model.get("overrides", {}))
    return {s: bool(getattr(cfg, s)) for s in SWITCHES}


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    if argv[0] == "--list":
        print("row  config                 " + " ".join(f"{s:>15}" for s in SWITCHES))
        for k, name in sorted(rows().items()):
            marks = " ".join(f"{'x' if v else '.':>15}" for v in switches(name).values())
            print(f"{k:>3}  {name:<22} {marks}")
        return 0
    try:
        name = row_config(argv[0])
    except ValueError as e:
        print(f"Error: {e}", file=sys.stderr)
        return 2
    on = [s for s, v in switches(name).items() if v]
    print(
        f"Table 2 row {name}: {describe(name)}\n  switches on: {', '.join(on) or 'none'}", file=sys.stderr, flush=True
    )
    cmd = [sys.executable, "-m", "hope_model.cli", "train", "--config", name, *argv[1:]]
    return subprocess.run(cmd).returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

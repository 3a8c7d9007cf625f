"""occflow's side of a cross-check with Waymo's metrics: a dataset's ground truth and a submission, as one .npz.

Runs in occflow's environment; scripts/official_metrics/score_npz.py then scores the file in the throwaway
environment of Waymo's code (README, "Install"), and `occflow-data evaluate` gives occflow's numbers to compare
(mean over scenarios of per-scenario metrics, docs/METRICS.md).

    .venv/bin/python scripts/official_metrics/export_scores_input.py --shards val --predictions val_submission \\
        --out val_scores_input.npz [--max-scenarios 100]
    .venv/bin/occflow-data evaluate --shards val --predictions val_submission --subset val_scores_input.ids.txt
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from occflow_data.metrics import GT_COLUMNS, PRED_KEYS, TRUE_KEYS, read_submission
from occflow_data.schema.sample import gt_key
from occflow_data.dataset import open_dataset


def export(shards: Path, predictions: Path, out: Path, max_scenarios: int | None) -> int:
    """Write `out` (ids [N] and, per key, true_<key> / pred_<key> [N, 8, 256, 256(, 2)]) and its ids as a list
    beside it; returns N."""
    subs = read_submission(predictions)
    ds = open_dataset(shards, columns=list(GT_COLUMNS))
    arrays: dict[str, list] = {"ids": []}
    for sample in ds:
        sid = sample["scenario_id"]
        if sid not in subs:
            continue
        pred = subs[sid]
        arrays["ids"].append(sid)
        for k in TRUE_KEYS:
            arrays.setdefault(f"true_{k}", []).append(np.asarray(sample[gt_key("vehicles", k)], np.float32))
        for k in PRED_KEYS:
            arrays.setdefault(f"pred_{k}", []).append(np.asarray(pred[k], np.float32))
        if max_scenarios and len(arrays["ids"]) >= max_scenarios:
            break
    if not arrays["ids"]:
        raise SystemExit(f"no scenario of {predictions} is in {shards}")
    np.savez_compressed(out, **{k: np.stack(v) if k != "ids" else np.array(v) for k, v in arrays.items()})
    ids_file(out).write_text("".join(f"{sid}\n" for sid in arrays["ids"]))
    return len(arrays["ids"])


def ids_file(out: Path) -> Path:
    """The scenario ids of an export, one a line (`occflow-data evaluate --subset` scores the same ones)."""
    return out.with_suffix(".ids.txt")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shards", type=Path, required=True, help="the rasterized dataset (with ground truth)")
    ap.add_argument("--predictions", type=Path, required=True, help="submission file or directory")
    ap.add_argument("--out", type=Path, required=True, help=".npz file to write")
    ap.add_argument("--max-scenarios", type=int, default=100, help="the first N scenarios only (~20 MB of arrays "
                    "each; default 100, 0: all)")
    args = ap.parse_args()
    n = export(args.shards, args.predictions, args.out, args.max_scenarios)
    print(f"{args.out}: {n} scenarios (ids in {ids_file(args.out)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

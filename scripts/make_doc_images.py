"""Regenerate the README's pictures (docs/images/) with occflow_data.viz: one scene's sample sheet at the paper
preset, and a model's prediction for it (compare frame, GIF over the 8 waypoints, overlay filmstrip).

    .venv/bin/python scripts/make_doc_images.py --scenario FILE.tfrecord --checkpoint demo_out/run_tiny_swin/last.pt

The README's pictures: the repository's real sample scene and the checkpoint `make demo` leaves.
    .venv/bin/python scripts/make_doc_images.py --cheap --out /tmp/images     # what the test runs

--checkpoint is a hope-train checkpoint (make demo and make demo-full leave one); the scene is rasterized at the
checkpoint's grid for the prediction and at the paper grid for the sheet. --cheap draws a synthetic scene and an
untrained tiny model at scale 1, in seconds, to check that the script works.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REAL_SCENE = ROOT / ".." / "shared" / "data" / "womd" / "motion_data_one_scenario.tfrecord"
SHEET_PANELS = ("vehicles", "speed", "velocity_y", "road", "traffic_lights", "gt_occupancy", "gt_flow")
WAYPOINT = 2  # the compare frame shown in the README: 3 s ahead


def _scene(args):
    from occflow_data.readers.womd import read_scenarios
    from occflow_data.synth import generate_scenario

    if args.cheap or args.scenario is None:
        return generate_scenario(0, 1)
    return read_scenarios(args.scenario)[0]


def _prediction(scenario, checkpoint: Path | None, cheap: bool) -> tuple[dict, dict, object]:
    """(sample at the model's grid, prediction arrays [8, ...], grid) of a HOPE checkpoint (untrained if cheap)."""
    import torch

    from hope_model import create_model
    from hope_model.inference.predict import load_model
    from hope_model.inference.tta import predict as predict_batch
    from occflow_data.raster import RasterConfig
    from occflow_data.raster.sample import rasterize_sample
    from occflow_data.schema import get_grid
    from occflow_data.torch_adapters import collate_samples

    if cheap:
        torch.manual_seed(0)
        model, grid_name = create_model("swin", "tiny", "challenge").eval(), "challenge"
    else:
        loaded = load_model(checkpoint)
        model, grid_name = loaded.model, loaded.model_args["grid"]
    grid = get_grid(grid_name)
    sample = rasterize_sample(scenario, grid, RasterConfig())
    with torch.no_grad():
        pred = predict_batch(model, collate_samples([sample]), tta=True, input_size=grid.input_size)
    return sample, {k: v[0].float().numpy() for k, v in pred.items()}, grid


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=Path, default=REAL_SCENE if REAL_SCENE.is_file() else None,
                    help="a WOMD TFRecord; its first scene is drawn (default: the shared real sample, if present)")
    ap.add_argument("--checkpoint", type=Path, help="hope-train checkpoint whose prediction is drawn")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    ap.add_argument("--cheap", action="store_true", help="synthetic scene, untrained model, scale 1 (for the test)")
    args = ap.parse_args(argv)
    if not args.cheap and args.checkpoint is None:
        ap.error("give --checkpoint (e.g. demo_out/run_tiny_swin/last.pt after make demo), or --cheap")

    from occflow_data import viz
    from occflow_data.raster import RasterConfig
    from occflow_data.raster.sample import rasterize_sample
    from occflow_data.schema import PAPER

    scenario = _scene(args)
    big = 1.0 if args.cheap else 1.5
    args.out.mkdir(parents=True, exist_ok=True)
    written = [viz.save_png(viz.render_sample(rasterize_sample(scenario, PAPER, RasterConfig()), SHEET_PANELS),
                            args.out / "sample_real_paper.png")]
    sample, pred, grid = _prediction(scenario, args.checkpoint, args.cheap)
    scene = viz.Scene.from_sample(sample, grid=grid)
    written.append(viz.save_png(viz.compare_frame(scene, WAYPOINT, pred, scale=big), args.out / "prediction_real.png"))
    written.append(viz.save_gif([viz.compare_frame(scene, k, pred, scale=1.0) for k in range(8)],
                                args.out / "prediction_real.gif"))
    written.append(viz.save_png(viz.filmstrip(scene, pred, scale=1.0), args.out / "prediction_real_filmstrip.png"))
    for p in written:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())

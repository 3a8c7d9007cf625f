"""Writing pictures: CPU seconds and bytes of one prediction frame as PNG (two zlib settings) and GIF frames.

    .venv/bin/python benchmarks/pictures.py [--repeats 5]

The frame is docs/images/prediction_real.png (a real scene's prediction picture, 1220 x 1363), decoded to RGB.
hope-predict and `occflow-data inspect` write 9 PNGs (8 waypoints and the filmstrip) and one 8-frame GIF per
pictured scene; viz.save_png writes zlib level 6, and the alternative PIL offers, optimize=True, is timed beside it.
Minimum CPU time of --repeats; the load average is printed.
"""

from __future__ import annotations

import argparse
import io
import os
import time
from pathlib import Path

from PIL import Image

FRAME = Path(__file__).resolve().parents[1] / "docs" / "images" / "prediction_real.png"


def best(fn, repeats: int) -> tuple[float, object]:
    """Minimum CPU seconds of fn() over `repeats` calls, and its last result."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.process_time()
        out = fn()
        times.append(time.process_time() - t0)
    return min(times), out


def png_bytes(image: Image.Image, **options) -> int:
    buf = io.BytesIO()
    image.save(buf, "PNG", **options)
    return len(buf.getvalue())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    image = Image.open(FRAME).convert("RGB")
    load = os.getloadavg()[0]
    for name, options in (("png, zlib level 6 (viz.save_png)", {"compress_level": 6}),
                          ("png, optimize=True", {"optimize": True})):
        seconds, size = best(lambda options=options: png_bytes(image, **options), args.repeats)
        print(f"{name:34s} {seconds * 1e3:7.1f} ms CPU  {size / 1e3:7.1f} KB")
    seconds, _ = best(lambda: image.convert("P", palette=Image.Palette.ADAPTIVE, colors=255), args.repeats)
    print(f"{'gif frame, adaptive palette':34s} {seconds * 1e3:7.1f} ms CPU")
    print(f"frame {image.size[0]} x {image.size[1]}; load {load:.2f} -> {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

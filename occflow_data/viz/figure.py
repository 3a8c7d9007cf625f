"""Panels (a titled image with legends under it) laid out in rows under a header: one figure, one PIL image."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from . import style

GAP = 10
TITLE_PX = 13


@dataclass
class Panel:
    """One picture of a figure: `image` uint8 RGB [H, W, 3], a title above it and legend strips (uint8) below."""

    title: str
    image: np.ndarray
    legends: list[np.ndarray] = field(default_factory=list)

    @property
    def width(self) -> int:
        return max([self.image.shape[1]] + [lg.shape[1] for lg in self.legends])

    @property
    def height(self) -> int:
        return TITLE_PX + 6 + self.image.shape[0] + sum(lg.shape[0] + 2 for lg in self.legends)


def _c(colour) -> tuple[int, int, int]:
    return tuple(int(round(c * 255)) for c in colour)


def _draw_panel(canvas: Image.Image, p: Panel, x: int, y: int) -> None:
    d = ImageDraw.Draw(canvas)
    d.text((x, y), p.title, fill=_c(style.TEXT), font=style.font(TITLE_PX))
    y += TITLE_PX + 6
    h, w = p.image.shape[:2]
    canvas.paste(Image.fromarray(np.ascontiguousarray(p.image)), (x, y))
    d.rectangle((x - 1, y - 1, x + w, y + h), outline=_c(style.PANEL_EDGE))
    y += h + 3
    for lg in p.legends:
        canvas.paste(Image.fromarray(np.ascontiguousarray(lg)), (x, y))
        y += lg.shape[0] + 2


def compose(rows: list[list[Panel]], header: str | None = None, footer: np.ndarray | None = None) -> Image.Image:
    """Rows of panels, left-aligned, each row as tall as its tallest panel; a header line on top, a footer strip
    (e.g. a shared legend) at the bottom."""
    rows = [r for r in rows if r]
    head_h = TITLE_PX + 12 if header else 0
    widths = [sum(p.width for p in r) + GAP * (len(r) - 1) for r in rows]
    width = max(widths + [footer.shape[1] if footer is not None else 0, 200]) + 2 * GAP
    height = head_h + sum(max(p.height for p in r) + GAP for r in rows) + GAP
    height += footer.shape[0] + GAP if footer is not None else 0
    canvas = Image.new("RGB", (width, height), _c(style.BACKGROUND))
    if header:
        ImageDraw.Draw(canvas).text((GAP, GAP // 2 + 2), header, fill=_c(style.TEXT), font=style.font(TITLE_PX + 1))
    y = head_h + GAP // 2
    for r in rows:
        x = GAP
        for p in r:
            _draw_panel(canvas, p, x, y)
            x += p.width + GAP
        y += max(p.height for p in r) + GAP
    if footer is not None:
        canvas.paste(Image.fromarray(np.ascontiguousarray(footer)), (GAP, y))
    return canvas


def save_png(image: Image.Image, path: str | Path) -> Path:
    """Write `image` as PNG (parent directories created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    image.save(path, compress_level=6)  # not optimize=True: ~5 % smaller, several times slower (BENCHMARKS.md)
    return path


def save_gif(frames: list[Image.Image], path: str | Path, seconds_per_frame: float = 0.6) -> Path:
    """Write an endlessly looping animated GIF of `frames` (one adaptive palette per frame); returns the path."""
    if not frames:
        raise ValueError("an animation needs at least one frame")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pal = [f.convert("P", palette=Image.Palette.ADAPTIVE, colors=255) for f in frames]
    pal[0].save(path, save_all=True, append_images=pal[1:], duration=int(seconds_per_frame * 1000), loop=0,
                optimize=False, disposal=1)
    return path

"""Legends drawn under a panel: colour bars with units, the history ramp, swatches of categories and marks."""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw

from . import style
from .layers import to_uint8

BAR_HEIGHT = 9
FONT_PX = 11


def _canvas(width: int, height: int) -> Image.Image:
    return Image.new("RGB", (width, height), tuple(int(c * 255) for c in style.BACKGROUND))


def _c(colour) -> tuple[int, int, int]:
    return tuple(int(round(c * 255)) for c in colour)


def nice_max(value: float, floor: float = 1.0) -> float:
    """The smallest of 1, 2, 2.5, 5 x 10^n that is >= value (and >= floor): a colour bar's end."""
    value = max(float(value), floor)
    exp = 10.0 ** math.floor(math.log10(value))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * exp >= value - 1e-9:
            return m * exp
    return 10.0 * exp


def colour_bar(width: int, cmap: str, vmin: float, vmax: float, label: str, ticks: int = 3) -> np.ndarray:
    """uint8 [H, width, 3]: a horizontal colour bar with `ticks` labelled values and `label` (name and units)."""
    f = style.font(FONT_PX)
    pad = 4
    bar_w = max(width - 2 * pad, 16)
    im = _canvas(width, BAR_HEIGHT + 2 * FONT_PX + 10)
    grad = style.apply_colormap(np.linspace(vmin, vmax, bar_w)[None].repeat(BAR_HEIGHT, 0), cmap, vmin, vmax)
    im.paste(Image.fromarray(to_uint8(grad)), (pad, 2))
    d = ImageDraw.Draw(im)
    d.rectangle((pad, 2, pad + bar_w - 1, 2 + BAR_HEIGHT - 1), outline=_c(style.PANEL_EDGE))
    for i in range(ticks):
        frac = i / max(ticks - 1, 1)
        x = pad + frac * (bar_w - 1)
        v = vmin + frac * (vmax - vmin)
        d.line((x, 2 + BAR_HEIGHT, x, 4 + BAR_HEIGHT), fill=_c(style.TEXT))
        anchor = "la" if i == 0 else ("ra" if i == ticks - 1 else "ma")
        d.text((x, 5 + BAR_HEIGHT), f"{v:g}", fill=_c(style.TEXT), font=f, anchor=anchor)
    d.text((width / 2, 6 + BAR_HEIGHT + FONT_PX), label, fill=_c(style.FAINT_TEXT), font=f, anchor="ma")
    return np.asarray(im)


def history_bar(width: int, num_steps: int = 11, seconds: float = 1.0) -> np.ndarray:
    """uint8: the history ramp, oldest (left, -1 s) to now (right, 0 s)."""
    f = style.font(FONT_PX)
    pad = 4
    bar_w = max(width - 2 * pad, 16)
    im = _canvas(width, BAR_HEIGHT + 2 * FONT_PX + 10)
    lut = style.colormap_lut("history", num_steps)
    idx = np.minimum((np.arange(bar_w) * num_steps) // bar_w, num_steps - 1)
    im.paste(Image.fromarray(to_uint8(lut[idx][None].repeat(BAR_HEIGHT, 0))), (pad, 2))
    d = ImageDraw.Draw(im)
    d.text((pad, 5 + BAR_HEIGHT), f"-{seconds:g} s", fill=_c(style.TEXT), font=f, anchor="la")
    d.text((pad + bar_w - 1, 5 + BAR_HEIGHT), "now", fill=_c(style.TEXT), font=f, anchor="ra")
    d.text((width / 2, 6 + BAR_HEIGHT + FONT_PX), "agents over the history (10 Hz)", fill=_c(style.FAINT_TEXT),
           font=f, anchor="ma")
    return np.asarray(im)


# Swatch kinds: "fill" a square, "line" a short thick line, "outline" a square's edge, "sdc" the SDC triangle,
# "dash" a dashed line, "arrow" an arrow, "ramp" a wider box fading from the background to the colour.
def swatches(width: int, entries: list[tuple[str, tuple, str]]) -> np.ndarray:
    """uint8: labelled swatches (label, colour, kind), wrapped to `width`."""
    f = style.font(FONT_PX)
    box, gap, row_h = 10, 10, FONT_PX + 6
    items, x, y = [], 4, 2
    for label, colour, kind in entries:
        w = (3 * box if kind == "ramp" else box) + 4 + int(f.getlength(label))
        if x + w > width - 2 and x > 4:
            x, y = 4, y + row_h
        items.append((x, y, label, colour, kind))
        x += w + gap
    im = _canvas(width, y + row_h + 2)
    d = ImageDraw.Draw(im)
    for x, y, label, colour, kind in items:
        c = _c(colour)
        x1, y1 = x + (3 * box if kind == "ramp" else box) - 1, y + 2 + box - 1
        if kind == "ramp":
            a = np.linspace(0.0, 1.0, x1 - x + 1, dtype=np.float32)[None, :, None]
            ramp = np.asarray(style.BACKGROUND, np.float32) * (1 - a) + np.asarray(colour, np.float32) * a
            im.paste(Image.fromarray(to_uint8(np.repeat(ramp, box, 0))), (x, y + 2))
            d.rectangle((x, y + 2, x1, y1), outline=_c(style.PANEL_EDGE))
        elif kind == "fill":
            d.rectangle((x, y + 2, x1, y1), fill=c, outline=_c(style.PANEL_EDGE))
        elif kind == "outline":
            d.rectangle((x, y + 2, x1, y1), outline=c, width=2)
        elif kind == "line":
            d.line((x, y + 2 + box // 2, x1, y + 2 + box // 2), fill=c, width=3)
        elif kind == "dash":
            for s in range(x, x1, 4):
                d.line((s, y + 2 + box // 2, min(s + 2, x1), y + 2 + box // 2), fill=c, width=1)
        elif kind == "arrow":
            m = y + 2 + box // 2
            d.line((x, m, x1, m), fill=c, width=1)
            d.polygon([(x1, m), (x1 - 4, m - 3), (x1 - 4, m + 3)], fill=c)
        elif kind == "sdc":
            d.polygon([(x + box / 2, y + 2), (x, y1), (x1, y1)], fill=_c(style.SDC_FILL), outline=_c(style.SDC_LINE))
        d.text((x1 + 5, y + 1), label, fill=_c(style.TEXT), font=f)
    return np.asarray(im)

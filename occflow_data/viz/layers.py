"""Raster layers, painted one over another on a float RGB image: road, history, occupancy, flow, attributes.

Every function takes masks or values already fitted to the image (see frame.fit) and returns a new image.
"""

from __future__ import annotations

import numpy as np

from . import style


def blank(size: int) -> np.ndarray:
    """A background-coloured float RGB [size, size, 3]."""
    return np.broadcast_to(np.asarray(style.BACKGROUND, np.float32), (size, size, 3)).copy()


def paint(img: np.ndarray, alpha: np.ndarray, colour) -> np.ndarray:
    """`colour` (RGB tuple or [H, W, 3]) over `img` with opacity `alpha` ([H, W] bool or in [0, 1])."""
    a = np.clip(np.asarray(alpha, np.float32), 0.0, 1.0)[..., None]
    return img * (1.0 - a) + np.asarray(colour, np.float32) * a


def road(img: np.ndarray, road_all: np.ndarray | None, road_edge: np.ndarray | None = None) -> np.ndarray:
    """The map under everything: every road element light grey, road edges a darker grey."""
    if road_all is not None:
        img = paint(img, road_all, style.ROAD)
    if road_edge is not None:
        img = paint(img, road_edge, style.ROAD_EDGE)
    return img


def last_step(stack: np.ndarray) -> np.ndarray:
    """int16 [H, W]: 1 + the last step t of a [T, H, W] stack that is non-zero there, 0 where none is."""
    occupied = np.asarray(stack) != 0
    t_n = occupied.shape[0]
    # argmax over the reversed steps finds the last occupied one; rows with none are masked after.
    last = t_n - np.argmax(occupied[::-1], axis=0)
    return np.where(occupied.any(axis=0), last, 0).astype(np.int16)


def history(img: np.ndarray, last: np.ndarray, num_steps: int) -> np.ndarray:
    """Agents over the history: each pixel in the ramp colour of the last step it was occupied (light = oldest)."""
    lut = style.colormap_lut("history", max(num_steps, 2))
    colours = lut[np.clip(last - 1, 0, num_steps - 1)]
    return paint(img, last > 0, colours)


def occupancy(img: np.ndarray, observed: np.ndarray | None, occluded: np.ndarray | None) -> np.ndarray:
    """Observed (blue) and occluded (vermillion) occupancy, each with its value in [0, 1] as opacity.

    Where both are non-zero (a prediction's two probabilities) each cell shows the larger one in its colour, so
    two translucent hues never blend into a grey that reads as neither."""
    if observed is None or occluded is None:
        one, colour = (observed, style.OBSERVED) if occluded is None else (occluded, style.OCCLUDED)
        return img if one is None else paint(img, one, colour)
    obs_wins = (observed >= occluded)[..., None]
    colour = np.where(obs_wins, np.asarray(style.OBSERVED, np.float32), np.asarray(style.OCCLUDED, np.float32))
    return paint(img, np.maximum(observed, occluded), colour)


def values(img: np.ndarray, v: np.ndarray, where: np.ndarray, cmap: str, vmin: float, vmax: float) -> np.ndarray:
    """Values `v` on colour map `cmap` where `where` (bool or opacity) is set."""
    return paint(img, where, style.apply_colormap(v, cmap, vmin, vmax))


def to_uint8(img: np.ndarray) -> np.ndarray:
    """float RGB in [0, 1] -> uint8."""
    return (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)

"""Where a picture's pixels are: a square view of the input or output grid at `scale` image pixels per output cell.

Every panel of a figure uses the same scale, so 1 m is the same length in all of them: a paper-preset input (120 m)
is drawn 1.5 times as wide as the 80 m output grid it contains.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..schema.grids import OUTPUT_PIXELS_PER_METER, OUTPUT_SIZE, SDC_COL, SDC_ROW, GridPreset


@dataclass(frozen=True)
class Frame:
    """A square view.

    Attributes:
        cells: side length in output cells (256 for the output grid, 256 + 2 * margin for an input grid).
        margin: output cells between the view's edge and the output region (0 for the output grid).
        scale: image pixels per output cell.
    """

    cells: int
    margin: int
    scale: float

    @classmethod
    def output(cls, scale: float) -> Frame:
        """The 80 m output grid."""
        return cls(OUTPUT_SIZE, 0, scale)

    @classmethod
    def input(cls, grid: GridPreset, scale: float) -> Frame:
        """The whole input grid of `grid`."""
        return cls(OUTPUT_SIZE + 2 * grid.margin, grid.margin, scale)

    @property
    def size(self) -> int:
        """Image side in pixels."""
        return int(round(self.cells * self.scale))

    @property
    def pixels_per_meter(self) -> float:
        return self.scale * OUTPUT_PIXELS_PER_METER

    @property
    def extent_m(self) -> float:
        return self.cells / OUTPUT_PIXELS_PER_METER

    def cell_to_px(self, row: np.ndarray | float, col: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Image (x, y) of output-cell (row, col) centres (output-grid cell coordinates, may lie in the margin)."""
        f = self.size / self.cells
        return (np.asarray(col) + self.margin + 0.5) * f, (np.asarray(row) + self.margin + 0.5) * f

    @property
    def sdc_px(self) -> tuple[float, float]:
        """Image (x, y) of the SDC (centre of output cell (192, 128))."""
        x, y = self.cell_to_px(SDC_ROW, SDC_COL)
        return float(x), float(y)

    def output_region_px(self) -> tuple[int, int, int, int]:
        """Image (x0, y0, x1, y1) of the output region's outer edges."""
        f = self.size / self.cells
        a, b = self.margin * f, (self.margin + OUTPUT_SIZE) * f
        return int(round(a)), int(round(a)), int(round(b)) - 1, int(round(b)) - 1


def fit(img: np.ndarray, size: int, masks: bool = False) -> np.ndarray:
    """Resize a square [n, n(, C)] image to [size, size(, C)]: area-averaged down (max-pooled for `masks` when the
    factor is an integer, so thin lines survive), nearest-neighbour up (cells stay crisp)."""
    n = img.shape[0]
    if n == size:
        return img
    if n > size:
        if masks and n % size == 0:
            f = n // size
            return img.reshape(size, f, size, f, *img.shape[2:]).max(axis=(1, 3))
        out = cv2.resize(img.astype(np.float32), (size, size), interpolation=cv2.INTER_AREA)
        return (out > 0) if masks else out
    if size % n == 0:
        f = size // n
        return np.repeat(np.repeat(img, f, axis=0), f, axis=1)
    out = cv2.resize(img.astype(np.uint8 if masks else np.float32), (size, size), interpolation=cv2.INTER_NEAREST)
    return out.astype(bool) if masks else out

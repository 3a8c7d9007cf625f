"""Sparse 3D voxels from per-pixel 6-bit feature codes: the one place that turns codes into (coords, feats).

Bit k of a code is feature k of INPUT_3D_FEATURES. The rasterizer builds codes from its drawn layers and the shard
decoder from stored code maps; both get their SPEC §5 arrays from `voxels_from_codes`.
"""

from __future__ import annotations

import numpy as np

from .channels import INPUT_3D_FEATURES

NUM_FEATURES = len(INPUT_3D_FEATURES)
# Row c holds the 6 features of code c; the same table as one 24-byte item per code, so a voxel is one gather.
CODE_FEATURES = ((np.arange(1 << NUM_FEATURES)[:, None] >> np.arange(NUM_FEATURES)) & 1).astype(np.float32)
_CODE_ROWS = CODE_FEATURES.view(np.dtype((np.void, CODE_FEATURES.strides[0]))).reshape(-1)
# One coords row (t, row, col) with (row, col) as a single 8-byte field, to copy pixel positions as one item.
_VOXEL = np.dtype({"names": ["t", "row_col"], "formats": [np.int32, np.uint64], "offsets": [0, 4], "itemsize": 12})


def voxels_from_codes(codes: np.ndarray, pixels: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Voxels of the non-zero codes.

    Args:
        codes: uint8 [T, U] code of each listed pixel at each step (values < 64).
        pixels: int [U] flat raster index (row * width + col) of each listed pixel, increasing.
        width: raster width in pixels.

    Returns:
        coords: int32 [N, 3] (t, row, col), sorted by (t, row, col); feats: float32 [N, 6] 0/1.
    """
    present = codes != 0  # [T, U]
    counts = np.count_nonzero(present, axis=1)
    row_col = np.empty((len(pixels), 2), np.int32)
    np.divmod(pixels, width, out=(row_col[:, 0], row_col[:, 1]), casting="unsafe")
    row_col = row_col.view(np.uint64).reshape(-1)
    n = int(counts.sum())
    coords = np.empty((n, 3), np.int32)
    feats = np.empty((n, NUM_FEATURES), np.float32)
    coord_rows = coords.reshape(-1).view(_VOXEL)
    feat_rows = feats.view(_CODE_ROWS.dtype).reshape(-1)
    start = 0
    for t in range(codes.shape[0]):
        stop = start + int(counts[t])
        coord_rows["t"][start:stop] = t
        coord_rows["row_col"][start:stop] = row_col[present[t]]
        # mode="clip" (codes are < 64) lets take write straight into `out` instead of a buffer.
        np.take(_CODE_ROWS, codes[t][present[t]], out=feat_rows[start:stop], mode="clip")
        start = stop
    return coords, feats

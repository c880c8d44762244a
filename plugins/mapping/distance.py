"""The exact Euclidean distance transform every plugin uses, reproducible to the bit.

`cv2.distanceTransform` (DIST_L2, DIST_MASK_PRECISE) is exact in value but not in its last bit:
its float32 results differ by one ulp from run to run depending on where the arrays happen to
lie in memory (measured: OpenCV 5.1, 52 of 10,201 cells of a 101 x 101 grid differ between two
buffer offsets). A likelihood field or a clearance test built on it then makes two runs of the
same seed drift apart. Exact distances are square roots of integers (squared cell offsets), so
rounding the square to the nearest integer and taking the root again removes the noise: the
result is the correctly rounded float32 of sqrt(n), the same in every process.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

__all__ = ["distance_cells", "distance_to_zero"]

#: Above this distance [cells] OpenCV's one-ulp noise could move d**2 by half an integer
#: (relative 1.2e-7 x d**2 >= 0.25 near d = 1440): such grids go to scipy's exact transform.
_ROUNDING_SAFE_CELLS = 1400.0


def distance_to_zero(src: np.ndarray) -> np.ndarray:
    """float32 (H, W): Euclidean distance [cells] from each cell's centre to the centre of the
    nearest zero cell of `src` (any array; non-zero cells are the ones measured), as
    `cv2.distanceTransform(src, DIST_L2, DIST_MASK_PRECISE)` gives it, but the same bits in
    every run. A grid without zero cells gives OpenCV's large constant everywhere."""
    src = np.ascontiguousarray(src)
    if src.dtype != np.uint8:
        src = (src != 0).astype(np.uint8)
    d = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    if not (src == 0).any():
        return d
    if d.size and float(d.max()) > _ROUNDING_SAFE_CELLS:
        return ndimage.distance_transform_edt(src).astype(np.float32)
    sq = np.square(d, dtype=np.float64)        # exact: a float32 squared fits a float64
    np.rint(sq, out=sq)
    np.sqrt(sq, out=sq)
    return sq.astype(np.float32)


def distance_cells(targets: np.ndarray) -> np.ndarray:
    """float32 (H, W): Euclidean distance [cells] from each cell's centre to the nearest `True`
    cell of the boolean mask `targets` (`inf` everywhere when there is none); reproducible."""
    targets = np.asarray(targets, dtype=bool)
    if not targets.any():
        return np.full(targets.shape, np.inf, dtype=np.float32)
    # Outside the bounding box of the non-target cells every cell is a target (distance 0),
    # and the box grown by one cell holds the nearest target of every cell inside: clamping
    # a farther target onto the ring around the box only brings it nearer. So a map that is
    # mostly unknown (an obstacle to a planner) costs only its known part.
    rows = np.flatnonzero(~targets.all(axis=1))
    out = np.zeros(targets.shape, dtype=np.float32)
    if rows.size == 0:
        return out
    cols = np.flatnonzero(~targets.all(axis=0))
    h, w = targets.shape
    r0, r1 = max(int(rows[0]) - 1, 0), min(int(rows[-1]) + 2, h)
    c0, c1 = max(int(cols[0]) - 1, 0), min(int(cols[-1]) + 2, w)
    box = targets[r0:r1, c0:c1]
    out[r0:r1, c0:c1] = distance_to_zero(np.where(box, np.uint8(0), np.uint8(1)))
    return out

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

__all__ = ["bounding_box", "distance_cells", "distance_to_zero"]

#: Above this distance [cells] OpenCV's one-ulp noise could move d**2 by half an integer
#: (relative 1.2e-7 x d**2 >= 0.25 near d = 1440): such grids go to scipy's exact transform.
_ROUNDING_SAFE_CELLS = 1400.0


def bounding_box(mask: np.ndarray, margin: int = 0, align: int = 1) -> tuple[int, int, int, int] | None:
    """(row0, col0, rows, cols): the bounding box of the True cells of the 2D `mask`, grown by
    `margin` cells, its edges moved out to multiples of `align`, clipped to the mask; None when
    no cell is True. The windows the plugins work on (a map is mostly unknown) come from here."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    r0 = max(0, (int(rows[0]) - margin) // align * align)
    c0 = max(0, (int(cols[0]) - margin) // align * align)
    r1 = min(h, -(-(int(rows[-1]) + 1 + margin) // align) * align)
    c1 = min(w, -(-(int(cols[-1]) + 1 + margin) // align) * align)
    return r0, c0, r1 - r0, c1 - c0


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
    out = np.zeros(targets.shape, dtype=np.float32)
    window = bounding_box(~targets, margin=1)
    if window is None:
        return out
    r0, c0, h, w = window
    box = targets[r0:r0 + h, c0:c0 + w]
    out[r0:r0 + h, c0:c0 + w] = distance_to_zero(np.where(box, np.uint8(0), np.uint8(1)))
    return out

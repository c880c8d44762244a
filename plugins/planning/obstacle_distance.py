"""The obstacle distance grid (course section II-C-1-a) with `cv2.distanceTransform`."""

from __future__ import annotations

import math

import numpy as np

from botlab.plugins.mapping.distance import distance_cells

__all__ = ["distance_cells", "obstacle_distance", "obstacle_mask"]


def obstacle_mask(cells, unknown_is_obstacle: bool = True, occupied_threshold: int = 0) -> np.ndarray:
    """Boolean (H, W): the obstacle cells of a log-odds grid.

    A cell is an obstacle when its log-odds > `occupied_threshold`, or, with
    `unknown_is_obstacle`, when it is exactly 0 (unknown). The defaults give the course's
    ObstacleDistanceGrid rule: occupied if log-odds >= 0, free only if < 0.
    """
    arr = np.asarray(cells)
    if arr.ndim != 2:
        raise ValueError(f"cells must be a 2D (rows, cols) log-odds grid, got shape {arr.shape}")
    mask = arr > occupied_threshold
    if unknown_is_obstacle:
        mask |= arr == 0
    return mask


def obstacle_distance(cells, resolution: float, unknown_is_obstacle: bool = True,
                      occupied_threshold: int = 0) -> np.ndarray:
    """float32 (H, W): the Euclidean distance [m] from each cell's centre to the centre of the
    nearest obstacle cell (0 on obstacles), from the log-odds grid `cells` (row = y) of
    `resolution` [m/cell]. Obstacles as in `obstacle_mask`. Cells beyond the grid are not
    obstacles; a grid without any obstacle cell gives `inf` everywhere.

    Exact and reproducible (`plugins.mapping.distance`: cv2.distanceTransform, DIST_L2 with
    DIST_MASK_PRECISE, its last-bit noise removed).
    """
    res = float(resolution)
    if not (res > 0 and math.isfinite(res)):
        raise ValueError(f"resolution [m/cell] must be positive and finite, got {resolution!r}")
    dist = distance_cells(obstacle_mask(cells, unknown_is_obstacle, occupied_threshold))
    dist *= np.float32(res)
    return dist

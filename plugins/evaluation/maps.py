"""How well an occupancy map matches the true walls, cell for cell.

Both grids share geometry (same shape, origin, resolution). `precision`: the fraction of the
map's occupied cells that lie within `tolerance_cells` of a true wall cell. `recall`: the fraction
of the true wall-surface cells the robot could have seen (true wall cells next to a cell the map
knows is free) that have a mapped occupied cell within `tolerance_cells`.
"""

from __future__ import annotations

import cv2
import numpy as np


def map_accuracy(map_cells: np.ndarray, true_occupied: np.ndarray, tolerance_cells: int = 1,
                 occupied_threshold: int = 0) -> dict:
    """{"precision", "recall", "occupied_cells", "surface_cells"} (see the module docstring)."""
    mapped = np.asarray(map_cells).astype(np.int16) > occupied_threshold
    known_free = np.asarray(map_cells).astype(np.int16) < 0
    truth = np.asarray(true_occupied, dtype=bool)
    k = 2 * tolerance_cells + 1
    kernel = np.ones((k, k), np.uint8)
    near_truth = cv2.dilate(truth.astype(np.uint8), kernel) > 0
    near_mapped = cv2.dilate(mapped.astype(np.uint8), kernel) > 0
    next_to_free = cv2.dilate(known_free.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    surface = truth & next_to_free
    n_occ, n_surf = int(mapped.sum()), int(surface.sum())
    return {
        "precision": float((mapped & near_truth).sum() / n_occ) if n_occ else 0.0,
        "recall": float((surface & near_mapped).sum() / n_surf) if n_surf else 0.0,
        "occupied_cells": n_occ,
        "surface_cells": n_surf,
        "tolerance_cells": tolerance_cells,
    }

"""Frontier detection on a log-odds occupancy grid (course section II-C-2-a), vectorised.

Description
    A *frontier cell* is an unknown cell 8-adjacent to a free cell (the course's
    `is_frontier_cell()`: log-odds 0 with a neighbour below 0). Frontier cells are grouped into
    frontiers by 8-connected components (`cv2.connectedComponents`), and frontiers
    shorter than `min_length` (cells x resolution, as the course's `find_map_frontiers` measures
    it, default `MIN_FRONTIER_LENGTH` = 0.35 m) are dropped.

    Each frontier also gets a *goal point*: where a robot should drive to look past it. It is
    the free cell nearest the frontier's centroid among the free cells that

    * keep `clearance` [m] from every cell that is not free (occupied *and* unknown count as
      obstacles, as in the course's obstacle-distance grid, where only log-odds < 0 is free),
      measured centre to centre (Euclidean, exact);
    * are connected to a free cell that touches the frontier through free cells (8-connected)
      inside the frontier's neighbourhood (its bounding box grown by `goal_radius`), so a goal
      is not on the far side of a wall from its frontier;
    * lie within `goal_radius` [m] of one of this frontier's cells (default `clearance +
      max(clearance, 1.5 cells)`: a clearance-keeping cell cannot be nearer to the frontier's
      unknown cells than `clearance`); two frontiers close together may share a goal;
    * when `robot_xy` is given, are connected to the robot through clearance-keeping free cells
      (8-connected), so a planner with that robot radius can reach them.

    `goal` is None when no cell qualifies: a frontier seen through a gap narrower than the
    robot, behind a wall, or too close to the unknown for a goal with that clearance.

Inputs
    `cells`: (height, width) integer log-odds, row = y, column = x; `origin` (x, y) [m] of cell
    (0, 0)'s lower-left corner; `resolution` [m per cell] (the `OccupancyGrid` conventions).

Outputs
    A list of `Frontier` records in raster order (row, then column) of their first cell. All
    coordinates are world / map frame metres; cell indices are (ix, iy) = (column, row).

Failure modes
    Bad arguments (not a 2D integer array, non-positive resolution) raise ValueError. No
    frontier (a fully explored closed room, an empty map) is an empty list, not an error.

Cost
    The work is done on the bounding box of the free cells (plus 2 cells), so a course grid of
    800 x 800 cells with a maze-sized known area costs about the same as that area alone (under
    1 ms here); free space over the whole 800 x 800 grid costs about 3-5 ms (2 cores). Clearance
    is an erosion by a disc (exact, centre to centre) up to 10 cells, an exact distance transform
    beyond; reachability one connected-components pass; each goal a search in a window around
    its frontier.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from botlab.plugins.mapping.distance import distance_to_zero

__all__ = ["MIN_FRONTIER_LENGTH", "REACHED_POSITION_THRESHOLD", "Frontier", "FrontierWeights", "GridFrontiers",
           "best_frontier", "explored_fraction", "find_frontiers", "frontier_score"]

#: Frontiers shorter than this are ignored [m] (course `find_map_frontiers` minFrontierLength).
MIN_FRONTIER_LENGTH = 0.35
#: A goal counts as reached within this distance [m] (course kReachedPositionThreshold).
REACHED_POSITION_THRESHOLD = 0.05
#: Crop margin around the free cells [cells]: frontier cells lie 1 cell outside the free area, and
#: one more ring of non-free cells keeps the distance fields exact inside the crop.
_CROP_PAD = 2


@dataclass(frozen=True, eq=False)
class Frontier:
    """One connected frontier.

    `cells` ((N, 2) int64): the frontier cells as (ix, iy) = (column, row);
    `size_cells` N; `size_m` [m] = N x resolution (the course's frontier length);
    `centroid` (x, y) [m], the mean of the cells' centres (it may lie off the frontier for a
    curved one); `goal` (x, y) [m] the centre of the chosen goal cell, or None (see the module
    docstring); `goal_cell` (ix, iy) or None; `goal_clearance` [m] the goal cell's distance to
    the nearest non-free cell centre, or None.
    """

    cells: np.ndarray
    size_cells: int
    size_m: float
    centroid: tuple[float, float]
    goal: tuple[float, float] | None
    goal_cell: tuple[int, int] | None
    goal_clearance: float | None


@dataclass(frozen=True)
class FrontierWeights:
    """Weights of `frontier_score`: `distance` per metre of travel to the goal point (path
    length when given, else straight line), `size` per metre of frontier length (dimensionless).
    The defaults favour near frontiers and break near-ties towards long ones; `size=0` gives the
    course's rule (nearest frontier)."""

    distance: float = 1.0
    size: float = 0.25


def find_frontiers(cells, origin, resolution: float, min_length: float = MIN_FRONTIER_LENGTH,
                   free_threshold: int = 0, occupied_threshold: int = 0, clearance: float | None = None,
                   robot_xy: tuple[float, float] | None = None,
                   goal_radius: float | None = None) -> list[Frontier]:
    """The frontiers of a log-odds grid, each with a goal point (see the module docstring).

    Parameters
        cells: (height, width) integer log-odds, row = y.
        origin: (x, y) [m] of cell (0, 0)'s lower-left corner.
        resolution: [m per cell].
        min_length: [m] frontiers with cells x resolution below this are dropped (0.35).
        free_threshold: a cell is free when its log-odds < this (0).
        occupied_threshold: a cell is occupied when its log-odds > this (0); cells neither free
            nor occupied are unknown.
        clearance: [m] least distance from a goal cell's centre to any non-free cell's centre
            (None or 0: any free cell; use the planner's robot radius).
        robot_xy: (x, y) [m] if given, goals must be connected to the robot through free cells
            that keep `clearance` (from the robot's cell, or the nearest such cell within
            `clearance` of it).
        goal_radius: [m] how far from the frontier a goal may be (default
            `clearance + max(clearance, 1.5 cells)`).
    """
    grid = np.asarray(cells)
    if grid.ndim != 2 or grid.size == 0 or not np.issubdtype(grid.dtype, np.integer):
        raise ValueError(f"cells must be a non-empty 2D integer array (height, width), got "
                         f"shape {grid.shape} dtype {grid.dtype}")
    res = float(resolution)
    if not (res > 0 and math.isfinite(res)):
        raise ValueError(f"resolution [m] must be positive and finite, got {resolution!r}")
    ox, oy = (float(v) for v in origin)
    clearance = 0.0 if clearance is None else float(clearance)
    if clearance < 0 or not math.isfinite(clearance):
        raise ValueError(f"clearance [m] must be >= 0, got {clearance!r}")
    if free_threshold > occupied_threshold + 1:
        raise ValueError(f"free_threshold {free_threshold} and occupied_threshold {occupied_threshold} overlap: "
                         "a cell would be both free (< free_threshold) and occupied (> occupied_threshold)")
    radius = clearance + max(clearance, 1.5 * res) if goal_radius is None else float(goal_radius)

    free_full = grid < free_threshold
    rows_any = np.flatnonzero(free_full.any(axis=1))
    if rows_any.size == 0:
        return []
    cols_any = np.flatnonzero(free_full[rows_any[0]:rows_any[-1] + 1].any(axis=0))
    r0, r1 = max(rows_any[0] - _CROP_PAD, 0), min(rows_any[-1] + _CROP_PAD + 1, grid.shape[0])
    c0, c1 = max(cols_any[0] - _CROP_PAD, 0), min(cols_any[-1] + _CROP_PAD + 1, grid.shape[1])
    sub = grid[r0:r1, c0:c1]
    free = np.ascontiguousarray(free_full[r0:r1, c0:c1]).view(np.uint8)
    unknown = (sub >= free_threshold) & (sub <= occupied_threshold)

    # Frontier cells: unknown with a free cell among their 8 neighbours; 8-connected components.
    near_free = cv2.dilate(free, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    frontier_mask = (unknown & (near_free > 0)).view(np.uint8)
    n, labels = cv2.connectedComponents(frontier_mask, connectivity=8, ltype=cv2.CV_32S)
    if n <= 1:
        return []
    pts = cv2.findNonZero(frontier_mask).reshape(-1, 2)          # (col, row), raster order
    lab = labels[pts[:, 1], pts[:, 0]]
    order = np.argsort(lab, kind="stable")                        # grouped by label, raster order within
    pts, lab = pts[order], lab[order]
    sizes = np.bincount(lab, minlength=n)
    starts = np.concatenate([[0], np.cumsum(sizes[1:])])         # label k: pts[starts[k-1]:starts[k]]
    mean_c = np.bincount(lab, weights=pts[:, 0], minlength=n)[1:] / np.maximum(sizes[1:], 1)
    mean_r = np.bincount(lab, weights=pts[:, 1], minlength=n)[1:] / np.maximum(sizes[1:], 1)
    kept = np.flatnonzero(sizes[1:] * res >= min_length - 1e-9)
    if kept.size == 0:
        return []
    first = pts[starts[kept]]
    kept = kept[np.lexsort((first[:, 0], first[:, 1]))]

    ringed = cv2.copyMakeBorder(free, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)   # beyond the grid: unknown
    safe = _safe_cells(ringed, clearance / res)
    if robot_xy is not None:
        col = math.floor((robot_xy[0] - ox) / res) - c0
        row = math.floor((robot_xy[1] - oy) / res) - r0
        safe = _reachable(safe, row, col, math.ceil(clearance / res) + 1)
    reach = int(math.floor(radius / res + 1e-9))

    out: list[Frontier] = []
    h, w = free.shape
    for k in kept:
        cells = pts[starts[k]:starts[k + 1]]
        cc, cr = float(mean_c[k]), float(mean_r[k])
        goal = _goal_cell(cells, cc, cr, safe, free, reach, radius / res, h, w)
        goal_xy = goal_cell = goal_clear = None
        if goal is not None:
            gr, gc = goal
            goal_cell = (int(gc + c0), int(gr + r0))
            goal_xy = (float(ox + (goal_cell[0] + 0.5) * res), float(oy + (goal_cell[1] + 0.5) * res))
            goal_clear = float(_clearance_at(ringed, gr + 1, gc + 1, reach + 2) * res)
        out.append(Frontier(
            cells=np.stack([cells[:, 0] + c0, cells[:, 1] + r0], axis=1).astype(np.int64),
            size_cells=int(len(cells)), size_m=float(len(cells) * res),
            centroid=(float(ox + (cc + c0 + 0.5) * res), float(oy + (cr + r0 + 0.5) * res)),
            goal=goal_xy, goal_cell=goal_cell, goal_clearance=goal_clear))
    return out


#: Up to this clearance [cells] an erosion by a disc is cheaper than an exact distance transform.
_ERODE_MAX_CELLS = 10


@dataclass(frozen=True)
class GridFrontiers:
    """botlab's frontier finder plugin (kind `frontier_finder`, `plugins.protocols.FrontierFinder`):
    `find_frontiers` with the course's cell rules (`free_threshold`, `occupied_threshold`: its
    parameters, and their defaults)."""

    free_threshold: int = 0
    occupied_threshold: int = 0

    def find(self, cells, origin, resolution: float, *, min_length: float = MIN_FRONTIER_LENGTH) -> list[Frontier]:
        """The frontiers of the grid at least `min_length` [m] long (`find_frontiers`)."""
        return find_frontiers(cells, origin, resolution, min_length=min_length, free_threshold=self.free_threshold,
                              occupied_threshold=self.occupied_threshold)


def _safe_cells(ringed: np.ndarray, clearance_cells: float) -> np.ndarray:
    """Free cells whose centre is at least `clearance_cells` from every non-free cell's centre
    (`ringed`: the crop's free mask with a ring of non-free cells around it; the result is the
    crop, ring removed). Exact either way: erosion by the disc of offsets nearer than the
    clearance, or, for a large clearance, an exact Euclidean distance transform."""
    if clearance_cells <= 1e-9:
        return ringed[1:-1, 1:-1] > 0
    if clearance_cells <= _ERODE_MAX_CELLS:
        r = int(math.ceil(clearance_cells))
        yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
        disc = (np.hypot(yy, xx) < clearance_cells - 1e-9).astype(np.uint8)
        out = cv2.erode(ringed, disc, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        return out[1:-1, 1:-1] > 0
    dist = distance_to_zero(ringed)
    return dist[1:-1, 1:-1] >= clearance_cells - 1e-6


def _reachable(safe: np.ndarray, row: int, col: int, reach: int) -> np.ndarray:
    """The 8-connected component of `safe` holding cell (row, col), or the nearest safe cell within
    `reach` cells of it; all False when there is none."""
    h, w = safe.shape
    ra, rb, ca, cb = max(row - reach, 0), min(row + reach + 1, h), max(col - reach, 0), min(col + reach + 1, w)
    if ra >= rb or ca >= cb:
        return np.zeros_like(safe)
    wr, wc = np.nonzero(safe[ra:rb, ca:cb])
    if wr.size == 0:
        return np.zeros_like(safe)
    d2 = (wr + ra - row) ** 2 + (wc + ca - col) ** 2
    i = int(np.argmin(d2))
    if d2[i] > reach * reach:
        return np.zeros_like(safe)
    seed_r, seed_c = int(wr[i] + ra), int(wc[i] + ca)
    _, comp = cv2.connectedComponents(safe.view(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    return comp == comp[seed_r, seed_c]


def _goal_cell(cells: np.ndarray, cc: float, cr: float, safe: np.ndarray, free: np.ndarray, reach: int,
               radius_cells: float, h: int, w: int) -> tuple[int, int] | None:
    """The safe cell within `radius_cells` of the frontier `cells` ((N, 2) col, row), connected
    by free cells inside the window to a free cell touching the frontier, nearest the centroid
    (cc, cr) (ties: lowest row, then column), as (row, col); None if there is none."""
    pad = max(reach, 1)
    ca, cb = max(int(cells[:, 0].min()) - pad, 0), min(int(cells[:, 0].max()) + pad + 1, w)
    ra, rb = max(int(cells[:, 1].min()) - pad, 0), min(int(cells[:, 1].max()) + pad + 1, h)
    window_safe = safe[ra:rb, ca:cb]
    if not window_safe.any():
        return None
    not_frontier = np.ones(window_safe.shape, np.uint8)
    not_frontier[cells[:, 1] - ra, cells[:, 0] - ca] = 0
    dist = distance_to_zero(not_frontier)
    _, comp = cv2.connectedComponents(free[ra:rb, ca:cb], connectivity=8, ltype=cv2.CV_32S)
    touching = np.unique(comp[(dist < 1.5) & (comp > 0)])          # free components next to the frontier
    wr, wc = np.nonzero(window_safe & (dist <= radius_cells + 1e-6) & np.isin(comp, touching))
    if wr.size == 0:
        return None
    d2 = (wc + ca - cc) ** 2 + (wr + ra - cr) ** 2
    i = np.lexsort((wc, wr, d2))[0]
    return int(wr[i] + ra), int(wc[i] + ca)


def _clearance_at(ringed: np.ndarray, r: int, c: int, reach: int) -> float:
    """Distance [cells] from cell (r, c) of `ringed` to the nearest non-free cell centre (one lies
    within `reach`: the frontier is unknown)."""
    ra, ca = max(r - reach, 0), max(c - reach, 0)
    br, bc = np.nonzero(ringed[ra:r + reach + 1, ca:c + reach + 1] == 0)
    return float(np.min(np.hypot(br + ra - r, bc + ca - c)))


def frontier_score(frontier: Frontier, robot_xy, weights: FrontierWeights | None = None,
                   path_length: float | None = None) -> float:
    """The cost [m] of exploring this frontier next: LOWER IS BETTER (pick with `min`):

        score = weights.distance * d - weights.size * frontier.size_m

    where d [m] is `path_length` (a planner's path length to the goal, when known) or else the
    straight distance from `robot_xy` (x, y) [m] to the goal point. A frontier without a goal,
    or with `path_length` inf (no path), scores +inf.
    """
    w = weights or FrontierWeights()
    if frontier.goal is None or (path_length is not None and not math.isfinite(path_length)):
        return math.inf
    d = float(path_length) if path_length is not None else math.hypot(frontier.goal[0] - robot_xy[0],
                                                                       frontier.goal[1] - robot_xy[1])
    return w.distance * d - w.size * frontier.size_m


def best_frontier(frontiers, robot_xy, weights: FrontierWeights | None = None) -> Frontier | None:
    """The frontier with a goal that has the lowest straight-line `frontier_score`, or None."""
    scored = [(frontier_score(f, robot_xy, weights), i) for i, f in enumerate(frontiers) if f.goal is not None]
    return frontiers[min(scored)[1]] if scored else None


def explored_fraction(cells, reachable_free_truth_mask) -> float:
    """The fraction of the truly free, reachable cells (a bool mask of the same shape, from the
    ground truth) that the map has observed at all (log-odds != 0), in 0..1."""
    grid = np.asarray(cells)
    truth = np.asarray(reachable_free_truth_mask, dtype=bool)
    if grid.shape != truth.shape:
        raise ValueError(f"cells {grid.shape} and truth mask {truth.shape} must have the same shape")
    total = int(truth.sum())
    if total == 0:
        raise ValueError("the truth mask has no free cells")
    return int(np.count_nonzero(grid[truth])) / total

"""Where to go to see a frontier: the reachable place nearest to it that has it in view.

A frontier seen through a gap is often not reachable itself (the free space near it is a thin
wedge of lidar rays). `reachable_goals` looks at the robot's side instead: the free cells that
keep `clearance` from every obstacle and unknown cell and are connected to the robot through such
cells (the planner's own notion of reachable), and for each frontier picks the one nearest to it,
within `max_distance`, *from which a cell of it is in view*: the straight segment from the
place's cell to the frontier cell, no longer than `max_distance`, touches only free cells on
the way (a corner passed exactly needs both cells beside it free, as for the planner's
shortcuts). The nearest reachable cell is often on the far side of a thin wall from the frontier
(free cells seen through an opening beyond the wall, the unknown next to them), or below a
wall's end that hides the frontier's far part; standing there shows nothing of it. Going to a
view point shows the frontier from closer, and the cells it has in view (`ViewPoint.seen`) are
what standing there can reveal.

Places already visited (`avoid`, with `avoid_radius`) are no view point: a frontier still there
after the robot stood at its nearest view point (a wall's end hid it) gets the next one, from
another side, until none within `max_distance` is left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from botlab.plugins.mapping.distance import bounding_box, distance_to_zero
from botlab.plugins.planning.astar import segment_free

from .frontiers import Frontier

__all__ = ["ViewPoint", "hidden_area", "reachable_goals"]


@dataclass(frozen=True, eq=False)
class ViewPoint:
    """Where to stand to see a frontier.

    `frontier`: the `find_frontiers` record; `goal` (x, y) [m]: the centre of the view point's
    cell (map frame); `distance_m` [m]: from the goal to the frontier's nearest cell (centre to
    centre); `seen` ((K, 2) int64, K >= 1): the frontier's cells in view from the goal, as
    (ix, iy) = (column, row), within `max_distance` (the part standing there can reveal).
    """

    frontier: Frontier
    goal: tuple[float, float]
    distance_m: float
    seen: np.ndarray


def reachable_goals(cells, origin, resolution: float, frontiers, robot_xy, clearance: float,
                    max_distance: float = 1.5, avoid=(), avoid_radius: float = 0.0) -> list[ViewPoint]:
    """A `ViewPoint` for every frontier that has one, in the order of `frontiers` (see the
    module docstring).

    Parameters
        cells: (H, W) int8 log-odds, row = y (free < 0, occupied > 0, unknown 0).
        origin: (x, y) [m] of cell (0, 0)'s lower-left corner; resolution [m per cell].
        frontiers: `find_frontiers` results on these cells.
        robot_xy: (x, y) [m]; view points are connected to it (or to the nearest safe cell
            within 0.3 m) through safe cells (4-connected).
        clearance: [m] a view point's cell is farther than this from every non-free cell.
        max_distance: [m] farthest a view point may be from its frontier, and farthest a
            frontier cell counts as in view.
        avoid: (x, y) [m] places no view point may lie within `avoid_radius` [m] of.
    """
    cells = np.asarray(cells)
    ox, oy = origin
    # Work on the free cells' bounding box grown by 2 cells (it holds every frontier cell, and
    # the ring of non-free cells that bounds every distance): a map is mostly unknown.
    r0, c0, h, w = _free_window(cells, 2)
    if h == 0 or not frontiers:
        return []
    cells = cells[r0:r0 + h, c0:c0 + w]
    free_known = cells.astype(np.int16) < 0
    # Distance [m] of each cell to the nearest occupied or unknown cell.
    d = distance_to_zero(free_known.astype(np.uint8)) * resolution
    safe = (d > clearance).astype(np.uint8)
    _, comp = cv2.connectedComponents(safe, connectivity=4)
    rc, cc = int((robot_xy[1] - oy) / resolution) - r0, int((robot_xy[0] - ox) / resolution) - c0
    label = _label_near(comp, rc, cc, int(0.3 / resolution) + 1)
    if label == 0:
        return []
    idx = np.flatnonzero(comp.ravel() == label)
    if len(avoid):
        r, c = np.divmod(idx, w)
        x, y = ox + (c + c0 + 0.5) * resolution, oy + (r + r0 + 0.5) * resolution
        keep = np.ones(len(idx), bool)
        for ax, ay in avoid:
            keep &= np.hypot(x - ax, y - ay) > avoid_radius
        idx = idx[keep]
    if len(idx) == 0:
        return []
    allowed = np.zeros((h, w), bool)
    allowed.ravel()[idx] = True
    flat_free = np.ascontiguousarray(free_known, dtype=np.uint8).ravel()
    reach = int(math.floor(max_distance / resolution + 1e-9))
    max_d2 = (max_distance / resolution) ** 2 + 1e-9
    out = []
    for f in frontiers:
        fc = np.asarray(f.cells, dtype=np.int64) - (c0, r0)            # (col, row) in the window
        # The frontier's neighbourhood: its bounding box grown by max_distance.
        wa, wb = max(int(fc[:, 1].min()) - reach, 0), min(int(fc[:, 1].max()) + reach + 1, h)
        ca, cb = max(int(fc[:, 0].min()) - reach, 0), min(int(fc[:, 0].max()) + reach + 1, w)
        not_frontier = np.ones((wb - wa, cb - ca), np.uint8)
        not_frontier[fc[:, 1] - wa, fc[:, 0] - ca] = 0
        dist = distance_to_zero(not_frontier)                          # [cells] to this frontier
        rr, cl = np.nonzero(allowed[wa:wb, ca:cb] & (dist * resolution <= max_distance + 1e-9))
        if rr.size == 0:
            continue
        dd = dist[rr, cl]
        order = np.lexsort((cl, rr, dd))                              # nearest first; ties: row, column
        cand = (rr[order] + wa) * w + (cl[order] + ca)
        targets = fc[:, 1] * w + fc[:, 0]
        i = _first_in_view(flat_free, w, cand, targets, max_d2)
        if i < 0:
            continue
        gr, gc = divmod(int(cand[i]), w)
        seen = _in_view_from(flat_free, w, gr, gc, targets, max_d2)
        out.append(ViewPoint(
            frontier=f,
            goal=(float(ox + (gc + c0 + 0.5) * resolution), float(oy + (gr + r0 + 0.5) * resolution)),
            distance_m=float(dd[order[i]] * resolution),
            seen=np.asarray(f.cells, dtype=np.int64)[seen]))
    return out


@njit(cache=True, error_model="numpy")
def _first_in_view(free, w, cand, targets, max_d2):
    """Index of the first of the flat cells `cand` that has one of the flat cells `targets` in
    view no farther than sqrt(max_d2) cells; -1 when none has."""
    for i in range(cand.shape[0]):
        r0 = cand[i] // w
        c0 = cand[i] - r0 * w
        for j in range(targets.shape[0]):
            r1 = targets[j] // w
            c1 = targets[j] - r1 * w
            # Walked from the frontier's end: a blocked view mostly stops at the wall beside it.
            if (r1 - r0) ** 2 + (c1 - c0) ** 2 <= max_d2 and segment_free(free, w, r1, c1, r0, c0, False):
                return i
    return -1


@njit(cache=True, error_model="numpy")
def _in_view_from(free, w, r0, c0, targets, max_d2):
    """Which of the flat cells `targets` are in view from (r0, c0), no farther than sqrt(max_d2)."""
    out = np.zeros(targets.shape[0], dtype=np.bool_)
    for j in range(targets.shape[0]):
        r1 = targets[j] // w
        c1 = targets[j] - r1 * w
        out[j] = (r1 - r0) ** 2 + (c1 - c0) ** 2 <= max_d2 and segment_free(free, w, r1, c1, r0, c0, False)
    return out


def _free_window(cells: np.ndarray, margin: int) -> tuple[int, int, int, int]:
    """(row0, col0, rows, cols): the bounding box of the free cells (log-odds < 0) grown by
    `margin` cells and clipped to the map; (0, 0, 0, 0) when nothing is free."""
    return bounding_box(cells < 0, margin=margin) or (0, 0, 0, 0)


def hidden_area(cells, resolution: float, frontiers) -> list[float]:
    """For each frontier, the area [m^2] of the unknown space behind it: the 4-connected
    components of unknown cells (log-odds 0) its cells belong to; `inf` when one of them reaches
    the grid's edge (open to the unexplored world). A small finite area is a pocket enclosed by
    the map, such as the inside of a box seen through its opening."""
    cells = np.asarray(cells)
    # On the free cells' bounding box grown by 2: outside it all is unknown and reaches the
    # map's edge, so a component touching the box's border is open as one touching the edge.
    r0, c0, h, w = _free_window(cells, 2)
    if h == 0:
        return [math.inf] * len(frontiers)
    unknown = (cells[r0:r0 + h, c0:c0 + w] == 0).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(unknown, connectivity=4, ltype=cv2.CV_32S)
    x, y, bw, bh = (stats[:, k] for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
    open_edge = (x == 0) | (y == 0) | (x + bw == w) | (y + bh == h)
    area = np.where(open_edge, np.inf, stats[:, cv2.CC_STAT_AREA] * resolution ** 2)
    out = []
    for f in frontiers:
        fc = np.asarray(f.cells)
        ids = np.unique(labels[fc[:, 1] - r0, fc[:, 0] - c0])
        ids = ids[ids > 0]
        out.append(float(area[ids].sum()) if ids.size else 0.0)
    return out


def _label_near(comp: np.ndarray, r: int, c: int, reach: int) -> int:
    """The component label at (r, c), or of the nearest labelled cell within `reach` cells."""
    h, w = comp.shape
    if 0 <= r < h and 0 <= c < w and comp[r, c]:
        return int(comp[r, c])
    r0, r1, c0, c1 = max(r - reach, 0), min(r + reach + 1, h), max(c - reach, 0), min(c + reach + 1, w)
    window = comp[r0:r1, c0:c1]
    rr, cc = np.nonzero(window)
    if len(rr) == 0:
        return 0
    i = int(np.argmin((rr + r0 - r) ** 2 + (cc + c0 - c) ** 2))
    return int(window[rr[i], cc[i]])

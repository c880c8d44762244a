"""Where to go to see a frontier: the reachable place nearest to it.

A frontier seen through a gap is often not reachable itself (the free space near it is a thin
wedge of lidar rays). `reachable_goals` looks at the robot's side instead: the free cells that
keep `clearance` from every obstacle and unknown cell and are connected to the robot through such
cells (the planner's own notion of reachable), and for each frontier picks the one nearest to it,
if it lies within `max_distance`. Going there shows the frontier from closer.

Places already visited (`avoid`, with `avoid_radius`) are no view point: a frontier still there
after the robot stood at its nearest view point (a wall's end hid it) gets the next one, from
another side, until none within `max_distance` is left.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from plugins.mapping.distance import bounding_box, distance_to_zero


def reachable_goals(cells, origin, resolution: float, frontiers, robot_xy, clearance: float,
                    max_distance: float = 1.5, avoid=(), avoid_radius: float = 0.0
                    ) -> list[tuple[object, tuple[float, float], float]]:
    """[(frontier, goal (x, y) [m], distance goal -> frontier [m])] for every frontier with a
    reachable goal. cells: int8 log-odds (H, W); frontiers: `find_frontiers` results; avoid:
    (x, y) [m] places no goal may lie within `avoid_radius` [m] of."""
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
    reach = comp == label
    marks = np.zeros((h, w), np.int32)
    for k, f in enumerate(frontiers):
        fc = np.asarray(f.cells)
        marks[fc[:, 1] - r0, fc[:, 0] - c0] = k + 1
    # Distance of every cell to the nearest frontier cell, and which frontier that is.
    dist, lab = cv2.distanceTransformWithLabels((marks == 0).astype(np.uint8), cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    zero_r, zero_c = np.nonzero(marks != 0)
    # DIST_LABEL_PIXEL numbers the zero pixels in row-major order starting at 1.
    lut = np.zeros(len(zero_r) + 1, np.int32)
    lut[1:] = marks[zero_r, zero_c]
    owner = lut[lab]
    idx = np.flatnonzero(reach.ravel())
    if len(avoid) and len(idx):
        r, c = np.divmod(idx, w)
        x, y = ox + (c + c0 + 0.5) * resolution, oy + (r + r0 + 0.5) * resolution
        keep = np.ones(len(idx), bool)
        for ax, ay in avoid:
            keep &= np.hypot(x - ax, y - ay) > avoid_radius
        idx = idx[keep]
    if len(idx) == 0:
        return []
    o = owner.ravel()[idx]
    dd = dist.ravel()[idx] * resolution
    order = np.lexsort((dd, o))
    o, dd, idx = o[order], dd[order], idx[order]
    first = np.flatnonzero(np.r_[True, o[1:] != o[:-1]])
    out = []
    for i in first:
        k = int(o[i]) - 1
        if k < 0 or dd[i] > max_distance:
            continue
        r, c = divmod(int(idx[i]), w)
        out.append((frontiers[k], (ox + (c + c0 + 0.5) * resolution, oy + (r + r0 + 0.5) * resolution),
                    float(dd[i])))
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

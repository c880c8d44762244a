"""The A* motion planner over a log-odds occupancy grid (course section II-C-1).

`Planner(...).plan(cells, origin, resolution, start, goal)` (or the one-shot `plan(...)`):

1. Obstacles: log-odds >= 0 by default (unknown counts as an obstacle, the course's
   ObstacleDistanceGrid rule); `obstacle_distance` gives each cell's distance d [m] to the
   nearest one (`cv2.distanceTransform`).
2. Clearance: a cell is traversable when d > `robot_radius` (the course's minDistanceToObstacle =
   robotRadius). Then no occupied cell lies within the robot's circle around any pose, which is
   the course's `astar_test` validity rule (`path_is_valid`).
3. Reachability: 4-connected components of the traversable cells (8-connected moves without
   corner cutting connect exactly the cells that 4-connected moves do). They are cached with the
   other map products per map version and geometry, so "unreachable" is answered in O(1)
   without searching the start's whole side of a wall (the report's 143 s failure case).
4. A* (compiled, `astar.py`) over the traversable cells, 8-connected without corner cutting,
   octile heuristic. A move of length s [cells] into a cell at distance d [m] costs
   s * (1 + cost_weight * c(d)), with
   * `cost_form="course"`: c(d) = max(0, max_distance_with_cost - d) ** cost_exponent
     (the course's pow(maxDistanceWithCost - d, distanceCostExponent), maxDistanceWithCost =
     10 x robot radius by default);
   * `cost_form="inverse"`: c(d) = 1 / d (the report's 1/obstacle_distance penalty) [1/m];
   * `cost_form="none"`: c = 0 (shortest path).
   c is capped at 1000. The heuristic stays admissible (every move costs at least its length),
   so the path is optimal for this cost.
5. Poses: the start point, the cell centres of the kept path cells, the goal point; headings
   along the path (atan2 of the next segment; the last pose keeps the goal's theta when one is
   given). `simplify` drops collinear cells; `shortcut` instead keeps only the cells of greedy
   line-of-sight shortcuts whose segments touch traversable cells only (`segment_is_clear`), so
   the clearance holds along the segments to within half a cell diagonal.

Failures are results, not exceptions: `PlanResult.ok` is False and `reason` is one of
`FAILURE_REASONS`. Bad parameters (a negative radius, an unknown cost form) raise `ValueError`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import cv2
import numpy as np

from botlab.hal.messages import Pose2D, RobotInfo
from botlab.plugins.mapping.distance import bounding_box

from ..protocols import START_IN_CLEARANCE
from .astar import MAX_EXTRA, collinear_indices, path_rows_cols, shortcut_indices, workspace
from .obstacle_distance import distance_cells, obstacle_mask

__all__ = ["FAILURE_REASONS", "COST_FORMS", "AstarPlanner", "PlanResult", "Planner", "PlannerParams", "plan",
           "path_is_valid",
           "START_OFF_MAP", "GOAL_OFF_MAP", "START_IN_OBSTACLE", "GOAL_IN_OBSTACLE",
           "START_IN_CLEARANCE", "GOAL_IN_CLEARANCE", "UNREACHABLE", "OK"]

OK = "ok"
START_OFF_MAP = "start off the map"
GOAL_OFF_MAP = "goal off the map"
START_IN_OBSTACLE = "start in an obstacle"
GOAL_IN_OBSTACLE = "goal in an obstacle"
GOAL_IN_CLEARANCE = "goal inside the clearance"
UNREACHABLE = "unreachable"
#: Every failure `reason`, in the order the planner checks them.
FAILURE_REASONS = (START_OFF_MAP, GOAL_OFF_MAP, START_IN_OBSTACLE, GOAL_IN_OBSTACLE,
                   START_IN_CLEARANCE, GOAL_IN_CLEARANCE, UNREACHABLE)
COST_FORMS = ("course", "inverse", "none")

#: Tolerance [cells] when comparing a distance with the robot radius: squared cell distances are
#: integers, so distinct distances near the radius differ by far more than this.
_RADIUS_TOL_CELLS = 1e-4


@dataclass(frozen=True, eq=False)
class PlanResult:
    """The outcome of one `plan` call.

    ok: a path was found. reason: "ok" or one of `FAILURE_REASONS`.
    poses: `Pose2D`s [m, rad] from the start point to the goal point (empty on failure; at least
    2 when ok, even when start and goal share a cell). cells: (n, 2) int64 (row, col) of the
    full A* cell path, before simplification (empty (0, 2) on failure). length_m: length [m] of
    the polyline through `poses`. cost: the A* cost of `cells` [m] including the clearance
    penalty (-1 on failure). expanded: nodes A* expanded (0 when no search ran).
    time_us: wall time of the whole call [us]; prepare_us: the part of it spent (re)building the
    distance grid, traversable mask and components (0 when they came from the cache).
    start_cell, goal_cell: (row, col), or None when off the map.
    """

    ok: bool
    reason: str
    poses: list = field(default_factory=list)
    cells: np.ndarray = field(default_factory=lambda: np.empty((0, 2), dtype=np.int64))
    length_m: float = 0.0
    cost: float = -1.0
    expanded: int = 0
    time_us: float = 0.0
    prepare_us: float = 0.0
    start_cell: tuple | None = None
    goal_cell: tuple | None = None


class _MapProducts:
    """What the planner derives from one map: distances, traversable mask, costs, components."""

    # The arrays cover `window` = (row0, col0, rows, cols) of the map only: the bounding box of
    # the cells that are not obstacles, grown by one cell. Outside it every cell is an obstacle
    # (with unknown counted as one, a map is mostly that), at distance 0, not traversable.
    __slots__ = ("key", "cells_ref", "cells_copy", "shape", "origin", "resolution", "window", "distance_m",
                 "obstacle", "traversable", "trav_flat", "extra", "labels", "prepare_us", "full")

    def inside(self, cell) -> tuple | None:
        """A map cell (row, col) in window coordinates, or None outside the window."""
        r, c = cell[0] - self.window[0], cell[1] - self.window[1]
        return (r, c) if 0 <= r < self.window[2] and 0 <= c < self.window[3] else None

    def whole(self, name: str, fill) -> np.ndarray:
        """Product `name` over the whole map (the window's values, `fill` outside it)."""
        if name not in self.full:
            part = getattr(self, name)
            out = np.full(self.shape, fill, dtype=part.dtype)
            r0, c0, h, w = self.window
            out[r0:r0 + h, c0:c0 + w] = part
            self.full[name] = out
        return self.full[name]


@dataclass(frozen=True)
class PlannerParams:
    """The A* planner's tuning besides its clearance (see `Planner`, whose defaults these are):
    `max_distance_with_cost` [m] (None: 10 x robot_radius), `cost_exponent`, `cost_form`,
    `cost_weight`, `occupied_threshold`, `simplify`, `shortcut`."""

    max_distance_with_cost: float | None = None
    cost_exponent: float = 1.0
    cost_form: str = "course"
    cost_weight: float = 1.0
    occupied_threshold: int = 0
    simplify: bool = True
    shortcut: bool = False


class Planner:
    """A* planner with the course's clearance and cost parameters (see the module docstring).

    Parameters: `robot_radius` [m] (minimum clearance; default the body radius of `RobotInfo`, the
    MBot Classic's 0.1 m, as in the course's astar_test),
    `max_distance_with_cost` [m] (default 10 x robot_radius), `cost_exponent`, `cost_form`
    ("course" | "inverse" | "none"), `cost_weight` (multiplies c(d); [1/m**exponent] for the
    course form, [m] for the inverse form), `unknown_is_obstacle` and `occupied_threshold`
    (obstacle rule, see `obstacle_mask`), `simplify` (drop collinear cells), `shortcut`
    (line-of-sight shortcutting; implies simplification), `clock` (a monotonic ns counter, for
    the timings only).

    The map products are cached: pass the map's `version` counter (e.g. `OccupancyGrid.version`)
    with the same cells array and they are rebuilt only when it changes; without a version the
    cells are compared with the cached copy.
    """

    def __init__(self, robot_radius: float = RobotInfo.body_radius,
                 max_distance_with_cost: float | None = PlannerParams.max_distance_with_cost,
                 cost_exponent: float = PlannerParams.cost_exponent, cost_form: str = PlannerParams.cost_form,
                 cost_weight: float = PlannerParams.cost_weight, unknown_is_obstacle: bool = True,
                 occupied_threshold: int = PlannerParams.occupied_threshold,
                 simplify: bool = PlannerParams.simplify, shortcut: bool = PlannerParams.shortcut,
                 clock: Callable[[], int] = time.perf_counter_ns):
        self.robot_radius = _nonneg(robot_radius, "robot_radius [m]")
        self.max_distance_with_cost = (10.0 * self.robot_radius if max_distance_with_cost is None
                                       else _nonneg(max_distance_with_cost, "max_distance_with_cost [m]"))
        self.cost_exponent = float(cost_exponent)
        if not (self.cost_exponent > 0 and math.isfinite(self.cost_exponent)):
            raise ValueError(f"cost_exponent must be positive and finite, got {cost_exponent!r}")
        if cost_form not in COST_FORMS:
            raise ValueError(f"cost_form must be one of {COST_FORMS}, got {cost_form!r}")
        self.cost_form = cost_form
        self.cost_weight = _nonneg(cost_weight, "cost_weight")
        self.unknown_is_obstacle = bool(unknown_is_obstacle)
        self.occupied_threshold = int(occupied_threshold)
        self.simplify = bool(simplify)
        self.shortcut = bool(shortcut)
        self._clock = clock
        self._products: _MapProducts | None = None

    # ---------------------------------------------------------------- map products

    def set_map(self, cells, origin, resolution: float, version: int | None = None) -> float:
        """Build (or reuse) the distance grid, traversable mask, costs and components for a map.
        Returns the time spent [us] (0 when cached). `plan` calls it itself; calling it first
        keeps the preparation out of the plan's timing, as the course's `setMap` does."""
        t0 = self._clock()
        built = self._prepare(cells, origin, resolution, version)
        return (self._clock() - t0) / 1000.0 if built else 0.0

    @property
    def distance_m(self) -> np.ndarray | None:
        """float32 (H, W) obstacle distance [m] of the current map (None before any map)."""
        return None if self._products is None else self._products.whole("distance_m", 0.0)

    @property
    def traversable(self) -> np.ndarray | None:
        """bool (H, W): cells farther than robot_radius from every obstacle (None before any map)."""
        return None if self._products is None else self._products.whole("traversable", False)

    @property
    def labels(self) -> np.ndarray | None:
        """int32 (H, W): 4-connected component of each traversable cell (0 = not traversable)."""
        return None if self._products is None else self._products.whole("labels", 0)

    def _prepare(self, cells, origin, resolution, version) -> bool:
        arr = np.asarray(cells)
        if arr.ndim != 2 or arr.size == 0:
            raise ValueError(f"cells must be a non-empty 2D (rows, cols) log-odds grid, got shape {arr.shape}")
        ox, oy = (float(v) for v in origin)
        res = float(resolution)
        if not (res > 0 and math.isfinite(res)) or not (math.isfinite(ox) and math.isfinite(oy)):
            raise ValueError(f"resolution [m/cell] must be positive and the origin [m] finite, "
                             f"got {resolution!r}, {origin!r}")
        key = (arr.shape, ox, oy, res, version)
        p = self._products
        if p is not None and p.key == key:
            if version is not None and p.cells_ref is cells:
                return False
            if version is None and np.array_equal(p.cells_copy, arr):
                return False
        t0 = self._clock()
        p = _MapProducts()
        p.key = key
        p.cells_ref = cells
        p.cells_copy = None if version is not None else arr.copy()
        p.shape = arr.shape
        p.origin = (ox, oy)
        p.resolution = res
        p.full = {}
        obstacle = obstacle_mask(arr, self.unknown_is_obstacle, self.occupied_threshold)
        p.window = _free_window(obstacle)
        r0, c0, hh, ww = p.window
        obstacle = obstacle[r0:r0 + hh, c0:c0 + ww]
        # Exact in the window: the ring of obstacles around its free cells holds the nearest
        # obstacle of each; where it meets the map's edge, beyond is no obstacle, as on the map.
        d_cells = distance_cells(obstacle)
        p.obstacle = obstacle
        p.distance_m = d_cells * np.float32(res)
        p.traversable = d_cells > (self.robot_radius / res + _RADIUS_TOL_CELLS)
        trav_u8 = p.traversable.view(np.uint8)
        p.trav_flat = np.ascontiguousarray(trav_u8).ravel()
        _, labels = cv2.connectedComponents(trav_u8, connectivity=4, ltype=cv2.CV_32S)
        p.labels = labels
        p.extra = self._extra(p.distance_m)
        workspace(hh * ww)                               # the search's work arrays, ready
        p.prepare_us = (self._clock() - t0) / 1000.0
        self._products = p
        return True

    def _extra(self, d: np.ndarray) -> np.ndarray:
        """Per-cell extra cost multiplier cost_weight * c(d) from distances `d` [m], capped at
        `MAX_EXTRA`; flat float32 (see the module docstring)."""
        if self.cost_form == "none" or self.cost_weight == 0.0:
            return np.zeros(d.size, dtype=np.float32)
        if self.cost_form == "course":
            c = np.maximum(np.float32(self.max_distance_with_cost) - d, np.float32(0.0))   # inf -> 0
            if self.cost_exponent != 1.0:
                c **= np.float32(self.cost_exponent)
        else:
            with np.errstate(divide="ignore"):
                c = np.float32(1.0) / d                                                     # inf -> 0
        if self.cost_weight != 1.0:
            c *= np.float32(self.cost_weight)
        np.minimum(c, np.float32(MAX_EXTRA), out=c)
        return c.ravel()

    # ---------------------------------------------------------------- planning

    def plan(self, cells, origin, resolution: float, start, goal, version: int | None = None,
             utime: int = 0) -> PlanResult:
        """Plan from `start` to `goal` on the log-odds grid `cells` ((H, W), row = y) with
        `origin` (x, y) [m] of cell (0, 0)'s lower-left corner and `resolution` [m/cell].
        `start`, `goal`: (x, y) or (x, y, theta) [m, rad], or anything with .x, .y (.theta).
        `utime` [us] stamps the poses. Returns a `PlanResult` (failures included)."""
        t0 = self._clock()
        built = self._prepare(cells, origin, resolution, version)
        p = self._products
        built_us = p.prepare_us if built else 0.0
        sx, sy, sth = _point(start, "start")
        gx, gy, gth = _point(goal, "goal")
        s_cell = self._cell(sx, sy)
        g_cell = self._cell(gx, gy)

        def fail(reason, expanded=0):
            return PlanResult(False, reason, expanded=expanded, time_us=(self._clock() - t0) / 1000.0,
                              prepare_us=built_us, start_cell=s_cell, goal_cell=g_cell)

        if s_cell is None:
            return fail(START_OFF_MAP)
        if g_cell is None:
            return fail(GOAL_OFF_MAP)
        s_in, g_in = p.inside(s_cell), p.inside(g_cell)      # None: outside the window, an obstacle
        if s_in is None or p.obstacle[s_in]:
            return fail(START_IN_OBSTACLE)
        if g_in is None or p.obstacle[g_in]:
            return fail(GOAL_IN_OBSTACLE)
        if not p.traversable[s_in]:
            return fail(START_IN_CLEARANCE)
        if not p.traversable[g_in]:
            return fail(GOAL_IN_CLEARANCE)
        if p.labels[s_in] != p.labels[g_in]:
            return fail(UNREACHABLE)
        r0, c0, h, w = p.window
        s = s_in[0] * w + s_in[1]
        g = g_in[0] * w + g_in[1]
        use_extra = self.cost_form != "none" and self.cost_weight > 0.0
        path, _, _, cost, expanded = workspace(h * w).search(p.trav_flat, p.extra, use_extra, h, w, s, g, True)
        if path.size == 0:                      # cannot happen when the components agree
            return fail(UNREACHABLE, int(expanded))
        rc = path_rows_cols(path, w)
        if self.shortcut:
            keep = shortcut_indices(p.traversable, rc[:, 0], rc[:, 1])
        elif self.simplify:
            keep = collinear_indices(rc[:, 0], rc[:, 1])
        else:
            keep = np.arange(rc.shape[0])
        rc = rc + np.array([r0, c0], dtype=rc.dtype)             # back to map cells
        res = p.resolution
        ox, oy = p.origin
        pts = [(sx, sy)]
        if keep.size >= 2:                       # else start and goal share a cell
            pts += [(ox + (c + 0.5) * res, oy + (r + 0.5) * res) for r, c in rc[keep[1:-1]].tolist()]
        pts.append((gx, gy))
        poses = []
        length = 0.0
        prev = sth if sth is not None else 0.0
        for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
            seg = math.hypot(x1 - x0, y1 - y0)
            length += seg
            theta = math.atan2(y1 - y0, x1 - x0) if seg > 0 else prev
            poses.append(Pose2D(utime, x0, y0, _wrap(theta)))
            prev = theta
        poses.append(Pose2D(utime, gx, gy, _wrap(gth if gth is not None else prev)))
        return PlanResult(True, OK, poses=poses, cells=rc, length_m=length, cost=float(cost) * res,
                          expanded=int(expanded), time_us=(self._clock() - t0) / 1000.0, prepare_us=built_us,
                          start_cell=s_cell, goal_cell=g_cell)

    def plan_on(self, grid, start, goal, utime: int = 0) -> PlanResult:
        """`plan` on an occupancy-grid object with `.cells`, `.origin`, `.resolution` and
        `.version` (e.g. `plugins.mapping.OccupancyGrid`)."""
        return self.plan(grid.cells, grid.origin, grid.resolution, start, goal,
                         version=getattr(grid, "version", None), utime=utime)

    def _cell(self, x: float, y: float):
        p = self._products
        if not (math.isfinite(x) and math.isfinite(y)):
            return None
        col = math.floor((x - p.origin[0]) / p.resolution)
        row = math.floor((y - p.origin[1]) / p.resolution)
        if 0 <= row < p.shape[0] and 0 <= col < p.shape[1]:
            return (row, col)
        return None


class AstarPlanner:
    """botlab's planner plugin (kind `planner`, `plugins.protocols.PathPlanner`): a `Planner`
    with `params` for each clearance and unknown-cell rule it is asked for, each keeping its map
    products per map version (a node plans with the same one or two again and again)."""

    def __init__(self, params: PlannerParams | None = None):
        self.params = params or PlannerParams()
        Planner(**dataclasses.asdict(self.params))    # bad parameters fail here, not at the first plan
        self._planners: dict[tuple[float, bool], Planner] = {}

    def planner(self, robot_radius: float, unknown_is_obstacle: bool = True) -> Planner:
        """The `Planner` for that clearance [m] and unknown-cell rule (made once)."""
        key = (float(robot_radius), bool(unknown_is_obstacle))
        if key not in self._planners:
            self._planners[key] = Planner(robot_radius=key[0], unknown_is_obstacle=key[1],
                                          **dataclasses.asdict(self.params))
        return self._planners[key]

    def plan(self, cells, origin, resolution: float, start, goal, *, robot_radius: float,
             unknown_is_obstacle: bool = True, version: int | None = None) -> PlanResult:
        """`Planner.plan` with that clearance [m] and unknown-cell rule."""
        return self.planner(robot_radius, unknown_is_obstacle).plan(cells, origin, resolution, start, goal,
                                                                    version=version)


def _free_window(obstacle: np.ndarray) -> tuple[int, int, int, int]:
    """(row0, col0, rows, cols): the bounding box of the non-obstacle cells grown by one cell,
    clipped to the map; the whole map when that saves little."""
    h, w = obstacle.shape
    window = bounding_box(~obstacle, margin=1)
    if window is None or window[2] * window[3] > 0.5 * h * w:
        return 0, 0, h, w
    return window


def plan(cells, origin, resolution: float, start, goal, robot_radius: float = RobotInfo.body_radius,
         max_distance_with_cost: float | None = None, cost_exponent: float = 1.0,
         cost_form: str = "course", **kwargs) -> PlanResult:
    """One-shot `Planner(robot_radius, ...).plan(cells, origin, resolution, start, goal)`;
    further keyword arguments go to `Planner` (cost_weight, simplify, shortcut, ...)."""
    return Planner(robot_radius=robot_radius, max_distance_with_cost=max_distance_with_cost,
                   cost_exponent=cost_exponent, cost_form=cost_form, **kwargs).plan(
        cells, origin, resolution, start, goal)


def path_is_valid(poses, cells, origin, resolution: float,
                  robot_radius: float = RobotInfo.body_radius) -> bool:
    """The course astar_test validity rule: at least 2 poses, and for every pose, no cell within
    the robot's circle around the pose's cell has log-odds > 0. The circle holds the offsets
    (dx, dy), |dx|, |dy| <= ceil(robot_radius / resolution), with sqrt(dx^2 + dy^2) * resolution
    <= robot_radius. Cells beyond the grid count as free (the course's logOdds returns 0 there).
    Only the poses are checked, not the segments between them. `poses`: `Pose2D`s or (x, y)."""
    pts = [(float(p.x), float(p.y)) if hasattr(p, "x") else (float(p[0]), float(p[1])) for p in poses]
    if len(pts) < 2:
        return False
    arr = np.asarray(cells)
    h, w = arr.shape
    res = float(resolution)
    k = int(math.ceil(robot_radius / res))
    offsets = [(dy, dx) for dy in range(-k, k + 1) for dx in range(-k, k + 1)
               if not math.sqrt(dx * dx + dy * dy) * res > robot_radius]
    dys = np.array([o[0] for o in offsets], dtype=np.int64)
    dxs = np.array([o[1] for o in offsets], dtype=np.int64)
    for x, y in pts:
        col = math.floor((x - origin[0]) / res)
        row = math.floor((y - origin[1]) / res)
        rr, cc = row + dys, col + dxs
        inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        if np.any(arr[rr[inside], cc[inside]] > 0):
            return False
    return True


# -------------------------------------------------------------------- helpers

def _point(value, name):
    if hasattr(value, "x") and hasattr(value, "y"):
        return float(value.x), float(value.y), (float(value.theta) if hasattr(value, "theta") else None)
    vals = [float(v) for v in value]
    if len(vals) not in (2, 3):
        raise ValueError(f"{name} must be (x, y) or (x, y, theta) [m, rad], got {value!r}")
    return vals[0], vals[1], (vals[2] if len(vals) == 3 else None)


def _wrap(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    a = math.remainder(a, 2.0 * math.pi)
    return math.pi if a == -math.pi else a


def _nonneg(value, name: str) -> float:
    v = float(value)
    if not (v >= 0 and math.isfinite(v)):
        raise ValueError(f"{name} must be non-negative and finite, got {value!r}")
    return v

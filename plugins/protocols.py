"""The roles a mission can fill with a plugin of its own choosing: what the nodes call, and nothing
more (DESIGN.md, "Plugins": a small interface per capability).

A plugin of a role is any object with these methods (`typing.Protocol`s: no base class to
derive from). botlab's own are `planning.AstarPlanner`, `exploration.GridFrontiers` and
`vision.TagDetector`; a mission that names none gets them. A user's package registers its own
with a `PluginSpec` of the role's kind (`PLANNER`, `FRONTIER_FINDER`, `TAG_DETECTOR`) and a
mission chooses it with `use:` (docs/missions.md, "Add a node or a plugin from your own package").

Conventions are the grids' and messages' of DESIGN.md: a log-odds grid `cells` (H, W) int8,
row = y, column = x, `origin` (x, y) [m] of cell (0, 0)'s lower-left corner, `resolution`
[m/cell]; poses in the map frame [m, rad].
"""

from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from botlab.hal.messages import Pose2D

__all__ = ["FRONTIER_FINDER", "PLANNER", "TAG_DETECTOR", "FrontierFinder", "FrontierLike", "PathPlanner",
           "PlanOutcome", "START_IN_CLEARANCE", "TagFinder", "TagSighting"]

#: The plugin kinds of the three roles (`PluginSpec.kind`).
PLANNER = "planner"
FRONTIER_FINDER = "frontier_finder"
TAG_DETECTOR = "tag_detector"

#: The `reason` a planner gives when the start itself lies within `robot_radius` of an obstacle:
#: plan_path and follow_plan then try again with smaller radii (down to the robot's body) and
#: from the nearest point with the full clearance. Any other reason is reported as it is.
START_IN_CLEARANCE = "start inside the clearance"


class PlanOutcome(Protocol):
    """What a plan gives: `ok`; `reason` ("ok", or why not: shown in the node's failure);
    `poses` (`Pose2D`s [m, rad] from the start to the goal, at least 2 when ok; the path
    driven); `length_m` [m] of the polyline; `time_us` [us] the call took (for the feedback)."""

    ok: bool
    reason: str
    poses: Sequence[Pose2D]
    length_m: float
    time_us: float


@runtime_checkable
class PathPlanner(Protocol):
    """The planner of `plan_path` and `follow_plan` (kind `planner`).

    `plan` finds a path on the grid from `start` (x, y, theta) to `goal` (x, y) or (x, y, theta)
    that keeps `robot_radius` [m] from every obstacle: occupied cells, and unknown ones (log-odds
    0) when `unknown_is_obstacle`. `version` is the map's change counter (`OccupancyGrid.version`,
    None when unknown): the same version with the same `cells` array is the same map, so what was
    derived from it may be kept. No path is a result (`ok` False and a reason), not an exception.
    """

    def plan(self, cells: np.ndarray, origin: tuple[float, float], resolution: float,
             start: tuple[float, float, float], goal: tuple[float, ...], *, robot_radius: float,
             unknown_is_obstacle: bool = True, version: int | None = None) -> PlanOutcome: ...


class FrontierLike(Protocol):
    """One frontier: `cells` ((N, 2) int, (ix, iy) = (column, row)) the unknown cells next to free
    ones that make it, `size_m` [m] its length (N x resolution in the course)."""

    cells: np.ndarray
    size_m: float


@runtime_checkable
class FrontierFinder(Protocol):
    """The frontier finder of `find_frontier` (kind `frontier_finder`): the frontiers of the grid
    at least `min_length` [m] long. The node then picks where to look at each from
    (`exploration.reachable_goals`) and which to visit."""

    def find(self, cells: np.ndarray, origin: tuple[float, float], resolution: float, *,
             min_length: float) -> Sequence[FrontierLike]: ...


class TagSighting(Protocol):
    """One tag in an image: `tag_id`, and `corners` (4, 2) [px, OpenCV's pixel-centre convention]
    in the order bottom-left, bottom-right, top-right, top-left of the upright tag."""

    tag_id: int
    corners: np.ndarray


@runtime_checkable
class TagFinder(Protocol):
    """The tag detector of `track_crates` (kind `tag_detector`): the tags in a camera image (grey
    (H, W) or BGR (H, W, 3) uint8). The node estimates each one's pose from its corners."""

    def detect(self, image: np.ndarray) -> Sequence[TagSighting]: ...

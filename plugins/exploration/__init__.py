"""Exploration: frontiers of the occupancy grid and how to pick the next one (course section II-C-2).

Pure algorithms on arrays (no robot, no simulator):

* `find_frontiers` (frontiers.py): unknown cells next to free ones, grouped by 8-connected
  components, short ones dropped, each with a reachable goal point that keeps a clearance;
  `GridFrontiers`, the `frontier_finder` plugin of find_frontier (`plugins.protocols.FrontierFinder`);
* `frontier_score` / `best_frontier`: which frontier to explore next;
* `reachable_goals` / `hidden_area` (goals.py): where to go to see a frontier (a `ViewPoint`:
  the reachable place nearest to it with a cell of it in view, and the cells in view from
  there), and how much unknown space lies behind it;
* `explored_fraction`: how much of the truly free space a map has seen (for tests and scoring);
* `small_obstacles` / `lookout_points` (objects.py): free-standing blobs the size of an object
  (a crate) and the places to look at each of their sides from.
"""

from .objects import SmallObstacle, lookout_points, small_obstacles
from .frontiers import (
    MIN_FRONTIER_LENGTH,
    REACHED_POSITION_THRESHOLD,
    Frontier,
    FrontierWeights,
    GridFrontiers,
    best_frontier,
    explored_fraction,
    find_frontiers,
    frontier_score,
)

__all__ = ["MIN_FRONTIER_LENGTH", "REACHED_POSITION_THRESHOLD", "Frontier", "FrontierWeights", "GridFrontiers",
           "best_frontier",
           "explored_fraction", "find_frontiers", "frontier_score"]

from .goals import ViewPoint, hidden_area, reachable_goals  # noqa: E402

__all__ = [*__all__, "ViewPoint", "hidden_area", "reachable_goals", "SmallObstacle", "lookout_points",
           "small_obstacles"]

"""Planning: the obstacle distance grid and A* (course section II-C-1).

Pure algorithms (arrays and `hal.messages` in, results out), robot-agnostic:

* `obstacle_distance`, `obstacle_mask` (obstacle_distance.py): distance [m] to the nearest obstacle
  cell (`cv2.distanceTransform`), with the course rule "log-odds >= 0 is an obstacle".
* `astar_grid` (astar.py): compiled 8-connected A* without corner cutting, octile heuristic,
  on a boolean mask; `segment_is_clear`, `shortcut_indices`, `collinear_indices` for paths.
* `Planner`, `plan`, `PlanResult`, `PlannerParams` (planner.py): clearance, the course / report obstacle cost,
  O(1) unreachability from cached connected components, poses with headings, explicit
  failure reasons (`FAILURE_REASONS`); `path_is_valid`, the course astar_test rule;
  `AstarPlanner`, the `planner` plugin (`plugins.protocols.PathPlanner`) of plan_path and
  follow_plan: a `Planner` per clearance asked for.
* `benchmark_planning` (bench.py): A* timings against pyastar2d and networkx.
* `run_astar_test` (astar_test.py, imported by name): the course's astar_test over a folder of
  grids (`botlab astar-test`, `botlab bench planning`).
"""

from .astar import astar_grid, collinear_indices, segment_is_clear, shortcut_indices, warm_up
from .bench import benchmark_planning, format_planning_benchmark, maze_grid, random_grid
from .obstacle_distance import obstacle_distance, obstacle_mask
from .planner import (COST_FORMS, FAILURE_REASONS, GOAL_IN_CLEARANCE, GOAL_IN_OBSTACLE, GOAL_OFF_MAP, OK,
                      START_IN_CLEARANCE, START_IN_OBSTACLE, START_OFF_MAP, UNREACHABLE, AstarPlanner, PlannerParams,
                      PlanResult, Planner, path_is_valid, plan)

__all__ = ["COST_FORMS", "FAILURE_REASONS", "GOAL_IN_CLEARANCE", "GOAL_IN_OBSTACLE", "GOAL_OFF_MAP", "OK",
           "START_IN_CLEARANCE", "START_IN_OBSTACLE", "START_OFF_MAP", "UNREACHABLE", "AstarPlanner", "PlanResult",
           "Planner", "PlannerParams",
           "astar_grid", "benchmark_planning", "collinear_indices", "format_planning_benchmark", "maze_grid",
           "obstacle_distance", "obstacle_mask", "path_is_valid", "plan", "random_grid", "segment_is_clear",
           "shortcut_indices", "warm_up"]

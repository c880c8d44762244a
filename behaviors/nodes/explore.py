"""Exploration as a subtree: the pieces a mission composes (missions/maze_explore.yaml).

* `find_frontier`: the best frontier of the current map (not blacklisted) -> its goal point on
  role `goal` (default /frontier_goal); FAILURE "no reachable frontier left" ends exploring.
* `plan_path`: A* (or the mission's `planner` plugin) on the current map from the pose to a goal
  (a blackboard key or a place) -> the path on role `path` (/path); FAILURE with the planner's
  reason.
* `follow_plan`: drive the path on the blackboard, re-planning every `replan_period` seconds
  as the map grows; FAILURE when a re-plan finds no way.
* `blacklist_frontier`: remember the current frontier goal as one not to try again.

Every outcome is a node status with its reason in the feedback, so it shows in the tree and the
trace; nothing here is a hidden state machine.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from py_trees.common import Status

from botlab.hal.messages import Pose2D
from botlab.plugins.control import GoToPoseParams, GoToPoseSequence, MotionController, MotionParams, room_to_turn
from botlab.plugins.exploration import MIN_FRONTIER_LENGTH, hidden_area, reachable_goals
from botlab.plugins.protocols import START_IN_CLEARANCE

from ..specs import ROBOT_CLEARANCE, Param, node
from .base import DrivingLeaf, Leaf
from .params import (FRONTIER_CHOICE, FRONTIER_PARAM, MOTION_LIMITS, PLANNER_CHOICE, PLANNER_PARAM, PURSUIT_PARAMS,
                     controller_param, scan_guard_params)
from .motion import limits_from, make_pursuit, obstacles_from, resolve_pose

BLACKLIST_KEY = "/frontier_blacklist"
MISSES_KEY = "/frontier_misses"
VIEWS_KEY = "/frontier_views"          # per view point tried: the cells of its frontier in view from it
TARGET_KEY = "/frontier_target"        # the current goal's: the cells of its frontier in view from it

#: How plan_path / follow_plan treat map cells the lidar has not seen.
UNKNOWN_PARAM = Param("unknown", "str", "obstacle", "", "unknown map cells: an obstacle, or free (plan through "
                                                        "them; the path is re-planned as they are mapped)",
                      choices=("obstacle", "free"))


def _map_of(leaf: Leaf):
    grid = leaf.read("map")
    if grid is None:
        return None
    return grid


@node("find_frontier", params=(
    Param("min_length", "float", MIN_FRONTIER_LENGTH, "m", "shortest frontier worth visiting (course 0.35)",
          minimum=0.0),
    Param("clearance", "float", ROBOT_CLEARANCE, "m", "least obstacle distance of a frontier's goal point "
          "(keep it the planner's robot_radius)", minimum=0.0),
    Param("max_goal_distance", "float", 1.5, "m", "farthest a goal may be from its frontier", minimum=0.0),
    Param("size_weight", "float", 0.25, "m/m", "metres of travel one metre of frontier is worth", minimum=0.0),
    Param("blacklist_radius", "float", 0.25, "m", "a goal this close to a place already tried is skipped",
          minimum=0.0),
    Param("views", "int", 2, "", "a frontier is given up once at least half of its cells were in view from "
          "this many places the robot stood at", minimum=1),
    Param("pocket_area", "float", 0.25, "m^2", "no second view of a frontier in front of an enclosed unknown "
          "pocket smaller than this", minimum=0.0),
    FRONTIER_PARAM), plugins=FRONTIER_CHOICE,
    reads={"map": "/map", "pose": "/pose"}, writes={"goal": "/frontier_goal"},
    doc="Pick the best reachable frontier (distance and size) and write its goal point; FAILURE when "
        "no reachable frontier is left.")
class FindFrontier(Leaf):
    """Pick the best frontier of the map and write where to go to see it: the reachable place
    nearest to it with a cell of it in view (plugins.exploration.reachable_goals) that is not a
    place already tried. A frontier still there after the robot stood at its view point gets the
    next one (a wall's end hid the room behind it), until at least half of its cells were in
    view from `views` places the robot stood at; a second view only when the unknown space
    behind it is not a pocket the map encloses, smaller than `pocket_area` (the inside of a
    box). A view counts for the cells it had in view, not for the rest of their frontier (the
    part round a wall's end, or the part a short frontier grew into through an opening)."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.finder = self.plugin("frontier_finder")

    def update(self) -> Status:
        grid, pose = _map_of(self), self.read("pose")
        if grid is None or pose is None:
            return self.fail("no map or pose yet")
        frontiers = self.finder.find(grid.cells, grid.origin, grid.resolution, min_length=self.params["min_length"])
        banned = self.ctx.blackboard.get(BLACKLIST_KEY, [])
        radius = self.params["blacklist_radius"]
        goals = reachable_goals(grid.cells, grid.origin, grid.resolution, frontiers, (pose.x, pose.y),
                                clearance=self.params["clearance"], max_distance=self.params["max_goal_distance"],
                                avoid=banned, avoid_radius=radius)
        # (reachable_goals already keeps every goal `radius` away from the places tried.)
        worth = self._worth_a_view(grid, [v.frontier for v in goals])
        candidates = [v for v, ok in zip(goals, worth) if ok]
        if not candidates:
            self.feedback_message = (f"no reachable frontier left ({len(frontiers)} frontiers, {len(goals)} with a "
                                     f"reachable view point, {len(banned)} places tried)")
            self.ctx.event(self.path, "exploration_done", frontiers=len(frontiers), blacklisted=len(banned))
            return Status.FAILURE
        weights = self.params["size_weight"]
        view = min(candidates, key=lambda v: math.hypot(v.goal[0] - pose.x, v.goal[1] - pose.y)
                   - weights * v.frontier.size_m)
        best, goal = view.frontier, view.goal
        self.write("goal", Pose2D(pose.utime, float(goal[0]), float(goal[1]), 0.0))
        # What the view point can show of the frontier: its cells in view from there.
        self.ctx.blackboard.set(TARGET_KEY, _cell_set(view.seen))
        self.feedback_message = (f"frontier of {best.size_m:.2f} m, go to ({goal[0]:.2f}, {goal[1]:.2f}); "
                                 f"{len(candidates)} candidates")
        self.ctx.event(self.path, "frontier_chosen", goal=[round(float(v), 3) for v in goal],
                       size_m=round(float(best.size_m), 3), candidates=len(candidates))
        return Status.SUCCESS

    def _worth_a_view(self, grid, frontiers) -> list[bool]:
        """For each frontier, whether to (still) go and look at it: not once at least half of its
        cells were in view from `views` view points the robot stood at (`_views_of`), and a
        second look only when more than `pocket_area` of unknown space lies behind it."""
        # A frontier is the one seen before as far as it keeps the cells in view then: one the
        # view revealed nothing of keeps them all, one it pushed back (or that grew) is new.
        views = self.ctx.blackboard.get(VIEWS_KEY, [])
        seen = [_views_of(f.cells, views) for f in frontiers]
        again = [f for f, n in zip(frontiers, seen) if 0 < n < self.params["views"]]
        areas = iter(hidden_area(grid.cells, grid.resolution, again) if again else [])
        return [n == 0 or (n < self.params["views"] and next(areas) > self.params["pocket_area"])
                for n in seen]


def _views_of(cells, views) -> int:
    """The number of views a frontier had: the largest k such that at least half of its `cells`
    ((N, 2) ix, iy) are each in k or more of the `views` (each a set of the (ix, iy) cells in
    view from a place the robot stood at); 0 for no cells."""
    counts = sorted((sum(1 for v in views if cell in v) for cell in map(tuple, cells.tolist())), reverse=True)
    return counts[(len(counts) - 1) // 2] if counts else 0


def _cell_set(cells) -> frozenset:
    """(N, 2) (ix, iy) cells as a set of tuples."""
    return frozenset(map(tuple, cells.tolist()))


@node("blacklist_frontier", params=(
    Param("reached_radius", "float", 0.12, "m", "the goal counts as reached this close", minimum=0.0),
    Param("attempts", "int", 3, "", "tries at a goal not reached before it is given up", minimum=1)),
    reads={"goal": "/frontier_goal", "pose": "/pose"},
    doc="Mark the current frontier goal as tried (reached, or given up after some tries); SUCCESS.")
class BlacklistFrontier(Leaf):
    """Mark the current frontier goal as tried; SUCCESS (exploring goes on). A goal the robot
    reached (within `reached_radius`) is not chosen again; one it did not reach (the plan failed,
    or the goal became invalid as the map grew) only after `attempts` such tries."""

    def update(self) -> Status:
        goal, pose = self.read("goal"), self.read("pose")
        if goal is None:
            return self.fail("no frontier goal to blacklist")
        bb = self.ctx.blackboard
        reached = pose is not None and math.hypot(goal.x - pose.x, goal.y - pose.y) <= self.params["reached_radius"]
        misses = dict(bb.get(MISSES_KEY, {}))
        key = (round(goal.x / 0.25), round(goal.y / 0.25))          # a 25 cm neighbourhood
        misses[key] = misses.get(key, 0) + (0 if reached else 1)
        bb.set(MISSES_KEY, misses)
        if reached or misses[key] >= self.params["attempts"]:
            banned = list(bb.get(BLACKLIST_KEY, []))
            banned.append((goal.x, goal.y))
            bb.set(BLACKLIST_KEY, banned)
            target = bb.get(TARGET_KEY)
            if target is not None:
                bb.set(VIEWS_KEY, [*bb.get(VIEWS_KEY, []), target])
            why = "reached" if reached else f"not reached in {misses[key]} tries"
            self.feedback_message = f"({goal.x:.2f}, {goal.y:.2f}) {why}; {len(banned)} places done"
            self.ctx.event(self.path, "frontier_done", goal=[round(goal.x, 3), round(goal.y, 3)], reached=reached)
        else:
            self.feedback_message = f"({goal.x:.2f}, {goal.y:.2f}) not reached (try {misses[key]})"
        return Status.SUCCESS


#: When the robot itself stands inside the clearance (it hugged a wall), plan again with these
#: fractions of the radius, down to the robot's own body radius (`robot.info.body_radius`),
#: before giving up.
RADIUS_FALLBACK = (1.0, 0.85, 0.7)


@dataclasses.dataclass(frozen=True)
class _Plan:
    """A path a node drives: its poses, length [m] and the planner's time [us]."""

    poses: list
    length_m: float
    time_us: float


def _plan(leaf: Leaf, goal_xy):
    """Plan on the current map with the node's planner (its `planner` plugin: the mission's, or
    the built-in A*, which keeps its distance grid and components per map version), with the
    node's clearance, then the fallback radii; (a `_Plan`, "") or (None, the reason)."""
    grid, pose = _map_of(leaf), leaf.read("pose")
    if grid is None or pose is None:
        return None, "no map or pose yet"
    if not hasattr(leaf, "_radii"):
        r, body = leaf.params["robot_radius"], leaf.robot.info.body_radius
        leaf._radii = [max(r * f, min(r, body)) for f in RADIUS_FALLBACK]  # type: ignore[attr-defined]  # the leaf's own, made on first use
    # unknown "free": plan through cells the lidar has not seen yet (they are mapped as the
    # robot goes, and follow_plan re-plans), as for a goal the camera found beyond the map.
    unknown_blocks = leaf.params.get("unknown", "obstacle") == "obstacle"

    def plan(start, radius):
        return leaf.planner.plan(grid.cells, grid.origin, grid.resolution, start, goal_xy, robot_radius=radius,
                                 unknown_is_obstacle=unknown_blocks, version=grid.version)

    result: Any = None                  # a PlanResult: the loop below runs at least once
    start = (pose.x, pose.y, pose.theta)
    for radius in leaf._radii:  # type: ignore[attr-defined]  # as above
        result = plan(start, radius)
        if result.ok or result.reason != START_IN_CLEARANCE:
            break
    poses = list(result.poses) if result.ok else []
    if not result.ok and result.reason == START_IN_CLEARANCE:
        # Still hugging a wall: plan from the nearest point with the full clearance (within
        # ESCAPE_RADIUS), and get there first.
        escape = _escape_point(grid, (pose.x, pose.y), leaf.params["robot_radius"])
        if escape is not None:
            result = plan((*escape, pose.theta), leaf._radii[0])  # type: ignore[attr-defined]  # as above
            if result.ok:
                poses = [Pose2D(pose.utime, pose.x, pose.y, pose.theta)] + list(result.poses)
    if not result.ok:
        return None, result.reason
    return _Plan(poses, float(result.length_m), float(result.time_us)), ""


#: How far the robot may go to get out of the clearance zone before a plan [m].
ESCAPE_RADIUS = 0.3


def _escape_point(grid, xy, radius: float):
    """The nearest known-free point with `radius` of clearance within ESCAPE_RADIUS, or None."""
    import numpy as np
    from botlab.plugins.planning import obstacle_distance
    d = obstacle_distance(grid.cells, grid.resolution)
    r = grid.resolution
    c0 = int((xy[0] - grid.origin[0]) / r)
    r0 = int((xy[1] - grid.origin[1]) / r)
    k = int(ESCAPE_RADIUS / r) + 1
    rows = slice(max(r0 - k, 0), r0 + k + 1)
    cols = slice(max(c0 - k, 0), c0 + k + 1)
    window = d[rows, cols]
    ok = (window > radius) & (grid.cells[rows, cols] < 0)
    if not ok.any():
        return None
    rr, cc = np.nonzero(ok)
    rr, cc = rr + rows.start, cc + cols.start
    dist = np.hypot(rr - r0, cc - c0)
    i = int(np.argmin(dist))
    if dist[i] * r > ESCAPE_RADIUS:
        return None
    return (grid.origin[0] + (cc[i] + 0.5) * r, grid.origin[1] + (rr[i] + 0.5) * r)


@node("plan_path", params=(
    Param("goal", "pose", None, "m", "a place or [x, y]; without it the pose on role goal"),
    Param("robot_radius", "float", ROBOT_CLEARANCE, "m", "clearance the path keeps from obstacles", minimum=0.0),
    UNKNOWN_PARAM, PLANNER_PARAM), plugins=PLANNER_CHOICE,
    reads={"map": "/map", "pose": "/pose"}, optional_reads={"goal": "/frontier_goal"}, writes={"path": "/path"},
    doc="A* (or the mission's planner) on the current map from the pose to a goal; writes the path, or "
        "FAILURE with the reason.")
class PlanPath(Leaf):
    """A* (the `planner` plugin) from the pose to `goal` (a place or [x, y]) or, without it, to
    the pose on role `goal` (default /frontier_goal); writes the path (role `path`)."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.planner = self.plugin("planner")
        g = self.params["goal"]
        self.fixed_goal = None if g is None else resolve_pose(self.ctx, g, self.path)

    def update(self) -> Status:
        if self.fixed_goal is not None:
            goal = self.fixed_goal[:2]
        else:
            target = self.read("goal")
            if target is None:
                return self.fail(f"no goal on {self.keys['goal']}")
            goal = (target.x, target.y)
        result, reason = _plan(self, goal)
        if result is None:
            self.ctx.event(self.path, "plan_failed", goal=[round(goal[0], 3), round(goal[1], 3)], reason=reason)
            return self.fail(f"no path to ({goal[0]:.2f}, {goal[1]:.2f}): {reason}")
        self.write("path", result.poses)
        self.feedback_message = f"{len(result.poses)} poses, {result.length_m:.2f} m, {result.time_us:.0f} us"
        return Status.SUCCESS


#: The scan guard (plugins.control.scan_guard): how long follow_plan stands stopped by it before
#: backing off [s], how far it backs off [m] and how fast [m/s]; then it re-plans.
GUARD_HOLD = 0.3
GUARD_BACKOFF = 0.05
GUARD_BACKOFF_SPEED = 0.08
#: After this many back-offs in one run, follow_plan fails (the re-plans keep the blocked way).
GUARD_MAX_BACKOFFS = 3
#: Room to turn with a crate on the tines (plugins.control.turn_room): what the crate's outline,
#: swung round by a turn on the spot, keeps from the map's obstacle cells [m] (the half cell
#: from a cell's centre to its face and about a centimetre of pose error; less than the
#: mission's carry_radius minus the crate's far corner, 0.28 - 0.251 m, so a turn anywhere on
#: a path planned with the crate's clearance has room), how far follow_plan backs up at most to
#: find room [m], and how often in one run (then it turns where it is).
TURN_MARGIN = 0.025
TURN_ROOM_BACKUP = 0.3
TURN_ROOM_MAX_BACKOFFS = 3


@node("follow_plan", params=(
    Param("replan_period", "float", 2.0, "s", "re-plan to the path's end this often (the map grows)", minimum=0.1),
    Param("robot_radius", "float", ROBOT_CLEARANCE, "m", "clearance of the re-planned path", minimum=0.0),
    UNKNOWN_PARAM,
    controller_param(),
    *[p if p.name != "tolerance" else Param("tolerance", "float", 0.05, "m", "waypoint reached within",
                                            minimum=0.001) for p in MOTION_LIMITS], *PURSUIT_PARAMS,
    *scan_guard_params(True), PLANNER_PARAM), plugins=PLANNER_CHOICE,
    reads={"map": "/map", "pose": "/pose", "path": "/path"}, writes={"path": "/path"},
    optional_reads={"carried": "/carried"},
    doc="Drive the planned path, re-planning as the map grows; FAILURE when no way is left.")
class FollowPlan(DrivingLeaf):
    """Drive the path on role `path`, re-planning to its end every `replan_period` seconds of
    robot time on the current map (the `planner` plugin); SUCCESS at the end, FAILURE when no way
    is left. With a crate on the tines (role `carried`) its scan guard drops the crate's returns
    (plugins.control.scan_guard `Load`), and before a turn on the spot where the map shows no
    room for the crate's swing it backs up, straight, to where it does, then re-plans from there
    (plugins.control.turn_room; the lidar cannot see past the crate)."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.planner = self.plugin("planner")

    def initialise(self) -> None:
        self.controller: Any = None     # the chosen controller (no common base class)
        self._last_plan = self.ctx.now()
        self._goal: tuple[float, float] = None  # type: ignore[assignment]  # set on the first update
        self._blocked_since: float | None = None      # robot time the scan guard stopped the robot [s]
        self._backing = 0.0             # still to back off after a stop [m]
        self._backoffs = 0              # back-offs in this run of the node
        self._backing_why = ""          # what the back-off is for (the feedback message)
        self._plans = 0                 # paths started in this run (a turn's room is checked once per corner)
        self._room_checked: tuple[int, int] | None = None   # (path, waypoint) whose turn was checked
        self._room_backoffs = 0         # back-offs for room to turn in this run
        self._obstacles: tuple[int, Any] | None = None      # (map version, its ObstacleMap or None)

    def _start(self, poses, pose=None) -> None:
        self._plans += 1
        points = [(p.x, p.y) for p in poses[1:]] or [(poses[-1].x, poses[-1].y)]
        kind = self.params.get("controller", "turn_drive")
        if kind == "pursuit":
            # The plan's corners shape the path; only its end is a point to reach.
            self.controller = make_pursuit(self, points, pose, checkpoints=False)
            return
        if kind == "smooth":
            params: Any = GoToPoseParams(d_end_crit=self.params["tolerance"], limits=limits_from(self.params))
            self.controller = GoToPoseSequence(points, params)
            return
        params = MotionParams(d_end_crit=self.params["tolerance"], fwd_kp=2.0, limits=limits_from(self.params))
        self.controller = MotionController(points, params)

    def update(self) -> Status:
        pose = self.read("pose")
        path = self.read("path")
        if pose is None or not path:
            return self.fail("no pose or path")
        here = (pose.x, pose.y, pose.theta)
        if self.controller is None:
            self._goal = (path[-1].x, path[-1].y)
            self._start(path, here)
        now = self.ctx.now()
        if now - self._last_plan >= self.params["replan_period"]:
            self._last_plan = now
            result, reason = _plan(self, self._goal)
            if result is None:
                self.robot.stop()
                return self.fail(f"re-plan to ({self._goal[0]:.2f}, {self._goal[1]:.2f}) failed: {reason}")
            self.write("path", result.poses)
            self._start(result.poses, here)
        if self._backing > 0.0:
            return self._back_off(now)
        backup = self._room_to_turn(here)
        if backup > 0.0:
            self._backing, self._backing_why = backup, "backing up to where the crate has room to turn"
            return self._back_off(now)
        vx, wz = self.controller.command((pose.x, pose.y, pose.theta), self.robot.info.period)
        status = self.send(vx, wz, self.controller)
        guard = getattr(self, "_scan_guard", None)
        if guard is not None and guard.blocked and status == Status.RUNNING:
            if self._blocked_since is None:
                self._blocked_since = now
            elif now - self._blocked_since >= GUARD_HOLD:
                # The scan says the body is about to touch something the plan says is clear:
                # the estimate is off. Back off a little, then re-plan from where it then is.
                self._blocked_since = None
                self._backoffs += 1
                if self._backoffs > GUARD_MAX_BACKOFFS:
                    # Re-planning on the estimate keeps taking the way the scan says is blocked:
                    # give up, so the tree's recovery acts (a fallback, a retry, the next frontier).
                    self.robot.stop()
                    return self.fail(f"scan guard: stopped {self._backoffs} times short of a return "
                                     f"{guard.room + guard.params.margin:.3f} m ahead of the body that the map "
                                     f"does not show; giving up this path")
                self._backing, self._backing_why = GUARD_BACKOFF, "scan guard: backing off before re-planning"
                self.ctx.event(self.path, "scan_guard_backoff", room_m=round(guard.room, 4))
        else:
            self._blocked_since = None
        return status

    def _back_off(self, now: float) -> Status:
        period = self.robot.info.period
        vx, wz = self.guarded(-GUARD_BACKOFF_SPEED, 0.0)
        self.robot.drive(vx, wz)
        self._backing -= abs(vx) * period
        if vx == 0.0 or self._backing <= 0.0:
            self._backing = 0.0
            self._last_plan = -math.inf          # re-plan on the next tick
        self.feedback_message = self._backing_why
        return Status.RUNNING

    def _room_to_turn(self, here) -> float:
        """How far to back up [m] before the turn on the spot the controller is about to make
        (0.0: turn here). Only with a crate on the tines and the turn-and-drive controller, once
        per corner, at most TURN_ROOM_MAX_BACKOFFS times a run."""
        c = self.controller
        if getattr(c, "state", None) != "INITIAL_TURN" or self._room_backoffs >= TURN_ROOM_MAX_BACKOFFS:
            return 0.0
        corner = (self._plans, c.index)
        if corner == self._room_checked:
            return 0.0
        self._room_checked = corner
        load = self._carried_load()
        grid = self.read("map")
        if load is None or grid is None:
            return 0.0
        if self._obstacles is None or self._obstacles[0] != grid.version:
            self._obstacles = (grid.version, obstacles_from(self))   # a distance transform: once per map
        obstacles = self._obstacles[1]
        if obstacles is None:
            return 0.0
        w = c.waypoints[c.index]
        backup = room_to_turn(load, here, (w.x, w.y), obstacles, TURN_MARGIN, self.robot.info.body_radius,
                              TURN_ROOM_BACKUP)
        if backup is None:
            self.ctx.event(self.path, "turn_without_room", at=[round(here[0], 3), round(here[1], 3)])
            return 0.0
        if backup > 0.0:
            self._room_backoffs += 1
            self.ctx.event(self.path, "turn_room_backoff", distance_m=round(backup, 4),
                           at=[round(here[0], 3), round(here[1], 3)])
        return backup

"""Motion leaves: odometry as a service, and the nodes that drive (drive_to, follow_path, turn,
drive_square). They read the pose estimate from the blackboard (role `pose`, default `/pose`)
and command the robot through the HAL; the control laws live in `plugins.control`.

The driving nodes take a `controller:` (`make_controller`):

* `turn_drive` (default): the course's turn on the spot, drive straight, final turn, stopping
  at every waypoint (`MotionController`);
* `smooth`: the polar go-to-pose law to each waypoint in turn (`GoToPoseController`, chained by
  `GoToPoseSequence`), which slows to a stop at each;
* `pursuit`: through the waypoints without stopping (`PursuitController`): rounded corners that
  pass over each waypoint, a speed profile planned along the whole path within the limits, the
  robot's wheel limits and `lateral_accel`, and turns on the spot only where the path reverses.
  The turns keep `clearance` from the obstacles of the map on role `map` when there is one.
"""

from __future__ import annotations

import math
from typing import Any

from py_trees.common import Status

from botlab.hal.messages import Pose2D
from botlab.plugins.control import (
    GoToPoseController, GoToPoseParams, GoToPoseSequence, MotionController, MotionLimits, MotionParams,
    ObstacleMap, PursuitController, PursuitParams,
)

from ..specs import REQUIRED, Param, node
from .base import DrivingLeaf, Leaf
from .params import MOTION_LIMITS, POSE_IN, PURSUIT_CLEARANCE, PURSUIT_PARAMS, controller_param, scan_guard_params


class MissionSetupError(Exception):
    """A node cannot start with what the run gives it (an unknown place, a missing plugin)."""


def resolve_pose(ctx, value, path: str):
    """(x, y[, theta]) from a pose parameter: numbers, or a place name of the world."""
    if isinstance(value, str):
        if value not in ctx.places:
            known = ", ".join(sorted(ctx.places)) or "none (this backend has no named places)"
            raise MissionSetupError(f"{path}: unknown place '{value}'; places: {known}")
        return tuple(ctx.places[value])
    return tuple(value)


def limits_from(params) -> MotionLimits:
    return MotionLimits(max_vx=params["max_speed"], max_wz=params["max_turn_rate"],
                        max_ax=params["max_accel"], max_aw=params["max_turn_accel"])


@node("odometry", reads={"encoders": "/encoders", "imu": "/imu", "odometry": "/odometry"},
      writes={"pose": "/pose"}, plugin_kind="odometry",
      doc="Service: integrate the encoders (and gyro) with an odometry plugin, publish the pose. "
          "RUNNING for ever; run it in a parallel beside the task.")
class Odometry(Leaf):
    """Service: every tick, feed the encoders (and the gyro) to an odometry plugin and publish
    its pose on role `pose` (default /pose). Starts from the robot's odometry at its first tick.
    RUNNING for ever: put it in a parallel beside the task."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.estimator = self.ctx.plugins[self.params["plugin"]]
        self._started = False
        self._last_utime = None

    def update(self) -> Status:
        enc = self.read("encoders")
        if enc is None:
            return Status.RUNNING
        if not self._started:
            start = self.read("odometry")
            if start is not None:
                self.estimator.reset(start.x, start.y, start.theta)
            self._started = True
            self._last_utime = enc.utime
            self.write("pose", self.estimator.pose)
            return Status.RUNNING
        if enc.utime != self._last_utime:
            self._last_utime = enc.utime
            imu = self.read("imu")
            try:
                pose = self.estimator.update(enc, imu)
            except TypeError:                       # encoder-only estimators take one argument
                pose = self.estimator.update(enc)
            self.write("pose", pose)
        p = self.estimator.pose
        self.feedback_message = f"({p.x:.3f}, {p.y:.3f}, {p.theta:.3f})"
        return Status.RUNNING


class _Driver(DrivingLeaf):
    """Shared by the driving nodes: a controller stepped with the pose from the blackboard."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.period = self.robot.info.period if self.robot is not None else 0.02

    def pose_now(self):
        pose = self.read("pose")
        self._pose_utime = getattr(pose, "utime", None)
        return None if pose is None else (pose.x, pose.y, pose.theta)

    def waypoints(self, pose) -> list:
        raise NotImplementedError

    def make_controller(self, waypoints, pose=None):
        """The controller named by the node's `controller` parameter (module docstring)."""
        kind = self.params.get("controller", "turn_drive")
        if kind == "pursuit":
            return make_pursuit(self, waypoints, pose, checkpoints=True)
        if kind == "smooth":
            params = GoToPoseParams(d_end_crit=self.params["tolerance"], limits=limits_from(self.params))
            return GoToPoseSequence(waypoints, params)
        params = MotionParams(d_end_crit=self.params["tolerance"], fwd_kp=self.params["approach_gain"],
                              min_vx=min(self.params["min_speed"], self.params["max_speed"]),
                              limits=limits_from(self.params))
        return MotionController(waypoints, params)

    def initialise(self) -> None:
        self.controller: Any = None     # make_controller's (no common base class)
        self._reached = 0
        self._missed = 0

    def update(self) -> Status:
        pose = self.pose_now()
        if pose is None:
            return self.fail(f"no pose on {self.keys['pose']}")
        if self.controller is None:
            points = self.waypoints(pose)
            self.controller = self.make_controller(points, pose)
            length = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip([pose] + points[:-1], points))
            self.ctx.event(self.path, "path_started", length_m=round(length, 4),
                           lower_bound_s=round(length / self.params["max_speed"], 3),
                           waypoints=[[round(v, 4) for v in p[:2]] for p in points])
        vx, wz = self.controller.command(pose, self.period)
        reached = getattr(self.controller, "reached", None)
        if reached is not None and len(reached) > self._reached:
            for r in reached[self._reached:]:
                goal = self.controller.waypoints[r.index]
                self.ctx.event(self.path, "waypoint_reached", index=r.index, goal=[goal.x, goal.y],
                               estimate=[round(v, 5) for v in r.pose], estimate_utime=self._pose_utime)
            self._reached = len(reached)
        missed = getattr(self.controller, "missed", None)
        if missed is not None and len(missed) > self._missed:
            for index, closest in missed[self._missed:]:
                goal = self.controller.waypoints[index]
                self.ctx.event(self.path, "waypoint_missed", index=index, goal=[goal.x, goal.y], closest_m=closest)
            self._missed = len(missed)
        return self.send(vx, wz, self.controller)


@node("drive_to", params=(
    Param("goal", "pose", REQUIRED, "m, rad", "[x, y] or [x, y, theta], or a place name"),
    controller_param(), *MOTION_LIMITS, *PURSUIT_PARAMS, PURSUIT_CLEARANCE, *scan_guard_params(False)),
    reads=POSE_IN, optional_reads={"map": "/map", "carried": "/carried"}, doc="Drive to a pose on the pose estimate.")
class DriveTo(_Driver):
    """Drive to `goal` (x, y[, theta] or a place). controller: `turn_drive` (turn, drive
    straight, final turn), `smooth` (the polar go-to-pose law) or `pursuit`."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.goal = resolve_pose(self.ctx, self.params["goal"], self.path)

    def waypoints(self, pose):
        return [self.goal]

    def make_controller(self, waypoints, pose=None):
        if self.params["controller"] == "smooth":
            params = GoToPoseParams(d_end_crit=self.params["tolerance"], limits=limits_from(self.params))
            return GoToPoseController(waypoints[0], params)
        return super().make_controller(waypoints, pose)


@node("follow_path", params=(
    Param("waypoints", "poses", REQUIRED, "m, rad", "points in order: [x, y], [x, y, theta] or place names"),
    controller_param(), *MOTION_LIMITS, *PURSUIT_PARAMS, PURSUIT_CLEARANCE, *scan_guard_params(False)),
    reads=POSE_IN, optional_reads={"map": "/map", "carried": "/carried"},
    doc="Drive through waypoints in order (controller turn_drive: turn, drive, final turn at each; pursuit: "
        "through them without stopping).")
class FollowPath(_Driver):
    """Drive through `waypoints` in order (each x, y[, theta] or a place)."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.points = [resolve_pose(self.ctx, w, self.path) for w in self.params["waypoints"]]

    def waypoints(self, pose):
        return self.points


@node("turn", params=(
    Param("angle", "float", REQUIRED, "rad", "turn by this much, counter-clockwise positive",
          minimum=-4 * math.pi, maximum=4 * math.pi),
    *MOTION_LIMITS), reads=POSE_IN, doc="Turn on the spot by an angle.")
class Turn(_Driver):
    """Turn on the spot by `angle` [rad] (counter-clockwise positive) from the heading at start."""

    def waypoints(self, pose):
        x, y, th = pose
        return [(x, y, math.remainder(th + self.params["angle"], 2 * math.pi))]


@node("drive_square", params=(
    Param("side", "float", 1.0, "m", "side of the square", minimum=0.05, maximum=20.0),
    Param("loops", "int", 1, "", "times round", minimum=1, maximum=1000),
    Param("direction", "str", "ccw", "", "turn left (ccw) or right (cw) at the corners", choices=("ccw", "cw")),
    controller_param(), *MOTION_LIMITS, *PURSUIT_PARAMS, PURSUIT_CLEARANCE), reads=POSE_IN,
    optional_reads={"map": "/map"}, doc="Drive a square from the current pose (report Fig. 4-5).")
class DriveSquare(_Driver):
    """Drive a square of `side` [m], `loops` times, starting at the current pose and heading,
    turning left (`direction: ccw`) or right (`cw`) at each corner."""

    def waypoints(self, pose):
        x, y, th = pose
        side = self.params["side"]
        turn = math.pi / 2 if self.params["direction"] == "ccw" else -math.pi / 2
        points = []
        cx, cy, heading = x, y, th
        for _ in range(self.params["loops"]):
            for _ in range(4):
                cx += side * math.cos(heading)
                cy += side * math.sin(heading)
                heading = math.remainder(heading + turn, 2 * math.pi)
                points.append((cx, cy, heading))
        return points


def obstacles_from(leaf) -> ObstacleMap | None:
    """The distance to the obstacles of the map on the leaf's role `map`, if it reads one and
    a map is there (cells with log-odds > 0 are obstacles; unknown ones are not: a map still
    being built must not wall the robot in)."""
    if "map" not in leaf.keys:
        return None
    grid = leaf.read("map")
    if grid is None:
        return None
    from botlab.plugins.planning import obstacle_distance
    dist = obstacle_distance(grid.cells, grid.resolution, unknown_is_obstacle=False)
    return ObstacleMap(dist, tuple(grid.origin), float(grid.resolution))


def make_pursuit(leaf, waypoints, pose, checkpoints: bool = True) -> PursuitController:
    """A `PursuitController` from a driving leaf's parameters and its robot's wheel limits and
    response lag, the obstacles of its map (if any), from `pose` (x, y, theta)."""
    info = leaf.robot.info if leaf.robot is not None else None
    lag = getattr(info, "response_lag", None)
    params = PursuitParams(
        tolerance=leaf.params["tolerance"], lateral_accel=leaf.params.get("lateral_accel", PursuitParams.lateral_accel),
        latency=PursuitParams.latency if lag is None else lag,
        clearance=leaf.params.get("clearance", leaf.params.get("robot_radius", 0.0)) or 0.0,
        base_radius=info.base_radius if info is not None else PursuitParams.base_radius,
        wheel_limits=getattr(info, "wheel_limits", None), limits=limits_from(leaf.params))
    return PursuitController(waypoints, params, start=pose, obstacles=obstacles_from(leaf), checkpoints=checkpoints)


def pose_tuple(pose: Pose2D) -> tuple[float, float, float]:
    return (pose.x, pose.y, pose.theta)

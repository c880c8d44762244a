"""A guard on the raw lidar scan in the driving path, independent of the pose estimate.

A path planned on the SLAM map keeps its clearance from the walls *on the estimate*; when the
estimate is a few centimetres off for a moment (seen: 5 cm in 0.6 m maze cells) the margin
between the clearance and the body is used up and the body touches a wall. The scan itself
still shows where the walls are relative to the robot. `ScanGuard` takes the returns of the
latest revolution in the robot frame (x forward, y left [m]) and limits the forward (or
backward) speed so the body, a circle of `body_radius` plus `margin`, can stop before it
touches a return in the direction of travel:

* the room ahead: for each return with along-track a > 0 (a = x driving forward, -x backward)
  and |y| < R = body_radius, the body can move a - sqrt(R^2 - y^2) straight on before it
  touches it; the room is the least of these (inf: nothing in the way), less `margin`. A return
  beside the body's sweep (|y| >= R) never stops it, so driving along a wall, however near, is
  not slowed (an inflated circle would stop the robot beside every wall nearer than R + margin:
  seen as a dead lock in 0.6 m maze cells); heading toward the wall brings its returns into the
  sweep.
* the speed allowed: v with v * latency + v^2 / (2 decel) <= room, so the robot stops within the
  room after a command's latency; 0 when the room is used up. Turning on the spot is never
  limited (the body is a circle about the centre of rotation).
* returns the lidar no longer sees (nearer than its minimum range, 0.15 m on the RPLidar A1)
  are kept: between scans the guard's points move with the commanded motion, and a point nearer
  than `min_range` stays after the next scan (which cannot show it) until it is out of it —
  or until a gap of more than `max_gap` in the guard's feed: it then no longer knows how the
  robot moved since, so what it kept is forgotten (seen: a node run again after another node
  drove the robot 0.6 m kept a stack's corner 0.1 m ahead of the body for the rest of the run).
  What the robot drove past while no guarded node ran is not lost, though: the runner keeps a
  guard of its own fed every tick (the near field, `RunContext.near_field`), and a guard fed for
  the first time, or again after a gap, starts from the returns it keeps under the minimum range
  (`observe_scan(near=...)`; seen: a pick's path started 0.02 m from a crate's corner, which
  the path before it had been stopped by, and drove into it).
* a load the robot carries (`carry`, a `Load`: the crate on the fork tines, a rectangle that
  moves with the body, 0.09-0.24 m ahead of the centre on the MBot) is part of the body: the
  returns off it are dropped (else they stop the body at once: they are in its sweep). What
  stands straight ahead of the load the guard cannot see: the crate shadows the lidar over +-40
  degrees ahead (its near face 0.09 m from a lidar at the centre, 0.075 m to each side), so a
  path for a robot carrying a load must keep the load clear on the map (missions/stack_crates.yaml:
  `carry_radius`).

Pure computation on numbers; a node feeds it the scan's points (`hal.messages.scan_to_world`
with the identity pose gives them in the robot frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from botlab.hal.messages import Pose2D, RobotInfo, scan_to_world


@dataclass(frozen=True)
class ScanGuardParams:
    """body_radius [m] (default the MBot Classic's, `RobotInfo`'s; nodes give the robot's);
    margin [m] kept between body and returns; decel [m/s^2] the stop may use; latency [s]
    between a command and the motion; min_range [m]: the lidar's, below which a return drops
    out of the scan (those are kept, moved with the robot, until seen again); max_gap [s]: the
    longest gap between two feeds (`observe_scan`) over which the kept returns are still moved
    with the robot — after a longer one (the node stood idle while others drove) they are dropped."""

    body_radius: float = RobotInfo.body_radius
    margin: float = 0.02
    decel: float = 0.5
    latency: float = 0.1
    min_range: float = 0.15
    max_gap: float = 0.25


def room_ahead(points: np.ndarray, radius: float, direction: float = 1.0) -> float:
    """How far [m] a circle of `radius` [m] at the origin can move straight along +x
    (`direction` 1) or -x (-1) before it touches one of `points` ((N, 2) x, y in the robot
    frame); inf when none is in its way; 0 when one ahead of the centre is inside it already."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not len(pts):
        return math.inf
    a = direction * pts[:, 0]
    y = np.abs(pts[:, 1])
    ahead = (a > 0.0) & (y < radius)       # a return inside the circle but behind it: moving away
    if not ahead.any():
        return math.inf
    gap = a[ahead] - np.sqrt(radius * radius - y[ahead] ** 2)
    return float(max(gap.min(), 0.0))


def allowed_speed(room: float, decel: float, latency: float) -> float:
    """The fastest speed [m/s] from which the robot stops within `room` [m] after `latency` [s]
    at `decel` [m/s^2]: v latency + v^2 / (2 decel) = room."""
    if not math.isfinite(room):
        return math.inf
    if room <= 0.0:
        return 0.0
    at = decel * latency
    return -at + math.sqrt(at * at + 2.0 * decel * room)


#: Around the carried load [m], returns are its own (flat sides, ~1 cm range noise; the margin
#: plugins.slam.carried.BOX_MARGIN keeps out of the scan SLAM matches, for the same reason).
LOAD_MARGIN = 0.03


@dataclass(frozen=True)
class Load:
    """A load carried with the body, in the robot frame (x forward, y left [m]): the rectangle
    x_min <= x <= x_max, y_min <= y <= y_max (a box's bounding box in that frame)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    @classmethod
    def box(cls, centre: tuple[float, float, float], half_size: float) -> "Load":
        """The bounding rectangle of a square box (centre x, y [m] and heading [rad] in the robot
        frame, half side `half_size` [m])."""
        cx, cy, th = centre
        h = half_size * (abs(math.cos(th)) + abs(math.sin(th)))
        return cls(cx - h, cx + h, cy - h, cy + h)

    def contains(self, points: np.ndarray, grow: float = 0.0) -> np.ndarray:
        """Which of `points` ((N, 2), robot frame [m]) lie inside the rectangle grown by `grow` [m]."""
        x, y = points[:, 0], points[:, 1]
        return ((x >= self.x_min - grow) & (x <= self.x_max + grow)
                & (y >= self.y_min - grow) & (y <= self.y_max + grow))


class ScanGuard:
    """Stateful guard: `observe(points, scan_id)` on each new scan, `limit(vx, wz, period)` on each
    command (module docstring). Between scans its points move with the commanded motion (dead
    reckoning over a fraction of a second, not the pose estimate); a point that comes nearer
    than the lidar's minimum range stays in the guard's points after the next scan (which cannot
    show it) until it is out of that range again. `blocked` is True while the last command was
    cut to 0 by it; `room` the room in the direction of the last command [m]; `cuts` counts the
    commands it slowed."""

    def __init__(self, params: ScanGuardParams | None = None):
        self.params = params or ScanGuardParams()
        self._points = np.zeros((0, 2))
        self._scan_id = None
        self.room = math.inf
        self.blocked = False
        self.cuts = 0
        self._fed_at: float | None = None     # robot time of the last observe_scan [s]
        self.load: Load | None = None

    def carry(self, load: Load | None) -> None:
        """The load the robot carries now (None: none): its returns are dropped, from what the
        guard holds and from every scan it is fed."""
        self.load = load
        self._points = self._without_load(self._points)

    def _without_load(self, points: np.ndarray) -> np.ndarray:
        """`points` less those on the carried load (all of them without one)."""
        if self.load is None or not len(points):
            return points
        return points[~self.load.contains(points, LOAD_MARGIN)]

    def forget(self) -> None:
        """Drop every return held (the next scan starts afresh): the motion since they were
        seen is not known."""
        self._points = np.zeros((0, 2))
        self._scan_id = None
        self.room = math.inf
        self.blocked = False

    @property
    def radius(self) -> float:
        return self.params.body_radius

    @property
    def points(self) -> np.ndarray:
        """The returns the guard holds now, in the robot frame (N, 2) [m]."""
        return self._points

    def hidden(self) -> np.ndarray:
        """The returns held nearer than the lidar's minimum range (N, 2) [m], robot frame: the
        scan cannot show them."""
        pts = self._points
        return pts[np.hypot(pts[:, 0], pts[:, 1]) < self.params.min_range] if len(pts) else pts

    def coast(self, vx: float, wz: float, period: float) -> None:
        """Move what the guard holds by the robot's motion (vx [m/s], wz [rad/s]) over
        `period` [s], without a command to limit."""
        self._move(vx, wz, period)

    def observe_scan(self, scan, now: float, lidar_offset=(0.0, 0.0), speed: float = 0.0,
                     near: "ScanGuard | None" = None) -> None:
        """A new `LidarScan` (the same object again is ignored): its returns in the robot frame
        (`hal.messages.scan_to_world` from the identity pose), each moved back by the `speed`
        [m/s] the robot drove at since its own ray time (`scan.times` [us]; `now` [s] on the
        scan's clock): a revolution lasts ~0.15 s, 4 cm at 0.25 m/s. Fed again after more than
        `max_gap` [s] (robot time), the guard first forgets what it held. Fed for the first
        time or after such a gap, it starts from the `near` guard's `hidden` returns (one fed
        every tick, which followed the robot meanwhile)."""
        fresh = self._fed_at is None or now - self._fed_at > self.params.max_gap
        if self._fed_at is not None and fresh:
            self.forget()
        if fresh and near is not None:
            self._points = self._without_load(near.hidden()).copy()
        self._fed_at = now
        if scan is None or id(scan) == self._scan_id:
            return
        points = scan_to_world(scan, Pose2D(0, 0.0, 0.0, 0.0), lidar_offset)
        ranges = np.asarray(scan.ranges, dtype=np.float64)
        times = np.asarray(scan.times, dtype=np.float64)[np.isfinite(ranges) & (ranges > 0)]
        ages = now - times * 1e-6
        if len(ages) != len(points) or not np.all((ages > -0.05) & (ages < 1.0)):
            ages = np.zeros(len(points))            # not on one clock: take the scan as of now
        self.observe(points, id(scan), ages=np.clip(ages, 0.0, None), speed=speed)

    def observe(self, points, scan_id=None, ages=0.0, speed: float = 0.0) -> None:
        """A new revolution: its returns in the robot frame ((N, 2) [m]). `ages` [s] (one, or
        one per point) since they were seen and the forward `speed` [m/s] meanwhile shift them
        toward the robot; those on the carried load (`carry`) are dropped."""
        if scan_id is not None and scan_id == self._scan_id:
            return
        self._scan_id = scan_id
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2).copy()
        if speed != 0.0:
            pts[:, 0] -= speed * np.minimum(np.asarray(ages, dtype=np.float64), 0.5)
        pts = self._without_load(pts)                # the load itself, not the world
        hidden = self.hidden()
        if len(hidden):
            pts = np.vstack([pts, hidden])
        self._points = pts

    def _move(self, vx: float, wz: float, period: float) -> None:
        """Move the points by the robot's motion over `period` (the frame goes with the robot)."""
        if not len(self._points) or (vx == 0.0 and wz == 0.0):
            return
        dth = wz * period
        c, s = math.cos(dth), math.sin(dth)
        x = self._points[:, 0] - vx * period
        y = self._points[:, 1]
        self._points = np.column_stack([c * x + s * y, -s * x + c * y])

    def room_for(self, vx: float) -> float:
        """The room [m] in the direction of `vx`: how far the body can go before it comes within
        `margin` (along its track) of a return in its sweep."""
        room = room_ahead(self._points, self.params.body_radius, 1.0 if vx >= 0.0 else -1.0)
        return room - self.params.margin

    def limit(self, vx: float, wz: float, period: float, moving: tuple[float, float] | None = None) -> tuple[float, float]:
        """(vx, wz) with vx cut to what the room in its direction allows; wz unchanged. The
        points move by `moving` (vx, wz), the robot's measured motion (odometry), over `period`
        (default: by the command let through)."""
        p = self.params
        if vx == 0.0:
            self.blocked = False
            self._move(*(moving or (0.0, wz)), period)
            return vx, wz
        room = self.room_for(vx)
        self.room = room
        v = allowed_speed(room, p.decel, p.latency)
        out = vx
        if abs(vx) > v:
            out = math.copysign(v, vx) if v > 1e-3 else 0.0
            self.cuts += 1
        self.blocked = out == 0.0
        self._move(*(moving or (out, wz)), period)
        return out, wz

    def nearest_in_way(self, vx: float = 1.0):
        """The return (x, y) [m] that sets the room in the direction of `vx`, or None."""
        pts = self._points
        if not len(pts):
            return None
        a, y = (1.0 if vx >= 0 else -1.0) * pts[:, 0], np.abs(pts[:, 1])
        r = self.params.body_radius
        ahead = (a > 0) & (y < r)
        if not ahead.any():
            return None
        gap = np.where(ahead, a - np.sqrt(np.clip(r * r - y * y, 0.0, None)), np.inf)
        return tuple(round(float(v), 4) for v in pts[int(np.argmin(gap))])

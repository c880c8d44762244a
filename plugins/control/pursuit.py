"""A path follower that does not stop: rounded corners, a speed profile, pure pursuit on it.

Description
    `PursuitController` drives through waypoints without stopping at them. It is built on the
    ideas of Nav2's Regulated Pure Pursuit (Macenski et al., "Regulated Pure Pursuit for Robot
    Path Tracking", Autonomous Robots 2023): a carrot on the path at a speed-scaled lookahead
    distance, the arc to it (curvature 2 y / d^2 in the robot frame), linear speed regulated by
    curvature and by the distance to obstacles, a turn on the spot when the path starts behind
    the robot. It differs where the speed run needs more:

    * The path is shaped before it is driven (`plan_path`). The waypoint polyline becomes a
      curve of continuous curvature: at each corner a symmetric turn (a clothoid, where the
      curvature rises linearly, an arc, a clothoid back) whose midpoint lies on the waypoint and
      whose heading there bisects the corner, joined by straight legs. The robot passes over the
      waypoint instead of arriving at it. Each turn's radius is chosen to lose the least time
      (the turn's own time and the braking and re-acceleration it costs, against the straight
      legs it saves) while keeping `clearance` from the obstacles of the map and fitting in its
      share of the legs. Only a corner that truly reverses the path (deflection above
      `reverse_angle`) or where no rounded turn fits becomes a cusp: stop on the waypoint, turn
      on the spot, go on.
    * The speed profile is planned along the whole path rather than reacted to at the carrot:
      at every sample v <= max_vx, v <= max_wz |kappa|^-1 (with a share kept for steering),
      v <= sqrt(lateral_accel / |kappa|), v <= the fastest speed at which no wheel exceeds its
      motor (`hal.messages.WheelLimits`, report Table II), v <= sqrt(turn_accel / |dkappa/ds|)
      (the turn rate can ramp up within max_aw), v slowed near obstacles (`slow_distance`,
      RPP's cost regulation), 0 at each cusp and at the end; then a backward pass brakes in time
      (v^2 <= v_next^2 + 2 max_ax ds) and a forward pass accelerates within max_ax. RPP brakes
      for a curve only once its carrot is in it and regulates speed by one curvature.
    * The pose is predicted `latency` seconds ahead on the last command before the carrot is
      sought (the motors' lag and the command's one period), so the arc is the one the robot will
      be on when the command takes effect.
    * Commands are limited jointly: the speed is chosen so that the turn rate it implies on the
      commanded curvature changes by at most max_aw dt and the speed by at most max_ax dt, so
      braking for a limit keeps the robot on its curve (a per-axis limiter would bend it).
    * A waypoint passed on the move is declared reached at its closest approach on the pose
      estimate, when that is within `tolerance` (a `Reached` in `reached`, on the tick nearest to
      the waypoint, so the true pose stamped then is the closest too). One passed farther than
      `tolerance` is missed: the robot stops, drives back to it with the turn-drive law
      (`MotionController`), declares it there, and re-plans the rest of the path from it. Every
      cusp and the last waypoint are approached to within `tolerance` the same way if the
      profile's stop leaves the robot farther.

    Stateful, like the other controllers: `command(pose, dt)` once per control period returns
    (vx [m/s], wz [rad/s]); `done` once every waypoint is reached and the last command was zero;
    `status` says what it is doing; `reached` lists the waypoints reached.

Inputs
    waypoints: (x, y) or (x, y, theta) [m, m, rad] in the frame of the pose (odometry or map);
    an intermediate waypoint's heading is not used (the path's own heading passes there), the
    last one's is turned to at the end. start: the pose where the path begins (the robot's).
    obstacles: an optional `ObstacleMap` (distance to the nearest obstacle over a grid).
Outputs
    (vx [m/s], wz [rad/s]) for `Robot.drive`; `path` (the planned `PlannedPath`), `reached`.
Parameters
    `PursuitParams` (units in each field's comment) with `MotionLimits`.
Failure modes
    Bad parameters raise ValueError at construction. No waypoints: done at once. dt <= 0 raises
    ValueError. A waypoint still missed after `max_retries` returns to it is declared where the
    robot got closest, so the event scores it (never an endless loop).
Version history
    0.1: first version (issue 16).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from botlab.hal.messages import RobotInfo, WheelLimits, wrap_angle

from .motion import MotionController, MotionLimits, MotionParams, Reached, Waypoint, _as_xyt


@dataclass(frozen=True)
class PursuitParams:
    """Parameters of `PursuitController`. Units in the comments; defaults suit the MBot Classic."""

    tolerance: float = 0.02            # a waypoint counts as reached within this (pose estimate) [m]
    lookahead_time: float = 0.25       # carrot distance per m/s of speed (adaptive lookahead) [s]
    min_lookahead: float = 0.06        # [m]
    max_lookahead: float = 0.25        # [m]
    latency: float = 0.06              # the pose is predicted this far ahead on the last command [s]
    lateral_accel: float = 1.5         # v^2 |kappa| <= this [m/s^2]
    turn_share: float = 0.85           # share of max_wz (and of max_aw) the profile plans with; the rest steers
    min_turn_radius: float = 0.04      # tightest arc of a rounded corner [m]
    max_turn_radius: float = 0.6       # widest arc of a rounded corner [m]
    reverse_angle: float = 2.7         # corners that turn more than this are cusps [rad] (155 deg)
    leg_share: float = 0.45            # share of each leg a corner's turn may take
    clearance: float = 0.13            # least distance of the path from obstacles of the map [m]
    slow_distance: float = 0.0         # nearer obstacles than this slow the robot (0: off) [m]
    slow_speed: float = 0.15           # the speed at `clearance` from an obstacle when slowing [m/s]
    rotate_angle: float = 0.6          # heading error above which a stopped robot turns on the spot [rad]
    turn_kp: float = 6.0               # turn rate per rad of heading error on the spot [1/s]
    turn_tolerance: float = 0.25       # a turn on the spot hands over to the path within this [rad]
    final_turn_tolerance: float = 0.02  # the turn to the last waypoint's heading ends within this [rad]
    creep_speed: float = 0.06          # least speed on the way to a stop, until it is passed [m/s]
    ds: float = 0.01                   # path sample spacing [m]
    max_retries: int = 2               # returns to a missed waypoint before it is declared as it is
    base_radius: float = RobotInfo.base_radius       # half track, for the wheel limits [m]
    wheel_limits: WheelLimits | None = None   # what the motors can give (None: no wheel limit)
    limits: MotionLimits = field(default_factory=MotionLimits)

    def __post_init__(self):
        positive = ("tolerance", "lookahead_time", "min_lookahead", "max_lookahead", "lateral_accel", "turn_share",
                    "min_turn_radius", "max_turn_radius", "reverse_angle", "leg_share", "rotate_angle", "turn_kp",
                    "turn_tolerance", "final_turn_tolerance", "ds", "base_radius", "slow_speed")
        for name in positive:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"PursuitParams.{name} must be finite and > 0, got {v}")
        for name in ("latency", "clearance", "slow_distance", "creep_speed"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"PursuitParams.{name} must be finite and >= 0, got {v}")
        if self.min_lookahead > self.max_lookahead:
            raise ValueError(f"PursuitParams.min_lookahead {self.min_lookahead} > max_lookahead {self.max_lookahead}")
        if self.min_turn_radius > self.max_turn_radius:
            raise ValueError(f"PursuitParams.min_turn_radius {self.min_turn_radius} > max_turn_radius "
                             f"{self.max_turn_radius}")
        if not (self.turn_share <= 1.0 and self.leg_share < 0.5 + 1e-9):
            raise ValueError("PursuitParams.turn_share must be <= 1 and leg_share <= 0.5")
        if self.reverse_angle >= math.pi:
            raise ValueError(f"PursuitParams.reverse_angle must be < pi rad, got {self.reverse_angle}")
        if self.max_retries < 0:
            raise ValueError(f"PursuitParams.max_retries must be >= 0, got {self.max_retries}")


@dataclass(frozen=True)
class ObstacleMap:
    """Distance to the nearest obstacle [m] over a grid: `distance` (H, W) float, row = y,
    cell (0, 0) at `origin` (x, y) [m], `resolution` [m/cell]. Points off the grid are far."""

    distance: np.ndarray
    origin: tuple[float, float]
    resolution: float

    def at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Distance [m] at the points (x, y) [m] (nearest cell; inf off the grid)."""
        c = np.floor((np.asarray(x, float) - self.origin[0]) / self.resolution).astype(int)
        r = np.floor((np.asarray(y, float) - self.origin[1]) / self.resolution).astype(int)
        h, w = self.distance.shape
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        out = np.full(np.shape(c), np.inf)
        out[inside] = self.distance[r[inside], c[inside]]
        return out


def wheel_speed_limit(limits: WheelLimits, kappa: np.ndarray, base_radius: float) -> np.ndarray:
    """`WheelLimits.max_speed` over an array of curvatures [1/m] -> speeds [m/s]."""
    out = np.full(np.shape(kappa), np.inf)
    for sign, fwd, back in ((-1.0, limits.left_forward, limits.left_backward),
                            (1.0, limits.right_forward, limits.right_backward)):
        rim = 1.0 + sign * base_radius * np.asarray(kappa, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            v = np.where(rim > 0, fwd / np.where(rim > 0, rim, 1.0), np.where(rim < 0, back / np.where(rim < 0, -rim, 1.0),
                                                                              np.inf))
        out = np.minimum(out, v)
    return out


# --- path geometry ------------------------------------------------------------------------------

#: The most a rounded corner may turn once laid out [rad] (171 deg). Its legs join its ends,
#: outside the polyline's corner, so it turns more than the corner (`reverse_angle` judges the
#: corner itself); a turn near a half circle is a loop: a cusp is better there.
MAX_TURN = 0.95 * math.pi
#: The layout's fixed-point iteration: at most this many rounds, each moving the legs' headings
#: a share of the way to the headings the turns' ends give (LAYOUT_DAMPING, halved whenever the
#: iteration swings wider than the round before); settled when no heading moves by more than
#: LAYOUT_SETTLED [rad] (a kink that small is below the pose estimate's noise).
LAYOUT_ITERATIONS = 200
#: Candidate radii per corner, from max_turn_radius down to min_turn_radius (geometric).
RADII = 16
#: Steps per half turn of the coarse shapes a corner's candidates are checked for clearance with.
COARSE_STEPS = 24
LAYOUT_DAMPING = 0.6
LAYOUT_SETTLED = 1e-5

@dataclass(frozen=True)
class Turn:
    """A rounded corner: peak curvature `kappa` [1/m] (signed: left positive), clothoid length
    `ramp` [m] on each side, arc length `arc` [m], speed through it `speed` [m/s], designed for
    arcs of `radius` [m] (the peak curvature is lower when the clothoids alone make the turn)."""

    kappa: float
    ramp: float
    arc: float
    speed: float
    radius: float = math.inf

    @property
    def length(self) -> float:
        return 2.0 * self.ramp + self.arc


def _half_turn(turn: Turn, ds: float, n: int | None = None) -> tuple[np.ndarray, ...]:
    """The second half of a symmetric turn from its midpoint, in the frame where the midpoint is
    the origin with heading 0: arrays s, x, y, theta, kappa at spacing <= ds (s from 0), or at
    `n` steps when given (a coarse shape, for the candidates' clearance checks)."""
    half = turn.arc / 2.0 + turn.ramp
    if n is None:
        n = max(int(math.ceil(half / ds)), 1)
    s = np.linspace(0.0, half, n + 1)
    k, th = _half_profile(turn, s)
    # Position: the midpoint rule on a finer grid of the exact heading.
    sub = 8
    fine_s = np.linspace(0.0, half, n * sub + 1)
    mid = _half_profile(turn, 0.5 * (fine_s[1:] + fine_s[:-1]))[1]
    step = np.diff(fine_s)
    fx = np.concatenate([[0.0], np.cumsum(np.cos(mid) * step)])
    fy = np.concatenate([[0.0], np.cumsum(np.sin(mid) * step)])
    return s, fx[::sub], fy[::sub], th, k


def _half_profile(turn: Turn, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Curvature [1/m] and heading [rad] at arc lengths `s` [m] from a turn's midpoint: the arc
    (kappa constant) to arc/2, then the clothoid (kappa falling linearly to 0 over `ramp`)."""
    a2, L, k0 = turn.arc / 2.0, turn.ramp, turn.kappa
    u = np.clip(s - a2, 0.0, L)
    on_arc = s <= a2
    k = np.where(on_arc, k0, k0 * (1.0 - u / max(L, 1e-12)))
    th = np.where(on_arc, k0 * s, k0 * a2 + k0 * (u - u * u / (2.0 * max(L, 1e-12))))
    return k, th


_GL = tuple(zip(*(v.tolist() for v in np.polynomial.legendre.leggauss(12))))   # (node, weight) on [-1, 1]


def _half_end(turn: Turn) -> tuple[float, float]:
    """Where the second half of `turn` ends, in its midpoint's frame (x ahead, y left) [m]:
    the arc in closed form, the clothoid by 12-point Gauss-Legendre quadrature (exact to
    ~1e-9 m here). What the layout iterates on; `_half_turn` samples the shape itself."""
    k, a2, L = turn.kappa, turn.arc / 2.0, turn.ramp
    if abs(k) < 1e-12:
        return a2 + L, 0.0
    th1 = k * a2
    x1, y1 = math.sin(th1) / k, (1.0 - math.cos(th1)) / k
    if L <= 0:
        return x1, y1
    half, cx, cy = 0.5 * L, 0.0, 0.0
    for node, weight in _GL:                    # plain floats: this runs thousands of times a plan
        u = half * (node + 1.0)
        th = th1 + k * (u - u * u / (2.0 * L))
        cx += weight * math.cos(th)
        cy += weight * math.sin(th)
    return x1 + half * cx, y1 + half * cy


def _turn_ends(turn: Turn, center, heading: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """The entry and exit points [m] of `turn` placed with its midpoint at `center`, heading
    `heading` [rad] there (the first half mirrors the second: x odd, y even)."""
    xe, ye = _half_end(turn)
    c, s = math.cos(heading), math.sin(heading)
    return ((center[0] - c * xe - s * ye, center[1] - s * xe + c * ye),
            (center[0] + c * xe - s * ye, center[1] + s * xe + c * ye))


def _turn_samples(turn: Turn, center: tuple[float, float], heading: float, ds: float, n: int | None = None):
    """The whole turn, placed with its midpoint at `center` [m] and heading `heading` [rad]
    there: arrays x, y, theta, kappa from entry to exit, and the index of the midpoint (`n`:
    steps per half, coarse, instead of the spacing `ds`)."""
    s, x, y, th, k = _half_turn(turn, ds, n)
    # First half: the mirror image (x, theta odd; y, kappa even in s).
    xs = np.concatenate([-x[:0:-1], x])
    ys = np.concatenate([y[:0:-1], y])
    ths = np.concatenate([-th[:0:-1], th])
    ks = np.concatenate([k[:0:-1], k])
    c, sn = math.cos(heading), math.sin(heading)
    wx = center[0] + c * xs - sn * ys
    wy = center[1] + sn * xs + c * ys
    return wx, wy, ths + heading, ks, len(x) - 1


@dataclass
class PlannedRun:
    """A part of the path driven forward without stopping: samples at `ds` spacing of
    x, y [m], theta [rad], kappa [1/m], s [m] from the run's start, the speed profile v [m/s];
    `passes` (waypoint index, sample index) of the waypoints it passes over, and `end` the
    waypoint indices at its end (a cusp or the last point)."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    kappa: np.ndarray
    s: np.ndarray
    v: np.ndarray
    passes: list
    end: list

    @property
    def length(self) -> float:
        return float(self.s[-1]) if len(self.s) else 0.0


@dataclass
class PlannedPath:
    """The shaped path: `runs` in order (a turn on the spot between two), the `turns` chosen
    per interior corner (None at a cusp), and an estimate of its driving time `time_s` [s]."""

    runs: list
    turns: list
    time_s: float


def _signed_angle(u, v) -> float:
    return math.atan2(u[0] * v[1] - u[1] * v[0], u[0] * v[0] + u[1] * v[1])


class _Planner:
    """Shapes a waypoint polyline into a `PlannedPath` (see the module docstring)."""

    def __init__(self, params: PursuitParams, obstacles: ObstacleMap | None):
        self.p = params
        self.obstacles = obstacles

    # Speeds -----------------------------------------------------------------------------------
    def speed_limit(self, kappa: np.ndarray) -> np.ndarray:
        """The fastest speed [m/s] at each curvature by the speed, turn rate, lateral
        acceleration and wheel limits."""
        p, lim = self.p, self.p.limits
        k = np.abs(np.asarray(kappa, float))
        v = np.full(k.shape, lim.max_vx)
        with np.errstate(divide="ignore"):
            v = np.minimum(v, np.where(k > 1e-9, p.turn_share * lim.max_wz / np.maximum(k, 1e-12), np.inf))
            v = np.minimum(v, np.where(k > 1e-9, np.sqrt(p.lateral_accel / np.maximum(k, 1e-12)), np.inf))
        if p.wheel_limits is not None:
            v = np.minimum(v, wheel_speed_limit(p.wheel_limits, np.asarray(kappa, float), p.base_radius))
        return v

    def speed_at(self, kappa: float) -> float:
        """`speed_limit` of one curvature [1/m] -> [m/s]."""
        p, lim = self.p, self.p.limits
        k = abs(kappa)
        v = lim.max_vx
        if k > 1e-9:
            v = min(v, p.turn_share * lim.max_wz / k, math.sqrt(p.lateral_accel / k))
        if p.wheel_limits is not None:
            v = min(v, p.wheel_limits.max_speed(kappa, p.base_radius))
        return v

    def _design(self, phi: float, radius: float) -> Turn:
        """The turn of total deflection phi [rad] with arcs of `radius` [m] at most: its speed
        and clothoid lengths so that the turn rate ramps within the planned share of max_aw."""
        p = self.p
        sign = 1.0 if phi >= 0 else -1.0
        a = abs(phi)
        kappa = 1.0 / radius
        v = self.speed_at(kappa)
        aw = p.turn_share * p.limits.max_aw
        ramp = v * v * kappa / aw                       # v^2 dkappa/ds = aw on the clothoid
        if kappa * ramp <= a:                           # clothoids, then an arc
            return Turn(sign * kappa, ramp, (a - kappa * ramp) / kappa, v, radius)
        # The clothoids alone turn it: a lower peak, kappa' ramp' = a, v^2 kappa' / ramp' = aw.
        ramp = v * math.sqrt(a / aw)
        return Turn(sign * a / ramp, ramp, 0.0, v, radius)

    def _clear(self, x: np.ndarray, y: np.ndarray, polyline) -> bool:
        """Whether the points (x, y) keep the clearance from the obstacles: `clearance`, or,
        where the straight `polyline` ((K, 2) points: the waypoints' own legs) passes nearer
        at the point of it nearest to a sample, that distance (the rounded corner goes nowhere
        nearer to an obstacle than the mission's own route does there)."""
        if self.obstacles is None or self.p.clearance <= 0:
            return True
        d = self.obstacles.at(x, y)
        need = np.full(d.shape, self.p.clearance)
        if np.all(d >= need):
            return True
        poly = np.asarray(polyline, float)
        a, b = poly[:-1], poly[1:]
        ab = b - a
        pts = np.stack([x, y], axis=1)
        # The nearest point of the polyline to each sample, and the clearance there.
        t = np.clip(np.einsum("nkd,kd->nk", pts[:, None, :] - a[None], ab) / np.maximum((ab * ab).sum(1), 1e-12),
                    0.0, 1.0)
        q = a[None] + t[..., None] * ab[None]
        k = np.argmin(((pts[:, None, :] - q) ** 2).sum(-1), axis=1)
        near = q[np.arange(len(pts)), k]
        allowed = self.obstacles.at(near[:, 0], near[:, 1])
        need = np.minimum(need, allowed - 0.5 * self.obstacles.resolution)      # (cell quantization)
        return bool(np.all(d >= need))

    def _choose(self, phi: float, center, heading: float, leg_in: float, leg_out: float, prev, nxt,
                max_radius: float):
        """The rounded turn that loses the least time at a corner, or None (make it a cusp).

        Each candidate radius is laid out between the neighbouring waypoints `prev` and `nxt`
        (its legs join its ends, which turns it a little more than the polyline's `phi`); it
        must take at most `leg_share` of each leg, turn less than `MAX_TURN`, and it and its
        legs must keep the clearance. Cost: its driving time, the time lost braking to its
        speed and speeding up again, and its legs at full speed."""
        p = self.p
        if abs(phi) < 1e-3:
            return Turn(0.0, 0.0, 0.0, p.limits.max_vx)           # straight on: a point of the leg
        if abs(phi) > p.reverse_angle:
            return None
        vmax, acc = p.limits.max_vx, p.limits.max_ax
        u0_in = (math.cos(heading - phi / 2), math.sin(heading - phi / 2))
        u0_out = (math.cos(heading + phi / 2), math.sin(heading + phi / 2))
        best, best_cost = None, math.inf
        if max_radius < p.min_turn_radius:
            return None
        for radius in np.geomspace(max_radius, p.min_turn_radius, RADII):
            laid = self._lay_one(float(radius), center, prev, nxt)
            if laid is None:
                continue
            turn, (x, y, th, k, mid) = laid
            ext_in = (center[0] - x[0]) * u0_in[0] + (center[1] - y[0]) * u0_in[1]
            ext_out = (x[-1] - center[0]) * u0_out[0] + (y[-1] - center[1]) * u0_out[1]
            if ext_in > p.leg_share * leg_in or ext_out > p.leg_share * leg_out or ext_in < 0 or ext_out < 0:
                continue
            if self.obstacles is not None:
                f = np.linspace(0.0, 1.0, 50)
                lx = np.concatenate([x, prev[0] + f * (x[0] - prev[0]), x[-1] + f * (nxt[0] - x[-1])])
                ly = np.concatenate([y, prev[1] + f * (y[0] - prev[1]), y[-1] + f * (nxt[1] - y[-1])])
                if not self._clear(lx, ly, (prev, center, nxt)):
                    continue
            v = max(turn.speed, 1e-3)
            lost = (vmax - min(v, vmax)) ** 2 / (acc * vmax)       # braking to v and speeding up again
            legs = math.hypot(x[0] - prev[0], y[0] - prev[1]) + math.hypot(nxt[0] - x[-1], nxt[1] - y[-1])
            cost = turn.length / v + lost + legs / vmax
            if cost < best_cost:
                best, best_cost = turn, cost
        return best

    def _lay_one(self, radius: float, center, prev, nxt):
        """A turn of `radius` at `center` whose legs run from `prev` to its entry and from its
        exit to `nxt`, or None when it does not settle or turns more than `MAX_TURN`. Returns
        (turn, coarse samples)."""
        nodes = [tuple(prev), tuple(center), tuple(nxt)]
        theta0 = [math.atan2(center[1] - prev[1], center[0] - prev[0]),
                  math.atan2(nxt[1] - center[1], nxt[0] - center[0])]
        phi0 = {1: wrap_angle(theta0[1] - theta0[0])}
        if abs(phi0[1]) < 1e-3:
            return None
        settled = self._settle(nodes, theta0, {1: radius}, phi0)
        if settled is None:
            return None
        theta, designs = settled
        turn, heading = designs[1]
        return turn, _turn_samples(turn, center, heading, self.p.ds, COARSE_STEPS)

    def _settle(self, nodes: list, theta0: list, radii: dict, phi0: dict):
        """The legs' headings at which every turn (corner -> design radius in `radii`) joins
        its legs: the turns are symmetric about their waypoints, and each leg runs from the
        exit of the turn before (or its node) to the entry of the turn after (or its node).
        Newton's method with a finite-difference Jacobian and step halving, from the
        polyline's headings `theta0`. Returns (headings, {corner: (turn, heading at its
        midpoint)}), or None when it does not settle or a turn's deflection changes sign
        (from `phi0`) or passes `MAX_TURN`."""
        n = len(nodes)

        def evaluate(theta):
            designs, ends = {}, {}
            for j, radius in radii.items():
                phi = wrap_angle(theta[j] - theta[j - 1])
                if phi * phi0[j] <= 0 or abs(phi) > MAX_TURN:
                    return None
                heading = theta[j - 1] + phi / 2
                t = self._design(phi, radius)
                designs[j] = (t, heading)
                ends[j] = _turn_ends(t, nodes[j], heading)
            new = np.empty(n - 1)
            for i in range(n - 1):
                a = ends[i][1] if i in ends else nodes[i]
                b = ends[i + 1][0] if i + 1 in ends else nodes[i + 1]
                new[i] = math.atan2(b[1] - a[1], b[0] - a[0])
            residual = np.array([wrap_angle(u - v) for u, v in zip(new, theta)])
            return residual, designs

        theta = np.array(theta0, float)
        out = evaluate(theta)
        if out is None:
            return None
        f, designs = out
        h = 1e-6
        for _ in range(LAYOUT_ITERATIONS):
            if np.max(np.abs(f)) < LAYOUT_SETTLED:
                return theta, designs
            # A leg's heading moves only the turns at its two ends, and so only the residuals of
            # the legs next to it (rows i-1..i+1): columns three apart are probed together.
            jac = np.zeros((n - 1, n - 1))
            for group in range(min(3, n - 1)):
                cols = list(range(group, n - 1, 3))
                probe = theta.copy()
                probe[cols] += h
                got = evaluate(probe)
                if got is None:
                    return None
                diff = (got[0] - f) / h
                for i in cols:
                    rows = slice(max(i - 1, 0), min(i + 2, n - 1))
                    jac[rows, i] = diff[rows]
            try:
                step = np.linalg.solve(jac, -f)
            except np.linalg.LinAlgError:
                return None
            norm = np.max(np.abs(f))
            for _ in range(12):                    # halve the step until the residual shrinks
                got = evaluate(theta + step)
                if got is not None and np.max(np.abs(got[0])) < norm:
                    break
                step *= 0.5
            else:
                return None
            theta = theta + step
            f, designs = got
        return None

    # Layout -------------------------------------------------------------------------------------
    def plan(self, start: tuple[float, float], waypoints: Sequence[Waypoint]) -> PlannedPath:
        """Shape the polyline start -> waypoints into runs (see the module docstring)."""
        p = self.p
        # Nodes: the start and the waypoints, with waypoints at the same place merged.
        nodes = [(float(start[0]), float(start[1]))]
        owners: list[list[int]] = [[]]
        for i, w in enumerate(waypoints):
            if math.hypot(w.x - nodes[-1][0], w.y - nodes[-1][1]) < 1e-3:
                owners[-1].append(i)
            else:
                nodes.append((w.x, w.y))
                owners.append([i])
        n = len(nodes)
        if n == 1:
            run = self._sample_run([nodes[0]], [], [])
            run.end = list(owners[0])
            return PlannedPath([run], [], 0.0)
        pts = np.array(nodes)
        legs = np.diff(pts, axis=0)
        leg_len = np.hypot(legs[:, 0], legs[:, 1])
        theta0 = [math.atan2(d[1], d[0]) for d in legs]           # leg j: node j -> node j + 1
        # Corners: a turn chosen on the polyline, or None (a cusp); turns whose layout with their
        # neighbours does not settle (they share a short leg) are chosen again smaller.
        caps = {j: p.max_turn_radius for j in range(1, n - 1)}
        phi0 = {j: wrap_angle(theta0[j] - theta0[j - 1]) for j in range(1, n - 1)}
        chosen: dict = {}
        for _ in range(4 * n):
            turns: dict[int, Turn | None] = {}
            for j in range(1, n - 1):
                if (j, caps[j]) not in chosen:
                    chosen[(j, caps[j])] = self._choose(phi0[j], nodes[j], theta0[j - 1] + phi0[j] / 2,
                                                        leg_len[j - 1], leg_len[j], nodes[j - 1], nodes[j + 1],
                                                        caps[j])
                turns[j] = chosen[(j, caps[j])]
            geo, bad = self._layout(nodes, theta0, turns, phi0)
            if not bad:
                break
            # Shrink the longest of the turns that did not settle, then try again.
            j = max(bad, key=lambda c: turns[c].length if turns[c] is not None else 0.0)  # type: ignore[union-attr]  # checked for None in the same expression
            caps[j] = (turns[j].radius if turns[j] is not None and math.isfinite(turns[j].radius) else caps[j]) * 0.7  # type: ignore[union-attr]  # checked for None in the same expression
        else:                                      # still overlapping: stop and turn there instead
            for j in bad:
                turns[j] = None
            geo, bad = self._layout(nodes, theta0, turns, phi0)
        # Sample the runs: split at the cusps.
        runs = []
        pieces: list = [nodes[0]]
        passes: list = []
        for j in range(1, n):
            if j < n - 1 and turns.get(j) is not None:
                pieces.append(geo[j][2])
                passes.append((j, owners[j]))
                continue
            pieces.append(nodes[j])
            runs.append(self._sample_run(pieces, passes, owners[j]))
            pieces, passes = [nodes[j]], []
        if owners[0]:                          # waypoints at the start: reached before moving
            runs[0].passes.insert(0, (list(owners[0]), 0))
        self._profile(runs)
        time_s = sum(float(np.sum(np.diff(r.s) / np.maximum(0.5 * (r.v[1:] + r.v[:-1]), 1e-2))) for r in runs)
        return PlannedPath(runs, [turns[j] for j in range(1, n - 1)], time_s)

    def _layout(self, nodes: list, theta0: list, turns: dict, phi0: dict) -> tuple[dict, list]:
        """Place the turns (`_settle`) and sample them. Returns ({corner: (entry, exit,
        samples)}, corners that do not settle: all the rounded ones when the legs' headings do
        not, and those beside a leg that would run backwards). `turns` is updated with the
        settled designs."""
        p = self.p
        geo: dict = {}
        rounded = {j: t.radius for j, t in turns.items() if t is not None and t.kappa != 0.0}
        settled = self._settle(nodes, theta0, rounded, phi0) if rounded else (np.array(theta0), {})
        if settled is None:
            return geo, sorted(rounded)
        theta, designs = settled
        for j, t in turns.items():
            if t is None:
                continue
            if j in designs:
                t, heading = designs[j]
                turns[j] = t
                x, y, th, k, mid = _turn_samples(t, nodes[j], heading, p.ds)
                geo[j] = ((float(x[0]), float(y[0])), (float(x[-1]), float(y[-1])), (x, y, th, k, mid))
            else:                                  # straight on: the waypoint is a point of the leg
                c = nodes[j]
                geo[j] = (c, c, (np.array([c[0]]), np.array([c[1]]), np.array([theta[j - 1]]), np.zeros(1), 0))
        bad = [j for j in self._reversed_legs(nodes, geo) if j in rounded]
        return geo, sorted(set(bad))

    @staticmethod
    def _reversed_legs(nodes: list, geo: dict) -> list:
        """Corners next to a leg that the turns' ends would run backwards (turns overlapping)."""
        out = []
        for i in range(len(nodes) - 1):
            a = geo[i][1] if i in geo else nodes[i]
            b = geo[i + 1][0] if i + 1 in geo else nodes[i + 1]
            u = (nodes[i + 1][0] - nodes[i][0], nodes[i + 1][1] - nodes[i][1])
            if (b[0] - a[0]) * u[0] + (b[1] - a[1]) * u[1] <= 0.0:
                out += [c for c in (i, i + 1) if c in geo]
        return out

    def _sample_run(self, pieces: list, passes: list, end: list) -> PlannedRun:
        """Sample a run from its pieces: points (tuples) joined by straight lines, and turns
        (x, y, theta, kappa, mid arrays) entered from the line before them."""
        ds = self.p.ds
        xs, ys, ths, ks = [], [], [], []
        pass_at = []
        turn_no = 0
        last = None
        for piece in pieces:
            if isinstance(piece, tuple) and len(piece) == 2 and not isinstance(piece[0], np.ndarray):
                target = piece
                tx = ty = tth = tk = None
            else:
                tx, ty, tth, tk, mid = piece
                target = (float(tx[0]), float(ty[0]))
            if last is not None:
                dx, dy = target[0] - last[0], target[1] - last[1]
                length = math.hypot(dx, dy)
                m = int(math.ceil(length / ds))
                if m > 0:
                    f = np.arange(1, m + 1) / m
                    xs.append(last[0] + f * dx)
                    ys.append(last[1] + f * dy)
                    ths.append(np.full(m, math.atan2(dy, dx)))
                    ks.append(np.zeros(m))
            else:
                xs.append(np.array([target[0]]))
                ys.append(np.array([target[1]]))
                ths.append(np.array([math.nan]))
                ks.append(np.zeros(1))
            if tx is not None:
                offset = sum(len(a) for a in xs)
                xs.append(tx[1:])
                ys.append(ty[1:])  # type: ignore[index]  # set with tx
                ths.append(tth[1:])  # type: ignore[index]  # set with tx
                ks.append(tk[1:])  # type: ignore[index]  # set with tx
                pass_at.append((passes[turn_no][1], offset + mid - 1))
                turn_no += 1
                last = (float(tx[-1]), float(ty[-1]))  # type: ignore[index]  # set with tx
            else:
                last = target
        x, y = np.concatenate(xs), np.concatenate(ys)
        th, k = np.concatenate(ths), np.concatenate(ks)
        if len(th) > 1:
            th[0] = th[1]
        elif len(th):
            th[0] = 0.0
        seg = np.hypot(np.diff(x), np.diff(y))
        s = np.concatenate([[0.0], np.cumsum(seg)])
        return PlannedRun(x, y, th, k, s, np.zeros_like(s), pass_at, list(end))

    def _profile(self, runs: list) -> None:
        """Fill each run's speed profile (see the module docstring)."""
        p, lim = self.p, self.p.limits
        for run in runs:
            n = len(run.s)
            if n < 2:
                run.v = np.zeros(n)
                continue
            v = self.speed_limit(run.kappa)
            step = np.maximum(np.diff(run.s), 1e-9)
            slope = np.abs(np.diff(run.kappa)) / step          # |dkappa/ds| between samples
            dk = np.maximum(np.concatenate([[0.0], slope]), np.concatenate([slope, [0.0]]))
            with np.errstate(divide="ignore"):
                v = np.minimum(v, np.sqrt(p.turn_share * lim.max_aw / np.maximum(dk, 1e-12)))
            if self.obstacles is not None and p.slow_distance > p.clearance:
                d = self.obstacles.at(run.x, run.y)
                f = np.clip((d - p.clearance) / (p.slow_distance - p.clearance), 0.0, 1.0)
                v = np.minimum(v, p.slow_speed + f * (lim.max_vx - p.slow_speed))
            v[0] = 0.0
            v[-1] = 0.0
            for i in range(n - 2, -1, -1):        # brake in time
                v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * lim.max_ax * step[i]))
            for i in range(1, n):                 # accelerate within the limit
                v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * lim.max_ax * step[i - 1]))
            run.v = v


def plan_path(start, waypoints: Sequence, params: PursuitParams | None = None,
              obstacles: ObstacleMap | None = None) -> PlannedPath:
    """The shaped path from `start` ((x, y[, theta]) [m, rad]) through `waypoints`, as
    `PursuitController` drives it: rounded corners, cusps, speed profile."""
    p = params or PursuitParams()
    sx, sy = float(start[0]), float(start[1])
    return _Planner(p, obstacles).plan((sx, sy), [Waypoint.of(w) for w in waypoints])


# --- the controller ---------------------------------------------------------------------------

class PursuitController:
    """Pass through waypoints on a shaped path with a planned speed profile (module docstring).

    State: `state` ("ROTATE", "FOLLOW", "APPROACH", "FINAL_TURN", "DONE"), `path` (the
    `PlannedPath` being driven), `reached` (a `Reached` per waypoint, in order), `done`,
    `status`, `last_command`, `returns` (drives back to a waypoint missed on the move or stopped
    short of, each followed by a re-plan of the rest from there), `missed` ((waypoint index,
    closest approach [m]) of each waypoint passed farther off than the tolerance).
    """

    def __init__(self, waypoints: Sequence = (), params: PursuitParams | None = None, start=None,
                 obstacles: ObstacleMap | None = None, checkpoints: bool = True):
        """`checkpoints`: every waypoint is one (declared at its closest approach, returned to
        when missed); False: the intermediate waypoints only shape the path (a planner's
        corners) and only the last one is reached and declared."""
        self.params = params or PursuitParams()
        self.obstacles = obstacles
        self.checkpoints = bool(checkpoints)
        self._start = None if start is None else _as_xyt(start)
        self.reset(waypoints)

    def reset(self, waypoints: Sequence | None = None, start=None) -> None:
        """Start over (through `waypoints` if given, from `start` or the first pose commanded)."""
        if waypoints is not None:
            self.waypoints = [Waypoint.of(w) for w in waypoints]
        if start is not None:
            self._start = _as_xyt(start)
        self.reached: list[Reached] = []
        self.path: PlannedPath | None = None
        self.state = "DONE" if not self.waypoints else "PLAN"
        self.returns = 0                # drives back to a waypoint missed or stopped short of
        self.missed: list[tuple[int, float]] = []   # (waypoint, closest approach [m]) of each pass missed
        self._last = (0.0, 0.0)
        # The next waypoint to declare (without checkpoints, only the last one is).
        self._next = 0 if self.checkpoints else max(len(self.waypoints) - 1, 0)
        self._run = 0
        self._i = 0                     # closest sample of the current run
        self._closest: tuple[float, tuple] | None = None   # closest approach to the next waypoint
        self._retries: dict[int, int] = {}
        self._approach: MotionController | None = None
        self._approach_for: list[int] = []
        self._prev_pose: tuple | None = None     # the pose estimate of the previous period

    # --- bookkeeping --------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.state == "DONE" and self._last == (0.0, 0.0)

    @property
    def last_command(self) -> tuple[float, float]:
        return self._last

    @property
    def status(self) -> str:
        if self.state == "DONE":
            return f"DONE ({len(self.reached)} waypoints)"
        if self._next < len(self.waypoints):
            w = self.waypoints[self._next]
            return (f"{self.state} to waypoint {self._next + 1}/{len(self.waypoints)} ({w.x:.3f}, {w.y:.3f}), "
                    f"v {self._last[0]:.2f} m/s")
        return self.state

    def _declare(self, index: int, pose: tuple) -> None:
        w = self.waypoints[index]
        herr = None if w.theta is None else abs(wrap_angle(w.theta - pose[2]))
        self.reached.append(Reached(index, tuple(pose), math.hypot(w.x - pose[0], w.y - pose[1]), herr))
        self._next = index + 1
        self._closest = None

    def _plan_from(self, pose: tuple, first: int) -> None:
        """Plan the path from `pose` through waypoints[first:]."""
        self.path = _Planner(self.params, self.obstacles).plan(pose[:2], self.waypoints[first:])
        last = len(self.waypoints) - 1
        for run in self.path.runs:                      # waypoint indices of the full list
            run.passes = [([first + i for i in ws], k) for ws, k in run.passes]
            run.end = [first + i for i in run.end]
            if not self.checkpoints:                    # shape points: nothing to declare but the last
                run.passes = [([i for i in ws if i == last], k) for ws, k in run.passes]
                run.passes = [(ws, k) for ws, k in run.passes if ws]
                run.end = [i for i in run.end if i == last]
        self._run, self._i = 0, 0
        self.state = "ROTATE"

    # --- the command --------------------------------------------------------------------------
    def command(self, pose, dt: float) -> tuple[float, float]:
        """One control period: pose (Pose2D or (x, y, theta)) and dt [s] -> (vx [m/s], wz [rad/s])."""
        if not dt > 0:
            raise ValueError(f"PursuitController.command: dt must be > 0 s, got {dt}")
        pose = _as_xyt(pose)
        if self.state == "PLAN":
            self._plan_from(self._start or pose, 0)
            self._start = None
        for _ in range(4):                              # a few state changes may happen in a period
            out = self._step(pose, dt)
            if out is not None:
                break
        else:
            out = self._limit_turn(0.0, 0.0, dt)
        self._last = out
        self._prev_pose = pose
        return out

    def _step(self, pose: tuple, dt: float):
        p = self.params
        if self.state == "DONE":
            return self._limit_turn(0.0, 0.0, dt)
        run = self.path.runs[self._run]  # type: ignore[union-attr]  # planned in start(), before any step
        # Waypoints reached before moving (at the run's start).
        while run.passes and run.passes[0][1] == 0 and self._next in run.passes[0][0]:
            for i in run.passes[0][0]:
                self._declare(i, pose)
            run.passes.pop(0)
        if self.state == "ROTATE":
            if run.length < 1e-6 or len(run.s) < 2:
                self.state = "END"
                return None
            target = self._heading_to_path(pose, run)
            err = wrap_angle(target - pose[2])
            moving = self._last[0] > p.creep_speed + 0.02
            if abs(err) < p.turn_tolerance or (moving and abs(err) < p.rotate_angle):
                self.state = "FOLLOW"             # (a path planned on the move is joined on the move)
                return None
            wz = p.limits.stoppable(p.turn_kp * err, abs(err), self._last[1], angular=True)
            return self._limit_turn(0.0, wz, dt)
        if self.state == "FOLLOW":
            return self._follow(pose, run, dt)
        if self.state == "END":
            return self._end_of_run(pose, run, dt)
        if self.state == "APPROACH":
            vx, wz = self._approach.command(pose, dt)  # type: ignore[union-attr]  # set on entering APPROACH
            if self._approach.done:  # type: ignore[union-attr]  # set on entering APPROACH
                for i in self._approach_for:
                    if i == self._next:
                        self._declare(i, pose)
                resume = self._next
                self._approach = None
                self.returns += 1
                if resume >= len(self.waypoints):
                    self.state = "FINAL_TURN"
                else:
                    self._plan_from(pose, resume)
                return None
            return vx, wz
        if self.state == "FINAL_TURN":
            w = self.waypoints[-1]
            err = 0.0 if w.theta is None else wrap_angle(w.theta - pose[2])
            if abs(err) < p.final_turn_tolerance:
                self.state = "DONE"
                return None
            wz = p.limits.stoppable(p.turn_kp * err, abs(err), self._last[1], angular=True)
            return self._limit_turn(0.0, wz, dt)
        raise AssertionError(self.state)

    def _heading_to_path(self, pose: tuple, run: PlannedRun) -> float:
        """The heading to face before following `run`: toward its carrot at the least lookahead."""
        j = int(np.searchsorted(run.s, min(self.params.min_lookahead * 2, run.length)))
        j = min(j, len(run.s) - 1)
        dx, dy = run.x[j] - pose[0], run.y[j] - pose[1]
        if math.hypot(dx, dy) < 1e-3:
            return float(run.theta[j])
        return math.atan2(dy, dx)

    def _closest_index(self, x: float, y: float, run: PlannedRun) -> int:
        p = self.params
        back = 5
        ahead = int((abs(self._last[0]) * 0.1 + 0.1) / p.ds) + 10
        lo, hi = max(self._i - back, 0), min(self._i + ahead, len(run.s))
        d2 = (run.x[lo:hi] - x) ** 2 + (run.y[lo:hi] - y) ** 2
        return lo + int(np.argmin(d2))

    def _carrot(self, run: PlannedRun, s: float) -> tuple[float, float]:
        """The path point at arc length s [m]; beyond the end, on the end heading."""
        if s <= run.length:
            j = int(np.searchsorted(run.s, s))
            j = min(max(j, 1), len(run.s) - 1)
            f = (s - run.s[j - 1]) / max(run.s[j] - run.s[j - 1], 1e-12)
            return (run.x[j - 1] + f * (run.x[j] - run.x[j - 1]), run.y[j - 1] + f * (run.y[j] - run.y[j - 1]))
        extra = s - run.length
        th = float(run.theta[-1])
        return (run.x[-1] + extra * math.cos(th), run.y[-1] + extra * math.sin(th))

    def _follow(self, pose: tuple, run: PlannedRun, dt: float):
        p, lim = self.params, self.params.limits
        x, y, th = pose
        # Waypoints passed over on the move: declared at their closest approach.
        if run.passes and self._next in run.passes[0][0]:
            out = self._check_pass(pose, run, dt)
            if out is not None:
                return out
        # Pure pursuit from the pose predicted `latency` ahead.
        v0, w0 = self._last
        tau = p.latency
        if abs(w0) > 1e-6:
            px = x + v0 / w0 * (math.sin(th + w0 * tau) - math.sin(th))
            py = y - v0 / w0 * (math.cos(th + w0 * tau) - math.cos(th))
        else:
            px, py = x + v0 * tau * math.cos(th), y + v0 * tau * math.sin(th)
        pth = th + w0 * tau
        self._i = self._closest_index(px, py, run)
        s_here = float(run.s[self._i])
        remaining = run.length - s_here
        # At the end of the run (a cusp or the last point): stop there.
        end_x, end_y = run.x[-1], run.y[-1]
        along = (end_x - x) * math.cos(run.theta[-1]) + (end_y - y) * math.sin(run.theta[-1])
        if remaining < p.max_lookahead and (along <= 0.0 or (remaining < p.ds and abs(v0) < p.creep_speed + 1e-9)):
            self.state = "END"
            return None
        look = min(max(abs(v0) * p.lookahead_time, p.min_lookahead), p.max_lookahead)
        cx, cy = self._carrot(run, s_here + look)
        dx, dy = cx - px, cy - py
        xr = math.cos(pth) * dx + math.sin(pth) * dy
        yr = -math.sin(pth) * dx + math.cos(pth) * dy
        d2 = xr * xr + yr * yr
        kappa = 2.0 * yr / d2 if d2 > 1e-12 else 0.0
        if xr < 0 and abs(v0) < 0.05 and abs(math.atan2(yr, xr)) > p.rotate_angle:
            self.state = "ROTATE"             # the path lies behind a stopped robot
            return None
        v = float(np.interp(s_here, run.s, run.v))
        v = max(v, min(p.creep_speed, lim.max_vx))
        to_end = remaining if remaining >= p.max_lookahead else max(min(along, remaining), 0.0)
        v = lim.stoppable(v, to_end, v0, angular=False)
        v = max(v, min(p.creep_speed, lim.max_vx))
        v = min(v, float(self._planner_speed(kappa)))
        return self._limit_curved(v, kappa, dt)

    def _planner_speed(self, kappa: float) -> float:
        p, lim = self.params, self.params.limits
        v = lim.max_vx
        if abs(kappa) > 1e-9:
            v = min(v, lim.max_wz / abs(kappa))
        if p.wheel_limits is not None:
            v = min(v, p.wheel_limits.max_speed(kappa, p.base_radius))
        return v

    def _check_pass(self, pose: tuple, run: PlannedRun, dt: float):
        """Declare the next waypoint at its closest approach, or start a return to it."""
        p = self.params
        ids, k = run.passes[0]
        w = self.waypoints[ids[0]]
        x, y, th = pose
        d = math.hypot(w.x - x, w.y - y)
        if self._closest is None or d < self._closest[0]:
            self._closest = (d, pose)
        v0 = self._last[0]
        nx, ny = x + v0 * dt * math.cos(th), y + v0 * dt * math.sin(th)
        closer_next = math.hypot(w.x - nx, w.y - ny) < d
        if d <= p.tolerance and not closer_next:
            for i in ids:
                self._declare(i, pose)
            run.passes.pop(0)
            return None
        if d > p.tolerance and self._passed_within(w, pose):
            # The estimate jumped over the closest approach (a robot's odometry comes at 25 Hz:
            # 2.7 cm apart at 0.68 m/s): it passed within the tolerance between two readings.
            for i in ids:
                self._declare(i, pose)
            run.passes.pop(0)
            return None
        passed = self._i > k + int(0.05 / p.ds) and not closer_next
        if passed:
            n = self._retries.get(ids[0], 0)
            if n >= p.max_retries:
                best = self._closest[1]
                for i in ids:
                    self._declare(i, best)
                run.passes.pop(0)
                return None
            self._retries[ids[0]] = n + 1
            self.missed.append((ids[0], round(self._closest[0], 4)))
            self._start_approach(ids)
            return self._approach_command(pose, dt)
        return None

    def _passed_within(self, w: Waypoint, pose: tuple) -> bool:
        """Whether the straight line from the previous pose estimate to this one passed within
        the tolerance of `w`, at a point strictly between the two (so the closest approach is
        behind the robot now)."""
        prev = self._prev_pose
        if prev is None:
            return False
        ax, ay = prev[0], prev[1]
        dx, dy = pose[0] - ax, pose[1] - ay
        seg = dx * dx + dy * dy
        if seg < 1e-12:
            return False
        t = ((w.x - ax) * dx + (w.y - ay) * dy) / seg
        if not 0.0 < t < 1.0:
            return False
        return math.hypot(ax + t * dx - w.x, ay + t * dy - w.y) <= self.params.tolerance

    def _start_approach(self, ids: list[int]) -> None:
        p = self.params
        w = self.waypoints[ids[0]]
        params = MotionParams(d_end_crit=p.tolerance * 0.5, fwd_kp=2.0, final_turn=False,
                              min_vx=min(0.05, p.limits.max_vx), limits=p.limits)
        self._approach = MotionController([(w.x, w.y)], params)
        self._approach._limiter.reset(*self._last)
        self._approach._last = self._last
        self._approach_for = list(ids)
        self.state = "APPROACH"

    def _approach_command(self, pose: tuple, dt: float):
        vx, wz = self._approach.command(pose, dt)  # type: ignore[union-attr]  # set on entering APPROACH
        return vx, wz

    def _end_of_run(self, pose: tuple, run: PlannedRun, dt: float):
        """At a run's end: declare its waypoints on arriving there (the closest approach: the
        robot then brakes the last millimetres), stop, turn to the next run."""
        p = self.params
        ids = [i for i in run.end if i >= self._next]
        if ids and not run.passes:
            w = self.waypoints[ids[0]]
            if math.hypot(w.x - pose[0], w.y - pose[1]) <= p.tolerance:
                for i in ids:
                    self._declare(i, pose)
        if abs(self._last[0]) > 1e-9 or abs(self._last[1]) > 1e-9:
            return self._limit_turn(0.0, 0.0, dt)       # brake to a stop first
        if run.passes:                                   # a pass left undeclared: return to it
            ids = run.passes.pop(0)[0]
            self._start_approach(ids)
            return None
        ids = [i for i in run.end if i >= self._next]
        if ids:
            w = self.waypoints[ids[0]]
            d = math.hypot(w.x - pose[0], w.y - pose[1])
            if d > p.tolerance:
                self._start_approach(ids)
                return None
            for i in ids:
                self._declare(i, pose)
        if self._run + 1 < len(self.path.runs):  # type: ignore[union-attr]  # planned in start(), before any step
            self._run += 1
            self._i = 0
            self.state = "ROTATE"
            return None
        self.state = "FINAL_TURN"
        return None

    # --- limits -------------------------------------------------------------------------------
    def _limit_turn(self, vx: float, wz: float, dt: float) -> tuple[float, float]:
        """Per-axis limits (turns on the spot, stops): |v| <= max, |dv| <= max_a dt."""
        lim = self.params.limits
        v0, w0 = self._last
        vx = min(max(vx, -lim.max_vx), lim.max_vx)
        wz = min(max(wz, -lim.max_wz), lim.max_wz)
        vx = min(max(vx, v0 - lim.max_ax * dt), v0 + lim.max_ax * dt)
        wz = min(max(wz, w0 - lim.max_aw * dt), w0 + lim.max_aw * dt)
        return vx, wz

    def _limit_curved(self, v: float, kappa: float, dt: float) -> tuple[float, float]:
        """The fastest speed <= v whose turn rate v kappa is within reach this period (both
        accelerations within their limits), so the curvature is kept; when no such speed is
        within reach, the nearest command by the per-axis limits."""
        lim = self.params.limits
        v0, w0 = self._last
        lo_v = max(v0 - lim.max_ax * dt, 0.0)              # following drives forward only
        hi_v = min(v0 + lim.max_ax * dt, lim.max_vx, max(v, lo_v))
        lo_w, hi_w = max(w0 - lim.max_aw * dt, -lim.max_wz), min(w0 + lim.max_aw * dt, lim.max_wz)
        if abs(kappa) > 1e-9:
            a, b = lo_w / kappa, hi_w / kappa
            lo, hi = max(lo_v, min(a, b)), min(hi_v, max(a, b))
        else:
            lo, hi = (lo_v, hi_v) if lo_w <= 0.0 <= hi_w else (1.0, 0.0)
        if lo <= hi:
            return hi, hi * kappa
        vx = min(max(v, lo_v), hi_v)
        return vx, min(max(vx * kappa, lo_w), hi_w)

"""The course's motion controllers (report section II-A-4, `diff_motion_controller.cpp`).

Description
    `MotionController` follows a list of waypoints with the course's maneuver state machine: for
    each waypoint, INITIAL_TURN (turn on the spot to face it; TurnManeuverController, turn kp 3),
    DRIVE (StraightManeuverController: forward speed fwd_kp * distance, steering toward the
    waypoint with heading_kp), and FINAL_TURN to the waypoint's heading when it has one; then the
    next waypoint, and DONE after the last.

    `GoToPoseController` is the SmartManeuverController: the polar go-to-pose law
    (Siegwart & Nourbakhsh): rho = distance to the goal, alpha = bearing of the goal in the robot
    frame, beta = goal heading - theta - alpha; vx = kp * rho * max(cos alpha, 0) (the cos factor
    keeps the robot from driving away from a goal behind it), wz = ka * alpha + kb * beta
    (Siegwart's sign convention: kb <= 0; the course uses kb = 0), until rho < d_end_crit; then a
    turn on the spot to the goal heading within angle_end_crit.

    Both are stateful: `command(pose, dt)` once per control period returns (vx [m/s], wz [rad/s]);
    the commands respect the velocity limits and, from one call to the next, the acceleration
    limits (|dvx| <= max_ax dt, |dwz| <= max_aw dt); each axis also slows down early enough to
    stop at its target at that acceleration after the robot's response lag
    (v <= sqrt(2 a (d - v lag))). `done` says the job is over and
    the last command was zero; `status` says what it is doing; `reset()` starts over.

Inputs
    pose: `hal.messages.Pose2D` or (x [m], y [m], theta [rad]) in the frame of the waypoints
    (odometry or map); dt [s] since the previous command.
Outputs
    (vx [m/s], wz [rad/s]) for `Robot.drive`.
Parameters
    See `MotionLimits`, `MotionParams` and `GoToPoseParams` (units in each field's comment).
Failure modes
    Invalid parameters raise ValueError at construction. No waypoints: done at once, zero
    commands. dt <= 0 raises ValueError.
Version history
    0.1: first version.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

from botlab.hal.messages import Pose2D, wrap_angle


@dataclass(frozen=True)
class MotionLimits:
    """Velocity and acceleration limits of the commands.

    Defaults: the course's low-speed limits (0.3 m/s, 2 pi / 3 rad/s); `high_speed()` gives
    0.8 m/s, pi rad/s. The accelerations are ours (the course has none besides the firmware's
    PWM low-pass).
    """

    max_vx: float = 0.3                    # [m/s]
    max_wz: float = 2.0 * math.pi / 3.0    # [rad/s]
    max_ax: float = 0.5                    # [m/s^2]
    max_aw: float = 3.0                    # [rad/s^2]
    stop_lag: float = 0.1                  # robot response delay allowed for when braking [s]

    def __post_init__(self):
        for name in ("max_vx", "max_wz", "max_ax", "max_aw"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"MotionLimits.{name} must be finite and > 0, got {v}")
        if not (math.isfinite(self.stop_lag) and self.stop_lag >= 0):
            raise ValueError(f"MotionLimits.stop_lag must be finite and >= 0 s, got {self.stop_lag}")

    @classmethod
    def low_speed(cls, max_ax: float = 0.5, max_aw: float = 3.0) -> "MotionLimits":
        """The course's low-speed limits: 0.3 m/s, 2 pi / 3 rad/s."""
        return cls(0.3, 2.0 * math.pi / 3.0, max_ax, max_aw)

    @classmethod
    def high_speed(cls, max_ax: float = 1.0, max_aw: float = 6.0) -> "MotionLimits":
        """The course's high-speed limits: 0.8 m/s, pi rad/s."""
        return cls(0.8, math.pi, max_ax, max_aw)

    def stoppable(self, speed: float, remaining: float, current: float, angular: bool) -> float:
        """`speed` capped so that braking at max_ax (or max_aw when `angular`) from it stops
        within `remaining` [m or rad], after the robot's `stop_lag` at the `current` command:
        |v| <= sqrt(2 a (d - |current| lag))."""
        accel = self.max_aw if angular else self.max_ax
        d = max(remaining - abs(current) * self.stop_lag, 0.0)
        return math.copysign(min(abs(speed), math.sqrt(2.0 * accel * d)), speed)


class RateLimiter:
    """Limits (vx, wz) to +-max velocity and their change per call to +-max acceleration * dt."""

    def __init__(self, limits: MotionLimits):
        self.limits = limits
        self.reset()

    def reset(self, vx: float = 0.0, wz: float = 0.0) -> None:
        """Set the last command (what the robot is assumed to be doing) [m/s, rad/s]."""
        self.vx, self.wz = float(vx), float(wz)

    def __call__(self, vx: float, wz: float, dt: float) -> tuple[float, float]:
        lim = self.limits
        vx = min(max(vx, -lim.max_vx), lim.max_vx)
        wz = min(max(wz, -lim.max_wz), lim.max_wz)
        dv, dw = lim.max_ax * dt, lim.max_aw * dt
        self.vx = min(max(vx, self.vx - dv), self.vx + dv)
        self.wz = min(max(wz, self.wz - dw), self.wz + dw)
        return self.vx, self.wz


def _as_xyt(pose) -> tuple[float, float, float]:
    if isinstance(pose, Pose2D):
        return pose.x, pose.y, pose.theta
    x, y, theta = pose
    return float(x), float(y), float(theta)


@dataclass(frozen=True)
class Waypoint:
    """A target position x, y [m] with an optional heading theta [rad] (None: any heading)."""

    x: float
    y: float
    theta: float | None = None

    @classmethod
    def of(cls, obj) -> "Waypoint":
        """From a Waypoint, a Pose2D (heading kept), or (x, y) / (x, y, theta) [m, m, rad]."""
        if isinstance(obj, cls):
            return obj
        if isinstance(obj, Pose2D):
            return cls(obj.x, obj.y, obj.theta)
        values = tuple(obj)
        if len(values) == 2:
            return cls(float(values[0]), float(values[1]))
        if len(values) == 3:
            return cls(float(values[0]), float(values[1]), None if values[2] is None else float(values[2]))
        raise ValueError(f"a waypoint is (x, y) or (x, y, theta), got {obj!r}")


@dataclass(frozen=True)
class MotionParams:
    """Gains and end criteria of `MotionController` (course defaults). Units in the comments."""

    fwd_kp: float = 1.0            # forward speed per metre of distance to go [1/s]
    heading_kp: float = 3.0        # steering while driving, per rad of bearing error [1/s]
    turn_kp: float = 3.0           # turn rate per rad of heading error in the turns [1/s]
    d_end_crit: float = 0.01       # a waypoint is reached within this distance [m]
    turn_tolerance: float = 0.02   # a turn is finished within this heading error [rad]
    steer_radius: float = 0.05     # no steering closer than this to the waypoint [m]
    realign_error: float = math.pi / 4   # bearing error that sends DRIVE back to INITIAL_TURN [rad]
    min_vx: float = 0.0            # forward speed floor while driving [m/s] (0: pure P law)
    final_turn: bool = True        # turn to a waypoint's heading when it has one
    limits: MotionLimits = field(default_factory=MotionLimits)

    def __post_init__(self):
        for name in ("fwd_kp", "heading_kp", "turn_kp", "d_end_crit", "turn_tolerance", "realign_error"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"MotionParams.{name} must be finite and > 0, got {v}")
        for name in ("steer_radius", "min_vx"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"MotionParams.{name} must be >= 0, got {getattr(self, name)}")
        if self.min_vx > self.limits.max_vx:
            raise ValueError(f"MotionParams.min_vx {self.min_vx} exceeds limits.max_vx {self.limits.max_vx}")


@dataclass(frozen=True)
class Reached:
    """A waypoint finished: its index, the pose then, and the distance [m] and (when the
    waypoint has a heading) the heading error [rad] left."""

    index: int
    pose: tuple[float, float, float]
    distance: float
    heading_error: float | None


class MotionController:
    """Waypoint follower: INITIAL_TURN -> DRIVE -> FINAL_TURN per waypoint (module docstring).

    State: `state` ("INITIAL_TURN", "DRIVE", "FINAL_TURN", "DONE"), `index` of the current
    waypoint, `reached` (a `Reached` per finished waypoint), `done`, `status`.
    """

    def __init__(self, waypoints: Sequence = (), params: MotionParams | None = None):
        self.params = params or MotionParams()
        self._limiter = RateLimiter(self.params.limits)
        self.reset(waypoints)

    def reset(self, waypoints: Sequence | None = None) -> None:
        """Start over from the first waypoint (of `waypoints` if given), commands from zero."""
        if waypoints is not None:
            self.waypoints = [Waypoint.of(w) for w in waypoints]
        self.index = 0
        self.state = "INITIAL_TURN" if self.waypoints else "DONE"
        self.reached: list[Reached] = []
        self._limiter.reset()
        self._last = (0.0, 0.0)

    @property
    def done(self) -> bool:
        """Every waypoint finished and the last command was zero."""
        return self.state == "DONE" and self._last == (0.0, 0.0)

    @property
    def status(self) -> str:
        if self.state == "DONE":
            return f"DONE ({len(self.reached)} waypoints)"
        w = self.waypoints[self.index]
        return f"{self.state} to waypoint {self.index + 1}/{len(self.waypoints)} ({w.x:.3f}, {w.y:.3f})"

    @property
    def last_command(self) -> tuple[float, float]:
        """The last (vx [m/s], wz [rad/s]) returned."""
        return self._last

    def _turn(self, error: float) -> float:
        p = self.params
        return p.limits.stoppable(p.turn_kp * error, abs(error), self._last[1], angular=True)

    def _finish_waypoint(self, x: float, y: float, th: float) -> None:
        w = self.waypoints[self.index]
        herr = None if w.theta is None else abs(wrap_angle(w.theta - th))
        self.reached.append(Reached(self.index, (x, y, th), math.hypot(w.x - x, w.y - y), herr))
        self.index += 1
        self.state = "INITIAL_TURN" if self.index < len(self.waypoints) else "DONE"

    def _desired(self, x: float, y: float, th: float) -> tuple[float, float]:
        """The unlimited command of the current state, after any state changes."""
        p = self.params
        for _ in range(4):          # a few state changes may happen in one period
            if self.state == "DONE":
                return 0.0, 0.0
            w = self.waypoints[self.index]
            dx, dy = w.x - x, w.y - y
            dist = math.hypot(dx, dy)
            if self.state == "INITIAL_TURN":
                if dist < p.d_end_crit:
                    self.state = "FINAL_TURN"
                    continue
                err = wrap_angle(math.atan2(dy, dx) - th)
                if abs(err) < p.turn_tolerance:
                    self.state = "DRIVE"
                    self._drive_dir = (math.cos(th), math.sin(th))
                    continue
                return 0.0, self._turn(err)
            if self.state == "DRIVE":
                along = dx * self._drive_dir[0] + dy * self._drive_dir[1]
                if dist < p.d_end_crit or along <= 0.0:
                    self.state = "FINAL_TURN"
                    continue
                err = wrap_angle(math.atan2(dy, dx) - th)
                if dist > p.steer_radius and abs(err) > p.realign_error:
                    self.state = "INITIAL_TURN"
                    continue
                vx = min(p.fwd_kp * along, p.limits.max_vx)
                vx = max(vx, p.min_vx) * max(math.cos(err), 0.0)
                vx = p.limits.stoppable(vx, along, self._last[0], angular=False)
                wz = p.heading_kp * err if dist > p.steer_radius else 0.0
                return vx, wz
            if self.state == "FINAL_TURN":
                if w.theta is None or not p.final_turn:
                    self._finish_waypoint(x, y, th)
                    continue
                err = wrap_angle(w.theta - th)
                if abs(err) < p.turn_tolerance:
                    self._finish_waypoint(x, y, th)
                    continue
                return 0.0, self._turn(err)
        return 0.0, 0.0

    def command(self, pose, dt: float) -> tuple[float, float]:
        """One control period: pose (Pose2D or (x, y, theta)) and dt [s] -> (vx [m/s], wz [rad/s])."""
        if not dt > 0:
            raise ValueError(f"MotionController.command: dt must be > 0 s, got {dt}")
        x, y, th = _as_xyt(pose)
        vx, wz = self._desired(x, y, th)
        self._last = self._limiter(vx, wz, dt)
        return self._last


@dataclass(frozen=True)
class GoToPoseParams:
    """Gains and end criteria of `GoToPoseController` (the course's SmartManeuverController)."""

    kp: float = 1.0                # rho gain [1/s]
    ka: float = 2.5                # alpha gain [1/s]
    kb: float = 0.0                # beta gain [1/s], <= 0 (Siegwart's convention)
    d_end_crit: float = 0.02       # position reached within this distance [m]
    angle_end_crit: float = 0.2    # heading reached within this error [rad]
    turn_kp: float = 3.0           # final turn on the spot, per rad of heading error [1/s]
    limits: MotionLimits = field(default_factory=MotionLimits)

    def __post_init__(self):
        for name in ("kp", "ka", "d_end_crit", "angle_end_crit", "turn_kp"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"GoToPoseParams.{name} must be finite and > 0, got {v}")
        if not (math.isfinite(self.kb) and self.kb <= 0):
            raise ValueError(f"GoToPoseParams.kb must be <= 0 (Siegwart's convention), got {self.kb}")


class GoToPoseController:
    """Polar go-to-pose law, then a final turn (module docstring).

    State: `state` ("DRIVE", "FINAL_TURN", "DONE"), `goal`, `done`, `status`.
    """

    def __init__(self, goal=None, params: GoToPoseParams | None = None):
        self.params = params or GoToPoseParams()
        self._limiter = RateLimiter(self.params.limits)
        self.reset(goal)

    def reset(self, goal=None) -> None:
        """Start over toward `goal` (a Waypoint, Pose2D or (x, y[, theta])), or the same goal."""
        if goal is not None:
            self.goal = Waypoint.of(goal)
        elif not hasattr(self, "goal"):
            self.goal = None  # type: ignore[assignment]  # no goal: DONE, and goal is read only while driving
        self.state = "DONE" if self.goal is None else "DRIVE"
        self._limiter.reset()
        self._last = (0.0, 0.0)

    @property
    def done(self) -> bool:
        return self.state == "DONE" and self._last == (0.0, 0.0)

    @property
    def status(self) -> str:
        if self.goal is None:
            return "DONE (no goal)"
        return f"{self.state} to ({self.goal.x:.3f}, {self.goal.y:.3f})"

    @property
    def last_command(self) -> tuple[float, float]:
        return self._last

    def _desired(self, x: float, y: float, th: float) -> tuple[float, float]:
        p, g = self.params, self.goal
        if self.state == "DRIVE":
            dx, dy = g.x - x, g.y - y
            rho = math.hypot(dx, dy)
            if rho < p.d_end_crit:
                self.state = "FINAL_TURN"
            else:
                alpha = wrap_angle(math.atan2(dy, dx) - th)
                beta = wrap_angle((th if g.theta is None else g.theta) - th - alpha)
                vx = p.kp * rho * max(math.cos(alpha), 0.0)
                wz = p.ka * alpha + p.kb * beta
                lim = p.limits
                scale = max(abs(vx) / lim.max_vx, abs(wz) / lim.max_wz, 1.0)   # keep the curvature
                return lim.stoppable(vx / scale, rho, self._last[0], angular=False), wz / scale
        if self.state == "FINAL_TURN":
            err = 0.0 if g.theta is None else wrap_angle(g.theta - th)
            if abs(err) < p.angle_end_crit:
                self.state = "DONE"
            else:
                return 0.0, p.limits.stoppable(p.turn_kp * err, abs(err), self._last[1], angular=True)
        return 0.0, 0.0

    def command(self, pose, dt: float) -> tuple[float, float]:
        """One control period: pose (Pose2D or (x, y, theta)) and dt [s] -> (vx [m/s], wz [rad/s])."""
        if not dt > 0:
            raise ValueError(f"GoToPoseController.command: dt must be > 0 s, got {dt}")
        x, y, th = _as_xyt(pose)
        vx, wz = self._desired(x, y, th)
        self._last = self._limiter(vx, wz, dt)
        return self._last


class GoToPoseSequence:
    """The polar go-to-pose law (`GoToPoseController`) through waypoints in turn: each one is
    driven to within d_end_crit (the law slows down as rho shrinks, so the robot all but stops
    at every waypoint), its heading turned to when it has one, then the next. The commands stay
    within the limits across the hand-over (the next goal starts from the last command).

    State: `index`, `reached` (a `Reached` per finished waypoint), `done`, `status`.
    """

    def __init__(self, waypoints: Sequence = (), params: GoToPoseParams | None = None):
        self.params = params or GoToPoseParams()
        self.reset(waypoints)

    def reset(self, waypoints: Sequence | None = None) -> None:
        """Start over from the first waypoint (of `waypoints` if given), commands from zero."""
        if waypoints is not None:
            self.waypoints = [Waypoint.of(w) for w in waypoints]
        self.index = 0
        self.reached: list[Reached] = []
        self._last = (0.0, 0.0)
        self._ctrl = GoToPoseController(self.waypoints[0], self.params) if self.waypoints else None

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints) and self._last == (0.0, 0.0)

    @property
    def status(self) -> str:
        if self.index >= len(self.waypoints):
            return f"DONE ({len(self.reached)} waypoints)"
        return f"{self._ctrl.status} (waypoint {self.index + 1}/{len(self.waypoints)})"  # type: ignore[union-attr]  # a waypoint is left

    @property
    def last_command(self) -> tuple[float, float]:
        return self._last

    def command(self, pose, dt: float) -> tuple[float, float]:
        """One control period: pose (Pose2D or (x, y, theta)) and dt [s] -> (vx [m/s], wz [rad/s])."""
        if not dt > 0:
            raise ValueError(f"GoToPoseSequence.command: dt must be > 0 s, got {dt}")
        x, y, th = _as_xyt(pose)
        if self.index >= len(self.waypoints):
            limiter = RateLimiter(self.params.limits)
            limiter.reset(*self._last)
            self._last = limiter(0.0, 0.0, dt)
            return self._last
        ctrl: GoToPoseController = self._ctrl  # type: ignore[assignment]  # a waypoint is left
        out = ctrl.command((x, y, th), dt)
        if ctrl.state == "DONE":
            w = ctrl.goal
            herr = None if w.theta is None else abs(wrap_angle(w.theta - th))
            self.reached.append(Reached(self.index, (x, y, th), math.hypot(w.x - x, w.y - y), herr))
            self.index += 1
            if self.index < len(self.waypoints):
                self._ctrl = GoToPoseController(self.waypoints[self.index], self.params)
                self._ctrl._limiter.reset(*out)
                self._ctrl._last = out
        self._last = out
        return out

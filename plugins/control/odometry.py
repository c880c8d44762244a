"""Dead reckoning for a differential-drive robot: wheel odometry, and gyrodometry (wheels + gyro).

Description
    `WheelOdometry` integrates the raw encoder deltas of an MBot-style robot (each wheel's axis
    points outward, so the right wheel counts *down* when the robot drives forward; report
    section II-A-2, serial protocol section 4.3). Per reading, the wheel rotations give the arc
    length ds = R (dphi_L - dphi_R) / 2 and the heading change dtheta = R (-dphi_L - dphi_R) / (2 B),
    integrated exactly along the arc (default), at the midpoint heading, or by forward Euler (what
    the Pico firmware does; for comparison).

    `Gyrodometry` takes the translation from the encoders and the heading change from the IMU's
    z gyro, with the gyro bias estimated whenever the wheels have been still for `still_time`,
    and the heading held while still. With `threshold` set it applies Borenstein & Feng's rule
    (1996): the gyro's dtheta is used only when its rate disagrees with the encoders' by more than
    `threshold`; otherwise the encoders' is used.

Inputs
    `hal.messages.Encoders` (raw ticks, delta_ticks, delta_time [us]); `hal.messages.Imu`
    (gyro[2] [rad/s], counter-clockwise positive).
Outputs
    `hal.messages.Pose2D` (x, y [m], theta [rad] wrapped to (-pi, pi]); `Twist2D` body velocity.
Parameters
    | name | type | default | unit | description |
    (defaults: `WheelOdometryParams` and `GyrodometryParams`; the geometry's are the robot's,
    `hal.messages.RobotInfo`: the MBot Classic's)
    | wheel_radius | float | RobotInfo's (0.04185) | m | wheel radius R |
    | base_radius | float | RobotInfo's (0.07786) | m | centre to wheel mid-plane B (half the track) |
    | ticks_per_rev | float | RobotInfo's (3744) | ticks | encoder ticks per wheel revolution |
    | encoder_polarity | (int, int) | (1, 1) | - | raw tick sign per wheel-frame turn, (left, right) |
    | method | str | "arc" | - | "arc" (exact for constant curvature), "midpoint", "euler" |
    Gyrodometry adds:
    | still_time | float | 0.25 | s | wheels still this long -> the robot is at rest |
    | bias_window | float | 10.0 | s | bias = mean gyro over the last ~this much still time |
    | initial_bias | float | 0.0 | rad/s | gyro z bias assumed before any rest |
    | threshold | float or None | None | rad/s | Borenstein-Feng rule; None = always the gyro |
    | hold_when_still | bool | True | - | no heading change while the wheels are still |
Failure modes
    Readings with delta_time <= 0 are ignored (no motion integrated). A gyro without a reading
    (imu None) falls back to the encoders' heading for that period.
Version history
    0.1: first version.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from botlab.hal.messages import Encoders, Imu, Pose2D, RobotInfo, Twist2D, wrap_angle

LEFT, RIGHT = 0, 1
METHODS = ("arc", "midpoint", "euler")


@dataclass(frozen=True)
class WheelOdometryParams:
    """Wheel odometry's parameters (the module docstring's table); the geometry's defaults are
    the robot's (`RobotInfo`), the rest are written here only."""

    wheel_radius: float = RobotInfo.wheel_radius          # [m]
    base_radius: float = RobotInfo.base_radius            # [m]
    ticks_per_rev: float = RobotInfo.ticks_per_rev        # [ticks]
    encoder_polarity: tuple = (1, 1)
    method: str = "arc"


@dataclass(frozen=True)
class GyrodometryParams(WheelOdometryParams):
    """Gyrodometry's parameters: wheel odometry's and the gyro's (the module docstring's table)."""

    still_time: float = 0.25                              # [s]
    bias_window: float = 10.0                             # [s]
    initial_bias: float = 0.0                             # [rad/s]
    threshold: float | None = None                        # [rad/s]
    hold_when_still: bool = True


_W, _G = WheelOdometryParams, GyrodometryParams           # the defaults of the signatures below


def wheel_rotations(enc: Encoders, ticks_per_rev: float = _W.ticks_per_rev,
                    encoder_polarity: tuple[int, int] = _W.encoder_polarity) -> tuple[float, float]:
    """The wheels' rotations [rad] over the reading, in each wheel's own (outward-axis) frame."""
    k = 2.0 * math.pi / ticks_per_rev
    return (encoder_polarity[LEFT] * enc.delta_ticks[LEFT] * k,
            encoder_polarity[RIGHT] * enc.delta_ticks[RIGHT] * k)


def wheel_speeds(enc: Encoders, ticks_per_rev: float = _W.ticks_per_rev,
                 encoder_polarity: tuple[int, int] = _W.encoder_polarity) -> tuple[float, float]:
    """The wheels' mean rates [rad/s] over the reading, in their own frames ((0, 0) if
    delta_time <= 0). Right is negative when the robot drives forward."""
    if enc.delta_time <= 0:
        return 0.0, 0.0
    dl, dr = wheel_rotations(enc, ticks_per_rev, encoder_polarity)
    dt = enc.delta_time * 1e-6
    return dl / dt, dr / dt


def integrate_pose(x: float, y: float, theta: float, ds: float, dtheta: float,
                   method: str = "arc") -> tuple[float, float, float]:
    """Advance (x [m], y [m], theta [rad]) by arc length `ds` [m] and heading change `dtheta`
    [rad]: "arc" moves along the circle (exact for constant curvature), "midpoint" along the
    chord at theta + dtheta/2, "euler" along theta. theta is returned wrapped."""
    if method == "euler":
        x += ds * math.cos(theta)
        y += ds * math.sin(theta)
    elif method == "midpoint" or abs(dtheta) < 1e-9:
        mid = theta + 0.5 * dtheta
        x += ds * math.cos(mid)
        y += ds * math.sin(mid)
    else:
        r = ds / dtheta
        x += r * (math.sin(theta + dtheta) - math.sin(theta))
        y -= r * (math.cos(theta + dtheta) - math.cos(theta))
    return x, y, wrap_angle(theta + dtheta)


class WheelOdometry:
    """Encoder dead reckoning (see the module docstring). State: `pose`, `velocity`."""

    def __init__(self, wheel_radius: float = _W.wheel_radius, base_radius: float = _W.base_radius,
                 ticks_per_rev: float = _W.ticks_per_rev, encoder_polarity: tuple[int, int] = _W.encoder_polarity,
                 method: str = _W.method, x: float = 0.0, y: float = 0.0, theta: float = 0.0):
        for name, value in (("wheel_radius", wheel_radius), ("base_radius", base_radius),
                            ("ticks_per_rev", ticks_per_rev)):
            if not value > 0:
                raise ValueError(f"{name} must be > 0, got {value}")
        if any(p not in (1, -1) for p in encoder_polarity) or len(encoder_polarity) != 2:
            raise ValueError(f"encoder_polarity must be (+-1, +-1), got {encoder_polarity}")
        if method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        self.wheel_radius = float(wheel_radius)
        self.base_radius = float(base_radius)
        self.ticks_per_rev = float(ticks_per_rev)
        self.encoder_polarity = (int(encoder_polarity[0]), int(encoder_polarity[1]))
        self.method = method
        self.distance = 0.0            # path length travelled [m]
        self.reset(x, y, theta)

    def reset(self, x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> None:
        """Set the pose [m, m, rad]; the velocity to zero."""
        self._x, self._y, self._theta = float(x), float(y), wrap_angle(float(theta))
        self._utime = 0
        self._velocity = Twist2D(0, 0.0, 0.0, 0.0)

    @property
    def pose(self) -> Pose2D:
        """The current pose estimate (utime of the last reading)."""
        return Pose2D(self._utime, self._x, self._y, self._theta)

    @property
    def velocity(self) -> Twist2D:
        """The body velocity over the last reading: vx [m/s], wz [rad/s]."""
        return self._velocity

    def increments(self, enc: Encoders) -> tuple[float, float]:
        """(ds [m], dtheta [rad]) of the robot over one reading, from the encoders alone."""
        dl, dr = wheel_rotations(enc, self.ticks_per_rev, self.encoder_polarity)
        r, b = self.wheel_radius, self.base_radius
        return r * (dl - dr) / 2.0, r * (-dl - dr) / (2.0 * b)

    def _advance(self, enc: Encoders, ds: float, dtheta: float) -> Pose2D:
        self._x, self._y, self._theta = integrate_pose(self._x, self._y, self._theta, ds, dtheta, self.method)
        self._utime = int(enc.utime)
        dt = enc.delta_time * 1e-6
        self._velocity = Twist2D(int(enc.utime), ds / dt, 0.0, dtheta / dt)
        self.distance += abs(ds)
        return self.pose

    def update(self, enc: Encoders) -> Pose2D:
        """Integrate one encoder reading; returns the new pose."""
        if enc.delta_time <= 0:
            return self.pose
        ds, dtheta = self.increments(enc)
        return self._advance(enc, ds, dtheta)


class Gyrodometry(WheelOdometry):
    """Encoder translation + gyro heading, with the gyro bias learnt at rest (module docstring).

    Extra state: `bias` [rad/s] (the current gyro z bias estimate), `still` (whether the wheels
    have been still for `still_time`), `gyro_steps` / `encoder_steps` (how many readings took
    their heading from each source).
    """

    def __init__(self, wheel_radius: float = _G.wheel_radius, base_radius: float = _G.base_radius,
                 ticks_per_rev: float = _G.ticks_per_rev, encoder_polarity: tuple[int, int] = _G.encoder_polarity,
                 method: str = _G.method, still_time: float = _G.still_time, bias_window: float = _G.bias_window,
                 initial_bias: float = _G.initial_bias, threshold: float | None = _G.threshold,
                 hold_when_still: bool = _G.hold_when_still, x: float = 0.0, y: float = 0.0, theta: float = 0.0):
        if still_time < 0:
            raise ValueError(f"still_time must be >= 0 s, got {still_time}")
        if not bias_window > 0:
            raise ValueError(f"bias_window must be > 0 s, got {bias_window}")
        if threshold is not None and threshold < 0:
            raise ValueError(f"threshold must be >= 0 rad/s or None, got {threshold}")
        self.still_time = float(still_time)
        self.bias_window = float(bias_window)
        self.initial_bias = float(initial_bias)
        self.threshold = None if threshold is None else float(threshold)
        self.hold_when_still = bool(hold_when_still)
        self._bias = self.initial_bias
        self._bias_time = 0.0          # still time that went into the bias estimate [s]
        super().__init__(wheel_radius, base_radius, ticks_per_rev, encoder_polarity, method, x, y, theta)

    def reset(self, x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> None:
        """Set the pose [m, m, rad]. The bias estimate is kept (it belongs to the gyro)."""
        super().reset(x, y, theta)
        self._still_for = 0.0
        self._prev_rate: float | None = None
        self.gyro_steps = 0
        self.encoder_steps = 0

    @property
    def bias(self) -> float:
        """The gyro z bias estimate [rad/s]."""
        return self._bias

    @property
    def still(self) -> bool:
        """Whether the wheels have not moved for at least `still_time`."""
        return self._still_for >= self.still_time

    def update(self, enc: Encoders, imu: Imu | None = None) -> Pose2D:
        """Integrate one encoder reading and the gyro sample of the same period; returns the pose."""
        if enc.delta_time <= 0:
            return self.pose
        dt = enc.delta_time * 1e-6
        ds, dtheta_enc = self.increments(enc)
        moving = enc.delta_ticks[LEFT] != 0 or enc.delta_ticks[RIGHT] != 0
        self._still_for = 0.0 if moving else self._still_for + dt
        if imu is None:
            self._prev_rate = None
            self.encoder_steps += 1
            return self._advance(enc, ds, dtheta_enc)
        raw = float(imu.gyro[2])
        if self.still:
            # Running mean over up to `bias_window` seconds of rest, then exponential forgetting.
            self._bias_time = min(self._bias_time + dt, self.bias_window)
            self._bias += (raw - self._bias) * dt / self._bias_time
        rate = raw - self._bias
        # Trapezoid between this sample and the last one (both are instantaneous rates).
        mean_rate = rate if self._prev_rate is None else 0.5 * (rate + self._prev_rate)
        self._prev_rate = rate
        if self.still and self.hold_when_still:
            dtheta = 0.0
            self.encoder_steps += 1
        elif self.threshold is not None and abs(mean_rate - dtheta_enc / dt) <= self.threshold:
            dtheta = dtheta_enc
            self.encoder_steps += 1
        else:
            dtheta = mean_rate * dt
            self.gyro_steps += 1
        return self._advance(enc, ds, dtheta)

"""Messages between software and robot, with the field names of the MBot LCM types.

Each is a frozen dataclass named after its LCM type (`pose2D_t` -> `Pose2D`, ...), so logs
convert both ways without guesswork. Times are integer microseconds (`utime`); lengths metres;
angles radians, counter-clockwise positive, wrapped to (-pi, pi]; frames REP-103.

This module is the only part of `hal` that plugins may import: plain data, no I/O.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Pose2D:
    """pose2D_t: a planar pose. x, y [m], theta [rad]."""

    utime: int
    x: float
    y: float
    theta: float


@dataclass(frozen=True)
class Twist2D:
    """twist2D_t: a body velocity. vx, vy [m/s] (vy = 0 on the Classic), wz [rad/s]."""

    utime: int
    vx: float
    vy: float
    wz: float


@dataclass(frozen=True, eq=False)
class LidarScan:
    """lidar_t: one revolution of the lidar.

    ranges [m] (0 = no return), thetas [rad] counter-clockwise in the robot frame and increasing,
    times [us] of each ray, intensities (sample quality); all of length `num_ranges`.
    `utime` is the time the scan was read (the end of the revolution).
    """

    utime: int
    ranges: np.ndarray
    thetas: np.ndarray
    times: np.ndarray
    intensities: np.ndarray

    @property
    def num_ranges(self) -> int:
        return int(len(self.ranges))

    def __post_init__(self):
        n = len(self.ranges)
        if not (len(self.thetas) == len(self.times) == len(self.intensities) == n):
            raise ValueError("LidarScan arrays must all have num_ranges elements")


@dataclass(frozen=True)
class Encoders:
    """mbot_encoders_t: raw ticks per slot (0 left, 1 right, 2 unused on the Classic),
    their change since the previous reading, and the time between readings [us]."""

    utime: int
    ticks: tuple[int, int, int]
    delta_ticks: tuple[int, int, int]
    delta_time: int


@dataclass(frozen=True)
class Imu:
    """mbot_imu_t: gyro [rad/s], accel [m/s^2], mag [uT], angles_rpy [rad],
    angles_quat (w, x, y, z), temp (never filled in by the firmware)."""

    utime: int
    gyro: tuple[float, float, float]
    accel: tuple[float, float, float]
    mag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angles_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angles_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    temp: float = 0.0


@dataclass(frozen=True)
class MotorPwm:
    """mbot_motor_pwm_t: duty per slot, -1..1."""

    utime: int
    pwm: tuple[float, float, float]


@dataclass(frozen=True)
class MotorVelocity:
    """mbot_motor_vel_t: wheel rate per slot [rad/s], in each wheel's own frame."""

    utime: int
    velocity: tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """A camera image: `image` (H, W, 3) uint8 BGR, as OpenCV gives it; the intrinsics K (3x3)
    of the camera that took it, when known."""

    utime: int
    image: np.ndarray
    K: np.ndarray | None = None

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    @property
    def height(self) -> int:
        return int(self.image.shape[0])


@dataclass(frozen=True)
class ForkliftState:
    """The forklift now: fork `height` and commanded `target` [m], whether it is moving, and
    whether the fork bears a load (`loaded`: a crate's weight on the tines — the sim knows it,
    a Dynamixel servo reports it as present load; None where the hardware cannot tell)."""

    utime: int
    height: float
    target: float
    moving: bool = False
    loaded: bool | None = None


@dataclass(frozen=True)
class Limits:
    """Command limits the safety wrapper enforces: |vx| [m/s], |wz| [rad/s], |duty|,
    the longest gap between ticks before the robot is stopped [s], and whether body and wheel
    commands are scaled into the robot's wheel limits (`RobotInfo.wheel_limits`) keeping their
    curvature (`scale_to_wheels`)."""

    max_vx: float = 0.8
    max_wz: float = math.pi
    max_duty: float = 1.0
    stall_timeout: float = 0.5
    scale_to_wheels: bool = True

    def __post_init__(self):
        # A limit that is NaN or infinite would switch clamping off (every comparison with NaN
        # is false); a stall timeout of 0, below 0, NaN or infinite would switch the watchdog off.
        for name in ("max_vx", "max_wz", "max_duty", "stall_timeout"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"Limits.{name} must be a finite number > 0, got {v!r}")
        if self.max_duty > 1.0:
            raise ValueError(f"Limits.max_duty is a duty, at most 1.0, got {self.max_duty!r}")


@dataclass(frozen=True)
class WheelLimits:
    """The fastest each wheel's rim can move [m/s], forward and backward (all > 0), with the
    motor at full duty through the calibration the firmware uses: what a body command may ask
    of each wheel before a duty saturates. The MBot firmware does not scale a command that asks
    more (it clamps each duty, so the robot curves off); the host does (`hal.safety`).

    Rim speeds of a body command (vx [m/s], wz [rad/s]) on a half track B [m]: left
    vx - B wz, right vx + B wz (`base_radius`).
    """

    left_forward: float
    left_backward: float
    right_forward: float
    right_backward: float

    def __post_init__(self):
        for name in ("left_forward", "left_backward", "right_forward", "right_backward"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"WheelLimits.{name} must be finite and > 0 m/s, got {v}")

    @classmethod
    def from_calibration(cls, left, right, wheel_radius: float, max_duty: float = 1.0) -> "WheelLimits":
        """From the firmware's duty = slope * omega + intercept lines (report Table II), given
        per wheel as objects or mappings with slope_pos, intercept_pos, slope_neg, intercept_neg
        (duty per rad/s, duty) in the wheel's outward-axis frame: the left wheel turns positive
        when the robot drives forward, the right one negative."""
        def get(line, key):
            return float(line[key] if isinstance(line, dict) else getattr(line, key))

        def pos(line):           # |omega| [rad/s] at +max_duty on the positive branch
            return (max_duty - get(line, "intercept_pos")) / get(line, "slope_pos")

        def neg(line):           # |omega| [rad/s] at -max_duty on the negative branch
            return (max_duty + get(line, "intercept_neg")) / get(line, "slope_neg")

        r = float(wheel_radius)
        return cls(left_forward=pos(left) * r, left_backward=neg(left) * r,
                   right_forward=neg(right) * r, right_backward=pos(right) * r)

    def scale(self, vx: float, wz: float, base_radius: float) -> float:
        """The factor in (0, 1] that brings (vx, wz) within the limits when both are multiplied
        by it (the curvature wz / vx is kept); 1 when the command is within them."""
        left, right = vx - base_radius * wz, vx + base_radius * wz
        k = 1.0
        for v, fwd, back in ((left, self.left_forward, self.left_backward),
                             (right, self.right_forward, self.right_backward)):
            limit = fwd if v > 0 else back
            if abs(v) > limit:
                k = min(k, limit / abs(v))
        return k

    def max_speed(self, curvature: float, base_radius: float) -> float:
        """The fastest forward speed vx >= 0 [m/s] on a path of `curvature` [1/m] (wz = vx *
        curvature) that no wheel refuses."""
        out = math.inf
        for sign, fwd, back in ((-1.0, self.left_forward, self.left_backward),
                                (1.0, self.right_forward, self.right_backward)):
            rim = 1.0 + sign * base_radius * curvature        # rim speed per m/s of vx
            if rim > 0:
                out = min(out, fwd / rim)
            elif rim < 0:
                out = min(out, back / -rim)
        return out

    def max_turn_rate(self, base_radius: float) -> float:
        """The fastest turn on the spot [rad/s] (either way) that no wheel refuses."""
        return min(self.left_forward, self.left_backward, self.right_forward, self.right_backward) / base_radius


@dataclass(frozen=True)
class Footprint:
    """The robot as an obstacle, for the clearance of its paths: `body_radius` [m], the circle
    that holds its chassis, and `clearance_margin` [m], what a path keeps beyond that circle by
    default (what lies between a plan on the SLAM map and the true body: see
    `hal.profiles.MBOT_CLEARANCE_MARGIN`). `robot` names it in messages."""

    body_radius: float
    clearance_margin: float
    robot: str = ""

    @property
    def clearance(self) -> float:
        """The default clearance of a path [m]: body radius + clearance margin."""
        return self.body_radius + self.clearance_margin


@dataclass(frozen=True)
class RobotInfo:
    """What a backend tells about itself: backend name, control period [s], whether it moves in
    wall time on its own (`realtime`: a real robot, or a paced simulator), geometry [m]:
    wheels, half track (`base_radius`), the chassis circle (`body_radius`) and the clearance
    margin its paths keep beyond it (`clearance_margin`), and where the lidar's rays start in the
    robot frame (`lidar_offset`: x forward, y left [m]; its yaw is in the scans' `thetas`
    already); `wheel_limits`, the fastest each wheel can turn with the calibration the firmware
    uses (`WheelLimits`), when the backend knows it; `response_lag` [s], how long after a drive
    command the robot's measured motion answers it, plus the age of its odometry when read (what
    a path follower predicts its pose over), when the backend knows it. The defaults are the MBot
    Classic's (`hal.profiles.MBOT_CLASSIC`)."""

    backend: str
    period: float
    realtime: bool = False
    wheel_radius: float = 0.04185
    base_radius: float = 0.07786
    body_radius: float = 0.10
    clearance_margin: float = 0.06
    ticks_per_rev: float = 3744.0
    lidar_offset: tuple[float, float] = (0.0, 0.0)
    extras: dict = field(default_factory=dict)
    wheel_limits: WheelLimits | None = None     # what the motors can give (None: not known)
    response_lag: float | None = None           # [s] command -> motion, plus the odometry's age

    @property
    def footprint(self) -> Footprint:
        return Footprint(self.body_radius, self.clearance_margin, self.backend)

    @property
    def clearance(self) -> float:
        """The default clearance of the robot's paths [m]: body radius + clearance margin."""
        return self.body_radius + self.clearance_margin


def wrap_angle(theta: float) -> float:
    """Wrap an angle to (-pi, pi] [rad]."""
    wrapped = math.remainder(theta, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def scan_to_world(scan: LidarScan, poses, lidar_offset: tuple[float, float] = (0.0, 0.0),
                  every: int = 1) -> np.ndarray:
    """Where the rays of `scan` that returned end, in the frame of `poses`: (N, 2) x, y [m].

    The one scan-to-world transform of botlab's pictures (the web viewer, topdown.png, the
    video): a scan drawn from an accurate estimate lands on the walls. Each ray `i` starts
    from the robot pose at the ray's own time `scan.times[i]` [us] (a revolution lasts ~0.15 s:
    a robot turning at 1 rad/s turns ~8 degrees meanwhile, so one pose for the whole scan smears
    it off the walls), moved by `lidar_offset` (x forward, y left of the robot centre [m]), and
    points `scan.thetas[i]` counter-clockwise from the robot's heading.

    poses: a Pose2D, or Pose2D in increasing `utime` on the scan's clock (a trail of the
    estimate: every control period's will do); each ray takes the pose interpolated at its time
    (linear in x, y, the short way round in theta), clamped to the trail's first and last pose.
    every: keep every k-th ray (before those without a return, range 0, are left out).
    """
    if isinstance(poses, Pose2D):
        poses = [poses]
    elif not isinstance(poses, (list, tuple)):
        poses = list(poses)
    if not len(poses):
        raise ValueError("scan_to_world needs at least one pose")
    if not (isinstance(every, int) and every >= 1):
        raise ValueError(f"every must be an integer >= 1, got {every!r}")
    ranges = np.asarray(scan.ranges, dtype=np.float64)[::every]
    thetas = np.asarray(scan.thetas, dtype=np.float64)[::every]
    times = np.asarray(scan.times, dtype=np.float64)[::every]
    ok = np.isfinite(ranges) & (ranges > 0)
    ranges, thetas, times = ranges[ok], thetas[ok], times[ok]
    if not len(ranges):
        return np.zeros((0, 2))
    # The poses around the scan only: a long trail costs two bisections.
    lo = bisect.bisect_left(poses, float(times.min()), key=lambda p: p.utime)
    hi = bisect.bisect_right(poses, float(times.max()), key=lambda p: p.utime)
    near = poses[max(lo - 1, 0):hi + 1]
    t = np.array([p.utime for p in near], dtype=np.float64)
    x = np.interp(times, t, [p.x for p in near])
    y = np.interp(times, t, [p.y for p in near])
    th = np.interp(times, t, np.unwrap([p.theta for p in near]))
    c, s = np.cos(th), np.sin(th)
    ox, oy = (float(v) for v in lidar_offset)
    x0, y0 = x + c * ox - s * oy, y + s * ox + c * oy
    return np.column_stack([x0 + ranges * np.cos(th + thetas), y0 + ranges * np.sin(th + thetas)])

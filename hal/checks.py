"""Conformance checks every backend must pass: `check_backend(robot)`.

Run in CI on the simulator and on the bench against a real robot (on blocks, wheels free). The
checks drive the robot gently for about two seconds of its clock. Each check is a small function;
`check_backend` runs them all and returns a `CheckReport` (raising `BackendCheckError` listing
every failure when `raise_on_failure`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .messages import Encoders, ForkliftState, Imu, LidarScan, Pose2D, RobotInfo, Twist2D
from .robot import HalError, NotConnectedError, NotSupportedError, Robot, SimExtras


class BackendCheckError(AssertionError):
    """A backend broke the Robot contract; the message lists every broken check."""


@dataclass
class CheckReport:
    passed: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failed

    def __str__(self) -> str:
        lines = [f"{len(self.passed)} passed, {len(self.failed)} failed"]
        lines += [f"  FAIL {name}: {why}" for name, why in self.failed]
        return "\n".join(lines)


def _steps_for(robot: Robot, seconds: float) -> int:
    return max(1, int(math.ceil(seconds / robot.info.period)))


def check_connected(robot: Robot) -> None:
    assert robot.connected, "robot.connected is False after connect"
    info = robot.info
    assert isinstance(info, RobotInfo), f"info is {type(info).__name__}, not RobotInfo"
    assert info.period > 0, f"info.period must be > 0 s, got {info.period}"
    assert info.body_radius > 0 and info.clearance_margin >= 0, \
        f"info: body_radius must be > 0 m and clearance_margin >= 0 m, got {info.body_radius}, {info.clearance_margin}"


def check_clock_advances(robot: Robot) -> None:
    t0 = robot.clock.now()
    robot.step()
    t1 = robot.clock.now()
    assert t1 > t0, f"clock did not advance over step(): {t0} -> {t1}"
    assert abs((t1 - t0) - robot.info.period) < 0.5 * robot.info.period or robot.info.realtime, \
        f"one step advanced the clock {t1 - t0:.4f} s, the period is {robot.info.period} s"


def check_readings_types(robot: Robot) -> None:
    for _ in range(_steps_for(robot, 0.3)):
        robot.step()
    for name, cls in (("odometry", Pose2D), ("velocity", Twist2D), ("encoders", Encoders), ("imu", Imu),
                      ("forklift", ForkliftState)):
        value = getattr(robot, name)()
        assert isinstance(value, cls), f"robot.{name}() gave {type(value).__name__}, expected {cls.__name__}"
        assert isinstance(value.utime, int), f"robot.{name}().utime must be int microseconds"
    enc = robot.encoders()
    assert len(enc.ticks) == 3 and len(enc.delta_ticks) == 3, "encoders carry three slots"
    frame = robot.camera()
    assert frame is None or frame.image.ndim == 3, "camera frames are (H, W, 3) images"


def check_scan(robot: Robot) -> None:
    for _ in range(_steps_for(robot, 0.5)):
        robot.step()
    scan = robot.scan()
    assert isinstance(scan, LidarScan), f"no LidarScan after 0.5 s (got {type(scan).__name__})"
    n = scan.num_ranges
    assert 100 <= n <= 2000, f"a revolution has {n} rays"
    r = np.asarray(scan.ranges)
    assert np.all(r >= 0), "ranges are >= 0 (0 = no return)"
    th = np.asarray(scan.thetas)
    assert np.all(np.diff(th) > 0), "thetas increase through the scan"
    assert th.min() >= 0 and th.max() < 2 * math.pi + 1e-6, "thetas lie in [0, 2 pi)"
    t = np.asarray(scan.times)
    assert np.all(np.diff(t) >= 0), "times do not decrease through the scan"
    assert t[-1] <= scan.utime, "utime is the end of the scan"


def check_drive_and_stop(robot: Robot) -> None:
    robot.reset_odometry(0.0, 0.0, 0.0)
    robot.step()
    robot.drive(0.15, 0.0)
    for _ in range(_steps_for(robot, 1.0)):
        robot.step()
    moved = robot.odometry()
    assert moved.x > 0.05, f"driving 0.15 m/s for 1 s moved odometry x only {moved.x:.3f} m"
    robot.stop()
    for _ in range(_steps_for(robot, 0.5)):
        robot.step()
    a = robot.odometry()
    for _ in range(_steps_for(robot, 0.5)):
        robot.step()
    b = robot.odometry()
    assert math.hypot(b.x - a.x, b.y - a.y) < 0.005, "the robot still moves 0.5 s after stop()"
    v = robot.velocity()
    assert abs(v.vx) < 0.01 and abs(v.wz) < 0.05, f"measured velocity after stop is {v}"


def check_turn_sign(robot: Robot) -> None:
    start = robot.odometry()
    robot.drive(0.0, 1.0)
    for _ in range(_steps_for(robot, 0.5)):
        robot.step()
    robot.stop()
    for _ in range(_steps_for(robot, 0.3)):
        robot.step()
    end = robot.odometry()
    turned = math.remainder(end.theta - start.theta, 2 * math.pi)
    assert turned > 0.1, f"wz = +1 rad/s must turn counter-clockwise (theta grew {turned:.3f} rad)"
    gyro = robot.imu().gyro
    assert len(gyro) == 3, "imu gyro has three axes"


def check_limits_clamp(robot: Robot) -> None:
    limits = getattr(robot, "limits", None)
    if limits is None:
        return
    robot.reset_odometry(0.0, 0.0, 0.0)
    robot.drive(100.0, 0.0)
    for _ in range(_steps_for(robot, 0.5)):
        robot.step()
    v = robot.velocity()
    robot.stop()
    for _ in range(_steps_for(robot, 0.5)):
        robot.step()
    assert v.vx <= limits.max_vx * 1.15, f"drive(100 m/s) reached {v.vx:.2f} m/s, the limit is {limits.max_vx}"
    for bad in (math.nan, math.inf):
        try:
            robot.drive(bad, 0.0)
        except HalError:
            pass
        else:
            raise AssertionError(f"drive({bad}, 0) was accepted")


def check_forklift_moves(robot: Robot) -> None:
    start = robot.forklift().height
    robot.set_forklift(start + 0.05)
    for _ in range(_steps_for(robot, 1.0)):
        robot.step()
    up = robot.forklift().height
    assert up > start + 0.02, f"the fork did not rise: {start:.3f} -> {up:.3f} m"
    robot.set_forklift(start)
    for _ in range(_steps_for(robot, 1.0)):
        robot.step()


def check_ground_truth(robot: Robot) -> None:
    try:
        truth = robot.ground_truth()
    except NotSupportedError:
        return
    assert isinstance(truth, Pose2D), "ground_truth() gives a Pose2D"
    assert -math.pi < truth.theta <= math.pi, "ground truth theta is wrapped to (-pi, pi]"


def check_extras(robot: Robot) -> None:
    """What only some backends have, as the contract names it: places() a mapping of name ->
    (x, y, theta), link_report() None or a mapping, sim_extras None or every SimExtras method."""
    places = robot.places()
    assert isinstance(places, dict), f"places() gave {type(places).__name__}, expected a dict"
    for name, pose in places.items():
        assert isinstance(name, str) and len(pose) == 3 and all(math.isfinite(float(v)) for v in pose), \
            f"places()[{name!r}] = {pose!r}: expected (x [m], y [m], theta [rad])"
    link = robot.link_report()
    assert link is None or isinstance(link, dict), f"link_report() gave {type(link).__name__}, expected None or a dict"
    extras = robot.sim_extras
    if extras is not None:
        missing = [n for n in SIM_EXTRAS if not callable(getattr(extras, n, None))]
        assert not missing, f"sim_extras lacks {', '.join(missing)} (hal.SimExtras)"


#: The methods of hal.SimExtras, which a backend's sim_extras must have when it is not None.
SIM_EXTRAS = tuple(n for n in vars(SimExtras) if not n.startswith("_"))

CHECKS = [check_connected, check_clock_advances, check_readings_types, check_scan, check_drive_and_stop,
          check_turn_sign, check_limits_clamp, check_forklift_moves, check_ground_truth, check_extras]


def check_close(robot: Robot) -> None:
    """Closing twice is safe, and a closed robot refuses commands."""
    robot.close()
    robot.close()
    try:
        robot.drive(0.1, 0.0)
    except NotConnectedError:
        return
    raise AssertionError("drive() after close() was accepted")


def check_backend(robot: Robot, close: bool = True, raise_on_failure: bool = True) -> CheckReport:
    """Run every check on the connected `robot`; with `close`, end by checking close()."""
    report = CheckReport()
    checks = CHECKS + ([check_close] if close else [])
    for check in checks:
        name = check.__name__.removeprefix("check_")
        try:
            check(robot)
        except AssertionError as e:
            report.failed.append((name, str(e)))
            if robot.connected:
                robot.stop()
        except Exception as e:  # a crash inside a backend is a failed check too, with its type
            report.failed.append((name, f"{type(e).__name__}: {e}"))
            if robot.connected:
                robot.stop()
        else:
            report.passed.append(name)
    if raise_on_failure and not report.ok:
        raise BackendCheckError(str(report))
    return report

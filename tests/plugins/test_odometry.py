"""WheelOdometry: the MBot's sign conventions, exact arc integration, and on the real sim the
firmware's own odometry and the ground truth."""

from __future__ import annotations

import math

import pytest

from botlab import hal
from botlab.hal.messages import Encoders
from botlab.plugins.control import WheelOdometry, integrate_pose, wheel_speeds

R, B, TPR = 0.04185, 0.07786, 3744


def reading(dl: int, dr: int, utime: int, dt_us: int = 20000) -> Encoders:
    return Encoders(utime, (0, 0, 0), (dl, dr, 0), dt_us)


M_PER_TICK = 2 * math.pi * R / TPR          # rim travel per tick [m]


def test_forward_means_left_up_right_down():
    odo = WheelOdometry()
    for k in range(100):                     # 142 ticks per 20 ms forward: right counts down
        odo.update(reading(142, -142, (k + 1) * 20000))
    p = odo.pose
    assert p.x == pytest.approx(100 * 142 * M_PER_TICK, rel=1e-12) and abs(p.y) < 1e-12 and p.theta == 0.0
    assert odo.velocity.vx == pytest.approx(142 * M_PER_TICK / 0.02, rel=1e-12) and odo.velocity.wz == 0.0
    assert p.utime == 100 * 20000
    rate = 142 * 2 * math.pi / TPR / 0.02
    assert wheel_speeds(reading(142, -142, 0)) == pytest.approx((rate, -rate), rel=1e-12)


def test_both_wheels_counting_up_turns_clockwise_on_the_spot():
    odo = WheelOdometry()
    for k in range(10):                      # both wheels count up: rim travel 10 * 100 ticks each
        odo.update(reading(100, 100, (k + 1) * 20000))
    assert odo.pose.theta == pytest.approx(-10 * 100 * M_PER_TICK / B, rel=1e-12)
    assert odo.velocity.wz == pytest.approx(-100 * M_PER_TICK / B / 0.02, rel=1e-12)
    assert math.hypot(odo.pose.x, odo.pose.y) < 1e-12


def test_encoder_polarity_flips_a_wheel():
    odo = WheelOdometry(encoder_polarity=(1, -1))
    odo.update(reading(142, 142, 20000))     # a right encoder wired backwards counts up going forward
    assert odo.pose.x == pytest.approx(142 * M_PER_TICK, rel=1e-12) and odo.pose.theta == 0.0


def test_arc_integration_is_exact_on_a_circle_and_euler_is_not():
    # Constant curvature: radius 0.5 m, a full quarter circle in 10 coarse readings.
    radius, quarter = 0.5, math.pi / 2
    ds, dth = radius * quarter / 10, quarter / 10
    exact = (radius, radius)                  # start (0, 0) heading +x, turning left
    poses = {}
    for method in ("arc", "midpoint", "euler"):
        x = y = th = 0.0
        for _ in range(10):
            x, y, th = integrate_pose(x, y, th, ds, dth, method)
        poses[method] = math.hypot(x - exact[0], y - exact[1])
    assert poses["arc"] < 1e-12
    assert poses["midpoint"] < 2e-3 < poses["euler"]


def test_reset_sets_the_pose_and_wraps_theta():
    odo = WheelOdometry()
    odo.reset(1.0, -2.0, 3 * math.pi)
    assert (odo.pose.x, odo.pose.y) == (1.0, -2.0) and odo.pose.theta == pytest.approx(math.pi)


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="method"):
        WheelOdometry(method="rk4")
    with pytest.raises(ValueError, match="wheel_radius"):
        WheelOdometry(wheel_radius=0.0)
    with pytest.raises(ValueError, match="encoder_polarity"):
        WheelOdometry(encoder_polarity=(1, 0))


MANOEUVRE = ((0.3, 0.0, 3.0), (0.0, 2.0, 1.5), (0.25, 0.8, 4.0), (0.2, -1.2, 3.0), (0.0, -2.0, 1.0),
             (0.3, 0.3, 3.0))


def drive_manoeuvre(robot, odos):
    for vx, wz, seconds in MANOEUVRE:
        robot.drive(vx, wz)
        for _ in range(int(round(seconds / robot.info.period))):
            robot.step()
            for odo in odos:
                odo.update(robot.encoders())


def test_on_the_sim_it_matches_the_firmware_odometry_and_euler_matches_it_exactly():
    with hal.connect("sim", world="empty", seed=2) as robot:
        arc, euler = WheelOdometry(), WheelOdometry(method="euler")
        drive_manoeuvre(robot, (arc, euler))
        fw = robot.odometry()
        assert arc.distance > 3.0                           # a few metres of driving and turning
        # The firmware integrates by forward Euler: same numbers, so the conventions agree.
        assert (euler.pose.x, euler.pose.y) == pytest.approx((fw.x, fw.y), abs=1e-9)
        assert euler.pose.theta == pytest.approx(fw.theta, abs=1e-9)
        # Exact arcs differ from Euler only by the integration error (millimetres over 3.4 m).
        assert arc.pose.theta == pytest.approx(fw.theta, abs=1e-9)
        assert math.hypot(arc.pose.x - fw.x, arc.pose.y - fw.y) < 0.005


def test_without_slip_it_follows_the_ground_truth():
    with hal.connect("sim", world="empty", seed=2, robot={"slip": 0.0, "turn_slip": 0.0}) as robot:
        odo = WheelOdometry()
        drive_manoeuvre(robot, (odo,))
        truth = robot.ground_truth()
        err = math.hypot(odo.pose.x - truth.x, odo.pose.y - truth.y)
        herr = abs(math.remainder(odo.pose.theta - truth.theta, 2 * math.pi))
        print(f"\nWheelOdometry vs ground truth after {odo.distance:.2f} m: {1000 * err:.1f} mm, "
              f"{herr * 1000:.1f} mrad")
        assert err < 0.02 and herr < 0.02

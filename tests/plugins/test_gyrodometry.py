"""Gyrodometry: gyro heading with the bias learnt at rest, the Borenstein-Feng threshold rule,
and on the real sim with slipping wheels, a 1 m square driven 4 times."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab import hal
from botlab.hal.messages import Encoders, Imu
from botlab.plugins.control import Gyrodometry

from ._drive import SQUARE_4, drive_waypoints, pose_error

B = 0.07786
DT_US = 20000


def enc(dl: int, dr: int, k: int) -> Encoders:
    return Encoders((k + 1) * DT_US, (0, 0, 0), (dl, dr, 0), DT_US)


def imu(rate: float, k: int) -> Imu:
    return Imu((k + 1) * DT_US, (0.0, 0.0, rate), (0.0, 0.0, 9.81))


def test_the_bias_is_learnt_at_rest_and_the_heading_held():
    rng = np.random.default_rng(0)
    odo = Gyrodometry()
    for k in range(250):                                   # 5 s still, gyro bias 0.01 rad/s + noise
        odo.update(enc(0, 0, k), imu(0.01 + 0.005 * rng.standard_normal(), k))
    assert odo.still and odo.bias == pytest.approx(0.01, abs=0.001)
    assert abs(odo.pose.theta) < 0.25 * 0.01 * 1.2          # at most the first still_time integrated
    held = odo.pose.theta
    for k in range(250, 750):                              # 10 s straight: the gyro reads only its bias
        odo.update(enc(142, -142, k), imu(0.01 + 0.005 * rng.standard_normal(), k))
    assert not odo.still
    assert abs(odo.pose.theta - held) < 0.01                 # an uncorrected bias would give 0.1 rad
    assert odo.pose.x == pytest.approx(500 * 142 * 2 * math.pi * 0.04185 / 3744, rel=1e-3)


def test_heading_comes_from_the_gyro_when_the_wheels_slip():
    odo = Gyrodometry(still_time=0.25)
    # Encoders say 1.0 rad/s counter-clockwise (both wheels count down); the gyro says 0.9.
    ticks = -round(1.0 * B * 0.02 / (2 * math.pi * 0.04185 / 3744))
    for k in range(100):
        odo.update(enc(ticks, ticks, k), imu(0.9, k))
    assert odo.pose.theta == pytest.approx(0.9 * 2.0, abs=1e-9)
    assert odo.gyro_steps == 100 and odo.encoder_steps == 0


def test_threshold_rule_uses_the_encoders_when_they_agree_with_the_gyro():
    ticks = -round(1.0 * B * 0.02 / (2 * math.pi * 0.04185 / 3744))
    enc_rate = -ticks * 2 * math.pi * 0.04185 / 3744 / B / 0.02
    close = Gyrodometry(threshold=0.05)
    far = Gyrodometry(threshold=0.05)
    for k in range(50):
        close.update(enc(ticks, ticks, k), imu(enc_rate + 0.02, k))    # within the threshold
        far.update(enc(ticks, ticks, k), imu(enc_rate + 0.2, k))       # beyond it
    assert close.encoder_steps == 50 and close.pose.theta == pytest.approx(enc_rate * 1.0, abs=1e-9)
    assert far.gyro_steps == 50 and far.pose.theta == pytest.approx((enc_rate + 0.2) * 1.0, abs=1e-9)


def test_without_an_imu_reading_it_falls_back_to_the_encoders():
    odo = Gyrodometry()
    odo.update(enc(-100, -100, 0), None)
    assert odo.encoder_steps == 1 and odo.pose.theta == pytest.approx(100 * 2 * math.pi * 0.04185 / 3744 / B)


def test_square_with_slip_gyrodometry_beats_wheel_odometry():
    """slip 0.05: the encoders over-count rotation and distance by ~5 %. Each run closes the loop
    on its own estimate; both are compared with the ground truth at the end."""
    results = {}
    for source in ("wheel", "gyro"):
        with hal.connect("sim", world="empty", seed=1, robot={"slip": 0.05}) as robot:
            run = drive_waypoints(robot, SQUARE_4, steer_on=source)
            truth = robot.ground_truth()
            results[source] = pose_error(run[source].pose, truth)
            if source == "gyro":
                bias = run["gyro"].bias
                passive = pose_error(run["wheel"].pose, truth)
    print(f"\n1 m square x4, slip 0.05, seed 1 (final pose vs ground truth):"
          f"\n  steering on WheelOdometry: position error {results['wheel'][0]:.3f} m, "
          f"heading error {results['wheel'][1]:.3f} rad"
          f"\n  steering on Gyrodometry:   position error {results['gyro'][0]:.3f} m, "
          f"heading error {results['gyro'][1]:.3f} rad (gyro bias learnt {bias:.5f} rad/s, true 0.002)"
          f"\n  (WheelOdometry riding along the gyro run: {passive[0]:.3f} m, {passive[1]:.3f} rad)")
    assert results["gyro"][1] < 0.05 < 0.5 < results["wheel"][1]
    assert results["gyro"][0] < 0.05 < 0.3 < results["wheel"][0]
    assert bias == pytest.approx(0.002, abs=0.0005)

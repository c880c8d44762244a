"""The safety wrapper's wheel limits, on the real sim: a body command that asks a wheel for more
than its motor gives (report Table II) is scaled, keeping its curvature, so the robot goes where
it was sent, only slower; the firmware alone clamps the saturating duty and curves off."""

from __future__ import annotations


import pytest

from botlab import hal
from botlab.hal.messages import Limits, WheelLimits
from botlab.hal.profiles import MBOT_CLASSIC_CALIBRATION


def drive_for(robot, vx, wz, seconds):
    for _ in range(int(round(seconds / robot.info.period))):
        robot.drive(vx, wz)
        robot.step()


def run_straight(scale: bool, vx: float = 0.8, seconds: float = 2.0):
    with hal.connect("sim", world="empty", seed=1, limits=Limits(scale_to_wheels=scale),
                     robot={"speed_noise": 0.0, "slip": 0.0, "turn_slip": 0.0}) as robot:
        drive_for(robot, vx, 0.0, seconds)
        return robot.ground_truth(), robot.last_command, robot.saturated, robot.info.wheel_limits


def test_the_sim_reports_the_motors_limits_from_its_stored_calibration():
    with hal.connect("sim", world="empty", seed=1) as robot:
        wl = robot.info.wheel_limits
    assert wl == WheelLimits.from_calibration(MBOT_CLASSIC_CALIBRATION["left"], MBOT_CLASSIC_CALIBRATION["right"],
                                              0.04185)
    assert wl.right_forward == pytest.approx(0.6883, abs=1e-4)            # the first to saturate driving ahead
    # a firmware whose calibration slopes are 10 % high computes 10 % more duty per rad/s: its
    # wheels reach duty 1 at 1/1.1 of the speed
    with hal.connect("sim", world="empty", seed=1, robot={"calibration_error": 0.1}) as robot:
        assert robot.info.wheel_limits.right_forward == pytest.approx(wl.right_forward / 1.1)


def test_a_command_beyond_a_wheel_is_scaled_and_the_robot_keeps_its_line():
    truth, last, saturated, wl = run_straight(scale=True)
    assert saturated > 0
    assert last[0] == pytest.approx(wl.right_forward) and last[1] == 0.0     # 0.8 m/s asked, 0.688 sent
    assert abs(truth.y) < 0.005 and abs(truth.theta) < 0.005                # straight on
    assert truth.x == pytest.approx(0.688 * 2.0, abs=0.08)


def test_without_the_scaling_the_saturated_wheel_curves_the_robot_off():
    truth, last, saturated, _ = run_straight(scale=False)
    assert saturated == 0 and last == (0.8, 0.0)
    # the right wheel tops out at 0.688 m/s while the left one gives 0.768: it turns right
    assert truth.theta < -0.5 and truth.y < -0.2


def test_a_turning_command_keeps_its_curvature_when_scaled():
    with hal.connect("sim", world="empty", seed=1) as robot:
        robot.drive(0.8, 2.0)                       # the right wheel would need 0.8 + 0.156 m/s
        vx, wz = robot.last_command
        wl, base = robot.info.wheel_limits, robot.info.base_radius
        assert wz / vx == pytest.approx(2.0 / 0.8)
        assert vx + base * wz == pytest.approx(wl.right_forward)
        robot.drive(0.3, 1.0)                       # within the limits: as asked
        assert robot.last_command == (0.3, 1.0)


def test_a_wheel_rate_command_beyond_a_wheel_is_scaled_too():
    with hal.connect("sim", world="empty", seed=1) as robot:
        before = robot.saturated
        robot.set_wheel_velocity(10.0, -10.0)       # 0.42 m/s ahead: within the limits
        assert robot.saturated == before
        robot.set_wheel_velocity(19.0, -19.0)       # 0.795 m/s ahead: the right wheel cannot
        assert robot.saturated == before + 1        # (the ratio kept: tests/hal/mbot, on the wire)


def test_the_mbot_backend_takes_table_ii_or_the_robots_own_calibration():
    from botlab.hal.backends.mbot.robot import MbotRobot
    default = MbotRobot(log=None).info.wheel_limits
    assert default.right_forward == pytest.approx(0.6883, abs=1e-4)
    own = {"left": {**MBOT_CLASSIC_CALIBRATION["left"], "slope_pos": 0.06},
           "right": MBOT_CLASSIC_CALIBRATION["right"]}
    assert MbotRobot(log=None, motor_calibration=own).info.wheel_limits.left_forward == pytest.approx(
        (1 - 0.064994) / 0.06 * 0.04185)
    assert MbotRobot(log=None, motor_calibration=None).info.wheel_limits is None
    with pytest.raises(hal.HalError, match="motor_calibration"):
        MbotRobot(log=None, motor_calibration={"left": {}})

"""WheelSpeedController: feed-forward + PID on filtered speeds; on the real sim it corrects a
calibration that is 10 % off, which feed-forward alone (the firmware's or ours) cannot."""

from __future__ import annotations

import math

import pytest

from botlab import hal
from botlab.plugins.control import Calibration, LowPass, MotorLine, PidGains, WheelSpeedController, wheel_speeds

TARGET = (8.0, -8.0)        # wheel rates [rad/s] in their own frames: forward at 0.33 m/s


def test_feed_forward_alone_is_the_calibration_line():
    line = MotorLine(0.05, 0.06, 0.055, -0.045)
    ctrl = WheelSpeedController(Calibration(line, line), left_gains=(0, 0, 0), right_gains=(0, 0, 0))
    assert ctrl.command(4.0, -4.0, 0.0, 0.0, 0.02) == pytest.approx((0.26, -0.265))
    assert ctrl.command(0.0, 0.0, 1.0, 1.0, 0.02) == (0.0, 0.0)          # a zero target stops


def test_outputs_are_clamped_and_the_integrator_does_not_wind_up():
    ctrl = WheelSpeedController(left_gains=(0.08, 1.0, 0.0), right_gains=(0.07, 1.0, 0.0))
    for _ in range(500):                        # 10 s asking for far more than the motor can give
        duties = ctrl.command(30.0, -30.0, 5.0, -5.0, 0.02)
        assert all(-1.0 <= d <= 1.0 for d in duties)
    assert duties == (1.0, -1.0)
    # Once the target is reachable the integrator has not stored 10 s of error: the duty
    # leaves saturation at once.
    duties = ctrl.command(5.0, -5.0, 5.0, -5.0, 0.02)
    assert abs(duties[0]) < 1.0 and abs(duties[1]) < 1.0


def test_the_low_pass_has_the_given_time_constant():
    f = LowPass(0.1)
    f(0.0, 0.01)
    for _ in range(10):                         # 0.1 s of a unit step: 1 - 1/e
        y = f(1.0, 0.01)
    assert y == pytest.approx(1.0 - math.exp(-1.0), rel=1e-9)


def test_calibration_can_be_given_as_a_dict_or_duck_typed_pair():
    d = {"left": {"slope_pos": 0.05, "intercept_pos": 0.06, "slope_neg": 0.05, "intercept_neg": -0.04},
         "right": MotorLine(0.06, 0.06, 0.05, -0.07)}
    ctrl = WheelSpeedController(d)
    assert ctrl.calibration.left.slope_pos == 0.05 and ctrl.calibration.right.intercept_neg == -0.07
    with pytest.raises(ValueError, match="missing"):
        WheelSpeedController({"left": {"slope_pos": 1.0}, "right": d["right"]})
    with pytest.raises(ValueError, match="kp"):
        PidGains(-1.0)


def steady_speed_error(mode: str, gains=None, seconds: float = 4.0, window: float = 2.0):
    """Relative wheel speed errors (left, right) over the last `window` s of driving TARGET on a
    sim whose firmware calibration is 10 % off; our controller gets the same wrong calibration."""
    with hal.connect("sim", world="empty", seed=1, robot={"calibration_error": 0.1}) as robot:
        wrong = robot.inner.sim.config.robot.stored_calibration()   # slopes 10 % too steep
        dt = robot.info.period
        ctrl = None
        if mode != "firmware":
            kw = {} if gains is None else {"left_gains": gains[0], "right_gains": gains[1]}
            ctrl = WheelSpeedController(calibration=wrong, **kw)
        robot.step()
        measured = (0.0, 0.0)
        n, m = int(round(seconds / dt)), int(round(window / dt))
        for k in range(n):
            if k == n - m:
                start = robot.encoders().ticks
            if ctrl is None:
                robot.set_wheel_velocity(*TARGET)             # the firmware's open-loop feed-forward
            else:
                robot.set_motor_pwm(*ctrl.command(*TARGET, *measured, dt))
            robot.step()
            measured = wheel_speeds(robot.encoders(), robot.info.ticks_per_rev)
        end = robot.encoders().ticks
        rate = [(end[i] - start[i]) * 2 * math.pi / robot.info.ticks_per_rev / (m * dt) for i in (0, 1)]
        return rate[0] / TARGET[0] - 1.0, rate[1] / TARGET[1] - 1.0


def test_pid_corrects_a_wrong_calibration_that_feed_forward_cannot():
    firmware = steady_speed_error("firmware")
    ours_ff = steady_speed_error("pid", gains=((0, 0, 0), (0, 0, 0)))
    table_iii = steady_speed_error("pid")
    with_ki = steady_speed_error("pid", gains=((0.08, 0.5, 0.001), (0.07, 0.5, 0.001)))
    print("\nwheel speed error at 8 rad/s, calibration 10 % off (left, right):")
    for name, e in (("firmware feed-forward", firmware), ("our feed-forward only", ours_ff),
                    ("FF + PID, Table III (ki 0)", table_iii), ("FF + PID, ki 0.5", with_ki)):
        print(f"  {name:<28} {100 * e[0]:+6.2f} % {100 * e[1]:+6.2f} %")
    for i in (0, 1):
        assert 0.08 < firmware[i] < 0.12 and ours_ff[i] == pytest.approx(firmware[i], abs=0.01)
        assert abs(table_iii[i]) < 0.05 and abs(table_iii[i]) < 0.5 * abs(firmware[i])
        assert abs(with_ki[i]) < 0.01

"""Wheel speed control: calibrated feed-forward plus a PID per wheel on filtered measured speeds.

Description
    The MBot firmware's MODE_MOTOR_VEL_PID as the report describes it (section II-A-3, Table III):
    per wheel, duty = ff(target) + PID(target - lowpass(measured)), where ff is the motor's
    calibration line (duty = slope * omega + intercept, per direction, report Table II), the
    low-pass is first order with time constant `tc`, and the PID output is added to the feed-
    forward. Duties are clamped to +-`max_duty`; the integrator stops integrating while the output
    is saturated in the direction of the error (conditional integration) and its contribution is
    bounded by `integral_limit` (anti-windup). The derivative acts on the filtered measurement
    (no kick when the target steps).

    With the report's gains (ki = 0) the feedback is proportional only: it shrinks a calibration
    error by 1 / (1 + kp / slope) (about 1/2.6 with Table II and III) but does not remove it; a
    small ki (for example 0.5 duty per rad) removes it.

Inputs
    target and measured wheel rates [rad/s] in each wheel's own (outward-axis) frame (right
    negative when driving forward), the period dt [s].
Outputs
    (duty_left, duty_right) in -max_duty..max_duty, for `Robot.set_motor_pwm`.
Parameters
    | name | type | default | unit | description |
    | calibration | Calibration, dict or (left, right) | Table II | duty, duty/(rad/s) | feed-forward lines |
    | left_gains | (kp, ki, kd) | (0.08, 0, 0.001) | duty/(rad/s), duty/rad, duty/(rad/s^2) | left PID |
    | right_gains | (kp, ki, kd) | (0.07, 0, 0.001) | same | right PID |
    | tc | float | 0.1 | s | low-pass time constant of the measured speeds |
    | max_duty | float | 1.0 | - | output clamp |
    | integral_limit | float | 0.5 | duty | bound of ki * integral |
    | stop_at_zero | bool | True | - | a zero target gives zero duty and clears that wheel's PID |
Failure modes
    dt <= 0 raises ValueError (a programming error). Non-finite inputs raise ValueError.
Version history
    0.1: first version.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from botlab.hal.messages import RobotInfo

from .motor_calibration import Calibration

LEFT, RIGHT = 0, 1


@dataclass(frozen=True)
class PidGains:
    """kp [duty per rad/s], ki [duty per rad], kd [duty per rad/s^2]."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0

    def __post_init__(self):
        for name in ("kp", "ki", "kd"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"PID gain {name} must be finite and >= 0, got {v}")


#: Report Table III.
TABLE_III_LEFT = PidGains(0.08, 0.0, 0.001)
TABLE_III_RIGHT = PidGains(0.07, 0.0, 0.001)


class LowPass:
    """First-order low-pass y' = (x - y) / tc, discretised exactly for each dt [s]."""

    def __init__(self, tc: float):
        if tc < 0:
            raise ValueError(f"low-pass time constant must be >= 0 s, got {tc}")
        self.tc = float(tc)
        self.value: float | None = None

    def reset(self) -> None:
        self.value = None

    def __call__(self, x: float, dt: float) -> float:
        if self.value is None or self.tc == 0:
            self.value = float(x)
        else:
            self.value += (1.0 - math.exp(-dt / self.tc)) * (x - self.value)
        return self.value


class WheelSpeedController:
    """Feed-forward + PID per wheel (module docstring). Stateful: filters and integrators."""

    def __init__(self, calibration=None, left_gains=TABLE_III_LEFT, right_gains=TABLE_III_RIGHT,
                 tc: float = 0.1, max_duty: float = 1.0, integral_limit: float = 0.5,
                 stop_at_zero: bool = True):
        self.calibration = Calibration.from_any(calibration)
        self.gains = (self._gains(left_gains), self._gains(right_gains))
        if not 0 < max_duty <= 1:
            raise ValueError(f"max_duty must be in (0, 1], got {max_duty}")
        if integral_limit < 0:
            raise ValueError(f"integral_limit must be >= 0 duty, got {integral_limit}")
        self.max_duty = float(max_duty)
        self.integral_limit = float(integral_limit)
        self.stop_at_zero = bool(stop_at_zero)
        self._filters = (LowPass(tc), LowPass(tc))
        self.reset()

    @staticmethod
    def _gains(g) -> PidGains:
        return g if isinstance(g, PidGains) else PidGains(*g)

    def reset(self) -> None:
        """Clear filters, integrators and derivative memory."""
        for f in self._filters:
            f.reset()
        self._integral = [0.0, 0.0]     # integral of the error [rad]
        self._prev: list[float | None] = [None, None]       # last filtered measurement [rad/s]
        self.last = {"filtered": (0.0, 0.0), "feedforward": (0.0, 0.0), "feedback": (0.0, 0.0),
                     "duty": (0.0, 0.0)}

    @property
    def filtered(self) -> tuple[float, float]:
        """The low-passed measured wheel speeds [rad/s] (0 before the first command)."""
        return tuple(0.0 if f.value is None else f.value for f in self._filters)  # type: ignore[return-value]  # two wheels

    def _wheel(self, i: int, target: float, measured: float, dt: float) -> tuple[float, float, float, float]:
        y = self._filters[i](measured, dt)
        g = self.gains[i]
        if self.stop_at_zero and target == 0.0:
            self._integral[i] = 0.0
            self._prev[i] = y
            return y, 0.0, 0.0, 0.0
        ff = self.calibration.duty_for(i, target)
        err = target - y
        deriv = 0.0 if self._prev[i] is None else -(y - self._prev[i]) / dt  # type: ignore[operator]  # checked for None just before
        self._prev[i] = y
        # Conditional integration: try the new integral, keep it unless it deepens saturation.
        trial = self._integral[i] + err * dt
        if g.ki > 0:
            lim = self.integral_limit / g.ki
            trial = min(max(trial, -lim), lim)
        fb_trial = g.kp * err + g.ki * trial + g.kd * deriv
        u = ff + fb_trial
        saturated = abs(u) > self.max_duty and (u > 0) == (err > 0)
        if not saturated:
            self._integral[i] = trial
        fb = g.kp * err + g.ki * self._integral[i] + g.kd * deriv
        duty = min(max(ff + fb, -self.max_duty), self.max_duty)
        return y, ff, fb, duty

    def command(self, target_left: float, target_right: float, measured_left: float,
                measured_right: float, dt: float) -> tuple[float, float]:
        """One control period: targets and measurements [rad/s] (wheel frames), dt [s];
        returns (duty_left, duty_right)."""
        values = (target_left, target_right, measured_left, measured_right, dt)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"WheelSpeedController.command: non-finite input {values}")
        if not dt > 0:
            raise ValueError(f"WheelSpeedController.command: dt must be > 0 s, got {dt}")
        left = self._wheel(LEFT, float(target_left), float(measured_left), float(dt))
        right = self._wheel(RIGHT, float(target_right), float(measured_right), float(dt))
        self.last = {"filtered": (left[0], right[0]), "feedforward": (left[1], right[1]),
                     "feedback": (left[2], right[2]), "duty": (left[3], right[3])}
        return left[3], right[3]

    def command_body(self, vx: float, wz: float, measured_left: float, measured_right: float, dt: float,
                     wheel_radius: float = RobotInfo.wheel_radius,
                     base_radius: float = RobotInfo.base_radius) -> tuple[float, float]:
        """Like `command` for a body velocity vx [m/s], wz [rad/s] (MBot inverse kinematics:
        omega_L = (vx - B wz) / R, omega_R = (-vx - B wz) / R)."""
        r, b = wheel_radius, base_radius
        return self.command((vx - b * wz) / r, (-vx - b * wz) / r, measured_left, measured_right, dt)

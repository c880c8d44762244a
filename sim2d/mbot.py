"""The MBot Classic: geometry, motors, encoders and the Pico firmware's feed-forward and odometry.

Numbers from the MBot firmware (`mbot_classic_config.h`, shared/reference/botlab_data_formats.md)
and the report's Table II (motor calibration on concrete):

* wheel radius 0.04185 m, base radius 0.07786 m (centre to wheel mid-plane), gear ratio 78,
  48 encoder counts per motor revolution, so 3744 ticks per wheel revolution;
* each wheel's spin axis points outward, so in the firmware's wheel frames the right wheel turns
  *negative* when the robot drives forward: omega_L = (vx - B wz) / R, omega_R = (-vx - B wz) / R;
* calibration: duty = slope * omega + intercept (slope in duty per rad/s of the wheel, intercept in
  duty), with separate positive and negative branches per wheel.

The motor model inverts the *true* calibration: a duty inside (intercept_neg, intercept_pos) is
the deadband (the wheel does not turn); outside it the wheel settles at
(duty - intercept) / slope, reached through a first-order lag, with speed noise. The firmware
side uses the *stored* calibration, which equals the true one unless `calibration_error` says
otherwise, exactly as a robot whose FRAM calibration has drifted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .errors import ConfigError

LEFT, RIGHT = 0, 1


@dataclass(frozen=True)
class MotorCalibration:
    """One wheel's duty <-> speed line, as the firmware stores it (report Table II).

    slope_pos / slope_neg: duty per rad/s of the wheel (> 0); intercept_pos (>= 0) and
    intercept_neg (<= 0): duty at zero speed on each branch.
    """

    slope_pos: float
    intercept_pos: float
    slope_neg: float
    intercept_neg: float

    def duty_for(self, omega: float) -> float:
        """The firmware's feed-forward: duty for wheel speed `omega` [rad/s] (0 for 0)."""
        if omega > 0:
            return omega * self.slope_pos + self.intercept_pos
        if omega < 0:
            return omega * self.slope_neg + self.intercept_neg
        return 0.0

    def speed_for(self, duty: float) -> float:
        """The steady wheel speed [rad/s] a motor with this calibration reaches at `duty`."""
        if duty > self.intercept_pos:
            return (duty - self.intercept_pos) / self.slope_pos
        if duty < self.intercept_neg:
            return (duty - self.intercept_neg) / self.slope_neg
        return 0.0


#: Report Table II, concrete floor: (left, right).
TABLE_II = (
    MotorCalibration(slope_pos=0.050927, intercept_pos=0.064994, slope_neg=0.058345, intercept_neg=-0.043988),
    MotorCalibration(slope_pos=0.062507, intercept_pos=0.061415, slope_neg=0.056040, intercept_neg=-0.078355),
)


@dataclass(frozen=True)
class MBotParams:
    """Everything physical about the simulated MBot Classic. Units in each field's comment."""

    wheel_radius: float = 0.04185          # [m]
    base_radius: float = 0.07786           # centre to wheel mid-plane [m]
    gear_ratio: float = 78.0               # motor turns per wheel turn
    encoder_res: int = 48                  # counts per motor revolution
    body_radius: float = 0.10              # collision circle of the chassis [m]
    mass: float = 1.2                      # [kg]
    calibration: tuple[MotorCalibration, MotorCalibration] = TABLE_II   # the motors' true lines
    calibration_error: float = 0.0         # relative error of the stored slopes vs the true ones
    motor_time_constant: float = 0.05      # first-order lag of wheel speed [s]
    speed_noise: float = 0.01              # relative wheel speed noise (std of a fraction)
    slip: float = 0.01                     # fraction of the wheels' forward speed lost to the floor, 0..<1
    turn_slip: float = 0.03                # fraction of the wheels' turn rate lost (skid in turns), 0..<1
    encoder_polarity: tuple[int, int] = (1, 1)   # raw count sign per wheel frame turn
    max_duty: float = 1.0                  # |duty| clamp, as a host must (firmware does not)

    @property
    def ticks_per_rev(self) -> float:
        """Encoder ticks per wheel revolution (3744 for the Classic)."""
        return self.gear_ratio * self.encoder_res

    def validate(self) -> "MBotParams":
        for name in ("wheel_radius", "base_radius", "gear_ratio", "body_radius", "mass", "motor_time_constant"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"robot.{name} must be > 0, got {getattr(self, name)}")
        for name in ("slip", "turn_slip"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ConfigError(f"robot.{name} must be in [0, 1), got {getattr(self, name)}")
        if self.speed_noise < 0:
            raise ConfigError(f"robot.speed_noise must be >= 0, got {self.speed_noise}")
        if self.encoder_res <= 0:
            raise ConfigError(f"robot.encoder_res must be > 0, got {self.encoder_res}")
        for cal in self.calibration:
            if cal.slope_pos <= 0 or cal.slope_neg <= 0 or cal.intercept_pos < 0 or cal.intercept_neg > 0:
                raise ConfigError("robot.calibration: slopes must be > 0, intercept_pos >= 0, intercept_neg <= 0 "
                                  "(the firmware refuses such a calibration)")
        return self

    def stored_calibration(self) -> tuple[MotorCalibration, MotorCalibration]:
        """The calibration the firmware believes in (true lines scaled by `calibration_error`)."""
        k = 1.0 + self.calibration_error
        return tuple(replace(c, slope_pos=c.slope_pos * k, slope_neg=c.slope_neg * k) for c in self.calibration)  # type: ignore[return-value]  # two motors

    def wheel_speeds(self, vx: float, wz: float) -> tuple[float, float]:
        """Inverse kinematics: wheel rates [rad/s] in each wheel's outward-axis frame."""
        r, b = self.wheel_radius, self.base_radius
        return ((vx - b * wz) / r, (-vx - b * wz) / r)

    def body_velocity(self, omega_left: float, omega_right: float) -> tuple[float, float]:
        """Forward kinematics: (vx [m/s], wz [rad/s]) from wheel rates in their own frames."""
        r, b = self.wheel_radius, self.base_radius
        return (r * (omega_left - omega_right) / 2.0, r * (-omega_left - omega_right) / (2.0 * b))


class NormalStream:
    """Standard normal draws from a generator, fetched in batches (per-step draws are hot)."""

    def __init__(self, rng: np.random.Generator, batch: int = 4096):
        self._rng = rng
        self._batch = batch
        self._buf: list[float] = []
        self._i = 0

    def next(self) -> float:
        if self._i >= len(self._buf):
            self._buf = self._rng.standard_normal(self._batch).tolist()
            self._i = 0
        self._i += 1
        return self._buf[self._i - 1]


class Drivetrain:
    """Two motors with their wheels and encoders; stepped by the simulator.

    State: wheel speeds `omega` [rad/s], wheel angles `angle` [rad] (for the encoders), the
    latched `duty` of each motor, all as [left, right] in the wheels' own frames. Plain floats:
    this runs every physics step. Randomness comes from the injected generator only.
    """

    def __init__(self, params: MBotParams, rng: np.random.Generator):
        self.params = params
        self._noise = NormalStream(rng)
        self._stored = params.stored_calibration()
        self.omega = [0.0, 0.0]
        self.angle = [0.0, 0.0]
        self.duty = [0.0, 0.0]
        self.last_omega = (0.0, 0.0)   # wheel rates over the last step, noise included [rad/s]

    # --- the three firmware command modes -------------------------------------------------
    def command_body_velocity(self, vx: float, wz: float) -> None:
        """MODE_MBOT_VEL: inverse kinematics, then the stored feed-forward, per wheel."""
        self.command_wheel_velocity(*self.params.wheel_speeds(vx, wz))

    def command_wheel_velocity(self, omega_left: float, omega_right: float) -> None:
        """MODE_MOTOR_VEL_OL: wheel rates [rad/s] through the stored calibration."""
        self.command_pwm(self._stored[LEFT].duty_for(omega_left), self._stored[RIGHT].duty_for(omega_right))

    def command_pwm(self, left: float, right: float) -> None:
        """MODE_MOTOR_PWM: raw duties, clamped to +-max_duty."""
        m = self.params.max_duty
        self.duty = [min(max(left, -m), m), min(max(right, -m), m)]

    # --- physics ----------------------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance wheel speeds and angles by `dt` [s]."""
        p = self.params
        alpha = 1.0 - math.exp(-dt / p.motor_time_constant)
        sigma = p.speed_noise
        out = []
        for i in (LEFT, RIGHT):
            target = p.calibration[i].speed_for(self.duty[i])
            self.omega[i] += alpha * (target - self.omega[i])
            w = self.omega[i] * (1.0 + sigma * self._noise.next()) if sigma > 0 else self.omega[i]
            self.angle[i] += w * dt
            out.append(w)
        self.last_omega = (out[0], out[1])

    def ground_velocity(self) -> tuple[float, float]:
        """Body velocity (vx, wz) the wheels push the chassis to, after slip: the encoders see
        the wheels turn, the floor takes a little less forward speed and more turn rate."""
        vx, wz = self.params.body_velocity(*self.last_omega)
        return vx * (1.0 - self.params.slip), wz * (1.0 - self.params.turn_slip)

    def ticks(self) -> tuple[int, int]:
        """Raw encoder counts (int32 counters, wrapping like the RP2040 PIO decoder)."""
        per_rad = self.params.ticks_per_rev / (2.0 * math.pi)
        out = []
        for i in (LEFT, RIGHT):
            raw = int(math.floor(self.angle[i] * per_rad)) * self.params.encoder_polarity[i]
            out.append(((raw + 2**31) % 2**32) - 2**31)
        return out[0], out[1]


@dataclass
class FirmwareOdometry:
    """The Pico's dead reckoning: forward-Euler integration of the encoder body velocity.

    Fed with encoder deltas each control period, as the firmware loop does, theta wrapped to
    (-pi, pi]. `reset(x, y, theta)` is MBOT_ODOMETRY_RESET.
    """

    params: MBotParams
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def update(self, delta_ticks: tuple[int, int], dt: float) -> tuple[float, float]:
        """Integrate one period; returns the measured body velocity (vx, wz)."""
        if dt <= 0:
            return 0.0, 0.0
        per_tick = 2.0 * math.pi / self.params.ticks_per_rev
        pol = self.params.encoder_polarity
        omega_l = pol[LEFT] * delta_ticks[LEFT] * per_tick / dt
        omega_r = pol[RIGHT] * delta_ticks[RIGHT] * per_tick / dt
        vx, wz = self.params.body_velocity(omega_l, omega_r)
        self.x += vx * math.cos(self.theta) * dt
        self.y += vx * math.sin(self.theta) * dt
        self.theta = math.remainder(self.theta + wz * dt, 2.0 * math.pi)
        if self.theta == -math.pi:
            self.theta = math.pi
        return vx, wz

    def reset(self, x: float, y: float, theta: float) -> None:
        self.x, self.y, self.theta = float(x), float(y), float(theta)

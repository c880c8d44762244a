"""Wheel speed calibration: the duty <-> wheel speed lines of each motor, and the procedure that
measures them (the MBot's `mbot_calibrate_classic`, report section II-A-1 and Table II).

Description
    `CalibrationProcedure` is a pure state machine. Fed one encoder reading per control period,
    it says which PWM duty to apply to each motor: both motors together (the robot spins on the
    spot, as on the MBot), duty steps from 0 to `max_duty` and then from 0 to `-max_duty`, each
    held `hold_time` seconds; the first `settle_time` seconds of a step are discarded and the
    rest gives the wheel's mean speed. At the end `result()` fits, per wheel and per direction,
    duty = slope * omega + intercept by least squares over the steps where the wheel really
    turned in the commanded direction, and returns a `Calibration`.

Inputs
    `hal.messages.Encoders` readings (raw ticks in each wheel's own outward-axis frame).
Outputs
    duties (left, right) in -1..1 to send as raw PWM; a `Calibration` with the 8 numbers.
Parameters (CalibrationProcedure)
    | name | type | default | unit | description |
    | steps | int | 21 | - | duty steps per direction, from 0 to max_duty inclusive |
    | hold_time | float | 0.5 | s | how long each step is held |
    | settle_time | float | 0.25 | s | start of each step discarded (motor lag) |
    | rest_time | float | 0.5 | s | zero duty before each direction's sweep |
    | max_duty | float | 1.0 | - | largest duty magnitude |
    | min_speed | float | 0.3 | rad/s | a step counts only if the wheel turned at least this fast |
    | ticks_per_rev | float | RobotInfo's (3744) | ticks | encoder ticks per wheel revolution |
    | encoder_polarity | (int, int) | (1, 1) | - | raw tick sign per wheel-frame turn |
Failure modes
    A branch with fewer than 2 usable steps (a wheel that never turned that way, or turned the
    wrong way: a polarity problem) gets NaN slope and intercept, `ok` False, and a warning.
Version history
    0.1: first version.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from botlab.hal.messages import Encoders, RobotInfo

LEFT, RIGHT = 0, 1
WHEELS = ("left", "right")


@dataclass(frozen=True)
class MotorLine:
    """One wheel's duty <-> speed line (the field names of sim2d's `MotorCalibration` and of the
    firmware's FRAM record): duty = slope * omega + intercept, per direction.

    slope_pos, slope_neg: duty per rad/s of the wheel (> 0); intercept_pos (>= 0) and
    intercept_neg (<= 0): duty at zero speed on each branch [duty].
    """

    slope_pos: float
    intercept_pos: float
    slope_neg: float
    intercept_neg: float

    def duty_for(self, omega: float) -> float:
        """Feed-forward duty for wheel speed `omega` [rad/s] in the wheel's frame (0 for 0)."""
        if omega > 0:
            return omega * self.slope_pos + self.intercept_pos
        if omega < 0:
            return omega * self.slope_neg + self.intercept_neg
        return 0.0

    def speed_for(self, duty: float) -> float:
        """The steady wheel speed [rad/s] this line predicts for `duty` (0 in the deadband)."""
        if duty > self.intercept_pos:
            return (duty - self.intercept_pos) / self.slope_pos
        if duty < self.intercept_neg:
            return (duty - self.intercept_neg) / self.slope_neg
        return 0.0

    @classmethod
    def from_any(cls, obj) -> "MotorLine":
        """From a MotorLine, a mapping with the four keys, or any object with the four
        attributes (such as sim2d's `MotorCalibration`, duck-typed)."""
        if isinstance(obj, cls):
            return obj
        keys = ("slope_pos", "intercept_pos", "slope_neg", "intercept_neg")
        if isinstance(obj, dict):
            missing = [k for k in keys if k not in obj]
            if missing:
                raise ValueError(f"motor calibration is missing {', '.join(missing)} (needs {', '.join(keys)})")
            return cls(*(float(obj[k]) for k in keys))
        try:
            return cls(*(float(getattr(obj, k)) for k in keys))
        except AttributeError as e:
            raise TypeError(f"cannot read a motor calibration from {type(obj).__name__}: {e}") from None


#: Report Table II (concrete floor): left and right motors.
TABLE_II_LEFT = MotorLine(slope_pos=0.050927, intercept_pos=0.064994, slope_neg=0.058345, intercept_neg=-0.043988)
TABLE_II_RIGHT = MotorLine(slope_pos=0.062507, intercept_pos=0.061415, slope_neg=0.056040, intercept_neg=-0.078355)


@dataclass(frozen=True)
class LineFit:
    """A least-squares line duty = slope * omega + intercept: slope [duty per rad/s], intercept
    [duty], rms residual [duty], number of points used."""

    slope: float
    intercept: float
    rms_residual: float
    n: int


def fit_line(omegas, duties) -> LineFit:
    """Least-squares fit of duty = slope * omega + intercept.

    omegas: wheel speeds [rad/s], duties: duties [-] (equal-length 1-D sequences, >= 2 points with
    distinct speeds). Raises ValueError otherwise.
    """
    w = np.asarray(omegas, dtype=float).ravel()
    d = np.asarray(duties, dtype=float).ravel()
    if w.shape != d.shape:
        raise ValueError(f"fit_line: {w.size} speeds but {d.size} duties")
    if w.size < 2 or np.ptp(w) <= 0:
        raise ValueError(f"fit_line needs at least 2 points with distinct speeds, got {w.size}")
    a = np.column_stack([w, np.ones_like(w)])
    (slope, intercept), *_ = np.linalg.lstsq(a, d, rcond=None)
    res = d - (slope * w + intercept)
    return LineFit(float(slope), float(intercept), float(np.sqrt(np.mean(res ** 2))), int(w.size))


@dataclass(frozen=True)
class Calibration:
    """Both motors' lines, plus (when fitted) the fit quality.

    left, right: `MotorLine`. residuals: rms duty residual per branch, keys like "left_pos";
    points: points used per branch; warnings: what went wrong, if anything.
    """

    left: MotorLine = TABLE_II_LEFT
    right: MotorLine = TABLE_II_RIGHT
    residuals: dict = field(default_factory=dict)
    points: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """All 8 numbers are finite and no warning was raised."""
        nums = [v for line in (self.left, self.right) for v in asdict(line).values()]
        return not self.warnings and all(math.isfinite(v) for v in nums)

    def line(self, wheel: int) -> MotorLine:
        """The line of wheel 0 (left) or 1 (right)."""
        return (self.left, self.right)[wheel]

    def duty_for(self, wheel: int, omega: float) -> float:
        """Feed-forward duty of wheel 0/1 for speed `omega` [rad/s]."""
        return self.line(wheel).duty_for(omega)

    def to_dict(self) -> dict:
        """Plain numbers: {"left": {slope_pos, ...}, "right": {...}, "residuals", "points", "warnings"}."""
        return {"left": asdict(self.left), "right": asdict(self.right), "residuals": dict(self.residuals),
                "points": dict(self.points), "warnings": list(self.warnings)}

    @classmethod
    def from_any(cls, obj) -> "Calibration":
        """From a Calibration, a dict {"left": ..., "right": ...}, or a (left, right) pair, each
        side anything `MotorLine.from_any` reads (sim2d's MotorCalibration included)."""
        if isinstance(obj, cls):
            return obj
        if obj is None:
            return cls()
        if isinstance(obj, dict):
            if "left" not in obj or "right" not in obj:
                raise ValueError("a calibration dict needs 'left' and 'right'")
            return cls(MotorLine.from_any(obj["left"]), MotorLine.from_any(obj["right"]))
        left, right = obj
        return cls(MotorLine.from_any(left), MotorLine.from_any(right))


@dataclass(frozen=True)
class CalibrationSample:
    """One held step: the duty [-] applied to both motors, the mean wheel speeds [rad/s] over
    the measured part, and that part's length [s]."""

    duty: float
    omega_left: float
    omega_right: float
    duration: float


class CalibrationProcedure:
    """The calibration state machine (see the module docstring).

    Use:
        proc = CalibrationProcedure()
        while not proc.done:
            robot.set_motor_pwm(*proc.duties)
            robot.step()
            proc.update(robot.encoders())
        robot.stop()
        cal = proc.result()

    Time comes only from the readings' `delta_time`; nothing reads a clock.
    """

    def __init__(self, steps: int = 21, hold_time: float = 0.5, settle_time: float = 0.25,
                 rest_time: float = 0.5, max_duty: float = 1.0, min_speed: float = 0.3,
                 ticks_per_rev: float = RobotInfo.ticks_per_rev, encoder_polarity: tuple[int, int] = (1, 1)):
        if int(steps) < 3:
            raise ValueError(f"steps must be >= 3, got {steps}")
        if not hold_time > 0:
            raise ValueError(f"hold_time must be > 0 s, got {hold_time}")
        if not 0 <= settle_time < hold_time:
            raise ValueError(f"settle_time must be in [0, hold_time={hold_time}) s, got {settle_time}")
        if rest_time < 0:
            raise ValueError(f"rest_time must be >= 0 s, got {rest_time}")
        if not 0 < max_duty <= 1:
            raise ValueError(f"max_duty must be in (0, 1], got {max_duty}")
        if min_speed < 0:
            raise ValueError(f"min_speed must be >= 0 rad/s, got {min_speed}")
        if not ticks_per_rev > 0:
            raise ValueError(f"ticks_per_rev must be > 0, got {ticks_per_rev}")
        if any(p not in (1, -1) for p in encoder_polarity):
            raise ValueError(f"encoder_polarity must be +-1 per wheel, got {encoder_polarity}")
        self.steps = int(steps)
        self.hold_time = float(hold_time)
        self.settle_time = float(settle_time)
        self.rest_time = float(rest_time)
        self.max_duty = float(max_duty)
        self.min_speed = float(min_speed)
        self.rad_per_tick = 2.0 * math.pi / float(ticks_per_rev)
        self.polarity = (int(encoder_polarity[0]), int(encoder_polarity[1]))
        # The plan: (duty, hold [s], measured?) phases in order.
        plan: list[tuple[float, float, bool]] = []
        for sign in (1.0, -1.0):
            if self.rest_time > 0:
                plan.append((0.0, self.rest_time, False))
            for k in range(self.steps):
                plan.append((sign * self.max_duty * k / (self.steps - 1), self.hold_time, True))
        self._plan = plan
        self.reset()

    def reset(self) -> None:
        """Start over: the first phase, no samples."""
        self._phase = 0
        self._elapsed = 0.0
        self._ticks = [0, 0]
        self._measured = 0.0
        self.samples: list[CalibrationSample] = []

    @property
    def total_time(self) -> float:
        """Length of the whole procedure [s]."""
        return sum(p[1] for p in self._plan)

    @property
    def done(self) -> bool:
        return self._phase >= len(self._plan)

    @property
    def duties(self) -> tuple[float, float]:
        """The duties (left, right) to apply for the coming period (0, 0 once done)."""
        if self.done:
            return 0.0, 0.0
        d = self._plan[self._phase][0]
        return d, d

    @property
    def status(self) -> str:
        if self.done:
            return "DONE"
        duty, _, measured = self._plan[self._phase]
        return f"{'STEP' if measured else 'REST'} {self._phase + 1}/{len(self._plan)} duty {duty:+.2f}"

    @property
    def progress(self) -> float:
        """Fraction of the procedure done, 0..1."""
        done = sum(p[1] for p in self._plan[:self._phase]) + self._elapsed
        return min(1.0, done / self.total_time)

    def update(self, enc: Encoders | None) -> tuple[float, float]:
        """Account one encoder reading (the motion under the duties last returned); returns the
        duties for the next period. None (no reading yet) changes nothing."""
        if enc is None or self.done:
            return self.duties
        dt = enc.delta_time * 1e-6
        if dt <= 0:
            return self.duties
        _, hold, measured = self._plan[self._phase]
        start = self._elapsed
        self._elapsed += dt
        if measured and start >= self.settle_time - 1e-9:
            self._ticks[0] += int(enc.delta_ticks[LEFT])
            self._ticks[1] += int(enc.delta_ticks[RIGHT])
            self._measured += dt
        if self._elapsed >= hold - 1e-9:
            if measured and self._measured > 0:
                k = self.rad_per_tick / self._measured
                self.samples.append(CalibrationSample(
                    duty=self._plan[self._phase][0],
                    omega_left=self.polarity[0] * self._ticks[0] * k,
                    omega_right=self.polarity[1] * self._ticks[1] * k,
                    duration=self._measured))
            self._phase += 1
            self._elapsed = 0.0
            self._ticks = [0, 0]
            self._measured = 0.0
        return self.duties

    def result(self) -> Calibration:
        """Fit the lines from the samples so far (normally once `done`)."""
        return fit_calibration(self.samples, self.min_speed)


def fit_calibration(samples, min_speed: float = 0.3) -> Calibration:
    """Fit both wheels' lines, each direction separately, from `CalibrationSample`s, using only
    the samples where that wheel turned at least `min_speed` [rad/s] in the duty's direction."""
    lines, residuals, points, warnings = [], {}, {}, []
    for wheel, name in enumerate(WHEELS):
        values = {}
        for sign, branch in ((1.0, "pos"), (-1.0, "neg")):
            duties, omegas, wrong = [], [], 0
            for s in samples:
                w = s.omega_left if wheel == LEFT else s.omega_right
                if s.duty * sign <= 0:
                    continue
                if w * sign >= min_speed:
                    duties.append(s.duty)
                    omegas.append(w)
                elif w * sign <= -min_speed:
                    wrong += 1
            key = f"{name}_{branch}"
            points[key] = len(duties)
            if wrong:
                warnings.append(f"{name} wheel turned against a {branch} duty in {wrong} steps: "
                                f"check motor / encoder polarity")
            try:
                fit = fit_line(omegas, duties)
                values[f"slope_{branch}"], values[f"intercept_{branch}"] = fit.slope, fit.intercept
                residuals[key] = fit.rms_residual
                if fit.slope <= 0 or fit.intercept * sign < 0:
                    warnings.append(f"{key}: slope {fit.slope:.6f}, intercept {fit.intercept:.6f} "
                                    f"fail the firmware's checks (slope > 0, intercept_pos >= 0, intercept_neg <= 0)")
            except ValueError:
                values[f"slope_{branch}"] = values[f"intercept_{branch}"] = float("nan")
                residuals[key] = float("nan")
                warnings.append(f"{key}: only {len(duties)} usable steps (need 2 where the wheel turned "
                                f">= {min_speed} rad/s that way)")
        lines.append(MotorLine(**values))
    return Calibration(lines[0], lines[1], residuals=residuals, points=points, warnings=tuple(warnings))

"""Calibration: the least-squares fit, the procedure's plan on a synthetic motor, and
`run_calibration` on the real sim recovering the simulator's true motor lines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab import hal
from botlab.behaviors.cli.calibrate import compare_with_sim, format_table, run_calibration
from botlab.hal.messages import Encoders
from botlab.plugins.control import CalibrationProcedure, MotorLine, fit_line

TPR = 3744


def test_fit_line_recovers_a_noiseless_line_and_reports_residuals():
    w = np.linspace(1.0, 18.0, 10)
    fit = fit_line(w, 0.05 * w + 0.065)
    assert fit.slope == pytest.approx(0.05) and fit.intercept == pytest.approx(0.065) and fit.n == 10
    assert fit.rms_residual < 1e-12
    noisy = fit_line(w, 0.05 * w + 0.065 + np.random.default_rng(0).normal(0, 0.002, w.size))
    assert noisy.rms_residual == pytest.approx(0.002, rel=0.6)
    with pytest.raises(ValueError, match="at least 2"):
        fit_line([1.0], [0.1])


class SyntheticMotors:
    """Two ideal motors (first-order lag 0.05 s) with the given lines; encoder readings out."""

    def __init__(self, lines, polarity=(1, 1), dt=0.02):
        self.lines, self.polarity, self.dt = lines, polarity, dt
        self.omega = [0.0, 0.0]
        self.angle = [0.0, 0.0]
        self.ticks = [0, 0]
        self.utime = 0

    def step(self, duties) -> Encoders:
        a = 1 - math.exp(-self.dt / 0.05)
        delta = []
        for i in (0, 1):
            self.omega[i] += a * (self.lines[i].speed_for(duties[i]) - self.omega[i])
            self.angle[i] += self.omega[i] * self.dt
            t = self.polarity[i] * math.floor(self.angle[i] * TPR / (2 * math.pi))
            delta.append(t - self.ticks[i])
            self.ticks[i] = t
        self.utime += int(self.dt * 1e6)
        return Encoders(self.utime, (self.ticks[0], self.ticks[1], 0), (delta[0], delta[1], 0), int(self.dt * 1e6))


LINES = (MotorLine(0.050927, 0.064994, 0.058345, -0.043988), MotorLine(0.062507, 0.061415, 0.056040, -0.078355))


def run_synthetic(proc, motors):
    duties_seen = []
    while not proc.done:
        duties_seen.append(proc.duties)
        proc.update(motors.step(proc.duties))
    return duties_seen


def test_the_plan_sweeps_0_to_1_then_0_to_minus_1_with_the_held_steps():
    proc = CalibrationProcedure(steps=21, hold_time=0.5, rest_time=0.5)
    assert proc.total_time == pytest.approx(2 * (0.5 + 21 * 0.5))
    duties = run_synthetic(proc, SyntheticMotors(LINES))
    assert len(duties) == round(proc.total_time / 0.02)
    levels = sorted({d[0] for d in duties})
    assert levels[0] == -1.0 and levels[-1] == 1.0 and len(levels) == 41      # +-0.05 ... +-1, and 0
    assert [s.duty for s in proc.samples][:3] == pytest.approx([0.0, 0.05, 0.10])
    assert len(proc.samples) == 42 and proc.duties == (0.0, 0.0) and proc.status == "DONE"
    assert all(s.duration == pytest.approx(0.24) for s in proc.samples)          # settling discarded


def test_on_ideal_motors_the_fit_is_exact_to_quantisation():
    proc = CalibrationProcedure()
    run_synthetic(proc, SyntheticMotors(LINES))
    cal = proc.result()
    assert cal.ok, cal.warnings
    for fitted, true in ((cal.left, LINES[0]), (cal.right, LINES[1])):
        for name in ("slope_pos", "intercept_pos", "slope_neg", "intercept_neg"):
            assert getattr(fitted, name) == pytest.approx(getattr(true, name), rel=0.01), name
    # Steps in the deadband (the wheel did not turn) were left out.
    assert cal.points["left_pos"] == 19 and cal.points["right_neg"] == 19


def test_a_reversed_encoder_is_reported_not_fitted():
    proc = CalibrationProcedure(steps=6)
    run_synthetic(proc, SyntheticMotors(LINES, polarity=(1, -1)))
    cal = proc.result()
    assert not cal.ok
    assert any("right wheel turned against" in w for w in cal.warnings)
    assert math.isnan(cal.right.slope_pos) and math.isfinite(cal.left.slope_pos)


def test_run_calibration_on_the_sim_recovers_the_true_lines_within_5_percent():
    with hal.connect("sim", world="empty", seed=3) as robot:
        result = run_calibration(robot)                      # 21 steps, 0.5 s each, both directions
        comparison = compare_with_sim(result, robot)
        assert robot.inner.sim.drivetrain.duty == [0.0, 0.0]            # left stopped
    print(f"\ncalibration on the sim (seed 3, {result['duration_s']:.1f} s of robot time):\n"
          + format_table(comparison))
    assert result["ok"], result["warnings"]
    assert len(result["samples"]) == 42
    assert comparison["max_rel_error"] < 0.05
    assert all(r < 0.005 for r in result["residuals"].values())     # rms duty residual


def test_compare_with_sim_refuses_other_backends():
    class FakeRobot:
        backend = "mbot"
        sim_extras = None                 # as hal.Robot has it on every backend but the simulator
    with pytest.raises(hal.NotSupportedError):
        compare_with_sim({}, FakeRobot())

"""Charts are matplotlib figures whose ticks read as plain numbers and whose axes say what they
measure, in which unit (issue 18: trajectory.png had ticks like -4.44089e-16 and an error plot
without a scale)."""

from __future__ import annotations

import re

import numpy as np

from botlab.behaviors.plots import trajectory_figure, trajectory_plot
from botlab.behaviors.compete.report import _unit

NUMBER = re.compile(r"^[−-]?\d+(\.\d+)?$")


def tick_labels(fig) -> dict:
    fig.canvas.draw()
    return {(i, name): [t.get_text() for t in getattr(ax, f"get_{name}ticklabels")() if t.get_text()]
            for i, ax in enumerate(fig.axes) for name in ("x", "y")}


def test_trajectory_ticks_are_plain_numbers_and_every_axis_has_its_unit(tmp_path):
    # A path through the origin on steps of 0.1 m: float arithmetic puts ticks at +-1e-16.
    t = np.arange(0.0, 12.0, 0.02)
    x = -0.3 + 0.05 * t
    estimate = np.column_stack([x, 0.1 * np.sin(t)])
    reference = estimate + [0.01, 0.0]
    errors = np.full(len(t), 0.01) + 0.002 * np.sin(t)
    fig = trajectory_figure(estimate, reference, errors, t + 100.0, title="a run")
    labels = tick_labels(fig)
    assert len(labels) == 4                                        # paths, then the error over time
    for (axis, name), texts in labels.items():
        assert len(texts) >= 3, (axis, name, texts)                 # a scale on every axis
        assert all(NUMBER.match(s) for s in texts), (axis, name, texts)
        assert not any("e-" in s or "e+" in s for s in texts)
    assert "0.0" in labels[(0, "x")] or "0.00" in labels[(0, "x")]
    assert all(not ax.xaxis.get_offset_text().get_text() and not ax.yaxis.get_offset_text().get_text()
               for ax in fig.axes)
    paths, error = fig.axes
    assert (paths.get_xlabel(), paths.get_ylabel()) == ("x [m]", "y [m]")
    assert (error.get_xlabel(), error.get_ylabel()) == ("time [s]", "position error [m]")
    assert error.get_xlim()[0] == 0.0 and labels[(1, "x")][0] == "0"   # time since the start
    assert error.get_ylim()[0] == 0.0 and error.get_ylim()[1] >= errors.max()
    path = trajectory_plot(tmp_path / "t.png", estimate, reference, errors, t)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_without_errors_the_chart_is_the_paths_alone():
    fig = trajectory_figure(np.array([[0.0, 0.0], [1.0, 1.0]]))
    assert len(fig.axes) == 1 and fig.axes[0].get_xlabel() == "x [m]"


def test_report_axes_carry_the_figures_unit():
    assert _unit("time_s") == "time_s [s]" and _unit("pose_error_m") == "pose_error_m [m]"
    assert _unit("speed_m_s") == "speed_m_s [m/s]" and _unit("coverage") == "coverage"

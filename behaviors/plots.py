"""Charts, drawn with matplotlib (a dependency of botlab) on its Agg backend: no display, no
pyplot state. Every chart of botlab comes from here: the trajectory of a run or a replay
(`trajectory_plot`, in the manner of report Fig. 8) and the report's plots (`behaviors.compete.report`).

Axes carry their quantity and unit ("x [m]", "time [s]"); tick labels are plain numbers
(`plain_ticks`: no offset, no 1e-16 for a zero), so what a chart reads is what it means.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Colours: the estimate blue, the reference green (as topdown.png), the error red.
EST = "#1f5fa8"
REF = "#2e9a40"
ERR = "#c8372d"
#: Resolution of the PNGs [dots per inch].
DPI = 110


def figure(width_in: float, height_in: float):
    """A matplotlib Figure on the Agg canvas (no display, no pyplot), ready for `save`."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(width_in, height_in))
    FigureCanvasAgg(fig)
    return fig


def plain_formatter():
    """Plain tick labels: no offset ("+1.2e3"), no scientific notation between 1e-4 and 1e6,
    a tick at zero labelled 0 whatever the float rounding left of it."""
    from matplotlib.ticker import ScalarFormatter
    fmt = ScalarFormatter(useOffset=False)
    fmt.set_powerlimits((-4, 6))
    return fmt


def plain_ticks(ax) -> None:
    """`plain_formatter` on both axes of `ax`."""
    ax.xaxis.set_major_formatter(plain_formatter())
    ax.yaxis.set_major_formatter(plain_formatter())


def save(fig, path: str | Path) -> Path:
    """Lay out and write `fig` as a PNG; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    return path


def trajectory_figure(estimate: np.ndarray, reference: np.ndarray | None = None,
                      errors: np.ndarray | None = None, times: np.ndarray | None = None, title: str = "",
                      estimate_label: str = "estimate", reference_label: str = "reference"):
    """The Figure of `trajectory_plot`: top, the paths in the plane (x [m], y [m], equal
    scales, a grid); below, when `errors` [m] and `times` [s] are given, the position error
    over time since the first time, with its maximum and RMS in the title."""
    with_errors = errors is not None and times is not None and len(errors) > 0
    fig = figure(7.5, 8.4 if with_errors else 6.4)
    grid = fig.add_gridspec(2 if with_errors else 1, 1, height_ratios=[3, 1] if with_errors else [1])
    ax = fig.add_subplot(grid[0])
    if reference is not None and len(reference):
        ref = np.asarray(reference, dtype=np.float64)
        ax.plot(ref[:, 0], ref[:, 1], color=REF, lw=1.8, label=reference_label)
    est = np.asarray(estimate, dtype=np.float64)
    ax.plot(est[:, 0], est[:, 1], color=EST, lw=1.4, label=estimate_label)
    ax.plot(est[:1, 0], est[:1, 1], "o", color=EST, ms=5, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, color="#e4e4e4")
    ax.legend(loc="best", fontsize=9)
    ax.set_title(title or "trajectory", fontsize=11)
    plain_ticks(ax)
    if with_errors:
        e = np.asarray(errors, dtype=np.float64)
        t = np.asarray(times, dtype=np.float64)
        t = t - t[0]
        bx = fig.add_subplot(grid[1])
        bx.plot(t, e, color=ERR, lw=1.2)
        bx.set_xlim(0.0, max(float(t[-1]), 1e-3))
        bx.set_ylim(0.0, max(float(np.max(e)) * 1.1, 1e-3))
        bx.set_xlabel("time [s]")
        bx.set_ylabel("position error [m]")
        bx.grid(True, color="#e4e4e4")
        rms = float(np.sqrt(np.mean(e ** 2)))
        bx.set_title(f"position error: max {np.max(e):.3f} m, RMS {rms:.3f} m", fontsize=10)
        plain_ticks(bx)
    return fig


def trajectory_plot(path: str | Path, estimate: np.ndarray, reference: np.ndarray | None = None,
                    errors: np.ndarray | None = None, times: np.ndarray | None = None, title: str = "",
                    estimate_label: str = "estimate", reference_label: str = "reference") -> Path:
    """Write a PNG of a trajectory (see `trajectory_figure`): estimate / reference are (N, 2+)
    x, y [m]; errors [m] at times [s]. Returns the path."""
    return save(trajectory_figure(estimate, reference, errors, times, title, estimate_label, reference_label), path)

"""The true error at each checkpoint of a run on the emulated robot, which has no ground truth.

`botlab emulate --truth TRUTH.csv` (or `PicoEmulator(record_truth=True).truth`) records the
simulated robot's true pose at every tick it publishes, stamped with the telemetry's utime; a
run's `waypoint_reached` events carry the utime of the pose estimate they were declared on
(`estimate_utime`). `true_errors` joins the two: for each checkpoint, the true pose when the
robot was where it declared it was, its distance to the goal (what the speed run's event scores
in sim), and the estimate's own error then. `tools/emulated_checkpoints.py` is its command line.
"""

from __future__ import annotations

import math

import numpy as np


def load_truth(path) -> np.ndarray:
    """An emulator's --truth CSV as an (N, 4) array: utime_us, x [m], y [m], theta [rad]."""
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def true_errors(summary: dict, truth: np.ndarray) -> list[dict]:
    """One row per waypoint_reached event: node, index, goal, true pose, true error [m], estimate
    error [m]. `truth`: (N, 4) utime_us, x, y, theta, utimes increasing."""
    rows = []
    t = truth[:, 0]
    for e in summary.get("events", []):
        if e.get("kind") != "waypoint_reached":
            continue
        u = e.get("estimate_utime")
        if u is None or not t[0] <= u <= t[-1]:
            raise ValueError(f"event {e.get('node')} #{e.get('index')}: estimate_utime {u} outside the truth "
                             f"({int(t[0])}..{int(t[-1])} us)")
        x = float(np.interp(u, t, truth[:, 1]))
        y = float(np.interp(u, t, truth[:, 2]))
        gx, gy = e["goal"]
        ex, ey = e["estimate"][:2]
        rows.append({"node": e["node"], "index": e["index"], "t": e["t"], "goal": [gx, gy],
                     "true_pose": [round(x, 4), round(y, 4)], "true_error_m": round(math.hypot(x - gx, y - gy), 4),
                     "estimate_error_m": round(math.hypot(ex - x, ey - y), 4)})
    return rows

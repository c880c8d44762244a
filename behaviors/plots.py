"""Pictures of results, drawn with OpenCV: a trajectory against its reference with the error
over time (in the manner of report Fig. 8)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

EST = (200, 90, 20)
REF = (40, 160, 40)
AXIS = (90, 90, 90)


def _text(img, s, xy, scale=0.45, colour=(0, 0, 0)):
    cv2.putText(img, s, (int(xy[0]), int(xy[1])), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def trajectory_plot(path: str | Path, estimate: np.ndarray, reference: np.ndarray | None = None,
                    errors: np.ndarray | None = None, times: np.ndarray | None = None, title: str = "") -> Path:
    """Write a PNG: top, the estimated (blue) and reference (green) paths in metres with a grid;
    bottom, the position error [m] over time [s] when given. estimate/reference: (N, 2+) x, y."""
    w, h_top, h_bot = 800, 640, 220 if errors is not None else 0
    img = np.full((h_top + h_bot + 40, w, 3), 255, np.uint8)
    pts = [np.asarray(estimate)[:, :2]] + ([np.asarray(reference)[:, :2]] if reference is not None else [])
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = max(float((hi - lo).max()), 1e-3) * 1.1
    centre = (lo + hi) / 2
    scale = (min(w, h_top) - 80) / span

    def px(p):
        q = (np.asarray(p)[:, :2] - centre) * scale
        return np.column_stack([w / 2 + q[:, 0], h_top / 2 + 20 - q[:, 1]]).round().astype(np.int32)

    step = 10 ** np.floor(np.log10(span / 2))
    step = step * (5 if span / step > 20 else (2 if span / step > 8 else 1))
    for v in np.arange(np.floor((centre[0] - span / 2) / step) * step, centre[0] + span / 2, step):
        x = int(w / 2 + (v - centre[0]) * scale)
        cv2.line(img, (x, 30), (x, h_top), (235, 235, 235), 1)
        _text(img, f"{v:g}", (x + 2, h_top - 4), 0.35, AXIS)
    for v in np.arange(np.floor((centre[1] - span / 2) / step) * step, centre[1] + span / 2, step):
        y = int(h_top / 2 + 20 - (v - centre[1]) * scale)
        cv2.line(img, (30, y), (w - 10, y), (235, 235, 235), 1)
        _text(img, f"{v:g}", (2, y - 2), 0.35, AXIS)
    if reference is not None:
        cv2.polylines(img, [px(reference)], False, REF, 2, cv2.LINE_AA)
    cv2.polylines(img, [px(estimate)], False, EST, 2, cv2.LINE_AA)
    _text(img, title or "trajectory [m]", (10, 18), 0.5)
    _text(img, "estimate", (w - 230, 18), 0.45, EST)
    if reference is not None:
        _text(img, "reference", (w - 130, 18), 0.45, REF)
    if errors is not None and times is not None and len(errors):
        top = h_top + 30
        x0, x1, y0, y1 = 50, w - 20, top + 10, top + h_bot - 20
        cv2.rectangle(img, (x0, y0), (x1, y1), AXIS, 1)
        t = np.asarray(times) - times[0]
        emax = max(float(np.max(errors)), 1e-6)
        xs = x0 + (t / max(t[-1], 1e-6)) * (x1 - x0)
        ys = y1 - (np.asarray(errors) / emax) * (y1 - y0)
        cv2.polylines(img, [np.column_stack([xs, ys]).round().astype(np.int32)], False, (40, 40, 220), 1, cv2.LINE_AA)
        _text(img, f"position error [m], max {emax:.3f}", (x0, y0 - 4), 0.45)
        _text(img, f"0 s", (x0, y1 + 14), 0.4, AXIS)
        _text(img, f"{t[-1]:.0f} s", (x1 - 40, y1 + 14), 0.4, AXIS)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), img)
    return path

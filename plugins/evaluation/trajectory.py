"""Absolute trajectory error (ATE) of an estimated trajectory against a reference.

Trajectories are (N, 4) arrays of `t [s], x [m], y [m], theta [rad]`. Estimates are matched to
the reference by time (nearest reference sample within `max_dt`), optionally aligned by the
SE(2) transform that best fits them (Umeyama, no scale), then the translation error of every
matched pair is summarised as in report Table V: RMS, mean, median, std, min, max. The figures
agree with `evo`'s APE (translation part) — tests/plugins/test_evaluation.py checks that when evo
is installed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TrajectoryError:
    """ATE statistics [m] over `n` matched poses, the per-pose errors, and the heading RMS [rad]."""

    rms: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    n: int
    heading_rms: float
    errors: np.ndarray
    times: np.ndarray

    def as_dict(self) -> dict:
        return {k: round(float(getattr(self, k)), 6) for k in ("rms", "mean", "median", "std", "min", "max",
                                                                "heading_rms")} | {"n": self.n}


def associate(est_t: np.ndarray, ref_t: np.ndarray, max_dt: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i_est, i_ref): each estimate time matched to the nearest reference time
    within `max_dt` seconds. `ref_t` must be sorted."""
    est_t = np.asarray(est_t, dtype=np.float64)
    ref_t = np.asarray(ref_t, dtype=np.float64)
    if len(ref_t) == 0 or len(est_t) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    j = np.clip(np.searchsorted(ref_t, est_t), 1, len(ref_t) - 1) if len(ref_t) > 1 else np.zeros(len(est_t), int)
    if len(ref_t) > 1:
        left = j - 1
        pick = np.where(np.abs(ref_t[left] - est_t) <= np.abs(ref_t[j] - est_t), left, j)
    else:
        pick = j
    ok = np.abs(ref_t[pick] - est_t) <= max_dt
    return np.flatnonzero(ok), pick[ok]


def align_se2(est_xy: np.ndarray, ref_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R (2x2) and translation t (2,) minimising |R est + t - ref|^2 (Umeyama, no scale)."""
    mu_e, mu_r = est_xy.mean(axis=0), ref_xy.mean(axis=0)
    cov = (ref_xy - mu_r).T @ (est_xy - mu_e) / len(est_xy)
    u, _, vt = np.linalg.svd(cov)
    d = np.eye(2)
    if np.linalg.det(u @ vt) < 0:
        d[1, 1] = -1.0
    rot = u @ d @ vt
    return rot, mu_r - rot @ mu_e


def absolute_trajectory_error(estimate: np.ndarray, reference: np.ndarray, max_dt: float = 0.05,
                              align: bool = False) -> TrajectoryError:
    """ATE of `estimate` against `reference` (both (N, 4): t, x, y, theta); see the module doc."""
    est = np.asarray(estimate, dtype=np.float64).reshape(-1, 4)
    ref = np.asarray(reference, dtype=np.float64).reshape(-1, 4)
    ref = ref[np.argsort(ref[:, 0], kind="stable")]
    i, j = associate(est[:, 0], ref[:, 0], max_dt)
    if len(i) == 0:
        raise ValueError(f"no estimate lies within {max_dt} s of a reference pose")
    e, r = est[i], ref[j]
    xy = e[:, 1:3]
    theta = e[:, 3]
    if align:
        rot, shift = align_se2(xy, r[:, 1:3])
        xy = xy @ rot.T + shift
        theta = theta + math.atan2(rot[1, 0], rot[0, 0])
    err = np.hypot(*(xy - r[:, 1:3]).T)
    dth = np.remainder(theta - r[:, 3] + math.pi, 2 * math.pi) - math.pi
    return TrajectoryError(rms=float(np.sqrt(np.mean(err ** 2))), mean=float(err.mean()), median=float(np.median(err)),
                           std=float(err.std()), min=float(err.min()), max=float(err.max()), n=len(err),
                           heading_rms=float(np.sqrt(np.mean(dth ** 2))), errors=err, times=e[:, 0])

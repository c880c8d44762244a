"""ATE: hand-checked figures, alignment, and agreement with evo's APE when evo is installed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.plugins.evaluation import absolute_trajectory_error, associate


def circle(n=200, noise=0.0, rng=None, dt=0.1):
    t = np.arange(n) * dt
    a = t * 0.3
    traj = np.column_stack([t, np.cos(a), np.sin(a), a + math.pi / 2])
    if noise:
        traj[:, 1:3] += rng.normal(0, noise, (n, 2))
    return traj


def test_a_constant_offset_gives_that_error_and_alignment_removes_it():
    ref = circle()
    est = ref.copy()
    est[:, 1] += 0.03
    e = absolute_trajectory_error(est, ref)
    assert e.rms == pytest.approx(0.03) and e.max == pytest.approx(0.03) and e.n == 200
    assert absolute_trajectory_error(est, ref, align=True).rms < 1e-9


def test_association_matches_nearest_times_within_the_window():
    i, j = associate(np.array([0.0, 0.52, 2.0]), np.array([0.0, 0.5, 1.0]), max_dt=0.05)
    assert i.tolist() == [0, 1] and j.tolist() == [0, 1]


def test_agrees_with_evo_ape():
    pytest.importorskip("evo", reason="evo is not installed (pip install evo) - the cross-check needs it")
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D

    rng = np.random.default_rng(3)
    ref = circle()
    est = circle(noise=0.02, rng=rng)
    ours = absolute_trajectory_error(est, ref)

    def to_evo(traj):
        xyz = np.column_stack([traj[:, 1], traj[:, 2], np.zeros(len(traj))])
        quat = np.column_stack([np.cos(traj[:, 3] / 2), np.zeros(len(traj)), np.zeros(len(traj)),
                                np.sin(traj[:, 3] / 2)])
        return PoseTrajectory3D(positions_xyz=xyz, orientations_quat_wxyz=quat, timestamps=traj[:, 0])

    r, e = sync.associate_trajectories(to_evo(ref), to_evo(est), max_diff=0.05)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((r, e))
    stats = ape.get_all_statistics()
    for key in ("rmse", "mean", "median", "std", "min", "max"):
        ours_key = "rms" if key == "rmse" else key
        assert getattr(ours, ours_key) == pytest.approx(stats[key], rel=1e-9), key

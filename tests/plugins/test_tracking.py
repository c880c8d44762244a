"""Crate tracking: sightings fused in the map frame; an occluded crate is kept, uncertain."""

from __future__ import annotations

import math

import numpy as np

from botlab.plugins.vision.tracking import CrateTracker


def test_sightings_from_moving_robot_fuse_to_the_crate_map_pose():
    rng = np.random.default_rng(0)
    truth = np.array([1.0, 0.5, math.pi / 2])
    tracker = CrateTracker()
    for k in range(40):
        robot = (0.02 * k, -0.1, 0.05 * k)
        c, s = math.cos(robot[2]), math.sin(robot[2])
        dx, dy = truth[0] - robot[0], truth[1] - robot[1]
        rel = (c * dx + s * dy, -s * dx + c * dy, math.remainder(truth[2] - robot[2], 2 * math.pi))
        noisy = (rel[0] + rng.normal(0, 0.02), rel[1] + rng.normal(0, 0.02), rel[2] + rng.normal(0, 0.05))
        est = tracker.observe(7, noisy, robot, t=0.1 * k)
    assert math.hypot(est.x - truth[0], est.y - truth[1]) < 0.01
    assert abs(math.remainder(est.theta - truth[2], 2 * math.pi)) < 0.03
    assert est.sightings == 40 and est.covariance[0, 0] < 0.02 ** 2


def test_an_occluded_crate_is_kept_with_a_growing_covariance():
    tracker = CrateTracker()
    est = tracker.observe(3, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), t=0.0)
    p0 = est.covariance[0, 0]
    later = tracker.predicted_covariance(est, t=10.0)[0, 0]
    assert tracker.get(3) is est and later > p0
    tracker.forget(3)
    assert tracker.get(3) is None


def test_a_carried_crate_is_where_it_was_set_down_not_where_it_was_picked_up():
    # Seed 248 of the obstacle arenas: a crate set on the stack's second level stands above the
    # camera's view from close by; its estimate stayed where it was picked up, and the next crate
    # was carried back there three times ("place missed").
    tracker = CrateTracker()
    tracker.observe(1, (0.4, 0.0, math.pi), (0.5, 2.0, 0.0), t=1.0)          # seen at (0.9, 2.0)
    for k in range(20):                                                     # carried off, 0.165 ahead
        tracker.carry(1, (0.165, 0.0, math.pi), (0.7 - 0.02 * k, 2.0 - 0.03 * k, -0.98), t=2.0 + 0.1 * k)
    est = tracker.get(1)
    robot = (0.7 - 0.02 * 19, 2.0 - 0.03 * 19, -0.98)
    assert math.hypot(est.x - (robot[0] + 0.165 * math.cos(-0.98)), est.y - (robot[1] + 0.165 * math.sin(-0.98))) < 1e-9
    assert abs(math.remainder(est.theta - (-0.98 + math.pi), 2 * math.pi)) < 1e-9
    assert math.isclose(est.last_seen, 3.9) and est.covariance[0, 0] <= 0.02 ** 2
    # seen again where it now stands, a few mm off: fused, not restarted
    seen = tracker.observe(1, (0.5, 0.0, math.pi), (est.x - 0.503, est.y, 0.0), t=5.0)
    assert seen is est and seen.sightings == 2

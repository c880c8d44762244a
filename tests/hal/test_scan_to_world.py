"""hal.messages.scan_to_world, the one scan-to-world transform of every picture: each ray from
the pose at its own time, the lidar's mount, thetas counter-clockwise in the robot frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab import hal
from botlab.hal.messages import LidarScan, Pose2D, scan_to_world
from tests.walls import distance_to_edges

#: A noise-free lidar: what is left between a drawn point and its wall is the drawing's error.
EXACT = {"range_noise": 0.0, "range_noise_frac": 0.0, "dropout": 0.0}


def turning_run(lidar: dict, seconds: float = 3.0, wz: float = 2.0):
    """The true pose of every period and the scans of a robot driving a tight circle."""
    trail, scans = [], []
    with hal.connect("sim", world="empty", seed=3, lidar={**EXACT, **lidar}) as robot:
        robot.drive(0.1, wz)
        for _ in range(int(round(seconds / robot.info.period))):
            robot.step()
            trail.append(robot.ground_truth())
            scans.extend(robot.scans())
        return trail, scans[1:], robot.sim_extras.world_geometry()["edges"], robot.info


def test_a_scan_taken_while_turning_lands_on_the_walls_from_the_pose_at_each_rays_time():
    trail, scans, edges, info = turning_run({})
    assert len(scans) >= 15
    for scan in scans:
        points = scan_to_world(scan, trail, info.lidar_offset)
        assert len(points) == int((scan.ranges > 0).sum())
        assert distance_to_edges(points, edges).max() < 0.003
    # The cause of the smeared pictures: the whole scan from one pose (the last one before it
    # was drawn) turns its first rays by up to a revolution's worth of the turn, 2 rad/s * 0.15 s.
    end = next(p for p in trail if p.utime >= scans[5].utime)
    smeared = distance_to_edges(scan_to_world(scans[5], end), edges)
    assert smeared.max() > 0.15


def test_the_mount_offset_and_yaw_are_honoured():
    trail, scans, edges, info = turning_run({"mount_x": 0.06, "mount_y": -0.02, "mount_yaw": math.pi / 2})
    assert info.lidar_offset == (0.06, -0.02)
    for scan in scans:
        assert np.all(np.diff(scan.thetas) > 0) and 0 <= scan.thetas.min() and scan.thetas.max() < 2 * math.pi
        assert distance_to_edges(scan_to_world(scan, trail, info.lidar_offset), edges).max() < 0.003
    # Without the offset the points miss by about its length.
    assert distance_to_edges(scan_to_world(scans[3], trail), edges).max() > 0.03


def test_rays_are_counter_clockwise_from_the_heading_and_poses_interpolate_the_short_way_round():
    scan = LidarScan(utime=200, ranges=np.array([1.0, 2.0, 0.0, 1.0], np.float32),
                     thetas=np.array([0.0, math.pi / 2, math.pi, 3 * math.pi / 2], np.float32),
                     times=np.array([0, 100, 150, 200]), intensities=np.ones(4, np.float32))
    # Heading from just below +pi to just above -pi: halfway it is pi, not 0.
    trail = [Pose2D(0, 0.0, 0.0, math.pi - 0.1), Pose2D(200, 2.0, 0.0, -math.pi + 0.1)]
    points = scan_to_world(scan, trail)
    assert points.shape == (3, 2)                                   # the ray without a return left out
    np.testing.assert_allclose(points[0], [math.cos(math.pi - 0.1), math.sin(math.pi - 0.1)], atol=1e-6)
    np.testing.assert_allclose(points[1], [1.0 + 2.0 * math.cos(1.5 * math.pi), 2.0 * math.sin(1.5 * math.pi)],
                               atol=1e-6)                            # at t = 100: x = 1, heading pi
    np.testing.assert_allclose(points[2], [2.0 + math.cos(math.pi / 2 + 0.1), math.sin(math.pi / 2 + 0.1)],
                               atol=1e-6)                            # -pi + 0.1 + 3 pi / 2
    # Before the trail: its first pose; one pose: that pose for every ray; every other ray.
    np.testing.assert_allclose(scan_to_world(scan, [trail[1]]), scan_to_world(scan, trail[1]))
    assert len(scan_to_world(scan, trail, every=2)) == 1
    with pytest.raises(ValueError):
        scan_to_world(scan, [])

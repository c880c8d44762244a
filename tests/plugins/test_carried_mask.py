"""plugins.slam.without_box: the returns off the crate on the tines leave the scan SLAM and the
mapper see; the walls beyond and beside it stay."""

import math

import numpy as np

from botlab.hal.messages import LidarScan
from botlab.plugins.slam import without_box

CRATE = (0.165, 0.0, math.pi)      # the default carried offset: 0.165 m ahead, facing back
HALF = 0.075                       # a 0.15 m crate


def _scan(ranges, thetas):
    n = len(ranges)
    return LidarScan(1_000_000, np.asarray(ranges, float), np.asarray(thetas, float),
                     np.arange(n, dtype=np.int64), np.full(n, 40.0))


def test_the_crates_sides_are_dropped_and_a_wall_behind_it_kept():
    # ahead: the crate's far face (0.24 m) and a wall at 1 m; left: a wall at 0.5 m; a ray with no return
    scan = _scan([0.24, 1.0, 0.5, 0.0, 0.2], [0.0, 0.05, math.pi / 2, math.pi, 0.3])
    out = without_box(scan, CRATE, HALF)
    assert out.ranges.tolist() == [0.0, 1.0, 0.5, 0.0, 0.0]
    assert scan.ranges[0] == 0.24                      # the input is not changed


def test_nothing_inside_returns_the_same_scan_and_the_lidar_offset_counts():
    scan = _scan([1.0, 0.6], [0.0, -math.pi / 2])
    assert without_box(scan, CRATE, HALF) is scan
    # a lidar 0.1 m ahead of the centre sees the crate's far face 0.14 m away
    seen = _scan([0.14], [0.0])
    assert without_box(seen, CRATE, HALF, lidar_offset=(0.1, 0.0)).ranges[0] == 0.0

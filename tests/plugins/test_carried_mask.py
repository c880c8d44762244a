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


def test_forget_box_clears_the_lifted_crates_old_cells_and_nothing_beyond():
    # A map with the crate's faces as mapped before the lift, 0.165 m ahead of a robot at
    # (1, 1) facing +y, and a wall 0.1 m beyond the crate: only the crate's cells go.
    from botlab.plugins.mapping import OccupancyGrid
    from botlab.plugins.slam import forget_box
    grid = OccupancyGrid(width=80, height=80, resolution=0.025, origin=(0.0, 0.0))
    pose = (1.0, 1.0, math.pi / 2)
    for x in np.arange(0.925, 1.076, 0.025):                      # the crate: x 0.925-1.075, y 1.09-1.24
        for y in (1.095, 1.235):
            grid.cells[grid.world_to_cell(x, y)[::-1]] = 60
    for x in np.arange(0.8, 1.2, 0.025):                           # the wall at y = 1.34
        grid.cells[grid.world_to_cell(x, 1.34)[::-1]] = 60
    version = grid.version
    crate_cells = int((grid.cells > 0).sum()) - 16
    assert forget_box(grid, pose, CRATE, HALF) == crate_cells
    assert grid.version > version
    occupied_y = grid.cell_to_world(*np.nonzero(grid.cells.T > 0))[1]
    assert len(occupied_y) == 16 and np.allclose(occupied_y, 1.3375)     # the wall's row is all left
    assert forget_box(grid, pose, CRATE, HALF) == 0 and grid.version == version + 1

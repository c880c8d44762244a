"""Which faces of an obstacle the camera has shown (plugins.exploration.views): the search for a
hidden crate counts every view, and looks from the widest arc none has shown."""

from __future__ import annotations

import math

import numpy as np

from botlab.plugins.exploration.views import (NORMAL_BINS, ViewLimits, ViewLog, bin_centres, drop_slivers,
                                              normals_shown, segment_blocked, widest_gap)
from botlab.plugins.mapping import OccupancyGrid

HALF_FOV = math.atan2(320, 500)          # the simulated camera's: 640 px, fx 500


def never_blocked(*_):
    return False


def shown_degrees(shown) -> set[int]:
    return {int(round(math.degrees(c) - 5)) for c in bin_centres()[shown]}


def test_a_view_shows_the_normals_within_the_view_angle_of_its_bearing():
    # the camera 0.6 m in -x of the obstacle, facing it: bearing 180 degrees
    shown = normals_shown(0.0, 0.0, np.array([[-0.6, 0.0, 0.0]]), HALF_FOV, never_blocked,
                          ViewLimits(view_angle=math.radians(60)))
    assert shown_degrees(shown) == set(range(120, 240, 10))
    # facing away, too far, too near: nothing
    for view in ([-0.6, 0.0, math.pi], [-1.2, 0.0, 0.0], [-0.2, 0.0, 0.0]):
        assert not normals_shown(0.0, 0.0, np.array([view]), HALF_FOV, never_blocked).any()
    # at the edge of the image (less the margin): nothing; a full turn there: shown
    edge = [-0.6, 0.0, HALF_FOV - 0.05]
    assert not normals_shown(0.0, 0.0, np.array([edge]), HALF_FOV, never_blocked).any()
    assert normals_shown(0.0, 0.0, np.array([edge]), HALF_FOV, never_blocked, omnidirectional=True).sum() == 12


def test_an_obstacle_between_the_camera_and_the_box_hides_it():
    grid = OccupancyGrid(width=80, height=80, resolution=0.025, origin=(-1.0, -1.0))
    grid.cells[:] = -50
    wall_x, _ = grid.world_to_cell(-0.3, 0.0)
    grid.cells[:, wall_x:wall_x + 2] = 100                    # a wall across, between camera and box
    box = grid.world_to_cell(0.0, 0.0)
    grid.cells[box[1] - 3:box[1] + 4, box[0] - 3:box[0] + 4] = 100     # the box's own cells do not hide it
    blocked = segment_blocked(grid, spare=0.15)
    assert not normals_shown(0.0, 0.0, np.array([[-0.6, 0.0, 0.0]]), HALF_FOV, blocked).any()
    assert normals_shown(0.0, 0.0, np.array([[0.6, 0.0, math.pi]]), HALF_FOV, blocked).sum() == 12


def test_the_next_look_is_the_middle_of_the_widest_unshown_arc():
    open_bins = np.ones(NORMAL_BINS, dtype=bool)
    assert widest_gap(open_bins, math.radians(120), first=1.0) == 1.0       # nothing shown: as asked
    open_bins[12:24] = False                                              # 120-240 degrees shown
    # 240 degrees open (240..360..120): one look shows 120 of them, the first 120 of the run
    assert math.isclose(math.degrees(widest_gap(open_bins, math.radians(120))), -60.0)
    open_bins[:] = False
    open_bins[3:6] = True                                                 # 30-60 degrees open
    assert math.isclose(math.degrees(widest_gap(open_bins, math.radians(120))), 45.0)
    assert widest_gap(np.zeros(NORMAL_BINS, dtype=bool), 1.0) is None


def test_slivers_narrower_than_a_few_bins_are_not_worth_a_look():
    open_bins = np.zeros(NORMAL_BINS, dtype=bool)
    open_bins[[0, 1, 35]] = True                      # 3 bins across 0 degrees: kept
    open_bins[[10, 11]] = True                        # 2 bins: dropped
    kept = drop_slivers(open_bins, 3)
    assert set(np.flatnonzero(kept)) == {0, 1, 35}


def test_the_view_log_keeps_one_pose_per_few_centimetres_or_a_tenth_of_a_radian():
    log = ViewLog(HALF_FOV)
    for k in range(100):                              # 1 m straight in 1 cm steps
        log.add(k * 0.01, 0.0, 0.0)
    assert 20 <= len(log) <= 26                       # one per 4-5 cm
    for k in range(1, 64):                            # then a full turn on the spot in 0.1 rad steps
        log.add(0.99, 0.0, k * 0.1)
    assert len(log.poses) == len(log) and log.poses.shape[1] == 3 and len(log) >= 20 + 60

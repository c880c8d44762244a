"""Small obstacles on a grid: a crate-sized blob is found with its centre, a wall is not."""

from __future__ import annotations

import math

import numpy as np

from botlab.plugins.exploration import lookout_points, small_obstacles


def test_a_crate_sized_blob_is_found_and_a_wall_is_not():
    res, origin = 0.025, (-1.0, -1.0)
    cells = np.zeros((80, 80), np.int8)
    cells[:, 2] = 100                                   # a wall along x = -0.94 m
    cells[40:46, 50:56] = 90                            # a 15 cm crate centred near (0.325, 0.075)
    cells[10, 70] = 30                                  # a speck: fewer than min_cells
    found = small_obstacles(cells, origin, res)
    assert len(found) == 1
    crate = found[0]
    assert math.hypot(crate.x - 0.325, crate.y - 0.075) < 0.01 and abs(crate.extent - 0.15) < 1e-9


def test_lookout_points_face_the_object_from_every_side():
    pts = lookout_points(1.0, 2.0, 0.5, sides=4, start_angle=0.3)
    for k, (x, y, th) in enumerate(pts):
        assert math.isclose(math.hypot(x - 1.0, y - 2.0), 0.5)
        assert abs(math.remainder(math.atan2(2.0 - y, 1.0 - x) - th, 2 * math.pi)) < 1e-9
    assert math.isclose(math.atan2(pts[0][1] - 2.0, pts[0][0] - 1.0), 0.3)

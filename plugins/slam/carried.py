"""Returns off a load the robot carries are not the world.

A crate on the fork tines stands ~0.17 m ahead of the robot centre and moves with it; the lidar
sees its sides. To a scan matcher those returns are a wall that follows the robot (they pull the
estimate), and to a mapper an obstacle drawn along the whole way it was carried. `without_box`
drops the returns that end inside the carried box (as range 0, "no return"), in the robot frame,
where the box stands still: no pose, no motion during the revolution, is needed.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from botlab.hal.messages import LidarScan

#: Kept around the carried box [m]: the crate's sides are flat, the lidar's range noise ~1 cm.
BOX_MARGIN = 0.03


def without_box(scan: LidarScan, box: tuple[float, float, float], half_size: float,
                lidar_offset: tuple[float, float] = (0.0, 0.0), margin: float = BOX_MARGIN) -> LidarScan:
    """`scan` with every return that ends inside the square box (centre x, y [m] and heading
    [rad] in the robot frame, half side `half_size` [m], grown by `margin` [m]) set to range 0.
    The lidar sits at `lidar_offset` (x forward, y left [m]) and its `thetas` are in the robot
    frame. The same scan object comes back when nothing falls inside."""
    ranges = np.asarray(scan.ranges, dtype=np.float64)
    thetas = np.asarray(scan.thetas, dtype=np.float64)
    x = lidar_offset[0] + ranges * np.cos(thetas) - box[0]
    y = lidar_offset[1] + ranges * np.sin(thetas) - box[1]
    c, s = np.cos(box[2]), np.sin(box[2])
    u, v = c * x + s * y, -s * x + c * y
    h = half_size + margin
    inside = (ranges > 0.0) & (np.abs(u) <= h) & (np.abs(v) <= h)
    if not inside.any():
        return scan
    kept = np.where(inside, 0.0, scan.ranges).astype(np.asarray(scan.ranges).dtype)
    return dataclasses.replace(scan, ranges=kept)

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


def forget_box(grid, pose: tuple[float, float, float], box: tuple[float, float, float], half_size: float,
               margin: float = BOX_MARGIN) -> int:
    """Set to unknown (0) the occupied cells of `grid` (an `OccupancyGrid`) whose centres lie in
    the square box (centre x, y [m] and heading [rad] in the robot frame, half side `half_size`
    [m], grown by `margin` [m]) of the robot at map-frame `pose` (x, y, theta); how many it set
    (`grid.version` moves when any).

    Called once when a crate is lifted: those cells are the crate as mapped before, and while it
    is carried its returns are left out (`without_box`), so no ray would ever clear them: a
    crate's ghost that the lifted crate itself stands in (a turn's room and a path's start would
    count it as an obstacle)."""
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    cx, cy = x + c * box[0] - s * box[1], y + s * box[0] + c * box[1]
    reach = (half_size + margin) * np.sqrt(2.0)
    (c0, r0), (c1, r1) = grid.world_to_cell(cx - reach, cy - reach), grid.world_to_cell(cx + reach, cy + reach)
    c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, grid.width - 1), min(r1, grid.height - 1)
    if c1 < c0 or r1 < r0:
        return 0
    cols, rows = np.meshgrid(np.arange(c0, c1 + 1), np.arange(r0, r1 + 1))
    px, py = grid.cell_to_world(cols, rows)
    bc, bs = np.cos(th + box[2]), np.sin(th + box[2])
    u, v = bc * (px - cx) + bs * (py - cy), -bs * (px - cx) + bc * (py - cy)
    h = half_size + margin
    window = grid.cells[r0:r1 + 1, c0:c1 + 1]
    hit = (np.abs(u) <= h) & (np.abs(v) <= h) & (window > 0)
    n = int(hit.sum())
    if n:
        window[hit] = 0
        grid.mark_changed()
    return n

"""`benchmark_mapper`: scans per second (of `clock`, wall time by default) integrated by `Mapper`
(behind `botlab bench slam`).

The scans are synthetic: a robot drives and turns inside a 5 m x 4 m box room (so ranges reach
~3 m), 300 rays per revolution, each ray ray-cast exactly against the room's walls from the pose
at its own timestamp, on the course SLAM grid (800 x 800 cells of 0.025 m). The mapper runs on
one core (the compiled kernel is single-threaded). Scan generation is not timed.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from botlab.hal.messages import LidarScan, Pose2D

from .grid import OccupancyGrid
from .mapper import Mapper, interpolate_poses

__all__ = ["benchmark_mapper", "box_room_scans"]

#: The speed the SLAM loop needs from the mapper [scans/s] (see the mapping brief).
TARGET_SCANS_PER_SECOND = 1000.0


def box_room_scans(n: int = 64, rays: int = 300, room: tuple[float, float, float, float] = (-2.5, -2.0, 2.5, 2.0),
                   scan_period: float = 0.15, seed: int = 0):
    """`n` consecutive (scan, start_pose, end_pose) of a robot circling inside the rectangle
    `room` (x_min, y_min, x_max, y_max) [m] while turning, `rays` rays per scan, one scan every
    `scan_period` [s]. Ranges are exact distances to the walls from each ray's own pose."""
    rng = np.random.default_rng(seed)
    x_min, y_min, x_max, y_max = room
    period_us = int(round(scan_period * 1e6))
    thetas = np.arange(rays) * (2.0 * math.pi / rays)

    def pose(k: int) -> Pose2D:
        t = k * scan_period
        return Pose2D(utime=k * period_us, x=0.8 * math.cos(0.3 * t), y=0.6 * math.sin(0.3 * t),
                      theta=math.remainder(0.9 * t, 2.0 * math.pi))

    out = []
    for k in range(n):
        start, end = pose(k), pose(k + 1)
        times = start.utime + (np.arange(rays) * period_us) // rays
        p = interpolate_poses(times, start, end)
        ang = p[:, 2] + thetas
        c, s = np.cos(ang), np.sin(ang)
        with np.errstate(divide="ignore"):
            tx = np.where(c > 0, (x_max - p[:, 0]) / c, np.where(c < 0, (x_min - p[:, 0]) / c, np.inf))
            ty = np.where(s > 0, (y_max - p[:, 1]) / s, np.where(s < 0, (y_min - p[:, 1]) / s, np.inf))
        ranges = np.minimum(tx, ty) + rng.normal(0.0, 0.005, rays)
        scan = LidarScan(utime=end.utime, ranges=ranges, thetas=thetas.copy(), times=times.astype(np.int64),
                         intensities=np.full(rays, 47.0))
        out.append((scan, start, end))
    return out


def benchmark_mapper(n_scans: int = 3000, rays: int = 300, resolution: float = 0.025,
                     clock: Callable[[], float] = time.perf_counter) -> dict:
    """Integrate `n_scans` synthetic box-room scans into a fresh course grid; report the speed.

    Returns a dict: scans_per_second, us_per_scan (mean), rays_per_scan, cells_per_scan (mean
    cells traced free), n_scans, grid (width, height), resolution [m], target_scans_per_second
    and ratio_to_target. The kernel is compiled (or loaded from numba's cache) before timing.
    """
    if n_scans <= 0:
        raise ValueError(f"n_scans must be positive, got {n_scans!r}")
    scans = box_room_scans(n=64, rays=rays)
    grid = OccupancyGrid(resolution=resolution, width=int(round(20.0 / resolution)),
                         height=int(round(20.0 / resolution)), origin=(-10.0, -10.0))
    mapper = Mapper(grid)
    mapper.update(*scans[0])                                 # compile / load the kernel
    grid.clear()
    traced = 0
    t0 = clock()
    for k in range(n_scans):
        traced += mapper.update(*scans[k % len(scans)]).cells_traced
    elapsed = clock() - t0
    rate = n_scans / elapsed if elapsed > 0 else math.inf
    return {
        "scans_per_second": rate,
        "us_per_scan": 1e6 * elapsed / n_scans,
        "rays_per_scan": rays,
        "cells_per_scan": traced / n_scans,
        "n_scans": n_scans,
        "grid": [grid.width, grid.height],
        "resolution": resolution,
        "target_scans_per_second": TARGET_SCANS_PER_SECOND,
        "ratio_to_target": rate / TARGET_SCANS_PER_SECOND,
    }

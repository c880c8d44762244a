"""Occupancy-grid mapping from lidar scans (the course's `Mapping::updateMap`).

Each ray of a scan is placed with the robot pose interpolated at the ray's own timestamp between
the scan's start and end poses (the course's `MovingLaserScan`): linear in x, y, and along the
shorter way round in theta. Then, ray by ray in scan order:

* the cells from the ray's origin cell to its endpoint cell, traced with Bresenham's line
  algorithm on cell indices and excluding the endpoint cell, lose `miss_odds` (`scoreRay`),
  saturating at -127;
* the endpoint cell gains `hit_odds` (`scoreEndpoint`), saturating at 127.

Each ray scores independently (a cell crossed by two rays loses `2 * miss_odds`), sequentially in
ray order, so the result is deterministic. Rays with range 0 (no return), negative or non-finite
ranges, or ranges below `min_range` are skipped. A ray longer than `max_range` traces free space
up to the point at `max_range` (that point's cell excluded) and scores no endpoint. Cells outside
the grid are not written (the part of a ray inside the grid still is).

The work is one compiled loop (numba, `cache=True`, single-threaded, no per-cell Python).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numba
import numpy as np

from botlab.hal.messages import LidarScan, Pose2D

from .grid import OccupancyGrid

__all__ = ["MapUpdate", "Mapper", "interpolate_poses"]


@dataclass(frozen=True)
class MapUpdate:
    """What one `Mapper.update` did: rays integrated (`rays`), endpoints scored (`hits`), cells
    traced free (`cells_traced`, counting repeats), cell values changed (`cells_changed`, counting
    a cell once per change), occupied-state flips among them (`flips`)."""

    rays: int
    hits: int
    cells_traced: int
    cells_changed: int
    flips: int


@dataclass(frozen=True)
class MapperParams:
    """The mapper's parameters (see `Mapper`); their defaults (the course's) are written here
    only, and `Mapper`, the SLAM plugin and the missions' specs read them from here."""

    hit_odds: int = 3
    miss_odds: int = 2
    max_range: float = 5.0                         # [m]
    min_range: float = 0.0                         # [m]
    sensor_pose: tuple = (0.0, 0.0, 0.0)           # x [m], y [m], theta [rad]


class Mapper:
    """Integrates lidar scans into an `OccupancyGrid` (in place). The defaults are
    `MapperParams`' (`Mapper.from_params(grid, params)` takes one).

    Parameters:
      grid: the map to update.
      hit_odds: log-odds added to an endpoint cell (int, 0..127). Course default 3.
      miss_odds: log-odds removed from each cell a ray crosses (int, 0..127). Course default 2.
      max_range [m]: longer rays trace free space to this distance and score no endpoint
        (course `maxLaserDistance` 5.0 m).
      min_range [m]: shorter (non-zero) rays are ignored as sensor noise (default 0: none).
      sensor_pose (x [m], y [m], theta [rad]): the lidar in the robot frame (default at the
        robot's centre, facing forward).

    Not thread-safe: `update` writes `grid.cells` in place. Readers in other threads should hold
    the same lock or work from `grid.copy()`.
    """

    def __init__(self, grid: OccupancyGrid, hit_odds: int = MapperParams.hit_odds,
                 miss_odds: int = MapperParams.miss_odds, max_range: float = MapperParams.max_range,
                 min_range: float = MapperParams.min_range,
                 sensor_pose: tuple[float, float, float] = MapperParams.sensor_pose):
        if not isinstance(grid, OccupancyGrid):
            raise TypeError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        self.grid = grid
        self.hit_odds = _odds(hit_odds, "hit_odds")
        self.miss_odds = _odds(miss_odds, "miss_odds")
        self.max_range = float(max_range)
        if not (self.max_range > 0 and math.isfinite(self.max_range)):
            raise ValueError(f"max_range [m] must be positive and finite, got {max_range!r}")
        self.min_range = float(min_range)
        if not (0.0 <= self.min_range < self.max_range):
            raise ValueError(f"min_range [m] must lie in [0, max_range), got {min_range!r}")
        sx, sy, sth = (float(v) for v in sensor_pose)
        if not all(math.isfinite(v) for v in (sx, sy, sth)):
            raise ValueError(f"sensor_pose must be finite, got {sensor_pose!r}")
        self.sensor_pose = (sx, sy, sth)

    @classmethod
    def from_params(cls, grid: OccupancyGrid, params: MapperParams) -> "Mapper":
        """The mapper of `grid` with these parameters."""
        return cls(grid, **asdict(params))

    def update(self, scan: LidarScan, start_pose: Pose2D, end_pose: Pose2D | None = None) -> MapUpdate:
        """Integrate one scan. `start_pose` / `end_pose` are the robot's poses in the map frame at
        their `utime`s [us], normally the SLAM poses at the previous and the current scan; each
        ray's pose is interpolated at `scan.times[i]` [us] (clamped to the poses' time span).
        With `end_pose` None (or both poses at the same utime) every ray uses one pose
        (`end_pose` if given). Bumps `grid.version` when any cell changed."""
        if end_pose is None:
            end_pose = start_pose
        if end_pose.utime < start_pose.utime:
            raise ValueError(f"end_pose.utime {end_pose.utime} is before start_pose.utime {start_pose.utime}")
        grid = self.grid
        ranges = np.ascontiguousarray(scan.ranges, dtype=np.float64)
        thetas = np.ascontiguousarray(scan.thetas, dtype=np.float64)
        times = np.ascontiguousarray(scan.times, dtype=np.int64)
        sx, sy, sth = self.sensor_pose
        out = _integrate(grid.cells, ranges, thetas, times,
                         int(start_pose.utime), float(start_pose.x), float(start_pose.y), float(start_pose.theta),
                         int(end_pose.utime), float(end_pose.x), float(end_pose.y), float(end_pose.theta),
                         sx, sy, sth, grid.origin[0], grid.origin[1], grid.resolution,
                         self.hit_odds, self.miss_odds, self.min_range, self.max_range)
        rays, hits, traced, changed, flips = (int(v) for v in out)
        if changed:
            grid.version += 1
            grid.change_count += changed
            grid.flip_count += flips
        return MapUpdate(rays, hits, traced, changed, flips)

    def __repr__(self) -> str:
        return (f"Mapper(hit_odds={self.hit_odds}, miss_odds={self.miss_odds}, max_range={self.max_range} m, "
                f"min_range={self.min_range} m, sensor_pose={self.sensor_pose})")


def interpolate_poses(times, start_pose: Pose2D, end_pose: Pose2D) -> np.ndarray:
    """(N, 3) poses x [m], y [m], theta [rad] at `times` [us], interpolated as `Mapper.update`
    does (linear in x, y; shorter way round in theta, wrapped to (-pi, pi]; clamped in time)."""
    t = np.asarray(times, dtype=np.int64)
    span = end_pose.utime - start_pose.utime
    if span < 0:
        raise ValueError(f"end_pose.utime {end_pose.utime} is before start_pose.utime {start_pose.utime}")
    a = np.ones(t.shape) if span == 0 else np.clip((t - start_pose.utime) / span, 0.0, 1.0)
    dth = math.remainder(end_pose.theta - start_pose.theta, 2.0 * math.pi)
    th = np.remainder(start_pose.theta + a * dth + math.pi, 2.0 * math.pi) - math.pi
    th = np.where(th == -math.pi, math.pi, th)
    return np.column_stack([start_pose.x + a * (end_pose.x - start_pose.x),
                            start_pose.y + a * (end_pose.y - start_pose.y), th])


def _odds(value, name: str) -> int:
    if isinstance(value, bool) or int(value) != value or not 0 <= int(value) <= 127:
        raise ValueError(f"{name} must be an integer log-odds step in 0..127, got {value!r}")
    return int(value)


# ------------------------------------------------------------------------ compiled kernel

@numba.njit(cache=True, nogil=False, fastmath=False)
def _integrate(cells, ranges, thetas, times, t0, x0, y0, th0, t1, x1, y1, th1,
               sx, sy, sth, ox, oy, res, hit, miss, min_range, max_range):
    """Score every ray of one scan into `cells` (int8, row = y), in ray order.

    Returns (rays, hits, cells traced, cell values changed, occupied flips)."""
    h, w = cells.shape
    span = t1 - t0
    dth = th1 - th0
    dth = dth - 2.0 * np.pi * np.floor((dth + np.pi) / (2.0 * np.pi))   # shortest way, [-pi, pi)
    dx, dy = x1 - x0, y1 - y0
    inv = 1.0 / res
    n_rays = 0
    n_hits = 0
    n_traced = 0
    n_changed = 0
    n_flips = 0
    for i in range(ranges.shape[0]):
        r = ranges[i]
        if not (r > 0.0) or not np.isfinite(r) or r < min_range:
            continue
        hit_ray = r <= max_range
        if not hit_ray:
            r = max_range
        if span > 0:
            a = (times[i] - t0) / span
            if a < 0.0:
                a = 0.0
            elif a > 1.0:
                a = 1.0
        else:
            a = 1.0
        th = th0 + a * dth
        c, s = np.cos(th), np.sin(th)
        px = x0 + a * dx + c * sx - s * sy
        py = y0 + a * dy + s * sx + c * sy
        ang = th + sth + thetas[i]
        ex = px + r * np.cos(ang)
        ey = py + r * np.sin(ang)
        cx = int(np.floor((px - ox) * inv))
        cy = int(np.floor((py - oy) * inv))
        gx = int(np.floor((ex - ox) * inv))
        gy = int(np.floor((ey - oy) * inv))
        n_rays += 1
        # Bresenham from (cx, cy) to (gx, gy), every cell but the last one is free.
        ddx = abs(gx - cx)
        ddy = -abs(gy - cy)
        stx = 1 if cx < gx else -1
        sty = 1 if cy < gy else -1
        err = ddx + ddy
        x, y = cx, cy
        while x != gx or y != gy:
            if 0 <= x < w and 0 <= y < h:
                old = np.int32(cells[y, x])
                new = old - miss
                floor_ = -127 if old >= -127 else old        # legacy -128 stays -128
                if new < floor_:
                    new = floor_
                if new != old:
                    cells[y, x] = new
                    n_changed += 1
                    if old > 0 and new <= 0:
                        n_flips += 1
                n_traced += 1
            e2 = 2 * err
            if e2 >= ddy:
                err += ddy
                x += stx
            if e2 <= ddx:
                err += ddx
                y += sty
        if hit_ray and 0 <= gx < w and 0 <= gy < h:
            old = np.int32(cells[gy, gx])
            new = old + hit
            if new > 127:
                new = 127
            if new != old:
                cells[gy, gx] = new
                n_changed += 1
                if old <= 0 and new > 0:
                    n_flips += 1
            n_hits += 1
    return n_rays, n_hits, n_traced, n_changed, n_flips

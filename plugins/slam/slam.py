"""SLAM: the report's Fig. 1 loop — MCL on the occupancy grid, the grid updated from the
posterior — with three modes:

* `full`: localize against the map being built, then integrate the scan at the posterior;
* `localization`: a fixed map (for example a `.map` file); the particle filter only;
* `mapping`: poses given (ground truth in sim, SLAM_POSE of a log); the mapper only.

Feed it one scan at a time with the odometry (odometry frame, as the robot reports it) at the
scan's end; `pose_at(odometry_now)` gives the map-frame pose at any later moment by composing
the last posterior with the odometry since. Each scan is mapped with the robot's pose at the
start and the end of the revolution (the odometry's motion during the scan, moved into the map
frame), so the mapper can place every ray at its own time.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from botlab.hal.messages import LidarScan, Pose2D
from botlab.plugins.localization import ActionModel, ActionModelParams, ParticleFilter, SensorModel, SensorModelParams
from botlab.plugins.mapping import Mapper, MapperParams, OccupancyGrid

MODES = ("full", "localization", "mapping")

#: Shorter returns are not ranges [m]: the RPLidar A1 measures from 0.15 m, and real logs hold
#: 0.01 m returns when the robot touches something (the course code drops rays below 0.15 m).
MIN_RANGE = 0.15


def compose(a: Pose2D | tuple, b: tuple) -> tuple[float, float, float]:
    """a ⊕ b for planar poses (x [m], y [m], theta [rad])."""
    ax, ay, at = (a.x, a.y, a.theta) if isinstance(a, Pose2D) else a
    bx, by, bt = b
    c, s = math.cos(at), math.sin(at)
    return ax + c * bx - s * by, ay + s * bx + c * by, math.remainder(at + bt, 2 * math.pi)


def relative(a: Pose2D | tuple, b: Pose2D | tuple) -> tuple[float, float, float]:
    """a⁻¹ ⊕ b: the pose b seen from a."""
    ax, ay, at = (a.x, a.y, a.theta) if isinstance(a, Pose2D) else a
    bx, by, bt = (b.x, b.y, b.theta) if isinstance(b, Pose2D) else b
    c, s = math.cos(at), math.sin(at)
    dx, dy = bx - ax, by - ay
    return c * dx + s * dy, -s * dx + c * dy, math.remainder(bt - at, 2 * math.pi)


#: A scan read more than this after its last ray [us] is taken to end at its last ray instead.
READ_LAG_US = 5000


def scan_end(scan: LidarScan) -> int:
    """The time [us] a scan is matched at: its `utime` (when it was read, a fraction of a
    millisecond after its last ray from a device that streams its samples, or the revolution's
    end in sim), unless it was read more than READ_LAG_US after its last ray: a driver that
    closes a revolution when the next one's first sample comes (the rays of a revolution sent
    at once, as by `hal.emulator`'s lidar) reads it a whole revolution late, and matching it at
    that time would deskew its rays with the motion of the revolution after them."""
    if len(scan.times):
        last = int(np.max(scan.times))
        if scan.utime - last > READ_LAG_US:
            return last
    return int(scan.utime)


class OdometryHistory:
    """The last second or so of odometry poses, to read the pose at any scan time [us]."""

    def __init__(self, span_us: int = 2_000_000):
        self.span = span_us
        self._buf: deque[Pose2D] = deque()

    def add(self, pose: Pose2D) -> None:
        if self._buf and pose.utime <= self._buf[-1].utime:
            return
        self._buf.append(pose)
        while len(self._buf) > 2 and self._buf[-1].utime - self._buf[0].utime > self.span:
            self._buf.popleft()

    def at(self, utime: int) -> Pose2D | None:
        """Odometry interpolated at `utime` (clamped to the history)."""
        if not self._buf:
            return None
        buf = self._buf
        if utime <= buf[0].utime:
            return Pose2D(utime, buf[0].x, buf[0].y, buf[0].theta)
        for a, b in zip(buf, list(buf)[1:]):
            if a.utime <= utime <= b.utime:
                f = (utime - a.utime) / max(b.utime - a.utime, 1)
                th = a.theta + f * math.remainder(b.theta - a.theta, 2 * math.pi)
                return Pose2D(utime, a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), math.remainder(th, 2 * math.pi))
        last = buf[-1]
        return Pose2D(utime, last.x, last.y, last.theta)


@dataclass(frozen=True)
class SlamParams:
    """The parameters a mission gives the SLAM plugin (`mcl_slam`), by the names it gives them;
    the defaults are the models' own (`ActionModelParams`, `SensorModelParams`, `MapperParams`)
    or written here, and `Slam` and the missions' specs read them from here.

    mode: `full` | `localization` | `mapping`; particles: the filter's count; k1 [rad^2/rad],
    k2 [m^2/m]: the action model's noise; beam_stride, sigma_hit [m]: the sensor model's;
    hit_odds, miss_odds, max_range [m]: the mapper's; global_start: particles over all the
    map's free space (unknown start, localization).
    """

    mode: str = "full"
    particles: int = 1000
    k1: float = ActionModelParams.k1
    k2: float = ActionModelParams.k2
    beam_stride: int = SensorModelParams.beam_stride
    hit_odds: int = MapperParams.hit_odds
    miss_odds: int = MapperParams.miss_odds
    max_range: float = MapperParams.max_range
    global_start: bool = False
    sigma_hit: float = SensorModelParams.sigma_hit


class Slam:
    """Particle-filter SLAM on an int8 log-odds grid (see the module docstring).

    Parameters (units): mode (`full` | `localization` | `mapping`); grid: the map to build on or
    localize in (default: the course's 20 m x 20 m at 0.025 m); particles; rng (numpy
    Generator: every random draw); hit_odds, miss_odds, map_range [m] (mapper, course 3 / 2 /
    5 m); k1, k2 (action model, report defaults); beam_stride, sigma_hit [m] (sensor model);
    min_range [m]: shorter returns are ignored by the sensor model and the mapper (default 0.15,
    the RPLidar's minimum);
    init_std (x [m], y [m], theta [rad]) of the particles around the start pose; global_start:
    spread the particles over the map's free space instead (unknown start, localization only).
    """

    def __init__(self, mode: str = SlamParams.mode, grid: OccupancyGrid | None = None,
                 particles: int = SlamParams.particles, *, rng: np.random.Generator,
                 hit_odds: int = SlamParams.hit_odds, miss_odds: int = SlamParams.miss_odds,
                 map_range: float = SlamParams.max_range, k1: float | None = None, k2: float | None = None,
                 beam_stride: int = SlamParams.beam_stride, sigma_hit: float = SlamParams.sigma_hit,
                 init_std=(0.01, 0.01, 0.01), global_start: bool = SlamParams.global_start,
                 refresh_versions: int = SensorModelParams.refresh_versions, min_range: float = MIN_RANGE):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if mode == "localization" and grid is None:
            raise ValueError("localization mode needs a map (grid)")
        self.mode = mode
        self.grid = grid if grid is not None else OccupancyGrid()
        self.mapper = Mapper(self.grid, hit_odds=hit_odds, miss_odds=miss_odds, max_range=map_range,
                             min_range=min_range) if mode != "localization" else None
        self.filter = None
        if mode != "mapping":
            action = ActionModel() if k1 is None and k2 is None else ActionModel(
                **{k: v for k, v in (("k1", k1), ("k2", k2)) if v is not None})  # type: ignore[arg-type]  # k1 and k2 only
            sensor = SensorModel(beam_stride=beam_stride, sigma_hit=sigma_hit, refresh_versions=refresh_versions,
                                 min_range=min_range)
            # On a map still being built, beams ending in unexplored space look like a poor fit:
            # recovery by random injection would keep scattering particles, so full SLAM runs
            # without it; localization on a finished map keeps it (kidnapped-robot recovery).
            self.filter = ParticleFilter(particles, rng=rng, action_model=action, sensor_model=sensor,
                                         augmented=(mode == "localization"))
        self.init_std = tuple(init_std)
        self.global_start = global_start
        self.history = OdometryHistory()
        self._pose: Pose2D | None = None        # posterior at the last scan (map frame)
        self._odom_at_pose: Pose2D | None = None
        self.scans = 0

    @classmethod
    def from_params(cls, params: SlamParams, *, rng: np.random.Generator, grid: OccupancyGrid | None = None) -> "Slam":
        """The SLAM a mission's `mcl_slam` plugin declares: `params`, on `grid` when given."""
        return cls(params.mode, grid=grid, particles=params.particles, rng=rng, k1=params.k1, k2=params.k2,
                   beam_stride=params.beam_stride, sigma_hit=params.sigma_hit, hit_odds=params.hit_odds,
                   miss_odds=params.miss_odds, map_range=params.max_range, global_start=params.global_start)

    def freeze(self) -> None:
        """Stop mapping: from now on, localize on the map as it is (mode `localization`). The
        particles go on from where they are; a map given or built so far is kept unchanged.
        Mapping mode (no particle filter) cannot be frozen: ValueError."""
        if self.filter is None:
            raise ValueError("a mapping-mode Slam has no particle filter to localize with")
        self.mode = "localization"
        self.mapper = None

    # --- feeding ----------------------------------------------------------------------------
    def start(self, pose: Pose2D | tuple, odometry: Pose2D) -> None:
        """Begin at map-frame `pose` (ignored with global_start) with the odometry now."""
        x, y, t = (pose.x, pose.y, pose.theta) if isinstance(pose, Pose2D) else pose
        self.history.add(odometry)
        if self.filter is not None:
            self.filter.set_map(self.grid.cells, self.grid.origin, self.grid.resolution, self.grid.version)
            if self.global_start:
                self.filter.initialize_global(odometry=odometry)
            else:
                self.filter.initialize((x, y, t), self.init_std, odometry=odometry)
        self._pose = Pose2D(odometry.utime, x, y, t)
        self._odom_at_pose = odometry

    def add_odometry(self, odometry: Pose2D) -> None:
        """Note an odometry pose (every control period), for the scans' start and end times."""
        self.history.add(odometry)

    def update(self, scan: LidarScan, given_pose: Pose2D | None = None) -> Pose2D:
        """Process one scan; returns the map-frame pose at the scan's end (`scan_end`).
        `given_pose` (the pose at the scan's end) is required in mapping mode and ignored
        otherwise."""
        end_utime = scan_end(scan)
        if end_utime != scan.utime:
            scan = LidarScan(end_utime, scan.ranges, scan.thetas, scan.times, scan.intensities)
        odom_end = self.history.at(scan.utime)
        if odom_end is None:
            raise RuntimeError("Slam.update before any odometry: call start() first")
        if self.mode == "mapping":
            if given_pose is None:
                raise ValueError("mapping mode needs the pose of each scan (given_pose)")
            end = (given_pose.x, given_pose.y, given_pose.theta)
        else:
            if self.mode == "full":
                self.filter.set_map(self.grid.cells, self.grid.origin, self.grid.resolution, self.grid.version)  # type: ignore[union-attr]  # made in every mode but mapping
            p = self.filter.update(odom_end, scan)  # type: ignore[union-attr]  # made in every mode but mapping
            end = (p.x, p.y, p.theta)
        pose = Pose2D(scan.utime, *end)
        if self.mapper is not None:
            self.mapper.update(scan, *self._ray_span(scan, pose, odom_end))
        self._pose, self._odom_at_pose = pose, odom_end
        self.scans += 1
        return pose

    def _ray_span(self, scan: LidarScan, pose: Pose2D, odom_end: Pose2D) -> tuple[Pose2D, Pose2D]:
        """Map-frame poses at the first and the last ray of `scan`, from the posterior `pose` at
        `scan.utime` moved by the odometry. Real drivers stamp rays slightly after the scan's
        utime (2017-2023 botlab logs: 0.3-2 ms) or at the revolution's start (2015), so the
        span is taken from the rays' own times, whichever side of utime they fall."""
        times = scan.times
        if not len(times):
            return pose, pose

        def at(utime: int) -> Pose2D:
            if utime == pose.utime:
                return pose
            moved = compose(pose, relative(odom_end, self.history.at(utime)))  # type: ignore[arg-type]  # the scan's times are in the history
            return Pose2D(utime, *moved)

        first, last = int(np.min(times)), int(np.max(times))
        return at(min(first, pose.utime)), at(max(last, pose.utime))

    # --- results ----------------------------------------------------------------------------
    def pose_at(self, odometry_now: Pose2D) -> Pose2D:
        """The map-frame pose now: the last posterior moved by the odometry since."""
        if self._pose is None:
            return odometry_now
        x, y, t = compose(self._pose, relative(self._odom_at_pose, odometry_now))  # type: ignore[arg-type]  # set with _pose
        return Pose2D(odometry_now.utime, x, y, t)

    @property
    def pose(self) -> Pose2D | None:
        return self._pose

    @property
    def particles(self) -> np.ndarray | None:
        return None if self.filter is None else self.filter.particles

    @property
    def covariance(self) -> np.ndarray | None:
        return None if self.filter is None else self.filter.covariance

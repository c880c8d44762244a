"""RPLidar A1 model: a spinning range finder whose rays are taken one after another.

The head spins at about 6.8 Hz and samples at a fixed rate (2000 samples/s gives ~290-300 rays
per revolution, as in the course logs). Each ray is cast from the robot pose *at its own sample
time*, so a scan taken while the robot moves or turns is skewed exactly like a real one.
A revolution is published when it completes, in the driver's layout
(shared/reference/botlab_data_formats.md, section f):

* `thetas` counter-clockwise in the robot frame (the mount's yaw included), increasing, in
  [0, 2 pi);
* `ranges` [m] quantised like the driver (dist_mm_q2 / 4000), 0 for no return (out of
  0.15-12 m, or a dropout);
* `times` [us] of each ray (in array order unless the mount has a yaw: then the revolution's
  start is where its angle is); `utime` the end of the scan (when the driver read it);
* `intensities` the sample quality (0 for no return).

The spin direction is counter-clockwise so that `times` are the true sample times (the real A1
spins clockwise and its driver stamps rays evenly in array order; see docs/sim2d.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .raycast import cast_rays

#: The driver reports range as distance in quarter-millimetres: dist_mm_q2 / 4000 metres.
RANGE_QUANTUM = 0.00025


@dataclass(frozen=True)
class LidarParams:
    """RPLidar A1 settings. Units in the comments."""

    spin_rate: float = 6.8          # revolutions per second [Hz]
    spin_jitter: float = 0.02       # relative std of the spin rate, drawn per revolution
    sample_rate: float = 2000.0     # rays per second [Hz]
    min_range: float = 0.15         # [m]
    max_range: float = 12.0         # [m]
    range_noise: float = 0.005      # constant part of the range std [m]
    range_noise_frac: float = 0.005 # part of the range std proportional to the range
    dropout: float = 0.02           # probability that a ray returns nothing
    mount_x: float = 0.0            # sensor position forward of the robot centre [m] (the rays
    mount_y: float = 0.0            # start there; hal: RobotInfo.lidar_offset) [m]
    mount_yaw: float = 0.0          # sensor zero angle relative to the robot's x axis [rad]
    quality: int = 47               # intensity reported for a good return

    def validate(self) -> "LidarParams":
        if not 0 < self.spin_rate <= 20:
            raise ConfigError(f"lidar.spin_rate must be in (0, 20] Hz, got {self.spin_rate}")
        if not self.sample_rate > 2 * self.spin_rate:
            raise ConfigError(f"lidar.sample_rate must exceed twice the spin rate, got {self.sample_rate}")
        if not 0 <= self.min_range < self.max_range:
            raise ConfigError(f"lidar needs 0 <= min_range < max_range, got {self.min_range}, {self.max_range}")
        if not 0 <= self.dropout < 1:
            raise ConfigError(f"lidar.dropout must be in [0, 1), got {self.dropout}")
        if self.range_noise < 0 or self.range_noise_frac < 0 or self.spin_jitter < 0:
            raise ConfigError("lidar noise parameters must be >= 0")
        return self


@dataclass(frozen=True)
class RawScan:
    """One revolution: arrays of equal length (see the module docstring for units)."""

    utime: int
    ranges: np.ndarray
    thetas: np.ndarray
    times: np.ndarray
    intensities: np.ndarray


class Lidar:
    """Keeps the head's phase and the robot's recent poses; emits a RawScan per revolution.

    The simulator calls `record(t, x, y, theta)` after every physics step (cheap), and
    `advance(t, edges)` once per control period, which returns the scans completed by time t.
    Casting is done per revolution in one vectorized batch, with each ray's pose interpolated
    from the recorded ones.
    """

    def __init__(self, params: LidarParams, rng: np.random.Generator, t0: float = 0.0):
        self.params = params.validate()
        self.rng = rng
        self._hist_t: list[float] = []
        self._hist_pose: list[tuple[float, float, float]] = []
        self._rev_start = t0                 # time the current revolution began [s]
        self._rev_period = self._draw_period()
        self._next_sample = t0               # time of the next ray [s]

    def _draw_period(self) -> float:
        rate = self.params.spin_rate * (1.0 + self.params.spin_jitter * self.rng.standard_normal())
        return 1.0 / max(rate, 0.1 * self.params.spin_rate)

    def record(self, t: float, x: float, y: float, theta: float) -> None:
        """Note the robot's true pose at time t [s] (theta unwrapped by the caller is not needed)."""
        if self._hist_pose:
            prev = self._hist_pose[-1][2]
            theta = prev + math.remainder(theta - prev, 2.0 * math.pi)   # keep theta continuous
        self._hist_t.append(t)
        self._hist_pose.append((x, y, theta))

    def advance(self, t: float, edges_fn) -> list[RawScan]:
        """Complete every revolution that ended by time t; `edges_fn()` gives the (N, 4) edges."""
        scans = []
        while self._rev_start + self._rev_period <= t:
            end = self._rev_start + self._rev_period
            scans.append(self._scan(self._rev_start, end, edges_fn()))
            self._rev_start = end
            self._rev_period = self._draw_period()
        self._trim(self._rev_start)
        return scans

    def _trim(self, before: float) -> None:
        # Keep one recorded pose at or before the revolution start for interpolation.
        k = 0
        while k + 1 < len(self._hist_t) and self._hist_t[k + 1] <= before:
            k += 1
        if k:
            del self._hist_t[:k]
            del self._hist_pose[:k]

    def _scan(self, start: float, end: float, edges: np.ndarray) -> RawScan:
        p = self.params
        dt = 1.0 / p.sample_rate
        first = self._next_sample
        count = max(int(math.floor((end - first) / dt)) + 1, 0) if first < end else 0
        times = first + dt * np.arange(count)
        times = times[times < end]
        self._next_sample = float(times[-1] + dt) if len(times) else first
        phase = (times - start) / (end - start) * 2.0 * math.pi          # head angle, robot frame
        ht = np.asarray(self._hist_t)
        hp = np.asarray(self._hist_pose)
        x = np.interp(times, ht, hp[:, 0])
        y = np.interp(times, ht, hp[:, 1])
        th = np.interp(times, ht, hp[:, 2])
        c, s = np.cos(th), np.sin(th)
        origins = np.column_stack([x + c * p.mount_x - s * p.mount_y, y + s * p.mount_x + c * p.mount_y])
        true = cast_rays(origins, th + p.mount_yaw + phase, edges, max_range=p.max_range)
        sigma = p.range_noise + p.range_noise_frac * np.where(np.isfinite(true), true, 0.0)
        noisy = true + sigma * self.rng.standard_normal(len(true))
        drop = self.rng.random(len(true)) < p.dropout
        valid = np.isfinite(noisy) & (noisy >= p.min_range) & (noisy <= p.max_range) & ~drop
        ranges = np.where(valid, np.round(np.where(valid, noisy, 0.0) / RANGE_QUANTUM) * RANGE_QUANTUM, 0.0)
        utimes = np.round(times * 1e6).astype(np.int64)
        # Robot-frame angles (the mount's yaw included), increasing as the driver publishes them:
        # with a yaw the revolution's first rays are not the smallest angles, so sort.
        thetas = np.mod(p.mount_yaw + phase, 2.0 * math.pi).astype(np.float32)
        order = np.argsort(thetas, kind="stable") if p.mount_yaw else slice(None)
        return RawScan(
            utime=int(round(end * 1e6)),
            ranges=ranges.astype(np.float32)[order],
            thetas=thetas[order],
            times=utimes[order],
            intensities=np.where(valid, float(p.quality), 0.0).astype(np.float32)[order],
        )

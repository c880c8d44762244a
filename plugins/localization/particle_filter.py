"""Monte Carlo Localization: the particle filter of the course report (II-B-2-c, Algorithms 1, 3).

Each `update(odometry, scan)`:

1. action: the odometry delta since the last update becomes the action u = (rot1, trans, rot2)
   (`ActionModel`); if the robot has not moved (below min_dist and min_theta) nothing happens,
   as in the course, and the delta keeps accumulating until it has;
2. every particle moves by a noisy sample of u;
3. sensor: each particle's weight is multiplied by the likelihood of the scan (`SensorModel`),
   in the log domain, then normalized with the log-sum-exp trick;
4. the posterior pose is the weighted mean (circular mean for theta) with its 3x3 covariance;
5. augmented MCL (Probabilistic Robotics table 8.3, the course's `SamplingAugmentation` with
   slow_rate 0.5, fast_rate 0.9): w_slow += slow_rate (w_avg - w_slow), w_fast likewise, and a
   fraction max(0, 1 - w_fast / w_slow) of the particles is replaced by poses drawn uniformly
   over the map's free space at the next resampling, so a kidnapped or wrongly initialised
   robot recovers. w_avg is the prior-weighted mean likelihood *per beam* (the geometric mean
   over the beams), so it does not underflow and does not depend on the number of beams.
   With these fast rates only a sudden drop injects; a filter that locked onto a wrong pose
   keeps a steady (lower) w_avg, so the course's second rule is applied too: when the scan
   quality at the posterior (`SensorModel.scan_quality`, the mean over beams of
   exp(-d^2 / 2 sigma_hit^2): about 0.99 when tracking in sim, 0.78-0.86 locked onto a wrong
   pose) is below `quality_threshold` (0.9), `reinvigoration_fraction` (course 10 %) of the
   particles are redrawn over free space;
6. resampling by low-variance sampling when the effective sample size drops below
   `resample_threshold` x N (or when particles are injected); weights become uniform.

Particles are an (N, 3) float64 array of x [m], y [m], theta [rad] in (-pi, pi], map frame;
weights an (N,) float64 array summing to 1. Randomness comes only from the injected
`numpy.random.Generator`, so a run is reproducible for a seed.
"""

from __future__ import annotations

import math

import numpy as np

from botlab.hal.messages import LidarScan, Pose2D

from .action_model import ActionModel, OdometryAction, _xyt, wrap_angles
from .sensor_model import Beams, SensorModel

TWO_PI = 2.0 * math.pi


def effective_sample_size(weights: np.ndarray) -> float:
    """1 / sum(w^2) of normalized weights: N for uniform weights, 1 for a single survivor."""
    w = np.asarray(weights, dtype=np.float64)
    return float(1.0 / np.dot(w, w))


def normalize_log_weights(log_weights: np.ndarray, out: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Normalized weights from log-weights by the log-sum-exp trick; also returns
    log(sum(exp(log_weights))). All -inf (or NaN) gives uniform weights and -inf."""
    lw = np.asarray(log_weights, dtype=np.float64)
    if out is None:
        out = np.empty_like(lw)
    m = float(np.max(lw)) if lw.size else -math.inf
    if not math.isfinite(m):
        out[:] = 1.0 / max(lw.size, 1)
        return out, -math.inf
    np.subtract(lw, m, out=out)
    np.exp(out, out=out)
    total = float(out.sum())
    out /= total
    return out, m + math.log(total)


def low_variance_resample(weights: np.ndarray, rng: np.random.Generator, count: int | None = None) -> np.ndarray:
    """Indices of `count` (default N) particles drawn by low-variance (systematic) sampling,
    report Algorithm 3: one uniform r in [0, 1/M), then the points r + m/M. Sorted ascending."""
    w = np.asarray(weights, dtype=np.float64)
    m = w.size if count is None else int(count)
    c = np.cumsum(w)
    c /= c[-1]
    u = (rng.random() + np.arange(m)) / m
    idx = np.searchsorted(c, u, side="left")
    np.minimum(idx, w.size - 1, out=idx)
    return idx


def weighted_pose(particles: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean (x [m], y [m], circular mean theta [rad]) and 3x3 covariance of a particle
    set; the theta deviations are wrapped around the mean."""
    w = weights
    x = float(np.dot(w, particles[:, 0]))
    y = float(np.dot(w, particles[:, 1]))
    th = particles[:, 2].astype(np.float32)
    ct = float(np.dot(w, np.cos(th)))
    st = float(np.dot(w, np.sin(th)))
    t = math.atan2(st, ct)
    d = np.empty_like(particles)
    d[:, 0] = particles[:, 0] - x
    d[:, 1] = particles[:, 1] - y
    d[:, 2] = particles[:, 2] - t
    wrap_angles(d[:, 2])
    cov = (d * w[:, None]).T @ d
    return np.array([x, y, t]), cov


class ParticleFilter:
    """Monte Carlo Localization (see the module docstring).

    num_particles: N;
    rng: the numpy Generator every random draw comes from;
    action_model, sensor_model: the models (defaults: the course's parameters);
    resample_threshold: resample when ESS < this x N (0.5);
    augmented: inject random particles by the w_slow / w_fast rule; slow_rate, fast_rate its
      rates (course 0.5, 0.9); min_random_fraction: inject only when the fraction reaches this
      (0.02), max_random_fraction: never replace more than this fraction in one update (0.5);
    quality_threshold, reinvigoration_fraction: redraw this fraction when the scan quality
      is below the threshold (0 disables; see the module docstring);
    free_threshold: cells with log-odds < this are free space for `initialize_global` and
      random injection (0: known free cells only).
    """

    def __init__(self, num_particles: int = 1000, *, rng: np.random.Generator,
                 action_model: ActionModel | None = None, sensor_model: SensorModel | None = None,
                 resample_threshold: float = 0.5, augmented: bool = True, slow_rate: float = 0.5,
                 fast_rate: float = 0.9, min_random_fraction: float = 0.02, max_random_fraction: float = 0.5,
                 quality_threshold: float = 0.9, reinvigoration_fraction: float = 0.1, free_threshold: int = 0):
        if not (isinstance(num_particles, (int, np.integer)) and num_particles >= 1):
            raise ValueError(f"num_particles must be an integer >= 1, got {num_particles!r}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if not 0.0 <= resample_threshold <= 1.0:
            raise ValueError(f"resample_threshold must be in [0, 1], got {resample_threshold!r}")
        if not (0.0 < slow_rate <= 1.0 and 0.0 < fast_rate <= 1.0):
            raise ValueError(f"slow_rate and fast_rate must be in (0, 1], got {slow_rate!r}, {fast_rate!r}")
        if not 0.0 <= min_random_fraction <= max_random_fraction <= 1.0:
            raise ValueError("need 0 <= min_random_fraction <= max_random_fraction <= 1")
        if not (0.0 <= quality_threshold <= 1.0 and 0.0 <= reinvigoration_fraction <= 1.0):
            raise ValueError("quality_threshold and reinvigoration_fraction must be in [0, 1]")
        self.num_particles = int(num_particles)
        self.rng = rng
        self.action_model = action_model if action_model is not None else ActionModel()
        self.sensor_model = sensor_model if sensor_model is not None else SensorModel()
        self.resample_threshold = float(resample_threshold)
        self.augmented = bool(augmented)
        self.slow_rate = float(slow_rate)
        self.fast_rate = float(fast_rate)
        self.min_random_fraction = float(min_random_fraction)
        self.max_random_fraction = float(max_random_fraction)
        self.quality_threshold = float(quality_threshold)
        self.reinvigoration_fraction = float(reinvigoration_fraction)
        self.free_threshold = int(free_threshold)
        n = self.num_particles
        self._p = np.zeros((n, 3), dtype=np.float64)
        self._p_spare = np.empty((n, 3), dtype=np.float64)     # resampling target, swapped in
        self._w = np.full(n, 1.0 / n)
        self._loglik = np.empty(n, dtype=np.float64)
        self._logw = np.empty(n, dtype=np.float64)
        self._mean = np.zeros(3)
        self._cov = np.zeros((3, 3))
        self._odom: tuple[int, float, float, float] | None = None   # reference odometry (utime, x, y, theta)
        self._utime = 0
        self._first = True                      # next update weighs even without motion
        self._initialized = False
        self._free: np.ndarray | None = None    # flat indices of free cells
        self._free_geom: tuple = None  # type: ignore[assignment]  # (shape, origin, resolution): set_map() sets it before any use
        self.w_slow = 0.0
        self.w_fast = 0.0
        self.random_fraction = 0.0
        #: Diagnostics of the last update: beams used, ESS, resampled, injected, per-beam w_avg.
        self.stats: dict = {}

    # --- map --------------------------------------------------------------------------------
    def set_map(self, cells: np.ndarray, origin, resolution: float, version: int | None = None) -> bool:
        """Give (or refresh) the map: int8 log-odds (H, W), origin (x, y) [m], resolution [m],
        optional integer version. The likelihood field and the free space are recomputed only
        when the sensor model's `refresh_versions` rule says so; returns True when they were."""
        cells = np.asarray(cells)
        if not self.sensor_model.set_map(cells, origin, resolution, version):
            return False
        self._free = np.flatnonzero(cells.astype(np.int16).ravel() < self.free_threshold)
        self._free_geom = (cells.shape, (float(origin[0]), float(origin[1])), float(resolution))
        return True

    def _require_map(self):
        if self.sensor_model.field is None:
            raise RuntimeError("the particle filter has no map yet: call set_map first")

    def _sample_free(self, count: int, mask_flat: np.ndarray | None = None) -> np.ndarray:
        """`count` poses uniform over free cells (within each cell and in heading)."""
        free = self._free if mask_flat is None else mask_flat
        (h, w), (ox, oy), res = self._free_geom
        if free is None or len(free) == 0:
            raise RuntimeError("the map has no free cells to draw particles from")
        pick = free[self.rng.integers(0, len(free), size=count)]
        rows, cols = np.divmod(pick, w)
        out = np.empty((count, 3))
        jitter = self.rng.random((count, 3))
        out[:, 0] = ox + (cols + jitter[:, 0]) * res
        out[:, 1] = oy + (rows + jitter[:, 1]) * res
        out[:, 2] = math.pi - jitter[:, 2] * TWO_PI          # (-pi, pi]
        return out

    # --- initialisation ---------------------------------------------------------------------
    def initialize(self, pose, std=(0.0, 0.0, 0.0), odometry=None) -> None:
        """All particles around `pose` (Pose2D or (x [m], y [m], theta [rad])) with Gaussian
        spread `std` (x [m], y [m], theta [rad]); uniform weights. `odometry` (optional) is the
        odometry pose at this moment; otherwise the next update's odometry becomes the reference."""
        x, y, t = _xyt(pose)
        n = self.num_particles
        sx, sy, st = (float(v) for v in std)
        p = self._p
        p[:, 0] = x
        p[:, 1] = y
        p[:, 2] = t
        if sx > 0 or sy > 0 or st > 0:
            p += self.rng.standard_normal((n, 3)) * np.array([sx, sy, st])
        wrap_angles(p[:, 2])
        self._reset_weights(odometry)

    def initialize_global(self, free_mask: np.ndarray | None = None, odometry=None) -> None:
        """All particles uniform over free space (unknown start): over the cells where
        `free_mask` (bool, the map's (H, W)) is True, or the map's free cells (log-odds <
        free_threshold) by default; headings uniform. Needs the map (`set_map`) first."""
        self._require_map()
        mask_flat = None
        if free_mask is not None:
            free_mask = np.asarray(free_mask, dtype=bool)
            if free_mask.shape != tuple(self._free_geom[0]):
                raise ValueError(f"free_mask must have the map's shape {self._free_geom[0]}, got {free_mask.shape}")
            mask_flat = np.flatnonzero(free_mask.ravel())
        self._p[:] = self._sample_free(self.num_particles, mask_flat)
        self._reset_weights(odometry)

    def _reset_weights(self, odometry) -> None:
        self._initialized = True
        self._w[:] = 1.0 / self.num_particles
        self._mean, self._cov = weighted_pose(self._p, self._w)
        self._first = True
        self.w_slow = self.w_fast = 0.0
        self.random_fraction = 0.0
        if odometry is not None:
            self.reset_odometry(odometry)
            self._utime = int(getattr(odometry, "utime", 0))
        else:
            self._odom = None

    def reset_odometry(self, odometry) -> None:
        """Take `odometry` (Pose2D, or (x, y, theta) with utime 0) as the reference the next
        motion is measured from, without moving the particles (e.g. after the firmware's
        odometry was reset)."""
        x, y, t = _xyt(odometry)
        self._odom = (int(getattr(odometry, "utime", 0)), x, y, t)

    # --- the filter -------------------------------------------------------------------------
    def _motion(self, odometry) -> tuple[OdometryAction, tuple]:
        x, y, t = _xyt(odometry)
        utime = int(getattr(odometry, "utime", 0))
        u0, x0, y0, t0 = self._odom  # type: ignore[misc]  # callers return early when it is None
        action = self.action_model.action((x0, y0, t0), (x, y, t))
        # The previous odometry pose in the current robot frame (for deskewing the scan).
        c, s = math.cos(t), math.sin(t)
        dx, dy = x0 - x, y0 - y
        rel = (u0, utime, c * dx + s * dy, -s * dx + c * dy, math.remainder(t0 - t, TWO_PI))
        return action, rel

    def predict(self, odometry) -> bool:
        """Action-only update (the course's --action-only mode): move the particles by the
        odometry delta since the reference. Returns whether the robot had moved."""
        if not self._initialized:
            raise RuntimeError("initialize the particle filter (initialize or initialize_global) before predict")
        if self._odom is None:
            self.reset_odometry(odometry)
            return False
        action, _ = self._motion(odometry)
        if not action.moved:
            return False
        self.action_model.apply(self._p, action, self.rng)
        self.reset_odometry(odometry)
        self._utime = int(getattr(odometry, "utime", 0))
        self._mean, self._cov = weighted_pose(self._p, self._w)
        return True

    def update(self, odometry, scan: LidarScan, force: bool = False) -> Pose2D:
        """One MCL step from the odometry pose (Pose2D, odometry frame) and the lidar scan
        taken up to it. Skipped (pose unchanged) when the robot has not moved, unless `force`
        or this is the first update after an initialisation. Returns the posterior pose."""
        self._require_map()
        if not self._initialized:
            raise RuntimeError("initialize the particle filter (initialize or initialize_global) before update")
        utime = int(getattr(odometry, "utime", 0))
        if self._odom is None:
            self.reset_odometry(odometry)
        action, rel = self._motion(odometry)
        if not (action.moved or force or self._first):
            self.stats = {"moved": False}
            return self.pose
        self._first = False
        if action.moved:
            self.action_model.apply(self._p, action, self.rng)
            self.reset_odometry(odometry)      # otherwise a small motion keeps accumulating
        self._utime = utime
        beams = self.sensor_model.beams(scan, rel if action.moved else None)
        self.weigh(beams)
        return self.pose

    def weigh(self, beams: Beams) -> None:
        """Sensor update with prepared beams, then the posterior, augmented MCL and resampling."""
        sm = self.sensor_model
        loglik = sm.log_likelihood(self._p, beams, out=self._loglik)
        lw = self._logw
        with np.errstate(divide="ignore"):
            np.log(self._w, out=lw)
        lw += loglik
        _, log_total = normalize_log_weights(lw, out=self._w)     # log sum_i w_prev_i L_i
        self._mean, self._cov = weighted_pose(self._p, self._w)
        ess = effective_sample_size(self._w)
        nb = max(beams.count, 1)
        w_avg = math.exp(log_total / nb) if math.isfinite(log_total) else 0.0
        frac = 0.0
        quality = sm.scan_quality(self._mean, beams)
        if self.augmented and beams.count > 0:
            if self.w_slow == 0.0 and self.w_fast == 0.0:
                self.w_slow = self.w_fast = w_avg
            else:
                self.w_slow += self.slow_rate * (w_avg - self.w_slow)
                self.w_fast += self.fast_rate * (w_avg - self.w_fast)
            if self.w_slow > 0.0:
                frac = max(0.0, 1.0 - self.w_fast / self.w_slow)
            if frac < self.min_random_fraction:
                frac = 0.0
            if quality < self.quality_threshold:
                frac = max(frac, self.reinvigoration_fraction)
            frac = min(frac, self.max_random_fraction)
        self.random_fraction = frac
        resampled = ess < self.resample_threshold * self.num_particles or frac > 0.0
        injected = 0
        if resampled:
            idx = low_variance_resample(self._w, self.rng)
            np.take(self._p, idx, axis=0, out=self._p_spare)
            self._p, self._p_spare = self._p_spare, self._p
            if frac > 0.0 and self._free is not None and len(self._free):
                replace = np.flatnonzero(self.rng.random(self.num_particles) < frac)
                injected = int(replace.size)
                if injected:
                    self._p[replace] = self._sample_free(injected)
            self._w[:] = 1.0 / self.num_particles
        self.stats = {"moved": True, "beams": beams.count, "ess": ess, "resampled": resampled,
                      "injected": injected, "quality": quality, "w_avg": w_avg, "w_slow": self.w_slow,
                      "w_fast": self.w_fast}

    # --- results ----------------------------------------------------------------------------
    @property
    def particles(self) -> np.ndarray:
        """(N, 3) float64 x [m], y [m], theta [rad] (read-only view; copy to keep)."""
        v = self._p.view()
        v.flags.writeable = False
        return v

    @property
    def weights(self) -> np.ndarray:
        """(N,) float64 normalized weights (read-only view; copy to keep)."""
        v = self._w.view()
        v.flags.writeable = False
        return v

    @property
    def pose(self) -> Pose2D:
        """The posterior: weighted mean x, y [m] and circular mean theta [rad], stamped with
        the utime of the odometry of the last update."""
        x, y, t = self._mean
        return Pose2D(self._utime, float(x), float(y), float(t))

    @property
    def covariance(self) -> np.ndarray:
        """3x3 covariance of (x [m], y [m], theta [rad]) of the posterior (a copy)."""
        return self._cov.copy()

    @property
    def ess(self) -> float:
        """Effective sample size of the current weights."""
        return effective_sample_size(self._w)

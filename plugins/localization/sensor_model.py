"""MCL sensor model: the likelihood field range-finder model (report II-B-2-b, Algorithm 2).

For each beam k with range z_k, the end point in the map frame of a particle (x, y, theta) is
looked up in a field precomputed from the map, and the particle's log-likelihood is the sum
over the beams of

    log( z_hit * N(dist; 0, sigma_hit) + z_rand / z_max )

where `dist` [m] is the distance from the end point to the nearest occupied cell
(exact Euclidean, `plugins.mapping.distance`), N the Gaussian density and
z_max = max_range. The report's course code finds the nearest cell by a breadth-first search
around each end point; here the field of log-likelihoods is computed once per map, on the
window around the occupied cells where it differs from the floor (`LikelihoodField`), and
recomputed only when the map's version has advanced by `refresh_versions` or its geometry
changed, so a beam costs one lookup (`interpolation="nearest"`) or a bilinear blend of four
(`"bilinear"`, the default). End points off the window score as "far from everything".

Beams: every `beam_stride`-th ray of the scan (1 = all), skipping rays with range 0 (no return),
below `min_range` or above `max_range`. The end points are computed once per scan in the robot
frame (sensor mounting offset included) and, with `deskew`, each ray is taken from the pose the
robot had at that ray's time, interpolated from the two odometry poses of the update (a scan
taken while moving is skewed, as on the real robot; the course's MovingLaserScan does the same).

The hot loop (particles x beams) is a numba kernel: float32 field and arithmetic, the cosine
and sine once per particle, no allocation; single-threaded, and it releases the GIL.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numba
import numpy as np

from botlab.plugins.mapping.distance import bounding_box, distance_to_zero

INTERPOLATIONS = ("nearest", "bilinear")


@dataclass(frozen=True)
class Beams:
    """The usable beams of one scan as end points in the robot frame at the update time.

    x, y: (B,) float32 end points [m], robot frame (x forward, y left) at the time of the
    current odometry pose; the rays' own motion removed when deskewing.
    """

    x: np.ndarray
    y: np.ndarray

    @property
    def count(self) -> int:
        return int(self.x.shape[0])


class LikelihoodField:
    """The per-map part of the sensor model: log-likelihood of a beam end point per cell.

    cells: (H, W) int8 log-odds (row = y, column = x), occupied where > occupied_threshold;
    origin: (x, y) [m] of the lower-left corner of cell (0, 0); resolution [m] per cell.

    The field is computed on a window of the map only: the occupied cells' bounding box grown
    by `reach` [m], the distance beyond which a beam's likelihood is the uniform floor to the
    last float32 bit (about 6.9 sigma_hit: 0.52 m for the course's 0.075 m). Outside it every
    value would be "far" anyway, so the result is the same as on the whole map, at a fraction
    of the cost and memory (a 3 m maze on the course's 800 x 800 grid: a 130 x 130 window, not
    the 10 MB bilinear table of the whole grid).

    `window` = (row0, col0, rows, cols): the window's place in the map; `window_origin` (x, y)
    [m] the lower-left corner of its cell (0, 0). `loglik` is the (rows + 2, cols + 2) float32
    field of the window, padded by one "far" cell on every side (map cell (r, c) is
    loglik[r - row0 + 1, c - col0 + 1]); `distance` the (rows, cols) float32 distance [m] to the
    nearest occupied cell (100 m when nothing is occupied). Beams ending outside the window
    score "far", as off the map.
    """

    #: Windows are aligned to this many cells, so a growing map moves them seldom.
    ALIGN = 16

    def __init__(self, cells: np.ndarray, origin, resolution: float, *, sigma_hit: float, z_hit: float,
                 z_rand: float, max_range: float, occupied_threshold: int = 0, unknown_uniform: bool = False,
                 version: int | None = None):
        cells = np.asarray(cells)
        if cells.ndim != 2 or cells.shape[0] < 1 or cells.shape[1] < 1:
            raise ValueError(f"map cells must be a non-empty (H, W) array, got shape {cells.shape}")
        if not resolution > 0:
            raise ValueError(f"map resolution must be > 0 m, got {resolution!r}")
        self.shape = (int(cells.shape[0]), int(cells.shape[1]))
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(resolution)
        self.version = version
        norm = z_hit / (math.sqrt(2.0 * math.pi) * sigma_hit)
        floor = z_rand / max_range
        far = np.float32(math.log(floor)) if floor > 0 else np.float32(-50.0)
        self.far = float(far)
        self.reach = field_reach(sigma_hit, norm, floor)
        occupied = cells.astype(np.int16) > occupied_threshold
        self.window = self._window(occupied, self.reach)
        r0, c0, h, w = self.window
        self.window_origin = (self.origin[0] + c0 * self.resolution, self.origin[1] + r0 * self.resolution)
        occupied = occupied[r0:r0 + h, c0:c0 + w]
        if occupied.any():
            # distance_to_zero: distance of every non-zero pixel to the nearest zero pixel.
            dist = distance_to_zero(np.where(occupied, 0, 255).astype(np.uint8))
            dist *= np.float32(self.resolution)
        else:
            dist = np.full((h, w), 100.0, dtype=np.float32)
        self.distance = dist
        ll = np.square(dist)
        ll *= np.float32(-0.5 / sigma_hit**2)
        np.exp(ll, out=ll)
        ll *= np.float32(norm)
        ll += np.float32(floor)
        np.log(ll, out=ll)
        if unknown_uniform:
            ll[cells[r0:r0 + h, c0:c0 + w] == 0] = far
        padded = np.full((h + 2, w + 2), far, dtype=np.float32)
        padded[1:-1, 1:-1] = ll
        self.loglik = padded
        # Bilinear layout: quad[r, c] = the four corners (r, c), (r, c+1), (r+1, c), (r+1, c+1)
        # of the padded field, so one bilinear lookup is one 16-byte load.
        self.quad = np.ascontiguousarray(np.stack(
            [padded[:-1, :-1], padded[:-1, 1:], padded[1:, :-1], padded[1:, 1:]], axis=-1))

    def _window(self, occupied: np.ndarray, reach: float) -> tuple[int, int, int, int]:
        """(row0, col0, rows, cols): the occupied cells' bounding box grown by `reach` [m] and
        aligned to `ALIGN` cells, clipped to the map; one cell when nothing is occupied."""
        if not math.isfinite(reach):
            return (0, 0, *self.shape) if occupied.any() else (0, 0, 1, 1)
        window = bounding_box(occupied, margin=int(math.ceil(reach / self.resolution)) + 1, align=self.ALIGN)
        return window if window is not None else (0, 0, 1, 1)

    def same_geometry(self, shape, origin, resolution: float) -> bool:
        """Whether a map of this shape, origin [m] and resolution [m] lies on the same grid."""
        return (tuple(shape) == self.shape and float(origin[0]) == self.origin[0]
                and float(origin[1]) == self.origin[1] and float(resolution) == self.resolution)

    def lookup(self, xy: np.ndarray, interpolation: str = "bilinear") -> np.ndarray:
        """Log-likelihood of beam end points (M, 2) [m] in the map frame; (M,) float64."""
        xy = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
        poses = np.zeros((len(xy), 3))
        poses[:, :2] = xy
        zero = np.zeros(1, np.float32)
        out = np.empty(len(xy))
        score_particles(self, poses, Beams(zero, zero), interpolation, out)
        return out


def field_reach(sigma_hit: float, norm: float, floor: float) -> float:
    """The distance [m] beyond which log(norm * N + floor) is log(floor) in float32: the
    Gaussian term below a quarter of float32's spacing at `floor` (inf when floor is 0)."""
    if floor <= 0:
        return math.inf
    tiny = floor * 2.0 ** -26
    return sigma_hit * math.sqrt(2.0 * math.log(max(norm / tiny, 1.0)))


def score_particles(field: LikelihoodField, particles: np.ndarray, beams: Beams, interpolation: str,
                    out: np.ndarray) -> np.ndarray:
    """Sum over `beams` of the field's log-likelihood for each particle ((N, 3) float64
    x [m], y [m], theta [rad]) into `out` ((N,) float64); returns `out`."""
    inv = 1.0 / field.resolution
    ox, oy = field.window_origin
    if beams.count == 0:
        out[:] = 0.0
        return out
    lx = beams.x * np.float32(inv)
    ly = beams.y * np.float32(inv)
    if interpolation == "nearest":
        _score_nearest(particles, lx, ly, field.loglik, ox, oy, inv, out)
    elif interpolation == "bilinear":
        _score_bilinear(particles, lx, ly, field.quad, ox, oy, inv, out)
    else:
        raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}")
    return out


@numba.njit(cache=True, fastmath=True, nogil=True)
def _score_nearest(particles, lx, ly, field, ox, oy, inv_res, out):  # pragma: no cover - compiled
    n = particles.shape[0]
    nb = lx.shape[0]
    h, w = field.shape
    xmax = np.float32(w - 1)
    ymax = np.float32(h - 1)
    zero = np.float32(0.0)
    for i in range(n):
        # Grid coordinates in the padded field: map cell c spans [c + 1, c + 2).
        gx = np.float32((particles[i, 0] - ox) * inv_res + 1.0)
        gy = np.float32((particles[i, 1] - oy) * inv_res + 1.0)
        th = particles[i, 2]
        c = np.float32(math.cos(th))
        s = np.float32(math.sin(th))
        acc = np.float32(0.0)
        for k in range(nb):
            fx = gx + c * lx[k] - s * ly[k]
            fy = gy + s * lx[k] + c * ly[k]
            fx = min(max(fx, zero), xmax)       # off the map: the padding ("far")
            fy = min(max(fy, zero), ymax)
            acc += field[int(fy), int(fx)]
        out[i] = acc


@numba.njit(cache=True, fastmath=True, nogil=True)
def _score_bilinear(particles, lx, ly, quad, ox, oy, inv_res, out):  # pragma: no cover - compiled
    n = particles.shape[0]
    nb = lx.shape[0]
    h = quad.shape[0]
    w = quad.shape[1]
    xmax = np.float32(w - 0.001)
    ymax = np.float32(h - 0.001)
    zero = np.float32(0.0)
    for i in range(n):
        # Coordinates relative to the padded field's cell centres: centre of map cell c at c + 1.
        gx = np.float32((particles[i, 0] - ox) * inv_res + 0.5)
        gy = np.float32((particles[i, 1] - oy) * inv_res + 0.5)
        th = particles[i, 2]
        c = np.float32(math.cos(th))
        s = np.float32(math.sin(th))
        acc = np.float32(0.0)
        for k in range(nb):
            fx = gx + c * lx[k] - s * ly[k]
            fy = gy + s * lx[k] + c * ly[k]
            fx = min(max(fx, zero), xmax)
            fy = min(max(fy, zero), ymax)
            ix = int(fx)
            iy = int(fy)
            ax = fx - np.float32(ix)
            ay = fy - np.float32(iy)
            q = quad[iy, ix]
            top = q[0] + ax * (q[1] - q[0])
            bot = q[2] + ax * (q[3] - q[2])
            acc += top + ay * (bot - top)
        out[i] = acc


@dataclass(frozen=True)
class SensorModelParams:
    """The sensor model's parameters (see `SensorModel`); their defaults are written here only,
    and `SensorModel`, the SLAM plugin and the missions' specs read them from here."""

    sigma_hit: float = 0.075                       # [m], the course's
    z_hit: float = 0.9
    z_rand: float = 0.1
    max_range: float = 12.0                        # [m]
    min_range: float = 0.0                         # [m]
    beam_stride: int = 1
    interpolation: str = "bilinear"
    occupied_threshold: int = 0
    unknown_uniform: bool = False
    refresh_versions: int = 5
    sensor_offset: tuple = (0.0, 0.0, 0.0)         # x [m], y [m], yaw [rad]
    deskew: bool = True


_P = SensorModelParams     # the defaults of the signature below


class SensorModel:
    """Likelihood field sensor model. Parameters (units; defaults `SensorModelParams`', and
    `SensorModel.from_params` takes one):

    sigma_hit [m]: std of the hit Gaussian (course 0.075);
    z_hit, z_rand: weights of the hit and uniform terms (the uniform density is z_rand / max_range);
    max_range [m]: rays longer than this are skipped (and z_max of the uniform term);
    min_range [m]: rays shorter than this are skipped (0 = none, only no-returns);
    beam_stride: use every beam_stride-th ray (1 = all; the course used 7);
    interpolation: "bilinear" (default) or "nearest" (about twice as fast);
    occupied_threshold: cells with log-odds > this are obstacles;
    unknown_uniform: score end points in unknown cells (log-odds 0) as "no information";
    refresh_versions: recompute the field when the map version advanced by at least this much
      (1 = on every change; a map without a version is recomputed on every `set_map`);
    sensor_offset: (x [m], y [m], yaw [rad]) of the lidar in the robot frame;
    deskew: take each ray from the robot pose at its own time (needs the scan's `times` and the
      odometry `utime`s on one clock).
    """

    def __init__(self, sigma_hit: float = _P.sigma_hit, z_hit: float = _P.z_hit, z_rand: float = _P.z_rand,
                 max_range: float = _P.max_range, min_range: float = _P.min_range, beam_stride: int = _P.beam_stride,
                 interpolation: str = _P.interpolation, occupied_threshold: int = _P.occupied_threshold,
                 unknown_uniform: bool = _P.unknown_uniform, refresh_versions: int = _P.refresh_versions,
                 sensor_offset=_P.sensor_offset, deskew: bool = _P.deskew):
        if not sigma_hit > 0:
            raise ValueError(f"sigma_hit must be > 0 m, got {sigma_hit!r}")
        if not (z_hit > 0 and z_rand >= 0):
            raise ValueError(f"need z_hit > 0 and z_rand >= 0, got {z_hit!r}, {z_rand!r}")
        if not (0 <= min_range < max_range):
            raise ValueError(f"need 0 <= min_range < max_range [m], got {min_range!r}, {max_range!r}")
        if not (isinstance(beam_stride, (int, np.integer)) and beam_stride >= 1):
            raise ValueError(f"beam_stride must be an integer >= 1, got {beam_stride!r}")
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}")
        if not (isinstance(refresh_versions, (int, np.integer)) and refresh_versions >= 1):
            raise ValueError(f"refresh_versions must be an integer >= 1, got {refresh_versions!r}")
        self.sigma_hit = float(sigma_hit)
        self.z_hit = float(z_hit)
        self.z_rand = float(z_rand)
        self.max_range = float(max_range)
        self.min_range = float(min_range)
        self.beam_stride = int(beam_stride)
        self.interpolation = interpolation
        self.occupied_threshold = int(occupied_threshold)
        self.unknown_uniform = bool(unknown_uniform)
        self.refresh_versions = int(refresh_versions)
        mx, my, myaw = sensor_offset
        self.sensor_offset = (float(mx), float(my), float(myaw))
        self.deskew = bool(deskew)
        self.field: LikelihoodField | None = None
        #: How many times the field was (re)computed.
        self.field_builds = 0

    @classmethod
    def from_params(cls, params: SensorModelParams) -> "SensorModel":
        """The model with these parameters."""
        return cls(**asdict(params))

    # --- the map ----------------------------------------------------------------------------
    def needs_refresh(self, shape, origin, resolution: float, version: int | None) -> bool:
        """Whether `set_map` with these arguments would recompute the field."""
        f = self.field
        if f is None or version is None or f.version is None:
            return True
        if not f.same_geometry(shape, origin, resolution):
            return True
        return version < f.version or version - f.version >= self.refresh_versions

    def set_map(self, cells: np.ndarray, origin, resolution: float, version: int | None = None) -> bool:
        """Give the map: int8 log-odds cells (H, W), origin (x, y) [m], resolution [m].
        Returns True when the field was recomputed (see `refresh_versions`)."""
        cells = np.asarray(cells)
        if not self.needs_refresh(cells.shape, origin, resolution, version):
            return False
        self.field = LikelihoodField(
            cells, origin, resolution, sigma_hit=self.sigma_hit, z_hit=self.z_hit, z_rand=self.z_rand,
            max_range=self.max_range, occupied_threshold=self.occupied_threshold,
            unknown_uniform=self.unknown_uniform, version=version)
        self.field_builds += 1
        return True

    # --- the scan ---------------------------------------------------------------------------
    def beams(self, scan, motion=None) -> Beams:
        """The usable beams of `scan` (a LidarScan or anything with ranges [m], thetas [rad],
        times [us]) as end points in the robot frame.

        motion: optional (t_prev [us], t_cur [us], dx [m], dy [m], dtheta [rad]): the odometry
        pose at t_prev expressed in the robot frame at t_cur; with `deskew`, each ray's origin
        is interpolated (linearly in time, extrapolated at most one interval) between the two.
        """
        ranges = np.asarray(scan.ranges, dtype=np.float32)
        thetas = np.asarray(scan.thetas, dtype=np.float32)
        stride = self.beam_stride
        if stride > 1:
            ranges = ranges[::stride]
            thetas = thetas[::stride]
        keep = (ranges > 0.0) & (ranges >= self.min_range) & (ranges <= self.max_range) & np.isfinite(ranges)
        r = ranges[keep]
        a = thetas[keep]
        mx, my, myaw = self.sensor_offset
        if myaw != 0.0:
            a = a + np.float32(myaw)
        ex = r * np.cos(a)
        ey = r * np.sin(a)
        if mx != 0.0 or my != 0.0:
            ex += np.float32(mx)
            ey += np.float32(my)
        if self.deskew and motion is not None and len(r):
            t_prev, t_cur, px, py, pth = motion
            span = float(t_cur) - float(t_prev)
            times = np.asarray(scan.times)
            if stride > 1:
                times = times[::stride]
            times = times[keep]
            if span > 0 and len(times) and (px != 0.0 or py != 0.0 or pth != 0.0):
                # Fraction of the way back to the previous pose: 0 at t_cur, 1 at t_prev.
                f = ((float(t_cur) - times.astype(np.float64)) / span).clip(-1.0, 2.0).astype(np.float32)
                rth = f * np.float32(pth)
                c, s = np.cos(rth), np.sin(rth)
                rx = f * np.float32(px)
                ry = f * np.float32(py)
                ex, ey = rx + c * ex - s * ey, ry + s * ex + c * ey
        return Beams(np.ascontiguousarray(ex, dtype=np.float32), np.ascontiguousarray(ey, dtype=np.float32))

    def scan_quality(self, pose, beams: Beams) -> float:
        """How well `beams` fit the map from `pose` (x [m], y [m], theta [rad]): the mean over
        the beams of exp(-d^2 / (2 sigma_hit^2)), d [m] the distance of the end point to the
        nearest obstacle; 1 = every beam on a wall, 0 = none near one (or no beams)."""
        f = self.field
        if f is None:
            raise RuntimeError("the sensor model has no map yet: call set_map first")
        if beams.count == 0:
            return 0.0
        x, y, t = (float(v) for v in pose)
        c, s = math.cos(t), math.sin(t)
        ex = x + c * beams.x - s * beams.y
        ey = y + s * beams.x + c * beams.y
        # Beams ending outside the field's window are farther than its reach from every
        # obstacle: their term (below 1e-9) is left out.
        col = np.floor((ex - f.window_origin[0]) / f.resolution).astype(np.int64)
        row = np.floor((ey - f.window_origin[1]) / f.resolution).astype(np.int64)
        h, w = f.distance.shape
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        d = f.distance[row[inside], col[inside]].astype(np.float64)
        return float(np.exp(-0.5 * (d / self.sigma_hit) ** 2).sum() / beams.count)

    def log_likelihood(self, particles: np.ndarray, beams: Beams, out: np.ndarray | None = None) -> np.ndarray:
        """Log-likelihood of `beams` for each particle ((N, 3) float64); (N,) float64."""
        if self.field is None:
            raise RuntimeError("the sensor model has no map yet: call set_map first")
        if out is None:
            out = np.empty(particles.shape[0], dtype=np.float64)
        return score_particles(self.field, particles, beams, self.interpolation, out)

"""Timing of the particle filter update, beside the course report's Table IV.

`benchmark_filter` builds a synthetic arena on the course's SLAM grid (800 x 800 cells of
0.025 m, origin (-10, -10) m, a 4 m x 3 m room with inner walls), casts a 300-beam scan in it,
and times full `ParticleFilter.update` calls (action model, sensor model, posterior, augmented
MCL, resampling) for each particle count, with all beams and with the course's ray stride 7.
The peer measured in the same run is a plain vectorized numpy version of the same sensor model.
"""

from __future__ import annotations

import math
import time

import numpy as np

from botlab.hal.messages import LidarScan, Pose2D

from .particle_filter import ParticleFilter
from .sensor_model import SensorModel

#: Report Table IV: update time [ms] of the course's C++ filter per particle count.
REPORT_TABLE_IV = {100: 11.7, 500: 72.3, 1000: 142.9}
#: The course sensor model's ray stride.
COURSE_STRIDE = 7


def synthetic_arena(resolution: float = 0.025, size: float = 20.0) -> tuple[np.ndarray, tuple[float, float], float]:
    """(cells (H, W) int8, origin (x, y) [m], resolution [m]): a walled 4 m x 3 m room with
    inner walls, in the middle of a `size` x `size` grid; free inside, unknown outside."""
    n = int(round(size / resolution))
    origin = (-size / 2.0, -size / 2.0)
    cells = np.zeros((n, n), dtype=np.int8)

    def idx(v, o):
        return int(math.floor((v - o) / resolution))

    x0, x1, y0, y1 = idx(-2.0, origin[0]), idx(2.0, origin[0]), idx(-1.5, origin[1]), idx(1.5, origin[1])
    cells[y0:y1 + 1, x0:x1 + 1] = -100
    cells[y0, x0:x1 + 1] = cells[y1, x0:x1 + 1] = 100
    cells[y0:y1 + 1, x0] = cells[y0:y1 + 1, x1] = 100
    for (ax, ay, bx, by) in ((-1.0, -1.5, -1.0, 0.5), (0.8, -0.5, 0.8, 1.5), (-0.2, -0.4, 0.8, -0.4),
                             (1.4, -1.0, 2.0, -1.0)):
        cx0, cx1 = sorted((idx(ax, origin[0]), idx(bx, origin[0])))
        cy0, cy1 = sorted((idx(ay, origin[1]), idx(by, origin[1])))
        cells[cy0:cy1 + 1, cx0:cx1 + 1] = 100
    return cells, origin, resolution


def cast_scan(cells: np.ndarray, origin, resolution: float, pose, beams: int = 300,
              max_range: float = 12.0, utime: int = 0) -> LidarScan:
    """A `beams`-ray scan from `pose` (x [m], y [m], theta [rad]) by marching each ray through
    the grid in half-cell steps to the first occupied cell (0 = no return); rays taken
    instantaneously (all `times` = utime)."""
    x, y, t = pose
    thetas = np.linspace(0.0, 2.0 * math.pi, beams, endpoint=False).astype(np.float32)
    steps = np.arange(1, int(max_range / (0.5 * resolution)) + 1) * (0.5 * resolution)
    px = x + np.cos(t + thetas.astype(np.float64))[:, None] * steps[None, :]
    py = y + np.sin(t + thetas.astype(np.float64))[:, None] * steps[None, :]
    col = np.floor((px - origin[0]) / resolution).astype(np.int64)
    row = np.floor((py - origin[1]) / resolution).astype(np.int64)
    h, w = cells.shape
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    hit = np.zeros_like(inside)
    hit[inside] = cells[row[inside], col[inside]] > 0
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
    ranges = np.where(first >= 0, steps[np.maximum(first, 0)], 0.0).astype(np.float32)
    times = np.full(beams, utime, dtype=np.int64)
    return LidarScan(utime, ranges, thetas, times, np.where(ranges > 0, 47.0, 0.0).astype(np.float32))


def log_likelihood_numpy(sensor_model: SensorModel, particles: np.ndarray, beams) -> np.ndarray:
    """The same nearest-cell likelihood as the compiled kernel, in plain vectorized numpy
    ((N, B) temporaries): the benchmark's peer and the tests' reference."""
    f = sensor_model.field
    c = np.cos(particles[:, 2:3])
    s = np.sin(particles[:, 2:3])
    ex = particles[:, 0:1] + c * beams.x[None, :] - s * beams.y[None, :]
    ey = particles[:, 1:2] + s * beams.x[None, :] + c * beams.y[None, :]
    h, w = f.loglik.shape  # type: ignore[union-attr]  # set_map() gave the sensor model its field
    col = np.clip(np.floor((ex - f.window_origin[0]) / f.resolution) + 1, 0, w - 1).astype(np.intp)  # type: ignore[union-attr]  # set_map() gave the sensor model its field
    row = np.clip(np.floor((ey - f.window_origin[1]) / f.resolution) + 1, 0, h - 1).astype(np.intp)  # type: ignore[union-attr]  # set_map() gave the sensor model its field
    return f.loglik[row, col].astype(np.float64).sum(axis=1)  # type: ignore[union-attr]  # set_map() gave the sensor model its field


def _time_updates(n: int, stride: int, cells, origin, res, pose, scan, repeats: int, seed: int, timer,
                  interpolation: str) -> tuple[float, float]:
    pf = ParticleFilter(n, rng=np.random.default_rng(seed),
                        sensor_model=SensorModel(beam_stride=stride, interpolation=interpolation))
    pf.set_map(cells, origin, res, version=0)
    pf.initialize(pose, std=(0.05, 0.05, 0.05))
    times = []
    x = 0.0
    for k in range(repeats + 2):                     # the first two: warm-up (JIT load, first weigh)
        x = 0.02 if k % 2 == 0 else 0.0              # back and forth 2 cm: the action model runs
        odom = Pose2D(k * 150_000, x, 0.0, 0.0)
        t0 = timer()
        pf.update(odom, scan)
        dt = timer() - t0
        if k >= 2:
            times.append(dt)
    return 1e3 * float(np.median(times)), 1e3 * float(np.min(times))


def benchmark_filter(counts=(100, 500, 1000, 10000, 50000), beams: int = 300, stride: int = 1,
                     repeats: int = 7, interpolation: str = "bilinear", peer: bool = True, seed: int = 0,
                     timer=time.perf_counter) -> list[dict]:
    """Median wall time [ms] of one `ParticleFilter.update` per particle count, one core.

    Each row: particles, beams (rays in the scan), stride, ms (median update with every
    `stride`-th beam) and ms_min (fastest of the `repeats`: what the code costs when nothing
    else competes for the core), ms_stride7 / ms_stride7_min (the course's stride 7),
    report_ms (Table IV, None where the report has no figure), numpy_ms (peer: the sensor
    model alone in plain numpy, nearest cell, at `stride`; None above 10 000 particles or
    without `peer`), beam_evals_per_us (at ms_min).
    """
    cells, origin, res = synthetic_arena()
    pose = (0.3, 0.2, 0.4)
    scan = cast_scan(cells, origin, res, pose, beams=beams)
    rows = []
    for n in counts:
        n = int(n)
        ms, ms_min = _time_updates(n, stride, cells, origin, res, pose, scan, repeats, seed, timer,
                                   interpolation)
        ms7, ms7_min = _time_updates(n, COURSE_STRIDE, cells, origin, res, pose, scan, repeats, seed, timer,
                            interpolation)
        numpy_ms = None
        if peer and n <= 10000:
            sm = SensorModel(beam_stride=stride, interpolation="nearest")
            sm.set_map(cells, origin, res)
            b = sm.beams(scan)
            particles = np.random.default_rng(seed).normal(pose, (0.05, 0.05, 0.05), size=(n, 3))
            log_likelihood_numpy(sm, particles, b)
            samples = []
            for _ in range(3):
                t0 = timer()
                log_likelihood_numpy(sm, particles, b)
                samples.append(timer() - t0)
            numpy_ms = 1e3 * float(np.min(samples))
        used = len(range(0, beams, stride))
        rows.append({"particles": n, "beams": beams, "stride": stride, "ms": ms, "ms_min": ms_min,
                     "ms_stride7": ms7, "ms_stride7_min": ms7_min, "report_ms": REPORT_TABLE_IV.get(n),
                     "numpy_ms": numpy_ms,
                     "beam_evals_per_us": n * used / (ms_min * 1e3) if ms_min > 0 else None})
    return rows


def format_benchmark(rows: list[dict]) -> str:
    """The benchmark rows as a text table beside the report's Table IV."""
    beams = rows[0]["beams"] if rows else 0
    stride = rows[0]["stride"] if rows else 1
    first = "all beams" if stride == 1 else f"stride {stride}"
    lines = [f"{'particles':>9} {first + ' ms':>18} {'stride 7 ms':>15} {'report ms':>9} {'numpy ms':>9} "
             f"{'vs report':>9}",
             f"{'':>9} {'median / min':>18} {'median / min':>15} {'Table IV':>9} {'sensor':>9} {'':>9}"]
    for r in rows:
        rep = r.get("report_ms")
        ratio = f"{rep / r['ms']:.0f}x" if rep else "-"
        npy = f"{r['numpy_ms']:.1f}" if r.get("numpy_ms") is not None else "-"
        a = f"{r['ms']:.2f} / {r['ms_min']:.2f}"
        b = f"{r['ms_stride7']:.2f} / {r['ms_stride7_min']:.2f}"
        lines.append(f"{r['particles']:>9} {a:>18} {b:>15} {(f'{rep:.1f}' if rep else '-'):>9} {npy:>9} {ratio:>9}")
    lines.append(f"(wall time of one update = action + sensor ({beams}-ray scan) + posterior + resampling, one core; report = "
                 f"the course's C++ filter; 'vs report' = report / our median at {first})")
    return "\n".join(lines)

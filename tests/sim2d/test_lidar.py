"""The lidar model against independent ray casts: an exact grid traversal of the course's
drive_maze map, pymunk's own segment queries on the built-in worlds, and the skew of a scan
taken while turning."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pymunk
import pytest

from botlab import sim2d
from botlab.sim2d.lidar import LidarParams
from botlab.sim2d.simulator import SimConfig
from botlab.sim2d.world import Pose
from tests.conftest import shared_file


def grid_ray_cast(occupied: np.ndarray, origin, resolution: float, x0: float, y0: float, angle: float,
                  max_range: float) -> float:
    """Distance to the first occupied cell along a ray: Amanatides-Woo traversal, exact."""
    ox, oy = origin
    gx, gy = (x0 - ox) / resolution, (y0 - oy) / resolution     # position in cell units
    dx, dy = math.cos(angle), math.sin(angle)
    cx, cy = int(math.floor(gx)), int(math.floor(gy))
    step_x = 1 if dx > 0 else -1
    step_y = 1 if dy > 0 else -1
    t_max_x = ((cx + (step_x > 0)) - gx) / dx if dx != 0 else math.inf
    t_max_y = ((cy + (step_y > 0)) - gy) / dy if dy != 0 else math.inf
    t_dx = abs(1.0 / dx) if dx != 0 else math.inf
    t_dy = abs(1.0 / dy) if dy != 0 else math.inf
    h, w = occupied.shape
    limit = max_range / resolution
    t = 0.0
    while t <= limit:
        if t_max_x < t_max_y:
            t, cx, t_max_x = t_max_x, cx + step_x, t_max_x + t_dx
        else:
            t, cy, t_max_y = t_max_y, cy + step_y, t_max_y + t_dy
        if not (0 <= cx < w and 0 <= cy < h):
            return math.inf
        if occupied[cy, cx]:
            return t * resolution if t <= limit else math.inf
    return math.inf


def still_scan(world, pose, lidar: LidarParams | None = None, seed: int = 7):
    """One full revolution taken by a robot standing at `pose`."""
    world = dataclasses.replace(world, start=Pose(*pose))
    config = SimConfig(lidar=lidar or LidarParams())
    sim = sim2d.Simulator(world, config, seed=seed)
    scans = []
    while len(scans) < 2:                   # the second scan is a whole revolution after start
        sim.step()
        scans += sim.pop_scans()
    return scans[1], sim


def free_poses(grid, n, clearance, rng):
    """n random poses in free cells at least `clearance` metres from any occupied/unknown cell."""
    from scipy.ndimage import distance_transform_edt
    free = grid.cells < 0
    dist = distance_transform_edt(free) * grid.resolution
    rows, cols = np.nonzero(dist > clearance)
    pick = rng.choice(len(rows), size=n, replace=False)
    ox, oy = grid.origin
    return [(ox + (cols[i] + 0.5) * grid.resolution, oy + (rows[i] + 0.5) * grid.resolution,
             rng.uniform(-math.pi, math.pi)) for i in pick]


def test_scans_match_exact_ray_casts_against_the_drive_maze_map():
    path = shared_file("botlab/arenas/drive_maze.map")
    world = sim2d.load_world(path)
    grid = world.grid
    occupied = grid.cells.astype(np.int16) > 0
    params = LidarParams()
    errors, sigmas, dropped, total = [], [], 0, 0
    for pose in free_poses(grid, 6, clearance=0.15, rng=np.random.default_rng(11)):
        scan, _ = still_scan(world, pose, params)
        x, y, th = pose
        for r, a in zip(scan.ranges.astype(np.float64), scan.thetas.astype(np.float64)):
            truth = grid_ray_cast(occupied, grid.origin, grid.resolution, x, y, th + a, params.max_range)
            if not math.isfinite(truth) or truth < params.min_range:
                assert r == 0, "a return where the map has nothing in range"
                continue
            total += 1
            if r == 0:
                dropped += 1
                continue
            errors.append(abs(r - truth))
            sigmas.append(params.range_noise + params.range_noise_frac * truth)
    errors, sigmas = np.array(errors), np.array(sigmas)
    z = errors / sigmas                               # error in units of the configured noise
    print(f"\nlidar vs exact grid ray cast on drive_maze.map: {len(errors)} rays, "
          f"mean |error| {errors.mean() * 1000:.2f} mm, p95 {np.percentile(errors, 95) * 1000:.2f} mm "
          f"(configured noise std {sigmas.mean() * 1000:.2f} mm on average; in its units mean {z.mean():.2f}, "
          f"p95 {np.percentile(z, 95):.2f}), dropouts {dropped / total:.1%}")
    # Pure Gaussian noise gives E|z| = 0.80 and p95 1.96; the 0.25 mm quantisation adds a little.
    assert z.mean() < 0.9
    assert np.percentile(z, 95) < 2.2
    assert (z > 5).mean() < 1e-3
    assert dropped / total < 2 * params.dropout + 0.01


@pytest.mark.parametrize("name", ["drive_maze", "maze_small", "empty"])
def test_noiseless_scans_equal_pymunk_segment_queries(name):
    world = sim2d.load_world(name)
    quiet = LidarParams(range_noise=0.0, range_noise_frac=0.0, dropout=0.0)
    scan, sim = still_scan(world, world.start.as_tuple(), quiet)
    space = pymunk.Space()
    space.add(*[pymunk.Segment(space.static_body, (a, b), (c, d), 0.0) for a, b, c, d in sim._lidar_edges()])
    x, y, th = world.start.as_tuple()
    everything = pymunk.ShapeFilter()
    worst = 0.0
    for r, a in zip(scan.ranges.astype(np.float64), scan.thetas.astype(np.float64)):
        end = (x + 12 * math.cos(th + a), y + 12 * math.sin(th + a))
        hit = space.segment_query_first((x, y), end, 0.0, everything)
        truth = hit.alpha * 12 if hit is not None and hit.alpha * 12 >= quiet.min_range else 0.0
        worst = max(worst, abs(r - truth))
    assert worst <= 0.0003      # the driver's quantisation (0.25 mm) plus float32


def test_a_scan_has_the_rplidar_layout():
    scan, _ = still_scan(sim2d.load_world("maze_small"), (0.3, 0.3, 0.0))
    n = len(scan.ranges)
    assert 280 <= n <= 310                          # 2000 samples/s at ~6.8 Hz
    assert np.all(np.diff(scan.thetas) > 0) and 0 <= scan.thetas[0] < 0.05 and scan.thetas[-1] < 2 * math.pi
    assert scan.times[-1] <= scan.utime and 0.13e6 < scan.utime - scan.times[0] < 0.16e6
    assert np.all((scan.ranges == 0) | (scan.ranges >= 0.15))
    q = scan.ranges[scan.ranges > 0] / 0.00025
    assert np.allclose(q, np.round(q), atol=1e-2)   # dist_mm_q2 / 4000
    assert np.all((scan.intensities > 0) == (scan.ranges > 0))


def test_a_scan_taken_while_turning_is_skewed_like_the_real_one():
    world = sim2d.load_world("empty")
    quiet = LidarParams(range_noise=0.0, range_noise_frac=0.0, dropout=0.0)
    sim = sim2d.Simulator(world, SimConfig(lidar=quiet), seed=3)
    sim.command_body_velocity(0.0, 2.5)
    times, poses, scans = [], [], []
    while len(scans) < 4:
        sim.step()
        times.append(sim.time)
        poses.append(sim.true_pose())
        scans += sim.pop_scans()
    scan = scans[3]
    t = np.array(times)
    p = np.array(poses)
    p[:, 2] = np.unwrap(p[:, 2])
    ray_t = scan.times * 1e-6
    heading = np.interp(ray_t, t, p[:, 2])
    from botlab.sim2d.raycast import cast_rays
    at_ray_time = cast_rays(np.column_stack([np.interp(ray_t, t, p[:, 0]), np.interp(ray_t, t, p[:, 1])]),
                            heading + scan.thetas, world.edges)
    end = np.interp(scan.utime * 1e-6, t, p[:, 2])
    at_scan_end = cast_rays(np.repeat([[np.interp(scan.utime * 1e-6, t, p[:, 0]),
                                        np.interp(scan.utime * 1e-6, t, p[:, 1])]], len(ray_t), axis=0),
                            end + scan.thetas, world.edges)
    err_true = np.abs(scan.ranges - at_ray_time)
    err_naive = np.abs(scan.ranges - at_scan_end)
    assert np.median(err_true) < 0.002               # each ray from the pose at its own time
    assert np.median(err_naive) > 0.02               # ...which a single pose cannot explain

"""plugins.mapping: the occupancy grid, its .map format, and the lidar mapper."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from botlab.hal.messages import LidarScan, Pose2D
from botlab.plugins.mapping import MapFileError, Mapper, OccupancyGrid, benchmark_mapper, interpolate_poses
from tests.conftest import shared_file


def make_scan(ranges, thetas, times=None, utime=0):
    ranges = np.asarray(ranges, dtype=np.float64)
    n = len(ranges)
    times = np.full(n, utime, dtype=np.int64) if times is None else np.asarray(times, dtype=np.int64)
    return LidarScan(utime=utime, ranges=ranges, thetas=np.asarray(thetas, dtype=np.float64), times=times,
                     intensities=np.zeros(n))


def cast_rectangle(px, py, angles, room):
    """Exact range from (px, py) [m] along world `angles` [rad] to the inside of rectangle `room`."""
    x_min, y_min, x_max, y_max = room
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (x_max - px) / c, np.where(c < 0, (x_min - px) / c, np.inf))
        ty = np.where(s > 0, (y_max - py) / s, np.where(s < 0, (y_min - py) / s, np.inf))
    return np.minimum(tx, ty)


# ------------------------------------------------------------------ grid and .map files

def test_default_grid_is_the_course_grid():
    g = OccupancyGrid()
    assert g.shape == (800, 800) and g.resolution == 0.025 and g.origin == (-10.0, -10.0)
    assert g.cells.dtype == np.int8 and g.unknown().all()
    assert g.extent == (-10.0, -10.0, 10.0, 10.0)


def test_world_cell_conversions_floor_and_vectorize():
    g = OccupancyGrid(40, 20, 0.05, origin=(-1.0, -0.5))
    assert g.world_to_cell(-1.0, -0.5) == (0, 0)
    assert g.world_to_cell(-1.001, -0.5) == (-1, 0)             # floor, not truncation
    assert g.world_to_cell(0.049, 0.0) == (20, 10)
    ix, iy = g.world_to_cell(np.array([-0.99, 0.97]), np.array([0.47, -0.49]))
    assert ix.tolist() == [0, 39] and iy.tolist() == [19, 0]
    x, y = g.cell_to_world(np.array([0, 39]), np.array([0, 19]))
    assert np.allclose(x, [-0.975, 0.975]) and np.allclose(y, [-0.475, 0.475])
    assert g.contains(39, 19) and not g.contains(40, 0) and not g.contains(0, -1)
    g.cells[19, 0] = 5
    assert g.value_at(-0.99, 0.47) == 5 and g.value_at(5.0, 5.0, default=-1) == -1
    assert g.value_at(np.array([-0.99, 9.0]), np.array([0.47, 0.0])).tolist() == [5, 0]


def test_masks_image_copy_and_version():
    g = OccupancyGrid(3, 2, 0.1, origin=(0, 0))
    g.cells = np.array([[5, -3, 0], [0, 20, -127]])
    assert g.version == 1
    assert g.occupied().tolist() == [[True, False, False], [False, True, False]]
    assert g.occupied(threshold=10).tolist() == [[False, False, False], [False, True, False]]
    assert g.free().tolist() == [[False, True, False], [False, False, True]]
    assert g.unknown().tolist() == [[False, False, True], [True, False, False]]
    img = g.to_image()
    assert img.dtype == np.uint8
    assert img.tolist() == [[128, 0, 255], [0, 255, 128]]              # row 0 at the bottom
    c = g.copy()
    c.cells[0, 0] = 0
    assert g.cells[0, 0] == 5 and c.version == g.version
    g.mark_changed()
    assert g.version == 2


def test_map_round_trip_is_lossless(tmp_path):
    rng = np.random.default_rng(3)
    cells = rng.integers(-128, 128, size=(7, 11))
    cells[0, :3] = [-128, 127, 0]
    g = OccupancyGrid.from_cells(cells, resolution=0.05, origin=(-10.0, 0.1 + 0.2))
    p1, p2 = tmp_path / "a.map", tmp_path / "b.map"
    g.save(p1)
    text = p1.read_text()
    assert text.splitlines()[0] == f"-10 {0.1 + 0.2!r} 11 7 0.05"
    assert text.splitlines()[1].startswith("-128 127 0 ") and text.endswith(" \n")
    h = OccupancyGrid.load(p1)
    assert h.cells.dtype == np.int8 and np.array_equal(h.cells, cells)
    assert h.origin == g.origin and h.resolution == g.resolution
    h.save(p2)
    assert p1.read_bytes() == p2.read_bytes()


def test_course_map_round_trip_byte_for_byte(tmp_path):
    path = shared_file("botlab/arenas/drive_maze.map")
    g = OccupancyGrid.load(path)
    assert g.shape == (800, 800) and g.origin == (-10.0, -10.0) and g.resolution == 0.025
    assert g.occupied().any() and g.free().any()
    out = tmp_path / "drive_maze.map"
    g.save(out)
    assert out.read_bytes() == path.read_bytes()


def test_map_errors_name_the_file_and_the_numbers(tmp_path):
    p = tmp_path / "short.map"
    p.write_text("0 0 3 2 0.1\n1 2 3 \n4 5 \n")
    with pytest.raises(MapFileError, match=r"short\.map.*3x2 = 6 cells, file has 5"):
        OccupancyGrid.load(p)
    p.write_text("0 0 3 0.1\n1 2 3 \n")
    with pytest.raises(MapFileError, match=r"short\.map:1: expected"):
        OccupancyGrid.load(p)
    p.write_text("0 0 three 1 0.1\n1 2 3 \n")
    with pytest.raises(MapFileError, match=r"short\.map:1: bad header"):
        OccupancyGrid.load(p)
    p.write_text("0 0 3 1 0.1\n1 2.5 3 \n")
    with pytest.raises(MapFileError, match=r"short\.map: cells must be integers.*'2\.5'"):
        OccupancyGrid.load(p)
    p.write_text("0 0 3 1 0.1\n1 200 3 \n")
    with pytest.raises(MapFileError, match=r"-128\.\.127"):
        OccupancyGrid.load(p)
    with pytest.raises(MapFileError, match=r"missing\.map: no such map file"):
        OccupancyGrid.load(tmp_path / "missing.map")


# ------------------------------------------------------------------ the mapper, ray by ray

def small_grid():
    """10 x 10 cells of 0.1 m, origin (0, 0): the robot at (0.05, 0.05) sits in cell (0, 0)."""
    return OccupancyGrid(10, 10, 0.1, origin=(0.0, 0.0))


def test_single_ray_marks_free_cells_and_endpoint_exactly():
    g = small_grid()
    m = Mapper(g, hit_odds=3, miss_odds=2)
    pose = Pose2D(0, 0.05, 0.05, 0.0)
    # Straight along +x, 0.5 m: free cells (0..4, 0), endpoint cell (5, 0).
    stats = m.update(make_scan([0.5], [0.0]), pose, pose)
    expected = np.zeros((10, 10), dtype=np.int8)
    expected[0, 0:5] = -2
    expected[0, 5] = 3
    assert np.array_equal(g.cells, expected)
    assert (stats.rays, stats.hits, stats.cells_traced, stats.cells_changed) == (1, 1, 5, 6)
    assert g.version == 1 and g.change_count == 6 and g.flip_count == 1
    # To (0.55, 0.25), cell (5, 2): Bresenham gives (0,0) (1,0) (2,1) (3,1) (4,2), then the endpoint.
    g.clear()
    m.update(make_scan([math.hypot(0.5, 0.2)], [math.atan2(0.2, 0.5)]), pose)
    expected = np.zeros((10, 10), dtype=np.int8)
    for ix, iy in [(0, 0), (1, 0), (2, 1), (3, 1), (4, 2)]:
        expected[iy, ix] = -2
    expected[2, 5] = 3
    assert np.array_equal(g.cells, expected)


def test_ray_pose_uses_heading_and_sensor_offset():
    g = small_grid()
    # Robot at (0.05, 0.35) facing +y, lidar 0.2 m ahead of the centre and turned -pi/2: the ray
    # at theta 0 starts at (0.05, 0.55), cell (0, 5), and points along +x.
    m = Mapper(g, sensor_pose=(0.2, 0.0, -math.pi / 2))
    pose = Pose2D(0, 0.05, 0.35, math.pi / 2)
    m.update(make_scan([0.3], [0.0]), pose)
    assert g.cells[5, 0:3].tolist() == [-2, -2, -2] and g.cells[5, 3] == 3
    assert np.count_nonzero(g.cells) == 4


def test_saturation_at_plus_and_minus_127():
    g = small_grid()
    g.cells[0, 7] = 126
    g.cells[0, 1] = -128                           # legacy value: stays, never wraps
    g.mark_changed()
    m = Mapper(g, hit_odds=5, miss_odds=4)
    pose = Pose2D(0, 0.05, 0.05, 0.0)
    scan = make_scan([0.7], [0.0])                 # ends at x = 0.75 m, cell (7, 0)
    for _ in range(40):
        m.update(scan, pose)
    assert g.cells[0, 7] == 127
    assert g.cells[0, 0] == -127 and g.cells[0, 2:7].tolist() == [-127] * 5
    assert g.cells[0, 1] == -128
    version = g.version
    assert m.update(scan, pose).cells_changed == 0 and g.version == version     # nothing changed


def test_range_zero_and_invalid_rays_are_ignored():
    g = small_grid()
    m = Mapper(g, min_range=0.15)
    pose = Pose2D(0, 0.55, 0.55, 0.0)
    stats = m.update(make_scan([0.0, -1.0, np.nan, 0.1, 0.0], [0.0, 1.0, 2.0, 3.0, 4.0]), pose)
    assert stats.rays == 0 and not g.cells.any() and g.version == 0
    stats = m.update(make_scan([0.0, 0.3, 0.0], [0.0, 0.0, math.pi]), pose)
    assert stats.rays == 1 and np.count_nonzero(g.cells) == 4 and g.cells[5, 8] == 3


def test_max_range_traces_free_space_without_endpoint():
    g = OccupancyGrid(100, 5, 0.1, origin=(0.0, 0.0))
    m = Mapper(g, max_range=5.0)
    pose = Pose2D(0, 0.05, 0.25, 0.0)
    stats = m.update(make_scan([7.0], [0.0]), pose)
    # The point at 5.0 m is (5.05, 0.25), cell (50, 2): cells 0..49 free, nothing else touched.
    assert stats.hits == 0 and stats.cells_traced == 50
    assert g.cells[2, :50].tolist() == [-2] * 50 and not g.cells[2, 50:].any()
    assert np.count_nonzero(g.cells) == 50
    g.clear()
    stats = m.update(make_scan([5.0], [0.0]), pose)                   # exactly max_range is a hit
    assert stats.hits == 1 and g.cells[2, 50] == 3


def test_rays_leaving_the_grid_write_only_inside():
    g = small_grid()
    m = Mapper(g)
    pose = Pose2D(0, -0.25, 0.55, 0.0)                       # outside, left of the grid
    m.update(make_scan([1.3], [0.0]), pose)                  # ends at x = 1.05, outside to the right
    assert g.cells[5].tolist() == [-2] * 10 and np.count_nonzero(g.cells) == 10


def _reference_update(cells, scan, start, end, origin, res, hit, miss, max_range, sensor):
    """Plain-Python statement of the mapping rules, for cross-checking the compiled kernel."""
    h, w = cells.shape
    out = cells.astype(np.int32)
    poses = interpolate_poses(scan.times, start, end)
    for i in range(scan.num_ranges):
        r = float(scan.ranges[i])
        if not (r > 0) or not math.isfinite(r):
            continue
        hit_ray = r <= max_range
        r = min(r, max_range)
        x, y, th = poses[i]
        px = x + math.cos(th) * sensor[0] - math.sin(th) * sensor[1]
        py = y + math.sin(th) * sensor[0] + math.cos(th) * sensor[1]
        a = th + sensor[2] + scan.thetas[i]
        ex, ey = px + r * math.cos(a), py + r * math.sin(a)
        x0, y0 = math.floor((px - origin[0]) / res), math.floor((py - origin[1]) / res)
        x1, y1 = math.floor((ex - origin[0]) / res), math.floor((ey - origin[1]) / res)
        dx, dy, sx, sy = abs(x1 - x0), -abs(y1 - y0), (1 if x0 < x1 else -1), (1 if y0 < y1 else -1)
        err = dx + dy
        while (x0, y0) != (x1, y1):
            if 0 <= x0 < w and 0 <= y0 < h:
                out[y0, x0] = max(out[y0, x0] - miss, -127)
            e2 = 2 * err
            if e2 >= dy:
                err += dy
                x0 += sx
            if e2 <= dx:
                err += dx
                y0 += sy
        if hit_ray and 0 <= x1 < w and 0 <= y1 < h:
            out[y1, x1] = min(out[y1, x1] + hit, 127)
    return out.astype(np.int8)


def test_kernel_matches_plain_python_reference_and_is_deterministic():
    rng = np.random.default_rng(11)
    g = OccupancyGrid(60, 50, 0.05, origin=(-1.3, -1.1))
    m = Mapper(g, hit_odds=3, miss_odds=2, max_range=2.0, sensor_pose=(0.03, -0.01, 0.1))
    expected = g.cells.copy()
    inputs = []
    for k in range(6):
        n = 120
        ranges = rng.uniform(0.05, 3.0, n)
        ranges[rng.random(n) < 0.1] = 0.0
        thetas = np.sort(rng.uniform(0, 2 * math.pi, n))
        start = Pose2D(k * 150_000, *rng.uniform(-0.8, 0.8, 2), rng.uniform(-math.pi, math.pi))
        end = Pose2D(start.utime + 150_000, start.x + 0.05, start.y - 0.03, math.remainder(start.theta + 3.0, 2 * math.pi))
        times = start.utime + np.arange(n) * 150_000 // n
        scan = make_scan(ranges, thetas, times, utime=end.utime)
        expected = _reference_update(expected, scan, start, end, g.origin, g.resolution, 3, 2, 2.0, m.sensor_pose)
        m.update(scan, start, end)
        inputs.append((scan, start, end))
        assert np.array_equal(g.cells, expected), f"scan {k}"
    assert g.version == 6
    # Same input, same output.
    g2 = OccupancyGrid(60, 50, 0.05, origin=(-1.3, -1.1))
    m2 = Mapper(g2, hit_odds=3, miss_odds=2, max_range=2.0, sensor_pose=m.sensor_pose)
    for args in inputs:
        m2.update(*args)
    assert np.array_equal(g2.cells, g.cells)


def test_interpolate_poses_takes_the_short_way_round_and_clamps():
    a = Pose2D(1_000, 0.0, 0.0, 3.0)
    b = Pose2D(2_000, 1.0, -2.0, -3.0)                            # +0.283 rad the short way
    p = interpolate_poses([500, 1_000, 1_500, 2_000, 2_500], a, b)
    assert np.allclose(p[:, 0], [0, 0, 0.5, 1, 1]) and np.allclose(p[:, 1], [0, 0, -1, -2, -2])
    d = 2 * math.pi - 6.0
    assert np.allclose(p[:, 2], [3.0, 3.0, math.remainder(3.0 + d / 2, 2 * math.pi), -3.0, -3.0])


# ------------------------------------------------------------------ whole scans

def test_moving_scan_correction_keeps_a_wall_straight():
    """A scan taken while turning at 3 rad/s: the wall x = 1.5125 m maps to one column of cells
    when each ray gets its own pose, and to a skewed band when the whole scan uses one pose."""
    n, period = 300, 150_000
    start = Pose2D(0, 0.0, 0.0, -0.225)
    end = Pose2D(period, 0.0, 0.0, 0.225)
    times = (np.arange(n) * period) // n
    thetas = np.arange(n) * (2 * math.pi / n)
    true_th = interpolate_poses(times, start, end)[:, 2]
    world = np.remainder(true_th + thetas + math.pi, 2 * math.pi) - math.pi
    wall_x = 1.5125
    ranges = np.where(np.abs(world) < math.radians(40), wall_x / np.cos(world), 0.0)
    scan = make_scan(ranges, thetas, times, utime=period)
    assert np.count_nonzero(ranges) > 50

    def spread(start_pose, end_pose):
        g = OccupancyGrid()
        Mapper(g).update(scan, start_pose, end_pose)
        iy, ix = np.nonzero(g.occupied())
        x, y = g.cell_to_world(ix, iy)
        return x.max() - x.min(), y.max() - y.min()

    (with_dx, with_dy), (without_dx, _) = spread(start, end), spread(end, end)
    assert with_dy > 2.0                                           # the wall is seen over > 2 m
    assert with_dx <= 1e-9                                         # one column: straight
    assert without_dx >= 20 * 0.025                                # skewed by >= 20 cells (0.675 m)


def test_box_room_map_matches_the_true_walls():
    room = (-1.613, -1.288, 2.104, 1.391)
    g = OccupancyGrid()
    m = Mapper(g)
    rng = np.random.default_rng(5)
    n, period = 300, 150_000
    thetas = np.arange(n) * (2 * math.pi / n)
    poses = [Pose2D(k * period, 0.9 * math.cos(0.5 * k), 0.6 * math.sin(0.5 * k), math.remainder(0.7 * k, 2 * math.pi))
             for k in range(31)]
    for start, end in zip(poses[:-1], poses[1:]):
        times = start.utime + (np.arange(n) * period) // n
        p = interpolate_poses(times, start, end)
        ranges = cast_rectangle(p[:, 0], p[:, 1], p[:, 2] + thetas, room) + rng.normal(0, 0.004, n)
        m.update(make_scan(ranges, thetas, times, utime=end.utime), start, end)
    # The true wall cells: every cell a wall line passes through.
    x0, y0, x1, y1 = room
    t = np.linspace(0.0, 1.0, 4000)
    wx = np.concatenate([x0 + t * (x1 - x0), x0 + t * (x1 - x0), np.full_like(t, x0), np.full_like(t, x1)])
    wy = np.concatenate([np.full_like(t, y0), np.full_like(t, y1), y0 + t * (y1 - y0), y0 + t * (y1 - y0)])
    walls = np.zeros(g.shape, dtype=bool)
    ix, iy = g.world_to_cell(wx, wy)
    walls[iy, ix] = True
    occupied = g.occupied()
    near = np.ones((3, 3), dtype=bool)
    recall = (walls & ndimage.binary_dilation(occupied, near)).sum() / walls.sum()
    precision = (occupied & ndimage.binary_dilation(walls, near)).sum() / occupied.sum()
    assert recall >= 0.95, recall
    assert precision >= 0.95, precision
    # Inside the room, away from the walls, is free; outside is never touched.
    cx, cy = g.world_to_cell(0.0, 0.0)
    assert g.free()[cy - 20:cy + 20, cx - 20:cx + 20].all()
    outside = np.ones(g.shape, dtype=bool)
    (ax, ay), (bx, by) = g.world_to_cell(x0, y0), g.world_to_cell(x1, y1)
    outside[ay - 2:by + 3, ax - 2:bx + 3] = False
    assert not g.cells[outside].any()


def test_benchmark_reports_scans_per_second_of_its_clock():
    # The clock is injected: 20 scans between two readings 0.02 s apart are 1000 scans per
    # second and 1000 us each, exactly (how fast this machine is, is `botlab bench slam`'s).
    readings = iter([10.0, 10.02])
    result = benchmark_mapper(n_scans=20, clock=lambda: next(readings))
    assert result["scans_per_second"] == pytest.approx(1000.0) and result["us_per_scan"] == pytest.approx(1000.0)
    assert result["ratio_to_target"] == pytest.approx(1000.0 / result["target_scans_per_second"])
    assert result["rays_per_scan"] == 300 and result["n_scans"] == 20
    assert result["grid"] == [800, 800] and result["cells_per_scan"] > 1000


def test_parameters_are_validated():
    g = small_grid()
    with pytest.raises(ValueError, match="hit_odds"):
        Mapper(g, hit_odds=200)
    with pytest.raises(ValueError, match="miss_odds"):
        Mapper(g, miss_odds=1.5)
    with pytest.raises(ValueError, match="max_range"):
        Mapper(g, max_range=0)
    with pytest.raises(ValueError, match="before start_pose"):
        Mapper(g).update(make_scan([1.0], [0.0]), Pose2D(10, 0, 0, 0), Pose2D(5, 0, 0, 0))
    with pytest.raises(ValueError, match="resolution"):
        OccupancyGrid(10, 10, -0.1)

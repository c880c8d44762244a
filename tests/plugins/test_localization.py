"""MCL (plugins.localization) against the simulator's ground truth, plus the pieces alone.

The map is the built-in drive_maze world's wall polygons rasterized onto a 0.025 m grid (the
course's SLAM resolution): walls occupied, the region reachable from the start free, the rest
unknown. The robot is driven along the world's checkpoint route by a small controller that
steers on the true pose (the filter sees only odometry and scans).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from botlab import sim2d
from botlab.hal.messages import LidarScan, Pose2D
from botlab.plugins.localization import (
    ActionModel, ParticleFilter, SensorModel, benchmark_filter, cast_scan, effective_sample_size,
    format_benchmark, low_variance_resample, normalize_log_weights, synthetic_arena,
)
from botlab.plugins.localization.benchmark import log_likelihood_numpy

RES = 0.025


# --- helpers ----------------------------------------------------------------------------------
def world_grid(world, res: float = RES, margin: float = 0.5):
    """(cells int8 (H, W), origin (x, y) [m], res [m]) of a world's wall polygons."""
    xmin, ymin, xmax, ymax = world.bounds
    ox = math.floor((xmin - margin) / res) * res
    oy = math.floor((ymin - margin) / res) * res
    w = int(math.ceil((xmax + margin - ox) / res))
    h = int(math.ceil((ymax + margin - oy) / res))
    occ = np.zeros((h, w), np.uint8)
    # fillPoly works in pixel-centre coordinates; shift=4 gives 1/16 pixel precision.
    pts = [np.round(((np.asarray(p) - (ox, oy)) / res - 0.5) * 16).astype(np.int32) for p in world.polygons]
    cv2.fillPoly(occ, pts, 1, lineType=cv2.LINE_8, shift=4)
    cells = np.zeros((h, w), np.int8)
    cells[occ > 0] = 100
    reach = (occ == 0).astype(np.uint8)
    seed = (int((world.start.x - ox) / res), int((world.start.y - oy) / res))
    cv2.floodFill(reach, np.zeros((h + 2, w + 2), np.uint8), seed, 2)
    cells[reach == 2] = -100
    return cells, (ox, oy), res


@pytest.fixture(scope="module")
def maze():
    world = sim2d.load_world("drive_maze")
    return world, world_grid(world)


def as_scan(raw) -> LidarScan:
    return LidarScan(raw.utime, raw.ranges, raw.thetas, raw.times, raw.intensities)


def odom_pose(sim) -> Pose2D:
    o = sim.odometry()
    return Pose2D(o.utime, o.x, o.y, o.theta)


def run_route(sim, pf, targets, t_end, on_step=None, vmax=0.2):
    """Drive to each (x, y) of `targets` in turn (steering on the true pose) until `t_end` [s]
    of sim time or the route ends; feed every scan to the filter. Returns a list of
    (sim time [s], position error [m], heading error [rad]) per filter update."""
    log = []
    targets = list(targets)
    while sim.time < t_end and targets:
        if on_step is not None:
            on_step(sim, targets)
        x, y, th = sim.true_pose()
        tx, ty = targets[0]
        d = math.hypot(tx - x, ty - y)
        if d < 0.05:
            targets.pop(0)
            continue
        err = math.remainder(math.atan2(ty - y, tx - x) - th, 2.0 * math.pi)
        wz = max(-1.5, min(1.5, 3.0 * err))
        vx = 0.0 if abs(err) > 0.6 else vmax * min(1.0, d / 0.2 + 0.3) * math.cos(err)
        sim.command_body_velocity(vx, wz)
        sim.step()
        scans = sim.pop_scans()
        if scans:
            odom = odom_pose(sim)
            for raw in scans:
                est = pf.update(odom, as_scan(raw))
            tx, ty, tt = sim.true_pose()
            log.append((sim.time, math.hypot(est.x - tx, est.y - ty),
                        abs(math.remainder(est.theta - tt, 2.0 * math.pi))))
    sim.command_body_velocity(0.0, 0.0)
    return log


def settle_time(log, t0: float, limit: float = 0.1) -> float:
    """Seconds after t0 until the position error stays below `limit` [m] (inf if it never does)."""
    after = [(t, e) for t, e, _ in log if t >= t0]
    bad = [i for i, (_, e) in enumerate(after) if e >= limit]
    if not bad:
        return after[0][0] - t0 if after else math.inf
    if bad[-1] == len(after) - 1:
        return math.inf
    return after[bad[-1] + 1][0] - t0


def route(world):
    r = [(p.x, p.y) for p in world.checkpoints]
    return r + r


# --- against the simulator ----------------------------------------------------------------------
def test_tracking_from_known_start(maze):
    world, (cells, origin, res) = maze
    sim = sim2d.Simulator(world, seed=1)
    pf = ParticleFilter(2000, rng=np.random.default_rng(7))
    pf.set_map(cells, origin, res, version=0)
    s = world.start
    pf.initialize((s.x, s.y, s.theta), std=(0.02, 0.02, 0.02))
    log = run_route(sim, pf, route(world), t_end=120.0)
    err = np.array([e for _, e, _ in log])
    th = np.array([a for _, _, a in log])
    odo = odom_pose(sim)
    tx, ty, _ = sim.true_pose()
    rms = float(np.sqrt(np.mean(err ** 2)))
    print(f"\ntracking drive_maze: {sim.time:.1f} s sim, {len(err)} updates, 2000 particles, all beams: "
          f"position RMS {rms:.4f} m, mean {err.mean():.4f} m, max {err.max():.4f} m; "
          f"heading RMS {np.sqrt(np.mean(th ** 2)):.4f} rad; "
          f"odometry alone ends {math.hypot(odo.x - tx, odo.y - ty):.3f} m off")
    assert sim.time > 60.0
    assert rms < 0.03
    assert err.max() < 0.06


def test_global_localization_from_unknown_start(maze):
    world, (cells, origin, res) = maze
    sim = sim2d.Simulator(world, seed=3)
    pf = ParticleFilter(10000, rng=np.random.default_rng(11))
    pf.set_map(cells, origin, res, version=0)
    pf.initialize_global()
    log = run_route(sim, pf, route(world), t_end=15.0)
    t = settle_time(log, 0.0)
    print(f"\nglobal localization (10000 particles uniform over {np.count_nonzero(cells < 0) * res * res:.2f} m^2 "
          f"of free space): error stays < 0.1 m after {t:.2f} s; final error {log[-1][1]:.4f} m")
    assert t < 10.0
    assert log[-1][1] < 0.05


def test_kidnapped_robot_recovers(maze):
    world, (cells, origin, res) = maze
    sim = sim2d.Simulator(world, seed=2)
    pf = ParticleFilter(10000, rng=np.random.default_rng(2))
    pf.set_map(cells, origin, res, version=0)
    s = world.start
    pf.initialize((s.x, s.y, s.theta), std=(0.02, 0.02, 0.02))
    r = route(world)
    state = {}

    def kidnap(sim, targets):
        if "t" not in state and sim.time >= 12.0:
            # Carried away, unseen by odometry: onto the south corridor, facing west.
            sim.teleport(0.8, -1.24, math.pi)
            state["t"] = sim.time
            targets[:] = r[3:]

    log = run_route(sim, pf, r, t_end=24.0, on_step=kidnap)
    t0 = state["t"]
    before = [e for t, e, _ in log if t < t0]
    jump = max(e for t, e, _ in log if t0 <= t < t0 + 0.5)
    t = settle_time(log, t0)
    print(f"\nkidnapped robot (10000 particles): error {max(before):.3f} m max before, {jump:.2f} m "
          f"right after the kidnapping, stays < 0.1 m after {t:.2f} s; final error {log[-1][1]:.4f} m")
    assert max(before) < 0.05
    assert jump > 0.5
    assert t < 10.0


# --- the action model -----------------------------------------------------------------------------
def test_action_model_matches_equations():
    am = ActionModel()           # course defaults
    assert (am.k1, am.k2, am.min_dist, am.min_theta) == (0.005, 0.025, 0.0025, 0.02)
    # 1 m so that trans + e2 never changes sign (std sqrt(0.025) = 0.16 m).
    prev, cur = (1.0, 2.0, 0.3), (1.0 + math.cos(0.5), 2.0 + math.sin(0.5), 0.9)
    u = am.action(prev, cur)
    assert u.moved
    assert u.rot1 == pytest.approx(0.2)             # atan2(dy, dx) - theta_prev
    assert u.trans == pytest.approx(1.0)
    assert u.rot2 == pytest.approx(0.4)             # dtheta - alpha
    n = 200_000
    start = np.array([-0.5, 0.25, 1.0])
    particles = np.tile(start, (n, 1))
    am.apply(particles, u, np.random.default_rng(0))
    d = particles[:, :2] - start[:2]
    dist = np.hypot(d[:, 0], d[:, 1])
    direction = np.arctan2(d[:, 1], d[:, 0]) - start[2]            # = rot1 + e1
    dtheta = np.remainder(particles[:, 2] - start[2] + math.pi, 2 * math.pi) - math.pi
    s1, s2, s3 = math.sqrt(0.005 * 0.2), math.sqrt(0.025 * 1.0), math.sqrt(0.005 * 0.4)
    assert am.stds(u) == pytest.approx((s1, s2, s3))
    assert dist.mean() == pytest.approx(1.0, abs=4 * s2 / math.sqrt(n))
    assert dist.std() == pytest.approx(s2, rel=0.02)
    assert direction.mean() == pytest.approx(0.2, abs=4 * s1 / math.sqrt(n))
    assert direction.std() == pytest.approx(s1, rel=0.02)
    assert dtheta.mean() == pytest.approx(0.6, abs=4 * math.hypot(s1, s3) / math.sqrt(n))
    assert dtheta.std() == pytest.approx(math.hypot(s1, s3), rel=0.02)   # e1 + e3
    # e1 enters both the direction of travel and the heading: they are correlated.
    assert np.corrcoef(direction, dtheta)[0, 1] == pytest.approx(s1 ** 2 / (s1 * math.hypot(s1, s3)), abs=0.01)


def test_action_model_thresholds_reverse_and_rotation():
    am = ActionModel()
    assert not am.action((0, 0, 0), (0.002, 0.0, 0.01)).moved          # below both thresholds
    assert am.action((0, 0, 0), (0.003, 0.0, 0.0)).moved
    assert am.action((0, 0, 0), (0.0, 0.0, 0.021)).moved
    back = am.action((0, 0, 0.5), (-0.05 * math.cos(0.5), -0.05 * math.sin(0.5), 0.5))
    assert back.trans == pytest.approx(-0.05) and abs(back.rot1) < 1e-9 and abs(back.rot2) < 1e-9
    literal = ActionModel(reverse_aware=False).action((0, 0, 0.5), (-0.05 * math.cos(0.5), -0.05 * math.sin(0.5), 0.5))
    assert literal.trans == pytest.approx(0.05) and abs(literal.rot1) == pytest.approx(math.pi)
    spin = am.action((0, 0, 3.0), (0.0005, 0.0, -3.0))                   # in place, across +-pi
    assert spin.rot1 == 0.0 and spin.rot2 == pytest.approx(2 * math.pi - 6.0)
    p = np.tile([0.0, 0.0, 3.1], (1000, 1))
    am.apply(p, spin, np.random.default_rng(1))
    assert np.all(p[:, 2] > -math.pi) and np.all(p[:, 2] <= math.pi)
    quiet = ActionModel(k1=0.0, k2=0.0)
    p = np.array([[1.0, 1.0, 0.0]])
    quiet.apply(p, quiet.action((0, 0, 0), (0.1, 0.0, 0.0)), np.random.default_rng(0))
    assert p[0] == pytest.approx([1.1, 1.0, 0.0])


# --- resampling, weights ---------------------------------------------------------------------------
def test_low_variance_resampling():
    rng = np.random.default_rng(3)
    n = 1000
    idx = low_variance_resample(np.full(n, 1.0 / n), rng)
    assert np.array_equal(idx, np.arange(n))             # a uniform set stays exactly itself
    w = np.full(n, 0.1 / (n - 1))
    w[17] = 0.9
    idx = low_variance_resample(w, rng)
    counts = np.bincount(idx, minlength=n)
    assert 899 <= counts[17] <= 901
    # Systematic sampling: every particle is copied floor(N w) or ceil(N w) times.
    w = rng.random(n) ** 4
    w /= w.sum()
    counts = np.bincount(low_variance_resample(w, rng), minlength=n)
    assert np.all(counts >= np.floor(n * w) - 1e-9) and np.all(counts <= np.ceil(n * w) + 1e-9)
    assert counts.sum() == n


def test_log_sum_exp_and_ess():
    w, total = normalize_log_weights(np.array([-1e5, -1e5 + math.log(3.0), -np.inf]))
    assert w == pytest.approx([0.25, 0.75, 0.0])
    assert total == pytest.approx(-1e5 + math.log(4.0))
    w, total = normalize_log_weights(np.full(4, -np.inf))
    assert w == pytest.approx([0.25] * 4) and total == -math.inf
    assert effective_sample_size(np.full(50, 0.02)) == pytest.approx(50)
    one = np.zeros(50)
    one[3] = 1.0
    assert effective_sample_size(one) == pytest.approx(1.0)


@pytest.fixture(scope="module")
def arena():
    cells, origin, res = synthetic_arena()
    pose = (0.3, 0.2, 0.4)
    return cells, origin, res, pose, cast_scan(cells, origin, res, pose)


def test_resampling_triggered_by_ess(arena):
    cells, origin, res, pose, scan = arena
    for threshold in (0.0, 0.5, 1.0):
        pf = ParticleFilter(500, rng=np.random.default_rng(5), resample_threshold=threshold, augmented=False)
        pf.set_map(cells, origin, res)
        pf.initialize(pose, std=(0.02, 0.02, 0.02))
        for k in range(6):
            pf.update(Pose2D(k * 150_000, 0.01 * (k % 2), 0.0, 0.0), scan)
            st = pf.stats
            assert st["resampled"] == (st["ess"] < threshold * 500)
            assert pf.weights.sum() == pytest.approx(1.0)
            if st["resampled"]:
                assert np.all(pf.weights == 1.0 / 500)
        if threshold == 0.0:
            assert pf.ess < 500                  # never resampled: the weights stay uneven
    with pytest.raises(ValueError):
        pf.weights[0] = 1.0                      # read-only views


def test_filter_is_deterministic_for_a_seed(arena):
    cells, origin, res, pose, scan = arena

    def run(seed):
        pf = ParticleFilter(3000, rng=np.random.default_rng(seed))
        pf.set_map(cells, origin, res, version=0)
        pf.initialize_global()
        for k in range(5):
            pf.update(Pose2D(k * 150_000, 0.0, 0.01 * k, 0.02 * k), scan)
        return pf.particles.copy(), pf.weights.copy(), pf.pose

    a, b, c = run(4), run(4), run(5)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]
    assert not np.array_equal(a[0], c[0])


# --- sensor model ---------------------------------------------------------------------------------
def test_kernel_matches_numpy_reference_and_peaks_at_truth(arena):
    cells, origin, res, pose, scan = arena
    sm = SensorModel(interpolation="nearest")
    sm.set_map(cells, origin, res)
    beams = sm.beams(scan)
    assert beams.count == np.count_nonzero(scan.ranges > 0)
    rng = np.random.default_rng(0)
    particles = rng.normal(pose, (0.2, 0.2, 0.2), size=(400, 3))
    fast = sm.log_likelihood(particles, beams)
    ref = log_likelihood_numpy(sm, particles, beams)
    # float32 end points may land in the neighbouring cell when right on a cell boundary.
    assert np.median(np.abs(fast - ref)) < 1e-3
    assert np.mean(np.abs(fast - ref) < 0.05 * np.abs(ref).max()) > 0.95
    bil = SensorModel(interpolation="bilinear")
    bil.set_map(cells, origin, res)
    both = np.vstack([pose, particles])
    assert np.argmax(bil.log_likelihood(both, beams)) == 0       # the true pose scores best
    assert np.argmax(sm.log_likelihood(both, beams)) == 0
    # Off the map: every beam scores the uniform floor.
    far = sm.log_likelihood(np.array([[100.0, 100.0, 0.0]]), beams)
    assert far[0] == pytest.approx(beams.count * math.log(sm.z_rand / sm.max_range), rel=1e-5)


def test_beam_selection_and_deskew():
    sm = SensorModel(beam_stride=2, max_range=5.0, deskew=True)
    n = 8
    ranges = np.array([1.0, 0.0, 1.0, 6.0, 1.0, 1.0, 0.0, 1.0], np.float32)
    thetas = np.linspace(0, 2 * math.pi, n, endpoint=False).astype(np.float32)
    times = np.linspace(0, 100_000, n).astype(np.int64)
    scan = LidarScan(100_000, ranges, thetas, times, np.ones(n, np.float32))
    b = sm.beams(scan)
    assert b.count == 3                               # rays 0, 2, 4 (6 has no return)
    assert b.x == pytest.approx(np.cos(thetas[[0, 2, 4]]), abs=1e-6)
    # The robot drove 0.1 m forward during the scan: the first ray was taken 0.1 m behind.
    b2 = sm.beams(scan, motion=(0, 100_000, -0.1, 0.0, 0.0))
    assert b2.x[0] == pytest.approx(1.0 - 0.1, abs=1e-6)
    assert b2.x[2] == pytest.approx(-1.0 - 0.1 * (1 - 4 / 7), abs=1e-6)
    assert SensorModel(beam_stride=1, max_range=5.0).beams(scan).count == 5


def test_field_recomputed_only_when_the_map_changed_enough(arena):
    cells, origin, res, _, _ = arena
    sm = SensorModel(refresh_versions=5)
    assert sm.set_map(cells, origin, res, version=1)
    assert not sm.set_map(cells, origin, res, version=3)
    assert not sm.set_map(cells, origin, res, version=5)
    assert sm.set_map(cells, origin, res, version=6)
    assert sm.set_map(cells[:-1], origin, res, version=6)          # new geometry
    assert sm.set_map(cells[:-1], origin, res)                     # no version: always
    assert sm.field_builds == 4
    d = sm.field.distance
    r0, c0, h, w = sm.field.window
    occ = (cells[:-1] > 0)[r0:r0 + h, c0:c0 + w]
    assert np.all(d[occ] == 0) and d[~occ].min() == pytest.approx(res)


def test_the_field_window_scores_as_the_whole_map_would(arena):
    # The field is computed around the occupied cells only; every cell of the map (and off
    # it) must score what the likelihood formula gives on the whole map.
    from scipy import ndimage
    cells, origin, res, _, _ = arena
    cells = np.pad(cells, 60)                        # room beyond the walls: outside the window
    origin = (origin[0] - 60 * res, origin[1] - 60 * res)
    sm = SensorModel()
    sm.set_map(cells, origin, res)
    f = sm.field
    assert f.window[2] * f.window[3] < cells.size
    dist = ndimage.distance_transform_edt(cells <= 0).astype(np.float32) * np.float32(res)
    norm = sm.z_hit / (np.sqrt(2 * np.pi) * sm.sigma_hit)
    ll = np.square(dist) * np.float32(-0.5 / sm.sigma_hit ** 2)
    ll = np.log(np.exp(ll) * np.float32(norm) + np.float32(sm.z_rand / sm.max_range))
    rows, cols = np.mgrid[-2:cells.shape[0] + 2, -2:cells.shape[1] + 2]
    xy = np.stack([origin[0] + (cols.ravel() + 0.5) * res, origin[1] + (rows.ravel() + 0.5) * res], axis=1)
    want = np.pad(ll, 2, constant_values=np.float32(f.far)).ravel()
    assert np.array_equal(f.lookup(xy, "nearest"), want.astype(np.float64))
    assert np.allclose(f.lookup(xy, "bilinear"), want, atol=1e-5)


class StepTimer:
    """An injected timer [s] whose every reading is `step` later than the last: each timed call
    lasts exactly one step."""

    def __init__(self, step: float):
        self.now, self.step = 0.0, step

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def test_benchmark_rows_put_each_timed_update_beside_report_table_iv():
    # The timer is injected (4 ms a call), so the figures are what the rows make of the times they
    # took: medians, minimums, the beam rate, the ratio to the report; how fast this machine is,
    # is `botlab bench slam`'s.
    rows = benchmark_filter(counts=(100, 1000, 2000), repeats=3, timer=StepTimer(0.004))
    assert [r["particles"] for r in rows] == [100, 1000, 2000]
    for r in rows:
        assert r["beams"] == 300 and r["stride"] == 1
        for key in ("ms", "ms_min", "ms_stride7", "ms_stride7_min", "numpy_ms"):
            assert r[key] == pytest.approx(4.0), key
        assert r["beam_evals_per_us"] == pytest.approx(r["particles"] * 300 / 4000.0)
    assert [r["report_ms"] for r in rows] == [11.7, 142.9, None]      # Table IV has 100, 500, 1000
    table = format_benchmark(rows)
    lines = table.splitlines()
    assert lines[2].split()[-1] == f"{11.7 / 4.0:.0f}x" and lines[3].split()[-1] == f"{142.9 / 4.0:.0f}x"
    assert lines[4].split()[-2:] == ["4.0", "-"]                       # no report figure for 2000


def test_update_skips_small_motion_predict_and_posterior(arena):
    cells, origin, res, pose, scan = arena
    pf = ParticleFilter(5000, rng=np.random.default_rng(8), augmented=False)
    with pytest.raises(RuntimeError):
        pf.update(Pose2D(0, 0.0, 0.0, 0.0), scan)             # no map yet
    pf.set_map(cells, origin, res)
    with pytest.raises(RuntimeError):
        pf.update(Pose2D(0, 0.0, 0.0, 0.0), scan)             # not initialised
    # Posterior: weighted mean, circular mean across +-pi, covariance of the spread.
    pf.initialize((1.0, -1.0, math.pi), std=(0.1, 0.2, 0.05), odometry=Pose2D(0, 0.0, 0.0, 0.0))
    assert abs(abs(pf.pose.theta) - math.pi) < 0.01
    assert pf.pose.x == pytest.approx(1.0, abs=0.01) and pf.pose.y == pytest.approx(-1.0, abs=0.02)
    assert np.diag(pf.covariance) == pytest.approx([0.01, 0.04, 0.0025], rel=0.06)
    pf.initialize(pose, odometry=Pose2D(0, 0.0, 0.0, 0.0))
    pf.update(Pose2D(150_000, 0.0, 0.0, 0.0), scan)             # the first update weighs, unmoved
    assert pf.stats["moved"] and pf.stats["beams"] == 300
    before = pf.particles.copy()
    pf.update(Pose2D(300_000, 0.001, 0.0, 0.005), scan)         # below min_dist and min_theta
    assert not pf.stats["moved"] and np.array_equal(pf.particles, before)
    assert pf.predict(Pose2D(450_000, 0.5, 0.0, 0.0))           # action only, from the reference (0, 0, 0)
    assert pf.pose.x == pytest.approx(pose[0] + 0.5 * math.cos(pose[2]), abs=0.01)
    assert pf.pose.y == pytest.approx(pose[1] + 0.5 * math.sin(pose[2]), abs=0.01)
    assert pf.pose.utime == 450_000

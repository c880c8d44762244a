"""Planning: obstacle distance, compiled A*, the Planner and the course's astar_test."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from scipy import ndimage

from botlab.plugins.planning.astar_test import format_astar_test, read_poses_file, run_astar_test
from botlab.plugins.planning import (FAILURE_REASONS, GOAL_IN_CLEARANCE, GOAL_IN_OBSTACLE, GOAL_OFF_MAP, START_IN_CLEARANCE,
                              START_IN_OBSTACLE, START_OFF_MAP, UNREACHABLE, Planner, astar_grid,
                              benchmark_planning, collinear_indices, obstacle_distance, path_is_valid, plan,
                              segment_is_clear, warm_up)
from tests.conftest import shared_file

SQRT2 = math.sqrt(2.0)
MOVES = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
         (-1, -1, SQRT2), (-1, 1, SQRT2), (1, -1, SQRT2), (1, 1, SQRT2)]


@pytest.fixture(scope="module", autouse=True)
def _compiled():
    warm_up()


def dijkstra(free: np.ndarray, start, connectivity: int = 8) -> np.ndarray:
    """Independent reference: distances [cells] from `start` over 8-connected moves without
    corner cutting (or 4-connected), with heapq."""
    h, w = free.shape
    dist = np.full((h, w), np.inf)
    dist[start] = 0.0
    queue = [(0.0, start)]
    moves = MOVES if connectivity == 8 else MOVES[:4]
    while queue:
        d, (r, c) = heapq.heappop(queue)
        if d > dist[r, c]:
            continue
        for dr, dc, cost in moves:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < h and 0 <= nc < w) or not free[nr, nc]:
                continue
            if dr and dc and not (free[r, nc] and free[nr, c]):
                continue
            nd = d + cost
            if nd < dist[nr, nc]:
                dist[nr, nc] = nd
                heapq.heappush(queue, (nd, (nr, nc)))
    return dist


def check_path(free, cells, start, goal, length, connectivity=8):
    assert cells[0] == tuple(start) and cells[-1] == tuple(goal)
    total = 0.0
    for (r0, c0), (r1, c1) in zip(cells, cells[1:]):
        dr, dc = r1 - r0, c1 - c0
        assert max(abs(dr), abs(dc)) == 1, "not a neighbour move"
        assert free[r1, c1]
        if dr and dc:
            assert connectivity == 8
            assert free[r0, c1] and free[r1, c0], "corner cut"
            total += SQRT2
        else:
            total += 1.0
    assert free[cells[0]]
    assert abs(total - length) <= 1e-9


# ---------------------------------------------------------------- A* kernel

def test_astar_grid_is_optimal_against_dijkstra():
    rng = np.random.default_rng(1234)
    problems = found = 0
    for k in range(20):
        free = rng.random((60, 60)) >= rng.uniform(0.1, 0.42)
        cells = np.argwhere(free)
        for _ in range(8):
            s = tuple(int(v) for v in cells[rng.integers(len(cells))])
            ref = dijkstra(free, s)
            for _ in range(3):
                g = tuple(int(v) for v in cells[rng.integers(len(cells))])
                out = astar_grid(free, s, g)
                problems += 1
                if math.isinf(ref[g]):
                    assert out is None
                    continue
                assert out is not None
                found += 1
                path, length = out
                assert abs(length - ref[g]) <= 1e-6
                check_path(free, path, s, g, length)
    assert problems == 480 and found > 250


def test_astar_grid_4_connected_and_edge_cases():
    rng = np.random.default_rng(7)
    for _ in range(10):
        free = rng.random((40, 40)) >= 0.3
        cells = np.argwhere(free)
        s, g = (tuple(int(v) for v in cells[i]) for i in rng.integers(len(cells), size=2))
        ref = dijkstra(free, s, connectivity=4)[g]
        out = astar_grid(free, s, g, connectivity=4)
        assert (out is None) == math.isinf(ref)
        if out is not None:
            assert abs(out[1] - ref) <= 1e-6
            check_path(free, out[0], s, g, out[1], connectivity=4)
    free = np.ones((5, 5), bool)
    assert astar_grid(free, (2, 2), (2, 2)) == ([(2, 2)], 0.0)
    # Two diagonal cells with both orthogonal cells blocked: no corner cutting, no path.
    corner = np.array([[True, False], [False, True]])
    assert astar_grid(corner, (0, 0), (1, 1)) is None
    free[0, 0] = False
    assert astar_grid(free, (0, 0), (4, 4)) is None            # blocked start
    with pytest.raises(ValueError):
        astar_grid(free, (5, 0), (1, 1))
    with pytest.raises(ValueError):
        astar_grid(free, (1, 1), (1, 1), connectivity=6)


def test_astar_grid_4_connected_is_optimal_against_dijkstra():
    # The 4-connected unit-move search has its own open list (two stacks): many problems on
    # non-square grids, searches that reuse the work arrays, starts and goals on the border.
    from botlab.plugins.planning.astar import _NO_EXTRA, workspace
    rng = np.random.default_rng(99)
    problems = found = 0
    for k in range(12):
        h, w = int(rng.integers(2, 50)), int(rng.integers(2, 50))
        free = rng.random((h, w)) >= rng.uniform(0.0, 0.45)
        cells = np.argwhere(free)
        if len(cells) == 0:
            continue
        for _ in range(4):
            s = tuple(int(v) for v in cells[rng.integers(len(cells))])
            ref = dijkstra(free, s, connectivity=4)
            for _ in range(6):
                g = tuple(int(v) for v in cells[rng.integers(len(cells))])
                out = astar_grid(free, s, g, connectivity=4)
                problems += 1
                assert (out is None) == math.isinf(ref[g])
                if out is None:
                    continue
                found += 1
                assert abs(out[1] - ref[g]) <= 1e-6
                check_path(free, out[0], s, g, out[1], connectivity=4)
                # the heap search (taken with per-cell extra costs) agrees when the extra is zero
                path, n_orth, n_diag, cost, _ = workspace(h * w).search(
                    free.view(np.uint8).ravel(), np.zeros(h * w, np.float32), True, h, w, s[0] * w + s[1],
                    g[0] * w + g[1], False)
                assert n_diag == 0 and n_orth == len(path) - 1 and abs(cost - ref[g]) <= 1e-6
    assert problems > 200 and found > 100
    assert _NO_EXTRA.size == 1


def test_segment_is_clear_checks_touched_cells_and_corners():
    free = np.ones((5, 5), bool)
    assert segment_is_clear(free, (0, 0), (4, 4))
    free[1, 2] = False                                            # beside the diagonal's corner
    assert not segment_is_clear(free, (0, 0), (4, 4))
    free = np.ones((5, 5), bool)
    free[1, 1] = False
    assert not segment_is_clear(free, (0, 0), (2, 3))
    assert segment_is_clear(free, (0, 0), (0, 4))


# ---------------------------------------------------------------- obstacle distance

def test_obstacle_distance_matches_edt_and_course_rule():
    rng = np.random.default_rng(3)
    cells = rng.choice(np.array([-100, 0, 50], dtype=np.int8), size=(50, 70), p=[0.9, 0.05, 0.05])
    d = obstacle_distance(cells, 0.05)
    assert d.dtype == np.float32 and d.shape == cells.shape
    ref = ndimage.distance_transform_edt(cells < 0) * 0.05      # unknown (0) counts as obstacle
    assert np.allclose(d, ref, atol=1e-5)
    d2 = obstacle_distance(cells, 0.05, unknown_is_obstacle=False)
    assert np.allclose(d2, ndimage.distance_transform_edt(cells <= 0) * 0.05, atol=1e-5)
    d3 = obstacle_distance(cells, 0.05, unknown_is_obstacle=False, occupied_threshold=60)
    assert np.isinf(d3).all()                                    # nothing above 60
    assert np.isinf(obstacle_distance(np.full((4, 4), -5, np.int8), 0.1)).all()


# ---------------------------------------------------------------- planner

RES = 0.05
ORIGIN = (-2.0, -2.0)


def wall_map(gap_cells: int = 0) -> np.ndarray:
    """80 x 80 free cells (-100) with a 3-cell wall across y rows 39..41, optional gap."""
    cells = np.full((80, 80), -100, dtype=np.int8)
    cells[39:42, :] = 100
    if gap_cells:
        cells[39:42, 20:20 + gap_cells] = -100
    return cells


def test_failure_reasons_each_triggered():
    cells = wall_map()
    p = Planner(robot_radius=0.1)
    seen = {}

    def run(start, goal, grid=cells):
        r = p.plan(grid, ORIGIN, RES, start, goal)
        assert not r.ok and r.poses == [] and r.cells.shape == (0, 2)
        seen[r.reason] = r
        return r

    assert run((-5.0, -1.0), (0.0, -1.0)).reason == START_OFF_MAP
    assert run((0.0, -1.0), (0.0, 2.5)).reason == GOAL_OFF_MAP
    wall_y = ORIGIN[1] + 40.5 * RES
    assert run((0.0, wall_y), (0.0, -1.0)).reason == START_IN_OBSTACLE
    assert run((0.0, -1.0), (0.5, wall_y)).reason == GOAL_IN_OBSTACLE
    near = ORIGIN[1] + 37.5 * RES                                # 2 cells from the wall: d = 0.1 m
    assert run((0.0, near), (0.0, -1.0)).reason == START_IN_CLEARANCE
    assert run((0.0, -1.0), (0.3, near)).reason == GOAL_IN_CLEARANCE
    r = run((0.0, -1.0), (0.0, 1.0))
    assert r.reason == UNREACHABLE
    assert r.expanded == 0                                       # decided by the components, no search
    unknown = np.zeros((80, 80), dtype=np.int8)                  # an all-unknown map
    assert run((0.0, 0.0), (0.5, 0.5), unknown).reason == START_IN_OBSTACLE
    assert set(seen) == set(FAILURE_REASONS)


def test_unreachable_is_o1_after_labeling():
    """The report's narrow-constriction case: a gap too narrow for the clearance. A search would
    expand the start's whole side; the planner answers from the component labels."""
    cells = wall_map(gap_cells=3)                               # 0.15 m gap < 2 x 0.1 m radius
    p = Planner(robot_radius=0.1)
    p.set_map(cells, ORIGIN, RES, version=1)
    r = p.plan(cells, ORIGIN, RES, (0.0, -1.0), (0.0, 1.0), version=1)
    assert r.reason == UNREACHABLE and r.expanded == 0 and r.prepare_us == 0.0
    side = int((p.traversable[:39]).sum())
    assert side > 2000                                           # what a search would have expanded
    assert astar_grid(p.traversable, r.start_cell, r.goal_cell) is None
    wide = wall_map(gap_cells=10)
    ok = p.plan(wide, ORIGIN, RES, (0.0, -1.0), (0.0, 1.0), version=2)
    assert ok.ok and ok.prepare_us > 0 and ok.expanded < side


def test_map_products_cached_per_version_and_content():
    cells = wall_map(gap_cells=10)
    p = Planner()
    assert p.set_map(cells, ORIGIN, RES, version=3) > 0
    assert p.set_map(cells, ORIGIN, RES, version=3) == 0.0
    assert p.set_map(cells, ORIGIN, RES, version=4) > 0
    assert p.set_map(cells, (0.0, 0.0), RES, version=4) > 0      # geometry is part of the key
    assert p.set_map(cells.copy(), (0.0, 0.0), RES) > 0
    assert p.set_map(cells.copy(), (0.0, 0.0), RES) == 0.0        # same content, no version
    changed = cells.copy()
    changed[10, 10] = 100
    assert p.set_map(changed, (0.0, 0.0), RES) > 0


def room_map(seed: int) -> np.ndarray:
    """A 100 x 100 map: free, with random occupied boxes and a patch of unknown."""
    rng = np.random.default_rng(seed)
    cells = np.full((100, 100), -80, dtype=np.int8)
    for _ in range(14):
        r, c = rng.integers(0, 95, size=2)
        hh, ww = rng.integers(1, 14, size=2)
        cells[r:r + hh, c:c + ww] = 90
    cells[70:80, 5:15] = 0
    return cells


def random_free_points(planner, cells, rng, n):
    trav = np.argwhere(planner.traversable)
    idx = rng.integers(len(trav), size=n)
    return [(ORIGIN[0] + (c + rng.random()) * RES, ORIGIN[1] + (r + rng.random()) * RES) for r, c in trav[idx]]


@pytest.mark.parametrize("cost_form", ["course", "inverse", "none"])
def test_clearance_respected_and_simplification_keeps_validity(cost_form):
    rng = np.random.default_rng(11)
    radius = 0.1
    for seed in range(3):
        cells = room_map(seed)
        obstacle_centres = np.argwhere(cells >= 0)[:, ::-1] * RES + np.array(ORIGIN) + RES / 2   # (x, y)
        planners = {mode: Planner(robot_radius=radius, cost_form=cost_form, simplify=mode != "raw",
                                  shortcut=mode == "shortcut") for mode in ("raw", "collinear", "shortcut")}
        for p in planners.values():
            p.set_map(cells, ORIGIN, RES, version=0)
        pts = random_free_points(planners["raw"], cells, rng, 24)
        n_ok = 0
        for s, g in zip(pts[::2], pts[1::2]):
            results = {m: p.plan(cells, ORIGIN, RES, s, g, version=0) for m, p in planners.items()}
            assert len({r.ok for r in results.values()}) == 1
            if not results["raw"].ok:
                assert results["raw"].reason == UNREACHABLE
                continue
            n_ok += 1
            raw = results["raw"]
            assert len(raw.poses) == len(raw.cells) or len(raw.cells) == 1
            for mode, r in results.items():
                xy = np.array([[q.x, q.y] for q in r.poses])
                assert (xy[0] == s).all() and (xy[-1] == g).all()
                d = np.sqrt(((xy[:, None, :] - obstacle_centres[None]) ** 2).sum(-1)).min(axis=1)
                assert d.min() > radius - RES * SQRT2 / 2           # endpoints anywhere in their cells
                # The poses' cells keep the clearance exactly (the endpoints lie in their cells).
                cc = np.floor((xy - np.array(ORIGIN)) / RES).astype(int)
                centres = (cc + 0.5) * RES + np.array(ORIGIN)
                dc = np.sqrt(((centres[:, None, :] - obstacle_centres[None]) ** 2).sum(-1)).min(axis=1)
                assert dc.min() > radius
                assert path_is_valid(r.poses, cells, ORIGIN, RES, radius)
                assert abs(r.length_m - np.hypot(*np.diff(xy, axis=0).T).sum()) < 1e-9
                for a, b in zip(r.poses, r.poses[1:]):            # headings along the path
                    if (a.x, a.y) != (b.x, b.y):
                        assert abs(math.remainder(a.theta - math.atan2(b.y - a.y, b.x - a.x), 2 * math.pi)) < 1e-9
                if mode == "shortcut":                             # segments keep the clearance too
                    for a, b in zip(xy[:-1], xy[1:]):
                        t = np.linspace(0.0, 1.0, 50)[:, None]
                        samples = a + t * (b - a)
                        ds = np.sqrt(((samples[:, None, :] - obstacle_centres[None]) ** 2).sum(-1)).min()
                        assert ds > radius - RES * SQRT2 / 2
            assert len(results["collinear"].poses) <= len(raw.poses)
            assert len(results["shortcut"].poses) <= len(results["collinear"].poses) + 1
            assert results["shortcut"].length_m <= results["collinear"].length_m + 1e-9
            raw_xy = {(q.x, q.y) for q in raw.poses}
            assert all((q.x, q.y) in raw_xy for q in results["collinear"].poses)
            assert results["collinear"].length_m <= raw.length_m + 1e-9
        assert n_ok >= 5


def test_no_cost_plan_is_shortest_on_the_traversable_cells():
    cells = room_map(5)
    rng = np.random.default_rng(2)
    p = Planner(robot_radius=0.1, cost_form="none")
    p.set_map(cells, ORIGIN, RES)
    for s, g in zip(*[iter(random_free_points(p, cells, rng, 20))] * 2):
        r = p.plan(cells, ORIGIN, RES, s, g)
        ref = astar_grid(p.traversable, r.start_cell, r.goal_cell)
        assert (ref is None) == (not r.ok)
        if ref is not None:
            assert abs(r.cost - ref[1] * RES) < 1e-6
            assert r.cells.tolist()[0] == list(ref[0][0]) and r.cells.tolist()[-1] == list(ref[0][-1])


def test_poses_headings_goal_theta_and_same_cell():
    cells = np.full((40, 40), -50, dtype=np.int8)
    r = plan(cells, (0.0, 0.0), 0.1, (0.55, 0.55, 1.0), (3.05, 0.55, -2.0))
    assert r.ok and r.reason == "ok"
    assert len(r.poses) == 2 and r.poses[0].theta == pytest.approx(0.0) and r.poses[-1].theta == -2.0
    assert r.length_m == pytest.approx(2.5)
    same = plan(cells, (0.0, 0.0), 0.1, (1.01, 1.01), (1.09, 1.02))
    assert same.ok and len(same.poses) == 2 and len(same.cells) == 1
    assert path_is_valid(same.poses, cells, (0.0, 0.0), 0.1)
    with pytest.raises(ValueError):
        Planner(cost_form="quadratic")
    with pytest.raises(ValueError):
        Planner(robot_radius=-0.1)


def test_path_is_valid_is_the_course_rule():
    cells = np.full((20, 20), -10, dtype=np.int8)
    cells[10, 10] = 5
    o, res = (0.0, 0.0), 0.05
    at = lambda r, c: (o[0] + (c + 0.5) * res, o[1] + (r + 0.5) * res)   # noqa: E731
    assert not path_is_valid([at(2, 2)], cells, o, res)                  # fewer than 2 poses
    assert path_is_valid([at(2, 2), at(3, 3)], cells, o, res)
    assert not path_is_valid([at(2, 2), at(10, 12)], cells, o, res)      # 2 cells: inside the circle
    assert not path_is_valid([at(2, 2), at(11, 11)], cells, o, res)      # sqrt(2) cells
    assert path_is_valid([at(2, 2), at(11, 12)], cells, o, res)          # sqrt(5) cells > 2
    cells[10, 10] = 0                                                    # unknown is not occupied here
    assert path_is_valid([at(2, 2), at(10, 11)], cells, o, res)
    assert path_is_valid([(-1.0, -1.0), at(0, 0)], cells, o, res)        # beyond the grid counts free


# ---------------------------------------------------------------- the course's astar_test

class StepClock:
    """An injected clock [ns] that advances `step_ns` at every reading: each timed call then
    lasts exactly one step, however busy the machine."""

    def __init__(self, step_ns: int):
        self.now, self.step_ns = 0, step_ns

    def __call__(self) -> int:
        self.now += self.step_ns
        return self.now


def test_course_astar_tests_pass_and_every_plan_is_timed():
    # How fast they are (each under 5 ms) is `botlab bench planning`'s target `course_ms`; here
    # the clock is injected, so the times are the clock's and the buckets can be counted.
    directory = shared_file("botlab/astar/narrow.map").parent
    result = run_astar_test(directory, robot_radius=0.1, repeats=2, clock=StepClock(1500))
    names = [t["name"] for t in result["tests"]]
    assert names == ["empty", "filled", "narrow", "wide", "convex", "maze"]
    assert result["passed"], format_astar_test(result)
    assert result["problems"] == 27 and result["correct"] == 27
    for t in result["tests"]:
        assert all(prob["times_us"] == [1.5, 1.5] for prob in t["problems"]), t["name"]
        found = sum(2 for prob in t["problems"] if prob["found"])
        assert (t["success_us"] or {"count": 0})["count"] == found
        assert (t["fail_us"] or {"count": 0})["count"] == 2 * len(t["problems"]) - found
    narrow = result["tests"][2]["problems"]
    assert narrow[2]["reason"] == UNREACHABLE and narrow[2]["expanded"] == 0
    assert result["tests"][1]["success_us"] is None                      # filled: nothing found
    text = format_astar_test(result)
    assert "narrow" in text and "27/27" in text


def test_poses_file_errors(tmp_path):
    good = tmp_path / "a_poses.txt"
    good.write_text("2\n0 0 1 1 1\n-1 0 0 0 0\n")
    assert read_poses_file(good) == [(0, 0, 1, 1, True), (-1, 0, 0, 0, False)]
    bad = tmp_path / "b_poses.txt"
    bad.write_text("2\n0 0 1 1 1\n0.5 0 0 0\n")                          # the missing flag of a known copy
    with pytest.raises(ValueError, match=":3:"):
        read_poses_file(bad)
    short = tmp_path / "c_poses.txt"
    short.write_text("3\n0 0 1 1 1\n")
    with pytest.raises(ValueError, match="says 3"):
        read_poses_file(short)


def test_benchmark_smoke():
    result = benchmark_planning(course_dir=None, size=64, densities=(0.2,), mazes=1, problems=2, repeats=1)
    assert [g["name"] for g in result["grids"]] == ["random 0.2 64x64", "maze 0 64x64"]
    assert result["summary"]["costs_equal"]
    for g in result["grids"]:
        assert len(g["problems"]) == 2 and g["medians_us"]["ours_us"] > 0


def test_collinear_indices():
    rows = [0, 1, 2, 3, 3, 3, 4]
    cols = [0, 1, 2, 3, 4, 5, 6]
    assert collinear_indices(rows, cols).tolist() == [0, 3, 5, 6]


def test_a_map_inside_much_unknown_plans_as_the_map_alone():
    # The planner works on the known part of a map only (the rest is obstacle): the same room
    # inside a large unknown grid must give the same path, cell for cell, shifted.
    rng = np.random.default_rng(4)
    room = np.full((40, 50), -20, np.int8)
    room[0, :] = room[-1, :] = room[:, 0] = room[:, -1] = 90
    room[rng.random(room.shape) < 0.04] = 90
    room[3:8, 3:8] = room[32:37, 42:47] = -20          # room around the start and the goal
    big = np.zeros((400, 300), np.int8)
    big[200:240, 100:150] = room
    res = 0.05
    small = Planner(robot_radius=0.05).plan(room, (0.0, 0.0), res, (0.275, 0.275), (2.225, 1.725))
    large_planner = Planner(robot_radius=0.05)
    large = large_planner.plan(big, (-5.0, -10.0), res, (-5.0 + 5.275, -10.0 + 10.275),
                               (-5.0 + 7.225, -10.0 + 11.725))
    assert small.ok and large.ok
    assert np.array_equal(large.cells, small.cells + [200, 100])
    assert large.cost == pytest.approx(small.cost) and large.expanded == small.expanded
    assert large_planner.traversable.shape == big.shape and large_planner.traversable[:200].sum() == 0
    start = (-5.0 + 5.275, -10.0 + 10.275)
    for goal, reason in (((-4.9, -9.9), "goal in an obstacle"), ((99.0, 0.0), "goal off the map")):
        assert large_planner.plan(big, (-5.0, -10.0), res, start, goal).reason == reason

"""`benchmark_planning`: A* timings against pyastar2d and networkx in the same run.

Grids: the course's A* maps (a directory of NAME.map + NAME_poses.txt, skipped when absent;
the mask is the planner's traversable cells for the robot radius, the problems are the course's
problems that have a path), and generated `size` x `size` grids with a fixed seed: random
obstacles at a few densities and a perfect maze (numpy only). Problems on generated grids join
two cells of the largest connected free region at least size/2 apart (Chebyshev).

Peers, on the same masks and problems:

* networkx `astar_path` on an 8-connected graph without corner cutting (edges 1 and sqrt(2)),
  octile heuristic: the same model as `astar_grid`; path costs must agree to 1e-6. The graph is
  built once per grid, outside the timing.
* pyastar2d (C++): its diagonal moves cost the same as orthogonal ones (the target cell's weight)
  and cut corners, so its 8-connected paths solve a different problem. Costs are compared on the
  4-connected unit-cost model (ours with `connectivity=4` against `allow_diagonal=False`);
  its 8-connected time is shown for reference only. The model is checked at run time.

Times are per call [us] (`astar_grid` including its argument checks and array views; pyastar2d
including its wrapper's weight checks and copy), the median of `repeats` runs for the compiled
searches and one run for networkx. Ratios are peer median / our median (> 1: we are faster).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from .astar import astar_grid, warm_up

__all__ = ["benchmark_planning", "format_planning_benchmark", "maze_grid", "random_grid"]

_SQRT2 = math.sqrt(2.0)


def random_grid(size: int = 512, density: float = 0.2, seed: int = 0) -> np.ndarray:
    """bool (size, size) free mask with each cell an obstacle with probability `density`."""
    rng = np.random.default_rng(seed)
    return rng.random((size, size)) >= density


def maze_grid(size: int = 512, corridor: int = 3, wall: int = 1, seed: int = 0) -> np.ndarray:
    """bool (size, size) free mask of a perfect maze (randomised depth-first search): corridors
    `corridor` cells wide between walls `wall` cells thick; cells beyond the last maze cell are
    walls."""
    rng = np.random.default_rng(seed)
    pitch = corridor + wall
    m = (size - wall) // pitch
    if m < 1:
        raise ValueError(f"size {size} too small for corridor {corridor} and wall {wall}")
    free = np.zeros((size, size), dtype=bool)

    def origin(i):
        return wall + i * pitch

    visited = np.zeros((m, m), dtype=bool)
    stack = [(0, 0)]
    visited[0, 0] = True
    free[origin(0):origin(0) + corridor, origin(0):origin(0) + corridor] = True
    steps = ((0, 1), (1, 0), (0, -1), (-1, 0))
    while stack:
        i, j = stack[-1]
        options = [(i + di, j + dj) for di, dj in steps
                   if 0 <= i + di < m and 0 <= j + dj < m and not visited[i + di, j + dj]]
        if not options:
            stack.pop()
            continue
        ni, nj = options[int(rng.integers(len(options)))]
        visited[ni, nj] = True
        r0, c0 = origin(min(i, ni)), origin(min(j, nj))
        r1, c1 = origin(max(i, ni)) + corridor, origin(max(j, nj)) + corridor
        free[r0:r1, c0:c1] = True          # the new cell and the wall between them
        stack.append((ni, nj))
    return free


def _far_pairs(free: np.ndarray, n: int, rng: np.random.Generator, min_sep: int) -> list:
    """`n` (start, goal) cell pairs in the largest 4-connected free component, >= min_sep apart."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(free.astype(np.uint8), connectivity=4)
    if count < 2:
        return []
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    rows, cols = np.nonzero(labels == big)
    pairs = []
    for _ in range(200 * n):
        a, b = rng.integers(rows.size, size=2)
        if max(abs(rows[a] - rows[b]), abs(cols[a] - cols[b])) >= min_sep:
            pairs.append(((int(rows[a]), int(cols[a])), (int(rows[b]), int(cols[b]))))
            if len(pairs) == n:
                break
    return pairs


def _nx_graph(nx, free: np.ndarray):
    """8-connected graph without corner cutting over the free cells; nodes (row, col)."""
    g = nx.Graph()
    rows, cols = np.nonzero(free)
    g.add_nodes_from(zip(rows.tolist(), cols.tolist()))
    f = free

    def add(mask, dr, dc, weight):
        r, c = np.nonzero(mask)
        g.add_weighted_edges_from(zip(zip(r.tolist(), c.tolist()), zip((r + dr).tolist(), (c + dc).tolist()),
                                      [weight] * r.size))

    add(f[:, :-1] & f[:, 1:], 0, 1, 1.0)
    add(f[:-1, :] & f[1:, :], 1, 0, 1.0)
    square = f[:-1, :-1] & f[1:, 1:] & f[:-1, 1:] & f[1:, :-1]
    add(square, 1, 1, _SQRT2)
    r, c = np.nonzero(square)                                  # anti-diagonal (r, c+1) - (r+1, c)
    g.add_weighted_edges_from(zip(zip(r.tolist(), (c + 1).tolist()), zip((r + 1).tolist(), c.tolist()),
                                  [_SQRT2] * r.size))
    return g


def _octile(a, b):
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    return (max(dr, dc) - min(dr, dc)) + _SQRT2 * min(dr, dc)


def _pyastar_model(pyastar2d) -> dict:
    """What pyastar2d's 8-connected mode does: corner cutting, diagonal move cost."""
    w = np.ones((2, 2), dtype=np.float32)
    w[0, 1] = w[1, 0] = np.inf
    cuts = pyastar2d.astar_path(w, (0, 0), (1, 1), allow_diagonal=True) is not None
    p = pyastar2d.astar_path(np.ones((5, 5), dtype=np.float32), (0, 0), (4, 2), allow_diagonal=True)
    return {"corner_cutting": bool(cuts), "diagonal_cost": 1.0 if p is not None and len(p) == 5 else None}


def _version(name: str):
    try:
        from importlib.metadata import version
        return version(name)
    except Exception:                                          # noqa: BLE001 - any metadata problem
        return None


def _timed(clock, repeats, fn):
    times, out = [], None
    for _ in range(repeats):
        t0 = clock()
        out = fn()
        times.append((clock() - t0) * 1e6)
    return float(np.median(times)), out


def _bench_grid(name, free, pairs, clock, repeats, nx, pyastar2d, extra=None) -> dict:
    rows = []
    graph = None
    graph_s = None
    if nx is not None and pairs:
        t0 = clock()
        graph = _nx_graph(nx, free)
        graph_s = clock() - t0
    weights = None
    if pyastar2d is not None:
        weights = np.where(free, np.float32(1.0), np.float32(np.inf)).astype(np.float32)
    for k, (s, g) in enumerate(pairs):
        row: dict = {"start": list(s), "goal": list(g)}
        row["ours_us"], out = _timed(clock, repeats, lambda: astar_grid(free, s, g))
        row["ours_length"] = None if out is None else float(out[1])
        row["ours_cells"] = None if out is None else len(out[0])
        if graph is not None:
            try:
                row["networkx_us"], p = _timed(clock, 1, lambda: nx.astar_path(graph, s, g, heuristic=_octile,
                                                                                weight="weight"))
                row["networkx_length"] = float(nx.path_weight(graph, p, weight="weight"))
            except nx.NetworkXNoPath:
                row["networkx_length"] = None
            row["networkx_equal"] = _equal(row["ours_length"], row["networkx_length"])
        if weights is not None:
            row["ours4_us"], out4 = _timed(clock, repeats, lambda: astar_grid(free, s, g, connectivity=4))
            row["ours4_length"] = None if out4 is None else float(out4[1])
            row["pyastar2d4_us"], p4 = _timed(clock, repeats, lambda: pyastar2d.astar_path(weights, s, g,
                                                                                         allow_diagonal=False))
            row["pyastar2d4_length"] = None if p4 is None else float(len(p4) - 1)
            row["pyastar2d4_equal"] = _equal(row["ours4_length"], row["pyastar2d4_length"])
            row["pyastar2d8_us"], p8 = _timed(clock, repeats, lambda: pyastar2d.astar_path(weights, s, g,
                                                                                         allow_diagonal=True))
            row["pyastar2d8_moves"] = None if p8 is None else int(len(p8) - 1)
        if extra is not None:
            row.update(extra(k))
        rows.append(row)

    def med(key):
        vals = [r[key] for r in rows if r.get(key) is not None]
        return float(np.median(vals)) if vals else None

    medians = {k: med(k) for k in ("ours_us", "networkx_us", "ours4_us", "pyastar2d4_us", "pyastar2d8_us",
                                   "planner_us")}
    medians = {k: v for k, v in medians.items() if v is not None}
    ratios = {}
    if "networkx_us" in medians:
        ratios["networkx_over_ours"] = medians["networkx_us"] / medians["ours_us"]
    if "pyastar2d4_us" in medians:
        ratios["pyastar2d4_over_ours4"] = medians["pyastar2d4_us"] / medians["ours4_us"]
        ratios["pyastar2d8_over_ours8_different_model"] = medians["pyastar2d8_us"] / medians["ours_us"]
    equal = {}
    for key in ("networkx_equal", "pyastar2d4_equal"):
        vals = [r[key] for r in rows if key in r]
        if vals:
            equal[key] = all(vals)
    return {"name": name, "shape": list(free.shape), "free_fraction": float(free.mean()), "problems": rows,
            "medians_us": medians, "ratios": ratios, "costs_equal": equal, "networkx_graph_s": graph_s}


def _equal(a, b) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and abs(a - b) <= 1e-6)


def _course_grids(directory: Path, robot_radius: float):
    """(name, traversable mask, pairs, planner timing function) for each course map with problems."""
    from botlab.plugins.mapping import OccupancyGrid            # reading the course maps only

    from .planner import Planner
    out = []
    names = ("empty", "filled", "narrow", "wide", "convex", "maze")
    for name in names:
        map_path, poses_path = directory / f"{name}.map", directory / f"{name}_poses.txt"
        if not (map_path.exists() and poses_path.exists()):
            continue
        grid = OccupancyGrid.load(map_path)
        planner = Planner(robot_radius=robot_radius)
        planner.set_map(grid.cells, grid.origin, grid.resolution, version=grid.version)
        tokens = poses_path.read_text().split()
        n = int(tokens[0])
        vals = [float(t) for t in tokens[1:1 + 5 * n]]
        pairs, points = [], []
        for i in range(n):
            sx, sy, gx, gy, should = vals[5 * i:5 * i + 5]
            res = planner.plan(grid.cells, grid.origin, grid.resolution, (sx, sy), (gx, gy), version=grid.version)
            if should and res.ok:
                pairs.append((res.start_cell, res.goal_cell))
                points.append(((sx, sy), (gx, gy)))
        out.append((f"course {name}", planner.traversable.copy(), pairs, planner, grid, points))  # type: ignore[union-attr]  # set_map() above built it
    return out


def benchmark_planning(course_dir: str | Path | None = None, size: int = 512,
                       densities: tuple[float, ...] = (0.1, 0.2, 0.3), mazes: int = 1, problems: int = 5,
                       seed: int = 0, repeats: int = 3, peers: bool = True, robot_radius: float = 0.1,
                       clock: Callable[[], float] = time.perf_counter) -> dict:
    """Time `astar_grid` and its peers on the course grids (from `course_dir`, when given and
    present) and on generated `size` x `size` grids (random obstacles at `densities`, `mazes`
    mazes), `problems` problems per generated grid, fixed `seed`. See the module docstring.

    Returns {"grids": [{"name", "shape", "free_fraction", "problems": [per-problem times [us]
    and lengths [cells]], "medians_us", "ratios", "costs_equal", "networkx_graph_s"}],
    "summary": medians and ratios over all generated grids, "peers": versions (None when not
    installed or `peers` is False), "pyastar2d_model", "notes"}.
    """
    warm_up()
    nx = pyastar2d = None
    if peers:
        try:
            import networkx as nx  # type: ignore[no-redef]  # None when not installed
        except ImportError:
            nx = None
        try:
            import pyastar2d  # type: ignore[no-redef]  # as above
        except ImportError:
            pyastar2d = None
    notes = []
    model = _pyastar_model(pyastar2d) if pyastar2d is not None else None
    if model is not None:
        cutting = "allowed" if model["corner_cutting"] else "not allowed"
        notes.append(f"pyastar2d 8-connected: corner cutting {cutting}, "
                     f"diagonal move cost {model['diagonal_cost']} (ours: no corner cutting, sqrt(2)); its paths "
                     "solve another problem, so costs are compared 4-connected (unit moves) and its 8-connected "
                     "time is for reference only")
    if peers and nx is None:
        notes.append("networkx not installed: no networkx peer")
    if peers and pyastar2d is None:
        notes.append("pyastar2d not installed: no pyastar2d peer")
    grids = []
    if course_dir is not None and Path(course_dir).is_dir():
        for name, mask, pairs, planner, grid, points in _course_grids(Path(course_dir), robot_radius):
            def planner_time(k, planner=planner, grid=grid, points=points):
                t, _ = _timed(clock, repeats, lambda: planner.plan(grid.cells, grid.origin, grid.resolution,
                                                                   points[k][0], points[k][1], version=grid.version))
                return {"planner_us": t}
            entry = _bench_grid(name, mask, pairs, clock, repeats, nx, pyastar2d, extra=planner_time)
            if not pairs:
                entry["note"] = "no problem with a path"
            grids.append(entry)
    elif course_dir is not None:
        notes.append(f"course grids skipped: {course_dir} not found")
    rng = np.random.default_rng(seed)
    generated = [(f"random {d:g}", random_grid(size, d, seed=seed + i)) for i, d in enumerate(densities)]
    generated += [(f"maze {k}", maze_grid(size, seed=seed + 100 + k)) for k in range(mazes)]
    for name, free in generated:
        grids.append(_bench_grid(f"{name} {size}x{size}", free, _far_pairs(free, problems, rng, size // 2),
                                 clock, repeats, nx, pyastar2d))
    gen = [g for g in grids if not g["name"].startswith("course")]
    summary = {}
    for key in ("ours_us", "networkx_us", "ours4_us", "pyastar2d4_us", "pyastar2d8_us"):
        vals = [r[key] for g in gen for r in g["problems"] if r.get(key) is not None]
        if vals:
            summary[f"median_{key}"] = float(np.median(vals))
    if "median_networkx_us" in summary:
        summary["networkx_over_ours"] = summary["median_networkx_us"] / summary["median_ours_us"]
    if "median_pyastar2d4_us" in summary:
        summary["pyastar2d4_over_ours4"] = summary["median_pyastar2d4_us"] / summary["median_ours4_us"]
        summary["pyastar2d8_over_ours8_different_model"] = summary["median_pyastar2d8_us"] / summary["median_ours_us"]
    summary["costs_equal"] = all(v for g in grids for v in g["costs_equal"].values())
    return {"bench": "planning", "size": size, "seed": seed, "repeats": repeats, "grids": grids, "summary": summary,
            "peers": {"networkx": _version("networkx") if nx is not None else None,
                      "pyastar2d": _version("pyastar2d") if pyastar2d is not None else None},
            "pyastar2d_model": model, "notes": notes}


def format_planning_benchmark(result: dict) -> str:
    """A table of `benchmark_planning`'s medians [us] and ratios (peer / ours)."""
    def f(v):
        return "-" if v is None else (f"{v:.0f}" if v >= 100 else f"{v:.1f}")

    def eq(g, key):
        v = g["costs_equal"].get(key)
        return "-" if v is None else ("=" if v else "DIFF")

    head = (f"{'grid':<22} {'n':>2} {'ours8':>8} {'networkx':>9} {'nx/ours':>8} {'cost':>4}  "
            f"{'ours4':>7} {'pyastar4':>8} {'py/ours':>7} {'cost':>4}  {'pyastar8*':>9} {'planner':>8}")
    lines = [f"planning bench (A* median wall-time us per problem; {result['repeats']} repeats, seed {result['seed']})",
             head, "-" * len(head)]
    for g in result["grids"]:
        m, r = g["medians_us"], g["ratios"]
        lines.append(f"{g['name']:<22} {len(g['problems']):>2} {f(m.get('ours_us')):>8} {f(m.get('networkx_us')):>9} "
                     f"{f(r.get('networkx_over_ours')):>8} {eq(g, 'networkx_equal'):>4}  {f(m.get('ours4_us')):>7} "
                     f"{f(m.get('pyastar2d4_us')):>8} {f(r.get('pyastar2d4_over_ours4')):>7} "
                     f"{eq(g, 'pyastar2d4_equal'):>4}  {f(m.get('pyastar2d8_us')):>9} {f(m.get('planner_us')):>8}")
    s = result["summary"]
    lines.append(f"generated grids: ours8 {f(s.get('median_ours_us'))} us, "
                 f"networkx {f(s.get('median_networkx_us'))} us "
                 f"(x{f(s.get('networkx_over_ours'))}); ours4 {f(s.get('median_ours4_us'))} us, pyastar2d "
                 f"{f(s.get('median_pyastar2d4_us'))} us (x{f(s.get('pyastar2d4_over_ours4'))}); "
                 f"costs {'all equal' if s.get('costs_equal') else 'DIFFER'}")
    lines.append("* pyastar2d 8-connected uses its own model (time for reference only); planner = full "
                 "Planner.plan with the course cost")
    lines.extend(f"note: {n}" for n in result["notes"])
    peers = ", ".join(f"{k} {v}" for k, v in result["peers"].items() if v)
    if peers:
        lines.append(f"peers: {peers}")
    return "\n".join(lines)

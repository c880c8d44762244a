"""`botlab bench planning`: A* against networkx and pyastar2d on the same problems (their path
costs must agree), and the course's astar_test (plugins.planning.astar_test): every problem
correct, each planned within 5 ms; beside them (figures only) `find_frontiers` on the course grid.

Every bench returns (payload, human text) with `missed` (one sentence per missed target) and
`meets_targets` (behaviors.bench.targets), and takes its targets as overrides (`targets={...}`,
or `--target NAME=VALUE` on the command line, where `botlab bench` exits 1 on a miss).
"""

from __future__ import annotations

import time

import numpy as np

from .targets import Target, judge, report, resolve, verdict

PLANNING_TARGETS = (
    Target("cost_mismatches", 0, "<=", "problems",
           "path costs that differ from networkx's (8-connected) or pyastar2d's (4-connected) on the same problem"),
    Target("course_wrong", 0, "<=", "problems", "course astar_test problems not correct (report Table VI's tests)"),
    Target("course_ms", 5.0, "<", "ms",
           "slowest course astar_test problem, median wall time of 3 Planner.plan calls"),
)


def _frontier_grids() -> tuple:
    """The course grid (800 x 800 cells of 0.025 m, origin (-10, -10) m) two ways: a maze-sized
    known area (3 x 3 m, a serpentine of 0.6 m corridors, 2 doors), and the worst case: free
    space over the whole grid, half of it known, with 300 scattered wall stubs (seed 1)."""
    free, wall = -60, 90                                  # log-odds of a free and a wall cell
    maze = np.zeros((800, 800), np.int8)
    maze[400:520, 400:520] = wall
    maze[401:519, 401:519] = free
    for i, r in enumerate(range(424, 520, 24)):
        if i % 2 == 0:
            maze[r, 401:490] = wall
        else:
            maze[r, 430:519] = wall
    maze[440:470, 519] = free
    maze[519, 420:450] = free
    rng = np.random.default_rng(1)
    full = np.full((800, 800), free, np.int8)
    full[:, 400:] = 0
    for r, c in rng.integers(0, 790, size=(300, 2)):
        full[r:r + 8, c:c + 2] = wall
    return maze, full


def bench_frontiers(repeats: int = 15) -> dict:
    """Median wall time [ms] of `find_frontiers` on the course grid (figures only: no target)."""
    from botlab.plugins.exploration import find_frontiers
    maze, full = _frontier_grids()
    cases = {"maze_3x3_known_ms": lambda: find_frontiers(maze, (-10.0, -10.0), 0.025, clearance=0.1,
                                                         robot_xy=(1.5, 1.5)),
             "half_known_grid_ms": lambda: find_frontiers(full, (-10.0, -10.0), 0.025, clearance=0.1,
                                                          robot_xy=(-5.0, 0.0)),
             "half_known_grid_bare_ms": lambda: find_frontiers(full, (-10.0, -10.0), 0.025)}
    out = {}
    for name, fn in cases.items():
        found = fn()                                      # compiled kernels loaded
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        out[name] = round(1e3 * float(np.median(times)), 3)
        out[name.replace("_ms", "_frontiers")] = len(found)
    return out


def default_astar_folder():
    """The course's A* test grids: $BOTLAB_SHARED_DATA/botlab/astar, or ../shared/data beside the checkout (a Path)."""
    import os
    from pathlib import Path
    root = os.environ.get("BOTLAB_SHARED_DATA")
    base = Path(root) if root else Path(__file__).resolve().parents[3] / "shared" / "data"   # beside the checkout
    return base / "botlab" / "astar"


def bench_planning(data: str | None, targets: dict | None = None, frontier_repeats: int = 15,
                   **options) -> tuple[dict, str]:
    """A* against its peers on generated grids and the course grids of `data` (default
    ../shared/data/botlab/astar), the course's astar_test, and `find_frontiers` timed
    `frontier_repeats` times. `options` go to `benchmark_planning` (size, densities, problems,
    repeats, ...)."""
    from pathlib import Path
    from botlab.plugins.planning.bench import benchmark_planning, format_planning_benchmark
    from botlab.plugins.planning.astar_test import run_astar_test
    wanted = resolve(PLANNING_TARGETS, targets)
    folder = Path(data) if data else default_astar_folder()
    course = str(folder) if folder.is_dir() else None
    result = benchmark_planning(course, **options)
    compared = [r[k] for g in result["grids"] for r in g["problems"] for k in ("networkx_equal", "pyastar2d4_equal")
                if k in r]
    figures = {"cost_mismatches": sum(1 for v in compared if not v) if compared else None}
    astar = None
    if course is not None:
        try:
            astar = run_astar_test(folder, robot_radius=0.1, repeats=3)
        except (ValueError, FileNotFoundError) as e:
            result["notes"].append(f"course astar_test not run: {e}")
    if astar is not None:
        import statistics
        slowest = max((statistics.median(p["times_us"]) for t in astar["tests"] for p in t["problems"]), default=None)
        figures["course_wrong"] = astar["problems"] - astar["correct"]
        figures["course_ms"] = None if slowest is None else slowest / 1000.0
        result["astar_test"] = {"directory": astar["directory"], "problems": astar["problems"],
                                "correct": astar["correct"], "repeats": astar["repeats"],
                                "slowest_median_ms": figures["course_ms"],
                                "tests": {t["name"]: {"passed": t["passed"], "success_us": t["success_us"],
                                                      "fail_us": t["fail_us"]} for t in astar["tests"]}}
    elif course is None:
        result["notes"].append(f"course grids not found in {folder}: the astar_test targets are not measured")
    result["frontiers"] = bench_frontiers(repeats=frontier_repeats)
    missed = judge(wanted, figures)
    payload = {**result, "bench": "planning", **report(wanted, figures, missed)}
    human = format_planning_benchmark(result)
    f = result["frontiers"]
    human += (f"\nfind_frontiers on the 800 x 800 course grid (median wall time): maze-sized known area "
              f"{f['maze_3x3_known_ms']:.2f} ms; whole grid free, half known {f['half_known_grid_ms']:.2f} ms with "
              f"clearance and reachability, {f['half_known_grid_bare_ms']:.2f} ms without")
    if astar is not None:
        human += (f"\ncourse astar_test: {astar['correct']}/{astar['problems']} correct; slowest problem "
                  f"{figures['course_ms']:.2f} ms (wall, median of {astar['repeats']} plans)")
    return payload, human + "\n" + verdict(wanted, missed)

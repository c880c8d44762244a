"""The course's astar_test over its A* grids (report Table VI): what `botlab astar-test DIR` runs
and `botlab bench planning` judges (`run_astar_test`, `format_astar_test`).

For every `NAME.map` with a `NAME_poses.txt` beside it (first token N, then N lines
`start_x start_y goal_x goal_y should_exist` [m]), each problem is planned as the course's
astar_test does (mbot_autonomy/src/planning/astar_test.cpp, see
shared/reference/botlab_data_formats.md section d): a planner with robot radius 0.1 m,
minDistanceToObstacle = radius, maxDistanceWithCost = 10 x radius, exponent 1, the map set once
per test (not timed, like `setMap`), each `plan` call timed [us]. A call whose path has more than
one pose goes to the "success" timing bucket, any other to the "fail" bucket. A problem is
correct when (a path was found, should_exist = 1, its last pose lies in the goal's cell and the
path is valid by the course rule) or (no path and should_exist = 0); a test passes when all of
its problems are correct.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from botlab.plugins.mapping import OccupancyGrid
from botlab.plugins.planning import Planner, PlanResult, path_is_valid, warm_up

__all__ = ["COURSE_TESTS", "read_poses_file", "run_astar_test", "format_astar_test"]

#: The course's tests in its order (astar_test.cpp), then any other maps alphabetically.
COURSE_TESTS = ("empty", "filled", "narrow", "wide", "convex", "maze")


def read_poses_file(path: str | Path) -> list[tuple[float, float, float, float, bool]]:
    """The problems of a `NAME_poses.txt`: (start_x, start_y, goal_x, goal_y, should_exist).
    Raises ValueError naming the file and line when it is malformed."""
    path = Path(path)
    lines = path.read_text().splitlines()
    tokens = [(i + 1, t) for i, line in enumerate(lines) for t in line.split()]
    if not tokens:
        raise ValueError(f"{path}: empty poses file (expected the number of problems first)")
    try:
        n = int(tokens[0][1])
    except ValueError:
        raise ValueError(f"{path}:{tokens[0][0]}: expected the number of problems, got {tokens[0][1]!r}") from None
    if len(lines[tokens[0][0] - 1].split()) != 1:
        raise ValueError(f"{path}:{tokens[0][0]}: expected the number of problems alone on its line")
    body = [line.split() for line in lines[tokens[0][0]:]]
    problems = []
    lineno = tokens[0][0]
    for fields in body:
        lineno += 1
        if not fields:
            continue
        if len(fields) != 5:
            raise ValueError(f"{path}:{lineno}: expected 'start_x start_y goal_x goal_y should_exist', "
                             f"got {' '.join(fields)!r}")
        try:
            sx, sy, gx, gy = (float(v) for v in fields[:4])
            flag = int(fields[4])
        except ValueError:
            raise ValueError(f"{path}:{lineno}: bad numbers in {' '.join(fields)!r}") from None
        if flag not in (0, 1):
            raise ValueError(f"{path}:{lineno}: should_exist must be 0 or 1, got {fields[4]!r}")
        problems.append((sx, sy, gx, gy, bool(flag)))
    if len(problems) != n:
        raise ValueError(f"{path}: says {n} problems, has {len(problems)}")
    return problems


def _stats(times: list[float]) -> dict | None:
    if not times:
        return None
    a = np.asarray(times, dtype=np.float64)
    return {"count": int(a.size), "min": float(a.min()), "mean": float(a.mean()), "max": float(a.max()),
            "median": float(np.median(a)), "std": float(a.std())}


def _tests_in(directory: Path) -> list[str]:
    names = sorted(p.stem for p in directory.glob("*.map") if (directory / f"{p.stem}_poses.txt").exists())
    return [n for n in COURSE_TESTS if n in names] + [n for n in names if n not in COURSE_TESTS]


def run_astar_test(directory: str | Path, robot_radius: float = 0.1, repeats: int = 1,
                   clock=time.perf_counter_ns, **planner_options) -> dict:
    """Run every test of `directory` (see the module docstring). `repeats` plans per problem
    (the course's --num-repeats). Further keyword arguments go to `Planner`.

    Returns {"directory", "robot_radius", "repeats", "passed" (all tests), "problems",
    "correct", "tests": [{"name", "map", "passed", "problems": [{"start", "goal",
    "should_exist", "found", "reason", "correct", "poses", "length_m", "expanded",
    "times_us"}], "success_us", "fail_us" (each {"count", "min", "mean", "max", "median",
    "std"} [us] or None), "set_map_us"}]}. Raises ValueError for a missing directory or a
    malformed file, FileNotFoundError when it holds no test.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise ValueError(f"{directory}: not a directory")
    if int(repeats) < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats!r}")
    names = _tests_in(directory)
    if not names:
        raise FileNotFoundError(f"{directory}: no NAME.map with a NAME_poses.txt beside it")
    warm_up()
    tests: list[dict] = []
    for name in names:
        grid = OccupancyGrid.load(directory / f"{name}.map")
        problems = read_poses_file(directory / f"{name}_poses.txt")
        planner = Planner(robot_radius=robot_radius, **planner_options)
        set_map_us = planner.set_map(grid.cells, grid.origin, grid.resolution, version=grid.version)
        success: list[float] = []
        failure: list[float] = []
        rows: list[dict] = []
        for sx, sy, gx, gy, should in problems:
            times: list[float] = []
            result: PlanResult = None  # type: ignore[assignment]  # set below: repeats >= 1
            for _ in range(int(repeats)):
                t0 = clock()
                result = planner.plan(grid.cells, grid.origin, grid.resolution, (sx, sy, 0.0), (gx, gy, 0.0),
                                      version=grid.version)
                dt = (clock() - t0) / 1000.0
                times.append(dt)
                (success if len(result.poses) > 1 else failure).append(dt)
            found = len(result.poses) > 1
            if found:
                last = result.poses[-1]
                in_goal = grid.world_to_cell(last.x, last.y) == grid.world_to_cell(gx, gy)
                correct = bool(should and in_goal and path_is_valid(result.poses, grid.cells, grid.origin,
                                                                    grid.resolution, robot_radius))
            else:
                correct = not should
            rows.append({"start": [sx, sy], "goal": [gx, gy], "should_exist": should, "found": found,
                         "reason": result.reason, "correct": correct, "poses": len(result.poses),
                         "length_m": result.length_m, "expanded": result.expanded, "times_us": times})
        tests.append({"name": name, "map": str(directory / f"{name}.map"), "passed": all(r["correct"] for r in rows),
                      "problems": rows, "success_us": _stats(success), "fail_us": _stats(failure),
                      "set_map_us": set_map_us})
    n_problems = sum(len(t["problems"]) for t in tests)
    n_correct = sum(r["correct"] for t in tests for r in t["problems"])
    return {"directory": str(directory), "robot_radius": float(robot_radius), "repeats": int(repeats),
            "passed": all(t["passed"] for t in tests), "problems": n_problems, "correct": n_correct,
            "tests": tests}


_STATS = ("min", "mean", "max", "median", "std")


def _fmt(stats: dict | None, key: str) -> str:
    if stats is None:
        return "N/A"
    v = stats[key]
    return f"{v:.0f}" if math.isfinite(v) and v >= 10 else f"{v:.1f}"


def format_astar_test(result: dict) -> str:
    """A table of `run_astar_test`'s result, like the report's Table VI (times in us), and the
    problems that were not correct."""
    head = (f"{'test':<10} {'pass':<5} {'ok/n':>5}  "
            f"{'success us: n':>13} {'min':>7} {'mean':>7} {'max':>7} {'median':>7} {'std':>7}  "
            f"{'fail us: n':>10} {'min':>7} {'mean':>7} {'max':>7} {'median':>7} {'std':>7}")
    lines = [f"astar-test {result['directory']} (robot radius {result['robot_radius']} m, "
             f"{result['repeats']} repeat(s) per problem)", head, "-" * len(head)]
    for t in result["tests"]:
        ok = sum(p["correct"] for p in t["problems"])
        s, f = t["success_us"], t["fail_us"]
        lines.append(f"{t['name']:<10} {'PASS' if t['passed'] else 'FAIL':<5} {ok:>2}/{len(t['problems']):<2}  "
                     f"{(s['count'] if s else 0):>13} " + " ".join(f"{_fmt(s, k):>7}" for k in _STATS)
                     + f"  {(f['count'] if f else 0):>10} " + " ".join(f"{_fmt(f, k):>7}" for k in _STATS))
    bad = [(t["name"], i, p) for t in result["tests"] for i, p in enumerate(t["problems"]) if not p["correct"]]
    for name, i, p in bad:
        lines.append(f"  {name} problem {i}: {p['start']} -> {p['goal']} should_exist={int(p['should_exist'])} "
                     f"found={p['found']} ({p['reason']})")
    lines.append(f"{result['correct']}/{result['problems']} problems correct: "
                 f"{'all tests pass' if result['passed'] else 'FAILED'}")
    return "\n".join(lines)

"""`botlab bench sim|runner|slam|planning`: benchmarks that print their figures, compare against a
peer, and judge their targets (behaviors/targets.py): each returns (payload, human text) with
`missed` (one sentence per missed target) and `meets_targets`; the command exits 1 on a miss.
Every bench takes its targets as overrides (`targets={"overhead": 1.5}`, or `--target
overhead=1.5` on the command line).

`bench sim`: the simulator's real-time factor (sim seconds per wall second) in a world (default
drive_maze) through the whole HAL stack, driving the world's route, (a) lidar on, camera off, and
(b) with the camera rendered at 10 Hz. The peers: the same lidar revolution cast ray by ray with
pymunk's `segment_query_first` (the obvious way) and by the (M, N) numpy reference, against the
compiled kernel, measured in the same run.

`bench runner`: ticks per wall second of the botlab runner on a 51-node tree against the same
tree in bare py_trees, the same sim stepping in both.

`bench slam`: particle-filter update times (median wall time) beside report Table IV, and the
mapper's scans per wall second.

`bench planning`: A* against networkx and pyastar2d on the same problems (their path costs must
agree), and the course's astar_test: every problem correct, each planned within 5 ms; beside
them (figures only) `find_frontiers` on the course grid.
"""

from __future__ import annotations

import platform
import time

import numpy as np

from botlab import hal

from .scripted_drive import scripted_drive
from .targets import Target, judge, report, resolve, verdict

TARGET_RTF_LIDAR = 100.0
TARGET_RTF_CAMERA = 20.0
SIM_TARGETS = (
    Target("rtf_lidar", TARGET_RTF_LIDAR, ">=", "x", "sim seconds per wall second, lidar on, camera off"),
    Target("rtf_camera", TARGET_RTF_CAMERA, ">=", "x", "sim seconds per wall second, camera rendered at 10 Hz"),
)


def _rtf(world: str, duration: float, camera_rate: float, seed: int = 1) -> dict:
    with hal.connect("sim", world=world, seed=seed, camera_rate=camera_rate) as robot:
        route = robot.sim_extras.route() or [(0.5, 0.0), (0.0, 0.0)]
        wall0 = time.perf_counter()
        cpu0 = time.process_time()
        laps = 0
        while robot.clock.now() < duration:
            # The same drive as ever, whatever it hits: this measures speed, not driving.
            scripted_drive(robot, route, timeout=duration - robot.clock.now(), progress=False,
                           max_collisions=None, stop_when_stuck=False)
            laps += 1
        wall = time.perf_counter() - wall0
        cpu = time.process_time() - cpu0
        summary = robot.sim_extras.summary()
        return {"sim_time_s": round(robot.clock.now(), 3), "wall_time_s": round(wall, 3), "cpu_time_s": round(cpu, 3),
                "real_time_factor": round(robot.clock.now() / wall, 1), "camera_rate_hz": camera_rate,
                "camera_frames": summary["camera_frames"], "distance_m": summary["distance_m"], "laps": laps}


def _lidar_peer(world: str, revolutions: int = 50) -> dict:
    """Time one revolution's ray cast: our vectorized kernel vs pymunk queries ray by ray."""
    import pymunk
    from botlab import sim2d
    from botlab.sim2d.raycast import cast_rays, first_hits_numpy

    w = sim2d.load_world(world)
    rng = np.random.default_rng(0)
    space = pymunk.Space()
    space.add(*[pymunk.Segment(space.static_body, (x1, y1), (x2, y2), 0.0) for x1, y1, x2, y2 in w.edges])
    n = 294
    origin = np.array([w.start.x, w.start.y])
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(0, 0.01)
    origins = np.repeat(origin[None], n, axis=0)
    everything = pymunk.ShapeFilter()
    t0 = time.perf_counter()
    for _ in range(revolutions):
        ours = cast_rays(origins, angles, w.edges, max_range=12.0)
    t_ours = (time.perf_counter() - t0) / revolutions
    t0 = time.perf_counter()
    for _ in range(revolutions):
        first_hits_numpy(origins, angles, w.edges, max_range=12.0)
    t_numpy = (time.perf_counter() - t0) / revolutions
    t0 = time.perf_counter()
    for _ in range(revolutions):
        peer = np.full(n, np.inf)
        for i, a in enumerate(angles):
            end = (origin[0] + 12.0 * np.cos(a), origin[1] + 12.0 * np.sin(a))
            hit = space.segment_query_first(tuple(origin), end, 0.0, everything)
            if hit is not None:
                peer[i] = hit.alpha * 12.0
    t_peer = (time.perf_counter() - t0) / revolutions
    both = np.isfinite(ours) & np.isfinite(peer)
    return {"rays": n, "edges": int(len(w.edges)), "ours_ms": round(t_ours * 1e3, 3),
            "numpy_ms": round(t_numpy * 1e3, 3), "pymunk_ms": round(t_peer * 1e3, 3),
            "speedup": round(t_peer / t_ours, 1), "max_disagreement_m": float(np.max(np.abs(ours[both] - peer[both])))}


def _warm_up() -> float:
    """Load the compiled ray-cast kernel (numba's on-disk cache) before timing; returns seconds."""
    from botlab.sim2d.raycast import first_hits
    t0 = time.perf_counter()
    first_hits(np.zeros((1, 2)), np.zeros(1), np.array([[1.0, -1.0, 1.0, 1.0]]))
    return time.perf_counter() - t0


RUNNER_GROUPS = 10          # the 51-node tree: a parallel over 10 sequences of 4 leaves
TARGET_RUNNER_OVERHEAD = 2.0
RUNNER_TARGETS = (
    Target("overhead", TARGET_RUNNER_OVERHEAD, "<", "x",
           "botlab runner wall time / bare py_trees wall time, same tree, ticks and sim stepping"),
)


def _runner_mission(path, ticks: int) -> None:
    """Write the benchmark mission: 1 parallel + 10 sequences + 40 leaves = 51 nodes, all ticked
    every tick (each sequence: a blackboard check, two successes, one running leaf)."""
    group = ("      - sequence:\n          memory: false\n          children:\n"
             "            - check_blackboard: {key: /time, op: '>=', value: 0.0}\n"
             "            - result: {status: success}\n            - result: {status: success}\n"
             "            - result: {status: running}\n")
    text = ("mission: bench_runner\nrobot: {backend: sim, world: empty, seed: 1}\ntree:\n  parallel:\n"
            "    policy: success_on_all\n    children:\n" + group * RUNNER_GROUPS)
    path.write_text(text)


def _bare_py_trees(ticks: int) -> float:
    """The same tree built from py_trees' own behaviours, ticked with the same sim stepping."""
    import py_trees
    from py_trees.behaviours import Running, Success
    from py_trees.common import ParallelPolicy

    groups = []
    for g in range(RUNNER_GROUPS):
        groups.append(py_trees.composites.Sequence(f"g{g}", memory=False, children=[
            Success(f"c{g}"), Success(f"a{g}"), Success(f"b{g}"), Running(f"r{g}")]))
    root = py_trees.composites.Parallel("root", policy=ParallelPolicy.SuccessOnAll(), children=groups)
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(timeout=5.0)
    with hal.connect("sim", world="empty", seed=1) as robot:
        robot.step()
        t0 = time.perf_counter()
        for _ in range(ticks):
            robot.step()
            tree.tick()
        return time.perf_counter() - t0


def bench_runner(ticks: int = 3000, targets: dict | None = None) -> dict:
    """The runner against bare py_trees over `ticks` ticks; figures, and the judged targets."""
    import tempfile
    from pathlib import Path
    from .mission import load_mission
    from .runner import run_mission

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench_runner.yaml"
        wanted = resolve(RUNNER_TARGETS, targets)            # a bad override fails before the work
        _runner_mission(path, ticks)
        mission = load_mission(path)
        nodes = sum(1 for _ in mission.nodes())
        run_mission(mission, Path(tmp) / "warm", timeout=0.2, view=False)          # imports, kernels
        t0 = time.perf_counter()
        summary = run_mission(mission, Path(tmp) / "run", timeout=ticks * 0.02, view=False)
        ours = time.perf_counter() - t0
    bare = _bare_py_trees(summary["ticks"])
    figures = {"overhead": ours / bare}
    missed = judge(wanted, figures)
    return {"nodes": nodes, "ticks": summary["ticks"], "botlab_ticks_per_s": round(summary["ticks"] / ours, 1),
            "bare_py_trees_ticks_per_s": round(summary["ticks"] / bare, 1),
            "botlab_wall_s": round(ours, 3), "bare_py_trees_wall_s": round(bare, 3),
            "overhead": round(ours / bare, 2), **report(wanted, figures, missed)}


SLAM_TARGETS = (
    Target("ms_per_update_20k", 100.0, "<", "ms",
           "median wall time of one particle-filter update, 20 000 particles, all 300 beams: 10 Hz"),
    Target("mapper_scans_per_s", 1000.0, ">=", "scans/s", "mapper scans integrated per wall second, 800 x 800 grid"),
)


def bench_slam(targets: dict | None = None, counts=(100, 500, 1000, 10000, 20000, 50000), repeats: int = 7,
               n_scans: int = 3000) -> tuple[dict, str]:
    """Particle-filter update times beside report Table IV, and the mapper's scans per second.
    `counts` must include 20 000 (the target's particle count)."""
    from botlab.plugins.localization import benchmark_filter, format_benchmark
    from botlab.plugins.mapping import benchmark_mapper
    wanted = resolve(SLAM_TARGETS, targets)
    rows = benchmark_filter(counts=counts, beams=300, stride=1, repeats=repeats)
    mapper = benchmark_mapper(n_scans=n_scans)
    at_20k = next((r for r in rows if r["particles"] == 20000), None)
    figures = {"ms_per_update_20k": None if at_20k is None else at_20k["ms"],
               "mapper_scans_per_s": mapper["scans_per_second"]}
    missed = judge(wanted, figures)
    payload = {"bench": "slam", "filter": rows, "mapper": mapper, **report(wanted, figures, missed)}
    update = "not measured" if at_20k is None else f"{at_20k['ms']:.1f} ms (wall, median of {repeats})"
    human = ("slam bench (one core; 300-ray scan; wall time):\n" + format_benchmark(rows) + "\n"
             f"  20 000 particles, all beams: {update} per update "
             f"(target < {wanted['ms_per_update_20k'].value:g} ms: 10 Hz)\n"
             f"  mapper: {mapper['scans_per_second']:.0f} full scans per wall second on a {mapper['grid']} grid at "
             f"{mapper['resolution']} m (target >= {wanted['mapper_scans_per_s'].value:g})\n"
             + verdict(wanted, missed))
    return payload, human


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
    base = Path(root) if root else Path(__file__).resolve().parents[2] / "shared" / "data"
    return base / "botlab" / "astar"


def bench_planning(data: str | None, targets: dict | None = None, frontier_repeats: int = 15,
                   **options) -> tuple[dict, str]:
    """A* against its peers on generated grids and the course grids of `data` (default
    ../shared/data/botlab/astar), the course's astar_test, and `find_frontiers` timed
    `frontier_repeats` times. `options` go to `benchmark_planning` (size, densities, problems,
    repeats, ...)."""
    from pathlib import Path
    from botlab.plugins.planning.bench import benchmark_planning, format_planning_benchmark
    from .astar_test import run_astar_test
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


def run_bench(target: str, args, targets: dict | None = None) -> tuple[dict, str]:
    """`botlab bench sim|runner|slam|planning`: (payload, human text); `targets`: overrides."""
    if target == "planning":
        return bench_planning(getattr(args, "data", None), targets)
    if target == "slam":
        return bench_slam(targets)
    if target == "runner":
        # --duration: sim seconds of the run (3000 ticks of 20 ms by default)
        r = bench_runner(ticks=max(1, int(round(getattr(args, "duration", 60.0) / 0.02))), targets=targets)
        human = (f"runner bench: {r['nodes']}-node tree in sim, {r['ticks']} ticks (sim stepping included in both)\n"
                 f"  botlab runner  : {r['botlab_ticks_per_s']:8.1f} ticks per wall second "
                 "(trace, blackboard, summary, picture)\n"
                 f"  bare py_trees  : {r['bare_py_trees_ticks_per_s']:8.1f} ticks per wall second\n"
                 f"  overhead       : {r['overhead']:.2f}x   target < {r['targets']['overhead']:g}x\n"
                 + verdict(resolve(RUNNER_TARGETS, targets), r["missed"]))
        return {"bench": "runner", **r}, human
    if target != "sim":
        raise ValueError(target)
    return bench_sim(args.world, args.duration, targets)


def bench_sim(world: str = "drive_maze", duration: float = 60.0, targets: dict | None = None) -> tuple[dict, str]:
    """The real-time factors and the lidar cast against its peers; (payload, human text)."""
    import cv2
    wanted = resolve(SIM_TARGETS, targets)
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)          # one core: OpenCV's own worker threads off for the measurement
    try:
        warm = _warm_up()
        lidar = _rtf(world, duration, camera_rate=0.0)
        camera = _rtf(world, min(duration, 20.0), camera_rate=10.0)
        peer = _lidar_peer(world)
    finally:
        cv2.setNumThreads(threads)
    figures = {"rtf_lidar": lidar["real_time_factor"], "rtf_camera": camera["real_time_factor"]}
    missed = judge(wanted, figures)
    payload = {
        "bench": "sim", "world": world, "python": platform.python_version(), "machine": platform.machine(),
        "kernel_load_s": round(warm, 3),
        "lidar_on_camera_off": lidar, "camera_10hz": camera, "lidar_cast": peer, **report(wanted, figures, missed),
    }
    human = (f"sim bench in {world} (one process, one core; real time = sim seconds per wall second):\n"
             f"  lidar on, camera off : {lidar['real_time_factor']:7.1f}x real time "
             f"({lidar['sim_time_s']:.0f} s sim in {lidar['wall_time_s']:.2f} s wall, {lidar['cpu_time_s']:.2f} s CPU)"
             f"   target >= {wanted['rtf_lidar'].value:g}x\n"
             f"  camera at 10 Hz      : {camera['real_time_factor']:7.1f}x real time "
             f"({camera['camera_frames']} frames)   target >= {wanted['rtf_camera'].value:g}x\n"
             f"  lidar revolution cast: {peer['ours_ms']:.3f} ms compiled, {peer['numpy_ms']:.3f} ms numpy (M x N), "
             f"{peer['pymunk_ms']:.3f} ms pymunk queries, wall time per revolution ({peer['speedup']}x the pymunk "
             f"peer), {peer['rays']} rays x {peer['edges']} edges, agree within {peer['max_disagreement_m']:.1e} m\n"
             + verdict(wanted, missed))
    return payload, human

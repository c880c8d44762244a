"""`botlab bench ...`: benchmarks that print their figures and compare against a peer.

`bench sim`: the simulator's real-time factor in a world (default drive_maze) through the whole
HAL stack, driving the world's route, (a) lidar on, camera off, and (b) with the camera rendered
at 10 Hz. The peers: the same lidar revolution cast ray by ray with pymunk's
`segment_query_first` (the obvious way) and by the (M, N) numpy reference, against the compiled
kernel, measured in the same run.
"""

from __future__ import annotations

import platform
import time

import numpy as np

import hal

from .scripted_drive import scripted_drive

TARGET_RTF_LIDAR = 100.0
TARGET_RTF_CAMERA = 20.0


def _rtf(world: str, duration: float, camera_rate: float, seed: int = 1) -> dict:
    with hal.connect("sim", world=world, seed=seed, camera_rate=camera_rate) as robot:
        route = robot.route() or [(0.5, 0.0), (0.0, 0.0)]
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
        summary = robot.summary()
        return {"sim_time_s": round(robot.clock.now(), 3), "wall_time_s": round(wall, 3), "cpu_time_s": round(cpu, 3),
                "real_time_factor": round(robot.clock.now() / wall, 1), "camera_rate_hz": camera_rate,
                "camera_frames": summary["camera_frames"], "distance_m": summary["distance_m"], "laps": laps}


def _lidar_peer(world: str, revolutions: int = 50) -> dict:
    """Time one revolution's ray cast: our vectorized kernel vs pymunk queries ray by ray."""
    import pymunk
    import sim2d
    from sim2d.raycast import cast_rays, first_hits_numpy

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
    from sim2d.raycast import first_hits
    t0 = time.perf_counter()
    first_hits(np.zeros((1, 2)), np.zeros(1), np.array([[1.0, -1.0, 1.0, 1.0]]))
    return time.perf_counter() - t0


RUNNER_GROUPS = 10          # the 51-node tree: a parallel over 10 sequences of 4 leaves
TARGET_RUNNER_OVERHEAD = 2.0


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


def bench_runner(ticks: int = 3000) -> dict:
    import tempfile
    from pathlib import Path
    from .mission import load_mission
    from .runner import run_mission

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench_runner.yaml"
        _runner_mission(path, ticks)
        mission = load_mission(path)
        nodes = sum(1 for _ in mission.nodes())
        run_mission(mission, Path(tmp) / "warm", timeout=0.2, view=False)          # imports, kernels
        t0 = time.perf_counter()
        summary = run_mission(mission, Path(tmp) / "run", timeout=ticks * 0.02, view=False)
        ours = time.perf_counter() - t0
    bare = _bare_py_trees(summary["ticks"])
    return {"nodes": nodes, "ticks": summary["ticks"], "botlab_ticks_per_s": round(summary["ticks"] / ours, 1),
            "bare_py_trees_ticks_per_s": round(summary["ticks"] / bare, 1),
            "overhead": round(ours / bare, 2), "target_overhead": TARGET_RUNNER_OVERHEAD,
            "meets_target": ours / bare < TARGET_RUNNER_OVERHEAD}


def bench_slam() -> tuple[dict, str]:
    """Particle-filter update times beside report Table IV, and the mapper's scans per second."""
    from plugins.localization import benchmark_filter, format_benchmark
    from plugins.mapping import benchmark_mapper
    rows = benchmark_filter(counts=(100, 500, 1000, 10000, 20000, 50000), beams=300, stride=1)
    mapper = benchmark_mapper(n_scans=3000)
    at_20k = next(r for r in rows if r["particles"] == 20000)
    payload = {"bench": "slam", "filter": rows, "mapper": mapper,
               "targets": {"particles_at_10hz": 20000, "ms_per_update": 100.0, "mapper_scans_per_s": 1000},
               "meets_targets": at_20k["ms"] < 100.0 and mapper["scans_per_second"] >= 1000}
    human = ("slam bench (one core; 300-ray scan):\n" + format_benchmark(rows) + "\n"
             f"  20 000 particles, all beams: {at_20k['ms']:.1f} ms per update (target < 100 ms at 10 Hz)\n"
             f"  mapper: {mapper['scans_per_second']:.0f} full scans/s on a {mapper['grid']} grid at "
             f"{mapper['resolution']} m (target >= 1000)")
    return payload, human


def bench_planning(data: str | None) -> tuple[dict, str]:
    from pathlib import Path
    from plugins.planning.bench import benchmark_planning, format_planning_benchmark
    folder = Path(data) if data else Path(__file__).resolve().parents[1].parent / "shared" / "data" / "botlab" / "astar"
    result = benchmark_planning(str(folder) if folder.is_dir() else None)
    return {"bench": "planning", **result}, format_planning_benchmark(result)


def run_bench(target: str, args) -> tuple[dict, str]:
    if target == "planning":
        return bench_planning(getattr(args, "data", None))
    if target == "slam":
        return bench_slam()
    if target == "runner":
        r = bench_runner()
        human = (f"runner bench: {r['nodes']}-node tree in sim, {r['ticks']} ticks (sim stepping included in both)\n"
                 f"  botlab runner  : {r['botlab_ticks_per_s']:8.1f} ticks/s (trace, blackboard, summary, picture)\n"
                 f"  bare py_trees  : {r['bare_py_trees_ticks_per_s']:8.1f} ticks/s\n"
                 f"  overhead       : {r['overhead']:.2f}x   target < {TARGET_RUNNER_OVERHEAD:.0f}x")
        return {"bench": "runner", **r}, human
    if target != "sim":
        raise ValueError(target)
    import cv2
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)          # one core: OpenCV's own worker threads off for the measurement
    warm = _warm_up()
    lidar = _rtf(args.world, args.duration, camera_rate=0.0)
    camera = _rtf(args.world, min(args.duration, 20.0), camera_rate=10.0)
    peer = _lidar_peer(args.world)
    cv2.setNumThreads(threads)
    payload = {
        "bench": "sim", "world": args.world, "python": platform.python_version(), "machine": platform.machine(),
        "kernel_load_s": round(warm, 3),
        "lidar_on_camera_off": lidar, "camera_10hz": camera, "lidar_cast": peer,
        "targets": {"rtf_lidar": TARGET_RTF_LIDAR, "rtf_camera": TARGET_RTF_CAMERA},
        "meets_targets": lidar["real_time_factor"] >= TARGET_RTF_LIDAR and camera["real_time_factor"] >= TARGET_RTF_CAMERA,
    }
    human = (f"sim bench in {args.world} (one process, one core):\n"
             f"  lidar on, camera off : {lidar['real_time_factor']:7.1f}x real time "
             f"({lidar['sim_time_s']:.0f} s sim in {lidar['wall_time_s']:.2f} s)   target >= {TARGET_RTF_LIDAR:.0f}x\n"
             f"  camera at 10 Hz      : {camera['real_time_factor']:7.1f}x real time "
             f"({camera['camera_frames']} frames)   target >= {TARGET_RTF_CAMERA:.0f}x\n"
             f"  lidar revolution cast: {peer['ours_ms']:.3f} ms compiled, {peer['numpy_ms']:.3f} ms numpy (M x N), "
             f"{peer['pymunk_ms']:.3f} ms pymunk queries ({peer['speedup']}x the pymunk peer), "
             f"{peer['rays']} rays x {peer['edges']} edges, agree within {peer['max_disagreement_m']:.1e} m")
    return payload, human

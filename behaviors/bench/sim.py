"""`botlab bench sim`: the simulator's real-time factor (sim seconds per wall second) in a world
(default drive_maze) through the whole HAL stack, driving the world's route, (a) lidar on, camera
off, and (b) with the camera rendered at 10 Hz. The peers: the same lidar revolution cast ray by
ray with pymunk's `segment_query_first` (the obvious way) and by the (M, N) numpy reference,
against the compiled kernel, measured in the same run.

Every bench returns (payload, human text) with `missed` (one sentence per missed target) and
`meets_targets` (behaviors.bench.targets), and takes its targets as overrides (`targets={...}`,
or `--target NAME=VALUE` on the command line, where `botlab bench` exits 1 on a miss).
"""

from __future__ import annotations

import platform
import time

import numpy as np

from botlab import hal

from ..scripted_drive import scripted_drive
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

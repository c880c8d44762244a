"""`botlab replay LOG`: run SLAM on a recorded LCM log and measure it (report Table V, Fig. 8).

    botlab replay run.lcm --slam full --out runs/replay
    botlab replay drive_maze.log --slam localization --map drive_maze.map
    botlab replay mbot_square_odometry.log                  # no lidar: the odometry, summarised

Writes into the output folder: summary.json (the log's channels and counts, skipped events by
reason, the trajectory error against the log's reference pose channel when it has one), the
map (map.map, map.png) when SLAM ran, trajectory.csv and trajectory.png.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

import hal
from plugins.evaluation import absolute_trajectory_error
from plugins.mapping import OccupancyGrid
from plugins.slam import Slam

from .plots import trajectory_plot


def replay(log: str | Path, out: str | Path, slam: str = "full", map_path: str | None = None,
           particles: int = 1000, robot: str | None = None, truth_channel: str | None = None,
           k1: float = 0.0005, k2: float = 0.001, seed: int = 0, progress: bool | None = None) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    options = {"log": str(log)}
    if robot:
        options["robot"] = robot
    if truth_channel:
        options["truth_channel"] = truth_channel
    show = sys.stderr.isatty() if progress is None else progress
    wall0 = time.monotonic()
    with hal.connect("replay", **options) as bot:
        log_summary = bot.summary()
        has_scans = bool(set(log_summary.get("channels", {})) & {"LIDAR", "RPLIDAR_LASER"})
        mode = slam if (slam != "none" and has_scans) else None
        engine = None
        if mode is not None:
            grid = OccupancyGrid.load(map_path) if map_path else None
            engine = Slam(mode, grid=grid, particles=particles, rng=np.random.default_rng(seed), k1=k1, k2=k2)
        est, ref = [], []
        started = False
        last_show = 0.0
        while not bot.finished:
            bot.step()
            odom = bot.odometry()
            if odom is None:
                continue
            try:
                truth = bot.ground_truth()
            except hal.NotSupportedError:
                truth = None
            if engine is not None:
                if not started:
                    start = (truth.x, truth.y, truth.theta) if truth is not None else (odom.x, odom.y, odom.theta)
                    engine.start(start, odom)
                    started = True
                engine.add_odometry(odom)
                for scan in bot.scans():
                    engine.update(scan, given_pose=truth)
                pose = engine.pose_at(odom) if mode != "mapping" else truth
            else:
                pose = odom
            t = bot.clock.now()
            if pose is not None:
                est.append((t, pose.x, pose.y, pose.theta))
                if truth is not None:
                    ref.append((t, truth.x, truth.y, truth.theta))
            if show and time.monotonic() - last_show > 0.25:
                last_show = time.monotonic()
                print(f"\r  replaying: {t:7.1f} s of log", end="", file=sys.stderr)
        if show:
            print("", file=sys.stderr)
    summary = {"log": str(log), "slam": mode or "none", "log_summary": log_summary,
               "wall_time_s": round(time.monotonic() - wall0, 3), "poses": len(est)}
    if mode is None and slam != "none" and not has_scans:
        summary["note"] = "the log has no lidar channel: only the odometry is replayed"
    est_a = np.array(est) if est else np.zeros((0, 4))
    if len(est_a):
        np.savetxt(out / "trajectory.csv", est_a, delimiter=",", fmt="%.6f", header="t_s,x_m,y_m,theta_rad",
                   comments="")
        summary["trajectory_csv"] = str(out / "trajectory.csv")
    err = None
    if ref:
        ref_a = np.array(ref)
        err = absolute_trajectory_error(est_a, ref_a, max_dt=1e-6)
        summary["ate"] = err.as_dict()
    if len(est_a):
        trajectory_plot(out / "trajectory.png", est_a[:, 1:3], np.array(ref)[:, 1:3] if ref else None,
                        errors=None if err is None else err.errors, times=None if err is None else err.times,
                        title=f"{Path(log).name}: {summary['slam']}")
        summary["picture"] = str(out / "trajectory.png")
    if engine is not None and engine.mapper is not None:
        import cv2
        engine.grid.save(out / "map.map")
        cv2.imwrite(str(out / "map.png"), engine.grid.to_image())
        summary["map"] = str(out / "map.map")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary

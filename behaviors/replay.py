"""`botlab replay LOG`: run SLAM on a recorded LCM log and measure it (report Table V, Fig. 8).

    botlab replay run.lcm --slam full --out runs/replay
    botlab replay drive_maze.log --slam localization --map drive_maze.map
    botlab replay mbot_square_odometry.log --slam none      # no lidar: the odometry, summarised
    botlab replay convex.log --ignore MAEBOT_IMU --truth-channel SLAM_POSE

Writes into the output folder: summary.json (the log's channels and counts, the channel read
for each reading, what was done to channels on foreign clocks, skipped events by reason, and
the trajectory error of SLAM and of the log's own dead reckoning against the log's reference
pose channel when it has one), the map (map.map, map.png) when SLAM ran, trajectory.csv and
trajectory.png.

A replay with SLAM needs lidar scans and odometry (or encoders to dead-reckon); one without
(`--slam none`) needs odometry. A log that lacks them is reported as such (`problems`) and the
command exits 1: an empty replay is not a success.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from botlab import hal
from botlab.plugins.evaluation import absolute_trajectory_error
from botlab.plugins.mapping import OccupancyGrid
from botlab.plugins.slam import Slam, compose, relative

from .errors import BotlabError
from .plots import trajectory_plot

#: What each kind of reference channel is, for the summary.
REFERENCE_KINDS = {"GROUND_TRUTH_POSE": "the simulator's truth",
                   "TRUE_POSE": "the course's reference pose (motion capture or the staff's)",
                   "MAEBOT_POSE": "the EECS 467 staff's reference pose (their SLAM, one per scan)",
                   "SLAM_POSE": "the SLAM pose the robot published at the time (the students' own)"}


#: Action-model noise for real robots' odometry (k1 [rad^2/rad], k2 [m^2/m]). The odometry of
#: the course's robots over- or under-turns by up to 45 % (the 2017 MBot's ODOMETRY turned 2.96
#: rad where its motion capture saw 2.04), far beyond the simulator's 1 % slip that the missions'
#: 0.0005 / 0.001 are set for. Chosen on two real logs (botlab2017 12-08, maebot2015) among the
#: report's and the students' values; the other logs were measured with it untouched
#: (docs/slam.md).
REAL_K1, REAL_K2 = 0.05, 0.025


class ReplayError(BotlabError):
    """Bad input to a replay (a missing map for localization, an unknown channel option)."""


def replay(log: str | Path, out: str | Path, slam: str = "full", map_path: str | None = None,
           particles: int = 1000, robot: str | None = None, truth_channel: str | None = None,
           k1: float | None = None, k2: float | None = None, seed: int = 0, progress: bool | None = None,
           channels: list[str] | None = None, ignore: list[str] | None = None) -> dict:
    """Replay `log` with SLAM mode `slam` (full | mapping | localization | none); see the module doc."""
    k1 = REAL_K1 if k1 is None else k1
    k2 = REAL_K2 if k2 is None else k2
    if slam == "localization" and not map_path:
        raise ReplayError("--slam localization needs the map to localize in: --map FILE.map")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    options = {"log": str(log)}
    for key, value in (("robot", robot), ("truth_channel", truth_channel), ("channels", channels),
                       ("ignore", ignore)):
        if value:
            options[key] = value
    show = sys.stderr.isatty() if progress is None else progress
    wall0 = time.monotonic()
    cpu0 = time.process_time()
    with hal.connect("replay", **options) as bot:
        replay = bot.inner                   # the replay backend's own: summary, duration, finished, channels
        log_summary = replay.summary()
        roles = log_summary["roles"]
        problems = _problems(slam, roles, replay)
        mode = slam if slam != "none" and not problems else None
        grid = OccupancyGrid.load(map_path) if map_path and mode is not None else None
        engine = Slam(mode, grid=grid, particles=particles, rng=np.random.default_rng(seed), k1=k1, k2=k2) \
            if mode is not None else None
        est, dead, ref = [], [], []
        origin = None                       # (map-frame start pose, odometry at the start)
        scans = 0
        last_show = 0.0
        total = max(replay.duration, 1e-9)
        while not problems and not replay.finished:
            bot.step()
            odom = bot.odometry()
            if odom is None:
                continue
            truth = bot.ground_truth() if replay.truth_channel is not None else None
            if origin is None and replay.truth_channel is not None and truth is None:
                continue                    # start in the reference's frame, at its first pose
            if origin is None:
                start = (truth.x, truth.y, truth.theta) if truth is not None else (odom.x, odom.y, odom.theta)
                origin = (start, odom)
                if engine is not None:
                    engine.start(start, odom)
            if engine is not None:
                engine.add_odometry(odom)
                for scan in bot.scans():
                    engine.update(scan, given_pose=truth)
                    scans += 1
                pose = engine.pose_at(odom) if mode != "mapping" else truth
            else:
                pose = None
            t = bot.clock.now()
            reckoned = compose(origin[0], relative(origin[1], odom))
            dead.append((t, *reckoned))
            if pose is not None:
                est.append((t, pose.x, pose.y, pose.theta))
            if truth is not None:
                ref.append((t, truth.x, truth.y, truth.theta))
            if show and time.monotonic() - last_show > 0.25:
                last_show = time.monotonic()
                print(f"\r  replaying {Path(log).name}: {t:7.1f} / {total:.1f} s of log "
                      f"({100 * min(t / total, 1):3.0f} %), {scans} scans", end="", file=sys.stderr)
        if show and not problems:
            print("", file=sys.stderr)
        log_summary = replay.summary()
    summary = {"log": str(log), "slam": mode or "none", "generation": log_summary["generation"],
               "profile": log_summary["profile"], "roles": roles, "log_summary": log_summary,
               "clock_warnings": log_summary["clock_warnings"], "wall_time_s": round(time.monotonic() - wall0, 3),
               "cpu_time_s": round(time.process_time() - cpu0, 3), "scans": scans,
               "poses": len(est) if mode is not None else len(dead)}
    if problems:
        summary["problems"] = problems
    reference = log_summary["truth_channel"]
    if reference:
        summary["reference"] = {"channel": reference, "kind": REFERENCE_KINDS.get(reference, "a motion-capture channel"
                                                                                 if "SLAM" not in reference else
                                                                                 "a SLAM pose"),
                                "chosen": "given" if truth_channel else "default"}
    shown = np.array(est if mode is not None else dead) if (est or dead) else np.zeros((0, 4))
    if len(shown):
        np.savetxt(out / "trajectory.csv", shown, delimiter=",", fmt="%.6f", header="t_s,x_m,y_m,theta_rad",
                   comments="")
        summary["trajectory_csv"] = str(out / "trajectory.csv")
    err = None
    if ref and len(shown):
        # As the report's Table V and evo's `ape --align`: the estimate is compared after the rigid
        # motion that best fits it to the reference (whose frame, for a motion-capture or another
        # SLAM's pose, is not the robot's start); the figures without it are kept beside.
        ref_a = np.array(ref)
        err = absolute_trajectory_error(shown, ref_a, max_dt=1e-6, align=True)
        summary["ate"] = err.as_dict()
        summary["ate_unaligned"] = absolute_trajectory_error(shown, ref_a, max_dt=1e-6).as_dict()
        if mode is not None and dead:
            dead_a = np.array(dead)
            summary["ate_dead_reckoning"] = absolute_trajectory_error(dead_a, ref_a, max_dt=1e-6, align=True).as_dict()
            summary["ate_dead_reckoning_unaligned"] = absolute_trajectory_error(dead_a, ref_a, max_dt=1e-6).as_dict()
    if len(shown):
        trajectory_plot(out / "trajectory.png", shown[:, 1:3], np.array(ref)[:, 1:3] if ref else None,
                        errors=None if err is None else err.errors, times=None if err is None else err.times,
                        title=f"{Path(log).name}: {summary['slam']}")
        summary["picture"] = str(out / "trajectory.png")
    if engine is not None and engine.mapper is not None:
        import cv2
        engine.grid.save(out / "map.map")
        cv2.imwrite(str(out / "map.png"), engine.grid.to_image())
        summary["map"] = str(out / "map.map")
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_jsonable) + "\n")
    return summary


def _problems(slam: str, roles: dict, bot) -> list[str]:
    """Why the log cannot be replayed as asked (empty when it can)."""
    name = Path(bot.log_path).name
    found = ", ".join(f"{ch} ({n})" for ch, n in sorted(bot.channel_counts.items()) if n) or "no decodable messages"
    out = []
    if roles["odometry"] is None and roles["encoders"] is None:
        out.append(f"{name} has no odometry and no encoders to dead-reckon from (it holds: {found})")
    if slam != "none" and roles["scan"] is None:
        out.append(f"{name} has no lidar scans for --slam {slam} (it holds: {found}); --slam none replays "
                   f"the odometry alone")
    if slam == "mapping" and bot.truth_channel is None:
        out.append(f"{name} has no reference pose channel for --slam mapping (it maps from given poses)")
    return out


def _jsonable(value):
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, set):
        return sorted(value)
    raise TypeError(f"not JSON: {type(value).__name__}")

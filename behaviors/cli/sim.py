"""`botlab sim`: drive a world's checkpoints in simulation (the scripted drive, no mission);
write a picture and summary.json. Exit 1 when the drive fails (timed out, collided, stuck).

    botlab sim [--world drive_maze] [--seed 1] [--out runs/sim] [--set robot.slip=0.1] [--json]
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from botlab import hal

from ..collisions import with_leaves
from ..scripted_drive import scripted_drive
from .common import EXIT_FAILED, EXIT_OK, emit, non_negative_float, non_negative_int, parse_sets, positive_float, positive_int


def add_parser(sub) -> None:
    p = sub.add_parser("sim", help="drive a world's checkpoints in simulation; write a picture and summary.json")
    p.add_argument("--world", default="drive_maze", help="built-in world name, YAML world file or .map grid (default drive_maze)")
    p.add_argument("--seed", type=non_negative_int, default=1, help="random seed (default 1)")
    p.add_argument("--out", default="runs/sim", help="output folder (default runs/sim)")
    p.add_argument("--timeout", type=positive_float, default=300.0, help="give up after this many sim seconds (default 300)")
    p.add_argument("--laps", type=positive_int, default=1, help="drive the route this many times (default 1)")
    p.add_argument("--max-collisions", type=non_negative_int, default=0,
                   help="more collisions than this fail the drive: COLLIDED, exit 1 (default 0)")
    p.add_argument("--camera-rate", type=non_negative_float, default=0.0, help="render camera frames at this rate [Hz] (default off)")
    p.add_argument("--video", action="store_true", help="also write a top-down video run.avi")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="sim option, e.g. robot.slip=0.1 (repeatable)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    options = parse_sets(args.set)
    options.setdefault("seed", args.seed)
    if args.camera_rate:
        options["camera_rate"] = args.camera_rate
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.monotonic()
    video = None
    with hal.connect("sim", world=args.world, **options) as robot:
        sim = robot.sim_extras                   # the simulator's route, pictures, video, figures
        route = sim.route()
        goals = route * args.laps                # the checkpoints in the order driven, numbered so

        def layers():                            # the drive steers on the firmware's odometry
            return {**sim.odometry_layers(), "waypoints": goals}

        if args.video:
            video = sim.start_video(out / "run.avi", fps=10.0)
        result = scripted_drive(robot, route, timeout=args.timeout, laps=args.laps,
                                on_step=(lambda r: sim.video_frame(layers)) if video else None,
                                max_collisions=args.max_collisions)
        summary = sim.summary()
        summary["collision_events"] = with_leaves(summary["collision_events"], result.collision_leaves)
        picture = sim.render_topdown(out / "topdown.png", title=f"{summary['world']} seed {summary['seed']}",
                                       **layers())
        if video:
            sim.stop_video()
    wall = time.monotonic() - wall0
    truth, odo = summary["true_pose"], summary["odometry_pose"]
    summary.update({
        "command": "sim",
        "status": result.status,
        "reason": result.reason,
        "checkpoints_reached": result.reached,
        "checkpoints_total": result.total,
        "legs": result.legs,
        "wall_time_s": round(wall, 3),
        "real_time_factor": round(summary["sim_time_s"] / wall, 1) if wall > 0 else None,
        "odometry_error_m": round(((truth[0] - odo[0]) ** 2 + (truth[1] - odo[1]) ** 2) ** 0.5, 4),
        "options": options,
        "picture": str(picture),
        "video": str(out / "run.avi") if video else None,
    })
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    human = (f"{summary['world']}: {result.status}, {result.reached}/{result.total} checkpoints in "
             f"{summary['sim_time_s']:.1f} s sim ({summary['real_time_factor']}x real time), "
             f"{summary['distance_m']:.2f} m driven, {summary['collisions']} collisions, "
             f"odometry error {summary['odometry_error_m']:.3f} m"
             + (f"\n  {result.status}: {result.reason}" if result.reason else "")
             + f"\n  wrote {out / 'summary.json'} and {picture}")
    emit(args, summary, human)
    return EXIT_OK if result.status == "SUCCESS" else EXIT_FAILED

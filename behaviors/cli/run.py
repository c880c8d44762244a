"""`botlab run MISSION`: run a mission (sim by default); write summary.json, the trace and the
picture. Exit 1 when the mission fails or an expectation is broken.

    botlab run missions/speed_run.yaml [--backend mbot --port P] [--view] [--set speed=0.4] [--json]
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..collisions import first_collision
from .common import EXIT_FAILED, EXIT_OK, emit, load_mission_arg, non_negative_int, positive_float


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="run a mission (sim by default); write summary.json, trace and picture")
    p.add_argument("mission", help="mission YAML file, or the name of a shipped one (botlab missions lists them)")
    p.add_argument("--include-dir", action="append", default=None, metavar="DIR",
                   help="a folder besides the mission's own that include: may read from (repeatable)")
    p.add_argument("--backend", default=None, help="robot backend (default: the mission's, else sim)")
    p.add_argument("--world", default=None, help="sim world (overrides the mission's)")
    p.add_argument("--no-watchdog", action="store_true",
                   help="switch the safety layer's stall watchdog off (a debugger on the real robot); "
                        "never a mission's choice")
    p.add_argument("--seed", type=non_negative_int, default=None, help="sim seed (overrides the mission's)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="mission parameter or robot.OPTION, e.g. speed=0.4, robot.robot.slip=0.1 (the sim's robot "
                        "group; repeatable)")
    p.add_argument("--out", default=None, help="run folder (default runs/MISSION; a previous run there is moved to "
                                               "OUT.previous)")
    p.add_argument("--overwrite", action="store_true", help="delete a previous run in the folder instead")
    p.add_argument("--timeout", type=positive_float, default=None, help="stop after this many seconds of robot time")
    p.add_argument("--realtime", action="store_true", help="pace the simulator to the wall clock")
    p.add_argument("--video", action="store_true", help="also write a top-down video (sim)")
    p.add_argument("--record", action="store_true", help="also write the run as an LCM log (run.lcm) the MBot tools open")
    p.add_argument("--port", default=None, help="mbot: the Pico's port (default /dev/mbot_lcm, else found by USB id)")
    p.add_argument("--lidar-port", default=None, help="mbot: the RPLidar's port (default /dev/rplidar, else by USB id); none: no lidar")
    p.add_argument("--camera", default=None, metavar="DEV", help="mbot: camera index, path, pipeline, libcamera or auto "
                                                                 "(default: auto when the mission reads /camera)")
    p.add_argument("--intrinsics", default=None, metavar="FILE", help="mbot: camera calibration (YAML/JSON: K, dist)")
    from .view import add_run_arguments as add_view_arguments   # --view, --view-port, ...
    add_view_arguments(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..runner import run_mission
    mission = load_mission_arg(args.mission, args.set, world=args.world, backend=args.backend)
    for warning in mission.warnings:         # before anything moves
        print(warning, file=sys.stderr)
    options = {}
    if args.world:
        options["world"] = args.world
    if args.seed is not None:
        options["seed"] = args.seed
    out = Path(args.out or f"runs/{mission.name}")
    from .doctor import run_options      # --port, --lidar-port, --camera, --intrinsics (mbot)
    options.update(run_options(args, mission, args.backend or mission.robot.get("backend", "sim"), out))
    viewer = None
    if args.view:                            # bound before anything moves: a port in use is exit 2
        from .view import open_live_viewer
        viewer = open_live_viewer(args)
    try:
        summary = run_mission(mission, out, backend=args.backend, robot_options=options, realtime=args.realtime,
                              video=args.video, timeout=args.timeout, view=False if args.json else None,
                              record=args.record, observers=[viewer] if viewer else None,
                              watchdog=False if args.no_watchdog else None, overwrite=args.overwrite)
    finally:                                 # a RunError (nothing moved) is main's to report
        if viewer is not None and not args.view_keep:
            viewer.close()
    exp = summary.get("expectations")
    collided = first_collision(summary) if exp is not None and not exp["passed"] and any(
        "collision" in f for f in exp["failures"]) else None
    lines = [f"{mission.name}: {summary['status']} in {summary['sim_time_s']:.1f} s sim "
             f"({summary['real_time_factor']}x real time), {summary['ticks']} ticks"
             + (f" - {summary['reason']}" if summary.get("reason") else "")
             + (f" - {collided}" if collided else "")]
    if summary.get("pose_error_m") is not None:
        lines.append(f"  pose error {summary['pose_error_m']:.4f} m, heading {summary['heading_error_rad']:.4f} rad"
                     + (f", {summary.get('collisions')} collisions" if "collisions" in summary else ""))
    if "ate" in summary:
        a = summary["ate"]
        lines.append(f"  trajectory error: RMS {a['rms']:.4f} m, mean {a['mean']:.4f}, max {a['max']:.4f} ({a['n']} poses)")
    if "map_accuracy" in summary:
        m = summary["map_accuracy"]
        lines.append(f"  map: {100 * m['precision']:.1f} % of occupied cells within one cell of a wall, "
                     f"{100 * m['recall']:.1f} % of seen wall cells mapped")
    if "waypoints_reached" in summary:
        worst = summary.get("waypoint_true_error_max_m")
        lines.append(f"  {summary['waypoints_reached']} waypoints reached"
                     + (f", worst true error {worst:.4f} m" if worst is not None else "")
                     + f"; path {summary['path_length_m']:.2f} m, "
                     f"lower bound {summary['time_lower_bound_s']:.1f} s at the speed limit")
    for label, p in summary["poses"].items():
        if "error" in p:
            lines.append(f"  {label:12s} final error {p['error']:.4f} m, heading {p['heading_error']:.4f} rad")
    if exp is not None:
        lines.append("  expectations: " + ("all met" if exp["passed"] else "BROKEN\n    " + "\n    ".join(exp["failures"])))
        if exp.get("not_judged"):
            lines.append(f"  not judged ({exp['not_judged_why']}): " + "; ".join(map(str, exp["not_judged"])))
    lines.append(f"  wrote {out / 'summary.json'}" + (f" and {summary['picture']}" if summary.get("picture") else ""))
    if summary.get("previous_run"):
        lines.append(f"  (the previous run in {out} is now {summary['previous_run']}; --overwrite deletes it instead)")
    emit(args, summary.to_dict(), "\n".join(lines))
    if viewer is not None and args.view_keep:
        from .view import keep_serving
        keep_serving(viewer, out)
    ok = summary["status"] == "SUCCESS" and (exp is None or exp["passed"])
    if exp is not None and exp["passed"] and mission.expect.get("status") == "FAILURE":
        ok = True
    return EXIT_OK if ok else EXIT_FAILED

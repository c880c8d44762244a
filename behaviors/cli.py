"""The `botlab` command line.

    botlab sim [--world drive_maze] [--seed 1] [--out runs/sim] [--set robot.slip=0.1] [--json]
    botlab bench sim [--duration 60] [--target rtf_lidar=100] [--json]
    botlab check-backend [--backend sim] [--world empty]

Exit status: 0 success, 1 the work failed (a drive timed out, a check did not pass, a bench
missed a target it prints), 2 bad usage or bad input. With `--json`, exactly one JSON object
goes to stdout; human text to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import yaml

from botlab import hal
from botlab.hal import profiles as hal_profiles

from .argtypes import (BotlabParser, int_at_least, non_negative_float, non_negative_int, port,
                       positive_float, positive_int, positive_int_list)
from .collisions import first_collision, with_leaves
from .scripted_drive import scripted_drive

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


class UsageError(Exception):
    """Bad command-line input; the message is printed as is and the exit status is 2."""


def parse_sets(items: list[str]) -> dict:
    """`["robot.slip=0.1", "seed=3"]` -> nested options `{"robot": {"slip": 0.1}, "seed": 3}`."""
    options: dict = {}
    for item in items or ():
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--set {item!r}: expected key=value, for example --set robot.slip=0.1")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            value = raw
        parts = key.split(".")
        node = options
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise UsageError(f"--set {item!r}: {part} is not a group of options")
        node[parts[-1]] = value
    return options


def emit(args, payload: dict, human: str) -> None:
    """Print the result: JSON on stdout with --json, else the human text on stdout."""
    if getattr(args, "json", False):
        print(json.dumps(payload, indent=None, sort_keys=True))
    else:
        print(human)


# --- botlab sim -------------------------------------------------------------------------------
def cmd_sim(args) -> int:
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


# --- botlab run / validate / tree / nodes / schema ------------------------------------------------
def _load(path, sets, world: str | None = None, backend: str | None = None):
    """The mission, validated with the --set overrides, --world (its places are the ones the
    mission's place names are checked against) and --backend (its options the ones the robot
    options are checked against)."""
    from .mission import MissionError, load_mission
    from .shipped import resolve
    path = resolve(path)                       # a file, or the name of a shipped mission
    overrides = mission_overrides(sets, world=world, backend=backend)
    try:
        return load_mission(path, overrides=overrides or None)
    except MissionError as e:
        raise UsageError("\n".join(e.problems)) from None


def mission_overrides(sets, world: str | None = None, backend: str | None = None) -> dict | None:
    """The loader's overrides of a command: --set KEY=VALUE, and --world and --backend as the
    robot options they replace."""
    overrides = _flat(parse_sets(sets)) if sets else {}
    if world:
        overrides["robot.world"] = world
    if backend:
        overrides["robot.backend"] = backend
    return overrides or None


def _flat(nested: dict, prefix: str = "") -> dict:
    """{"robot": {"seed": 3}} -> {"robot.seed": 3}: --set keys as the loader takes them."""
    out = {}
    for k, v in nested.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def cmd_run(args) -> int:
    from .runner import RunError, run_mission
    mission = _load(args.mission, args.set, world=args.world, backend=args.backend)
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
        from .viewer.commands import open_live_viewer
        viewer = open_live_viewer(args)
    try:
        summary = run_mission(mission, out, backend=args.backend, robot_options=options, realtime=args.realtime,
                              video=args.video, timeout=args.timeout, view=False if args.json else None,
                              record=args.record, observers=[viewer] if viewer else None,
                              watchdog=False if args.no_watchdog else None, overwrite=args.overwrite)
    except RunError as e:
        raise UsageError(str(e)) from None
    finally:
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
        from .viewer.commands import keep_serving
        keep_serving(viewer, out)
    ok = summary["status"] == "SUCCESS" and (exp is None or exp["passed"])
    if exp is not None and exp["passed"] and mission.expect.get("status") == "FAILURE":
        ok = True
    return EXIT_OK if ok else EXIT_FAILED


def cmd_worlds(args) -> int:
    """The built-in worlds and the generated ones, with the places a mission may name."""
    from botlab.hal.backends import sim as sim_backend
    worlds = []
    names = list(args.worlds) or sim_backend.builtin_worlds() + ["maze:seed=1", "crates:seed=1"]
    for name in names:
        try:
            w = sim_backend.describe_world(name)
        except sim_backend.WorldError as e:
            raise UsageError(str(e)) from None
        worlds.append({"name": name, "world": w["name"], "description": w["description"],
                       "places": {k: [round(v, 3) for v in p] for k, p in sorted(w["places"].items())},
                       "checkpoints": w["checkpoints"], "crates": w["crates"]})
    lines = []
    for w in worlds:
        lines.append(f"{w['name']}: {w['description']}")
        for k, p in w["places"].items():
            lines.append(f"    {k:12s} ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f})")
        if w["checkpoints"]:
            lines.append(f"    and a route of {w['checkpoints']} checkpoints (what `botlab sim` drives)")
        if w["crates"]:
            lines.append(f"    crates {', '.join(map(str, w['crates']))}")
    lines.append("A mission names a place wherever it takes a pose (goal: home, waypoints: [cp1, cp2]); "
                 "maze: and crates: specs make a new world per seed (docs/sim2d.md).")
    emit(args, {"worlds": worlds}, "\n".join(lines))
    return EXIT_OK


def cmd_validate(args) -> int:
    """Load each mission; with `--backend` (else each mission's `robot.backend`), also refuse what
    that backend cannot give: expectations and nodes that need ground truth off the simulator."""
    from .expect import has_ground_truth
    from .mission import MissionError, load_mission
    from .shipped import resolve
    failed = 0
    results, warnings = {}, {}
    for path in args.files:
        try:
            m = load_mission(resolve(path), overrides=mission_overrides(args.set, backend=getattr(args, "backend", None)))
            results[path], warnings[path] = [], m.warnings
            for warning in m.warnings:
                print(warning, file=sys.stderr)
            backend = getattr(args, "backend", None) or m.robot.get("backend", "sim")
            if not has_ground_truth(backend):
                from .doctor import mission_requirements
                truth = mission_requirements(m)["ground_truth"]
                if truth:
                    failed += 1
                    results[path] = [f"{path}: {need}: needs ground truth, which the {backend} backend does not have"
                                     + (" (move it under expect.ground_truth: judged in sim only)"
                                        if need.startswith("expect.") else "") for need in truth]
                    for line in results[path]:
                        print(line, file=sys.stderr)
                    continue
            n = len(m.warnings)
            print(f"{path}: ok ({sum(1 for _ in m.nodes())} nodes"
                  + (f", {n} warning{'s' if n > 1 else ''})" if n else ")")
                  + (f" for the {backend} backend" if getattr(args, "backend", None) else ""), file=sys.stderr)
        except MissionError as e:
            failed += 1
            results[path], warnings[path] = e.problems, e.warnings
            for line in e.problems + e.warnings:
                print(line, file=sys.stderr)
    if args.json:
        print(json.dumps({"files": results, "warnings": warnings, "failed": failed}))
    return EXIT_USAGE if failed else EXIT_OK          # a mission that does not validate is bad input; warnings are not


def cmd_tree(args) -> int:
    import py_trees
    from .mission import build_tree
    mission = _load(args.mission, args.set)
    root, _ = build_tree(mission)
    if args.output:
        out = Path(args.output)
        fmt = out.suffix.lstrip(".") or "dot"
        graph = py_trees.display.dot_tree(root)
        if fmt == "dot":
            out.write_text(graph.to_string())
        else:
            try:
                data = graph.create(format=fmt)
            except Exception as e:  # pydot needs Graphviz's `dot` for images
                raise UsageError(f"cannot render {fmt}: {e} (write .dot, or install Graphviz)") from None
            out.write_bytes(data)
        print(f"wrote {out}", file=sys.stderr)
    else:
        print(py_trees.display.unicode_tree(root))
    return EXIT_OK


def cmd_nodes(args) -> int:
    from .registry import Registry
    registry = Registry.default()
    if args.json:
        payload = {"nodes": {n: {"kind": s.kind, "doc": s.doc, "reads": s.reads, "writes": s.writes,
                                 "plugin_kind": s.plugin_kind,
                                 "params": [{"name": p.name, "type": p.type, "unit": p.unit, "doc": p.doc,
                                             "required": p.required, "default": None if p.required else p.default}
                                            for p in s.params]} for n, s in sorted(registry.nodes.items())},
                   "plugins": {n: {"kind": s.kind, "doc": s.doc, "params": [p.name for p in s.params]}
                               for n, s in sorted(registry.plugins.items())}}
        print(json.dumps(payload, default=str))
        return EXIT_OK
    for kind in ("composite", "decorator", "leaf"):
        print(f"{kind}s:")
        for name, spec in sorted(registry.nodes.items()):
            if spec.kind != kind:
                continue
            print(f"  {name}: {spec.doc}")
            for p in spec.params:
                print(f"      {p.describe()}")
            if spec.reads or spec.writes:
                print(f"      blackboard: reads {spec.reads or '-'}, writes {spec.writes or '-'}")
            if spec.plugin_kind:
                print(f"      plugin: a {spec.plugin_kind} plugin")
    print("plugins:")
    for name, spec in sorted(registry.plugins.items()):
        print(f"  {name} ({spec.kind}): {spec.doc}")
        for p in spec.params:
            print(f"      {p.describe()}")
    return EXIT_OK


def cmd_schema(args) -> int:
    from .schema import mission_schema
    text = json.dumps(mission_schema(), indent=2)
    if args.output:
        Path(args.output).write_text(text + "\n")
        print(f"wrote {args.output}", file=sys.stderr)
    else:
        print(text)
    return EXIT_OK


# --- botlab replay -------------------------------------------------------------------------------
def _channel_list(values: list[str] | None) -> list[str] | None:
    names = [n for v in values or () for n in v.split(",") if n]
    return names or None


def cmd_replay(args) -> int:
    from .replay import ReplayError, replay
    if not Path(args.log).is_file():
        raise UsageError(f"{args.log}: no such log file")
    try:
        summary = replay(args.log, args.out, slam=args.slam, map_path=args.map, particles=args.particles,
                         robot=args.robot, truth_channel=args.truth_channel, seed=args.seed, k1=args.k1, k2=args.k2,
                         progress=False if args.json else None, channels=_channel_list(args.channels),
                         ignore=_channel_list(args.ignore))
    except ReplayError as e:
        raise UsageError(str(e)) from None
    ls = summary["log_summary"]
    warnings = ls.get("warnings", {})

    def count(v):
        return v.get("decoded", v.get("events")) if isinstance(v, dict) else v

    lines = [f"{args.log}: " + ", ".join(f"{ch} {count(v)}" for ch, v in ls.get("channels", {}).items())]
    roles = {k: v for k, v in summary["roles"].items() if v}
    lines.append(f"  {summary['generation']} messages, robot {summary['profile']}; read "
                 + ", ".join(f"{k} from {v}" for k, v in roles.items()))
    for w in summary["clock_warnings"]:
        lines.append(f"  clock: {w}")
    if any(warnings.values()) if isinstance(warnings, dict) else warnings:
        lines.append(f"  skipped: {warnings}")
    for p in summary.get("problems", ()):
        lines.append(f"  cannot replay: {p}")
    if "reference" in summary:
        r = summary["reference"]
        lines.append(f"  reference: {r['channel']} ({r['kind']})")
    if "ate" in summary:
        a = summary["ate"]
        lines.append(f"  {summary['slam']}: trajectory error RMS {a['rms']:.4f} m, mean {a['mean']:.4f}, "
                     f"median {a['median']:.4f}, std {a['std']:.4f}, min {a['min']:.4f}, max {a['max']:.4f}")
    if "ate_dead_reckoning" in summary:
        lines.append(f"  dead reckoning: trajectory error RMS {summary['ate_dead_reckoning']['rms']:.4f} m")
    if "ate" in summary:
        lines.append("  (errors after the rigid alignment that best fits the reference, as report Table V; "
                     "ate_unaligned in the JSON)")
    lines.append(f"  {summary['scans']} scans in {summary['wall_time_s']:.2f} s wall "
                 f"({summary['cpu_time_s']:.2f} s CPU); wrote {Path(args.out) / 'summary.json'}")
    emit(args, summary, "\n".join(lines))
    return EXIT_FAILED if summary.get("problems") else EXIT_OK


# --- botlab astar-test ---------------------------------------------------------------------------
def cmd_astar_test(args) -> int:
    from .astar_test import format_astar_test, run_astar_test
    directory = Path(args.directory)
    if not directory.is_dir():
        raise UsageError(f"{directory}: no such folder (it should hold NAME.map and NAME_poses.txt files)")
    try:
        result = run_astar_test(directory, robot_radius=args.radius, repeats=args.repeats)
    except (ValueError, FileNotFoundError) as e:
        raise UsageError(str(e)) from None
    emit(args, result, format_astar_test(result))
    return EXIT_OK if result["passed"] else EXIT_FAILED


# --- botlab calibrate ---------------------------------------------------------------------------
def cmd_calibrate(args) -> int:
    from .calibrate import compare_with_sim, format_table, run_calibration
    options = parse_sets(args.set)
    if args.backend == "sim":
        options.setdefault("world", args.world)
        options.setdefault("seed", args.seed)
    with hal.connect(args.backend, **options) as robot:
        show = sys.stderr.isatty() and not args.json

        def progress(r, proc):
            if show:
                print(f"\r  {proc.status:40s} {100 * proc.progress:5.1f} %", end="", file=sys.stderr)

        result = run_calibration(robot, steps=args.steps, hold_time=args.hold, on_step=progress)
        if show:
            print("", file=sys.stderr)
        comparison = compare_with_sim(result, robot) if robot.backend == "sim" else None
    payload = {k: result[k] for k in ("left", "right", "residuals", "points", "warnings", "ok", "duration_s")}
    if comparison is not None:
        payload["comparison"] = comparison
    if args.out:
        Path(args.out).write_text(json.dumps(payload, indent=2) + "\n")
    human = [f"calibration {'ok' if result['ok'] else 'FAILED'} in {result['duration_s']:.1f} s of robot time"]
    for wheel in ("left", "right"):
        line = result[wheel]
        human.append(f"  {wheel:5s}: slope_pos {line['slope_pos']:.6f}  intercept_pos {line['intercept_pos']:.6f}  "
                     f"slope_neg {line['slope_neg']:.6f}  intercept_neg {line['intercept_neg']:.6f}")
    human += [f"  warning: {w}" for w in result["warnings"]]
    if comparison is not None:
        human.append("against the simulator's true motors:\n" + format_table(comparison))
        human.append(f"  largest error {100 * comparison['max_rel_error']:.2f} %")
    if args.out:
        human.append(f"  wrote {args.out}")
    emit(args, payload, "\n".join(human))
    return EXIT_OK if result["ok"] else EXIT_FAILED


# --- botlab check-backend ------------------------------------------------------------------------
def cmd_check_backend(args) -> int:
    options = parse_sets(args.set)
    if args.backend == "sim":
        options.setdefault("world", args.world)
    robot = hal.connect(args.backend, **options)
    report = hal.check_backend(robot, raise_on_failure=False)
    emit(args, {"backend": args.backend, "passed": report.passed, "failed": dict(report.failed)}, str(report))
    return EXIT_OK if report.ok else EXIT_FAILED


# --- botlab bench ------------------------------------------------------------------------------
def cmd_bench(args) -> int:
    """Run one bench; exit 1 when it misses a target it prints (the misses go to stderr too, so
    `--json` runs say which), 0 when it meets them all, 2 for a bad `--target`."""
    from .targets import TargetError, parse_overrides
    try:
        args.target_values = parse_overrides(getattr(args, "targets", None))
        return _run_bench(args)
    except TargetError as e:
        raise UsageError(f"{args.target}: {e}") from None


def _run_bench(args) -> int:
    overrides = args.target_values
    if args.target == "compete":
        from .compete.commands import cmd_bench_compete
        return cmd_bench_compete(args)
    if args.target == "serial":
        from .bench_serial import cmd_bench_serial
        return cmd_bench_serial(args)
    if args.target == "vision":
        from .bench_vision import cmd_bench_vision
        return cmd_bench_vision(args)
    if args.target == "viewer":
        from .viewer.bench import cmd_bench_viewer
        return cmd_bench_viewer(args)
    if args.target == "emulated":
        from .bench_emulated import bench_emulated
        payload, human = bench_emulated(seed=1 if args.seed is None else args.seed, targets=overrides)
    elif args.target == "replay":
        from .bench_replay import bench_replay
        payload, human = bench_replay(args.data, targets=overrides)
    else:
        from .bench import run_bench
        payload, human = run_bench(args.target, args, overrides)
    return emit_bench(args, payload, human)


def emit_bench(args, payload: dict, human: str) -> int:
    """Print a bench's result (`emit`), the missed targets also on stderr with --json; its exit status."""
    from .targets import exit_status
    emit(args, payload, human)
    if getattr(args, "json", False) and payload.get("missed"):
        print(f"botlab bench {args.target}: targets missed:\n" + "\n".join(f"  - {m}" for m in payload["missed"]),
              file=sys.stderr)
    return exit_status(payload)


def _version() -> str:
    """The installed distribution's version (botlab-robotics)."""
    from importlib import metadata
    try:
        return metadata.version("botlab-robotics")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = BotlabParser(prog="botlab", description="Behaviour-tree missions for the MBot, in sim and on the robot.")
    parser.add_argument("--version", action="version", version=f"botlab {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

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
    p.set_defaults(func=cmd_sim)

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
    from .viewer.commands import add_run_arguments as add_view_arguments   # --view, --view-port, ...
    add_view_arguments(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("validate", help="check mission files; print every problem (exit 2 on any) and warning (exit 0)")
    p.add_argument("files", nargs="+")
    p.add_argument("--include-dir", action="append", default=None, metavar="DIR",
                   help="a folder besides the mission's own that include: may read from (repeatable)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--backend", default=None, choices=hal.backend_names(),
                   help="the backend to validate for (default: each mission's robot.backend): off the simulator, "
                        "expectations and nodes needing ground truth are refused")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("worlds", help="list the built-in worlds and their places (the names a mission may use)")
    p.add_argument("worlds", nargs="*", help="worlds to show (names, files or specs; default: the built-in ones)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_worlds)

    p = sub.add_parser("tree", help="show a mission's tree (unicode), or write it as .dot/.svg/.png")
    p.add_argument("mission")
    p.add_argument("--include-dir", action="append", default=None, metavar="DIR",
                   help="a folder besides the mission's own that include: may read from (repeatable)")
    p.add_argument("-o", "--output", default=None, help="file to write (.dot, .svg, .png)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.set_defaults(func=cmd_tree)

    p = sub.add_parser("nodes", help="list node types and plugins with their parameters")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_nodes)

    p = sub.add_parser("schema", help="print (or write) the JSON Schema of mission files")
    p.add_argument("-o", "--output", default=None)
    p.set_defaults(func=cmd_schema)

    p = sub.add_parser("replay", help="run SLAM on an LCM log; map, trajectory and its error")
    p.add_argument("log", help="LCM event log")
    p.add_argument("--slam", default="full", choices=["full", "mapping", "localization", "none"])
    p.add_argument("--map", default=None, help=".map file (localization)")
    p.add_argument("--particles", type=positive_int, default=1000)
    p.add_argument("--robot", default=None, help=f"robot profile: {', '.join(sorted(hal_profiles.PROFILES))} "
                                                 "(default: the one of the log's message generation)")
    p.add_argument("--truth-channel", default=None,
                   help="reference pose channel (default: GROUND_TRUTH_POSE, TRUE_POSE, MAEBOT_POSE, a "
                        "motion-capture channel, then SLAM_POSE: the first the log has)")
    p.add_argument("--channels", action="append", default=None, metavar="A,B",
                   help="read only these channels (repeatable)")
    p.add_argument("--ignore", action="append", default=None, metavar="CHANNEL",
                   help="leave this channel out, as if the log did not have it (repeatable)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the particle filter (default 0)")
    p.add_argument("--k1", type=non_negative_float, default=None,
                   help="action model rotational noise [rad^2/rad] (default 0.05, set for real robots' odometry)")
    p.add_argument("--k2", type=non_negative_float, default=None, help="action model translational noise [m^2/m] (default 0.025)")
    p.add_argument("--out", default="runs/replay")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("astar-test", help="the course's astar_test on a folder of .map grids and poses (report Table VI)")
    p.add_argument("directory")
    p.add_argument("--radius", type=non_negative_float, default=0.1, help="robot radius [m] (default 0.1, as the course)")
    p.add_argument("--repeats", type=positive_int, default=1, help="plans per problem (default 1)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_astar_test)

    p = sub.add_parser("detect", help="find AprilTags in images: ids, corners, poses; draw them")
    p.add_argument("images", nargs="+", metavar="IMAGE")
    p.add_argument("--family", default="36h11", choices=["36h11", "25h9", "16h5"])
    p.add_argument("--backend", default="apriltag", choices=["apriltag", "opencv"])
    p.add_argument("--intrinsics", metavar="FILE", help="camera calibration (YAML/JSON: K, dist)")
    p.add_argument("--size", type=positive_float, metavar="M", help="tag black square side [m] (needs --intrinsics)")
    p.add_argument("--draw", metavar="OUT.png", help="write the image with the tags drawn")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=lambda a: __import__("botlab.behaviors.detect_cli", fromlist=["cmd_detect"]).cmd_detect(a))

    p = sub.add_parser("calibrate-camera", help="camera intrinsics and distortion from checkerboard photos")
    p.add_argument("images", nargs="+", metavar="IMAGE")
    p.add_argument("--board", required=True, metavar="COLSxROWS", help="inner corners of the board, e.g. 9x6")
    p.add_argument("--square", required=True, type=positive_float, metavar="M", help="side of one square [m]")
    p.add_argument("--out", default="camera.yaml", help="calibration file to write (.yaml or .json)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=lambda a: __import__("botlab.behaviors.detect_cli", fromlist=["x"]).cmd_calibrate_camera(a))

    p = sub.add_parser("calibrate", help="measure the wheel duty/speed lines by driving (report Table II)")
    p.add_argument("--backend", default="sim", choices=hal.backend_names())
    p.add_argument("--world", default="empty")
    p.add_argument("--seed", type=non_negative_int, default=1)
    p.add_argument("--steps", type=int_at_least(3), default=21, help="duty steps per direction (default 21)")
    p.add_argument("--hold", type=positive_float, default=0.5, help="seconds per step (default 0.5)")
    p.add_argument("--out", default=None, help="write the calibration as JSON here")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("check-backend", help="run the HAL conformance checks on a backend")
    p.add_argument("--backend", default="sim", choices=hal.backend_names())
    p.add_argument("--world", default="empty")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_check_backend)

    p = sub.add_parser("bench", help="benchmarks that print their figures (JSON with --json); exit 1 when a target "
                                     "is missed")
    p.add_argument("target", choices=["sim", "runner", "slam", "planning", "replay", "vision", "compete", "serial",
                                      "viewer", "emulated"],
                   help="what to measure")
    p.add_argument("--mission", default=None, help="bench viewer: the mission (default missions/maze_explore.yaml)")
    p.add_argument("--quick", action="store_true", help="bench vision: a 72-frame sweep and smaller scene and clutter sets (~12 s)")
    p.add_argument("--backend", action="append", choices=["apriltag", "opencv"], help="bench vision: backends")
    p.add_argument("--seed", type=non_negative_int, default=None, help="bench vision: seed of the sweep (default 0); "
                   "bench emulated: the emulator's seed (default 1)")
    p.add_argument("--data", default=None, help="bench planning: folder of the course's A* grids (default "
                   "../shared/data/botlab/astar); bench replay: folder of LCM logs (default ../shared/data/lcm/real)")
    p.add_argument("--duration", type=positive_float, default=60.0, help="sim seconds per measurement (default 60; bench "
                   "runner: 60 s = 3000 ticks)")
    p.add_argument("--world", default="drive_maze", help="(bench compete: default maze:rows=2,cols=2)")
    p.add_argument("--episodes", type=positive_int, default=100, help="bench compete: maze episodes per worker count (default 100)")
    p.add_argument("--workers", type=positive_int_list, default=[1, 2], help="bench compete: worker counts to compare (default 1,2)")
    p.add_argument("--port", default=None, help="bench serial: a real robot's Pico port (default: the emulator; the wheels turn)")
    p.add_argument("--samples", type=positive_int, default=20, help="bench serial: velocity commands timed (default 20)")
    p.add_argument("--target", dest="targets", action="append", metavar="NAME=VALUE",
                   help="replace a target's threshold (repeatable), e.g. --target overhead=1.5; an unknown NAME "
                        "lists the bench's targets")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("emulate", help="an emulated MBot (Pico firmware + RPLidar on pseudo-terminals) for --backend mbot; "
                                       "prints 'pico=PATH lidar=PATH' first")
    from botlab.hal.emulator.program import add_arguments as add_emulate_arguments
    add_emulate_arguments(p)
    p.set_defaults(func=lambda a: __import__("botlab.hal.emulator.program", fromlist=["run"]).run(a))

    from .doctor import add_parser as add_doctor_parser
    add_doctor_parser(sub)

    p = sub.add_parser("view", help="replay a recorded run in the web viewer: timeline, map, tree, blackboard")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run folder (what `botlab run` writes)")
    p.add_argument("--port", type=port, default=8765, help="port (default 8765; 0: any free port)")
    p.add_argument("--host", default="127.0.0.1", help="address (default 127.0.0.1, this machine only)")
    p.set_defaults(func=lambda a: __import__("botlab.behaviors.viewer.commands", fromlist=["cmd_view"]).cmd_view(a))

    from .compete.commands import add_parsers as add_compete_parsers   # compete, report
    add_compete_parsers(sub)

    from .shipped import add_parsers as add_shipped_parsers   # missions, init
    add_shipped_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:          # bad usage (BotlabParser printed it) or --help: its status, not an exit
        return e.code
    if getattr(args, "include_dir", None):
        from .mission import INCLUDE_PATH_ENV
        os.environ[INCLUDE_PATH_ENV] = os.pathsep.join(
            [*filter(None, os.environ.get(INCLUDE_PATH_ENV, "").split(os.pathsep)), *args.include_dir])
    try:
        return args.func(args)
    except (UsageError, hal.HalError) as e:
        print(f"botlab {args.command}: {e}" if "\n" not in str(e) else f"botlab {args.command}:\n{e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"botlab {args.command}: interrupted (robot stopped)", file=sys.stderr)
        return 130
    except BrokenPipeError:          # `botlab nodes | head`: the reader left; nothing to report
        sys.stderr.close()
        return EXIT_OK


if __name__ == "__main__":
    # `python -m botlab.behaviors.cli`: run the importable module's main, so that the modules which
    # import `behaviors.cli` (UsageError, emit) and this one share one set of classes.
    from botlab.behaviors.cli import main as _main
    sys.exit(_main())

"""The `botlab` command line.

    botlab sim [--world drive_maze] [--seed 1] [--out runs/sim] [--set robot.slip=0.1] [--json]
    botlab bench sim [--duration 60] [--json]
    botlab check-backend [--backend sim] [--world empty]

Exit status: 0 success, 1 the work failed (a drive timed out, a check did not pass), 2 bad
usage or bad input. With `--json`, exactly one JSON object goes to stdout; human text to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import yaml

import hal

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
        route = robot.route()
        if args.video:
            video = robot.start_video(out / "run.avi", fps=10.0)
        result = scripted_drive(robot, route, timeout=args.timeout, laps=args.laps,
                                on_step=(lambda r: r.video_frame()) if video else None)
        summary = robot.summary()
        picture = robot.render_topdown(out / "topdown.png", title=f"{summary['world']} seed {summary['seed']}")
        if video:
            robot.stop_video()
    wall = time.monotonic() - wall0
    truth, odo = summary["true_pose"], summary["odometry_pose"]
    summary.update({
        "command": "sim",
        "status": result.status,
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
             f"odometry error {summary['odometry_error_m']:.3f} m\n"
             f"  wrote {out / 'summary.json'} and {picture}")
    emit(args, summary, human)
    return EXIT_OK if result.status == "SUCCESS" else EXIT_FAILED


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
    from .bench import run_bench
    payload, human = run_bench(args.target, args)
    emit(args, payload, human)
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="botlab", description="Behaviour-tree missions for the MBot, in sim and on the robot.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("sim", help="drive a world's checkpoints in simulation; write a picture and summary.json")
    p.add_argument("--world", default="drive_maze", help="built-in world name, YAML world file or .map grid (default drive_maze)")
    p.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    p.add_argument("--out", default="runs/sim", help="output folder (default runs/sim)")
    p.add_argument("--timeout", type=float, default=300.0, help="give up after this many sim seconds (default 300)")
    p.add_argument("--laps", type=int, default=1, help="drive the route this many times (default 1)")
    p.add_argument("--camera-rate", type=float, default=0.0, help="render camera frames at this rate [Hz] (default off)")
    p.add_argument("--video", action="store_true", help="also write a top-down video run.avi")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="sim option, e.g. robot.slip=0.1 (repeatable)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=cmd_sim)

    p = sub.add_parser("check-backend", help="run the HAL conformance checks on a backend")
    p.add_argument("--backend", default="sim", choices=hal.backend_names())
    p.add_argument("--world", default="empty")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_check_backend)

    p = sub.add_parser("bench", help="benchmarks that print their figures (JSON with --json)")
    p.add_argument("target", choices=["sim"], help="what to measure")
    p.add_argument("--duration", type=float, default=60.0, help="sim seconds per measurement (default 60)")
    p.add_argument("--world", default="drive_maze")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (UsageError, hal.HalError) as e:
        print(f"botlab {args.command}: {e}" if "\n" not in str(e) else f"botlab {args.command}:\n{e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"botlab {args.command}: interrupted (robot stopped)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""`botlab bench TARGET`: the benchmarks, a subcommand each; this module only wires them.

    botlab bench sim [--world drive_maze] [--duration 60] [--target rtf_lidar=100] [--json]
    botlab bench runner|slam|planning|replay|vision|serial|emulated|viewer|compete ... [--json]

Each target's code is beside what it measures: behaviors.bench.* (sim, runner, slam, planning,
replay, vision, serial, emulated), behaviors.viewer.bench, behaviors.compete.bench. A bench
returns (payload, human text); here it is printed (`emit_bench`) and judged: exit 1 when it
missed a target it prints (the misses go to stderr too, so `--json` runs say which), 0 when it
met them all, 2 for a bad `--target` (`botlab bench: TARGET: ...`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .common import (EXIT_FAILED, EXIT_INTERRUPTED, UsageError, emit, non_negative_int, positive_float,
                     positive_int, positive_int_list)


def _sim(args):
    from ..bench.sim import bench_sim
    return bench_sim(args.world, args.duration, args.target_values)


def _runner(args):
    from ..bench.runner import bench_runner, format_bench_runner
    # --duration: sim seconds of the run (3000 ticks of 20 ms by default)
    r = bench_runner(ticks=max(1, int(round(args.duration / 0.02))), targets=args.target_values)
    return {"bench": "runner", **r}, format_bench_runner(r, args.target_values)


def _slam(args):
    from ..bench.slam import bench_slam
    return bench_slam(args.target_values)


def _planning(args):
    from ..bench.planning import bench_planning
    return bench_planning(args.data, args.target_values)


def _replay(args):
    from ..bench.replay import bench_replay
    return bench_replay(args.data, targets=args.target_values)


def _emulated(args):
    from ..bench.emulated import bench_emulated
    return bench_emulated(seed=1 if args.seed is None else args.seed, targets=args.target_values)


def _serial(args):
    from ..bench.serial import format_bench_serial, run_bench_serial
    try:
        result = run_bench_serial(port=args.port, samples=args.samples or 20, seed=args.seed or 0,
                                  targets=args.target_values)
    except (RuntimeError, OSError) as e:
        print(f"botlab bench serial: {e}", file=sys.stderr)
        return EXIT_FAILED
    return result, format_bench_serial(result)


def _viewer(args):
    from ..viewer.bench import DEFAULT_MISSION, bench_viewer, format_bench_viewer
    path = Path(args.mission) if args.mission else DEFAULT_MISSION
    if not path.is_file():
        raise UsageError(f"{path}: no such mission file (bench viewer --mission FILE)")
    result = bench_viewer(path, duration=args.duration, targets=args.target_values)   # MissionError: main's
    return result, format_bench_viewer(result)


def _compete(args):
    from ..compete.bench import bench_compete
    done = bench_compete(episodes=args.episodes, workers=args.workers, world=args.world, targets=args.target_values,
                         progress=sys.stderr.isatty() and not args.json)
    return EXIT_INTERRUPTED if done is None else done


def _vision(args):
    """Its own printing: with --json the JSON on stdout and the table on stderr."""
    from ..bench.vision import bench_vision
    result, text = bench_vision(quick=args.quick, backends=args.backend, seed=args.seed or 0,
                                targets=args.target_values, show_progress=sys.stderr.isatty())
    if args.json:
        print(json.dumps(result))
        print(text, file=sys.stderr)
    else:
        print(text)
    return 0 if result["meets_targets"] else 1


#: target -> (help, the function running it: (payload, human text) or an exit status).
BENCHES = {
    "sim": ("the simulator's real-time factor, lidar on and with the camera, and the lidar cast against its peers",
            _sim),
    "runner": ("the botlab runner's ticks per second on a 51-node tree against bare py_trees", _runner),
    "slam": ("particle-filter update times (report Table IV) and the mapper's scans per second", _slam),
    "planning": ("A* against networkx and pyastar2d, and the course's astar_test", _planning),
    "replay": ("full SLAM on every real log of a folder against dead reckoning (docs/slam.md)", _replay),
    "vision": ("AprilTag detection and pose accuracy of both backends on sim2d frames", _vision),
    "compete": ("the maze event's throughput with 1 and 2 workers, and identical outcomes", _compete),
    "serial": ("the Pico serial link's latency and throughput (the emulator, or a robot with --port)", _serial),
    "viewer": ("what the live viewer costs a mission's sim speed", _viewer),
    "emulated": ("the speed run on the emulated robot in real time, scored on its true poses", _emulated),
}


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks that print their figures (JSON with --json); exit 1 when a target "
                                     "is missed")
    targets = p.add_subparsers(dest="target", required=True, help="what to measure")
    for name, (what, _) in BENCHES.items():
        t = targets.add_parser(name, help=what, description=f"botlab bench {name}: {what}.")
        t.error_prog = p.prog                 # `botlab bench: --seed: ...`, as when the target was an argument
        _add_options(name, t)
        t.add_argument("--target", dest="targets", action="append", metavar="NAME=VALUE",
                       help="replace a target's threshold (repeatable), e.g. --target overhead=1.5; an unknown NAME "
                            "lists the bench's targets")
        t.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def _add_options(name: str, t) -> None:
    """The options of bench `name` (each bench's own; --target and --json are every bench's)."""
    if name in ("sim", "runner", "viewer"):
        t.add_argument("--duration", type=positive_float, default=60.0,
                       help={"sim": "sim seconds per measurement (default 60)",
                             "runner": "sim seconds of the run (default 60 s = 3000 ticks)",
                             "viewer": "sim seconds of each run (default 60)"}[name])
    if name in ("sim", "compete"):
        t.add_argument("--world", default="drive_maze" if name == "sim" else None,
                       help="the world (default drive_maze)" if name == "sim" else "the maze world (default "
                                                                                  "maze:rows=2,cols=2)")
    if name in ("planning", "replay"):
        t.add_argument("--data", default=None,
                       help="folder of the course's A* grids (default ../shared/data/botlab/astar)" if name == "planning"
                       else "folder of LCM logs (default ../shared/data/lcm/real)")
    if name in ("vision", "emulated", "serial"):
        t.add_argument("--seed", type=non_negative_int, default=None,
                       help={"vision": "seed of the sweep (default 0)", "emulated": "the emulator's seed (default 1)",
                             "serial": "the emulator's seed and the commands' phases (default 0)"}[name])
    if name == "vision":
        t.add_argument("--quick", action="store_true", help="a 72-frame sweep and smaller scene and clutter sets (~12 s)")
        t.add_argument("--backend", action="append", choices=["apriltag", "opencv"], help="backends (repeatable; "
                                                                                        "default both)")
    if name == "compete":
        t.add_argument("--episodes", type=positive_int, default=100, help="maze episodes per worker count (default 100)")
        t.add_argument("--workers", type=positive_int_list, default=[1, 2], help="worker counts to compare (default 1,2)")
    if name == "serial":
        t.add_argument("--port", default=None, help="a real robot's Pico port (default: the emulator; the wheels turn)")
        t.add_argument("--samples", type=positive_int, default=20, help="velocity commands timed (default 20)")
    if name == "viewer":
        t.add_argument("--mission", default=None, help="the mission (default missions/maze_explore.yaml)")


def run(args) -> int:
    """Run one bench; its exit status (see the module doc)."""
    from ..bench.targets import TargetError, parse_overrides
    try:
        args.target_values = parse_overrides(args.targets)
        done = BENCHES[args.target][1](args)
    except TargetError as e:
        raise UsageError(f"{args.target}: {e}") from None
    if isinstance(done, int):
        return done
    payload, human = done
    return emit_bench(args, payload, human)


def emit_bench(args, payload: dict, human: str) -> int:
    """Print a bench's result (`emit`), the missed targets also on stderr with --json; its exit status."""
    from ..bench.targets import exit_status
    emit(args, payload, human)
    if getattr(args, "json", False) and payload.get("missed"):
        print(f"botlab bench {args.target}: targets missed:\n" + "\n".join(f"  - {m}" for m in payload["missed"]),
              file=sys.stderr)
    return exit_status(payload)

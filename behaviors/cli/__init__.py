"""The `botlab` command line: one module per command (or family of commands) in this package.

    botlab sim [--world drive_maze] [--seed 1] [--out runs/sim] [--set robot.slip=0.1] [--json]
    botlab run missions/speed_run.yaml [--backend mbot] [--json]
    botlab bench sim [--duration 60] [--target rtf_lidar=100] [--json]
    botlab check-backend [--backend sim] [--world empty]

Exit status: 0 success, 1 the work failed (a drive timed out, a check did not pass, a bench
missed a target it prints), 2 bad usage or bad input. With `--json`, exactly one JSON object
goes to stdout; human text to stderr.

Each command module has `add_parser(subparsers)` (its parser, `func` set to its `run`) and
`run(args) -> int`; `COMMANDS` lists them in the order `botlab --help` shows them. `common`
holds what they share (exit codes, `emit`, `--set`, the argparse types, `UsageError`). A
command reports bad input by raising a `BotlabError` (behaviors.errors: the mission's, the
runner's, ... and `UsageError`) or hal's `HalError`; `main` prints it as `botlab COMMAND:
MESSAGE` and returns 2.
"""

from __future__ import annotations

import os
import sys

from botlab import hal

from . import (astar_test, bench, calibrate, check_backend, compete, detect, doctor, emulate, missions, nodes,
               replay, run, sim, tree, validate, view, worlds)
from .common import EXIT_OK, EXIT_USAGE, BotlabError, BotlabParser

#: The command modules, in the order of `botlab --help` (a family module adds several commands:
#: nodes+schema, detect+calibrate-camera, compete+report, missions+init).
COMMANDS = (sim, run, validate, worlds, tree, nodes, replay, astar_test, detect, calibrate, check_backend, bench,
            emulate, doctor, view, compete, missions)


def _version() -> str:
    """The installed distribution's version (botlab-robotics)."""
    from importlib import metadata
    try:
        return metadata.version("botlab-robotics")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> BotlabParser:
    parser = BotlabParser(prog="botlab", description="Behaviour-tree missions for the MBot, in sim and on the robot.")
    parser.add_argument("--version", action="version", version=f"botlab {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:          # bad usage (BotlabParser printed it) or --help: its status, not an exit
        return e.code  # type: ignore[return-value]  # argparse exits with an int status
    if getattr(args, "include_dir", None):
        from ..mission import INCLUDE_PATH_ENV
        os.environ[INCLUDE_PATH_ENV] = os.pathsep.join(
            [*filter(None, os.environ.get(INCLUDE_PATH_ENV, "").split(os.pathsep)), *args.include_dir])
    try:
        return args.func(args)
    except (BotlabError, hal.HalError) as e:
        print(f"botlab {args.command}: {e}" if "\n" not in str(e) else f"botlab {args.command}:\n{e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"botlab {args.command}: interrupted (robot stopped)", file=sys.stderr)
        return 130
    except BrokenPipeError:          # `botlab nodes | head`: the reader left; nothing to report
        sys.stderr.close()
        return EXIT_OK


__all__ = ["COMMANDS", "build_parser", "main"]

"""`botlab astar-test DIR`: the course's astar_test on a folder of .map grids and poses (report
Table VI), by `plugins.planning.astar_test`. Exit 1 when a problem is not correct.
"""

from __future__ import annotations

from pathlib import Path

from .common import EXIT_FAILED, EXIT_OK, UsageError, emit, non_negative_float, positive_int


def add_parser(sub) -> None:
    p = sub.add_parser("astar-test", help="the course's astar_test on a folder of .map grids and poses (report Table VI)")
    p.add_argument("directory")
    p.add_argument("--radius", type=non_negative_float, default=0.1, help="robot radius [m] (default 0.1, as the course)")
    p.add_argument("--repeats", type=positive_int, default=1, help="plans per problem (default 1)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from botlab.plugins.planning.astar_test import format_astar_test, run_astar_test
    directory = Path(args.directory)
    if not directory.is_dir():
        raise UsageError(f"{directory}: no such folder (it should hold NAME.map and NAME_poses.txt files)")
    try:
        result = run_astar_test(directory, robot_radius=args.radius, repeats=args.repeats)
    except (ValueError, FileNotFoundError) as e:
        raise UsageError(str(e)) from None
    emit(args, result, format_astar_test(result))
    return EXIT_OK if result["passed"] else EXIT_FAILED

"""`botlab check-backend [--backend sim]`: run the HAL conformance checks (hal.checks) on a backend.
Exit 1 when a check fails.
"""

from __future__ import annotations

from botlab import hal

from .common import EXIT_FAILED, EXIT_OK, emit, parse_sets


def add_parser(sub) -> None:
    p = sub.add_parser("check-backend", help="run the HAL conformance checks on a backend")
    p.add_argument("--backend", default="sim", choices=hal.backend_names())
    p.add_argument("--world", default="empty")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    options = parse_sets(args.set)
    if args.backend == "sim":
        options.setdefault("world", args.world)
    robot = hal.connect(args.backend, **options)
    report = hal.check_backend(robot, raise_on_failure=False)
    emit(args, {"backend": args.backend, "passed": report.passed, "failed": dict(report.failed)}, str(report))
    return EXIT_OK if report.ok else EXIT_FAILED

"""`botlab validate FILE ...`: check mission files; print every problem (exit 2 on any) and
warning (exit 0).
"""

from __future__ import annotations

import json
import sys

from botlab import hal

from .common import EXIT_OK, EXIT_USAGE, mission_overrides


def add_parser(sub) -> None:
    p = sub.add_parser("validate", help="check mission files; print every problem (exit 2 on any) and warning (exit 0)")
    p.add_argument("files", nargs="+")
    p.add_argument("--include-dir", action="append", default=None, metavar="DIR",
                   help="a folder besides the mission's own that include: may read from (repeatable)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--backend", default=None, choices=hal.backend_names(),
                   help="the backend to validate for (default: each mission's robot.backend): off the simulator, "
                        "expectations and nodes needing ground truth are refused")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    """Load each mission; with `--backend` (else each mission's `robot.backend`), also refuse what
    that backend cannot give: expectations and nodes that need ground truth off the simulator."""
    from ..expect import has_ground_truth
    from ..mission import MissionError, load_mission
    from ..shipped import resolve
    failed = 0
    results: dict = {}
    warnings: dict = {}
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

"""`botlab worlds [WORLD ...]`: the built-in worlds and the generated ones, with the places a
mission may name.
"""

from __future__ import annotations

from .common import EXIT_OK, UsageError, emit


def add_parser(sub) -> None:
    p = sub.add_parser("worlds", help="list the built-in worlds and their places (the names a mission may use)")
    p.add_argument("worlds", nargs="*", help="worlds to show (names, files or specs; default: the built-in ones)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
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

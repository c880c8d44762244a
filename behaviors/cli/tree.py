"""`botlab tree MISSION [-o FILE]`: show a mission's tree (unicode), or write it as .dot/.svg/.png.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .common import EXIT_OK, UsageError, load_mission_arg


def add_parser(sub) -> None:
    p = sub.add_parser("tree", help="show a mission's tree (unicode), or write it as .dot/.svg/.png")
    p.add_argument("mission")
    p.add_argument("--include-dir", action="append", default=None, metavar="DIR",
                   help="a folder besides the mission's own that include: may read from (repeatable)")
    p.add_argument("-o", "--output", default=None, help="file to write (.dot, .svg, .png)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.set_defaults(func=run)


def run(args) -> int:
    import py_trees
    from ..mission import build_tree
    mission = load_mission_arg(args.mission, args.set)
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
            out.write_bytes(data)  # type: ignore[arg-type]  # bytes for an image format
        print(f"wrote {out}", file=sys.stderr)
    else:
        print(py_trees.display.unicode_tree(root))
    return EXIT_OK

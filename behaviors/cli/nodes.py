"""`botlab nodes`: the node types and plugins with their parameters; `botlab schema`: the JSON
Schema of mission files. What a mission may say.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .common import EXIT_OK


def add_parser(sub) -> None:
    p = sub.add_parser("nodes", help="list node types and plugins with their parameters")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)
    p = sub.add_parser("schema", help="print (or write) the JSON Schema of mission files")
    p.add_argument("-o", "--output", default=None)
    p.set_defaults(func=run)


def run(args) -> int:
    return cmd_schema(args) if args.command == "schema" else cmd_nodes(args)


def cmd_nodes(args) -> int:
    from ..registry import Registry
    registry = Registry.default()
    if args.json:
        payload = {"nodes": {n: {"kind": s.kind, "doc": s.doc, "reads": s.reads, "writes": s.writes,
                                 "plugin_kind": s.plugin_kind,
                                 "plugin_choices": {name: {"kind": c.kind, "default": c.default}
                                                    for name, c in s.plugins.items()},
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
            for param, choice in spec.plugins.items():
                print(f"      {param}: a {choice.kind} plugin (built-in: {choice.default})")
    print("plugins:")
    for name, spec in sorted(registry.plugins.items()):
        print(f"  {name} ({spec.kind}): {spec.doc}")
        for p in spec.params:
            print(f"      {p.describe()}")
    return EXIT_OK


def cmd_schema(args) -> int:
    from ..schema import mission_schema
    text = json.dumps(mission_schema(), indent=2)
    if args.output:
        Path(args.output).write_text(text + "\n")
        print(f"wrote {args.output}", file=sys.stderr)
    else:
        print(text)
    return EXIT_OK

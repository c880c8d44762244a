"""`botlab missions`: the example missions shipped with botlab (behaviors.shipped), a name and a
line each; `botlab init DIR [--force]`: copy them (and their README) to DIR, to edit and run.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from ..shipped import describe, missions_dir, shipped


def add_parser(sub) -> None:
    p = sub.add_parser("missions", help="list the example missions shipped with botlab (run one by name)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=run)

    p = sub.add_parser("init", help="copy the shipped example missions into a folder, to edit and run")
    p.add_argument("dir", metavar="DIR", help="the folder (made if missing)")
    p.add_argument("--force", action="store_true", help="overwrite files of the same name")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    return cmd_init(args) if args.command == "init" else cmd_missions(args)


def _usage(message: str) -> int:
    """Bad input, as the command line reports it: one line on stderr, exit 2."""
    print(f"botlab init: {message}", file=sys.stderr)
    return 2


def cmd_missions(args) -> int:
    rows = [describe(p) for p in shipped().values()]
    if args.json:
        print(json.dumps({"missions": rows, "folder": str(missions_dir())}))
        return 0
    width = max((len(r["name"]) for r in rows), default=0)
    for r in rows:
        print(f"{r['name']:<{width}}  {r['description']}")
    print(f"\nbotlab run NAME runs one; botlab init DIR copies them to edit ({missions_dir()})", file=sys.stderr)
    return 0


def cmd_init(args) -> int:
    """Copy every shipped mission and the folder's README.md into DIR; refuse (exit 2) to
    overwrite a file without --force, naming each."""
    dest = Path(args.dir)
    if dest.exists() and not dest.is_dir():
        return _usage(f"{dest}: exists and is not a folder")
    sources = list(shipped().values())
    readme = missions_dir() / "README.md"
    if readme.is_file():
        sources.append(readme)
    clashes = [dest / s.name for s in sources if (dest / s.name).exists()]
    if clashes and not args.force:
        return _usage("would overwrite " + ", ".join(str(c) for c in clashes) + " (--force overwrites)")
    dest.mkdir(parents=True, exist_ok=True)
    copied = []
    for src in sources:
        shutil.copyfile(src, dest / src.name)
        copied.append(str(dest / src.name))
    if args.json:
        print(json.dumps({"dir": str(dest), "copied": copied}))
    else:
        print(f"copied {len(copied)} files to {dest}/:\n" + "\n".join(f"  {Path(c).name}" for c in copied))
        example = dest / "speed_run.yaml"
        print(f"next: botlab validate {dest}/*.yaml; botlab run {example}", file=sys.stderr)
    return 0

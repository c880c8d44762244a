"""The example missions shipped inside botlab (the package data `botlab.missions`, the
repository's `missions/` folder), wherever botlab is installed.

    botlab missions [--json]        list them: name and a one-line description
    botlab run speed_run            a bare name runs the shipped mission of that name
    botlab init DIR [--force]       copy them (and their README) to DIR, to edit and run

`resolve(arg)` is how a command turns its mission argument into a file: a path that exists is
that file; otherwise a name (`speed_run`, `speed_run.yaml` or `missions/speed_run.yaml`) is
the shipped mission of that name. Events name their default mission by name, so
`botlab compete speed_run` finds it from any folder.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
from importlib import resources
from pathlib import Path

import yaml

PACKAGE = "botlab.missions"
SUFFIXES = (".yaml", ".yml")
LINE = 100                 # characters of description `botlab missions` shows


def missions_dir() -> Path:
    """The folder of the shipped missions (in an editable install, the repository's missions/)."""
    return Path(str(resources.files(PACKAGE)))


def shipped() -> dict[str, Path]:
    """Shipped mission name (the file's stem) -> its file, sorted by name."""
    folder = missions_dir()
    return {p.stem: p for p in sorted(folder.iterdir()) if p.suffix in SUFFIXES and p.is_file()}


def shipped_name(arg: str | Path) -> str | None:
    """The shipped mission `arg` names (`speed_run`, `speed_run.yaml`, `missions/speed_run.yaml`),
    or None when it names none."""
    text = str(arg)
    if text.startswith("missions/"):
        text = text[len("missions/"):]
    if "/" in text or "\\" in text:
        return None
    for suffix in SUFFIXES:
        text = text.removesuffix(suffix)
    return text if text in shipped() else None


def resolve(arg: str | Path, prefer_shipped: bool = False) -> Path:
    """The mission file `arg` means: an existing path, else the shipped mission it names, else
    `Path(arg)` unchanged (whose loading then reports the missing file). With `prefer_shipped`
    (an event's default mission), the shipped one wins over a file of the same relative path."""
    path = Path(arg)
    name = shipped_name(arg)
    if name is not None and (prefer_shipped or not path.exists()):
        return shipped()[name]
    return path


def describe(path: Path) -> dict:
    """`{"name", "file", "description"}` of a mission file: the description's first sentence,
    cut to about LINE characters."""
    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError):
        doc = {}
    text = " ".join(str(doc.get("description", "")).split()) if isinstance(doc, dict) else ""
    first = re.split(r"(?<=[.!?])\s+(?=[A-Z])", text, maxsplit=1)[0] if text else ""
    if len(first) > LINE:
        first = first[:LINE].rsplit(" ", 1)[0].rstrip(",;:") + " ..."
    return {"name": path.stem, "file": path.name, "description": first}


# --------------------------------------------------------------------------- commands
def add_parsers(sub) -> None:
    p = sub.add_parser("missions", help="list the example missions shipped with botlab (run one by name)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=cmd_missions)

    p = sub.add_parser("init", help="copy the shipped example missions into a folder, to edit and run")
    p.add_argument("dir", metavar="DIR", help="the folder (made if missing)")
    p.add_argument("--force", action="store_true", help="overwrite files of the same name")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=cmd_init)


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

"""The example missions shipped inside botlab (the package data `botlab.missions`, the
repository's `missions/` folder), wherever botlab is installed.

    botlab missions [--json]        list them: name and a one-line description
    botlab run speed_run            a bare name runs the shipped mission of that name
    botlab init DIR [--force]       copy them (and their README) to DIR, to edit and run

(The commands `missions` and `init` are behaviors.cli.missions.)

`resolve(arg)` is how a command turns its mission argument into a file: a path that exists is
that file; otherwise a name (`speed_run`, `speed_run.yaml` or `missions/speed_run.yaml`) is
the shipped mission of that name. Events name their default mission by name, so
`botlab compete speed_run` finds it from any folder.
"""

from __future__ import annotations

import re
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

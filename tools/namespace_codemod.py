#!/usr/bin/env python3
"""Rewrite the repository's references to its four packages into the one `botlab.` namespace.

The folders stay where they are (`hal/`, `behaviors/`, `plugins/`, `sim2d/`); pyproject.toml maps
them to `botlab.hal`, `botlab.behaviors`, `botlab.plugins` and `botlab.sim2d` (issue 20). This
script rewrites what names them as modules, so that a branch written against the old top-level
names can be brought over after a merge by running it again:

    python3 tools/namespace_codemod.py            # rewrite in place; lists the files changed
    python3 tools/namespace_codemod.py --check    # change nothing; exit 1 if anything is left

It is idempotent: what it writes never matches again (a second run changes nothing).

On a tree where other branches have landed since, regenerate the codemod's commit instead of
merging it (the hand-made commits of issue 20 then apply as they are): rebase the branch onto
main with that commit's `pick` line replaced by

    exec python3 tools/namespace_codemod.py && git add -A && git commit -m "Run tools/namespace_codemod.py"

(or, after a plain merge, run the script and commit what it changed; `--check` must say 0).

What it rewrites, in every file git knows of (tracked, or new and not ignored) ending in .py,
.md, .toml, .yaml/.yml, .cfg, .ini, .sh, .txt, and in Makefile and .ci/run:

- import statements, at the start of a line or after `;`, a quote, `(` or a `>>>` prompt, so
  also those in docs' code blocks, doctests and `python -c "..."` strings:
      import hal                  -> from botlab import hal
      import hal as h             -> import botlab.hal as h
      import hal.profiles         -> import botlab.hal.profiles   (plus `from botlab import hal`
                                     on the line before when the file uses `hal.` and binds it
                                     nowhere else)
      import sys, hal.messages    -> import sys, botlab.hal.messages   (a bare `hal` in a list:
                                     `botlab.hal as hal`)
      from plugins.slam import X  -> from botlab.plugins.slam import X
- modules named to run or load: `-m behaviors.cli` (shell, docs, and `"-m", "behaviors.cli"` in
  argument lists), `__import__("...")`, `import_module("...")`, `find_spec("...")`,
  `getLogger("...")`, `logger="..."`, `patch("...")` and string targets of `setattr`/`delattr`
  (monkeypatch);
- entry-point strings `"pkg.module:attr"` anywhere (`"hal.backends.sim:SimRobot"`);
- YAML keys `use:`, `plugin:`, `module:`, `entry_point:` whose value is one of our modules;
- pyproject.toml: the values of `[project.scripts]` and `[project.entry-points.*]` (the pytest11
  plugin is a bare module); in `[tool.importlinter]` every module named in a contract (sources,
  forbidden, layers, `ignored_imports` such as "hal.backends.sim -> sim2d.**"; not the contracts'
  `name`s) and `root_packages`, which becomes ["botlab"].

What it leaves alone: prose, paths (`hal/backends/sim.py` is still where the file is), other
strings that merely start with a package name (for example the seed stream label
b"sim2d.scoring.arena", which would change every randomized arena), and itself, its test and
CHANGELOG.md. Checks such as `'sim2d' in sys.modules` are not recognisable as module names and
are for a person to see to.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

PACKAGES = ("hal", "behaviors", "plugins", "sim2d")
NS = "botlab"
A = "(?:" + "|".join(PACKAGES) + ")"
SUFFIXES = {".py", ".md", ".toml", ".yaml", ".yml", ".cfg", ".ini", ".sh", ".txt"}
NAMES = {"Makefile", "run"}                      # run: .ci/run
SKIP = {"tools/namespace_codemod.py", "tests/test_namespace_codemod.py", "CHANGELOG.md"}

# Where a statement may start: a line's start, after `;`, a quote, `(`, a prompt.
_START = r"(?P<pre>^[ \t]*|[;\"'(][ \t]*|>>>[ \t]+|\.\.\.[ \t]+)"
FROM_RE = re.compile(_START + r"from[ \t]+(?P<mod>" + A + r"(?:\.\w+)*)[ \t]+import\b", re.M)
_ITEM = r"[A-Za-z_][\w.]*(?:[ \t]+as[ \t]+\w+)?"
IMPORT_RE = re.compile(_START + r"import[ \t]+(?P<items>" + _ITEM + r"(?:[ \t]*,[ \t]*" + _ITEM + r")*)", re.M)
DASH_M_RE = re.compile(r"(?P<pre>(?<![\w-])-m[ \t]+|[\"']-m[\"'][ \t]*,[ \t]*f?[\"'])(?P<mod>" + A + r")(?=[.\s\"'`]|$)", re.M)
CALL_RE = re.compile(r"(?P<pre>\b(?:__import__|import_module|find_spec|getLogger|resolve_name|patch|setattr|delattr)"
                     r"\([ \t]*|\blogger[ \t]*=[ \t]*)(?P<q>[\"'])(?P<mod>" + A + r")(?=[.:\"'])")
ENTRY_RE = re.compile(r"(?P<q>[\"'])(?P<mod>" + A + r"(?:\.\w+)*:\w[\w.]*)(?P=q)")
YAML_RE = re.compile(r"(?P<pre>\b(?:use|plugin|module|entry_point)[ \t]*:[ \t]*[\"']?)(?P<mod>" + A
                     + r"(?:\.\w+)+(?::\w+)?)(?=[\"'\s,}\]]|$)", re.M)
TOKEN_RE = re.compile(r"(?<![\w.])(?P<mod>" + A + r")(?=[.\s\"]|$)")
QUOTED_RE = re.compile(r"\"[^\"\n]*\"")
HEADER_RE = re.compile(r"^\[\[?(?P<name>[^\]]+)\]\]?[ \t]*(#.*)?$")


def _is_ours(dotted: str) -> bool:
    return dotted.split(".")[0] in PACKAGES


def _import_items(match: re.Match, text: str) -> str:
    items = [i.strip() for i in match["items"].split(",")]
    if not any(_is_ours(i.split()[0]) for i in items):
        return match[0]
    pre = match["pre"]
    if len(items) == 1:
        parts = items[0].split()
        mod, alias = parts[0], (parts[2] if len(parts) == 3 else None)
        if alias:
            return f"{pre}import {NS}.{mod} as {alias}"
        if "." not in mod:
            return f"{pre}from {NS} import {mod}"
        head = mod.split(".")[0]
        if _needs_binding(head, text) and pre.strip() == "":
            return f"{pre}from {NS} import {head}\n{pre}import {NS}.{mod}"
        return f"{pre}import {NS}.{mod}"
    out = []
    for item in items:
        parts = item.split()
        mod = parts[0]
        if not _is_ours(mod):
            out.append(item)
        elif len(parts) == 3:
            out.append(f"{NS}.{mod} as {parts[2]}")
        elif "." not in mod:
            out.append(f"{NS}.{mod} as {mod}")
        else:
            out.append(f"{NS}.{mod}")
    return f"{pre}import " + ", ".join(out)


def _needs_binding(head: str, text: str) -> bool:
    """`import hal.x` binds `hal`; after the rewrite `import botlab.hal.x` binds `botlab`. The
    name is wanted when the file uses `hal.` outside imports and binds it no other way."""
    if re.search(rf"^[ \t]*from {NS} import (?:[\w, ]*\b)?{head}\b", text, re.M) or \
            re.search(rf"^[ \t]*import {head}[ \t]*(#.*)?$", text, re.M):
        return False                    # `import hal` is there too: it becomes `from botlab import hal`
    for line in text.splitlines():
        code = line.split("#", 1)[0]
        if re.match(r"[ \t]*(import|from)\b", code):
            continue
        if re.search(rf"(?<![\w.]){head}\.\w", code):
            return True
    return False


def rewrite_text(text: str, kind: str) -> str:
    """The text with every module reference of ours in the namespace. `kind`: the file's suffix
    (".toml" turns on the pyproject rules)."""
    text = FROM_RE.sub(lambda m: f"{m['pre']}from {NS}.{m['mod']} import", text)
    text = IMPORT_RE.sub(lambda m: _import_items(m, text), text)
    text = DASH_M_RE.sub(lambda m: f"{m['pre']}{NS}.{m['mod']}", text)
    text = CALL_RE.sub(lambda m: f"{m['pre']}{m['q']}{NS}.{m['mod']}", text)
    text = ENTRY_RE.sub(lambda m: f"{m['q']}{NS}.{m['mod']}{m['q']}", text)
    if kind in (".yaml", ".yml", ".md"):
        text = YAML_RE.sub(lambda m: f"{m['pre']}{NS}.{m['mod']}", text)
    if kind == ".toml":
        text = _rewrite_toml(text)
    return text


def _rewrite_toml(text: str) -> str:
    out, section = [], ""
    for line in text.splitlines(keepends=True):
        header = HEADER_RE.match(line)
        if header:
            section = header["name"].strip()
            out.append(line)
            continue
        key = line.split("=", 1)[0].strip() if "=" in line.split("#", 1)[0] else ""
        if section == "project.scripts" or section.startswith("project.entry-points"):
            line = re.sub(r"=[ \t]*\"(?P<mod>" + A + r")(?=[.:\"])", lambda m: f'= "{NS}.{m["mod"]}', line)
        elif section.startswith("tool.importlinter"):
            if key == "root_packages":
                line = _root_packages(line)
            elif key != "name":
                line = QUOTED_RE.sub(lambda q: TOKEN_RE.sub(lambda t: f"{NS}.{t['mod']}", q[0]), line)
        out.append(line)
    return "".join(out)


def _root_packages(line: str) -> str:
    names = re.findall(r"\"([^\"]+)\"", line)
    if not any(n in PACKAGES for n in names):
        return line
    kept = []
    for n in names:
        n = NS if n in PACKAGES else n
        if n not in kept:
            kept.append(n)
    head = line.split("=", 1)[0]
    tail = "\n" if line.endswith("\n") else ""
    return f"{head}= [" + ", ".join(f'"{n}"' for n in kept) + "]" + tail


def files(root: Path) -> list[Path]:
    try:
        listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=root,
                                check=True, capture_output=True, text=True).stdout.splitlines()
    except (OSError, subprocess.CalledProcessError):
        listed = [str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() and ".git" not in p.parts]
    chosen = []
    for rel in sorted(set(listed)):
        p = root / rel
        if rel in SKIP or not p.is_file():
            continue
        if p.suffix in SUFFIXES or p.name in NAMES and (p.name != "run" or p.parent.name == ".ci"):
            chosen.append(p)
    return chosen


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1],
                        help="the repository (default: the one this script is in)")
    parser.add_argument("--check", action="store_true", help="change nothing; list what would change, exit 1 if any")
    args = parser.parse_args(argv)
    changed = []
    for path in files(args.root):
        try:
            old = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        new = rewrite_text(old, path.suffix)
        if new == old:
            continue
        rel = path.relative_to(args.root)
        changed.append(rel)
        if args.check:
            for a, b in zip(old.splitlines(), new.splitlines()):
                if a != b:
                    print(f"{rel}: {a.strip()}  ->  {b.strip()}")
                    break
        else:
            path.write_text(new, encoding="utf-8")
    verb = "would change" if args.check else "changed"
    print(f"namespace_codemod: {verb} {len(changed)} file{'s' * (len(changed) != 1)}"
          + "".join(f"\n  {p}" for p in changed if not args.check), file=sys.stderr)
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())

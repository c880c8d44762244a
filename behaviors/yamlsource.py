"""YAML with positions: every mapping, list and value remembers its file, line and column.

`load_located(path)` returns plain Python containers (`LocatedDict`, `LocatedList`, scalars)
whose `where(key)` gives `file:line:col` for error messages, so the mission validator can point
at the exact spot of every problem.

Every input is read within budgets, and every way it can be wrong is a `YamlSourceError` whose
message starts with file:line:col: a file that is not a regular file or is larger than
`MAX_BYTES`, bytes that are not UTF-8, text that is not YAML, a value its tag refuses
(`!!int abc`, an integer of more digits than Python converts), nesting deeper than `MAX_DEPTH`,
an alias that contains itself, and aliases that expand to more than `MAX_NODES` values (a
"billion laughs" document of 2 kB would otherwise expand to gigabytes).
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path

import yaml

#: The largest mission, world or include file read [bytes].
MAX_BYTES = 1_000_000
#: The deepest nesting of mappings and lists.
MAX_DEPTH = 64
#: The most values a document may expand to, aliases counted each time they are used.
MAX_NODES = 200_000


@dataclass(frozen=True)
class Pos:
    """A place in a file: 1-based line and column."""

    file: str
    line: int
    col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


class LocatedDict(dict):
    """A YAML mapping: `pos` of the mapping, `key_pos[k]` of each key, `value_pos[k]` of each value."""

    pos: Pos
    key_pos: dict
    value_pos: dict

    def where(self, key=None) -> Pos:
        if key is None:
            return self.pos
        return self.key_pos.get(key, self.pos)

    def where_value(self, key) -> Pos:
        return self.value_pos.get(key, self.where(key))


class LocatedList(list):
    """A YAML sequence: `pos` of the list, `item_pos[i]` of each item, `item_style[i]` its
    scalar style (a quote, None for plain, "" for a collection)."""

    pos: Pos
    item_pos: list
    item_style: list

    def where(self, index=None) -> Pos:
        if index is None or index >= len(self.item_pos):
            return self.pos
        return self.item_pos[index]


class YamlSourceError(Exception):
    """The file cannot be read or is not valid YAML; the message starts with file:line:col."""


def _pos(file: str, node: yaml.Node) -> Pos:
    return Pos(file, node.start_mark.line + 1, node.start_mark.column + 1)


class _Converter:
    """Nodes -> located containers within the depth and node budgets (see the module doc)."""

    def __init__(self, file: str):
        self.file = file
        self.count = 0
        self.scalars = yaml.SafeLoader("")        # the safe constructor, for scalar tags only
        self.open: set[int] = set()               # collection nodes being converted (alias cycles)

    def convert(self, node: yaml.Node, depth: int = 0):
        self.count += 1
        if self.count > MAX_NODES:
            raise YamlSourceError(f"{_pos(self.file, node)}: more than {MAX_NODES} values (aliases expand to "
                                  f"too much: an alias bomb?)")
        if depth > MAX_DEPTH:
            raise YamlSourceError(f"{_pos(self.file, node)}: nested deeper than {MAX_DEPTH} levels")
        if isinstance(node, (yaml.MappingNode, yaml.SequenceNode)):
            if id(node) in self.open:
                raise YamlSourceError(f"{_pos(self.file, node)}: an alias that contains itself")
            self.open.add(id(node))
            try:
                return self._mapping(node, depth) if isinstance(node, yaml.MappingNode) else self._sequence(node, depth)
            finally:
                self.open.discard(id(node))
        if node.tag == "tag:yaml.org,2002:str":
            return node.value
        try:
            return self.scalars.construct_object(node, deep=True)
        except (yaml.YAMLError, ValueError, TypeError, OverflowError) as e:
            what = getattr(e, "problem", None) or str(e).splitlines()[0]
            if "digits" in what:
                what = f"{len(node.value)} digits: more than a number of the mission can have"
            raise YamlSourceError(f"{_pos(self.file, node)}: cannot read {node.value[:40]!r} as {node.tag.split(':')[-1]}: "
                                  f"{what}") from None

    def _mapping(self, node, depth):
        out = LocatedDict()
        out.pos, out.key_pos, out.value_pos = _pos(self.file, node), {}, {}
        for k, v in node.value:
            key = self.convert(k, depth + 1)
            if isinstance(key, (LocatedDict, LocatedList)):
                raise YamlSourceError(f"{_pos(self.file, k)}: a mapping key must be a plain value")
            try:
                hash(key)
            except TypeError:
                raise YamlSourceError(f"{_pos(self.file, k)}: a mapping key must be a plain value") from None
            if key in out:
                raise YamlSourceError(f"{_pos(self.file, k)}: key '{key}' appears twice")
            out[key] = self.convert(v, depth + 1)
            out.key_pos[key] = _pos(self.file, k)
            out.value_pos[key] = _pos(self.file, v)
        return out

    def _sequence(self, node, depth):
        out = LocatedList(self.convert(item, depth + 1) for item in node.value)
        out.pos, out.item_pos = _pos(self.file, node), [_pos(self.file, item) for item in node.value]
        out.item_style = [getattr(item, "style", "") for item in node.value]    # '"', "'", None (plain), "|"...
        return out


def read_text(path: str | Path, max_bytes: int = MAX_BYTES) -> str:
    """A text file's content, or a YamlSourceError naming the file: missing, not a regular file
    (a device, a pipe, a folder), larger than `max_bytes`, not UTF-8 (with the first bad byte's
    line and column)."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise YamlSourceError(f"{path}: no such file") from None
    except OSError as e:
        raise YamlSourceError(f"{path}: cannot read: {e.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise YamlSourceError(f"{path}: not a regular file")
    if st.st_size > max_bytes:
        raise YamlSourceError(f"{path}: {st.st_size} bytes, more than the {max_bytes} a file may have")
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as e:
        raise YamlSourceError(f"{path}: cannot read: {e.strerror}") from None
    if len(data) > max_bytes:
        raise YamlSourceError(f"{path}: more than the {max_bytes} bytes a file may have")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        col = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise YamlSourceError(f"{path}:{line}:{col}: byte 0x{data[e.start]:02x} is not UTF-8 (save the file as UTF-8)") from None


def load_located(path: str | Path):
    """Parse a YAML file into located containers (see the module docstring)."""
    return loads_located(read_text(path), str(Path(path)))


def loads_located(text: str, file: str = "<string>"):
    """Parse YAML text (see `load_located`)."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
        where = f"{file}:{mark.line + 1}:{mark.column + 1}" if mark else f"{file}:1:1"
        raise YamlSourceError(f"{where}: not valid YAML: {getattr(e, 'problem', None) or e}") from None
    except RecursionError:
        raise YamlSourceError(f"{file}:1:1: nested deeper than {MAX_DEPTH} levels") from None
    if root is None:
        empty = LocatedDict()
        empty.pos, empty.key_pos, empty.value_pos = Pos(file, 1, 1), {}, {}
        return empty
    return _Converter(file).convert(root)

"""YAML with positions: every mapping, list and value remembers its file, line and column.

`load_located(path)` returns plain Python containers (`LocatedDict`, `LocatedList`, scalars)
whose `where(key)` gives `file:line:col` for error messages, so the mission validator can point
at the exact spot of every problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml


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
    """A YAML sequence: `pos` of the list, `item_pos[i]` of each item."""

    pos: Pos
    item_pos: list

    def where(self, index=None) -> Pos:
        if index is None or index >= len(self.item_pos):
            return self.pos
        return self.item_pos[index]


class YamlSourceError(Exception):
    """The file cannot be read or is not valid YAML; the message starts with file:line:col."""


def _pos(file: str, node: yaml.Node) -> Pos:
    return Pos(file, node.start_mark.line + 1, node.start_mark.column + 1)


def _convert(file: str, node: yaml.Node):
    if isinstance(node, yaml.MappingNode):
        out = LocatedDict()
        out.pos, out.key_pos, out.value_pos = _pos(file, node), {}, {}
        for k, v in node.value:
            key = _convert(file, k)
            if isinstance(key, (LocatedDict, LocatedList)):
                raise YamlSourceError(f"{_pos(file, k)}: a mapping key must be a plain value")
            if key in out:
                raise YamlSourceError(f"{_pos(file, k)}: key '{key}' appears twice")
            out[key] = _convert(file, v)
            out.key_pos[key] = _pos(file, k)
            out.value_pos[key] = _pos(file, v)
        return out
    if isinstance(node, yaml.SequenceNode):
        out = LocatedList(_convert(file, item) for item in node.value)
        out.pos, out.item_pos = _pos(file, node), [_pos(file, item) for item in node.value]
        return out
    return yaml.safe_load(yaml.serialize(node)) if node.tag != "tag:yaml.org,2002:str" else node.value


def load_located(path: str | Path):
    """Parse a YAML file into located containers (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise YamlSourceError(f"{path}: no such file") from None
    except OSError as e:
        raise YamlSourceError(f"{path}: cannot read: {e.strerror}") from None
    return loads_located(text, str(path))


def loads_located(text: str, file: str = "<string>"):
    """Parse YAML text (see `load_located`)."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"{file}:{mark.line + 1}:{mark.column + 1}" if mark else file
        raise YamlSourceError(f"{where}: not valid YAML: {getattr(e, 'problem', e)}") from None
    if root is None:
        empty = LocatedDict()
        empty.pos, empty.key_pos, empty.value_pos = Pos(file, 1, 1), {}, {}
        return empty
    return _convert(file, root)

"""The registry: every node type and plugin a mission can name, declared once.

A `NodeSpec` says what a node is called in YAML, its kind (composite, decorator or leaf), its
parameters (`Param`: type, default, unit, range, doc), the blackboard keys it reads and writes
(by role, remappable per node), and the factory that builds its py_trees behaviour. A
`PluginSpec` does the same for an algorithm instance a mission declares under `plugins:` and
nodes refer to by name.

Registration goes through the `botlab.plugins` entry-point group: each entry point names a
function `register(registry)`. botlab's own nodes register the same way
(`behaviors.builtin:register`), so a user's package adds nodes and plugins by declaring

    [project.entry-points."botlab.plugins"]
    mystuff = "mypackage.botlab_nodes:register"

Registering a name twice is an error (no silent override).
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any, Callable

ENTRY_POINT_GROUP = "botlab.plugins"


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: Default of a parameter that a mission must give.
REQUIRED = _Required()


class RobotDefault:
    """A default that comes from the robot the mission runs on: an attribute of its
    `hal.Footprint` (what `hal.footprint(backend, **options)` says before the run, and the
    connected robot's `info.footprint` during it), never a number written here.

    A parameter with such a default is a clearance [m]: the loader warns when a mission sets it
    to no more than the robot's body radius (the path would let the body touch the walls)."""

    def __init__(self, attribute: str, text: str):
        self.attribute = attribute
        self.text = text

    def resolve(self, footprint) -> float:
        """The value for a robot with this `hal.Footprint`."""
        return float(getattr(footprint, self.attribute))

    def __repr__(self) -> str:
        return self.text

    __str__ = __repr__


def _robot_clearance() -> RobotDefault:
    from botlab.hal.profiles import MBOT_CLASSIC
    fp = MBOT_CLASSIC.footprint
    return RobotDefault("clearance", f"the robot's radius + its clearance margin ({fp.body_radius:g} + "
                                     f"{fp.clearance_margin:g} = {fp.clearance:g} m on the MBot Classic)")


#: Default of a path's clearance: the robot's body radius + its clearance margin
#: (hal.profiles.MBOT_CLEARANCE_MARGIN: 0.10 + 0.06 = 0.16 m on the MBot Classic).
ROBOT_CLEARANCE = _robot_clearance()

#: Parameter types a mission can use, and what YAML values they accept.
PARAM_TYPES = {
    "float": "a number",
    "int": "an integer",
    "bool": "true or false",
    "str": "text",
    "pose": "[x, y] or [x, y, theta] (m, m, rad), or a place name",
    "poses": "a list of [x, y] / [x, y, theta] points or place names",
    "key": "a blackboard key such as /pose",
    "path": "a file path (relative to the mission file)",
    "dict": "a mapping",
    "list": "a list",
    "any": "any value",
}


class RegistryError(Exception):
    """A node or plugin declared wrongly or twice."""


@dataclass(frozen=True)
class Param:
    """One parameter: name, type (a key of PARAM_TYPES), default (REQUIRED if none), unit,
    an inclusive range, allowed choices, and a one-line doc."""

    name: str
    type: str = "float"
    default: Any = REQUIRED
    unit: str = ""
    doc: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple | None = None

    def __post_init__(self):
        if self.type not in PARAM_TYPES:
            raise RegistryError(f"parameter {self.name}: unknown type {self.type!r} (types: {', '.join(PARAM_TYPES)})")

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def describe(self) -> str:
        bits = [self.type]
        if self.unit:
            bits.append(self.unit)
        if isinstance(self.default, RobotDefault):
            bits.append(f"default {self.default}")
        elif not self.required:
            bits.append(f"default {self.default!r}")
        if self.minimum is not None or self.maximum is not None:
            bits.append(f"range [{'' if self.minimum is None else self.minimum}, "
                        f"{'' if self.maximum is None else self.maximum}]")
        if self.choices:
            bits.append("one of " + "|".join(map(str, self.choices)))
        return f"{self.name} ({', '.join(bits)})" + (f": {self.doc}" if self.doc else "")


@dataclass(frozen=True)
class NodeSpec:
    """A node type. `factory(build)` returns the py_trees behaviour; `build` (a `NodeBuild`)
    carries the node's name, parameters, children and the mission's plugin instances.

    reads / writes: role -> default blackboard key; a mission remaps a role with `remap:`.
    children: (min, max) child count; composites (1, None), decorators (1, 1), leaves (0, 0).
    plugin_kind: when set, the node takes a `plugin:` parameter naming a mission plugin of
    that kind.
    """

    name: str
    kind: str
    factory: Callable
    params: tuple[Param, ...] = ()
    reads: dict = field(default_factory=dict)
    writes: dict = field(default_factory=dict)
    doc: str = ""
    plugin_kind: str | None = None
    child_count: tuple | None = None
    optional_reads: dict = field(default_factory=dict)   # roles read only in some configurations

    def __post_init__(self):
        if self.kind not in ("composite", "decorator", "leaf"):
            raise RegistryError(f"node {self.name}: kind must be composite, decorator or leaf")
        names = [p.name for p in self.params]
        if len(names) != len(set(names)):
            raise RegistryError(f"node {self.name}: a parameter is declared twice")

    @property
    def children(self) -> tuple[int, int | None]:
        if self.child_count is not None:
            return self.child_count
        return {"composite": (1, None), "decorator": (1, 1), "leaf": (0, 0)}[self.kind]

    def param(self, name: str) -> Param | None:
        return next((p for p in self.params if p.name == name), None)


@dataclass(frozen=True)
class PluginSpec:
    """An algorithm a mission instantiates under `plugins:` with `use: NAME`.

    `factory(**params)` builds it; `kind` (for example "odometry") says which nodes can use it.
    """

    name: str
    kind: str
    factory: Callable
    params: tuple[Param, ...] = ()
    doc: str = ""


class Registry:
    """Node and plugin specs by name. `Registry.default()` loads every entry point once."""

    _default: "Registry | None" = None

    def __init__(self):
        self.nodes: dict[str, NodeSpec] = {}
        self.plugins: dict[str, PluginSpec] = {}
        self.sources: dict[str, str] = {}

    def add_node(self, spec: NodeSpec, source: str = "") -> NodeSpec:
        if spec.name in self.nodes:
            raise RegistryError(f"node type '{spec.name}' is registered twice "
                                f"({self.sources.get('node:' + spec.name, '?')} and {source or '?'})")
        self.nodes[spec.name] = spec
        self.sources["node:" + spec.name] = source
        return spec

    def add_plugin(self, spec: PluginSpec, source: str = "") -> PluginSpec:
        if spec.name in self.plugins:
            raise RegistryError(f"plugin '{spec.name}' is registered twice "
                                f"({self.sources.get('plugin:' + spec.name, '?')} and {source or '?'})")
        self.plugins[spec.name] = spec
        self.sources["plugin:" + spec.name] = source
        return spec

    def suggest(self, name: str, names) -> str:
        hint = difflib.get_close_matches(str(name), list(names), n=1)
        return f" (did you mean '{hint[0]}'?)" if hint else ""

    def load_entry_points(self) -> None:
        """Call every `botlab.plugins` entry point's register(registry)."""
        for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
            register = ep.load()
            before = set(self.nodes) | set(self.plugins)
            register(self)
            for name in (set(self.nodes) | set(self.plugins)) - before:
                key = ("node:" if name in self.nodes else "plugin:") + name
                self.sources[key] = self.sources.get(key) or f"{ep.name} ({ep.value})"

    @classmethod
    def default(cls) -> "Registry":
        """The registry with every installed entry point loaded (built once per process)."""
        if cls._default is None:
            registry = cls()
            registry.load_entry_points()
            if "sequence" not in registry.nodes:       # running from a tree that is not installed
                from .builtin import register
                register(registry)
            cls._default = registry
        return cls._default

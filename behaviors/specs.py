"""What a node type and a plugin declare: `Param`, `NodeSpec`, `PluginSpec`, and the `node`
decorator that puts a node's spec on its class (or factory function), next to the code that
reads its parameters (as BehaviorTree.CPP's `providedPorts`).

A node module says, on each class:

    @node("wait", params=(Param("duration", "float", REQUIRED, "s", "robot time to wait"),),
          doc="RUNNING for `duration` seconds of robot time, then SUCCESS.")
    class Wait(Leaf):
        ...

and `Registry.add_nodes_from(module_or_package)` collects every spec declared so
(behaviors/registry.py). This module imports neither the registry nor the built-ins: node
modules import it (never the registry), the registry imports it (and reaches botlab's own
nodes only through their entry point, behaviors/builtin.py), so nothing imports in a circle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

#: The attribute of a class or function that holds the `NodeSpec` the `node` decorator made.
SPEC_ATTRIBUTE = "node_spec"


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
class PluginChoice:
    """A node parameter that names the mission's plugin for a role (`plugins.protocols`): the
    plugin `kind` it must be, and the registered plugin the node builds for itself, with its
    parameter defaults, when the mission declares none of that kind (`default`). `configure`:
    node parameters passed to that default plugin under their own names (the built-in tag
    detector's `family` and `backend`); they are refused beside a named plugin, whose own
    parameters are under `plugins:`."""

    kind: str
    default: str
    configure: tuple[str, ...] = ()


def plugin_param(name: str, kind: str, doc: str) -> Param:
    """The `Param` of a plugin choice: the name of a plugin instance under the mission's `plugins:`."""
    return Param(name, "str", None, "", f"{doc}: a {kind} plugin of the mission's plugins: (default: the one "
                                        f"declared, or the built-in one when none is)")


@dataclass(frozen=True)
class NodeSpec:
    """A node type. `factory(build)` returns the py_trees behaviour; `build` (a `NodeBuild`)
    carries the node's name, parameters, children and the mission's plugin instances.

    reads / writes: role -> default blackboard key; a mission remaps a role with `remap:`.
    children: (min, max) child count; composites (1, None), decorators (1, 1), leaves (0, 0).
    plugin_kind: when set, the node takes a `plugin:` parameter naming a mission plugin of
    that kind.
    plugins: parameter name -> `PluginChoice`: the parameter (one of `params`, see
    `plugin_param`) names a mission plugin of that kind, the built-in one by default.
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
    plugins: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in ("composite", "decorator", "leaf"):
            raise RegistryError(f"node {self.name}: kind must be composite, decorator or leaf")
        names = [p.name for p in self.params]
        if len(names) != len(set(names)):
            raise RegistryError(f"node {self.name}: a parameter is declared twice")
        for name, choice in self.plugins.items():
            if name not in names or not set(choice.configure) <= set(names):
                raise RegistryError(f"node {self.name}: plugin choice '{name}' and what configures its default "
                                    f"must be parameters of the node")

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


def node(name: str, kind: str = "leaf", params: tuple = (), *, reads: dict | None = None,
         writes: dict | None = None, doc: str = "", plugin_kind: str | None = None,
         child_count: tuple | None = None, optional_reads: dict | None = None, plugins: dict | None = None):
    """Declare the decorated class (or factory function) a node type: its `NodeSpec` (the
    arguments, with the decorated object as its factory) is set as its `node_spec` attribute,
    where `Registry.add_nodes_from` finds it. The class is returned unchanged otherwise.

    A subclass inherits the attribute but is no node type of its own unless decorated too (the
    registry takes a spec only from the object that is its factory)."""
    def declare(factory: Callable) -> Callable:
        setattr(factory, SPEC_ATTRIBUTE, NodeSpec(
            name, kind, factory, tuple(params), reads=dict(reads or {}), writes=dict(writes or {}), doc=doc,
            plugin_kind=plugin_kind, child_count=child_count, optional_reads=dict(optional_reads or {}),
            plugins=dict(plugins or {})))
        return factory
    return declare


def declared_spec(obj: Any) -> NodeSpec | None:
    """The `NodeSpec` that `node` declared on `obj` itself (None for anything else, and for a
    subclass that only inherits its parent's)."""
    spec = getattr(obj, SPEC_ATTRIBUTE, None)
    return spec if isinstance(spec, NodeSpec) and spec.factory is obj else None


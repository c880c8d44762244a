"""The registry: every node type and plugin a mission can name, collected from where each is
declared.

A `NodeSpec` (behaviors/specs.py) says what a node is called in YAML, its kind (composite,
decorator or leaf), its parameters (`Param`: type, default, unit, range, doc), the blackboard
keys it reads and writes (by role, remappable per node), and the factory that builds its
py_trees behaviour. Each node class declares its own, on the class, with the `node` decorator;
`Registry.add_nodes_from(module_or_package)` collects them. A `PluginSpec` does the same for an
algorithm instance a mission declares under `plugins:` and nodes refer to by name.

Registration goes through the `botlab.plugins` entry-point group. An entry point names either a
module (or package) whose `@node` classes are collected, or a function `register(registry)`.
botlab's own nodes and plugins register the same way (`behaviors.builtin:register`), so a
user's package adds node types by declaring

    [project.entry-points."botlab.plugins"]
    mystuff = "mypackage.botlab_nodes"              # the module's @node classes

(or `"mypackage.botlab_nodes:register"` for a function that also adds plugins).

Registering a name twice is an error (no silent override).
"""

from __future__ import annotations

import difflib
import importlib
import inspect
import pkgutil
import types
from importlib import metadata

from .specs import (  # noqa: F401  (re-exported: missions and users' packages import them from here)
    PARAM_TYPES, REQUIRED, ROBOT_CLEARANCE, NodeSpec, Param, PluginSpec, RegistryError, RobotDefault,
    declared_spec, node,
)

ENTRY_POINT_GROUP = "botlab.plugins"

#: A node type every registry with botlab's own nodes holds.
_BUILTIN_PROBE = "sequence"


def node_specs_of(module: types.ModuleType) -> list[NodeSpec]:
    """The `NodeSpec`s declared (with `specs.node`) on the classes and functions defined in
    `module`, in the order they are defined; with a package, those of all its modules too
    (imported, in name order). Objects a module imports from another are not its own."""
    found = [spec for obj in vars(module).values()
             if (spec := declared_spec(obj)) is not None and getattr(obj, "__module__", None) == module.__name__]
    if hasattr(module, "__path__"):
        for info in sorted(pkgutil.iter_modules(module.__path__), key=lambda i: i.name):
            found += node_specs_of(importlib.import_module(f"{module.__name__}.{info.name}"))
    return found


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

    def add_nodes_from(self, module: types.ModuleType | str, source: str | None = None) -> list[NodeSpec]:
        """Register every node type declared in `module` (a module, a package, or its dotted
        name): see `node_specs_of`. `source` names where they came from in messages (default:
        the module's name). Returns the specs added."""
        if isinstance(module, str):
            module = importlib.import_module(module)
        specs = node_specs_of(module)
        for spec in specs:
            self.add_node(spec, module.__name__ if source is None else source)
        return specs

    def suggest(self, name: str, names) -> str:
        hint = difflib.get_close_matches(str(name), list(names), n=1)
        return f" (did you mean '{hint[0]}'?)" if hint else ""

    def load_entry_points(self) -> None:
        """Load every `botlab.plugins` entry point: a module's (or package's) node types are
        collected (`add_nodes_from`); a function is called as register(registry)."""
        for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
            target = ep.load()
            before = set(self.nodes) | set(self.plugins)
            if inspect.ismodule(target):
                self.add_nodes_from(target, f"{ep.name} ({ep.value})")
            else:
                target(self)
            for name in (set(self.nodes) | set(self.plugins)) - before:
                key = ("node:" if name in self.nodes else "plugin:") + name
                self.sources[key] = self.sources.get(key) or f"{ep.name} ({ep.value})"

    @classmethod
    def default(cls) -> "Registry":
        """The registry with every installed entry point loaded (built once per process)."""
        if cls._default is None:
            registry = cls()
            registry.load_entry_points()
            if _BUILTIN_PROBE not in registry.nodes:
                raise RegistryError(
                    f"botlab's own node types are not registered: no '{ENTRY_POINT_GROUP}' entry point "
                    "named them (is botlab-robotics installed? `pip install -e .` in the checkout; its "
                    "pyproject.toml names behaviors.builtin:register)")
            cls._default = registry
        return cls._default

"""Missions: YAML behaviour trees, validated before anything moves, built into py_trees.

The format (docs/missions.md has the full reference)::

    mission: square                          # name, required
    description: "..."
    robot: {backend: sim, world: empty, seed: 1}   # defaults; the command line may override
    parameters:                              # named parameters: $name in node parameters
      side: {default: 1.0, unit: m, doc: "side of the square"}
      loops: 4                               # shorthand: just a default
    plugins:                                 # algorithm instances nodes refer to by name
      fused: {use: gyrodometry}
    include: [common/moves.yaml]             # other files' subtrees and parameters
    subtrees:
      approach: {sequence: {memory: true, children: [...]}}
    tree:                                    # the root node, required
      sequence:
        name: Square
        memory: true                         # required on sequence and selector
        children:
          - drive_square: {side: $side, loops: $loops}
    record: {poses: {fused: /pose}}          # what the summary reports
    expect: {status: SUCCESS, within: 120, final_pose_error: 0.05}

A node is a mapping with one key, its type; its value holds the parameters (`name:` and
`remap: {role: /key}` work on every node; `children:` on composites, `child:` on decorators).

Every problem is collected, then reported together, one per line:
`file:line:col: node path: message`, with a "did you mean" for unknown names.

Warnings are reported the same way (`file:line:col: node path.param: warning: ...`) but do not
stop the mission: a clearance (a parameter whose default is the robot's, `RobotDefault`) set to
no more than the robot's body radius. Such defaults are resolved here from the robot the
mission names (`hal.footprint(backend, **options)`), and again from the connected robot at
setup.
"""

from __future__ import annotations

import difflib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from botlab import hal

from .errors import BotlabError
from .nodes.base import NodeBuild
from .registry import PARAM_TYPES, Param, Registry, RobotDefault
from .yamlsource import LocatedDict, LocatedList, Pos, YamlSourceError, load_located

TOP_KEYS = ("mission", "description", "robot", "parameters", "plugins", "include", "subtrees", "tree",
            "expect", "record")
COMMON_NODE_KEYS = ("name", "remap")
EXPECT_KEYS = ("status", "within", "final_pose_error", "pose_key", "max_collisions", "checks", "ground_truth")
RECORD_KEYS = ("poses", "keys")
#: Keys the runner writes every tick (so reading them is never "read but never written").
RUNNER_KEYS = ("/time", "/odometry", "/velocity", "/encoders", "/imu", "/scan", "/camera", "/forklift",
               "/true_pose", "/pose")


class MissionError(BotlabError):
    """A mission that does not validate; `problems` holds every problem, one line each
    (`warnings`, the warnings found besides them)."""

    def __init__(self, problems: list[str], warnings: list[str] | None = None):
        self.problems = problems
        self.warnings = list(warnings or [])
        super().__init__("\n".join(problems))


@dataclass
class NodeDesc:
    """A node as written: type, parameters (resolved), children, position and tree path."""

    type: str
    name: str
    params: dict
    keys: dict
    children: list
    pos: Pos
    path: str
    robot_defaults: dict = field(default_factory=dict)   # param -> RobotDefault it was resolved from
    plugin_defaults: dict = field(default_factory=dict)  # plugin choice -> (PluginSpec, params) of its built-in


@dataclass
class Mission:
    """A validated mission, ready to build and run."""

    name: str
    path: Path
    description: str
    robot: dict
    parameters: dict            # name -> value (after overrides)
    parameter_units: dict
    plugins: dict               # instance name -> (PluginSpec, params)
    tree: NodeDesc
    expect: dict | None
    record: dict
    overrides: dict = field(default_factory=dict)
    footprint: hal.Footprint | None = None     # the robot's, as the mission names it
    warnings: list = field(default_factory=list)   # one line each, as the problems

    def nodes(self):
        """Every node description, depth first."""
        stack = [self.tree]
        while stack:
            node = stack.pop()
            yield node
            stack.extend(reversed(node.children))


class _Problems:
    def __init__(self):
        self.items: list[str] = []

    def add(self, pos: Pos | None, where: str, message: str) -> None:
        prefix = f"{pos}: " if pos is not None else ""
        self.items.append(f"{prefix}{where}: {message}" if where else f"{prefix}{message}")


def _within(items: LocatedList, i: int, col: int) -> Pos:
    """The place of column `col` of the one-line text item `items[i]` (past its opening quote)."""
    pos = items.where(i)
    styles = getattr(items, "item_style", [])
    style = styles[i] if i < len(styles) else "|"
    if style in ('"', "'", None) and "\n" not in str(items[i]):
        return Pos(pos.file, pos.line, pos.col + col + (style is not None))
    return pos


def _suggest(name, names) -> str:
    hint = difflib.get_close_matches(str(name), list(names), n=1)
    return f" (did you mean '{hint[0]}'?)" if hint else ""


def _type_name(value) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the text {value!r}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return "nothing" if value is None else type(value).__name__


def check_value(param: Param, value) -> tuple[Any, str | None]:
    """The value converted to the parameter's type, or an error message."""
    t = param.type
    want = PARAM_TYPES[t]
    if t == "any":
        return value, None
    if value is None and param.default is None:
        return None, None                        # a parameter whose default is null may be given as null
    if t == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return None, f"expected {want}, got {_type_name(value)}"
        value = float(value)
        if not math.isfinite(value):
            return None, f"expected a finite number, got {value}"
    elif t == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            return None, f"expected {want}, got {_type_name(value)}"
    elif t == "bool":
        if not isinstance(value, bool):
            return None, f"expected {want}, got {_type_name(value)}"
    elif t == "str":
        if not isinstance(value, str):
            return None, f"expected {want}, got {_type_name(value)}"
    elif t == "path":
        if not isinstance(value, str) or not value:
            return None, f"expected {want}, got {_type_name(value)}"
    elif t == "key":
        if not isinstance(value, str) or not value.startswith("/"):
            return None, f"expected {want}, got {_type_name(value)}"
    elif t == "dict":
        if not isinstance(value, dict):
            return None, f"expected {want}, got {_type_name(value)}"
        value = dict(value)
    elif t == "list":
        if not isinstance(value, list):
            return None, f"expected {want}, got {_type_name(value)}"
        value = list(value)
    elif t == "pose":
        value, err = _pose_value(value)
        if err:
            return None, f"expected {want}, {err}"
    elif t == "poses":
        if not isinstance(value, list) or not value:
            return None, f"expected {want}, got {_type_name(value)}"
        out = []
        for i, item in enumerate(value):
            v, err = _pose_value(item)
            if err:
                return None, f"item {i}: expected [x, y], [x, y, theta] or a place name, {err}"
            out.append(v)
        value = out
    if param.choices is not None and value not in param.choices:
        return None, f"must be one of {', '.join(map(str, param.choices))}, got {value!r}{_suggest(value, param.choices)}"
    if t in ("float", "int"):
        if param.minimum is not None and value < param.minimum:
            return None, f"must be >= {param.minimum:g}{' ' + param.unit if param.unit else ''}, got {value:g}"
        if param.maximum is not None and value > param.maximum:
            return None, f"must be <= {param.maximum:g}{' ' + param.unit if param.unit else ''}, got {value:g}"
    return value, None


def _pose_value(value):
    if isinstance(value, str):
        return value, None                       # a place name, resolved against the world at run time
    if isinstance(value, list) and len(value) in (2, 3) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        if not all(math.isfinite(float(v)) for v in value):
            return None, f"got {value} (every number of a pose must be finite)"
        return tuple(float(v) for v in value), None
    return None, f"got {_type_name(value)}"


def _world_places(robot: dict) -> tuple[str, set[str]] | None:
    """(world, the place names a mission may use there) for a sim mission whose world loads;
    None otherwise (another backend: its places are only known on the robot)."""
    if robot.get("backend", "sim") != "sim":
        return None
    world = robot.get("world", "empty")
    if not isinstance(world, str):
        return None
    try:
        from botlab.hal.backends import sim as sim_backend
        w = sim_backend.describe_world(world)
    except Exception:          # noqa: BLE001 - a world that does not load is the run's to report
        return None
    return world, set(w["places"])


#: Robot keys that would reach the safety wrapper: refused in a mission (and in --set), with
#: what to do instead.
SAFETY_KEYS = {"watchdog": "turn the stall watchdog off on the command line, `botlab run --no-watchdog`",
               "limits": "command limits are the backend's (hal.Limits)"}

#: Folders (os.pathsep-separated) besides the mission's own that `include:` may read from;
#: `--include-dir` sets it.
INCLUDE_PATH_ENV = "BOTLAB_INCLUDE_PATH"


def include_roots(mission_path: Path) -> list[Path]:
    """Where a mission's `include:` files may be: below the mission's folder, or below a folder
    of BOTLAB_INCLUDE_PATH (resolved: a `..` or a link cannot leave them)."""
    roots = [Path(mission_path).resolve().parent]
    for entry in os.environ.get(INCLUDE_PATH_ENV, "").split(os.pathsep):
        if entry:
            roots.append(Path(entry).resolve())
    return roots


class Loader:
    """Reads a mission file (and its includes), checks everything, returns a `Mission`."""

    def __init__(self, registry: Registry | None = None):
        self.registry = registry or Registry.default()

    def load(self, path: str | Path, overrides: dict | None = None) -> Mission:
        path = Path(path)
        problems = _Problems()
        try:
            doc = load_located(path)
        except YamlSourceError as e:
            raise MissionError([str(e)]) from None
        if not isinstance(doc, LocatedDict):
            raise MissionError([f"{path}:1:1: a mission is a mapping with at least 'mission:' and 'tree:'"])
        for key in doc:
            if key not in TOP_KEYS:
                problems.add(doc.where(key), "", f"unknown key '{key}'{_suggest(key, TOP_KEYS)}")
        for key in ("mission", "tree"):
            if key not in doc:
                problems.add(doc.pos, "", f"missing required key '{key}'")
        overrides = dict(overrides or {})
        self._incomplete = False
        self._warnings = _Problems()
        parameters, units = self._parameters(doc, path, problems, overrides)
        robot = self._robot(doc, problems, overrides)
        self._footprint = self._footprint_of(doc, robot, problems)
        self._places = _world_places(robot)
        for key in overrides:
            problems.add(None, f"--set {key}", f"no mission parameter or robot option '{key}'"
                                               f"{_suggest(key, list(parameters) + ['robot.' + k for k in robot])}")
        plugins = self._plugins(doc, problems, parameters)
        subtrees = self._subtrees(doc, path, problems, parameters)
        tree = None
        if "tree" in doc:
            tree = self._node(doc["tree"], doc.where_value("tree"), "", problems, parameters, subtrees, plugins,
                              stack=())
        record = self._record(doc, problems)
        expect = self._expect(doc, problems, record, parameters)
        if tree is not None and not self._incomplete:
            # Only on a whole tree: a node that failed to load may be the one that writes a key.
            self._check_blackboard(tree, record, problems)
        if problems.items:
            raise MissionError(problems.items, self._warnings.items)
        name = doc.get("mission")
        if not isinstance(name, str):
            raise MissionError([f"{doc.where_value('mission')}: mission: expected a name (text)"], self._warnings.items)
        return Mission(name=name, path=path, description=str(doc.get("description", "")), robot=robot,
                       parameters=parameters, parameter_units=units, plugins=plugins, tree=tree,
                       expect=expect, record=record, overrides=dict(self._applied), footprint=self._footprint,
                       warnings=list(self._warnings.items))

    # --- sections ---------------------------------------------------------------------------
    def _parameters(self, doc, path, problems, overrides):
        self._applied = {}
        params: dict[str, Any] = {}
        units: dict[str, str] = {}
        sources = []
        for inc_path, inc in self._includes(doc, path, problems):
            if "parameters" in inc:
                sources.append((inc["parameters"], inc.where_value("parameters")))
        if "parameters" in doc:
            sources.append((doc["parameters"], doc.where_value("parameters")))
        for section, where in sources:
            if not isinstance(section, LocatedDict):
                problems.add(where, "parameters", "expected a mapping of name: default")
                continue
            for name, decl in section.items():
                if isinstance(decl, LocatedDict):
                    for key in decl:
                        if key not in ("default", "unit", "doc", "type"):
                            problems.add(decl.where(key), f"parameters.{name}",
                                         f"unknown key '{key}'{_suggest(key, ('default', 'unit', 'doc', 'type'))}")
                    if "default" not in decl:
                        problems.add(decl.pos, f"parameters.{name}", "missing 'default'")
                    params[name] = decl.get("default")
                    units[name] = str(decl.get("unit", ""))
                else:
                    params[name] = decl
                    units[name] = ""
        for key in list(overrides):
            if key in params:
                old = params[key]
                new = overrides.pop(key)
                if isinstance(old, float) and isinstance(new, int) and not isinstance(new, bool):
                    new = float(new)
                if old is not None and not isinstance(new, type(old)):
                    problems.add(None, f"--set {key}", f"expected {_type_name(old).split(' ')[1] if ' ' in _type_name(old) else 'a value'} "
                                                       f"like {old!r}, got {new!r}")
                params[key] = new
                self._applied[key] = new
        return params, units

    def _robot(self, doc, problems, overrides):
        robot = dict(doc.get("robot") or {})
        if "robot" in doc and not isinstance(doc["robot"], dict):
            problems.add(doc.where_value("robot"), "robot", "expected a mapping such as {backend: sim, world: empty, seed: 1}")
            robot = {}
        robot = _plain(robot)
        for key in SAFETY_KEYS:
            if key in robot:
                where = doc["robot"].where(key) if isinstance(doc.get("robot"), LocatedDict) else doc.where_value("robot")
                problems.add(where, f"robot.{key}", f"the safety layer is not a mission's to change: {SAFETY_KEYS[key]}")
                robot.pop(key)
        for key in list(overrides):
            if key in ("robot." + k for k in SAFETY_KEYS):
                problems.add(None, f"--set {key}", f"the safety layer is not set with --set: "
                                                   f"{SAFETY_KEYS[key.split('.', 1)[1]]}")
                overrides.pop(key)
                continue
            if key.startswith("robot."):
                parts = key.split(".")[1:]
                node = robot
                for part in parts[:-1]:
                    node = node.setdefault(part, {})
                node[parts[-1]] = overrides.pop(key)
                self._applied[key] = node[parts[-1]]
        return robot

    def _footprint_of(self, doc, robot, problems) -> hal.Footprint | None:
        """The footprint of the robot the mission names (backend and options), or None after
        reporting why it cannot be known."""
        options = dict(robot)
        backend = options.pop("backend", "sim")
        try:
            return hal.footprint(str(backend), **options)
        except hal.UnknownOptionError as e:
            self._unknown_robot_option(doc, e, problems)
            return None
        except hal.HalError as e:
            problems.add(doc.where_value("robot") if "robot" in doc else doc.pos, "robot", str(e))
            return None

    def _unknown_robot_option(self, doc, e, problems) -> None:
        """A robot option the backend lacks, said in the form it was given in: from the command
        line a mission's robot options are `--set robot.KEY` (`robot.robot.slip` for the sim's
        robot group), in the file keys of its `robot:` block."""
        given = f"robot.{e.key}"
        if given in self._applied:
            hint = f" (did you mean --set robot.{e.suggestion}?)" if e.suggestion else ""
            problems.add(None, f"--set {given}", f"the {e.backend} backend has no option '{e.key}'{hint}")
        else:
            problems.add(doc.where_value("robot") if "robot" in doc else doc.pos, "robot", str(e))

    def _plugins(self, doc, problems, parameters):
        out = {}
        section = doc.get("plugins")
        if section is None:
            return out
        if not isinstance(section, LocatedDict):
            problems.add(doc.where_value("plugins"), "plugins", "expected a mapping of name: {use: plugin, ...}")
            return out
        for inst, decl in section.items():
            where = f"plugins.{inst}"
            if not isinstance(decl, LocatedDict) or "use" not in decl:
                problems.add(section.where_value(inst), where, "expected {use: PLUGIN, parameters...}")
                continue
            use = decl["use"]
            spec = self.registry.plugins.get(use)
            if spec is None:
                problems.add(decl.where_value("use"), where,
                             f"unknown plugin '{use}'{_suggest(use, self.registry.plugins)}; "
                             f"plugins: {', '.join(sorted(self.registry.plugins)) or 'none'}")
                continue
            params = self._params(spec.params, decl, ("use",), where, problems, parameters)
            out[inst] = (spec, params)
        return out

    def _includes(self, doc, path, problems):
        inc = doc.get("include")
        if inc is None:
            return []
        items = inc if isinstance(inc, list) else [inc]
        out = []
        for i, item in enumerate(items):
            pos = inc.where(i) if isinstance(inc, LocatedList) else doc.where_value("include")
            if not isinstance(item, str):
                problems.add(pos, "include", f"expected a file path, got {_type_name(item)}")
                continue
            target = (path.parent / item).resolve()
            allowed = include_roots(path)
            if not any(target.is_relative_to(root) for root in allowed):
                problems.add(pos, "include", f"{item}: outside the mission's folder {allowed[0]}; an included file "
                                             f"must be below it, or below a folder given with --include-dir "
                                             f"({INCLUDE_PATH_ENV})")
                continue
            try:
                loaded = load_located(target)
            except YamlSourceError as e:
                problems.add(pos, "include", str(e))
                continue
            if not isinstance(loaded, LocatedDict):
                problems.add(pos, "include", f"{item}: expected a mapping with subtrees: and/or parameters:")
                continue
            unknown = [key for key in loaded if key not in ("subtrees", "parameters", "description")]
            if unknown:
                problems.add(loaded.where(unknown[0]), "include", f"{len(unknown)} unknown key"
                                                                  f"{'s' if len(unknown) > 1 else ''} in an included "
                                                                  f"file (it may hold subtrees:, parameters:, "
                                                                  f"description:)")
            out.append((target, loaded))
        return out

    def _subtrees(self, doc, path, problems, parameters):
        out: dict[str, tuple[Any, Pos]] = {}
        sections = [inc.get("subtrees") for _, inc in self._includes(doc, path, problems) if "subtrees" in inc]
        if "subtrees" in doc:
            sections.append(doc["subtrees"])
        for section in sections:
            if not isinstance(section, LocatedDict):
                problems.add(getattr(section, "pos", None), "subtrees", "expected a mapping of name: node")
                continue
            for name, node in section.items():
                if name in out:
                    problems.add(section.where(name), "subtrees", f"subtree '{name}' is defined twice")
                out[name] = (node, section.where_value(name))
        return out

    def _expect(self, doc, problems, record, parameters):
        expect = doc.get("expect")
        # What a check may name in this mission's mappings: its recorded poses, keys, parameters.
        self._check_labels = {"poses": list(record["poses"]), "keys": list(record["keys"]),
                              "parameters": list(parameters)}
        if expect is None:
            return None
        if not isinstance(expect, LocatedDict):
            problems.add(doc.where_value("expect"), "expect", "expected a mapping")
            return None
        for key in expect:
            if key not in EXPECT_KEYS:
                problems.add(expect.where(key), "expect", f"unknown key '{key}'{_suggest(key, EXPECT_KEYS)}")
        if "status" in expect and expect["status"] not in ("SUCCESS", "FAILURE"):
            problems.add(expect.where_value("status"), "expect.status", "must be SUCCESS or FAILURE")
        self._expectations(expect, "expect", problems)
        scoped = expect.get("ground_truth")
        if scoped is not None:
            from .expect import GROUND_TRUTH_KEYS
            if not isinstance(scoped, LocatedDict):
                problems.add(expect.where_value("ground_truth"), "expect.ground_truth",
                             "expected a mapping of the expectations that need ground truth, e.g. "
                             "{final_pose_error: 0.05, max_collisions: 0, checks: [...]}")
            else:
                for key in scoped:
                    if key not in GROUND_TRUTH_KEYS:
                        problems.add(scoped.where(key), "expect.ground_truth",
                                     f"unknown key '{key}'{_suggest(key, GROUND_TRUTH_KEYS)} (only "
                                     f"{', '.join(GROUND_TRUTH_KEYS)} go here)")
                    elif key in expect and key != "checks":
                        problems.add(scoped.where(key), f"expect.ground_truth.{key}",
                                     f"also given at expect.{key}: keep one")
                self._expectations(scoped, "expect.ground_truth", problems)
        return _plain(expect)

    def _expectations(self, expect, where: str, problems) -> None:
        """The numbers and checks of an expect block (or of its ground_truth part)."""
        for key in ("within", "final_pose_error"):
            if key in expect and (isinstance(expect[key], bool) or not isinstance(expect[key], (int, float))
                                  or not math.isfinite(expect[key]) or expect[key] <= 0):
                problems.add(expect.where_value(key), f"{where}.{key}", "must be a positive, finite number")
        if "max_collisions" in expect and (isinstance(expect["max_collisions"], bool)
                                           or not isinstance(expect["max_collisions"], int)
                                           or expect["max_collisions"] < 0):
            problems.add(expect.where_value("max_collisions"), f"{where}.max_collisions", "must be a whole number >= 0")
        if "checks" in expect:
            checks = expect["checks"]
            if not isinstance(checks, list):
                problems.add(expect.where_value("checks"), f"{where}.checks", "expected a list of expressions")
            else:
                for i, check in enumerate(checks):
                    self._check(checks, i, f"{where}.checks[{i}]", problems)

    def _check(self, checks, i: int, where: str, problems) -> None:
        """Compile checks[i] against the summary's schema; an error points at its column."""
        from .checklang import CheckError, compile_check
        try:
            compile_check(checks[i], getattr(self, "_check_labels", None))
        except CheckError as e:
            problems.add(_within(checks, i, e.col), where, e.message)


    def _record(self, doc, problems):
        """record: {poses: {label: key}, keys: [key]}, each key a blackboard key (text); where
        each pose's key is written in the file goes to `_record_pos` (for the blackboard check)."""
        self._record_pos = {}
        record = doc.get("record")
        if record is None:
            return {"poses": {}, "keys": []}
        if not isinstance(record, LocatedDict):
            problems.add(doc.where_value("record"), "record", "expected {poses: {label: /key}, keys: [/key]}")
            return {"poses": {}, "keys": []}
        for key in record:
            if key not in RECORD_KEYS:
                problems.add(record.where(key), "record", f"unknown key '{key}'{_suggest(key, RECORD_KEYS)}")
        return {"poses": self._record_poses(record, problems), "keys": self._record_keys(record, problems)}

    def _record_poses(self, record, problems) -> dict:
        poses = record.get("poses")
        if poses is None:
            return {}
        if not isinstance(poses, LocatedDict):
            problems.add(record.where_value("poses"), "record.poses", "expected a mapping of label: /key, "
                                                                      "e.g. {fused: /pose}")
            return {}
        out = {}
        for label, key in poses.items():
            if not isinstance(key, str) or not key:           # (no value: point at its label)
                problems.add(poses.where(label) if key is None else poses.where_value(label), f"record.poses.{label}",
                             f"expected a blackboard key such as /pose, got {_type_name(key)}")
                continue
            out[str(label)] = key
            self._record_pos[str(label)] = poses.where_value(label)
        return out

    @staticmethod
    def _record_keys(record, problems) -> list:
        keys = record.get("keys")
        if keys is None:
            return []
        if not isinstance(keys, LocatedList):
            problems.add(record.where_value("keys"), "record.keys", "expected a list of blackboard keys, e.g. [/crates]")
            return []
        out = []
        for i, key in enumerate(keys):
            if not isinstance(key, str) or not key:
                problems.add(keys.where(i), f"record.keys[{i}]", f"expected a blackboard key such as /crates, "
                                                                 f"got {_type_name(key)}")
            else:
                out.append(key)
        return out

    # --- nodes -----------------------------------------------------------------------------
    def _node(self, raw, pos, parent_path, problems, parameters, subtrees, plugins, stack) -> NodeDesc | None:
        if not isinstance(raw, LocatedDict) or len(raw) != 1:
            problems.add(getattr(raw, "pos", pos), parent_path or "tree",
                         "a node is a mapping with exactly one key, its type (for example `sequence: {...}`)")
            return None
        (type_name, body), = raw.items()
        type_pos = raw.where(type_name)
        if type_name == "subtree":
            return self._subtree(body, raw.where_value(type_name), type_pos, parent_path, problems, parameters,
                                 subtrees, plugins, stack)
        spec = self.registry.nodes.get(type_name)
        if body is None:
            body = LocatedDict()
            body.pos, body.key_pos, body.value_pos = type_pos, {}, {}
        name = body.get("name", type_name) if isinstance(body, dict) else type_name
        path = f"{parent_path}/{name}" if parent_path else str(name)
        if spec is None:
            names = list(self.registry.nodes) + ["subtree"] + list(subtrees)
            problems.add(type_pos, path, f"unknown node type '{type_name}'{_suggest(type_name, names)}")
            self._incomplete = True
            return None
        if not isinstance(body, LocatedDict):
            problems.add(raw.where_value(type_name), path, f"the parameters of '{type_name}' are a mapping, "
                                                           f"got {_type_name(body)}")
            return None
        structural = {"composite": ("children",), "decorator": ("child",), "leaf": ()}[spec.kind]
        extra = structural + (("plugin",) if spec.plugin_kind else ())
        robot_defaults: dict = {}
        params = self._params(spec.params, body, COMMON_NODE_KEYS + extra, path, problems, parameters,
                              robot_defaults)
        keys = self._keys(spec, body, path, problems)
        if spec.plugin_kind:
            self._plugin_ref(spec, body, path, problems, plugins, params)
        plugin_defaults = self._plugin_choices(spec, body, path, problems, plugins, params) if spec.plugins else {}
        children: list[NodeDesc] = []
        if spec.kind == "composite":
            kids = body.get("children")
            if "children" not in body:
                problems.add(body.pos if body else type_pos, path, f"'{type_name}' needs children: [...]")
            elif not isinstance(kids, LocatedList) or not kids:
                problems.add(body.where_value("children"), path, f"'{type_name}' needs at least one child")
            else:
                for i, kid in enumerate(kids):
                    child = self._node(kid, kids.where(i), path, problems, parameters, subtrees, plugins, stack)
                    if child is not None:
                        children.append(child)
            lo, hi = spec.children
            if isinstance(kids, list) and kids and len(kids) < lo:
                problems.add(type_pos, path, f"'{type_name}' needs at least {lo} children, got {len(kids)}")
            if isinstance(kids, list) and hi is not None and len(kids) > hi:
                problems.add(type_pos, path, f"'{type_name}' takes at most {hi} children, got {len(kids)}")
        elif spec.kind == "decorator":
            if "child" not in body:
                problems.add(type_pos, path, f"'{type_name}' needs exactly one child: child: {{...}}")
            else:
                child = self._node(body["child"], body.where_value("child"), path, problems, parameters, subtrees,
                                   plugins, stack)
                if child is not None:
                    children.append(child)
        self._dedupe_paths(children)
        return NodeDesc(type=type_name, name=str(name), params=params, keys=keys, children=children, pos=type_pos,
                        path=path, robot_defaults=robot_defaults, plugin_defaults=plugin_defaults)

    @staticmethod
    def _dedupe_paths(children: list[NodeDesc]) -> None:
        seen: dict[str, int] = {}
        for child in children:
            seen[child.path] = seen.get(child.path, 0) + 1
        counters: dict[str, int] = {}
        for child in children:
            if seen[child.path] > 1:
                k = counters.get(child.path, 0)
                counters[child.path] = k + 1
                _rename(child, child.path, f"{child.path}[{k}]")

    def _subtree(self, body, pos, type_pos, parent_path, problems, parameters, subtrees, plugins, stack):
        ref = body.get("ref") if isinstance(body, dict) else body
        where = f"{parent_path}/subtree" if parent_path else "subtree"
        if not isinstance(ref, str):
            problems.add(pos, where, "expected {ref: NAME} naming an entry of subtrees:")
            return None
        if ref not in subtrees:
            problems.add(pos, where, f"no subtree '{ref}'{_suggest(ref, subtrees)}")
            return None
        if ref in stack:
            problems.add(pos, where, f"subtree '{ref}' includes itself ({' -> '.join(stack + (ref,))})")
            return None
        raw, raw_pos = subtrees[ref]
        return self._node(raw, raw_pos, parent_path, problems, parameters, subtrees,
                          plugins, stack + (ref,))

    def _params(self, specs, body, allowed_extra, path, problems, parameters, robot_defaults=None) -> dict:
        """The parameters as given, checked, or their defaults; `robot_defaults` (when given)
        receives the names whose default came from the robot (`RobotDefault`)."""
        out = {}
        names = [p.name for p in specs]
        misspelt = set()
        for key in body:
            if key not in names and key not in allowed_extra:
                hint = difflib.get_close_matches(str(key), names, n=1)
                misspelt.update(hint)
                problems.add(body.where(key), path, f"unknown parameter '{key}'{_suggest(key, names + list(allowed_extra))}"
                                                    + (f"; parameters: {', '.join(names)}" if not hint and names else ""))
        for spec in specs:
            if spec.name not in body:
                if spec.required and spec.name not in misspelt:   # a misspelling already said it
                    problems.add(body.pos, path, f"missing required parameter '{spec.name}' ({spec.describe()})")
                elif isinstance(spec.default, RobotDefault):
                    if self._footprint is not None:
                        out[spec.name] = spec.default.resolve(self._footprint)
                        if robot_defaults is not None:
                            robot_defaults[spec.name] = spec.default
                else:
                    out[spec.name] = spec.default
                continue
            value = _plain(body[spec.name])
            value, err = self._resolve(value, parameters)
            if err:
                problems.add(body.where_value(spec.name), f"{path}.{spec.name}", err)
                continue
            value, err = check_value(spec, value)
            if err:
                problems.add(body.where_value(spec.name), f"{path}.{spec.name}", err)
                continue
            if isinstance(spec.default, RobotDefault):
                self._check_clearance(spec, value, body, path)
            if spec.type in ("pose", "poses") and self._places is not None:
                names = [value] if spec.type == "pose" else list(value)
                unknown = [n for n in names if isinstance(n, str) and n not in self._places[1]]
                if unknown:
                    world, places = self._places
                    problems.add(body.where_value(spec.name), f"{path}.{spec.name}",
                                 f"no place '{unknown[0]}' in the world {world}{_suggest(unknown[0], places)}; its "
                                 f"places: {', '.join(sorted(places))} (botlab worlds lists every world's)")
                    continue
            if spec.type == "path":
                target = Path(body.where_value(spec.name).file).parent / value
                if not target.exists():
                    problems.add(body.where_value(spec.name), f"{path}.{spec.name}", f"no such file {target}")
                    continue
                value = str(target.resolve())
            out[spec.name] = value
        return out

    def _check_clearance(self, spec: Param, value: float, body, path: str) -> None:
        """Warn when a clearance leaves no room between the robot's body and the walls."""
        fp = self._footprint
        if fp is None or value > fp.body_radius:
            return
        raw = body[spec.name]
        via = isinstance(raw, str) and raw.startswith("$")
        fix = f"give {raw} the value {fp.clearance:g}" if via else f"write {spec.name}: {fp.clearance:g}"
        self._warnings.add(body.where_value(spec.name), f"{path}.{spec.name}",
                           f"warning: {value:g} m{f' (from {raw})' if via else ''} is not more than the robot's "
                           f"radius, {fp.body_radius:g} m ({fp.robot}): its body may touch the walls along such a "
                           f"path; {fix} (the radius + the clearance margin {fp.clearance_margin:g} m), or leave "
                           f"{spec.name} out for that default")

    def _resolve(self, value, parameters):
        """Replace $name references (also inside lists) by mission parameter values."""
        if isinstance(value, str) and value.startswith("$"):
            name = value[1:]
            if name not in parameters:
                return None, f"no mission parameter '{name}'{_suggest(name, parameters)}"
            return parameters[name], None
        if isinstance(value, list):
            out = []
            for item in value:
                v, err = self._resolve(item, parameters)
                if err:
                    return None, err
                out.append(v)
            return out, None
        return value, None

    def _keys(self, spec, body, path, problems) -> dict:
        keys = dict(spec.reads)
        keys.update(spec.optional_reads)
        keys.update(spec.writes)
        remap = body.get("remap")
        if remap is None:
            return keys
        if not isinstance(remap, LocatedDict):
            problems.add(body.where_value("remap"), f"{path}.remap", "expected a mapping role: /key")
            return keys
        for role, key in remap.items():
            if role not in keys:
                problems.add(remap.where(role), f"{path}.remap",
                             f"'{spec.name}' has no blackboard role '{role}'{_suggest(role, keys)}"
                             + (f"; roles: {', '.join(keys)}" if keys else "; it uses no blackboard keys"))
            elif not isinstance(key, str) or not key.startswith("/"):
                problems.add(remap.where_value(role), f"{path}.remap.{role}", "expected a key such as /pose")
            else:
                keys[role] = key
        return keys

    def _plugin_ref(self, spec, body, path, problems, plugins, params) -> None:
        ref = body.get("plugin")
        candidates = [name for name, (ps, _) in plugins.items() if ps.kind == spec.plugin_kind]
        if ref is None:
            if len(candidates) == 1:
                params["plugin"] = candidates[0]
                return
            problems.add(body.pos, path, f"'{spec.name}' needs plugin: NAME of a {spec.plugin_kind} plugin declared "
                                         f"under plugins: ({', '.join(candidates) or 'none declared'})")
            return
        if ref not in plugins:
            problems.add(body.where_value("plugin"), path, f"no plugin instance '{ref}'{_suggest(ref, plugins)}")
        elif plugins[ref][0].kind != spec.plugin_kind:
            problems.add(body.where_value("plugin"), path, f"plugin '{ref}' is a {plugins[ref][0].kind} plugin, "
                                                           f"'{spec.name}' needs a {spec.plugin_kind} plugin")
        params["plugin"] = ref

    def _plugin_choices(self, spec, body, path, problems, plugins, params) -> dict:
        """Resolve the node's plugin choices (`NodeSpec.plugins`): a parameter naming a plugin
        instance must name one of the mission's, of the choice's kind; left out, it is the one
        of that kind the mission declares, or, when it declares none, the choice's built-in
        plugin, which the node builds for itself: returned as parameter -> (PluginSpec, params)."""
        defaults = {}
        for name, choice in spec.plugins.items():
            ref = params.get(name)
            of_kind = [inst for inst, (ps, _) in plugins.items() if ps.kind == choice.kind]
            if ref is None:
                if len(of_kind) == 1:
                    ref = params[name] = of_kind[0]
                elif of_kind:
                    problems.add(body.pos, path, f"'{spec.name}' needs {name}: NAME: the mission declares "
                                                 f"{len(of_kind)} {choice.kind} plugins ({', '.join(of_kind)})")
                    continue
            elif ref not in plugins:
                declared = f"{choice.kind} plugins declared: {', '.join(of_kind)}" if of_kind else (
                    f"no {choice.kind} plugin is declared; declare one, e.g. plugins: {{{ref}: {{use: "
                    f"{choice.default}}}}}")
                problems.add(body.where_value(name), f"{path}.{name}",
                             f"no plugin instance '{ref}' under plugins:{_suggest(ref, plugins)}; {declared}")
                continue
            elif plugins[ref][0].kind != choice.kind:
                problems.add(body.where_value(name), f"{path}.{name}",
                             f"plugin '{ref}' ({plugins[ref][0].name}) is of kind {plugins[ref][0].kind}; "
                             f"'{spec.name}' needs a {choice.kind} plugin")
                continue
            if ref is not None:
                for key in choice.configure:
                    if key in body:
                        problems.add(body.where(key), f"{path}.{key}",
                                     f"'{key}' configures the built-in {choice.kind} ({choice.default}); this node "
                                     f"uses the plugin '{ref}': give it its parameters under plugins.{ref}")
                continue
            builtin = self.registry.plugins.get(choice.default)
            if builtin is None or builtin.kind != choice.kind:
                problems.add(body.pos, path, f"'{spec.name}' needs a {choice.kind} plugin and the built-in one, "
                                             f"'{choice.default}', is not registered; declare one under plugins:")
                continue
            given = {p.name: p.default for p in builtin.params if not p.required}
            given.update({key: params[key] for key in choice.configure if key in params})
            defaults[name] = (builtin, given)
        return defaults

    def _check_blackboard(self, tree: NodeDesc, record: dict, problems: _Problems) -> None:
        written = set(RUNNER_KEYS)
        reads = []
        stack = [tree]
        while stack:
            node = stack.pop()
            spec = self.registry.nodes[node.type]
            for role in spec.writes:
                written.add(node.keys[role])
            if node.type == "set_blackboard":
                written.add(node.params["key"])
            for role in spec.reads:
                reads.append((node, node.keys[role]))
            if node.type == "check_blackboard":
                reads.append((node, node.params["key"]))
            stack.extend(node.children)
        for node, key in reads:
            if key not in written:
                problems.add(node.pos, node.path, f"reads blackboard key {key} that nothing writes"
                                                  f"{_suggest(key, written)}")
        for label, key in record["poses"].items():
            if key not in written:
                problems.add(self._record_pos.get(label), f"record.poses.{label}",
                             f"blackboard key {key} is never written{_suggest(key, written)}")


def _rename(node: NodeDesc, old: str, new: str) -> None:
    node.path = new + node.path[len(old):]
    for child in node.children:
        _rename(child, old, new)


def _plain(value):
    """Located containers -> plain dict/list (positions dropped)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def load_mission(path: str | Path, overrides: dict | None = None, registry: Registry | None = None) -> Mission:
    """Load and validate a mission; raise `MissionError` listing every problem."""
    return Loader(registry).load(path, overrides)


def build_tree(mission: Mission, registry: Registry | None = None):
    """The py_trees root of a validated mission, and every behaviour by tree path."""
    registry = registry or Registry.default()
    by_path = {}

    def build(desc: NodeDesc):
        children = [build(c) for c in desc.children]
        spec = registry.nodes[desc.type]
        behaviour = spec.factory(NodeBuild(name=desc.name, type=desc.type, params=dict(desc.params),
                                           keys=dict(desc.keys), children=children, path=desc.path,
                                           robot_defaults=dict(desc.robot_defaults),
                                           plugin_defaults=dict(desc.plugin_defaults)))
        behaviour.botlab_path = desc.path
        behaviour.botlab_type = desc.type
        by_path[desc.path] = behaviour
        return behaviour

    return build(mission.tree), by_path

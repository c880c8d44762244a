"""Every node type is declared once, on its class, and builds, renders and validates with no
robot attached; plugin defaults come from their parameter dataclasses, geometry from RobotInfo."""

from __future__ import annotations

import ast
import inspect
import re
from pathlib import Path

import py_trees
import pytest
import yaml

from botlab.behaviors import nodes as nodes_package
from botlab.behaviors.mission import RUNNER_KEYS, build_tree, load_mission
from botlab.behaviors.registry import REQUIRED, Registry, RobotDefault, node_specs_of
from botlab.behaviors.schema import mission_schema
from botlab.behaviors.specs import declared_spec

from .doc_packages import doc_blocks, install_package

ROOT = Path(__file__).resolve().parents[2]
REGISTRY = Registry.default()
BUILTIN_NODES = sorted(spec.name for spec in node_specs_of(nodes_package))


def sample_value(param, tmp_path: Path):
    """A valid value for a required parameter of this type (within its range and choices)."""
    if param.choices:
        return param.choices[0]
    if param.type in ("float", "int"):
        lo = param.minimum if param.minimum is not None else 0
        hi = param.maximum if param.maximum is not None else lo + 1
        value = lo + (hi - lo) / 2
        return int(value) if param.type == "int" else float(value)
    if param.type == "path":                      # a small map file (localize's map)
        from botlab.plugins.mapping import OccupancyGrid
        target = tmp_path / "tiny.map"
        OccupancyGrid(width=8, height=8, resolution=0.05, origin=(-0.2, -0.2)).save(target)
        return target.name
    return {"bool": True, "str": "text", "pose": [0.5, 0.5], "poses": [[0.5, 0.5]], "key": "/time",
            "dict": {}, "list": [], "any": 0.05}[param.type]


def one_node_mission(spec, tmp_path: Path) -> Path:
    """A mission around one node of type `spec`: its required parameters, `result` leaves as its
    children, a plugin of its kind when it takes one, and (before it, in a sequence) a
    `set_blackboard` for each key it reads that neither the runner nor itself writes."""
    body = {p.name: sample_value(p, tmp_path) for p in spec.params if p.default is REQUIRED}
    low = spec.children[0]
    if spec.kind == "composite":
        body["children"] = [{"result": {"status": "success"}} for _ in range(max(low, 1))]
    elif spec.kind == "decorator":
        body["child"] = {"result": {"status": "success"}}
    doc = {"mission": f"one_{spec.name}", "robot": {"backend": "sim", "world": "empty", "seed": 1}}
    if spec.plugin_kind:
        use = next(name for name, p in sorted(REGISTRY.plugins.items()) if p.kind == spec.plugin_kind)
        doc["plugins"] = {"it": {"use": use}}
    tree = {spec.name: body}
    missing = sorted(set(spec.reads.values()) - set(RUNNER_KEYS) - set(spec.writes.values()))
    if missing:
        tree = {"sequence": {"memory": True, "children": [
            *({"set_blackboard": {"key": key, "value": 0}} for key in missing), tree]}}
    doc["tree"] = tree
    path = tmp_path / "one.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_the_registry_is_what_the_nodes_package_declares():
    assert BUILTIN_NODES and len(BUILTIN_NODES) == len(set(BUILTIN_NODES))
    assert set(BUILTIN_NODES) <= set(REGISTRY.nodes)
    for name in BUILTIN_NODES:
        spec = REGISTRY.nodes[name]
        assert declared_spec(spec.factory) is spec, f"{name}: its spec is not the one on its factory"
        assert spec.factory.__module__.startswith("botlab.behaviors.nodes."), spec.factory.__module__


def test_a_subclass_without_a_spec_of_its_own_is_no_node_type():
    from botlab.behaviors.nodes.forklift import LiftCrate, SetFork
    assert declared_spec(SetFork).name == "set_fork"
    assert declared_spec(LiftCrate).name == "lift_crate"          # decorated itself
    assert declared_spec(type("Sub", (SetFork,), {})) is None      # inherits the attribute only


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            found.add("." * node.level + (node.module or ""))
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    return found


def test_specs_registry_and_builtin_import_no_circle():
    behaviors = ROOT / "behaviors"
    assert not {".builtin", "botlab.behaviors.builtin"} & _imports(behaviors / "registry.py")
    assert not {".registry", ".builtin"} & _imports(behaviors / "specs.py")
    assert not {".registry", "botlab.behaviors.registry"} & _imports(behaviors / "builtin.py")
    for module in sorted((behaviors / "nodes").glob("*.py")):
        bad = {"..registry", "..builtin", "botlab.behaviors.registry", "botlab.behaviors.builtin"} & _imports(module)
        assert not bad, f"{module.name} imports {bad}"


@pytest.mark.parametrize("name", BUILTIN_NODES)
def test_every_node_builds_renders_and_validates_alone_with_no_robot(name, tmp_path):
    spec = REGISTRY.nodes[name]
    # rendered as `botlab nodes` and the schema render it
    for p in spec.params:
        text = p.describe()
        assert text.startswith(p.name) and (p.unit in text)
        if isinstance(p.default, RobotDefault):
            assert str(p.default) in text
    assert name in str(mission_schema(REGISTRY)["$defs"]["node"])
    # validated and built from YAML, no robot: nothing connects, nothing moves
    mission = load_mission(one_node_mission(spec, tmp_path), registry=REGISTRY)
    root, by_path = build_tree(mission, REGISTRY)
    built = [b for b in by_path.values() if b.botlab_type == name]
    assert len(built) == 1
    assert isinstance(built[0], py_trees.behaviour.Behaviour)
    assert getattr(built[0], "ctx", None) is None                   # no setup, no context yet
    assert built[0].name in py_trees.display.unicode_tree(root)
    assert py_trees.display.dot_tree(root) is not None


# --- plugin parameters: each default written once, in the plugin's dataclass ---------------------

def _spec_defaults(spec) -> dict:
    return {p.name: p.default for p in spec.params}


def test_the_slam_plugin_and_nodes_read_their_defaults_from_the_dataclasses():
    from botlab.plugins.localization import ActionModel, ActionModelParams, SensorModel, SensorModelParams
    from botlab.plugins.mapping import Mapper, MapperParams
    from botlab.plugins.slam import Slam, SlamParams
    mcl = _spec_defaults(REGISTRY.plugins["mcl_slam"])
    assert set(mcl) - {"map"} == {f.name for f in SlamParams.__dataclass_fields__.values()}
    for name, default in mcl.items():
        if name != "map":
            assert default == getattr(SlamParams, name), name
    assert (SlamParams.k1, SlamParams.k2) == (ActionModelParams.k1, ActionModelParams.k2)
    assert (SlamParams.sigma_hit, SlamParams.beam_stride) == (SensorModelParams.sigma_hit, SensorModelParams.beam_stride)
    assert (SlamParams.hit_odds, SlamParams.miss_odds, SlamParams.max_range) == (
        MapperParams.hit_odds, MapperParams.miss_odds, MapperParams.max_range)
    for node in ("localize",):
        for name, default in _spec_defaults(REGISTRY.nodes[node]).items():
            if name != "map":
                assert default == getattr(SlamParams, name), (node, name)
    assert _spec_defaults(REGISTRY.nodes["map"]) == {
        "hit_odds": MapperParams.hit_odds, "miss_odds": MapperParams.miss_odds, "max_range": MapperParams.max_range}
    # the models' own signatures take their defaults from the same dataclasses
    for cls, params in ((ActionModel, ActionModelParams), (SensorModel, SensorModelParams)):
        for name, parameter in inspect.signature(cls).parameters.items():
            assert parameter.default == getattr(params, name), (cls.__name__, name)
    mapper = inspect.signature(Mapper).parameters
    assert all(mapper[f].default == getattr(MapperParams, f) for f in MapperParams.__dataclass_fields__)
    slam = inspect.signature(Slam).parameters
    assert slam["map_range"].default == SlamParams.max_range and slam["particles"].default == SlamParams.particles


def test_make_slam_builds_the_same_slam_as_the_spec_defaults(tmp_path):
    import numpy as np
    from botlab.behaviors.builtin import make_slam
    defaults = {k: v for k, v in _spec_defaults(REGISTRY.plugins["mcl_slam"]).items() if k != "map"}
    slam = make_slam(rng=np.random.default_rng(0), **defaults)
    assert slam.mode == "full" and slam.filter.action_model.k1 == defaults["k1"]
    assert slam.mapper.max_range == defaults["max_range"] and slam.filter.sensor_model.sigma_hit == defaults["sigma_hit"]
    with pytest.raises(TypeError, match="max_rnage"):
        make_slam(rng=np.random.default_rng(0), max_rnage=3.0)


def test_the_odometry_plugins_defaults_are_the_dataclasses_and_the_robots_geometry():
    from botlab.hal.messages import RobotInfo
    from botlab.plugins.control import Gyrodometry, GyrodometryParams, WheelOdometry, WheelOdometryParams
    for plugin, params, cls in (("wheel_odometry", WheelOdometryParams, WheelOdometry),
                                ("gyrodometry", GyrodometryParams, Gyrodometry)):
        for name, default in _spec_defaults(REGISTRY.plugins[plugin]).items():
            assert default == getattr(params, name), (plugin, name)
            assert inspect.signature(cls).parameters[name].default == getattr(params, name), (plugin, name)
        assert (params.wheel_radius, params.base_radius, params.ticks_per_rev) == (
            RobotInfo.wheel_radius, RobotInfo.base_radius, RobotInfo.ticks_per_rev)


def test_robot_geometry_defaults_are_robotinfos():
    from botlab.hal.messages import RobotInfo
    from botlab.hal.profiles import MBOT_CLASSIC, MBOT_CLEARANCE_MARGIN
    from botlab.plugins.control import ScanGuardParams
    from botlab.plugins.control.motor_calibration import CalibrationProcedure
    from botlab.plugins.planning import Planner
    assert ScanGuardParams.body_radius == RobotInfo.body_radius
    assert inspect.signature(Planner).parameters["robot_radius"].default == RobotInfo.body_radius
    assert inspect.signature(CalibrationProcedure).parameters["ticks_per_rev"].default == RobotInfo.ticks_per_rev
    assert MBOT_CLASSIC.footprint.body_radius == RobotInfo.body_radius
    assert MBOT_CLASSIC.footprint.clearance_margin == MBOT_CLEARANCE_MARGIN == RobotInfo.clearance_margin


#: `wheel_radius = 0.04`, `body_radius: float = 0.1`, ...: a robot's geometry written as a number.
GEOMETRY_LITERAL = r"(wheel_radius|base_radius|body_radius)\s*(:\s*float\s*)?=\s*0\.\d"


def test_no_robot_geometry_literal_outside_robotinfo():
    """wheel_radius / base_radius / body_radius = <number> is written only in hal.messages.RobotInfo
    (and the older robots' profiles, which are those robots' figures)."""
    pattern = re.compile(GEOMETRY_LITERAL)
    offenders = []
    for folder in ("behaviors", "plugins", "hal"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            if path.relative_to(ROOT).as_posix() in ("hal/messages.py", "hal/profiles.py"):
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if pattern.search(line):
                    offenders.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert offenders == []


# --- a user's node type: one class in one file (the example of docs/missions.md) ----------------

def _docs_example() -> dict:
    """The python, toml and yaml blocks of docs/missions.md's section on adding a node."""
    return doc_blocks("missions.md", "Add a node or a plugin from your own package")


def test_a_node_type_is_one_class_in_one_file_registered_by_its_module(tmp_path, monkeypatch):
    import json
    import subprocess
    import sys
    import tomllib

    from botlab.behaviors.runner import run_mission

    example = _docs_example()
    (name, target), = tomllib.loads(example["toml"])["project"]["entry-points"]["botlab.plugins"].items()
    assert ":" not in target                                   # the module itself, no register function
    site = tmp_path / "site"
    install_package(site, "mynodes", target, example["python"], {name: target})   # one class and its spec

    # `botlab nodes` of an installation with the package on its path lists it
    env = {**__import__("os").environ, "PYTHONPATH": str(site)}
    listing = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "nodes", "--json"], capture_output=True,
                             text=True, env=env, cwd=tmp_path)
    assert listing.returncode == 0, listing.stderr
    honk = json.loads(listing.stdout)["nodes"]["honk"]
    assert honk["doc"] == "Honk (an example node)." and honk["writes"] == {"honks": "/honks"}

    # ... and the mission of the docs validates and runs in sim with it
    monkeypatch.syspath_prepend(str(site))
    registry = Registry()
    registry.load_entry_points()
    assert registry.sources["node:honk"] == f"{name} ({target})"
    assert "sequence" in registry.nodes                         # botlab's own, through the same group
    mission_file = tmp_path / "honks.yaml"
    mission_file.write_text(example["yaml"])
    mission = load_mission(mission_file, registry=registry)
    summary = run_mission(mission, tmp_path / "run", registry=registry)
    assert summary["status"] == "SUCCESS"
    assert [entry["honk"] for entry in summary["log"] if "honk" in entry] == [2]


def test_a_module_registers_only_the_node_types_it_defines():
    import types
    first = types.ModuleType("first_nodes")
    exec("from botlab.behaviors.nodes.base import Leaf\nfrom botlab.behaviors.specs import node\n"
         "@node('ping', doc='Ping.')\nclass Ping(Leaf):\n    pass\n", first.__dict__)
    second = types.ModuleType("second_nodes")
    second.Ping = first.Ping                                    # imported, not its own
    registry = Registry()
    assert [s.name for s in registry.add_nodes_from(first)] == ["ping"]
    assert registry.add_nodes_from(second) == []
    assert registry.sources["node:ping"] == "first_nodes"


def test_without_botlabs_own_nodes_the_default_registry_says_how_to_install(monkeypatch):
    from botlab.behaviors import registry as registry_module
    from botlab.behaviors.registry import RegistryError
    monkeypatch.setattr(Registry, "_default", None)
    monkeypatch.setattr(registry_module.metadata, "entry_points", lambda group: [])
    with pytest.raises(RegistryError, match="not registered.*pip install -e"):
        Registry.default()

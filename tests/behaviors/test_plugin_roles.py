"""The planner, frontier finder and tag detector are plugins of the roles of plugins.protocols:
built-in by default (a mission that says nothing is today's), a user's own chosen with `use:`
(the example of docs/missions.md, installed and run), a wrong choice refused at validate."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from botlab.behaviors.mission import MissionError, build_tree, load_mission
from botlab.behaviors.registry import Registry
from botlab.behaviors.specs import PluginChoice
from botlab.plugins import protocols
from botlab.plugins.exploration import GridFrontiers, find_frontiers
from botlab.plugins.planning import AstarPlanner, Planner
from botlab.plugins.vision import TagDetector

from .doc_packages import doc_blocks, install_package

REGISTRY = Registry.default()
HEADING = "Your own planner, frontier finder or tag detector"


def test_the_builtins_satisfy_their_protocols_and_are_the_choices_defaults():
    assert isinstance(AstarPlanner(), protocols.PathPlanner)
    assert isinstance(GridFrontiers(), protocols.FrontierFinder)
    assert isinstance(TagDetector(), protocols.TagFinder)
    kinds = {"planner": protocols.PLANNER, "frontier_finder": protocols.FRONTIER_FINDER,
             "detector": protocols.TAG_DETECTOR}
    nodes = {"plan_path": "planner", "follow_plan": "planner", "find_frontier": "frontier_finder",
             "track_crates": "detector"}
    for node, param in nodes.items():
        choice = REGISTRY.nodes[node].plugins[param]
        assert isinstance(choice, PluginChoice) and choice.kind == kinds[param]
        assert REGISTRY.plugins[choice.default].kind == choice.kind
        assert REGISTRY.nodes[node].param(param).default is None


def test_the_astar_plugin_plans_as_the_planner_of_that_clearance():
    import numpy as np
    cells = np.full((40, 60), -50, dtype=np.int8)
    cells[:, 30] = 100
    cells[5:10, 30] = -50                                       # a gap in the wall
    args = (cells, (0.0, 0.0), 0.05, (0.3, 1.0, 0.0), (2.5, 1.5))
    for radius, unknown in ((0.1, True), (0.05, False)):
        got = AstarPlanner().plan(*args, robot_radius=radius, unknown_is_obstacle=unknown, version=1)
        want = Planner(robot_radius=radius, unknown_is_obstacle=unknown).plan(*args, version=1)
        assert (got.ok, got.reason, got.length_m) == (want.ok, want.reason, want.length_m)
        assert [(p.x, p.y, p.theta) for p in got.poses] == [(p.x, p.y, p.theta) for p in want.poses]
    assert AstarPlanner().plan(*args, robot_radius=0.2).reason == "unreachable"     # the gap is narrower
    frontier_cells = np.zeros((40, 60), dtype=np.int8)
    frontier_cells[10:30, 10:30] = -50
    assert [f.size_m for f in GridFrontiers().find(frontier_cells, (0.0, 0.0), 0.05, min_length=0.35)] == \
        [f.size_m for f in find_frontiers(frontier_cells, (0.0, 0.0), 0.05, min_length=0.35)]


def _mission(tmp_path: Path, plugins: dict | None, node: dict, name: str = "m.yaml") -> Path:
    doc = {"mission": "roles", "robot": {"backend": "sim", "world": "empty", "seed": 1},
           "tree": {"parallel": {"name": "Run", "policy": "success_on_one", "children": [
               {"map": {}}, {"sequence": {"name": "Go", "memory": True, "children": [node]}}]}}}
    if plugins:
        doc["plugins"] = plugins
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_a_mission_that_declares_no_planner_gets_the_builtin_one_per_node(tmp_path):
    mission = load_mission(_mission(tmp_path, None, {"plan_path": {"goal": [1.0, 0.0]}}), registry=REGISTRY)
    node = next(n for n in mission.nodes() if n.type == "plan_path")
    assert node.params["planner"] is None
    spec, params = node.plugin_defaults["planner"]
    assert spec.name == "astar" and params == {p.name: p.default for p in spec.params}
    _, by_path = build_tree(mission, REGISTRY)
    assert by_path["Run/Go/plan_path"].plugin_defaults == node.plugin_defaults


def test_the_one_planner_a_mission_declares_is_every_planning_nodes(tmp_path):
    plugins = {"coarse": {"use": "astar", "cost_form": "none"}}
    mission = load_mission(_mission(tmp_path, plugins, {"plan_path": {"goal": [1.0, 0.0]}}), registry=REGISTRY)
    node = next(n for n in mission.nodes() if n.type == "plan_path")
    assert node.params["planner"] == "coarse" and node.plugin_defaults == {}


def test_the_builtin_detectors_family_and_backend_come_from_the_node(tmp_path):
    mission = load_mission(_mission(tmp_path, None, {"track_crates": {"backend": "opencv", "family": "tag25h9"}}),
                           registry=REGISTRY)
    node = next(n for n in mission.nodes() if n.type == "track_crates")
    spec, params = node.plugin_defaults["detector"]
    assert spec.name == "apriltag" and params == {"family": "tag25h9", "backend": "opencv"}


@pytest.mark.parametrize("plugins, node, message", [
    (None, {"plan_path": {"goal": [1.0, 0.0], "planner": "mine"}},
     "Run/Go/plan_path.planner: no plugin instance 'mine' under plugins:; no planner plugin is declared"),
    ({"fused": {"use": "gyrodometry"}}, {"plan_path": {"goal": [1.0, 0.0], "planner": "fused"}},
     "Run/Go/plan_path.planner: plugin 'fused' (gyrodometry) is of kind odometry; 'plan_path' needs a planner "
     "plugin"),
    ({"a": {"use": "astar"}, "b": {"use": "astar"}}, {"follow_plan": {}},
     "Run/Go/follow_plan: 'follow_plan' needs planner: NAME: the mission declares 2 planner plugins (a, b)"),
    ({"ff": {"use": "frontiers"}}, {"find_frontier": {"frontier_finder": "fff"}},
     "Run/Go/find_frontier.frontier_finder: no plugin instance 'fff' under plugins: (did you mean 'ff'?)"),
    ({"det": {"use": "apriltag"}}, {"track_crates": {"detector": "det", "backend": "opencv"}},
     "Run/Go/track_crates.backend: 'backend' configures the built-in tag_detector (apriltag); this node uses the "
     "plugin 'det': give it its parameters under plugins.det"),
    ({"mine": {"use": "straight_lin"}}, {"plan_path": {"goal": [1.0, 0.0], "planner": "mine"}},
     "plugins.mine: unknown plugin 'straight_lin'"),
])
def test_validate_refuses_a_plugin_that_is_not_there_or_of_another_kind(tmp_path, plugins, node, message):
    path = _mission(tmp_path, plugins, node)
    with pytest.raises(MissionError) as caught:
        load_mission(path, registry=REGISTRY)
    hits = [p for p in caught.value.problems if message in p]
    assert hits, caught.value.problems
    # file:line:col of the value (or key) at fault
    where = hits[0].split(": ", 1)[0]
    file, line, col = where.rsplit(":", 2)
    assert file == str(path) and int(line) > 0 and int(col) > 0


def test_the_cli_validate_reports_it_with_file_line_col(tmp_path):
    import subprocess
    import sys
    path = _mission(tmp_path, {"fused": {"use": "gyrodometry"}},
                    {"plan_path": {"goal": [1.0, 0.0], "planner": "fused"}})
    done = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "validate", str(path)],
                          capture_output=True, text=True)
    assert done.returncode == 2
    text = path.read_text().splitlines()
    line = next(i for i, t in enumerate(text, 1) if "planner: fused" in t)
    col = text[line - 1].index("fused") + 1
    assert f"{path}:{line}:{col}: Run/Go/plan_path.planner: plugin 'fused'" in done.stderr


# --- a student's planner, from docs/missions.md: installed, chosen with use:, driven ---------------

def test_a_students_planner_plugs_in_with_use_and_its_path_is_driven(tmp_path, monkeypatch):
    import tomllib

    from botlab.behaviors.runner import run_mission

    example = doc_blocks("missions.md", HEADING)
    (entry, target), = tomllib.loads(example["toml"])["project"]["entry-points"]["botlab.plugins"].items()
    module, function = target.split(":")
    assert function == "register"
    site = tmp_path / "site"
    install_package(site, "studentplanner", module, example["python"], {entry: target})
    monkeypatch.syspath_prepend(str(site))
    registry = Registry()
    registry.load_entry_points()
    spec = registry.plugins["straight_line"]
    assert spec.kind == protocols.PLANNER and registry.sources["plugin:straight_line"] == f"{entry} ({target})"

    made = []                                    # the instances the run builds, to look at after

    def keep(**params):
        made.append(spec.factory(**params))
        return made[-1]

    registry.plugins["straight_line"] = dataclasses.replace(spec, factory=keep)
    mission_file = tmp_path / "straight_there.yaml"
    mission_file.write_text(example["yaml"])
    mission = load_mission(mission_file, registry=registry)
    assert {n.type: n.params.get("planner") for n in mission.nodes() if n.type in ("plan_path", "follow_plan")} \
        == {"plan_path": "mine", "follow_plan": "mine"}
    summary = run_mission(mission, tmp_path / "run", registry=registry)
    assert summary["status"] == "SUCCESS", summary.get("reason")
    (planner,) = made
    assert isinstance(planner, protocols.PathPlanner) and planner.step == 0.01
    assert planner.calls >= 2                    # plan_path's plan and follow_plan's re-plans
    path = summary["keys"]["/path"]              # the straight line: start and goal only, [x, y, theta]
    goal = (1.0, 0.35)
    assert len(path) == 2 and math.hypot(path[-1][0] - goal[0], path[-1][1] - goal[1]) < 1e-4
    assert path[0][2] == path[1][2] == pytest.approx(math.atan2(goal[1] - path[0][1], goal[0] - path[0][0]), abs=1e-4)
    x, y, _ = summary["true_pose"]
    assert math.hypot(x - goal[0], y - goal[1]) < 0.1          # and the robot drove it
    # with the built-in A* instead, the same mission's path bends on the grid
    mission_file.write_text(example["yaml"].replace("planner: mine", "planner: astar1").replace(
        "mine: {use: straight_line, step: 0.01}", "astar1: {use: astar}"))
    summary = run_mission(load_mission(mission_file, registry=registry), tmp_path / "astar", registry=registry)
    assert summary["status"] == "SUCCESS" and len(summary["keys"]["/path"]) > 2


# --- the frontier finder and the tag detector a mission names are the ones the nodes call ----------

class _NoFrontiers:
    """A frontier finder that finds none (and counts its calls)."""

    def __init__(self):
        self.calls = 0

    def find(self, cells, origin, resolution, *, min_length):
        self.calls += 1
        return []


class _Blind:
    """A tag detector that sees no tag (and counts the images it was given)."""

    def __init__(self):
        self.images = 0

    def detect(self, image):
        self.images += 1
        return []


def _registry_with(spec_factory, name: str, kind: str):
    """A registry of botlab's own plugins and nodes plus `name`, whose instances are kept in the
    returned list."""
    from botlab.behaviors.specs import PluginSpec
    registry = Registry()
    registry.load_entry_points()
    made = []

    def factory():
        made.append(spec_factory())
        return made[-1]

    registry.add_plugin(PluginSpec(name, kind, factory, doc="a test double"))
    return registry, made


def test_find_frontier_calls_the_missions_frontier_finder(tmp_path):
    from botlab.behaviors.runner import run_mission
    registry, made = _registry_with(_NoFrontiers, "no_frontiers", protocols.FRONTIER_FINDER)
    path = _mission(tmp_path, {"none": {"use": "no_frontiers"}},
                    {"sequence": {"memory": True, "children": [{"wait": {"duration": 0.5}}, {"find_frontier": {}}]}})
    summary = run_mission(load_mission(path, registry=registry), tmp_path / "run", registry=registry)
    assert summary["status"] == "FAILURE"
    assert summary["failed_leaf"]["message"].startswith("no reachable frontier left (0 frontiers")
    assert len(made) == 1 and made[0].calls == 1
    # the built-in one finds the frontiers of the map the robot sees
    path = _mission(tmp_path, None,
                    {"sequence": {"memory": True, "children": [{"wait": {"duration": 0.5}}, {"find_frontier": {}}]}})
    summary = run_mission(load_mission(path, registry=registry), tmp_path / "builtin", registry=registry)
    assert summary["status"] == "SUCCESS"
    assert any(e["kind"] == "frontier_chosen" for e in summary["events"])


def test_track_crates_calls_the_missions_tag_detector(tmp_path):
    import yaml as _yaml
    from botlab.behaviors.runner import run_mission
    registry, made = _registry_with(_Blind, "blind", protocols.TAG_DETECTOR)
    doc = {"mission": "blind", "robot": {"backend": "sim", "world": "crates:seed=1,crates=1", "seed": 1,
                                          "camera_rate": 5.0},
           "plugins": {"eyes": {"use": "blind"}},
           "tree": {"parallel": {"name": "Run", "policy": "success_on_one", "children": [
               {"track_crates": {"detector": "eyes"}}, {"wait": {"duration": 1.0}}]}}}
    path = tmp_path / "blind.yaml"
    path.write_text(_yaml.safe_dump(doc, sort_keys=False))
    summary = run_mission(load_mission(path, registry=registry), tmp_path / "run", registry=registry)
    assert summary["status"] == "SUCCESS"
    assert len(made) == 1 and made[0].images >= 4          # 5 frames a second for 1 s

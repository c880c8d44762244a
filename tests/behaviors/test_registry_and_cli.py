"""The registry (entry points, duplicates), the schema, and the mission commands of the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import jsonschema
import pytest
import yaml

from botlab.behaviors.builtin import register
from botlab.behaviors.registry import NodeSpec, Registry, RegistryError
from botlab.behaviors.schema import mission_schema

ROOT = Path(__file__).resolve().parents[2]


def botlab(*args, env=None, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", *args], capture_output=True, text=True, env=env,
                          cwd=cwd)


def test_registering_a_name_twice_is_refused():
    registry = Registry()
    register(registry)
    with pytest.raises(RegistryError, match="node type 'wait' is registered twice"):
        registry.add_node(NodeSpec("wait", "leaf", object))


def test_a_users_package_adds_a_node_through_the_entry_point_group(tmp_path):
    """A real installed distribution (dist-info with entry_points.txt) on the path."""
    pkg = tmp_path / "site"
    (pkg / "mynodes").mkdir(parents=True)
    (pkg / "mynodes" / "__init__.py").write_text(textwrap.dedent('''
        from py_trees.common import Status
        from botlab.behaviors.nodes.base import Leaf
        from botlab.behaviors.registry import NodeSpec, Param

        class Beep(Leaf):
            def update(self):
                self.ctx.log.append({"beep": self.params["times"]})
                return Status.SUCCESS

        def register(registry):
            registry.add_node(NodeSpec("beep", "leaf", Beep, (Param("times", "int", 1, "", "how often"),),
                                       doc="Beep (a user's node)."))
        '''))
    dist = pkg / "mynodes-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mynodes\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[botlab.plugins]\nmynodes = mynodes:register\n")
    env = {**__import__("os").environ, "PYTHONPATH": f"{pkg}:{ROOT}"}
    listing = botlab("nodes", "--json", env=env)
    assert listing.returncode == 0, listing.stderr
    assert json.loads(listing.stdout)["nodes"]["beep"]["doc"] == "Beep (a user's node)."
    (tmp_path / "m.yaml").write_text("mission: beeps\nrobot: {world: empty}\ntree: {beep: {times: 3}}\n")
    run = botlab("run", str(tmp_path / "m.yaml"), "--out", str(tmp_path / "run"), "--json", env=env)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["log"] == [{"beep": 3}]


def test_the_json_schema_accepts_the_shipped_missions_and_rejects_a_typo():
    schema = mission_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    for path in sorted((ROOT / "missions").glob("*.yaml")):
        jsonschema.validate(yaml.safe_load(path.read_text()), schema)
    bad = yaml.safe_load((ROOT / "missions" / "square.yaml").read_text())
    bad["tree"]["parallel"]["children"][2]["sequence"]["children"][1]["drive_square"]["sidee"] = 1
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_botlab_nodes_lists_every_node_with_parameters():
    result = botlab("nodes")
    assert result.returncode == 0
    for name in ("sequence", "selector", "parallel", "retry", "repeat", "timeout", "inverter", "force_success",
                 "one_shot", "guard", "rate_limit", "drive_to", "follow_path", "turn", "wait", "stop",
                 "drive_square", "at_pose", "set_blackboard", "log", "odometry"):
        assert f"  {name}: " in result.stdout, name
    assert "max_speed (float, m/s, default 0.3" in result.stdout
    assert "gyrodometry (odometry)" in result.stdout


def test_botlab_tree_shows_the_tree_and_writes_dot(tmp_path):
    result = botlab("tree", "missions/square.yaml")
    assert result.returncode == 0 and "Square" in result.stdout and "drive_square" in result.stdout
    result = botlab("tree", "missions/square.yaml", "-o", str(tmp_path / "t.dot"))
    assert result.returncode == 0 and "digraph" in (tmp_path / "t.dot").read_text()


def test_botlab_run_square_reports_both_odometries(tmp_path):
    result = botlab("run", "missions/square.yaml", "--out", str(tmp_path), "--set", "loops=1", "--json")
    assert result.returncode == 0, result.stderr
    s = json.loads(result.stdout)
    assert s["status"] == "SUCCESS" and s["overrides"] == {"loops": 1}
    assert s["poses"]["gyrodometry"]["error"] < s["poses"]["encoders"]["error"]


def test_a_broken_mission_fails_under_pytest_with_a_clear_message(tmp_path):
    text = (ROOT / "missions" / "square.yaml").read_text().replace("final_pose_error: 0.1", "final_pose_error: 0.0001")
    (tmp_path / "square_broken.yaml").write_text(text)
    result = subprocess.run([sys.executable, "-m", "pytest", str(tmp_path), "-q", "-p", "no:cacheprovider",
                             "--basetemp", str(tmp_path / "tmp"), "--rootdir", str(tmp_path)],
                            capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 1, result.stdout
    assert "mission square" in result.stdout and "1 expectation(s) broken" in result.stdout
    assert "final_pose_error: expected at most 0.0001 m, got" in result.stdout
    assert "last ticks of the trace:" in result.stdout and "picture:" in result.stdout


def test_botlab_calibrate_recovers_the_simulated_motors_within_5_percent(tmp_path):
    result = botlab("calibrate", "--json", "--out", str(tmp_path / "cal.json"))
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)
    assert payload["comparison"]["max_rel_error"] < 0.05
    assert json.loads((tmp_path / "cal.json").read_text())["ok"]


def test_botlab_worlds_lists_each_built_in_world_with_the_places_a_mission_may_name():
    import json
    import subprocess
    import sys
    r = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "worlds", "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    worlds = {w["name"]: w for w in json.loads(r.stdout)["worlds"]}
    assert {"drive_maze", "maze_small", "empty"} <= set(worlds)
    assert {"home", "start", "cp1", "cp4"} <= set(worlds["drive_maze"]["places"])
    assert "stack" in next(w for n, w in worlds.items() if n.startswith("crates:"))["places"]

"""The runner: robot time, per-run blackboards, trace and summary, time-aware decorators, Ctrl-C."""

from __future__ import annotations

import json
import textwrap

import pytest

from botlab.behaviors.mission import load_mission
from botlab.behaviors.registry import NodeSpec, Registry
from botlab.behaviors.builtin import register as register_builtin
from botlab.behaviors.nodes.base import Leaf
from botlab.behaviors.runner import read_trace, run_mission


def mission(tmp_path, text, name="m.yaml", registry=None):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return load_mission(path, registry=registry)


def test_timeout_and_wait_run_on_sim_time_not_wall_time(tmp_path):
    m = mission(tmp_path, """\
        mission: slow
        robot: {world: empty, seed: 1}
        tree:
          timeout:
            duration: 30.0
            child:
              wait: {duration: 60.0}
        """)
    summary = run_mission(m, tmp_path / "run", view=False)
    assert summary["status"] == "FAILURE"
    assert summary["sim_time_s"] == pytest.approx(30.0, abs=0.05)
    assert summary["wall_time_s"] < 10.0            # 30 s of robot time, far less of wall time
    assert summary["reason"].startswith("timeout: timed out after 30.0")


class Counter(Leaf):
    """A test node: counts its updates on the blackboard, always RUNNING."""

    def update(self):
        from py_trees.common import Status
        self.ctx.blackboard.set("/count", self.ctx.blackboard.get("/count", 0) + 1)
        return Status.RUNNING


def test_rate_limit_ticks_its_child_at_most_once_per_period(tmp_path):
    registry = Registry()
    register_builtin(registry)
    registry.add_node(NodeSpec("counter", "leaf", Counter, writes={"count": "/count"}))
    m = mission(tmp_path, """\
        mission: rate
        robot: {world: empty, seed: 1}
        record: {keys: [/count]}
        tree:
          timeout:
            duration: 2.0
            child:
              rate_limit:
                period: 0.5
                child:
                  counter: {}
        """, registry=registry)
    summary = run_mission(m, tmp_path / "run", view=False, registry=registry)
    assert summary["status"] == "FAILURE" and summary["ticks"] >= 100
    assert summary["keys"]["/count"] in (4, 5)          # 2 s at one tick per 0.5 s


def test_the_blackboard_does_not_leak_between_runs(tmp_path):
    writer = mission(tmp_path, """\
        mission: writer
        robot: {world: empty}
        tree: {set_blackboard: {key: /secret, value: 42}}
        """, "w.yaml")
    reader = mission(tmp_path, """\
        mission: reader
        robot: {world: empty}
        tree:
          sequence:
            memory: true
            children:
              - inverter: {child: {check_blackboard: {key: /secret, op: exists}}}
              - set_blackboard: {key: /secret, value: 1}
        """, "r.yaml")
    assert run_mission(writer, tmp_path / "a", view=False)["status"] == "SUCCESS"
    assert run_mission(reader, tmp_path / "b", view=False)["status"] == "SUCCESS"


def test_summary_and_trace_record_the_run(tmp_path):
    m = load_mission("missions/square.yaml", overrides={"loops": 1})
    summary = run_mission(m, tmp_path / "sq", view=False)
    assert summary["status"] == "SUCCESS" and summary["overrides"] == {"loops": 1}
    for key in ("sim_time_s", "wall_time_s", "final_pose", "true_pose", "pose_error_m", "node_time_s", "poses",
                "collisions", "picture", "trace"):
        assert key in summary, key
    assert set(summary["poses"]) == {"gyrodometry", "encoders", "firmware"}
    assert summary["node_time_s"]["Square/Drive/drive_square"] > 0
    on_disk = json.loads((tmp_path / "sq" / "summary.json").read_text())
    assert on_disk["status"] == "SUCCESS" and on_disk["expectations"]["passed"]
    ticks = read_trace(tmp_path / "sq" / "trace.jsonl")
    assert len(ticks) == summary["ticks"]
    assert ticks[-1]["status"]["Square"] == "S" and ticks[10]["status"]["Square/Drive/LearnGyroBias"] == "R"
    assert any("/pose" in t.get("bb", {}) for t in ticks)
    assert (tmp_path / "sq" / "topdown.png").stat().st_size > 1000


def test_square_gyrodometry_beats_encoders_by_more_than_half():
    """Issue 3: with the sim's default noise and slip, gyrodometry error < half the encoder-only error."""
    import tempfile
    from pathlib import Path
    m = load_mission("missions/square.yaml")
    with tempfile.TemporaryDirectory() as tmp:
        s = run_mission(m, Path(tmp), view=False)
    gyro, enc = s["poses"]["gyrodometry"]["error"], s["poses"]["encoders"]["error"]
    print(f"\nsquare x4: gyrodometry {gyro:.4f} m, encoders only {enc:.4f} m")
    assert gyro < 0.5 * enc


class Interrupter(Leaf):
    """A test node: drives forward, then Ctrl-C arrives at its 20th tick."""

    def initialise(self):
        self.count = 0

    def update(self):
        self.count += 1
        self.robot.drive(0.3, 0.0)
        if self.count == 20:
            raise KeyboardInterrupt
        from py_trees.common import Status
        return Status.RUNNING


def test_ctrl_c_stops_the_robot_and_still_writes_the_summary(tmp_path):
    registry = Registry()
    register_builtin(registry)
    registry.add_node(NodeSpec("interrupter", "leaf", Interrupter))
    m = mission(tmp_path, "mission: int\nrobot: {world: empty}\ntree: {interrupter: {}}\n", registry=registry)
    with pytest.raises(KeyboardInterrupt):
        run_mission(m, tmp_path / "run", view=False, registry=registry)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "INTERRUPTED" and summary["ticks"] == 19


def test_an_unknown_place_is_refused_before_anything_moves(tmp_path):
    from botlab.behaviors.mission import MissionError
    from botlab.behaviors.runner import RunError
    with pytest.raises(MissionError, match="no place 'kitchen' in the world empty"):    # at validate
        mission(tmp_path, "mission: p\nrobot: {world: empty}\ntree: {drive_to: {goal: kitchen}}\n")
    m = mission(tmp_path, "mission: p\nrobot: {world: maze_small}\ntree: {drive_to: {goal: far_corner}}\n")
    with pytest.raises(RunError, match="drive_to: unknown place 'far_corner'; places: home, start"):
        run_mission(m, tmp_path / "run", view=False, robot_options={"world": "empty"})   # another world at run time


def test_a_failed_runs_headline_is_the_leaf_that_failed_and_why_not_the_decorator_that_gave_up(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("""\
mission: gives_up
robot: {world: empty, seed: 1}
tree:
  retry:
    name: Again
    attempts: 2
    child:
      sequence:
        name: Try
        memory: true
        children:
          - set_blackboard: {key: /door, value: shut}
          - wait: {duration: 0.1}
          - check_blackboard: {key: /door, op: "==", value: open}
""")
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    s = run_mission(load_mission(path), tmp_path / "run", view=False)
    assert s["status"] == "FAILURE"
    assert s["reason"].startswith("Again/Try/check_blackboard: /door = 'shut' == 'open': False (t=0.2")
    assert "then Again: final failure" in s["reason"]
    assert s["failed_leaf"]["path"] == "Again/Try/check_blackboard"


def test_a_run_into_a_folder_of_an_earlier_run_starts_fresh_and_keeps_the_earlier_one_aside(tmp_path):
    import pytest

    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import RunError, run_mission
    path = tmp_path / "m.yaml"
    path.write_text("mission: fresh\nrobot: {world: empty, seed: 1}\ntree: {wait: {duration: 0.1}}\n")
    out = tmp_path / "run"
    run_mission(load_mission(path), out, view=False)
    (out / "topdown.png").write_bytes(b"an earlier run's picture")
    (out / "trajectory.csv").write_text("stale\n")
    s = run_mission(load_mission(path), out, view=False)
    assert s["previous_run"] == str(tmp_path / "run.previous")
    assert (out / "trajectory.csv").read_text() != "stale\n"
    assert (out / "topdown.png").read_bytes() != b"an earlier run's picture"
    assert (tmp_path / "run.previous" / "trajectory.csv").read_text() == "stale\n"
    s = run_mission(load_mission(path), out, view=False, overwrite=True)
    assert "previous_run" not in s and (tmp_path / "run.previous" / "trajectory.csv").read_text() == "stale\n"
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("do not lose")
    with pytest.raises(RunError, match="not a botlab run"):
        run_mission(load_mission(path), tmp_path / "mine", view=False)
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "do not lose"


def test_a_run_repeats_its_trace_byte_for_byte_whatever_the_string_hash_seed(tmp_path):
    """`botlab run` twice, in processes with different PYTHONHASHSEED: the same trace.jsonl (its
    blackboard keys came in a set's order, which follows the hash seed)."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[2]
    traces = []
    for seed in ("3", "4"):
        out = tmp_path / f"run{seed}"
        done = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "run", str(root / "missions" / "square.yaml"),
                               "--out", str(out)], capture_output=True, text=True, timeout=300,
                              env={**os.environ, "PYTHONHASHSEED": seed})
        assert done.returncode == 0, done.stderr
        traces.append((out / "trace.jsonl").read_bytes())
    assert traces[0] == traces[1]

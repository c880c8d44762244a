"""Mission files: every problem reported before anything moves, with positions and suggestions."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from behaviors.mission import MissionError, build_tree, load_mission

GOOD = """\
mission: demo
robot: {backend: sim, world: empty, seed: 2}
parameters:
  side: {default: 0.5, unit: m, doc: "side"}
  laps: 1
plugins:
  fused: {use: gyrodometry}
subtrees:
  square:
    drive_square: {side: $side, loops: $laps}
tree:
  parallel:
    name: Run
    policy: success_on_one
    children:
      - odometry: {plugin: fused}
      - sequence:
          name: Task
          memory: true
          children:
            - subtree: {ref: square}
            - timeout:
                duration: 5.0
                child:
                  wait: {duration: 1.0}
            - set_blackboard: {key: /done, value: true}
            - check_blackboard: {key: /done, value: true}
expect: {status: SUCCESS, within: 60}
"""


def write(tmp_path, text, name="m.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def problems_of(tmp_path, text):
    with pytest.raises(MissionError) as info:
        load_mission(write(tmp_path, text))
    return info.value.problems


def test_a_good_mission_loads_with_parameters_subtrees_and_plugins(tmp_path):
    m = load_mission(write(tmp_path, GOOD))
    assert m.name == "demo" and m.robot == {"backend": "sim", "world": "empty", "seed": 2}
    types = [n.type for n in m.nodes()]
    assert types == ["parallel", "odometry", "sequence", "drive_square", "timeout", "wait", "set_blackboard",
                     "check_blackboard"]
    square = next(n for n in m.nodes() if n.type == "drive_square")
    assert square.params["side"] == 0.5 and square.params["loops"] == 1 and square.path == "Run/Task/drive_square"
    root, by_path = build_tree(m)
    assert root.name == "Run" and len(by_path) == 8


def test_set_overrides_parameters_and_robot_options_and_is_recorded(tmp_path):
    m = load_mission(write(tmp_path, GOOD), overrides={"side": 2, "robot.seed": 9})
    assert next(n for n in m.nodes() if n.type == "drive_square").params["side"] == 2.0
    assert m.robot["seed"] == 9
    assert m.overrides == {"side": 2.0, "robot.seed": 9}


def test_an_unknown_set_key_is_an_error_with_a_suggestion(tmp_path):
    with pytest.raises(MissionError, match=r"--set sid: no mission parameter or robot option 'sid' \(did you mean 'side'\?\)"):
        load_mission(write(tmp_path, GOOD), overrides={"sid": 1.0})


def test_three_mistakes_are_all_reported_with_positions_and_suggestions(tmp_path):
    bad = (GOOD.replace("set_blackboard:", "set_blackbord:")
               .replace("wait: {duration: 1.0}", "wait: {duraton: 1.0}")
               .replace("          name: Task\n          memory: true\n", "          name: Task\n"))
    problems = problems_of(tmp_path, bad)
    f = tmp_path / "m.yaml"
    assert len(problems) == 3, problems
    assert f"{f}:24:26: Run/Task/timeout/wait: unknown parameter 'duraton' (did you mean 'duration'?)" in problems
    assert f"{f}:25:15: Run/Task/set_blackbord: unknown node type 'set_blackbord' (did you mean 'set_blackboard'?)" in problems
    assert any(p.startswith(f"{f}:18:") and "Run/Task: missing required parameter 'memory'" in p for p in problems)


def test_types_ranges_choices_and_references_are_checked(tmp_path):
    bad = (GOOD.replace("policy: success_on_one", "policy: sucess_on_one")
               .replace("duration: 5.0", "duration: -1")
               .replace("{side: $side, loops: $laps}", "{side: $sied, loops: 1.5}"))
    problems = problems_of(tmp_path, bad)
    text = "\n".join(problems)
    assert "Run.policy: must be one of success_on_all, success_on_one, success_on_selected, got 'sucess_on_one' (did you mean 'success_on_one'?)" in text
    assert "timeout.duration: must be >= 0 s, got -1" in text
    assert "drive_square.side: no mission parameter 'sied' (did you mean 'side'?)" in text
    assert "drive_square.loops: expected an integer, got the number 1.5" in text


def test_blackboard_keys_read_but_never_written_are_errors(tmp_path):
    bad = GOOD.replace("check_blackboard: {key: /done", "check_blackboard: {key: /don")
    problems = problems_of(tmp_path, bad)
    assert len(problems) == 1 and "reads blackboard key /don that nothing writes (did you mean '/done'?)" in problems[0]
    bad = GOOD.replace("drive_square: {side: $side, loops: $laps}",
                       "drive_square: {side: $side, loops: $laps, remap: {pose: /slam_pose}}")
    assert "reads blackboard key /slam_pose that nothing writes" in problems_of(tmp_path, bad)[0]


def test_child_counts_plugins_and_unknown_top_keys(tmp_path):
    bad = (GOOD.replace("use: gyrodometry", "use: gyrodometri")
               .replace("expect:", "expekt:"))
    text = "\n".join(problems_of(tmp_path, bad))
    assert "plugins.fused: unknown plugin 'gyrodometri' (did you mean 'gyrodometry'?)" in text
    assert "unknown key 'expekt' (did you mean 'expect'?)" in text
    bad = GOOD.replace("                child:\n                  wait: {duration: 1.0}\n", "")
    assert "'timeout' needs exactly one child" in "\n".join(problems_of(tmp_path, bad))


def test_includes_bring_subtrees_and_parameters_from_other_files(tmp_path):
    write(tmp_path, """\
        parameters:
          pause: {default: 0.5, unit: s}
        subtrees:
          rest:
            wait: {duration: $pause}
        """, name="common.yaml")
    m = load_mission(write(tmp_path, """\
        mission: with_include
        include: [common.yaml]
        tree:
          sequence:
            memory: true
            children:
              - subtree: {ref: rest}
              - subtree: {ref: rest}
        """))
    waits = [n for n in m.nodes() if n.type == "wait"]
    assert [w.params["duration"] for w in waits] == [0.5, 0.5]
    assert [w.path for w in waits] == ["sequence/wait[0]", "sequence/wait[1]"]
    with pytest.raises(MissionError, match="no subtree 'rst' \\(did you mean 'rest'\\?\\)"):
        load_mission(write(tmp_path, "mission: x\ninclude: [common.yaml]\ntree: {subtree: {ref: rst}}\n", "y.yaml"))


def test_a_missing_file_and_broken_yaml_are_one_line(tmp_path):
    with pytest.raises(MissionError) as info:
        load_mission(tmp_path / "none.yaml")
    assert info.value.problems == [f"{tmp_path / 'none.yaml'}: no such file"]
    problems = problems_of(tmp_path, "mission: x\ntree: {sequence: [\n")
    assert len(problems) == 1 and "not valid YAML" in problems[0]


def test_botlab_validate_prints_every_problem_and_exits_1(tmp_path):
    bad = (GOOD.replace("set_blackboard:", "set_blackbord:")
               .replace("wait: {duration: 1.0}", "wait: {duraton: 1.0}")
               .replace("          name: Task\n          memory: true\n", "          name: Task\n"))
    path = write(tmp_path, bad)
    result = subprocess.run([sys.executable, "-m", "behaviors.cli", "validate", str(path)],
                            capture_output=True, text=True)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 3 and all(line.startswith(f"{path}:") for line in lines)
    assert "did you mean 'duration'" in result.stderr and "did you mean 'set_blackboard'" in result.stderr
    assert "missing required parameter 'memory'" in result.stderr
    ok = subprocess.run([sys.executable, "-m", "behaviors.cli", "validate", "missions/square.yaml",
                         "missions/speed_run.yaml"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr

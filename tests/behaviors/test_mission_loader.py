"""Mission files: every problem reported before anything moves, with positions and suggestions."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap

import pytest

from botlab.behaviors.mission import MissionError, build_tree, load_mission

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


def test_botlab_validate_prints_every_problem_and_exits_2_as_run_does(tmp_path):
    bad = (GOOD.replace("set_blackboard:", "set_blackbord:")
               .replace("wait: {duration: 1.0}", "wait: {duraton: 1.0}")
               .replace("          name: Task\n          memory: true\n", "          name: Task\n"))
    path = write(tmp_path, bad)
    result = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "validate", str(path)],
                            capture_output=True, text=True)
    assert result.returncode == 2                          # bad input, as `botlab run` of the same file
    run = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "run", str(path), "--out", str(tmp_path / "r")],
                         capture_output=True, text=True)
    assert run.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 3 and all(line.startswith(f"{path}:") for line in lines)
    assert "did you mean 'duration'" in result.stderr and "did you mean 'set_blackboard'" in result.stderr
    assert "missing required parameter 'memory'" in result.stderr
    ok = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "validate", "missions/square.yaml",
                         "missions/speed_run.yaml"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr


# --- clearances: the robot's by default, a warning when one leaves no room ---------------------------
PLANNING = """\
mission: planning
robot: {backend: sim, world: maze_small, seed: 1ROBOT}
parameters:
  radius: {default: 0.2, unit: m}
plugins:
  slam: {use: mcl_slam, particles: 100}
tree:
  parallel:
    policy: success_on_one
    children:
      - slam: {plugin: slam}
      - sequence:
          memory: true
          children:
            - find_frontier: {}
            - plan_path: {PLAN}
            - follow_plan: {robot_radius: $radius}
"""


def planning_mission(tmp_path, plan="", robot=""):
    return write(tmp_path, PLANNING.replace("PLAN", plan).replace("ROBOT", robot))


def test_clearances_left_out_are_the_robots_radius_plus_its_clearance_margin(tmp_path):
    from botlab.hal.profiles import MBOT_CLASSIC
    clearance = MBOT_CLASSIC.body_radius + MBOT_CLASSIC.clearance_margin
    m = load_mission(planning_mission(tmp_path))
    nodes = {n.type: n for n in m.nodes()}
    assert nodes["plan_path"].params["robot_radius"] == pytest.approx(clearance) == pytest.approx(0.16)
    assert nodes["find_frontier"].params["clearance"] == pytest.approx(clearance)
    assert nodes["follow_plan"].params["robot_radius"] == 0.2                     # given: kept
    assert m.warnings == []
    # A bigger simulated chassis: the defaults follow the robot, the margin stays the profile's.
    big = load_mission(planning_mission(tmp_path, robot=", robot: {body_radius: 0.13}"))
    plan = next(n for n in big.nodes() if n.type == "plan_path")
    assert plan.params["robot_radius"] == pytest.approx(0.13 + MBOT_CLASSIC.clearance_margin)


def test_a_node_built_without_robot_radius_takes_the_connected_robots_clearance(tmp_path):
    from botlab import hal
    from botlab.behaviors.nodes.base import RunContext
    from botlab.hal.profiles import MBOT_CLASSIC
    _, by_path = build_tree(load_mission(planning_mission(tmp_path)))
    plan = next(b for p, b in by_path.items() if p.endswith("plan_path"))
    with hal.connect("sim", world="maze_small", seed=1) as robot:
        plan.setup(context=RunContext(robot=robot, clock=robot.clock))
        assert plan.params["robot_radius"] == pytest.approx(MBOT_CLASSIC.body_radius + MBOT_CLASSIC.clearance_margin)
    with hal.connect("sim", world="maze_small", seed=1, robot={"body_radius": 0.12}) as robot:
        plan.setup(context=RunContext(robot=robot, clock=robot.clock))
        assert plan.params["robot_radius"] == pytest.approx(0.12 + MBOT_CLASSIC.clearance_margin)


def test_a_clearance_below_the_robots_radius_is_a_warning_with_its_position(tmp_path):
    path = planning_mission(tmp_path, plan="robot_radius: 0.05")
    m = load_mission(path, overrides={"radius": 0.1})                  # 0.1: the body touches, too
    assert len(m.warnings) == 2, m.warnings
    plan, follow = m.warnings
    assert plan.startswith(f"{path}:16:41: parallel/sequence/plan_path.robot_radius: warning: 0.05 m is not more "
                           "than the robot's radius, 0.1 m")
    assert "write robot_radius: 0.16 (the radius + the clearance margin 0.06 m)" in plan
    assert follow.startswith(f"{path}:17:43: parallel/sequence/follow_plan.robot_radius: warning: 0.1 m (from "
                             "$radius)") and "give $radius the value 0.16" in follow
    # botlab validate prints them and still exits 0; --json lists them per file.
    done = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "validate", str(path), "--json"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert f"{path}:16:41: parallel/sequence/plan_path.robot_radius: warning: 0.05 m" in done.stderr
    assert f"{path}: ok (6 nodes, 1 warning)" in done.stderr
    assert json.loads(done.stdout)["warnings"][str(path)][0].startswith(f"{path}:16:41:")
    # botlab run says them before anything moves (here the mission then fails at once: no map yet).
    done = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "run", str(path), "--out", str(tmp_path / "run"),
                           "--timeout", "1"], capture_output=True, text=True)
    assert done.stderr.startswith(f"{path}:16:41: parallel/sequence/plan_path.robot_radius: warning: 0.05 m"), done.stderr


HOSTILE = {
    "an empty value": ("mission: x\ntree:\n", "tree"),
    "an alias that contains itself": ("mission: x\ntree: &a [*a]\n", "an alias that contains itself"),
    "an alias bomb": ("mission: x\na: &a [1,1,1,1,1,1,1,1,1]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\n"
                      "c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]\nd: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]\n"
                      "e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]\nf: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]\n"
                      "tree: [*f,*f,*f,*f,*f,*f,*f,*f,*f]\n", "alias bomb"),
    "deep nesting": ("mission: x\ntree: " + "[" * 1500 + "]" * 1500 + "\n", "nested deeper"),
    "a bad tag": ("mission: x\ntree: {wait: {duration: !!int abc}}\n", "cannot read 'abc' as int"),
    "a huge integer": ("mission: x\ntree: {wait: {duration: " + "9" * 5000 + "}}\n", "5000 digits"),
    "a NaN": ("mission: x\ntree: {wait: {duration: .nan}}\n", "finite"),
    "an infinite within": ("mission: x\ntree: {wait: {duration: 1}}\nexpect: {within: .inf}\n", "finite"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_yaml_is_a_located_problem_not_a_traceback(tmp_path, case):
    text, words = HOSTILE[case]
    path = tmp_path / "m.yaml"
    path.write_text(text)
    with pytest.raises(MissionError) as e:
        load_mission(path)
    assert any(words in p for p in e.value.problems), e.value.problems
    assert all(re.match(re.escape(str(path)) + r":\d+:\d+: ", p) for p in e.value.problems), e.value.problems


def test_non_utf8_bytes_and_files_that_are_not_regular_are_located_problems(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_bytes(b"mission: x\ntree: {wait: {duration: 1}}\ndescription: caf\xe9\n")
    with pytest.raises(MissionError, match=r"m.yaml:3:17: byte 0xe9 is not UTF-8"):
        load_mission(path)
    with pytest.raises(MissionError, match="not a regular file"):
        load_mission("/dev/zero")


def test_include_reads_only_below_the_missions_folder_or_a_named_one(tmp_path, monkeypatch):
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "moves.yaml").write_text("subtrees:\n  pause: {wait: {duration: 0.1}}\n")
    (tmp_path / "m").mkdir()
    for target in ("../shared/moves.yaml", "/etc/passwd", "/dev/zero"):
        path = tmp_path / "m" / "m.yaml"
        path.write_text(f"mission: x\ninclude: [{target}]\ntree: {{subtree: {{ref: pause}}}}\n")
        with pytest.raises(MissionError) as e:
            load_mission(path)
        assert any("outside the mission's folder" in p for p in e.value.problems), e.value.problems
        assert not any("nologin" in p or ":0:0:" in p for p in e.value.problems)   # nothing of the file is echoed
    monkeypatch.setenv("BOTLAB_INCLUDE_PATH", str(tmp_path / "shared"))
    path.write_text("mission: x\ninclude: [../shared/moves.yaml]\ntree: {subtree: {ref: pause}}\n")
    assert load_mission(path).tree is not None


def test_a_mission_cannot_switch_the_safety_layer_off(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("mission: x\nrobot: {backend: mbot, watchdog: false}\ntree: {wait: {duration: 1}}\n")
    with pytest.raises(MissionError, match=r"m.yaml:2:\d+: robot.watchdog: .*--no-watchdog"):
        load_mission(path)
    path.write_text("mission: x\ntree: {wait: {duration: 1}}\n")
    with pytest.raises(MissionError, match="--set robot.watchdog"):
        load_mission(path, overrides={"robot.watchdog": False})
    bad = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "run", str(path), "--timeout", "nan",
                          "--out", str(tmp_path / "r")], capture_output=True, text=True)
    assert bad.returncode == 2 and "--timeout: must be a finite number, got nan" in bad.stderr and "Traceback" not in bad.stderr


def test_a_place_the_world_does_not_have_is_a_located_problem_with_the_worlds_places(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("mission: x\nrobot: {world: maze_small}\ntree:\n  drive_to: {goal: kitchen}\n")
    with pytest.raises(MissionError, match=r"m.yaml:4:\d+: drive_to.goal: no place 'kitchen' in the world "
                                           r"maze_small; its places: far_corner, home, start"):
        load_mission(path)
    path.write_text("mission: x\nrobot: {world: maze_small}\ntree:\n  drive_to: {goal: far_cornr}\n")
    with pytest.raises(MissionError, match="did you mean 'far_corner'"):
        load_mission(path)
    path.write_text("mission: x\nrobot: {world: maze_small}\ntree:\n  drive_to: {goal: stack}\n")
    assert load_mission(path, overrides={"robot.world": "crates:seed=1"}).robot["world"] == "crates:seed=1"


def test_record_keys_are_checked_and_located(tmp_path):
    # found by the long fuzz run: `poses: {fused: /pose, firmware}` (a key without value) passed as
    # key None, and a recorded key nothing writes was reported without file:line:col
    path = write(tmp_path, """\
        mission: m
        robot: {backend: sim, world: empty}
        tree:
          drive_to: {goal: [0.3, 0.0]}
        record:
          poses: {fused: /pose, firmware, wheels: /pose_wheels}
          keys: [/pose, 3]
        """)
    with pytest.raises(MissionError) as err:
        load_mission(path)
    assert [p.replace(str(path), "M") for p in err.value.problems] == [
        "M:6:25: record.poses.firmware: expected a blackboard key such as /pose, got nothing",
        "M:7:17: record.keys[1]: expected a blackboard key such as /crates, got the number 3",
        "M:6:43: record.poses.wheels: blackboard key /pose_wheels is never written"]
    for bad, message in (("record: {poses: [/pose]}", "M:5:17: record.poses: expected a mapping of label: /key"),
                         ("record: {keys: /pose}", "M:5:16: record.keys: expected a list of blackboard keys")):
        path.write_text(path.read_text().split("record:")[0] + bad + "\n")
        with pytest.raises(MissionError) as err:
            load_mission(path)
        assert err.value.problems[0].replace(str(path), "M").startswith(message)


def test_parameters_that_are_not_a_mapping_are_located(tmp_path):
    # found by the long fuzz run: `parameters:` holding text was reported without file:line:col
    assert problems_of(tmp_path, """\
        mission: m
        robot: {backend: sim, world: empty}
        parameters: .nan  goal_x
        tree:
          drive_to: {goal: [0.3, 0.0]}
        """) == [f"{tmp_path / 'm.yaml'}:3:13: parameters: expected a mapping of name: default"]

"""Scenario tests of the nodes: what a mission writer relies on, with the expected outcome."""

from __future__ import annotations

import math
import textwrap

import pytest

from botlab.behaviors.mission import load_mission
from botlab.behaviors.runner import run_mission


def run(tmp_path, tree: str, world="empty", **kw):
    text = f"mission: t\nrobot: {{world: {world}, seed: 1}}\ntree:\n" + textwrap.indent(textwrap.dedent(tree), "  ")
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "t.yaml"
    path.write_text(text)
    return run_mission(load_mission(path), tmp_path / "run", view=False, **kw)


def test_turn_turns_by_the_angle_on_the_estimate(tmp_path):
    s = run(tmp_path, "turn: {angle: 1.5708}\n")
    assert s["status"] == "SUCCESS"
    assert s["final_pose"][2] == pytest.approx(math.pi / 2, abs=0.03)


def test_follow_path_visits_every_waypoint_and_records_true_errors(tmp_path):
    s = run(tmp_path, "follow_path: {waypoints: [[0.5, 0.0], [0.5, 0.5], home]}\n")
    assert s["status"] == "SUCCESS" and s["waypoints_reached"] == 3
    reached = [e for e in s["events"] if e["kind"] == "waypoint_reached"]
    assert [e["goal"] for e in reached] == [[0.5, 0.0], [0.5, 0.5], [0.0, 0.0]]
    # On the firmware's odometry (no gyro here) slip shows: the estimate reaches each point,
    # the truth is a few centimetres off.
    assert all(math.dist(e["estimate"][:2], e["goal"]) <= 0.02 for e in reached)
    assert all(e["true_error_m"] < 0.15 for e in reached)
    assert s["path_length_m"] == pytest.approx(0.5 + 0.5 + math.hypot(0.5, 0.5), abs=1e-3)


@pytest.mark.parametrize("controller", ["turn_drive", "smooth", "pursuit"])
def test_follow_path_takes_each_controller(tmp_path, controller):
    s = run(tmp_path, f"follow_path: {{waypoints: [[0.6, 0.0], [0.6, 0.6], [0.0, 0.6]], controller: {controller}, "
                      f"max_speed: 0.4}}\n")
    assert s["status"] == "SUCCESS" and s["waypoints_reached"] == 3
    reached = [e for e in s["events"] if e["kind"] == "waypoint_reached"]
    assert all(math.dist(e["estimate"][:2], e["goal"]) <= 0.02 for e in reached)
    assert all(e["estimate_utime"] > 0 for e in reached)     # the estimate's own time, for the emulator


def test_pursuit_passes_its_waypoints_without_stopping(tmp_path):
    times = {}
    for controller in ("turn_drive", "pursuit"):
        s = run(tmp_path / controller, f"follow_path: {{waypoints: [[0.8, 0.0], [0.8, 0.8], [0.0, 0.8]], "
                                       f"controller: {controller}, max_speed: 0.5, max_accel: 1.0}}\n")
        assert s["status"] == "SUCCESS" and s["collisions"] == 0
        reached = [e for e in s["events"] if e["kind"] == "waypoint_reached"]
        times[controller] = reached[-1]["t"] - s["events"][0]["t"]
    assert times["pursuit"] < 0.75 * times["turn_drive"]


def test_drive_to_and_drive_square_take_the_pursuit_controller(tmp_path):
    s = run(tmp_path / "to", "drive_to: {goal: [0.8, 0.3, 1.57], controller: pursuit}\n")
    assert s["status"] == "SUCCESS"
    assert math.dist(s["final_pose"][:2], (0.8, 0.3)) <= 0.02 and abs(s["final_pose"][2] - 1.57) < 0.03
    s = run(tmp_path / "square", "drive_square: {side: 0.5, controller: pursuit, max_speed: 0.4}\n")
    assert s["status"] == "SUCCESS" and s["waypoints_reached"] == 4


def test_at_pose_is_a_condition_on_the_estimate(tmp_path):
    s = run(tmp_path, """\
        sequence:
          memory: true
          children:
            - at_pose: {goal: [0.0, 0.0], tolerance: 0.05}
            - drive_to: {goal: [0.4, 0.0]}
            - inverter: {child: {at_pose: {goal: home, tolerance: 0.05}}}
        """)
    assert s["status"] == "SUCCESS"


def test_retry_runs_a_failing_child_the_given_number_of_times(tmp_path):
    s = run(tmp_path, """\
        sequence:
          memory: true
          children:
            - force_success:
                child:
                  retry:
                    attempts: 3
                    child:
                      sequence:
                        memory: true
                        children:
                          - log: {message: try}
                          - result: {status: failure}
        """)
    assert s["status"] == "SUCCESS"
    assert [e["message"] for e in s["log"]] == ["try", "try", "try"]


def test_one_shot_runs_its_child_once(tmp_path):
    s = run(tmp_path, """\
        repeat:
          times: 3
          child:
            one_shot:
              child: {log: {message: once}}
        """)
    assert s["status"] == "SUCCESS" and [e["message"] for e in s["log"]] == ["once"]


def test_guard_stops_the_task_as_soon_as_its_condition_fails(tmp_path):
    s = run(tmp_path, """\
        parallel:
          policy: success_on_one
          children:
            - sequence:
                memory: true
                children:
                  - wait: {duration: 1.0}
                  - set_blackboard: {key: /abort, value: true}
                  - wait: {duration: 100.0}
            - guard:
                children:
                  - inverter: {child: {check_blackboard: {key: /abort, op: exists}}}
                  - wait: {duration: 100.0}
        """)
    assert s["status"] == "FAILURE"
    assert s["sim_time_s"] == pytest.approx(1.0, abs=0.1)


def test_a_selector_falls_back_to_the_next_child(tmp_path):
    s = run(tmp_path, """\
        selector:
          memory: false
          children:
            - result: {status: failure}
            - log: {message: fallback}
        """)
    assert s["status"] == "SUCCESS" and s["log"][0]["message"] == "fallback"


def test_wait_for_blocks_until_its_condition_holds(tmp_path):
    s = run(tmp_path, """\
        parallel:
          policy: success_on_all
          children:
            - sequence:
                memory: true
                children:
                  - wait: {duration: 2.0}
                  - set_blackboard: {key: /go, value: true}
            - wait_for:
                child: {check_blackboard: {key: /go, op: exists}}
        """)
    assert s["status"] == "SUCCESS" and s["sim_time_s"] == pytest.approx(2.0, abs=0.1)

"""Collisions in a mission run: each one in the summary with its time, place and the leaf that was
running; expectations and the headline that name them; the events' `collisions == 0` criteria."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest

from botlab.behaviors.expect import evaluate
from botlab.behaviors.mission import load_mission
from botlab.behaviors.runner import read_trace, run_mission

ROOM = """\
world: room
wall_thickness: 0.03
start: [0.3, 0.0, 0.0]
walls:
  - polyline: [[0, -0.5], [1.2, -0.5], [1.2, 0.5], [0, 0.5], [0, -0.5]]
"""
WALL_FACE_X = 1.2 - 0.015
#: drive_to a goal behind the wall: on odometry the robot "arrives" while it pushes on the wall.
MISSION = """\
mission: into_the_wall
robot: {{world: {world}, seed: 1}}
tree:
  sequence:
    name: Go
    memory: true
    children:
      - wait: {{duration: 0.5}}
      - timeout:
          duration: 8.0
          child:
            drive_to: {{goal: [2.0, 0.0], max_speed: 0.3}}
expect:
  max_collisions: 0
  checks: ["collisions == 0", "distance_m > 0.5"]
"""
FIRST = "t=3.52 s at (1.09, 0.00): hit a wall during Go/timeout/drive_to"


@pytest.fixture(scope="module")
def into_the_wall(tmp_path_factory):
    folder = tmp_path_factory.mktemp("into_the_wall")
    (folder / "room.yaml").write_text(ROOM)
    path = folder / "into_the_wall.yaml"
    path.write_text(MISSION.format(world=folder / "room.yaml"))
    summary = run_mission(load_mission(path), folder / "run", view=False)
    return path, folder / "run", summary


def test_the_summary_lists_each_collision_with_time_place_what_and_the_leaf_running(into_the_wall):
    _, run, summary = into_the_wall
    assert summary["collisions"] == 1
    [event] = summary["collision_events"]
    assert list(event) == ["t", "x", "y", "hit", "leaf", "until"]
    assert event["t"] == 3.52 and event["hit"] == "wall" and event["until"] is None    # still pressed at the end
    assert event["x"] == pytest.approx(WALL_FACE_X - 0.1, abs=0.01) and event["y"] == pytest.approx(0.0, abs=0.01)
    assert event["leaf"] == "Go/timeout/drive_to"
    # The leaf named was running at the ticks around the collision, as the trace says.
    ticks = {t["t"]: t["status"] for t in read_trace(run / "trace.jsonl")}
    assert ticks[3.5]["Go/timeout/drive_to"] == "R" and ticks[3.52]["Go/timeout/drive_to"] == "R"
    # It pushed on: the wheels turned, the robot did not move (the simulator's stuck rule).
    [stuck] = summary["stuck"]
    assert stuck["t"] == pytest.approx(3.52, abs=0.05) and stuck["moved_m"] < 0.02 < 0.5 < stuck["wheels_m"]
    on_disk = json.loads((run / "summary.json").read_text())
    assert on_disk["collision_events"] == summary["collision_events"]


def test_max_collisions_and_a_collision_check_fail_naming_time_place_and_leaf(into_the_wall):
    _, _, summary = into_the_wall
    assert summary["expectations"] == {"passed": False, "failures": [
        f"max_collisions: expected at most 0, got 1 collision: {FIRST}",
        f"check 'collisions == 0' is false: collisions = 1 (1 collision: {FIRST})",
    ]}


def test_the_run_headline_names_the_first_collision(into_the_wall, tmp_path):
    path, _, _ = into_the_wall
    done = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "run", str(path), "--out", str(tmp_path)],
                          capture_output=True, text=True)
    assert done.returncode == 1
    assert done.stdout.splitlines()[0].endswith(f" - 1 collision: {FIRST}"), done.stdout


def test_the_events_collision_criteria_still_judge_the_count(into_the_wall):
    from botlab.behaviors.compete.rules import load_event
    from botlab.behaviors.compete.scoring import score_run
    _, _, summary = into_the_wall
    for name in ("maze", "speed_run"):
        scored = score_run(load_event(name), summary)
        assert "collisions 1, needs == 0" in scored["failures"]
        assert scored["metrics"]["collisions"] == 1
    clean = dataclasses.replace(summary, collisions=0, collision_events=[])
    assert "collisions 0, needs == 0" not in score_run(load_event("maze"), clean)["failures"]


def event(t, x, y, hit="wall", leaf="Run/Task/drive_to"):
    return {"t": t, "x": x, "y": y, "hit": hit, "leaf": leaf, "until": None}


def test_a_corner_s_collisions_are_told_once_and_long_lists_are_cut():
    corner = [event(1.0, 0.5, -0.0001), event(1.0, 0.5, -0.0001)]           # two edges at once
    more = [event(2.0 + i, 1.0, 1.0, hit="crate 3", leaf=None) for i in range(4)]
    summary = {"collisions": 6, "collision_events": corner + more}
    [failure] = evaluate({"max_collisions": 1}, summary)
    assert failure == ("max_collisions: expected at most 1, got 6 collisions: "
                       "t=1.00 s at (0.50, 0.00): hit a wall during Run/Task/drive_to (x2); "
                       "t=2.00 s at (1.00, 1.00): hit crate 3; t=3.00 s at (1.00, 1.00): hit crate 3; and 2 more")
    assert evaluate({"max_collisions": 6}, summary) == []
    # A check that does not read the collisions is not told about them.
    assert evaluate({"checks": ["collisions <= 6", "len(collision_events) == 1"]}, summary) == [
        "check 'len(collision_events) == 1' is false: len(collision_events) = 6 (6 collisions, the first t=1.00 s at (0.50, 0.00): "
        "hit a wall during Run/Task/drive_to)"]
    assert evaluate({"checks": ["collisions < 1 or collisions > 0"]}, summary) == []
    assert evaluate({"checks": ["sim_time_s < 1"]}, {**summary, "sim_time_s": 2.0}) == [
        "check 'sim_time_s < 1' is false: sim_time_s = 2"]


def test_a_summary_without_events_still_fails_on_the_count():
    """Summaries written before collision_events existed (compete folders, reports) still judge."""
    assert evaluate({"max_collisions": 0}, {"collisions": 2}) == ["max_collisions: expected at most 0, got 2 collisions"]


def test_a_run_whose_tree_succeeded_while_its_robot_was_stuck_is_not_a_success(into_the_wall):
    _, run, summary = into_the_wall
    # drive_to "arrived" on odometry while the robot pushed on the wall: the tree said SUCCESS
    assert summary["status"] == "STUCK"
    assert summary["reason"].startswith("the tree succeeded, but the robot was stuck from t=3.5")
    assert "the robot moved 0.0" in summary["reason"]
    assert json.loads((run / "summary.json").read_text())["status"] == "STUCK"

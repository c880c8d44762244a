"""Exploration and planning nodes: explicit failures with reasons, and mazes nobody tuned for."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from behaviors.mission import load_mission
from behaviors.runner import run_mission


def run(tmp_path, tree: str, world="empty", timeout=None):
    text = ("mission: t\nrobot: {world: " + world + ", seed: 1}\n"
            "plugins:\n  slam: {use: mcl_slam, mode: full, particles: 300, k1: 0.0005, k2: 0.001}\n"
            "tree:\n  parallel:\n    policy: success_on_one\n    children:\n      - slam: {plugin: slam}\n"
            + textwrap.indent(textwrap.dedent(tree), "      "))
    (tmp_path / "t.yaml").write_text(text)
    return run_mission(load_mission(tmp_path / "t.yaml"), tmp_path / "run", view=False, timeout=timeout)


def why(summary):
    from behaviors.runner import read_trace
    out = {}
    for tick in read_trace(summary["trace"]):
        out.update(tick.get("why", {}))
    return out


@pytest.mark.parametrize("goal, reason", [
    ([25.0, 0.0], "goal off the map"),              # the 20 m grid spans -10..10 m
    ([0.9, 0.0], "goal in an obstacle"),            # beyond the empty arena's wall: unknown space
])
def test_plan_path_fails_with_the_planners_reason(tmp_path, goal, reason):
    s = run(tmp_path, f"""\
        - sequence:
            memory: true
            children:
              - wait: {{duration: 0.5}}
              - plan_path: {{goal: {goal}}}
        """, world="maze_small")
    assert s["status"] == "FAILURE"
    assert any(reason in text for text in why(s).values()), why(s)


def test_an_empty_map_has_no_reachable_frontier(tmp_path):
    s = run(tmp_path, """\
        - find_frontier: {}
        """)
    assert s["status"] == "FAILURE"
    assert any("no" in text for text in why(s).values())


@pytest.mark.parametrize("seed", [1, 2])
def test_maze_explore_maps_a_generated_maze_and_comes_home(tmp_path, seed):
    m = load_mission("missions/maze_explore.yaml", overrides={"robot.world": f"maze:seed={seed}"})
    s = run_mission(m, tmp_path, view=False)
    print(f"\nmaze:seed={seed}: {s['status']} in {s['sim_time_s']:.0f} s, coverage {s['coverage']['fraction']:.3f}, "
          f"home error {s['home_error_m']:.3f} m")
    assert s["expectations"]["passed"], s["expectations"]["failures"]


def test_a_room_hidden_behind_a_wall_end_is_explored_from_a_second_view_point():
    # Maze event, 2 x 2 maze, seed 1: the first view point of the big frontier is beside the
    # inner wall's end, from where the room behind it stays hidden; the frontier is still there
    # when the robot arrives. It must go to a second view point, not declare the maze explored.
    from behaviors.compete.episode import Episode, file_sha256, run_episode
    mission = "missions/maze_explore.yaml"
    r = run_episode(Episode(event="maze", mission=str(Path(mission).resolve()),
                            mission_sha256=file_sha256(mission), world="maze:rows=2,cols=2", seed=1, traces="none"))
    assert r["status"] == "SUCCESS", r["reason"]
    assert r["metrics"]["coverage"] >= 0.95 and r["success"], r["failures"]

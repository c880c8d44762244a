"""World files: built-in worlds load; bad files give one-line errors naming file, line, problem."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from botlab import sim2d
from botlab.sim2d import WorldError, load_world

GOOD = """\
world: test_box
start: [0.5, 0.5, 0.0]
walls:
  - polyline: [[0, 0], [2, 0], [2, 2], [0, 2], [0, 0]]
    thickness: 0.04
  - box: {center: [1.5, 1.5], size: [0.2, 0.4], angle: 0.3}
  - segment: [[1.0, 0.0], [1.0, 0.8]]
crates:
  - {id: 4, pose: [1.4, 0.4, 3.14159]}
places:
  dock: [1.5, 0.5, 1.57]
checkpoints: [dock, [0.5, 1.5], home]
"""


def write(tmp_path, text, name="world.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.mark.parametrize("name", sim2d.builtin_worlds())
def test_every_builtin_world_loads_with_a_free_start(name):
    world = load_world(name)
    assert world.name == name and len(world.edges) >= 4
    sim = sim2d.Simulator(world, seed=0)
    for _ in range(10):
        sim.step()
    assert sim.collisions == 0, f"the robot starts inside a wall in {name}"


def test_builtin_worlds_include_the_course_arenas_and_test_worlds():
    assert {"drive_maze", "drive_square", "empty", "maze_small"} <= set(sim2d.builtin_worlds())


def test_a_good_file_builds_walls_crates_places_and_route(tmp_path):
    world = load_world(write(tmp_path, GOOD))
    assert world.start.as_tuple() == (0.5, 0.5, 0.0)
    assert len(world.polygons) == 4 + 1 + 1
    assert world.crates[0].tag_id == 4 and world.crates[0].size == 0.15
    assert [p.as_tuple()[:2] for p in world.checkpoints] == [(1.5, 0.5), (0.5, 1.5), (0.5, 0.5)]
    assert world.edges.shape[1] == 4 and np.isfinite(world.edges).all()


def one_error(tmp_path, text) -> str:
    with pytest.raises(WorldError) as info:
        load_world(write(tmp_path, text))
    return info.value.problems


def test_a_typoed_key_names_file_line_and_the_right_key(tmp_path):
    problems = one_error(tmp_path, GOOD.replace("checkpoints:", "chekpoints:"))
    assert len(problems) == 1
    assert problems[0] == f"{tmp_path / 'world.yaml'}:12:1: unknown key 'chekpoints' (did you mean 'checkpoints'?)"


def test_a_wall_with_three_coordinates_names_the_point(tmp_path):
    problems = one_error(tmp_path, GOOD.replace("[[1.0, 0.0], [1.0, 0.8]]", "[[1.0, 0.0, 0.2], [1.0, 0.8]]"))
    assert problems == [f"{tmp_path / 'world.yaml'}:7:15: walls[2].segment[0]: expected a point [x, y], got 3 numbers"]


def test_every_problem_is_reported_not_only_the_first(tmp_path):
    bad = GOOD.replace("thickness: 0.04", "thickness: -1").replace("id: 4", "id: four").replace("[dock,", "[dok,")
    problems = one_error(tmp_path, bad)
    assert len(problems) == 3
    assert any("walls[0].thickness: must be > 0" in p for p in problems)
    assert any("crates[0].id: expected an integer" in p for p in problems)
    assert any("unknown place 'dok' (did you mean 'dock'?)" in p for p in problems)
    assert all(p.startswith(str(tmp_path / "world.yaml") + ":") for p in problems)


def test_missing_file_and_unknown_builtin(tmp_path):
    with pytest.raises(WorldError, match="no such world file"):
        load_world(tmp_path / "nope.yaml")
    with pytest.raises(WorldError, match="did you mean 'drive_maze'"):
        load_world("drive_maz")


def test_broken_yaml_and_missing_start(tmp_path):
    problems = one_error(tmp_path, "world: x\nstart: [0, 0\n")
    assert len(problems) == 1 and "not valid YAML" in problems[0] and ":3:" in problems[0]
    problems = one_error(tmp_path, "world: x\n")
    assert problems == [f"{tmp_path / 'world.yaml'}:1:1: missing required key 'start'"]


@pytest.mark.parametrize("mutation, expected", [
    (("checkpoints:", "chekpoints:"), "did you mean 'checkpoints'"),
    (("[[1.0, 0.0], [1.0, 0.8]]", "[[1.0, 0.0, 0.2], [1.0, 0.8]]"), "got 3 numbers"),
])
def test_botlab_sim_prints_one_line_and_no_traceback(tmp_path, mutation, expected):
    path = write(tmp_path, GOOD.replace(*mutation))
    result = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "sim", "--world", str(path), "--out", str(tmp_path)],
                            capture_output=True, text=True)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and f"{path}:" in lines[0], result.stderr
    assert "Traceback" not in result.stderr


def test_botlab_sim_on_a_missing_file_is_one_line(tmp_path):
    result = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "sim", "--world", str(tmp_path / "gone.yaml")],
                            capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.strip() == f"botlab sim: {tmp_path / 'gone.yaml'}: no such world file"


def test_a_tag_forced_onto_text_is_a_located_error(tmp_path):
    # found by the long fuzz run: `!!float abc` reached float() (ValueError traceback)
    problems = one_error(tmp_path, GOOD.replace("[[1.0, 0.0], [1.0, 0.8]]", "[[1.0, 0.0], [1.0, !!float abc-1.5]]"))
    assert problems == [f"{tmp_path / 'world.yaml'}:7:33: walls[2].segment[1]: expected a number, got 'abc-1.5'"]
    problems = one_error(tmp_path, GOOD.replace("id: 4", "id: !!int four"))
    assert len(problems) == 1 and problems[0].endswith("expected a number, got 'four'")

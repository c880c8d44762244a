"""botlab .map grids: lossless round trip, exact outlines, worlds from the course arenas."""

from __future__ import annotations

import numpy as np
import pytest

from botlab import sim2d
from botlab.sim2d.mapfile import outline_edges, read_map, write_map
from botlab.sim2d.raycast import cast_rays
from botlab.sim2d.world import Grid
from tests.conftest import shared_file


def test_a_map_round_trips_losslessly(tmp_path):
    rng = np.random.default_rng(0)
    grid = Grid(cells=rng.integers(-128, 128, size=(7, 9)).astype(np.int8), origin=(-1.25, 0.5), resolution=0.05)
    write_map(grid, tmp_path / "a.map")
    back = read_map(tmp_path / "a.map")
    assert np.array_equal(back.cells, grid.cells) and back.origin == grid.origin and back.resolution == grid.resolution
    assert (tmp_path / "a.map").read_text().splitlines()[0] == "-1.25 0.5 9 7 0.05"


def test_the_course_arena_round_trips_byte_for_byte(tmp_path):
    path = shared_file("botlab/arenas/drive_maze.map")
    grid = read_map(path)
    assert grid.cells.shape == (800, 800) and grid.origin == (-10.0, -10.0) and grid.resolution == 0.025
    write_map(grid, tmp_path / "copy.map")
    assert (tmp_path / "copy.map").read_bytes() == path.read_bytes()


def test_outlines_merge_runs_and_enclose_exactly_the_occupied_cells():
    occ = np.zeros((4, 5), bool)
    occ[1, 1:4] = True                  # a 3-cell bar: one rectangle, 4 merged edges
    edges = outline_edges(occ, (0.0, 0.0), 1.0)
    # Counter-clockwise around the bar: the occupied side on each edge's left.
    assert sorted(map(tuple, edges.tolist())) == sorted([(1, 1, 4, 1), (4, 2, 1, 2), (1, 2, 1, 1), (4, 1, 4, 2)])


def test_a_ray_hits_the_outline_where_it_enters_the_first_occupied_cell():
    occ = np.zeros((10, 10), bool)
    occ[3:6, 6] = True                  # y in [-0.7, -0.4), x in [-0.4, -0.3) at 0.1 m cells
    edges = outline_edges(occ, (-1.0, -1.0), 0.1)
    r = cast_rays(np.array([[-0.55, -0.55], [-0.55, -0.55]]), np.array([0.0, np.pi / 2]), edges)
    assert r[0] == pytest.approx(0.15, abs=1e-6)     # enters cell (row 4, col 6) at x = -0.4
    assert r[1] == np.inf                            # straight up misses the bar


def test_bad_map_files_name_the_problem(tmp_path):
    (tmp_path / "short.map").write_text("0 0 3 3 0.05\n1 2 3\n")
    with pytest.raises(sim2d.WorldError, match=r"short.map: header says 3x3 = 9 cells, file has 3"):
        read_map(tmp_path / "short.map")
    (tmp_path / "head.map").write_text("0 0 3 0.05\n")
    with pytest.raises(sim2d.WorldError, match=r"head.map:1: expected 'origin_x origin_y width height"):
        read_map(tmp_path / "head.map")
    with pytest.raises(sim2d.WorldError, match="no such map file"):
        read_map(tmp_path / "none.map")


def test_a_world_from_the_drive_maze_map_has_outlines_not_cells():
    world = sim2d.load_world(shared_file("botlab/arenas/drive_maze.map"))
    occupied = int((world.grid.cells > 0).sum())
    lengths = np.hypot(world.edges[:, 2] - world.edges[:, 0], world.edges[:, 3] - world.edges[:, 1])
    assert 0 < len(world.edges) < 0.3 * 4 * occupied    # a box per cell would have 4 edges each
    assert lengths.max() >= 20 * world.grid.resolution   # runs along a wall merge into one edge
    assert world.start.as_tuple() == (0.0, 0.0, 0.0)
    sim = sim2d.Simulator(world, seed=0)
    sim.step()
    assert sim.collisions == 0


@pytest.mark.parametrize("header, cells, words", [
    ("nan 0 2 1 0.05", "0 0", "finite"),
    ("0 0 2 1 inf", "0 0", "finite"),
    ("0 0 2 1 0.05", "0 100000", "-128..127"),
])
def test_a_map_header_or_cell_out_of_range_is_a_one_line_error(tmp_path, header, cells, words):
    from botlab.sim2d.errors import WorldError
    from botlab.sim2d.mapfile import read_map
    path = tmp_path / "bad.map"
    path.write_text(f"{header}\n{cells}\n")
    with pytest.raises(WorldError, match=words):
        read_map(path)


def test_world_files_that_are_not_text_or_nest_too_deeply_are_located_errors(tmp_path):
    from botlab import sim2d
    from botlab.sim2d.errors import WorldError
    path = tmp_path / "w.yaml"
    path.write_bytes(b"world: w\nstart: [0, 0, 0]\ndescription: caf\xe9\n")
    with pytest.raises(WorldError, match=r"w.yaml:3:17: byte 0xe9 is not UTF-8"):
        sim2d.load_world(str(path))
    path.write_text("world: w\nstart: [0, 0, 0]\nwalls: " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(WorldError, match=r"w.yaml:\d+:\d+: "):
        sim2d.load_world(str(path))
    from botlab.sim2d.worldfile import load_world_file
    with pytest.raises(WorldError, match="not a regular file"):
        load_world_file("/dev/zero")

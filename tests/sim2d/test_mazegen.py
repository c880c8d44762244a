"""Procedural mazes: seeded and deterministic, closed outer wall, every cell reachable, loops
only open walls, `maze:` specs through `load_world` with one-line errors, a robot that can drive."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from botlab.sim2d import Simulator, WorldError, generate_maze, load_world
from botlab.sim2d.mazegen import maze_layout
from botlab.sim2d.world import polygon_edges, rasterize, thick_segment

RASTER = 0.005      # [m] a sixth of the wall thickness: any gap of 1 cm or more shows as free cells


def flood_from_start(world, resolution=RASTER):
    """Rasterize the world's walls and flood the free space from the start pose, 8-connected
    (the strict test: a diagonal leak between two wall pieces counts as a gap).
    Returns (reached mask, origin, resolution)."""
    xmin, ymin, xmax, ymax = world.bounds
    origin = (xmin, ymin)
    shape = (int(math.ceil((ymax - ymin) / resolution)), int(math.ceil((xmax - xmin) / resolution)))
    walls = rasterize(world, shape, origin, resolution)
    free = (~walls).astype(np.uint8)
    _, labels = cv2.connectedComponents(free, connectivity=8)
    sx, sy = int((world.start.x - xmin) / resolution), int((world.start.y - ymin) / resolution)
    assert free[sy, sx], "the start lies inside a wall"
    return labels == labels[sy, sx], origin, resolution


def cell_centres(rows, cols, cell):
    return [((c + 0.5) * cell, (r + 0.5) * cell) for r in range(rows) for c in range(cols)]


# ------------------------------------------------------------------ determinism

def test_same_seed_gives_the_same_maze():
    a, b = generate_maze(seed=11, rows=5, cols=6), generate_maze(seed=11, rows=5, cols=6)
    assert np.array_equal(a.edges, b.edges)
    assert a.start == b.start and a.places == b.places and a.checkpoints == b.checkpoints
    la, lb = maze_layout(11, 5, 6), maze_layout(11, 5, 6)
    assert np.array_equal(la.east, lb.east) and np.array_equal(la.north, lb.north)


def test_different_seeds_give_different_mazes():
    layouts = {maze_layout(seed, 5, 5).east.tobytes() + maze_layout(seed, 5, 5).north.tobytes() for seed in range(10)}
    assert len(layouts) >= 9


# ------------------------------------------------------------------ topology and walls

@pytest.mark.parametrize("seed, rows, cols, cell, loops", [
    (0, 4, 4, 0.6, 0.1), (3, 5, 7, 0.6, 0.0), (7, 6, 3, 0.45, 0.3), (42, 1, 5, 0.6, 0.0), (5, 8, 8, 0.6, 1.0),
])
def test_outer_wall_is_closed_and_every_cell_is_reachable(seed, rows, cols, cell, loops):
    world = generate_maze(seed=seed, rows=rows, cols=cols, cell=cell, loops=loops)
    reached, (ox, oy), res = flood_from_start(world)
    # Closed: the flood from the start never reaches the picture's border (the world outside).
    assert not (reached[0].any() or reached[-1].any() or reached[:, 0].any() or reached[:, -1].any())
    # Nothing outside the maze's outline is reached.
    ys, xs = np.nonzero(reached)
    x, y = ox + (xs + 0.5) * res, oy + (ys + 0.5) * res
    assert x.min() > 0 and y.min() > 0 and x.max() < cols * cell and y.max() < rows * cell
    # Every cell centre is reached.
    for cx, cy in cell_centres(rows, cols, cell):
        assert reached[int((cy - oy) / res), int((cx - ox) / res)], f"cell centre ({cx}, {cy}) unreachable"


def test_the_flood_check_finds_a_one_centimetre_gap():
    world = generate_maze(seed=0)
    polys = list(world.polygons)
    bottom = next(k for k, p in enumerate(polys) if abs(p[:, 1].mean()) < 1e-9 and np.ptp(p[:, 0]) > 2)
    polys[bottom:bottom + 1] = [thick_segment((-0.015, 0.0), (1.0, 0.0), 0.03),
                                thick_segment((1.01, 0.0), (2.415, 0.0), 0.03)]
    leaky = dataclasses.replace(world, polygons=tuple(polys), edges=np.vstack([polygon_edges(p) for p in polys]))
    reached, *_ = flood_from_start(leaky)
    assert reached[0].any() or reached[-1].any() or reached[:, 0].any() or reached[:, -1].any()


def test_perfect_maze_is_a_spanning_tree_and_loops_only_open_walls():
    for seed in range(5):
        perfect = maze_layout(seed, 6, 6, loops=0.0)
        assert perfect.openings() == 6 * 6 - 1                # a tree: one path between any two cells
        assert (perfect.distances() >= 0).all()
        looped = maze_layout(seed, 6, 6, loops=0.3)
        standing = 2 * 6 * 5 - perfect.openings()             # interior walls left by the perfect maze
        assert looped.openings() == perfect.openings() + round(0.3 * standing)
        # The same DFS, then extra openings: every wall of the looped maze stands in the perfect one.
        assert not (looped.east & ~perfect.east).any() and not (looped.north & ~perfect.north).any()
        # Loops shorten the way to some cell.
        assert (looped.distances() <= perfect.distances()).all()
        assert (looped.distances() < perfect.distances()).any()
    open_maze = maze_layout(1, 4, 4, loops=1.0)
    assert not open_maze.east.any() and not open_maze.north.any()


def test_collinear_walls_are_merged_into_long_segments():
    world = generate_maze(seed=2, rows=6, cols=6, loops=0.0)
    t = 0.03
    lines: dict = {}
    for poly in world.polygons:
        (xa, ya), (xb, yb) = poly.min(axis=0), poly.max(axis=0)
        horizontal = (xb - xa) > (yb - ya)
        key = ("h", round((ya + yb) / 2, 6)) if horizontal else ("v", round((xa + xb) / 2, 6))
        lines.setdefault(key, []).append((xa, xb) if horizontal else (ya, yb))
    assert len(lines[("h", 0.0)]) == 1 and len(lines[("v", 0.0)]) == 1        # each outer side is one piece
    for spans in lines.values():
        spans.sort()
        for (a0, a1), (b0, b1) in zip(spans, spans[1:]):
            assert b0 - a1 > 0.6 - 2 * t, "two pieces on one line that touch should have been one"


def test_start_places_and_checkpoints():
    world = generate_maze(seed=4, rows=5, cols=5)
    layout = maze_layout(4, 5, 5)
    # Start: centre of the start cell, facing a side that is open.
    assert (world.start.x, world.start.y) == pytest.approx((0.3, 0.3))
    d = (round(math.sin(world.start.theta)), round(math.cos(world.start.theta)))
    assert layout.is_open(0, 0, *d)
    assert world.place("home") == world.start
    # far: the cell centre the most steps away along the passages.
    dist = layout.distances()
    far = world.place("far")
    assert dist[int(far.y / 0.6), int(far.x / 0.6)] == dist.max()
    # Checkpoints: the route to far by its turns, each leg a straight open corridor.
    assert world.checkpoints[-1] == far
    legs = [(world.start.x, world.start.y)] + [(p.x, p.y) for p in world.checkpoints]
    for (x0, y0), (x1, y1) in zip(legs, legs[1:]):
        r0, c0, r1, c1 = (int(round(v / 0.6 - 0.5)) for v in (y0, x0, y1, x1))
        assert r0 == r1 or c0 == c1
        steps = abs(r1 - r0) + abs(c1 - c0)
        dr, dc = (r1 - r0) // max(steps, 1), (c1 - c0) // max(steps, 1)
        for k in range(steps):
            assert layout.is_open(r0 + k * dr, c0 + k * dc, dr, dc)
    assert sum(abs(b[0] - a[0]) + abs(b[1] - a[1]) for a, b in zip(legs, legs[1:])) == pytest.approx(0.6 * dist.max())


def test_start_cell_option():
    world = generate_maze(seed=1, rows=4, cols=5, start_cell=(2, 3))
    assert (world.start.x, world.start.y) == pytest.approx((3.5 * 0.6, 2.5 * 0.6))
    reached, *_ = flood_from_start(world)
    assert reached.any()


@pytest.mark.parametrize("kwargs, words", [
    ({"rows": 0}, "rows must be 1..200"),
    ({"seed": -1}, "seed must be 0 or more"),
    ({"seed": 1.5}, "seed must be an integer"),
    ({"loops": 1.5}, "loops must be a fraction in 0..1"),
    ({"cell": 0.0}, "cell [m] must be positive"),
    ({"wall_thickness": 0.3}, "less than half the cell"),
    ({"start_cell": (4, 0)}, "start_row must be 0..3"),
])
def test_bad_parameters_are_named(kwargs, words):
    with pytest.raises(WorldError) as err:
        generate_maze(**kwargs)
    assert words in str(err.value)


# ------------------------------------------------------------------ load_world specs

def test_load_world_builds_a_maze_from_a_spec():
    world = load_world("maze:seed=3")
    assert np.array_equal(world.edges, generate_maze(seed=3).edges)
    assert world.name.startswith("maze:seed=3,rows=4,cols=4,cell=0.6,")
    # The name is the full spec: it rebuilds the same world.
    assert np.array_equal(load_world(world.name).edges, world.edges)
    custom = load_world("maze:seed=7, rows=5,cols=6,cell=0.5,loops=0.2,start_row=1,start_col=2")
    assert np.array_equal(custom.edges, generate_maze(7, 5, 6, 0.5, loops=0.2, start_cell=(1, 2)).edges)
    assert (custom.start.x, custom.start.y) == pytest.approx((1.25, 0.75))
    assert np.array_equal(load_world("maze").edges, generate_maze().edges)


@pytest.mark.parametrize("spec, words", [
    ("maze:sed=3", "unknown key 'sed' (did you mean 'seed'?); keys: seed, rows"),
    ("maze:seed", "'seed' needs a value"),
    ("maze:seed=three", "seed must be an integer, got 'three'"),
    ("maze:cell=wide", "cell must be a number"),
    ("maze:rows=3,rows=4", "'rows' given twice"),
    ("maze:rows=300", "rows must be 1..200"),
    ("maze:loops=2", "loops must be a fraction in 0..1"),
    ("maze:seed=1,,rows=2", "empty item"),
])
def test_bad_spec_is_a_one_line_error_naming_the_spec(spec, words):
    with pytest.raises(WorldError) as err:
        load_world(spec)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{spec}: ")
    assert words in message


# ------------------------------------------------------------------ the robot in it

def test_robot_drives_out_of_the_start_cell_without_collision():
    world = load_world("maze:seed=0,rows=5,cols=5")
    sim = Simulator(world, seed=0)
    for _ in range(25):                        # stand
        sim.step()
    sim.command_body_velocity(0.0, 1.5)        # turn on the spot a little more than once round
    for _ in range(220):
        sim.step()
    sim.command_body_velocity(0.0, 0.0)
    for _ in range(25):
        sim.step()
    x, y, th = sim.true_pose()
    # Face the start heading again (turn back the difference), then drive into the open neighbour cell.
    err = math.remainder(world.start.theta - th, 2 * math.pi)
    sim.command_body_velocity(0.0, math.copysign(0.5, err))
    for _ in range(int(abs(err) / 0.5 / sim.config.dt)):
        sim.step()
    sim.command_body_velocity(0.2, 0.0)
    for _ in range(150):                       # 3 s at 0.2 m/s: about 0.6 m, one cell on
        sim.step()
    sim.command_body_velocity(0.0, 0.0)
    for _ in range(25):
        sim.step()
    x, y, _ = sim.true_pose()
    assert sim.collisions == 0
    assert math.hypot(x - world.start.x, y - world.start.y) > 0.4

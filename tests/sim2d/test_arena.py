"""sim2d.arena: the world of one competition episode, drawn from its seed."""

from __future__ import annotations

import math
from pathlib import Path

from botlab import sim2d
from botlab.sim2d import load_world
from botlab.sim2d.arena import Randomize, arena, world_for_seed

ARENAS = Path(sim2d.__file__).parent / "events" / "arenas"


def test_arena_draws_the_start_from_the_seed_and_home_follows_it():
    r = Randomize(start_xy_m=0.05, start_theta_rad=0.2)
    a, b, c = arena("drive_maze", 7, r), arena("drive_maze", 7, r), arena("drive_maze", 8, r)
    base = load_world("drive_maze")
    assert a.start == b.start and a.start != c.start
    assert abs(a.start.x - base.start.x) <= 0.05 and abs(a.start.y - base.start.y) <= 0.05
    assert abs(math.remainder(a.start.theta - base.start.theta, 2 * math.pi)) <= 0.2
    assert a.places["home"] == a.start and a.places["cp1"] == base.places["cp1"]
    assert arena("drive_maze", 7).start == base.start             # nothing to randomize: the world as it is


def test_a_maze_spec_without_seed_is_a_new_maze_per_episode():
    assert world_for_seed("maze:rows=2,cols=3", 5) == "maze:seed=5,rows=2,cols=3"
    assert world_for_seed("maze:seed=1,rows=2", 5) == "maze:seed=1,rows=2"
    assert world_for_seed("crates:crates=2", 3) == "crates:seed=3,crates=2"
    assert world_for_seed("drive_maze", 5) == "drive_maze"
    assert arena("maze:rows=3,cols=3", 1).name != arena("maze:rows=3,cols=3", 2).name
    random_start = Randomize(maze_start="random")
    cells = {arena("maze:rows=3,cols=3", s, random_start).start.as_tuple()[:2] for s in range(8)}
    assert len(cells) > 1


def test_crates_move_by_at_most_the_jitter():
    course = str(ARENAS / "course_stack.yaml")
    base, moved = load_world(course), arena(course, 3, Randomize(crate_xy_m=0.02, crate_theta_rad=0.05))
    for c0, c1 in zip(base.crates, moved.crates):
        assert c0.tag_id == c1.tag_id and 0 < math.dist(c0.pose.as_tuple()[:2], c1.pose.as_tuple()[:2]) <= 0.02 * 2 ** 0.5
    assert arena(course, 3, Randomize(crate_xy_m=0.02, crate_theta_rad=0.05)).crates == moved.crates


def test_the_arena_stream_draws_what_it_drew_before_the_move_out_of_scoring():
    # The seed stream keeps its old label (b"sim2d.scoring.arena"): every randomized arena of a
    # batch run before the move is drawn again the same, to the bit.
    r = Randomize(start_xy_m=0.05, start_theta_rad=0.2)
    assert arena("drive_maze", 7, r).start.as_tuple() == (-0.000166, 0.031362, 0.174431)

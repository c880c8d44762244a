"""Crate arenas: seeded, every crate reachable from the front of its pallet, clear errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab import sim2d
from botlab.sim2d.crategen import APPROACH, CRATE_GAP, STACK_GAP, WALL_GAP, crate_arena
from botlab.sim2d.errors import WorldError


@pytest.mark.parametrize("seed", range(20))
def test_crates_keep_their_clearances_and_the_pallet_fronts_are_open(seed):
    w = sim2d.load_world(f"crates:seed={seed},crates=3")
    assert w.name == f"crates:seed={seed},crates=3,side=2.4,first_id=1"
    side = 2.4
    stack = w.places["stack"]
    xy = np.array([[c.pose.x, c.pose.y] for c in w.crates])
    assert [c.tag_id for c in w.crates] == [1, 2, 3]
    assert ((xy >= WALL_GAP - 1e-3) & (xy <= side - WALL_GAP + 1e-3)).all()
    for i in range(3):
        assert math.hypot(xy[i, 0] - stack.x, xy[i, 1] - stack.y) >= STACK_GAP - 1e-3
        for j in range(i):
            assert np.linalg.norm(xy[i] - xy[j]) >= CRATE_GAP - 1e-3
        c = w.crates[i].pose
        front = np.array([c.x, c.y]) + (0.075 + APPROACH) * np.array([math.cos(c.theta), math.sin(c.theta)])
        assert (0.1 <= front).all() and (front <= side - 0.1).all(), "the approach corridor leaves the arena"
    assert math.hypot(w.start.x - stack.x, w.start.y - stack.y) >= 0.4


def test_same_seed_same_arena_other_seed_other_arena():
    a, b, c = crate_arena(seed=5), sim2d.load_world("crates:seed=5"), crate_arena(seed=6)
    assert [cr.pose for cr in a.crates] == [cr.pose for cr in b.crates] and a.start == b.start
    assert [cr.pose for cr in a.crates] != [cr.pose for cr in c.crates]
    assert sim2d.load_world(a.name).crates == a.crates


@pytest.mark.parametrize("spec, message", [
    ("crates:sed=3", "unknown key 'sed' (did you mean 'seed'?)"),
    ("crates:crates=x", "crates must be an integer"),
    ("crates:crates=40", "give 1 to 12"),
    ("crates:crates=12,side=1.5", "make the arena larger"),
])
def test_bad_specs_are_one_line_errors(spec, message):
    with pytest.raises(WorldError, match=message.replace("(", r"\(").replace(")", r"\)").replace("?", r"\?")):
        sim2d.load_world(spec)


@pytest.mark.parametrize("seed", range(1, 11))
def test_obstacles_that_are_not_crates_stand_clear_of_the_crates_their_fronts_and_each_other(seed):
    plain = sim2d.load_world(f"crates:seed={seed},crates=3,side=3")
    w = sim2d.load_world(f"crates:seed={seed},crates=3,side=3,obstacles=3")
    assert w.name.endswith(",obstacles=3") and plain.name == f"crates:seed={seed},crates=3,side=3,first_id=1"
    assert [c.pose for c in w.crates] == [c.pose for c in plain.crates]     # the crates are drawn first
    boxes = w.polygons[4:]
    assert len(boxes) == 3
    centres = [b.mean(axis=0) for b in boxes]
    for b, c in zip(boxes, centres):
        side_len = np.linalg.norm(b[1] - b[0])
        assert 0.15 - 1e-6 <= side_len <= 0.30 + 1e-6
        for crate in w.crates:
            p = np.array([crate.pose.x, crate.pose.y])
            assert np.linalg.norm(c - p) > 0.45
            front = p + (0.075 + 0.3) * np.array([math.cos(crate.pose.theta), math.sin(crate.pose.theta)])
            assert np.linalg.norm(c - front) > 0.3 + side_len / 2, "an obstacle in a pallet's approach"
    for i in range(3):
        for j in range(i):
            assert np.linalg.norm(centres[i] - centres[j]) > 0.6


def test_a_spec_value_may_be_a_range_drawn_from_the_seed():
    names = [sim2d.load_world(f"maze:seed={s},rows=3,cols=3,cell=0.45..0.8,loops=0..0.4").name for s in range(1, 30)]
    cells = [float(n.split("cell=")[1].split(",")[0]) for n in names]
    loops = [float(n.split("loops=")[1].split(",")[0]) for n in names]
    assert all(0.45 <= c <= 0.8 for c in cells) and all(0 <= x <= 0.4 for x in loops)
    assert len(set(cells)) > 20 and max(cells) - min(cells) > 0.2          # spread over the range
    again = sim2d.load_world("maze:seed=7,rows=3,cols=3,cell=0.45..0.8,loops=0..0.4")
    assert again.name == names[6] and sim2d.load_world(again.name).name == again.name   # the name rebuilds it
    crates = {len(sim2d.load_world(f"crates:seed={s},crates=1..5").crates) for s in range(1, 40)}
    assert crates == {1, 2, 3, 4, 5}
    with pytest.raises(WorldError, match="lo <= hi"):
        sim2d.load_world("maze:rows=3,cols=3,cell=0.8..0.45")

"""Collisions and stuck periods: one event per contact (not per tick), where and when it was, what
was hit; the StuckRule; the red marks on the top-down picture."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from botlab import sim2d
from botlab.sim2d.render import COLLISION, TopDown, render_run
from botlab.sim2d.simulator import SimConfig, StuckRule
from botlab.sim2d.world import CrateSpec, Pose

#: A 1.2 m x 1 m room; the robot starts at x = 0.3 facing the wall whose inner face is x = 1.185.
ROOM = """\
world: room
wall_thickness: 0.03
start: [0.3, 0.0, 0.0]
walls:
  - polyline: [[0, -0.5], [1.2, -0.5], [1.2, 0.5], [0, 0.5], [0, -0.5]]
"""
WALL_FACE_X = 1.2 - 0.015


@pytest.fixture
def room(tmp_path):
    path = tmp_path / "room.yaml"
    path.write_text(ROOM)
    return sim2d.load_world(path)


def drive(sim, vx, seconds, wz=0.0):
    sim.command_body_velocity(vx, wz)
    for _ in range(int(round(seconds / sim.config.dt))):
        sim.step()


def test_pressing_against_a_wall_for_seconds_is_one_collision_not_one_per_tick(room):
    sim = sim2d.Simulator(room, seed=1)
    drive(sim, 0.2, 8.0)             # reaches the wall after ~4.4 s, then pushes for ~3.6 s (180 ticks)
    assert sim.collisions == 1 and len(sim.collision_log) == 1
    hit = sim.collision_log[0]
    assert hit.hit == "wall" and hit.crate is None
    assert hit.until is None                                   # still pressed at the end
    assert 4.0 < hit.t < 5.0
    assert hit.x == pytest.approx(WALL_FACE_X - sim.config.robot.body_radius, abs=0.01)
    assert hit.y == pytest.approx(0.0, abs=0.01)
    assert sim.true_pose()[0] == pytest.approx(hit.x, abs=0.01)   # it did not get any further


def test_a_contact_that_ends_is_closed_and_a_second_touch_is_a_second_collision(room):
    sim = sim2d.Simulator(room, seed=1)
    drive(sim, 0.2, 6.0)
    drive(sim, -0.2, 1.0)            # back off: the contact ends
    assert sim.collisions == 1 and sim.collision_log[0].until is not None
    assert sim.collision_log[0].t < sim.collision_log[0].until <= sim.time
    drive(sim, 0.2, 3.0)             # and touch again
    assert sim.collisions == 2 and [c.until is None for c in sim.collision_log] == [False, True]


#: A 1.2 m x 1 m room whose right wall is two edges meeting at y = 0.
TWO_EDGE_ROOM = ROOM.replace("[1.2, -0.5], [1.2, 0.5]", "[1.2, -0.5], [1.2, 0.0], [1.2, 0.5]")


def test_a_corner_or_the_joint_of_two_edges_is_one_collision_not_one_per_edge(tmp_path):
    # Into the top-right corner, where two walls meet: one collision (it was two, one per edge).
    path = tmp_path / "room.yaml"
    path.write_text(ROOM)
    sim = sim2d.Simulator(sim2d.load_world(path), seed=1)
    sim.teleport(0.9, 0.2, math.pi / 4)
    drive(sim, 0.2, 6.0)
    assert sim.collisions == 1 and len(sim.collision_log) == 1, sim.collision_log
    drive(sim, -0.2, 1.5)                                     # off both walls: the contact ends
    assert sim.collision_log[0].until is not None
    # Straight at the joint of two edges of one wall: one collision.
    path.write_text(TWO_EDGE_ROOM)
    sim = sim2d.Simulator(sim2d.load_world(path), seed=1)
    drive(sim, 0.2, 6.0)
    assert sim.collisions == 1 and len(sim.collision_log) == 1, sim.collision_log


def test_a_crate_hit_from_its_back_is_logged_with_its_id_and_a_docking_is_not():
    world = dataclasses.replace(sim2d.load_world("empty"),
                                crates=(CrateSpec(tag_id=5, pose=Pose(0.6, 0.0, 0.0)),))   # pallet away
    sim = sim2d.Simulator(world, seed=4)
    drive(sim, 0.15, 4.0)
    assert sim.collisions == len(sim.collision_log) >= 1
    assert {(c.hit, c.crate) for c in sim.collision_log} == {("crate", 5)}
    docking = dataclasses.replace(world, crates=(CrateSpec(tag_id=5, pose=Pose(0.6, 0.0, math.pi)),))
    sim = sim2d.Simulator(docking, seed=4)
    drive(sim, 0.15, 4.0)
    assert sim.dockings >= 1 and sim.collisions == 0 and sim.collision_log == []


def test_pushing_into_a_wall_is_stuck_after_the_rule_s_duration(room):
    sim = sim2d.Simulator(room, seed=1)
    drive(sim, 0.2, 8.0)
    contact = sim.collision_log[0].t
    assert len(sim.stuck_log) == 1 and sim.stuck
    period = sim.stuck_log[0]
    assert contact - 0.05 <= period.t <= contact + 0.1       # stuck from the moment it hit
    assert period.until is None
    assert period.wheels_m > 0.5 and period.moved_m < 0.02   # ~3.6 s of wheels at 0.2 m/s
    drive(sim, 0.0, 1.0)                                       # wheels stopped: no longer stuck
    assert not sim.stuck and period.until == pytest.approx(8.0, abs=0.2)


def test_a_shorter_push_than_the_rule_s_duration_is_not_stuck(room):
    sim = sim2d.Simulator(room, SimConfig(stuck=StuckRule(min_duration=5.0)), seed=1)
    drive(sim, 0.2, 8.0)                                       # pushes ~3.6 s < 5 s
    assert sim.collisions == 1 and sim.stuck_log == []


def test_driving_free_is_never_stuck():
    sim = sim2d.Simulator(sim2d.load_world("empty"), seed=2)
    drive(sim, 0.3, 3.0, wz=0.5)
    drive(sim, 0.0, 2.0, wz=1.5)                               # turning on the spot moves the chassis too
    assert sim.collisions == 0 and sim.stuck_log == []


def test_a_stuck_rule_out_of_range_is_refused():
    with pytest.raises(sim2d.ConfigError, match="stuck.max_ratio"):
        SimConfig(stuck=StuckRule(max_ratio=1.5)).validate()


def _is_red(pixel) -> bool:
    b, g, r = (int(v) for v in pixel)
    return r > 200 and g < 60 and b < 60


def test_the_topdown_picture_marks_each_collision_red_and_the_legend_says_so(room, tmp_path):
    sim = sim2d.Simulator(room, seed=1)
    drive(sim, 0.2, 6.0)
    marks = [(c.x, c.y, c.t) for c in sim.collision_log]
    with_marks = cv2.imread(str(render_run(room, tmp_path / "a.png", collisions=marks, title="room")))
    without = cv2.imread(str(render_run(room, tmp_path / "b.png", title="room")))
    view = TopDown(room)
    u, v = view.px([[marks[0][0], marks[0][1]]])[0]
    assert all(_is_red(with_marks[v + dv, u + du]) for du in (-2, 0, 2) for dv in (-2, 0, 2))
    assert not _is_red(without[v, u])
    # The footer (legend) holds a red disc only when collisions are marked.
    footer = slice(view.height - view.footer, view.height)
    red = np.all(with_marks[footer] == COLLISION, axis=2).sum()
    assert red > 50 and np.all(without[footer] == COLLISION, axis=2).sum() == 0
    # And the time label beside the mark is drawn in red too.
    label = with_marks[v - 20:v + 2, u + 8:u + 40].astype(int)
    assert ((label[..., 2] > 150) & (label[..., 1] < 120) & (label[..., 0] < 120)).sum() > 10
    assert not ((without[v - 20:v + 2, u + 8:u + 40, 2] > 150) & (without[v - 20:v + 2, u + 8:u + 40, 1] < 120)).any()

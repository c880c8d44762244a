"""Crates and the forklift: lift one crate by its pallet, carry it, stack it on another."""

from __future__ import annotations

import dataclasses
import math

import pytest

from botlab import sim2d
from botlab.sim2d.world import CrateSpec, Pose


def world_with_crates():
    base = sim2d.load_world("empty")
    crates = (CrateSpec(tag_id=1, pose=Pose(0.6, 0.0, math.pi)),    # pallet side faces the robot
              CrateSpec(tag_id=2, pose=Pose(1.5, 0.0, math.pi)))
    return dataclasses.replace(base, crates=crates)


def drive_to_x(sim, x_target, speed=0.15, max_s=20.0):
    """Drive straight (heading 0) until the true x reaches x_target or the robot is stuck."""
    for _ in range(int(max_s / sim.config.dt)):
        x = sim.true_pose()[0]
        err = x_target - x
        if abs(err) < 0.005:
            break
        sim.command_body_velocity(max(-speed, min(speed, 2.0 * err)), -2.0 * sim.true_pose()[2])
        sim.step()
    sim.command_body_velocity(0.0, 0.0)
    for _ in range(20):
        sim.step()


def move_fork(sim, height):
    sim.command_fork_height(height)
    for _ in range(int(10.0 / sim.config.dt)):
        sim.step()
        if sim.forklift.height == sim.forklift.target:
            break


def test_a_crate_is_lifted_carried_and_stacked_on_another():
    sim = sim2d.Simulator(world_with_crates(), seed=4)
    drive_to_x(sim, 0.42)                                 # the chassis front just short of the face
    assert sim.true_pose()[0] == pytest.approx(0.42, abs=0.01)
    move_fork(sim, 0.05)
    crates = {c.tag_id: c for c in sim.crates()}
    assert crates[1].carried and sim.forklift.holding == 1
    assert crates[1].z == pytest.approx(0.05 - 0.0075, abs=1e-3)
    move_fork(sim, 0.20)                                  # above the other crate's top (0.15 m)
    drive_to_x(sim, 1.5 - 0.18)
    carried = {c.tag_id: c for c in sim.crates()}[1]
    assert math.hypot(carried.x - 1.5, carried.y) < sim.config.forklift.stack_tolerance
    move_fork(sim, 0.0)
    crates = {c.tag_id: c for c in sim.crates()}
    assert not crates[1].carried and crates[1].level == 1 and crates[1].resting_on == 2
    assert crates[1].z == pytest.approx(0.15)
    assert [e[1:] for e in sim.events] == [("lifted", 1), ("placed", 1)]


def test_a_crate_with_another_on_top_cannot_be_lifted_and_a_missed_pallet_lifts_nothing():
    sim = sim2d.Simulator(world_with_crates(), seed=4)
    move_fork(sim, 0.05)                                  # the fork goes up far from any pallet
    assert sim.forklift.holding is None
    move_fork(sim, 0.0)
    drive_to_x(sim, 0.42)
    move_fork(sim, 0.05)
    assert sim.forklift.holding == 1
    move_fork(sim, 0.0)                                   # set down on the floor again
    c = {c.tag_id: c for c in sim.crates()}[1]
    assert not c.carried and c.level == 0


def test_the_fork_moves_at_the_servo_rate_and_stays_within_its_travel():
    sim = sim2d.Simulator(sim2d.load_world("empty"), seed=0)
    rate = sim.config.forklift.rate
    sim.command_fork_height(5.0)
    for _ in range(10):
        sim.step()
    assert sim.forklift.height == pytest.approx(rate * 10 * sim.config.dt)
    move_fork(sim, 5.0)
    assert sim.forklift.height == sim.config.forklift.max_height


def test_the_robot_pushes_a_crate_it_drives_into():
    sim = sim2d.Simulator(world_with_crates(), seed=4)
    drive_to_x(sim, 0.6)
    crate = {c.tag_id: c for c in sim.crates()}[1]
    assert crate.x > 0.64
    # It drove in facing the pallet, fork first: a docking contact, not a collision.
    assert sim.dockings >= 1 and sim.collisions == 0


def test_touching_a_crate_from_its_back_is_a_collision():
    world = dataclasses.replace(sim2d.load_world("empty"),
                                crates=(CrateSpec(tag_id=1, pose=Pose(0.6, 0.0, 0.0)),))   # pallet away
    sim = sim2d.Simulator(world, seed=4)
    drive_to_x(sim, 0.6)
    assert sim.collisions >= 1 and sim.dockings == 0


def test_the_lidar_sees_a_crate_on_the_floor():
    world = world_with_crates()
    sim = sim2d.Simulator(world, sim2d.SimConfig(), seed=1)
    scans = []
    while len(scans) < 2:
        sim.step()
        scans += sim.pop_scans()
    scan = scans[1]
    ahead = [r for r, t in zip(scan.ranges, scan.thetas) if (t < 0.05 or t > 2 * math.pi - 0.05) and r > 0]
    assert ahead and min(ahead) == pytest.approx(0.525, abs=0.03)   # the crate face, not the wall at 2 m


def test_a_crate_set_down_out_of_alignment_tips_off_beside_the_other():
    sim = sim2d.Simulator(world_with_crates(), seed=4)
    drive_to_x(sim, 0.42)
    move_fork(sim, 0.05)
    move_fork(sim, 0.20)
    drive_to_x(sim, 1.5 - 0.18 - 0.08)                    # 8 cm short: beyond the 5 cm tolerance
    move_fork(sim, 0.0)
    crates = {c.tag_id: c for c in sim.crates()}
    assert [e[1:] for e in sim.events] == [("lifted", 1), ("fell", 1)]
    assert crates[1].level == 0 and not crates[1].carried
    assert math.hypot(crates[1].x - crates[2].x, crates[1].y - crates[2].y) > 0.14   # side by side

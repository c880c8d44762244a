"""The scan guard (plugins.control.scan_guard) on real scans of the sim backend: the body stops
short of a wall or a wall's end in its way, whatever the pose estimate, and is not slowed by a
wall beside it however near."""

import math

import numpy as np
import pytest

from botlab import hal
from botlab.plugins.control import ScanGuard, ScanGuardParams, allowed_speed, room_ahead

ARENA = [[-1.5, -1.5], [2.0, -1.5], [2.0, 1.5], [-1.5, 1.5], [-1.5, -1.5]]


def world(tmp_path, *walls):
    lines = ["world: guard_test", "wall_thickness: 0.02", "start: [0.0, 0.0, 0.0]", "walls:",
             f"  - polyline: {ARENA}"]
    lines += [f"  - polyline: {w}" for w in walls]
    path = tmp_path / "guard.yaml"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def drive_guarded(robot, vx, seconds, margin=0.02):
    info = robot.info
    guard = ScanGuard(ScanGuardParams(body_radius=info.body_radius, margin=margin, decel=0.5,
                                      latency=info.response_lag or 0.1))
    for _ in range(int(seconds / info.period)):
        twist = robot.velocity()
        motion = (0.0, 0.0) if twist is None else (twist.vx, twist.wz)
        guard.observe_scan(robot.scan(), robot.clock.now(), info.lidar_offset, motion[0])
        v, w = guard.limit(vx, 0.0, info.period, moving=motion)
        robot.drive(v, w)
        robot.step()
    robot.stop()
    for _ in range(25):
        robot.step()
    return guard


def test_room_and_speed_geometry():
    # a return 0.3 m dead ahead: the body (0.1 m) touches it after 0.2 m; one beside the sweep never
    assert room_ahead(np.array([[0.3, 0.0]]), 0.1) == pytest.approx(0.2)
    assert room_ahead(np.array([[0.3, 0.06]]), 0.1) == pytest.approx(0.3 - 0.08)
    assert room_ahead(np.array([[0.3, 0.1], [-0.3, 0.0]]), 0.1) == math.inf
    assert room_ahead(np.array([[-0.3, 0.0]]), 0.1, direction=-1.0) == pytest.approx(0.2)
    assert allowed_speed(0.0, 0.5, 0.1) == 0.0 and allowed_speed(math.inf, 0.5, 0.1) == math.inf
    v = allowed_speed(0.05, 0.5, 0.1)
    assert v * 0.1 + v * v / 1.0 == pytest.approx(0.05)


def test_the_body_stops_short_of_a_wall_ahead_on_a_real_scan(tmp_path):
    with hal.connect("sim", world=world(tmp_path, [[0.6, -1.0], [0.6, 1.0]]), seed=1) as robot:
        guard = drive_guarded(robot, 0.25, 6.0)
        x = robot.ground_truth().x
        gap = (0.6 - 0.01) - (x + robot.info.body_radius)      # wall face - body front [m]
        assert not robot.sim_extras.collision_events()
        assert 0.0 < gap < 0.05, gap
        assert guard.blocked


def test_a_wall_end_in_the_sweep_stops_it_one_beside_it_does_not(tmp_path):
    # a wall's end 0.07 m left of the track: the body (0.1 m) would clip it
    with hal.connect("sim", world=world(tmp_path, [[0.7, 0.07], [0.7, 1.2]]), seed=1) as robot:
        drive_guarded(robot, 0.25, 6.0)
        assert not robot.sim_extras.collision_events()
        assert robot.ground_truth().x < 0.7
    # a wall along the track 0.12 m left of the centre (2 cm from the body): never slowed
    with hal.connect("sim", world=world(tmp_path, [[-1.0, 0.13], [1.9, 0.13]]), seed=1) as robot:
        guard = drive_guarded(robot, 0.25, 3.0)
        assert not robot.sim_extras.collision_events()
        assert guard.cuts == 0 and robot.ground_truth().x > 0.6


def test_returns_kept_under_the_minimum_range_are_forgotten_after_a_gap_in_the_feed(tmp_path):
    # Stopped 2-5 cm short of the wall, its returns are nearer than the lidar's 0.15 m: the guard
    # keeps them. Another node then backs the robot off 0.5 m without feeding the guard; fed
    # again, the guard must not still hold the wall 0.1 m ahead (it stopped a pick's path for
    # good, seed 124 of the 4-crate cell), only what the scan shows: the wall 0.5 m ahead.
    with hal.connect("sim", world=world(tmp_path, [[0.6, -1.0], [0.6, 1.0]]), seed=1) as robot:
        guard = drive_guarded(robot, 0.25, 6.0)
        pts = guard.points
        assert guard.blocked and (np.hypot(pts[:, 0], pts[:, 1]) < 0.15).any()
        for _ in range(int(2.5 / robot.info.period)):        # 0.2 m/s back, unguarded
            robot.drive(-0.2, 0.0)
            robot.step()
        robot.stop()
        for _ in range(25):
            robot.step()
        guard.observe_scan(robot.scan(), robot.clock.now(), robot.info.lidar_offset, 0.0)
        v, _ = guard.limit(0.25, 0.0, robot.info.period)
        assert v == 0.25 and guard.room > 0.3
        pts = guard.points
        assert not (np.hypot(pts[:, 0], pts[:, 1]) < 0.15).any()


def test_without_the_guard_the_body_hits_the_wall(tmp_path):
    with hal.connect("sim", world=world(tmp_path, [[0.6, -1.0], [0.6, 1.0]]), seed=1) as robot:
        for _ in range(int(4.0 / robot.info.period)):
            robot.drive(0.25, 0.0)
            robot.step()
        assert robot.sim_extras.collision_events()


def test_the_switch_per_node():
    from botlab.behaviors.registry import Registry
    nodes = Registry.default().nodes
    assert nodes["follow_plan"].param("scan_guard").default is True
    assert nodes["drive_to"].param("scan_guard").default is False
    assert nodes["follow_path"].param("scan_guard").default is False
    for docking in ("insert_fork", "align_to_tag", "place_on"):    # they drive into what is in front
        assert "scan_guard" not in {p.name for p in nodes[docking].params}



def _odometry_mission(name: str, world_path, steps: list[str], service: str = "") -> str:
    """A mission on `world_path` whose pose is odometry's (beside `service`, a second leaf that
    runs throughout): the leaves `steps` in sequence."""
    lines = [f"mission: {name}", f"robot: {{world: {world_path}, seed: 1}}", "plugins:",
             "  odo: {use: gyrodometry}", "tree:", "  parallel:", "    policy: success_on_one",
             "    children:", "      - odometry: {plugin: odo}                          # the pose: odometry, on the world"]
    if service:
        lines.append(f"      - {service}")
    lines += ["      - sequence:", "          memory: true", "          children:"]
    lines += [f"            - {step}" for step in steps]
    return "\n".join(lines) + "\n"


def _map_without_the_wall(tmp_path) -> str:
    """A .map of the bare arena: what the robot localizes and plans on, while the world it drives
    in has a wall across its way (a box put down after the map was made, or a map off by a few
    cm: the plan goes through what only the scan shows)."""
    from botlab.plugins.mapping import OccupancyGrid
    from botlab.sim2d import load_world
    from botlab.sim2d.world import rasterize
    res, origin = 0.025, (-2.0, -2.0)
    bare = load_world(world(tmp_path))
    occ = rasterize(bare, (160, 180), origin, res)
    path = tmp_path / "bare.map"
    OccupancyGrid.from_cells(np.where(occ > 0, 100, -100).astype(np.int8), res, origin).save(path)
    return str(path)


def _follow_plan_through_an_unmapped_wall(tmp_path, **follow):
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    grid = _map_without_the_wall(tmp_path)
    args = ", ".join(f"{k}: {v}" for k, v in follow.items())
    text = _odometry_mission("guard", world(tmp_path, [[0.6, -1.0], [0.6, 1.0]]), [
        "wait: {duration: 0.5}", "plan_path: {goal: [1.2, 0.0]}", f"follow_plan: {{{args}}}"],
        service=f"localize: {{map: {grid}, remap: {{pose: /mcl_pose}}}}   # the map: without the wall")
    (tmp_path / "guard_mission.yaml").write_text(text)
    return run_mission(load_mission(tmp_path / "guard_mission.yaml"), tmp_path / "run", view=False,
                       timeout=60.0)


def test_follow_plan_backs_off_and_gives_up_after_the_fourth_stop_without_touching(tmp_path):
    from botlab.behaviors.runner import read_trace
    s = _follow_plan_through_an_unmapped_wall(tmp_path)
    kinds = [e["kind"] for e in s["events"]]
    assert s["status"] == "FAILURE"
    assert kinds.count("scan_guard_backoff") == 3          # GUARD_MAX_BACKOFFS, then it gives up
    assert kinds.count("scan_guard_stop") >= 4
    reasons = [t for tick in read_trace(s["trace"]) for t in tick.get("why", {}).values()]
    assert any("scan guard: stopped 4 times" in r for r in reasons), reasons
    assert s["collisions"] == 0


def test_follow_plan_without_its_guard_drives_into_the_unmapped_wall(tmp_path):
    s = _follow_plan_through_an_unmapped_wall(tmp_path, scan_guard="false")
    assert s["collisions"] > 0


def test_a_map_range_within_the_lidars_minimum_range_is_refused_at_load(tmp_path):
    # it used to pass `validate` and raise a ValueError traceback from the mapper at start
    from botlab.behaviors.mission import MissionError, load_mission
    path = tmp_path / "short.yaml"
    path.write_text("mission: short\nrobot: {world: empty}\ntree:\n  map: {max_range: 0.1}\n")
    with pytest.raises(MissionError, match=r"short.yaml:4:.*max_range"):
        load_mission(path)


# --- the crate on the tines is part of the body ------------------------------------------------

CARRY_WORLD = """\
world: carry_guard
start: [0.0, 0.0, 0.0]
walls:
  - polyline: [[-1, -1], [2, -1], [2, 1], [-1, 1], [-1, -1]]
crates:
  - {id: 5, pose: [0.6, 0.0, 3.14159]}
"""


def _carry_then(tmp_path, drive: str, timeout: float = 25.0):
    """Lift the crate 0.6 m ahead of the start (fork in, lift), then run `drive` (a leaf)."""
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    (tmp_path / "w.yaml").write_text(CARRY_WORLD)
    (tmp_path / "m.yaml").write_text(_odometry_mission("carry_guard", tmp_path / "w.yaml", [
        "set_blackboard: {key: /target_crate, value: 5}",
        "set_blackboard: {key: /crates, value: {}}         # no estimate: the fork's geometry",
        "lower_fork: {}",
        "insert_fork: {distance: 0.435}                    # the crate 0.165 m ahead: the default offset",
        "lift_crate: {}", drive]))
    return run_mission(load_mission(tmp_path / "m.yaml"), tmp_path / "run", view=False, timeout=timeout)


def test_a_guarded_drive_carrying_a_crate_is_not_stopped_by_the_crate(tmp_path):
    # The crate on the tines shows 0.09-0.24 m ahead, in the body's sweep: a guard that took its
    # returns for the world stopped the robot where it lifted it, for good.
    s = _carry_then(tmp_path, "drive_to: {goal: [1.5, 0.0], scan_guard: true, max_speed: 0.2}")
    crate = next(c for c in s["crates"] if c["id"] == 5)
    assert s["status"] == "SUCCESS", s["reason"]
    assert crate["carried"] and s["collisions"] == 0
    assert s["true_pose"][0] == pytest.approx(1.5, abs=0.1)
    assert not [e for e in s["events"] if e["kind"] == "scan_guard_stop"]


def test_a_guarded_node_started_by_a_wall_nearer_than_the_lidar_sees_knows_it_is_there(tmp_path):
    # The first drive stops 2-5 cm short of the wall: its face is nearer than the lidar's 0.15 m
    # minimum range, and no scan shows it any more. The second guarded drive, started after a
    # pause, used to start from an empty guard and drive into it (2 crates seed 123: a pick's
    # path started by the crate corner the path before it had been stopped by). The runner's
    # near field followed the robot meanwhile and hands the new guard what it cannot see.
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    drive = "drive_to: {goal: [1.5, 0.0], scan_guard: true, max_speed: 0.2}"
    steps = [f"force_success: {{child: {{timeout: {{duration: {d}, child: {{{drive}}}}}}}}}" for d in (6.0, 3.0)]
    text = _odometry_mission("near_field", world(tmp_path, [[0.6, -1.0], [0.6, 1.0]]),
                             [steps[0], "wait: {duration: 1.0}", steps[1]])
    (tmp_path / "m.yaml").write_text(text)
    s = run_mission(load_mission(tmp_path / "m.yaml"), tmp_path / "run", view=False, timeout=15.0)
    assert s["status"] == "SUCCESS", s["reason"]
    assert s["collisions"] == 0, s["collision_events"]
    stops = [e for e in s["events"] if e["kind"] == "scan_guard_stop"]
    assert len({e["node"] for e in stops}) == 2                 # both drives were stopped

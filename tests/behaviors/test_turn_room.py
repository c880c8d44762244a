"""Room to turn with a crate on the tines (plugins.control.turn_room, follow_plan): the crate
sticks out ahead and hides what it would swing into from the lidar, so a turn on the spot where
the map shows no room for its swing backs up first, straight, to where it does.

Obstacle arena seed 132 lost its run this way: a re-plan 2 s after a path that had started in
a tight place (next to the crate's old cells) set off the other way round a box; the robot turned
137 degrees where the map showed 0.27 m of room and the crate's far corner reaches 0.25 m."""

from __future__ import annotations

import math

import numpy as np

from botlab.plugins.control import Load, room_to_turn, turn_clear
from botlab.plugins.control.pursuit import ObstacleMap

#: The crate on the tines as lift_crate leaves it: centre 0.165 m ahead, 0.15 m square.
CRATE = Load.box((0.165, 0.0, 0.0), 0.075)
RES = 0.025


def _wall_map(wall_y: float, x_from: float, x_to: float) -> ObstacleMap:
    """Distances to one row of obstacle cells at y = wall_y from x_from to x_to [m]."""
    from botlab.plugins.planning import obstacle_distance
    origin = (-2.0, -2.0)
    cells = np.full((160, 160), -100, np.int8)
    row = int((wall_y - origin[1]) / RES)
    cells[row, int((x_from - origin[0]) / RES):int((x_to - origin[0]) / RES) + 1] = 100
    return ObstacleMap(obstacle_distance(cells, RES, unknown_is_obstacle=False), origin, RES)


def test_a_turn_is_clear_only_where_the_crates_swing_misses_the_wall():
    wall = _wall_map(0.22, 0.05, 1.0)             # 0.22 m to the left, along the robot
    assert turn_clear(CRATE, (0.4, 0.0, 0.0), -math.pi / 2, wall, 0.025)       # swings right, away
    assert not turn_clear(CRATE, (0.4, 0.0, 0.0), math.pi / 2, wall, 0.025)    # swings left into it
    assert turn_clear(CRATE, (0.4, 0.0, 0.0), 0.05, wall, 0.025)               # a small correction
    assert turn_clear(CRATE, (0.4, -0.1, 0.0), math.pi, wall, 0.025)           # 0.32 m from it


def test_room_to_turn_backs_up_past_the_walls_end_and_not_through_a_wall_behind():
    wall = _wall_map(0.22, 0.5, 1.0)
    d = room_to_turn(CRATE, (0.45, 0.0, 0.0), (-0.5, 0.6), wall, 0.025, 0.1, 0.3)
    assert d is not None and 0.05 < d < 0.25
    assert room_to_turn(CRATE, (0.45, 0.0, 0.0), (0.45, -0.6), wall, 0.025, 0.1, 0.3) == 0.0   # turns right
    assert room_to_turn(CRATE, (0.45, 0.0, 0.0), (-0.5, 0.6), wall, 0.025, 0.1, 0.05) is None  # not far enough
    boxed = _wall_map(0.22, -1.0, 1.0)              # the wall runs on behind: no room anywhere back
    assert room_to_turn(CRATE, (0.45, 0.0, 0.0), (-0.5, 0.6), boxed, 0.025, 0.1, 0.3) is None


# --- on the simulator: lift a crate beside a wall, then drive to a goal behind-left ------------

WORLD = """\
world: turn_room
wall_thickness: 0.02
start: [0.0, 0.0, 0.0]
walls:
  - polyline: [[-1.2, -1.0], [1.5, -1.0], [1.5, 1.2], [-1.2, 1.2], [-1.2, -1.0]]
  - polyline: [[0.5, 0.22], [1.1, 0.22]]
crates:
  - {id: 5, pose: [0.6, 0.0, 3.14159]}
"""


def _lift_then_drive_behind(tmp_path):
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    from botlab.plugins.mapping import OccupancyGrid
    from botlab.sim2d import load_world
    from botlab.sim2d.world import rasterize
    (tmp_path / "w.yaml").write_text(WORLD)
    origin = (-1.5, -1.5)
    occ = rasterize(load_world(tmp_path / "w.yaml"), (120, 130), origin, RES)
    OccupancyGrid.from_cells(np.where(occ > 0, 100, -100).astype(np.int8), RES, origin).save(tmp_path / "w.map")
    steps = ["set_blackboard: {key: /target_crate, value: 5}",
             "set_blackboard: {key: /crates, value: {}}         # no estimate: the fork's geometry",
             "lower_fork: {}", "insert_fork: {distance: 0.435}", "lift_crate: {}",
             "plan_path: {goal: [-0.5, 0.6], robot_radius: 0.28}",
             "follow_plan: {robot_radius: 0.28, tolerance: 0.08, scan_guard: false}"]
    text = "\n".join([
        "mission: turn_room", f"robot: {{world: {tmp_path / 'w.yaml'}, seed: 1}}", "plugins:",
        "  odo: {use: gyrodometry}", "tree:", "  parallel:", "    policy: success_on_one", "    children:",
        "      - odometry: {plugin: odo}",
        f"      - localize: {{map: {tmp_path / 'w.map'}, remap: {{pose: /mcl_pose}}}}   # the map; odometry's pose",
        "      - sequence:", "          memory: true", "          children:",
        *[f"            - {s}" for s in steps]]) + "\n"
    (tmp_path / "m.yaml").write_text(text)
    return run_mission(load_mission(tmp_path / "m.yaml"), tmp_path / "run", view=False, timeout=40.0)


def test_follow_plan_backs_up_before_swinging_the_crate_round_beside_a_wall(tmp_path):
    s = _lift_then_drive_behind(tmp_path)
    assert s["status"] == "SUCCESS", s["reason"]
    assert s["collisions"] == 0, s["collision_events"]
    backs = [e for e in s["events"] if e["kind"] == "turn_room_backoff"]
    assert backs and 0.05 <= backs[0]["distance_m"] <= 0.3
    assert next(c for c in s["crates"] if c["id"] == 5)["carried"]


def test_turning_where_it_stands_swings_the_crate_into_the_wall(tmp_path, monkeypatch):
    from botlab.behaviors.nodes import explore
    monkeypatch.setattr(explore, "TURN_ROOM_MAX_BACKOFFS", 0)
    s = _lift_then_drive_behind(tmp_path)
    assert s["collisions"] > 0

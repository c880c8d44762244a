"""Stacking leaves on the simulator, seen only through the camera: lift_crate notices a lift that
comes up empty (and the retry around it backs off and tries again), place_on sets a carried
crate on another one; the top-down picture shows the stack."""

from __future__ import annotations

import math
from pathlib import Path

from botlab.behaviors.mission import load_mission
from botlab.behaviors.runner import run_mission

ROOT = Path(__file__).resolve().parents[2]

WORLD = """\
world: two_crates
start: [0.0, 0.0, 0.0]
walls:
  - polyline: [[-1.5, -1.5], [1.5, -1.5], [1.5, 1.5], [-1.5, 1.5], [-1.5, -1.5]]
crates:
  - {id: 4, pose: [0.6, 0.35, 3.0]}
  - {id: 5, pose: [0.6, -0.5, 3.1]}
"""

SERVICES = """\
robot: {{world: {world}, seed: 2, camera_rate: 5.0}}
plugins:
  fused: {{use: gyrodometry}}
tree:
  parallel:
    policy: success_on_one
    children:
      - odometry: {{plugin: fused}}
      - track_crates: {{}}
      - sequence:
          memory: true
          children:
            - wait: {{duration: 1.0}}
"""


def run(tmp_path, steps: str) -> dict:
    (tmp_path / "w.yaml").write_text(WORLD)
    text = "mission: stacking\n" + SERVICES.format(world=tmp_path / "w.yaml") + steps
    (tmp_path / "m.yaml").write_text(text)
    return run_mission(load_mission(tmp_path / "m.yaml"), tmp_path / "run", view=False)


def test_a_lift_that_comes_up_empty_fails_and_the_retry_backs_off_each_time(tmp_path):
    # The fork goes in only 2 cm, short of the pallet: every lift misses.
    s = run(tmp_path, """\
            - find_crate: {tag_id: 4}
            - retry:
                attempts: 2
                child:
                  selector:
                    memory: true
                    children:
                      - sequence:
                          memory: true
                          children:
                            - lower_fork: {}
                            - align_to_tag: {standoff: 0.2}
                            - insert_fork: {distance: 0.02}
                            - lift_crate: {}
                      - force_failure:
                          child:
                            sequence:
                              memory: true
                              children:
                                - back_off: {distance: 0.15}
                                - lower_fork: {}
""")
    assert s["status"] == "FAILURE"
    missed = [e for e in s["events"] if e["kind"] == "lift_missed"]
    assert len(missed) == 2 and all(e["crate"] == 4 for e in missed)
    crate = next(c for c in s["crates"] if c["id"] == 4)
    assert not crate["carried"] and crate["level"] == 0
    assert s["collisions"] == 0


def test_place_on_sets_the_carried_crate_on_another(tmp_path):
    s = run(tmp_path, """\
            - find_crate: {tag_id: 5}                    # the base: seen, and made the stack
            - set_blackboard: {key: /stack, value: [5]}
            - find_crate: {tag_id: 4}
            - align_to_tag: {standoff: 0.2}
            - lower_fork: {}
            - insert_fork: {distance: 0.11}
            - lift_crate: {}
            - back_off: {distance: 0.15}
            - crate_approach: {of: stack, distance: 0.3}
            - drive_to: {goal: [0.0, -0.3], max_speed: 0.15}
            - place_on: {}
            - back_off: {distance: 0.2}
""")
    assert s["status"] == "SUCCESS", s["reason"]
    top = next(c for c in s["crates"] if c["id"] == 4)
    assert top["level"] == 1 and top["resting_on"] == 5
    assert s["stack"]["crates"] == [5, 4] and s["stack"]["height"] == 2
    placed = [e for e in s["events"] if e["kind"] == "placed"]
    assert placed and placed[0]["level"] == 1
    assert s["collisions"] == 0 and s["dockings"] >= 1


def test_find_crate_turns_the_short_way_round_to_the_lookouts_heading():
    # After a drive to a lookout, the search turn starts towards the obstacle the lookout faces.
    import math

    from botlab import hal
    from botlab.behaviors.nodes.base import NodeBuild, RunContext
    from botlab.behaviors.nodes.vision import FindCrate
    from botlab.hal.messages import Pose2D
    keys = {"crates": "/crates", "pose": "/pose", "skip": "/stack", "face": "/lookout", "target": "/target_crate"}
    for face_theta, sign in ((-1.5, -1.0), (1.5, 1.0), (None, 1.0)):      # none: the default way
        with hal.connect("sim", world="empty", seed=1) as robot:
            ctx = RunContext(robot=robot, clock=robot.clock)
            ctx.blackboard.set("/crates", {})
            ctx.blackboard.set("/pose", Pose2D(0, 0.0, 0.0, 0.0))
            if face_theta is not None:
                ctx.blackboard.set("/lookout", Pose2D(0, 0.5, 0.5, face_theta))
            node = FindCrate(NodeBuild("find", "find_crate", {"tag_id": -1, "turn_rate": 0.5, "place": "stack"}, keys,
                                       [], "find"))
            node.setup(context=ctx)
            for _ in range(25):
                node.tick_once()
                robot.step()
            turned = math.remainder(robot.inner.sim.true_pose()[2], 2 * math.pi)
            assert turned * sign > 0.2, (face_theta, turned)


def _stack_leaf(leaf_cls, params, places, crates, **roles):
    """A stacking leaf on a blackboard holding `crates` (id -> (x, y)) and `roles`, in a context
    whose world has `places`."""
    from types import SimpleNamespace

    from botlab.behaviors.nodes.base import NodeBuild, RunContext
    keys = {"crates": "/crates", "stack": "/stack", "carried": "/carried", "exhausted": "/search_exhausted",
            "pose": "/pose", "target": "/target_crate", "goal": "/approach", "map": "/map", "views": "/camera_views",
            "camera": "/camera"}
    ctx = RunContext(robot=None, clock=None)
    ctx.places = places
    ctx.blackboard.set("/crates", {k: SimpleNamespace(x=x, y=y, theta=0.0, last_seen=float(k))
                                   for k, (x, y) in crates.items()})
    for role, value in roles.items():
        ctx.blackboard.set(keys[role], value)
    # the built-in plugins its spec chooses (the A* planner, say), with their defaults
    from botlab.behaviors.registry import Registry
    from botlab.behaviors.specs import declared_spec
    builtins = Registry.default().plugins
    spec = declared_spec(leaf_cls)
    plugin_defaults = {name: (builtins[c.default], {q.name: q.default for q in builtins[c.default].params})
                       for name, c in (spec.plugins if spec else {}).items()}
    defaults = {q.name: q.default for q in spec.params} if spec else {}
    leaf = leaf_cls(NodeBuild("leaf", "leaf", {**defaults, **params}, keys, [], "leaf",
                              plugin_defaults=plugin_defaults))
    leaf.setup(context=ctx)
    return leaf, ctx


def test_a_crate_standing_at_the_stack_place_is_the_stack_and_the_stack_is_complete_when_all_are_in_it():
    from py_trees.common import Status

    from botlab.behaviors.nodes.forklift import StackComplete, stacked_ids
    places = {"stack": (0.7, 0.0, 0.0)}
    leaf, ctx = _stack_leaf(StackComplete, {"count": None, "place": "stack"}, places, {1: (0.5, 0.0), 2: (0.705, 0.0)})
    assert stacked_ids(leaf, leaf.place) == [2]                    # the course's crate 2 is the base
    assert leaf.update() == Status.FAILURE and "crate 1 not in the stack" in leaf.feedback_message
    ctx.blackboard.set("/stack", [1])                               # crate 1 placed on it
    assert stacked_ids(leaf, leaf.place) == [2, 1]
    assert leaf.update() == Status.FAILURE and "still looking" in leaf.feedback_message
    ctx.blackboard.set("/search_exhausted", True)
    assert leaf.update() == Status.SUCCESS
    counted, _ = _stack_leaf(StackComplete, {"count": 3, "place": "stack"}, places, {1: (0.7, 0.0), 2: (0.7, 0.0)})
    assert counted.update() == Status.FAILURE and "2 of 3 crates" in counted.feedback_message
    carried, _ = _stack_leaf(StackComplete, {"count": None, "place": "stack"}, places, {1: (0.69, 0.01)},
                             carried={"id": 1, "offset": [0.165, 0.0, 3.14]})
    assert stacked_ids(carried, carried.place) == []               # a carried crate is never in the stack


def test_the_approach_pose_moves_along_its_line_when_another_crate_blocks_it():
    import math

    from py_trees.common import Status

    from botlab.behaviors.nodes.vision import CrateApproach
    from botlab.hal.messages import Pose2D
    from botlab.plugins.mapping import OccupancyGrid
    grid = OccupancyGrid(width=160, height=160, resolution=0.025, origin=(-2.0, -2.0))
    grid.cells[:] = -50
    # crate 1 at the origin, pallet towards +x; another crate stands 0.425 m in front of it, where
    # the approach pose at 0.35 m from the pallet face would be
    for cx in (0.0, 0.6):
        ix, iy = grid.world_to_cell(cx, 0.0)
        grid.cells[iy - 3:iy + 4, ix - 3:ix + 4] = 100
    params = {"of": "target", "distance": 0.35, "place": "stack", "crate_size": 0.15, "robot_radius": 0.13,
              "min_distance": 0.25}
    leaf, ctx = _stack_leaf(CrateApproach, params, {}, {1: (0.0, 0.0)}, target=1, map=grid,
                            pose=Pose2D(0, 1.5, 1.5, 0.0))
    assert leaf.update() == Status.SUCCESS
    goal = ctx.blackboard.get("/approach")
    assert abs(goal.y) < 1e-9 and math.isclose(goal.theta, math.pi)      # still on the pallet's line, facing it
    assert 0.075 + 0.25 <= goal.x <= 0.6 - 0.075 - 0.13                 # between the crates, clear of both
    assert "along the line" in leaf.feedback_message
    free, fctx = _stack_leaf(CrateApproach, params, {}, {1: (0.0, 0.0)}, target=1, pose=Pose2D(0, 1.5, 1.5, 0.0))
    assert free.update() == Status.SUCCESS and math.isclose(fctx.blackboard.get("/approach").x, 0.425)


def test_the_pose_short_of_the_stack_leaves_room_for_the_carried_crate_to_turn():
    # The robot turns at the pose short of the stack with the crate ahead of it on the tines
    # (its far corner 0.25 m from the robot's centre): an obstacle 0.21 m beside the pose clears
    # the robot (0.13 m) but not the crate. Seed 132 of the obstacle arenas touched one so, four
    # times, carrying its last crate.
    from py_trees.common import Status

    from botlab import hal
    from botlab.behaviors.nodes.vision import CrateApproach
    from botlab.hal.messages import Pose2D
    from botlab.plugins.mapping import OccupancyGrid
    from botlab.plugins.planning import obstacle_distance
    grid = OccupancyGrid(width=160, height=160, resolution=0.025, origin=(-2.0, -2.0))
    grid.cells[:] = -50
    (c0, r0), (c1, r1) = grid.world_to_cell(0.44, 0.225), grid.world_to_cell(0.59, 0.375)
    grid.cells[r0:r1, c0:c1] = 100
    params = {"of": "stack", "distance": 0.35, "place": "stack", "crate_size": 0.15, "robot_radius": 0.13,
              "min_distance": 0.25}
    leaf, ctx = _stack_leaf(CrateApproach, params, {"stack": (0.0, 0.0, 0.0)}, {}, map=grid,
                            carried={"id": 1, "offset": [0.165, 0.0, math.pi]}, pose=Pose2D(0, 1.5, 0.0, 0.0))
    ctx.robot = hal.make("sim", world="empty")
    assert leaf.update() == Status.SUCCESS
    goal = ctx.blackboard.get("/approach")
    dist = obstacle_distance(grid.cells, grid.resolution, unknown_is_obstacle=False)
    ix, iy = grid.world_to_cell(goal.x, goal.y)
    swept = math.hypot(0.165 + 0.075, 0.075)
    assert abs(goal.y) < 1e-9 and goal.x > 0.515                      # on the line, farther out
    assert dist[iy, ix] > swept + (0.13 - ctx.robot.info.body_radius)
    assert "along the line" in leaf.feedback_message


def _approach_with_a_crate_on_the_line(stack_crates, box, pose):
    """crate_approach `of: stack` on a map with a 0.15 m crate at `box` (x, y), carrying crate 9."""
    from botlab import hal
    from botlab.behaviors.nodes.vision import CrateApproach
    from botlab.plugins.mapping import OccupancyGrid
    grid = OccupancyGrid(width=160, height=160, resolution=0.025, origin=(-1.0, -1.0))
    grid.cells[:] = -50
    (c0, r0), (c1, r1) = grid.world_to_cell(box[0] - 0.075, box[1] - 0.075), grid.world_to_cell(box[0] + 0.075, box[1] + 0.075)
    grid.cells[r0:r1 + 1, c0:c1 + 1] = 100
    params = {"of": "stack", "distance": 0.3, "place": "stack", "crate_size": 0.15, "robot_radius": 0.13,
              "min_distance": 0.25}
    leaf, ctx = _stack_leaf(CrateApproach, params, {"stack": (1.2, 1.2, 0.0)}, stack_crates, map=grid, pose=pose,
                            carried={"id": 9, "offset": [0.165, 0.0, math.pi]}, stack=list(stack_crates))
    ctx.robot = hal.make("sim", world="empty")
    return leaf, ctx, grid


def _clear_for_the_crate(grid, goal) -> bool:
    from botlab.plugins.planning import obstacle_distance
    dist = obstacle_distance(grid.cells, grid.resolution, unknown_is_obstacle=False)
    ix, iy = grid.world_to_cell(goal.x, goal.y)
    return dist[iy, ix] > math.hypot(0.165 + 0.075, 0.075) + 0.03


def _on_the_line_of(target, goal) -> bool:
    """Whether the robot pose `goal` stands on the line place_on drives in along to `target`."""
    from botlab.behaviors.nodes.forklift import place_pose
    far = place_pose(target, (0.165, 0.0), 0.3)
    near = place_pose(target, (0.165, 0.0), 0.0)
    ux, uy = far[0] - near[0], far[1] - near[1]
    across = abs(ux * (goal.y - near[1]) - uy * (goal.x - near[0])) / math.hypot(ux, uy)
    return across < 1e-6 and abs(math.remainder(goal.theta - far[2], 2 * math.pi)) < 1e-6


def test_a_crate_on_the_line_to_the_floor_place_sends_the_approach_round_to_another_side():
    # Seed 113 of the 5-crate cell: a crate 0.6 m from the stack place stood right on the line
    # from the place to the robot. Every pose of that line was inside the clearance, and the
    # mission tried the same line 30 times. The floor place can be approached from any heading.
    from py_trees.common import Status

    from botlab.behaviors.nodes.forklift import stack_target
    from botlab.hal.messages import Pose2D
    robot = Pose2D(0, 0.76, 1.98, 2.8)
    leaf, ctx, grid = _approach_with_a_crate_on_the_line({}, (1.02, 1.79), robot)
    assert leaf.update() == Status.SUCCESS
    goal = ctx.blackboard.get("/approach")
    assert _clear_for_the_crate(grid, goal), goal
    assert "from the stack's side at" in leaf.feedback_message
    # place_on, started where the path ends, sets the crate down from that same side
    ctx.blackboard.set("/pose", Pose2D(0, goal.x, goal.y, goal.theta))
    assert _on_the_line_of(stack_target(leaf, leaf.place), goal)


def test_a_stack_on_a_crate_is_approached_on_its_pallet_face_only():
    # The chassis reaches over the bottom crate's footprint as the carried crate comes over the
    # stack; only the pallet lets it. A first version let the approach take another face when
    # the pallet face's line was crowded: from there the robot pushed the stack 0.13 m off the
    # place (3 crates seed 103). A box beside the line leaves no pose where the carried crate
    # can turn, so the pose keeps the robot's own clearance, on the same line.
    from py_trees.common import Status

    from botlab.behaviors.nodes.forklift import stack_target
    from botlab.hal.messages import Pose2D
    robot = Pose2D(0, 1.2, 1.9, -1.5)                                   # on the stack's +y side
    leaf, ctx, grid = _approach_with_a_crate_on_the_line({1: (1.2, 1.2)}, (1.72, 1.42), robot)
    assert leaf.update() == Status.SUCCESS
    goal = ctx.blackboard.get("/approach")
    assert abs(goal.y - 1.2) < 1e-6 and goal.x > 1.6                    # the pallet (+x) face's line
    assert "side" not in leaf.feedback_message
    ctx.blackboard.set("/pose", Pose2D(0, goal.x, goal.y, goal.theta))
    assert _on_the_line_of(stack_target(leaf, leaf.place), goal)
    assert stack_target(leaf, leaf.place)[2] == 0.0                      # whatever side the robot is on


def test_the_stack_is_where_its_best_known_crate_says_not_its_last_sighting():
    # 3 crates seed 103: one sighting of the top crate from afar, its tag's pose flipped, came
    # last; the next crate went to the stack's far side and the chassis pushed the stack off
    # the place. The base, seen 167 times, knew better.
    import numpy as np

    from botlab.behaviors.nodes.forklift import StackComplete, stack_target
    from botlab.plugins.vision.tracking import CrateEstimate
    leaf, ctx = _stack_leaf(StackComplete, {"count": None, "place": "stack"}, {"stack": (1.2, 1.2, 0.0)}, {},
                            stack=[2, 1])
    base = CrateEstimate(2, np.array([1.19, 1.19, 2.68]), np.diag([1e-5, 1e-5, 1e-4]), 127.0, sightings=167)
    flipped = CrateEstimate(1, np.array([1.07, 1.26, -0.75]), np.diag([4e-4, 4e-4, 2.5e-3]), 127.4)
    ctx.blackboard.set("/crates", {2: base, 1: flipped})
    assert stack_target(leaf, leaf.place) == (1.19, 1.19, 2.68)


def test_frames_taken_with_a_crate_on_the_tines_are_no_views():
    # The carried crate stands a centimetre before the lens and fills the image: such a frame
    # shows no face of any obstacle, and must not count as having shown one to the search.
    from botlab import hal
    from botlab.behaviors.nodes.vision import TrackCrates
    from botlab.hal.messages import Pose2D
    with hal.connect("sim", world="crates:seed=3,crates=1", seed=3, camera_rate=5.0) as robot:
        leaf, ctx = _stack_leaf(TrackCrates, {}, {}, {})
        ctx.robot = robot
        for k, carried in enumerate((None, None, {"id": 1, "offset": [0.165, 0.0, math.pi]})):
            for _ in range(int(0.25 / robot.info.period)):      # a new frame (5 Hz)
                robot.drive(0.0, 1.0)
                robot.step()
            frame = robot.camera()
            ctx.blackboard.set("/camera", frame)
            ctx.blackboard.set("/pose", Pose2D(frame.utime, 1.0, 1.0, 0.5 * k))
            ctx.blackboard.set("/carried", carried)
            leaf.update()
        assert len(ctx.blackboard.get("/camera_views")) == 2


def test_the_carried_crates_estimate_moves_with_the_robot_and_stays_where_it_is_set_down():
    # every tick, frame or not: the crate is let go between two frames
    from botlab.behaviors.nodes.vision import TrackCrates
    from botlab.hal.messages import Pose2D
    from botlab.plugins.vision.tracking import CrateTracker
    leaf, ctx = _stack_leaf(TrackCrates, {}, {}, {})
    leaf.tracker = CrateTracker()
    leaf.tracker.observe(4, (0.4, 0.0, math.pi), (0.0, 0.0, 0.0), t=0.0)
    ctx.blackboard.set("/carried", {"id": 4, "offset": [0.165, 0.0, math.pi]})
    for x in (0.2, 0.5, 0.8):
        ctx.blackboard.set("/pose", Pose2D(0, x, 1.0, math.pi / 2))
        leaf.update()
    ctx.blackboard.set("/carried", None)                  # set down at (0.8, 1.165)
    ctx.blackboard.set("/pose", Pose2D(0, 0.8, 0.7, math.pi / 2))
    leaf.update()
    crate = ctx.blackboard.get("/crates")[4]
    assert math.hypot(crate.x - 0.8, crate.y - 1.165) < 1e-9


def test_the_courses_set_up_stacks_the_first_crate_on_the_one_already_at_the_stack_place(tmp_path):
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    mission = load_mission(ROOT / "missions" / "stack_crates.yaml")
    summary = run_mission(mission, tmp_path, view=False,
                          robot_options={"world": str(ROOT / "sim2d" / "events" / "arenas" / "course_stack.yaml")})
    assert summary["status"] == "SUCCESS", summary.get("reason")
    assert summary["stack"]["crates"] == [2, 1] and summary["stack"]["distance_to_place_m"] < 0.05
    # the pose is SLAM's: at the end within 5 cm and 0.03 rad of the truth
    assert summary["pose_error_m"] < 0.05 and abs(summary["heading_error_rad"]) < 0.03


def _box_grid(cy: float = 0.75, unknown_beyond: float | None = None):
    """A 4 m x 4 m map, free but for a 0.2 m box (no tag on it) at (1.0, cy); with
    `unknown_beyond`, the cells above that y [m] not mapped yet."""
    from botlab.plugins.mapping import OccupancyGrid
    grid = OccupancyGrid(width=160, height=160, resolution=0.025, origin=(-1.0, -1.0))
    grid.cells[:] = -50
    ix, iy = grid.world_to_cell(1.0, cy)
    grid.cells[iy - 4:iy + 4, ix - 4:ix + 4] = 100
    if unknown_beyond is not None:
        grid.cells[grid.world_to_cell(0.0, unknown_beyond)[1]:, :] = 0
    return grid


def _lookout(**params):
    from botlab import hal
    from botlab.behaviors.nodes.vision import CrateLookout
    from botlab.hal.messages import Pose2D
    params = {"distance": 0.55, "max_extent": 0.35, "explained_radius": 0.25, "robot_radius": 0.13, **params}
    leaf, ctx = _stack_leaf(CrateLookout, params, {}, {}, pose=Pose2D(0, 0.0, 0.0, 0.0))
    leaf.keys["goal"] = "/lookout"
    ctx.robot = hal.make("sim", world="empty")               # its footprint: the lookout's clearance
    return leaf, ctx


def test_an_obstacle_whose_centre_moves_on_the_growing_map_is_looked_at_all_round_once():
    # No camera log: each lookout sent counts as a full turn there, showing the faces within 60
    # degrees of it; three show all of them, 120 degrees apart, and the box's centre jittering
    # by 4 cm on the map neither makes it a new obstacle nor opens a sliver to look at again.
    from py_trees.common import Status

    from botlab.hal.messages import Pose2D
    leaf, ctx = _lookout()
    statuses, bearings = [], []
    for i in range(6):
        ctx.blackboard.set("/map", _box_grid(0.76 if i % 2 == 0 else 0.72))
        status = leaf.update()
        statuses.append(status)
        if status == Status.SUCCESS:
            goal = ctx.blackboard.get("/lookout")
            bearings.append(math.degrees(math.atan2(goal.y - 0.75, goal.x - 1.0)))
            ctx.blackboard.set("/pose", Pose2D(0, goal.x, goal.y, goal.theta))
    assert statuses[:3] == [Status.SUCCESS] * 3 and set(statuses[3:]) == {Status.FAILURE}
    assert ctx.blackboard.get("/search_exhausted") is True
    assert -150 < bearings[0] < -100                              # first the side facing the robot
    gaps = sorted((b - a) % 360 for a, b in zip(bearings, bearings[1:] + bearings[:1]))
    assert all(90 <= g <= 150 for g in gaps), bearings            # then round it, ~120 degrees apart


def test_the_faces_the_camera_showed_on_the_way_are_not_looked_at_again():
    # The camera saw the box from the robot's side on the way (a view log of a turn on the spot at
    # the origin): the first lookout is on its far side, not in front of the robot.
    from py_trees.common import Status

    from botlab.plugins.exploration.views import ViewLog
    leaf, ctx = _lookout()
    views = ViewLog(half_fov=math.atan2(320, 500))
    at = (0.55, 0.45)                                             # 0.55 m from the box
    for k in range(64):
        views.add(*at, k * 0.1)
    ctx.blackboard.set("/camera_views", views)
    ctx.blackboard.set("/map", _box_grid())
    assert leaf.update() == Status.SUCCESS
    goal = ctx.blackboard.get("/lookout")
    seen_from = math.degrees(math.atan2(at[1] - 0.75, at[0] - 1.0))
    looks_from = math.degrees(math.atan2(goal.y - 0.75, goal.x - 1.0))
    assert abs((looks_from - seen_from + 180) % 360 - 180) >= 100, (seen_from, looks_from)
    assert "67% of its faces not shown yet" in leaf.feedback_message


def test_a_lookout_is_a_spot_the_path_to_it_can_reach():
    # Beyond y = 1.0 the map is unknown. With unknown: obstacle (as the plan_path that takes the
    # robot there) no lookout is sent there: each one sent has a path. With unknown: free the
    # far side of the box is looked at too.
    from py_trees.common import Status

    from botlab.behaviors.nodes.explore import _plan
    from botlab.hal.messages import Pose2D
    for unknown, far_side in (("obstacle", False), ("free", True)):
        leaf, ctx = _lookout(unknown=unknown)
        ctx.blackboard.set("/map", _box_grid(unknown_beyond=1.0))
        goals = []
        while leaf.update() == Status.SUCCESS and len(goals) < 6:
            goal = ctx.blackboard.get("/lookout")
            assert _plan(leaf, (goal.x, goal.y))[0] is not None, (unknown, goal)
            goals.append(goal)
            ctx.blackboard.set("/pose", Pose2D(0, goal.x, goal.y, goal.theta))
        assert goals and any(g.y > 1.0 for g in goals) == far_side, (unknown, [(g.x, g.y) for g in goals])


def test_no_lookout_is_sent_where_an_obstacle_standing_against_the_box_hides_it():
    # A 0.1 m box 5 cm east of a 0.3 m one (seed 132 of the obstacle arenas): the small box's
    # faces towards the big one show from no spot, and none is offered there (three such spots
    # were sent in a row, each view from there hidden, the faces never shown); its other side is.
    from botlab.behaviors.nodes.vision import _Looked
    from botlab.plugins.exploration import small_obstacles
    from botlab.plugins.exploration.views import segment_blocked
    from botlab.plugins.mapping import OccupancyGrid
    grid = OccupancyGrid(width=160, height=160, resolution=0.025, origin=(-1.0, -1.0))
    grid.cells[:] = -50
    for (xa, ya), (xb, yb) in (((0.55, 0.6), (0.85, 0.9)), ((0.95, 0.7), (1.05, 0.8))):
        (c0, r0), (c1, r1) = grid.world_to_cell(xa, ya), grid.world_to_cell(xb, yb)
        grid.cells[r0:r1, c0:c1] = 100
    leaf, ctx = _lookout()
    small = min(small_obstacles(grid.cells, grid.origin, grid.resolution), key=lambda b: b.extent)
    assert math.isclose(small.x, 1.0, abs_tol=0.02)
    hidden = segment_blocked(grid, spare=0.1)
    for bearing in (math.pi, math.radians(160), math.radians(-160)):       # behind the big box
        spots = list(leaf._spots(grid, small, bearing, _Looked(small.x, small.y), {}))
        assert not spots, [(round(x, 2), round(y, 2), hidden(x, y, small.x, small.y)) for x, y, _ in spots]
    assert list(leaf._spots(grid, small, 0.0, _Looked(small.x, small.y), {}))


def test_the_crate_on_the_tines_keeps_off_the_walls_on_its_way_to_the_stack(monkeypatch):
    # 3 crates, seed 110: the first crate is picked 0.33 m from the east wall, and the path to
    # the stack, with the robot's clearance (0.13 m), runs toward the wall before it turns: the
    # crate, 0.24 m ahead of the centre and hiding the wall from the lidar, touched it at t=21.4 s.
    # The carrying leg's path keeps the circle the crate sweeps (carry_radius) clear. The counter-
    # case runs as the failure did: follow_plan's room to turn (test_turn_room.py) and the map's
    # forgetting of the lifted crate's cells (test_slam.py) came later and also spare this seed.
    from botlab.behaviors.compete.batch import plan_batch
    from botlab.behaviors.compete.episode import run_episode

    def first_carry(*sets):
        plan = plan_batch("stack", None, worlds=["crates:crates=3"], seeds="110", sets=list(sets) or None,
                          traces="none", time_limit_s=30.0)
        return run_episode(plan.episodes[0])["metrics"]

    from botlab.behaviors.nodes import explore
    m = first_carry()
    assert m["crates_carried"] >= 1 and m["collisions"] == 0
    from botlab.behaviors.nodes import slam as slam_nodes
    monkeypatch.setattr(explore, "TURN_ROOM_MAX_BACKOFFS", 0)
    monkeypatch.setattr(slam_nodes, "forget_box", lambda *a, **k: 0)
    assert first_carry("carry_radius=0.13")["collisions"] > 0    # the robot's clearance only

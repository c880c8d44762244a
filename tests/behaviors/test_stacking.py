"""Stacking leaves on the simulator, seen only through the camera: lift_crate notices a lift that
comes up empty (and the retry around it backs off and tries again), place_on sets a carried
crate on another one; the top-down picture shows the stack."""

from __future__ import annotations

from behaviors.mission import load_mission
from behaviors.runner import run_mission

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

    import hal
    from behaviors.nodes.base import NodeBuild, RunContext
    from behaviors.nodes.vision import FindCrate
    from hal.messages import Pose2D
    keys = {"crates": "/crates", "pose": "/pose", "skip": "/stack", "face": "/lookout", "target": "/target_crate"}
    for face_theta, sign in ((-1.5, -1.0), (1.5, 1.0), (None, 1.0)):      # none: the default way
        with hal.connect("sim", world="empty", seed=1) as robot:
            ctx = RunContext(robot=robot, clock=robot.clock)
            ctx.blackboard.set("/crates", {})
            ctx.blackboard.set("/pose", Pose2D(0, 0.0, 0.0, 0.0))
            if face_theta is not None:
                ctx.blackboard.set("/lookout", Pose2D(0, 0.5, 0.5, face_theta))
            node = FindCrate(NodeBuild("find", "find_crate", {"tag_id": -1, "turn_rate": 0.5}, keys, [], "find"))
            node.setup(context=ctx)
            for _ in range(25):
                node.tick_once()
                robot.step()
            turned = math.remainder(robot.inner.sim.true_pose()[2], 2 * math.pi)
            assert turned * sign > 0.2, (face_theta, turned)

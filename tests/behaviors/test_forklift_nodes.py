"""Fork leaves: lift a crate with insert_fork + raise_fork, set it down, back off; a lift above
the fork's range fails with the reason."""

from __future__ import annotations

import pytest

from botlab.behaviors.mission import load_mission
from botlab.behaviors.runner import run_mission

WORLD = """\
world: one_crate
start: [0.0, 0.0, 0.0]
walls:
  - polyline: [[-1, -1], [2, -1], [2, 1], [-1, 1], [-1, -1]]
crates:
  - {id: 5, pose: [0.6, 0.0, 3.14159]}
"""


def run(tmp_path, tree):
    (tmp_path / "w.yaml").write_text(WORLD)
    (tmp_path / "m.yaml").write_text(f"mission: fork\nrobot: {{world: {tmp_path / 'w.yaml'}, seed: 1}}\ntree:\n{tree}")
    return run_mission(load_mission(tmp_path / "m.yaml"), tmp_path / "run", view=False)


def test_insert_raise_carry_lower_and_back_off(tmp_path):
    s = run(tmp_path, """\
  sequence:
    memory: true
    children:
      - lower_fork: {}
      - insert_fork: {distance: 0.41}
      - raise_fork: {height: carry}
      - back_off: {distance: 0.3}
      - lower_fork: {}
      - back_off: {distance: 0.2}
""")
    assert s["status"] == "SUCCESS", s["reason"]
    crate = s["crates"][0]
    assert crate["id"] == 5 and not crate["carried"] and crate["level"] == 0
    assert crate["pose"][0] == pytest.approx(0.6 - 0.3, abs=0.03)   # carried 0.3 m back, set down
    assert s["collisions"] <= 1          # the chassis may touch the crate face as the fork slides in


def test_a_lift_above_the_range_fails_with_the_reason(tmp_path):
    s = run(tmp_path, "  set_fork: {height: 0.9}\n")
    assert s["status"] == "FAILURE"
    assert "outside the fork's range" in s["reason"]


def test_a_blocked_insert_fails_after_its_timeout(tmp_path):
    s = run(tmp_path, "  insert_fork: {distance: 1.5, timeout: 5.0}\n")
    assert s["status"] == "FAILURE" and "blocked" in s["reason"]


def test_back_off_stops_short_of_a_wall_behind_it_seen_by_the_lidar(tmp_path):
    # the wall behind the start is 1 m away (x = -1): a 1.5 m back-off would hit it
    s = run(tmp_path, "  back_off: {distance: 1.5, speed: 0.15, timeout: 20.0}\n")
    assert s["status"] == "SUCCESS", s["reason"]
    assert s["collisions"] == 0
    assert any(e["kind"] == "rear_blocked" for e in s.get("events", []))
    gap = (s["true_pose"][0] - 0.10) - (-1.0 + 0.015)     # rear of the 0.1 m body to the wall's face
    assert 0.02 < gap < 0.15                              # short of the wall, not far from it


def test_the_room_behind_the_body_is_the_nearest_return_in_its_swept_strip():
    import math
    from types import SimpleNamespace

    import numpy as np

    from botlab.behaviors.nodes.forklift import free_behind
    scan = SimpleNamespace(ranges=np.array([0.5, 0.3, 0.0, 0.25]),
                           thetas=np.array([math.pi, math.pi - 0.2, math.pi, 0.0]))   # behind, behind-left, none, ahead
    # behind-left: (0.3 cos(pi-0.2), 0.3 sin(pi-0.2)) = (-0.294, 0.0596): the 0.1 m body reaches it
    # after 0.294 - sqrt(0.01 - 0.0596^2) = 0.214 m; straight behind after 0.5 - 0.1 = 0.4 m
    assert free_behind(scan, 0.1) == pytest.approx(0.294 - math.sqrt(0.01 - 0.0596 ** 2), abs=1e-3)
    assert free_behind(SimpleNamespace(ranges=np.array([0.25]), thetas=np.array([0.0])), 0.1) == math.inf
    assert free_behind(None, 0.1) == math.inf

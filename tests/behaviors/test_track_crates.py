"""track_crates: AprilTags in the simulated camera's frames become crate estimates."""

from __future__ import annotations

import math

from botlab.behaviors.mission import load_mission
from botlab.behaviors.runner import run_mission

WORLD = """\
world: two_crates
start: [0.0, 0.0, 0.0]
walls:
  - polyline: [[-1.5, -1.5], [1.5, -1.5], [1.5, 1.5], [-1.5, 1.5], [-1.5, -1.5]]
crates:
  - {id: 3, pose: [0.8, 0.1, 3.14159]}
  - {id: 8, pose: [0.1, 0.9, -1.5708]}
"""


def test_crates_seen_while_turning_are_estimated_in_the_map(tmp_path):
    (tmp_path / "w.yaml").write_text(WORLD)
    (tmp_path / "m.yaml").write_text(f"""\
mission: track
robot: {{world: {tmp_path / 'w.yaml'}, seed: 2, camera_rate: 5.0}}
plugins:
  fused: {{use: gyrodometry}}       # the wheels' odometry alone drifts 3 % in turns
tree:
  parallel:
    policy: success_on_one
    children:
      - odometry: {{plugin: fused}}
      - track_crates: {{}}
      - turn: {{angle: 3.0, max_turn_rate: 0.4}}
""")
    s = run_mission(load_mission(tmp_path / "m.yaml"), tmp_path / "run", view=False)
    assert s["status"] == "SUCCESS"
    got = {c["id"]: c for c in s["tracked_crates"]}
    assert set(got) == {3, 8}
    for tag, (x, y, th) in {3: (0.8, 0.1, math.pi), 8: (0.1, 0.9, -math.pi / 2)}.items():
        est = got[tag]["pose"]
        print(f"\ncrate {tag}: estimated {est}, true ({x}, {y}, {th:.3f}), {got[tag]['sightings']} sightings")
        assert math.hypot(est[0] - x, est[1] - y) < 0.03
        assert abs(math.remainder(est[2] - th, 2 * math.pi)) < 0.1

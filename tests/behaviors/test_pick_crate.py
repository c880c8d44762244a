"""Find a crate by its tag, align in front of its pallet, slide the fork in and lift it."""

from __future__ import annotations

from botlab.behaviors.mission import load_mission
from botlab.behaviors.runner import run_mission

WORLD = """\
world: pick
start: [0.0, 0.0, 0.0]
walls:
  - polyline: [[-1.5, -1.5], [1.5, -1.5], [1.5, 1.5], [-1.5, 1.5], [-1.5, -1.5]]
crates:
  - {id: 4, pose: [0.3, 0.9, -1.2]}
"""


def test_find_align_insert_and_lift_a_crate_seen_only_by_the_camera(tmp_path):
    (tmp_path / "w.yaml").write_text(WORLD)
    (tmp_path / "m.yaml").write_text(f"""\
mission: pick
robot: {{world: {tmp_path / 'w.yaml'}, seed: 3, camera_rate: 5.0}}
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
            - wait: {{duration: 2.0}}
            - find_crate: {{tag_id: 4}}
            - align_to_tag: {{standoff: 0.2}}
            - lower_fork: {{}}
            - insert_fork: {{distance: 0.11}}        # body front meets the pallet face
            - raise_fork: {{height: carry}}
            - back_off: {{distance: 0.2}}
""")
    s = run_mission(load_mission(tmp_path / "m.yaml"), tmp_path / "run", view=False)
    assert s["status"] == "SUCCESS", s["reason"]
    crate = s["crates"][0]
    print(f"\ncrate after the lift: {crate}")
    assert crate["carried"], "the fork did not take the crate"

"""SLAM end to end in sim: the map and the trajectory error, the kidnapped robot, and replaying
our own recorded runs (LCM logs)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from botlab import hal
from botlab.behaviors.mission import load_mission
from botlab.behaviors.runner import run_mission
from botlab.plugins.mapping import OccupancyGrid
from botlab.plugins.slam import Slam

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def slam_run(tmp_path_factory):
    """missions/slam_maze.yaml with one lap (the full three-lap run is the mission's own test),
    recorded as an LCM log."""
    out = tmp_path_factory.mktemp("slam")
    mission = load_mission(ROOT / "missions" / "slam_maze.yaml")
    summary = run_mission(mission, out, view=False, record=True, timeout=80.0)
    return out, summary


def test_full_slam_maps_the_maze_and_tracks_the_robot(slam_run):
    out, s = slam_run
    print(f"\nfull SLAM (one lap, {s['sim_time_s']:.0f} s): ATE {s['ate']}, map {s['map_accuracy']}")
    assert s["ate"]["rms"] < 0.03
    assert s["map_accuracy"]["precision"] >= 0.95 and s["map_accuracy"]["recall"] >= 0.95
    assert s["collisions"] == 0
    grid = OccupancyGrid.load(out / "map.map")
    assert grid.cells.shape == (800, 800) and (grid.cells > 0).sum() > 500
    assert (out / "map.png").stat().st_size > 1000 and (out / "trajectory.csv").exists()


def test_a_recorded_run_replays_with_slam_and_its_error(slam_run, tmp_path):
    out, _ = slam_run
    result = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "replay", str(out / "run.lcm"), "--slam", "full",
                             "--particles", "500", "--out", str(tmp_path), "--json"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    s = json.loads(result.stdout)
    channels = s["log_summary"]["channels"]
    assert {"LIDAR", "MBOT_ODOMETRY", "MBOT_ENCODERS", "GROUND_TRUTH_POSE"} <= set(channels)
    assert s["log_summary"]["warning_count"] == 0
    assert s["ate"]["rms"] < 0.05 and s["ate"]["n"] > 1000
    assert (tmp_path / "trajectory.png").exists() and (tmp_path / "map.map").exists()


def test_replay_of_a_damaged_log_skips_what_it_cannot_read_and_goes_on(slam_run, tmp_path):
    out, _ = slam_run
    from botlab.hal.lcm import LogReader
    data = bytearray((out / "run.lcm").read_bytes()[:2_000_000])
    middle = [e.offset for e, _ in zip(LogReader(out / "run.lcm").events(), range(3000))][2000]
    data[middle:middle + 4] = b"\x00\x00\x00\x00"          # a corrupted event in the middle
    bad = tmp_path / "damaged.lcm"
    bad.write_bytes(bytes(data[:-7]))                      # and truncated at the end
    result = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "replay", str(bad), "--slam", "mapping",
                             "--out", str(tmp_path / "r"), "--json"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    s = json.loads(result.stdout)
    assert s["log_summary"]["warning_count"] >= 2           # counted, not fatal
    assert s["poses"] > 100


def test_a_map_file_with_the_wrong_cell_count_is_a_clear_error(tmp_path):
    (tmp_path / "bad.map").write_text("0 0 3 2 0.05\n1 2 3\n4 5\n")
    with pytest.raises(ValueError, match=r"bad.map.*header says 3x2 = 6 cells, file has 5"):
        OccupancyGrid.load(tmp_path / "bad.map")


def test_kidnapped_robot_localization_recovers_within_10_s():
    """Localization on the true map; mid-run the robot is carried 1.2 m away and turned."""
    with hal.connect("sim", world="drive_maze", seed=3) as robot:
        grid = OccupancyGrid()
        truth = robot.sim_extras.true_occupancy(grid.cells.shape, grid.origin, grid.resolution)
        rows, cols = np.nonzero(truth)                     # free inside the arena, unknown outside
        grid.cells[rows.min():rows.max() + 1, cols.min():cols.max() + 1] = -60
        grid.cells[truth] = 100
        grid.mark_changed()
        robot.step()
        slam = Slam("localization", grid=grid, particles=10000, rng=np.random.default_rng(1))
        slam.start((0.0, 0.0, 0.0), robot.odometry())
        kidnapped_at, recovered_at = None, None
        robot.drive(0.0, 0.6)                                # turn on the spot, scanning
        while robot.clock.now() < 40.0:
            robot.step()
            odom = robot.odometry()
            slam.add_odometry(odom)
            for scan in robot.scans():
                slam.update(scan)
            t = robot.clock.now()
            if kidnapped_at is None and t >= 10.0:
                robot.sim_extras.teleport(1.2, -1.0, 2.0)
                kidnapped_at = t
            if kidnapped_at is not None and t > kidnapped_at + 0.5:
                est, gt = slam.pose_at(odom), robot.ground_truth()
                err = math.hypot(est.x - gt.x, est.y - gt.y)
                if err < 0.1 and recovered_at is None:
                    recovered_at = t
                elif err >= 0.1:
                    recovered_at = None                      # must stay recovered
    assert recovered_at is not None, "never recovered"
    print(f"\nkidnapped at {kidnapped_at:.2f} s, localized again (and stayed) at {recovered_at:.2f} s: "
          f"{recovered_at - kidnapped_at:.2f} s")
    assert recovered_at - kidnapped_at < 10.0


def test_a_mission_localizes_on_a_map_built_by_an_earlier_run(slam_run, tmp_path):
    out, _ = slam_run
    (tmp_path / "loc.yaml").write_text(f"""\
mission: localize_on_built_map
robot: {{world: drive_maze, seed: 5}}
tree:
  parallel:
    policy: success_on_one
    children:
      - localize: {{map: {out / 'map.map'}, particles: 2000}}
      - follow_path: {{waypoints: [cp1, cp2, cp1, home]}}
""")
    s = run_mission(load_mission(tmp_path / "loc.yaml"), tmp_path / "run", view=False)
    print(f"\nlocalization on the SLAM map: ATE {s['ate']}")
    assert s["status"] == "SUCCESS" and s["ate"]["rms"] < 0.03 and s["collisions"] == 0


# --- the crate lifted off the floor leaves no ghost in the map ----------------------------------

LIFT_WORLD = """\
world: lift_ghost
start: [0.0, 0.0, 0.0]
walls:
  - polyline: [[-1, -1], [2, -1], [2, 1], [-1, 1], [-1, -1]]
crates:
  - {id: 5, pose: [0.6, 0.0, 3.14159]}
"""


def _lift_on_slam(tmp_path):
    """Map the crate 0.6 m ahead from the start, lift it (fork in, lift) and stand a second."""
    (tmp_path / "w.yaml").write_text(LIFT_WORLD)
    steps = ["wait: {duration: 1.0}", "set_blackboard: {key: /target_crate, value: 5}",
             "set_blackboard: {key: /crates, value: {}}", "lower_fork: {}", "insert_fork: {distance: 0.435}",
             "lift_crate: {}", "wait: {duration: 1.0}"]
    (tmp_path / "m.yaml").write_text("\n".join([
        "mission: lift_ghost", f"robot: {{world: {tmp_path / 'w.yaml'}, seed: 1}}", "plugins:",
        "  slam: {use: mcl_slam, mode: full, particles: 300}", "tree:", "  parallel:",
        "    policy: success_on_one", "    children:", "      - slam: {plugin: slam}", "      - sequence:",
        "          memory: true", "          children:", *[f"            - {s}" for s in steps]]) + "\n")
    s = run_mission(load_mission(tmp_path / "m.yaml"), tmp_path / "run", view=False, timeout=30.0)
    assert s["status"] == "SUCCESS", s["reason"]
    grid = OccupancyGrid.load(s["map"]["file"])
    xs, ys = grid.cell_to_world(*np.nonzero(grid.cells.T > 0))
    under = (np.abs(xs - 0.6) < 0.1) & (np.abs(ys) < 0.1)       # where the lifted crate stands
    return int(under.sum()), int((xs > 1.9).sum())


def test_the_lifted_crates_old_cells_are_cleared_from_the_map(tmp_path):
    # Its returns are left out while carried, so no ray cleared the cells mapped of it before the
    # lift: the crate's own ghost, in which the carried crate stands (every carry's first turn
    # backed up out of it, and the path to the stack started inside its clearance).
    ghost, wall = _lift_on_slam(tmp_path)
    assert ghost == 0 and wall > 10


def test_without_forgetting_them_the_ghost_stays(tmp_path, monkeypatch):
    from botlab.behaviors.nodes import slam as slam_nodes
    monkeypatch.setattr(slam_nodes, "forget_box", lambda *a, **k: 0)
    ghost, _ = _lift_on_slam(tmp_path)
    assert ghost > 0

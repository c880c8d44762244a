"""`botlab sim` and `botlab bench`: what a user runs first."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[2]


def botlab(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_sim_drives_the_route_and_writes_summary_and_picture(tmp_path):
    out = tmp_path / "run"
    result = botlab("sim", "--world", "maze_small", "--seed", "2", "--out", str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "SUCCESS"
    assert summary["checkpoints_reached"] == summary["checkpoints_total"] == 6
    assert summary["collisions"] == 0
    assert summary["distance_m"] > 4.0 and summary["sim_time_s"] > 10
    for key in ("wall_time_s", "real_time_factor", "true_pose", "odometry_pose", "odometry_error_m"):
        assert key in summary
    picture = cv2.imread(str(out / "topdown.png"))
    assert picture is not None and picture.shape[0] > 300 and picture.shape[1] > 300
    assert "maze_small: SUCCESS, 6/6 checkpoints" in result.stdout


def test_json_flag_prints_exactly_one_json_object(tmp_path):
    result = botlab("sim", "--world", "maze_small", "--out", str(tmp_path), "--json", "--set", "robot.speed_noise=0")
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)
    assert payload["options"]["robot"] == {"speed_noise": 0}
    assert payload["status"] == "SUCCESS"


def test_a_drive_that_times_out_exits_1(tmp_path):
    result = botlab("sim", "--world", "maze_small", "--out", str(tmp_path), "--timeout", "2")
    assert result.returncode == 1
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "TIMEOUT"


def test_bad_set_option_is_a_usage_error(tmp_path):
    result = botlab("sim", "--world", "maze_small", "--out", str(tmp_path), "--set", "robot.slp=0.1")
    assert result.returncode == 2
    assert result.stderr.strip() == "botlab sim: sim backend: unknown option 'robot.slp' (did you mean 'robot.slip'?)"


def test_a_sim_option_without_its_group_is_told_the_group(tmp_path):
    # `botlab sim` takes the sim's options: the motors' slip is in its robot group.
    result = botlab("sim", "--out", str(tmp_path), "--set", "slip=0.1")
    assert result.returncode == 2
    assert result.stderr == "botlab sim: sim backend: unknown option 'slip' (did you mean 'robot.slip'?)\n"


def test_a_missions_sim_option_is_told_in_the_form_run_takes(tmp_path):
    # `botlab run --set robot.X` sets the mission's robot option X: the sim's slip is robot.robot.slip
    # (docs/hal.md). Found at load, before anything moves.
    for command in (["run", "missions/square.yaml", "--out", str(tmp_path / "run")], ["validate", "missions/square.yaml"]):
        result = botlab(*command, "--set", "robot.slip=0.1", cwd=ROOT)
        assert result.returncode == 2, result.stderr
        assert ("--set robot.slip: the sim backend has no option 'slip' (did you mean --set robot.robot.slip?)"
                in result.stderr) and "Traceback" not in result.stderr
    assert not (tmp_path / "run").exists()
    result = botlab("validate", "missions/square.yaml", "--set", "robot.robot.slip=0.1", "--set",
                    "robot.lidar.dropout=0.1", cwd=ROOT)
    assert result.returncode == 0, result.stderr


def test_video_is_written_when_asked(tmp_path):
    result = botlab("sim", "--world", "empty", "--out", str(tmp_path), "--video")
    assert result.returncode == 0, result.stderr
    cap = cv2.VideoCapture(str(tmp_path / "run.avi"))
    frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    assert frames > 50


def test_check_backend_command_passes_on_sim():
    result = botlab("check-backend", "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["failed"] == {}


def docs_corridor(tmp_path, **replace):
    """The corridor world of docs/sim2d.md (a crate at the end, a box and a wall end to pass)."""
    import re
    from pathlib import Path
    doc = (Path(__file__).resolve().parents[2] / "docs" / "sim2d.md").read_text()
    text = re.search(r'text = """\n(.*?)"""', doc, re.S).group(1)
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "corridor.yaml"
    path.write_text(text)
    return path


def test_sim_on_the_docs_corridor_fails_stuck_on_the_box_not_success(tmp_path):
    """The robot catches the box's corner on the way home; on odometry alone it used to 'reach'
    home and report SUCCESS (8 collisions as counted then, one per wall edge; 1.36 m of odometry
    error). Three contacts: the box and the wall end on the way out, the box's corner on the way home."""
    result = botlab("sim", "--world", str(docs_corridor(tmp_path)), "--out", str(tmp_path / "run"), "--json")
    assert result.returncode == 1, result.stderr
    summary = json.loads(result.stdout)
    assert summary["status"] == "STUCK" and summary["checkpoints_reached"] == 1
    assert summary["reason"].startswith("stuck from t=11.34 s at (1.70, 0.09) for 1.00 s: the wheels drove")
    assert "against a wall since t=11.34 s, during leg 2/2 to checkpoint 2 (0.30, 0.00)" in summary["reason"]
    assert "3 collisions, the first t=3.72 s at (1.39, 0.00): hit a wall during leg 1/2" in summary["reason"]
    assert summary["collisions"] == len(summary["collision_events"]) == 3
    for event in summary["collision_events"]:
        assert set(event) == {"t", "x", "y", "hit", "leaf", "until"} and event["hit"] == "wall"
    assert summary["collision_events"][-1]["leaf"] == "leg 2/2 to checkpoint 2 (0.30, 0.00)"
    assert summary["stuck"][0]["t"] == 11.34 and summary["stuck"][0]["moved_m"] < 0.02
    assert summary["odometry_error_m"] < 0.5          # stopped when stuck, not driven on for seconds
    human = botlab("sim", "--world", str(docs_corridor(tmp_path)), "--out", str(tmp_path / "run2"))
    assert human.returncode == 1 and "corridor: STUCK, 1/2 checkpoints" in human.stdout
    assert "\n  STUCK: stuck from t=11.34 s" in human.stdout


def test_sim_that_brushes_walls_fails_collided_unless_allowed(tmp_path):
    world = docs_corridor(tmp_path, **{"checkpoints: [goal, home]": "checkpoints: [goal]"})
    result = botlab("sim", "--world", str(world), "--out", str(tmp_path / "a"), "--json")
    assert result.returncode == 1
    summary = json.loads(result.stdout)
    assert summary["status"] == "COLLIDED" and summary["checkpoints_reached"] == 1 and summary["stuck"] == []
    assert summary["reason"] == ("2 collisions, the first t=3.72 s at (1.39, 0.00): hit a wall during "
                                 "leg 1/1 to checkpoint 1 (2.40, 0.00)")
    # two contacts, each with the edges it slid along (six edges touched, counted six before)
    assert summary["collisions"] == len(summary["collision_events"]) == 2
    assert [(e["t"], e["until"]) for e in summary["collision_events"]] == [(3.72, 4.46), (6.38, 6.7)]
    allowed = botlab("sim", "--world", str(world), "--out", str(tmp_path / "b"), "--json", "--max-collisions", "2")
    assert allowed.returncode == 0 and json.loads(allowed.stdout)["status"] == "SUCCESS"
    picture = cv2.imread(str(tmp_path / "a" / "topdown.png"))
    red = (picture[..., 2] > 200) & (picture[..., 1] < 60) & (picture[..., 0] < 60)
    assert red.sum() > 2 * 50                          # the marks (the scan's dots are far fewer)


def test_robot_options_are_checked_against_the_backend_the_command_runs_on(tmp_path):
    # telemetry_timeout is the mbot backend's: refused for the mission's own backend (sim),
    # taken with --backend mbot (validate here; run and doctor load the mission the same way).
    mission = tmp_path / "m.yaml"
    mission.write_text("mission: m\nrobot: {backend: sim, world: empty}\ntree: {wait: {duration: 1}}\n")
    sets = ["--set", "robot.telemetry_timeout=1.0"]
    refused = botlab("validate", str(mission), *sets)
    assert refused.returncode == 2 and "the sim backend has no option 'telemetry_timeout'" in refused.stderr
    taken = botlab("validate", str(mission), "--backend", "mbot", *sets)
    assert taken.returncode == 0, taken.stderr

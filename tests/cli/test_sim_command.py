"""`botlab sim` and `botlab bench`: what a user runs first."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2


def botlab(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "behaviors.cli", *args], capture_output=True, text=True, cwd=cwd)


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
    assert result.stderr.strip() == "botlab sim: sim option robot.slp: unknown (did you mean 'slip'?)"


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

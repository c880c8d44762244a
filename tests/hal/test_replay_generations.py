"""Each generation's conventions, each on a small log written here: what real course logs hold
(clockwise scans, degrees per second, foreign and frozen clocks, undocumented channel names, the
2014 EECS 467 types) and what the replay makes of it."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from botlab import hal
from botlab.hal.lcm import TYPES, LogReader, LogWriter, detect_generation
from botlab.hal.messages import LidarScan, Pose2D
from botlab.plugins.slam import Slam

S = 1_000_000
T0 = 1_512_764_253 * S             # a 2017 Unix time [us]


def scan_value(utime, thetas, ranges, times=None):
    n = len(thetas)
    return {"utime": utime, "num_ranges": n, "ranges": np.asarray(ranges, np.float32),
            "thetas": np.asarray(thetas, np.float32),
            "times": np.asarray(times if times is not None else [utime] * n, np.int64),
            "intensities": np.full(n, 47.0, np.float32)}


def write_botlab2017(path, seconds=3.0, odometry_clock_s=0.0, extra=None):
    """A 2017-2021 botlab log: LIDAR (clockwise thetas, all rays stamped at the end), ODOMETRY
    (odometry_t), MBOT_ENCODERS (mbot_encoder_t), MBOT_IMU (gyro in deg/s), TRUE_POSE; the robot
    turns on the spot at 0.5 rad/s, in a square room 2 m wide."""
    rate = 0.5
    with LogWriter(path) as w:
        n = int(seconds * 50)
        for i in range(n):
            t = T0 + i * 20_000
            th = rate * i * 0.02
            w.write("ODOMETRY", {"utime": t + int(odometry_clock_s * S), "x": 0.0, "y": 0.0, "theta": th},
                    type="botlab2019.odometry_t", timestamp=t + 5000)
            w.write("MBOT_ENCODERS", {"utime": t, "leftticks": -i * 10, "rightticks": i * 10, "left_delta": -10,
                                      "right_delta": 10}, type="botlab2019.mbot_encoder_t", timestamp=t + 5000)
            w.write("MBOT_IMU", {"utime": t, "gyro": np.array([0.0, 0.0, math.degrees(rate)], np.float32),
                                 "accel": np.zeros(3, np.float32), "mag": np.zeros(3, np.float32),
                                 "tb_angles": np.zeros(3, np.float32), "temp": 20.0},
                    type="botlab2019.mbot_imu_t", timestamp=t + 5000)
            w.write("TRUE_POSE", {"utime": t, "x": 0.0, "y": 0.0, "theta": math.remainder(th, 2 * math.pi)},
                    type="botlab2019.pose_xyt_t", timestamp=t + 1000)
            if i % 10 == 9:
                cw = np.arange(360) * (2 * math.pi / 360)           # the sensor's clockwise angles
                ccw_world = -cw + th                                # where each ray points in the room
                ranges = 1.0 / np.maximum(np.abs(np.cos(ccw_world)), np.abs(np.sin(ccw_world)))
                w.write("LIDAR", scan_value(t, cw, ranges, [t + 200] * 360), type="botlab2019.lidar_t",
                        timestamp=t + 20_000)
            if extra is not None:
                extra(w, i, t)


def test_a_2017_log_is_recognised_and_its_clockwise_scans_mirrored(tmp_path):
    path = tmp_path / "botlab2017.log"
    write_botlab2017(path)
    summary = LogReader(path).summary()
    assert summary["generation"] == "botlab2019"
    with hal.connect("replay", log=path) as robot:
        assert robot.inner.profile.name == "mbot_bbb" and robot.inner.channel["truth"] == "TRUE_POSE"
        for _ in range(20):
            robot.step()
        scan, imu = robot.scan(), robot.imu()
    assert np.all(np.diff(scan.thetas) > 0) and scan.thetas.min() >= 0 and scan.thetas.max() < 2 * math.pi
    # the sensor's clockwise 90 deg (its right) is the robot's -90 deg = 270 deg counter-clockwise
    cw_right = 90
    k = int(np.argmin(np.abs(scan.thetas - np.radians(360 - cw_right))))
    assert scan.thetas[k] == pytest.approx(math.radians(270), abs=1e-5)
    assert imu.gyro[2] == pytest.approx(0.5, rel=1e-5)             # 28.6 deg/s logged: rad/s in the HAL


def test_full_slam_on_the_2017_log_places_the_walls_where_the_robot_turning_on_the_spot_sees_them(tmp_path):
    path = tmp_path / "botlab2017.log"
    write_botlab2017(path, seconds=6.0)
    result = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "replay", str(path), "--slam", "full",
                             "--out", str(tmp_path / "out"), "--json"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    s = json.loads(result.stdout)
    assert s["generation"] == "botlab2019" and s["reference"]["channel"] == "TRUE_POSE"
    assert s["ate"]["rms"] < 0.01 and s["ate"]["heading_rms"] < 0.03
    from botlab.plugins.mapping import OccupancyGrid
    grid = OccupancyGrid.load(tmp_path / "out" / "map.map")
    occupied = np.argwhere(grid.cells > 0)
    xy = grid.origin + (occupied[:, ::-1] + 0.5) * grid.resolution
    assert np.all(np.abs(np.max(np.abs(xy), axis=1) - 1.0) < 0.05)   # every mapped cell on the square's walls


def test_an_odometry_clock_behind_the_lidars_is_aligned_on_it(tmp_path):
    path = tmp_path / "late_odometry.log"
    write_botlab2017(path, odometry_clock_s=-0.3)
    with hal.connect("replay", log=path) as robot:
        plan = robot.inner.clock_plan
        assert plan.channels["ODOMETRY"].action == "shifted"
        # to within the two channels' delivery delays (here 5 and 20 ms)
        assert plan.channels["ODOMETRY"].shift_us == pytest.approx(0.3 * S, abs=0.02 * S)
        while not robot.inner.finished:
            robot.step()
            odo = robot.odometry()
            if odo is not None:
                assert abs(odo.utime - (robot.inner.t0 + robot.clock.now() * S)) < 0.05 * S   # on the clock


def test_scans_whose_rays_are_stamped_after_their_utime_map_without_an_error():
    slam = Slam("mapping", rng=np.random.default_rng(0))
    slam.start((0.0, 0.0, 0.0), Pose2D(1000, 0.0, 0.0, 0.0))
    slam.add_odometry(Pose2D(2000, 0.0, 0.0, 0.0))
    n = 100
    th = np.arange(n) * (2 * math.pi / n)
    for times in ([2200] * n, np.arange(n) + 1500, [900] * n):    # after, around and before the poses
        scan = LidarScan(2000, np.full(n, 1.0, np.float32), th.astype(np.float32), np.asarray(times, np.int64),
                         np.ones(n, np.float32))
        slam.update(scan, given_pose=Pose2D(2000, 0.0, 0.0, 0.0))
    assert (slam.grid.cells > 0).sum() > 50


def write_maebot2015(path, seconds=4.0, foreign_truth_days=342.7, gap_s=0.0):
    """A 2015-2018 Maebot log: RPLIDAR_LASER (clockwise, true per-ray times, utime = first ray),
    MAEBOT_ENCODERS (totals), MAEBOT_IMU with a frozen utime, TRUE_POSE on a clock days ahead."""
    with LogWriter(path) as w:
        for i in range(int(seconds * 50)):
            t = T0 + i * 20_000 + (int(gap_s * S) if i > 100 else 0)
            w.write("MAEBOT_ENCODERS", {"utime": t, "left_ticks_total": i * 4, "right_ticks_total": i * 4},
                    type="maebot2018.maebot_encoders_t", timestamp=t + 3000)
            w.write("MAEBOT_IMU", {"utime": 7_364_124_136, "raw_acceleration": np.zeros(3),
                                   "raw_angular_velocity": np.zeros(3), "raw_orientation": np.zeros(3)},
                    type="maebot2018.maebot_imu_t", timestamp=t + 3000)
            w.write("TRUE_POSE", {"utime": t + int(foreign_truth_days * 86400 * S), "x": i * 0.02 * 0.0837, "y": 0.0,
                                  "theta": 0.0}, type="botlab2019.pose_xyt_t", timestamp=t + 4000)
            if i % 8 == 0:
                cw = np.arange(300) * (2 * math.pi / 300)
                w.write("RPLIDAR_LASER", scan_value(t, cw, np.full(300, 1.5), t + np.arange(300) * 500),
                        type="maebot2018.rplidar_laser_t", timestamp=t + 152_000)


def test_a_maebot_log_with_a_frozen_imu_and_a_foreign_truth_clock_replays_in_log_time(tmp_path):
    path = tmp_path / "maebot2015.log"
    write_maebot2015(path)
    with hal.connect("replay", log=path) as robot:
        inner = robot.inner
        assert inner.generation == "maebot2018" and inner.profile.name == "maebot"
        plan = inner.clock_plan.channels
        assert plan["MAEBOT_IMU"].action == "from_timestamps" and plan["TRUE_POSE"].action == "shifted"
        steps = 0
        while not robot.inner.finished:
            robot.step()
            steps += 1
        assert steps < 4.5 / 0.02                                  # log seconds, not the 342 days between
        assert robot.ground_truth().x == pytest.approx(199 * 0.02 * 0.0837, rel=1e-5)
        warnings = inner.summary()["clock_warnings"]
    assert len(warnings) == 2 and any("frozen" in w for w in warnings) and any("342.7 days" in w for w in warnings)


def test_a_silent_stretch_of_the_log_is_jumped_over(tmp_path):
    path = tmp_path / "gap.log"
    write_maebot2015(path, foreign_truth_days=0.0, gap_s=3 * 86400)      # three days without a message
    with hal.connect("replay", log=path) as robot:
        steps = 0
        while not robot.inner.finished:
            robot.step()
            steps += 1
        assert steps < 300 and len(robot.inner.gaps_skipped) == 1


EECS467_FINGERPRINTS = {           # of the 2015 EECS 467 log's payloads
    "maebot_motor_feedback_t": 0x8DC5A028FCA42FF9, "maebot_sensor_data_t": 0xC320824C265E849A,
    "maebot_motor_command_t": 0x5336A214465BBB2D, "maebot_velocity_command_t": 0x87508A2D01172BE5,
    "maebot_laser_scan_t": 0x89DC5B879A5056CF, "maebot_pose_t": 0x1F317AF1246276AC,
}


def test_the_eecs467_types_have_the_fingerprints_of_the_course_logs():
    for name, fp in EECS467_FINGERPRINTS.items():
        assert TYPES[f"eecs467_2014.{name}"].fingerprint == fp, name


def test_an_eecs467_log_dead_reckons_its_wheel_ticks_and_takes_its_staff_pose_as_reference(tmp_path):
    path = tmp_path / "eecs467.log"
    per_tick = math.pi * 0.032 / 480
    with LogWriter(path) as w:
        w.write("MAEBOT_POSE", {"utime": 139_736_737_237_464, "x": 0.0, "y": 0.0, "theta": 0.0},
                type="eecs467_2014.maebot_pose_t", timestamp=T0)            # the first one: a garbage utime
        for i in range(100):
            t = T0 + i * 40_000
            w.write("MAEBOT_MOTOR_FEEDBACK", {"utime": t, "encoder_left_ticks": 5000 + 20 * i,
                                              "encoder_right_ticks": 4000 + 20 * i, "motor_current_left": 0,
                                              "motor_current_right": 0, "motor_left_commanded_speed": 0.2,
                                              "motor_right_commanded_speed": 0.2, "motor_left_actual_speed": 0.2,
                                              "motor_right_actual_speed": 0.2},
                    type="eecs467_2014.maebot_motor_feedback_t", timestamp=t + 1000)
            if i % 4 == 0:
                w.write("MAEBOT_LASER_SCAN", scan_value(t, np.arange(290) * (2 * math.pi / 290), np.full(290, 1.0),
                                                        t + np.arange(290) * 500),
                        type="eecs467_2014.maebot_laser_scan_t", timestamp=t + 146_000)
                w.write("MAEBOT_POSE", {"utime": t, "x": 20 * i * per_tick, "y": 0.0, "theta": 0.0},
                        type="eecs467_2014.maebot_pose_t", timestamp=t + 250_000)
    summary = LogReader(path).summary()
    assert summary["generation"] == "eecs467_2014" and summary["warning_count"] == 0
    with hal.connect("replay", log=path) as robot:
        inner = robot.inner
        assert inner.profile.name == "maebot_eecs467" and inner.channel["truth"] == "MAEBOT_POSE"
        assert inner.clock_plan.channels["MAEBOT_POSE"].retimed == 1
        while not robot.inner.finished:
            robot.step()
        odo = robot.odometry()
    assert odo.x == pytest.approx(99 * 20 * per_tick, rel=1e-6) and odo.theta == pytest.approx(0.0, abs=1e-9)


def test_an_undocumented_pose_channel_decodes_by_fingerprint_and_serves_as_the_reference(tmp_path):
    path = tmp_path / "optitrack.log"
    with LogWriter(path) as w:
        for i in range(50):
            t = T0 + i * 20_000
            w.write("MBOT_ODOMETRY", Pose2D(t, 0.01 * i, 0.0, 0.0), timestamp=t)
            w.write("OPTITRACK_CHANNEL", Pose2D(t, 0.01 * i + 1.0, 2.0, 0.0), timestamp=t)
    assert detect_generation({"MBOT_ODOMETRY": {TYPES["mbot_lcm_msgs.pose2D_t"].fingerprint}}) == "mbot_lcm_msgs"
    with hal.connect("replay", log=path) as robot:
        assert robot.inner.channel["truth"] == "OPTITRACK_CHANNEL"
        for _ in range(10):
            robot.step()
        assert robot.ground_truth().y == 2.0


def test_a_replay_without_lidar_says_so_and_exits_1_and_the_odometry_alone_replays(tmp_path):
    path = tmp_path / "odometry_only.log"
    with LogWriter(path) as w:
        for i in range(50):
            w.write("MBOT_ODOMETRY", Pose2D(T0 + i * 20_000, 0.01 * i, 0.0, 0.0))
    run = [sys.executable, "-m", "botlab.behaviors.cli", "replay", str(path), "--out", str(tmp_path / "o"), "--json"]
    full = subprocess.run(run, capture_output=True, text=True)
    assert full.returncode == 1, full.stderr
    assert "no lidar scans for --slam full" in json.loads(full.stdout)["problems"][0]
    alone = subprocess.run(run + ["--slam", "none"], capture_output=True, text=True)
    assert alone.returncode == 0 and json.loads(alone.stdout)["poses"] == 49      # one per step after the first
    empty = tmp_path / "unknown.log"
    with LogWriter(empty) as w:
        w.write_event("SOMETHING", b"\x00" * 16, T0)
    nothing = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "replay", str(empty), "--out", str(tmp_path / "e"),
                              "--slam", "none"], capture_output=True, text=True)
    assert nothing.returncode == 1 and "no odometry" in nothing.stdout


def test_bad_replay_input_is_one_line_and_exit_2(tmp_path):
    path = tmp_path / "o.log"
    with LogWriter(path) as w:
        w.write("MBOT_ODOMETRY", Pose2D(T0, 0.0, 0.0, 0.0))
    for extra, message in ((["--slam", "localization"], "needs the map"),
                           (["--seed=-3"], "--seed: must be a whole number >= 0, got -3"), (["--k1", "nan"], "finite")):
        r = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "replay", str(path), "--out", str(tmp_path / "x")]
                           + extra, capture_output=True, text=True)
        assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, (extra, r.stderr)


def test_a_nan_pose_or_range_in_a_log_is_left_out_not_a_traceback(tmp_path):
    path = tmp_path / "nan.log"
    with LogWriter(path) as w:
        for i in range(100):
            t = T0 + 20_000 * i
            w.write("MBOT_ODOMETRY", Pose2D(t, math.nan if i == 50 else 0.005 * i, 0.0, 0.0), timestamp=t)
            w.write("GROUND_TRUTH_POSE", Pose2D(t, math.inf if i == 60 else 0.005 * i, 0.0, 0.0), timestamp=t)
            if i % 8 == 0:
                ranges = np.full(90, 1.0, np.float32)
                ranges[3], ranges[4] = np.nan, np.inf
                w.write("LIDAR", scan_value(t, np.arange(90) * (2 * math.pi / 90), ranges), timestamp=t)
    r = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "replay", str(path), "--out", str(tmp_path / "o"),
                        "--json"], capture_output=True, text=True)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    s = json.loads(r.stdout)
    assert s["log_summary"]["non_finite_left_out"] == {"MBOT_ODOMETRY": 1, "GROUND_TRUTH_POSE": 1}
    assert math.isfinite(s["ate"]["rms"])

"""The replay backend: recorded logs behind the Robot contract, and the robot profiles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab import hal
from botlab.hal.backends.replay import ReplayRobot
from botlab.hal.lcm import LogWriter
from botlab.hal.messages import Pose2D
from botlab.hal.profiles import MAEBOT, MBOT_CLASSIC, EncoderOdometry, get_profile, profile_for
from tests.conftest import shared_file
from tests.hal.test_lcm import f32, record_sim_run


def connect_replay(**options):
    """A connected replay robot inside the safety wrapper (through hal.connect once registered)."""
    if "replay" in hal.BACKENDS:
        return hal.connect("replay", **options)
    robot = hal.SafetyWrapper(ReplayRobot(**options))
    robot.connect()
    return robot


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 3 s sim run (straight, then turning) recorded to an LCM log, and what the robot reported."""
    path = tmp_path_factory.mktemp("replay") / "run.log"
    return path, record_sim_run(path, steps=150)


def test_steps_advance_the_clock_by_dt_and_messages_arrive_at_their_utime(recorded):
    path, seen = recorded
    odo = seen["odometry"]
    t0 = odo[0].utime                                       # the first message of the log
    with connect_replay(log=path) as robot:
        assert robot.clock.now() == 0.0 and robot.odometry() is None and robot.scan() is None
        assert not robot.inner.finished
        delivered = []
        for k in range(1, 150):
            robot.step()
            assert robot.clock.now() == pytest.approx(k * 0.02)
            now_us = t0 + round(robot.clock.now() * 1e6)
            expected = max((p for p in odo if p.utime <= now_us), key=lambda p: p.utime)
            got = robot.odometry()
            assert got.utime == expected.utime and got.x == f32(expected.x) and got.theta == f32(expected.theta)
            assert robot.ground_truth().utime == expected.utime
            new = robot.scans()
            assert all(now_us - 20000 < s.utime <= now_us for s in new)
            delivered.extend(new)
            if new:
                assert robot.scan() is new[-1]
        assert robot.inner.finished
        assert [s.utime for s in delivered] == [s.utime for s in seen["scans"]]
        assert np.array_equal(delivered[3].ranges, seen["scans"][3].ranges)
        robot.step()                                        # past the end: the clock goes on, nothing new
        assert robot.scans() == [] and robot.odometry().utime == odo[-1].utime
        enc, imu = robot.encoders(), robot.imu()
        assert enc == seen["encoders"][-1] and imu.gyro == tuple(f32(g) for g in seen["imu"][-1].gyro)
        info = robot.info
        assert info.backend == "replay" and info.period == 0.02 and not info.realtime
        assert info.extras["profile"] == "mbot_classic" and info.extras["truth_channel"] == "GROUND_TRUTH_POSE"


def test_ground_truth_replays_the_recorded_pose(recorded):
    path, seen = recorded
    with connect_replay(log=path) as robot:
        assert robot.ground_truth() is None                 # before its first message
        for _ in range(60):
            robot.step()
        truth = robot.ground_truth()
    ref = seen["ground_truth"][60]
    assert (truth.utime, truth.x, truth.y, truth.theta) == (ref.utime, f32(ref.x), f32(ref.y), f32(ref.theta))


def test_without_a_truth_channel_ground_truth_is_not_supported(tmp_path):
    path = tmp_path / "no_truth.log"
    record_sim_run(path, steps=20, readings=["odometry", "scans"])
    with connect_replay(log=path) as robot:
        robot.step()
        with pytest.raises(hal.NotSupportedError, match="no reference pose channel.*truth_channel="):
            robot.ground_truth()
    with pytest.raises(hal.HalError, match="truth_channel .SLAM_POSE. has no decodable pose messages"):
        connect_replay(log=path, truth_channel="SLAM_POSE")
    with connect_replay(log=path, truth_channel="MBOT_ODOMETRY") as robot:  # any pose channel, when named
        robot.step()
        assert robot.ground_truth() == robot.odometry()


def test_commands_are_accepted_recorded_and_ignored(recorded):
    path, _ = recorded
    with connect_replay(log=path) as plain:
        for _ in range(50):
            plain.step()
        reference = plain.odometry()
    robot = connect_replay(log=path)
    with robot:
        robot.drive(0.3, 1.0)
        robot.set_motor_pwm(0.5, -0.5)
        robot.set_wheel_velocity(1.0, 1.0)
        robot.set_forklift(0.05)
        robot.reset_odometry(1.0, 2.0, 0.5)
        for _ in range(50):
            robot.step()
        robot.stop()
        assert robot.odometry() == reference
        with pytest.raises(hal.HalError, match="not a finite number"):
            robot.drive(math.nan, 0.0)                      # the safety wrapper still refuses it
        names = [name for _, name, _ in robot.inner.commands]
        assert names == ["drive", "set_motor_pwm", "set_wheel_velocity", "set_forklift", "reset_odometry", "stop"]
        assert robot.inner.commands[0] == (0.0, "drive", (0.3, 1.0))
    assert not robot.connected
    robot.close()                                           # twice is safe; stop on close did not raise
    with pytest.raises(hal.NotConnectedError):
        robot.step()


def test_the_applicable_conformance_checks_pass(recorded):
    path, _ = recorded
    report = hal.check_backend(connect_replay(log=path), raise_on_failure=False)
    assert {"connected", "clock_advances", "scan", "ground_truth", "close"} <= set(report.passed), str(report)
    # a log cannot obey motion commands and has no forklift: these are documented as not applicable
    assert {name for name, _ in report.failed} <= {"readings_types", "drive_and_stop", "turn_sign",
                                                   "limits_clamp", "forklift_moves"}


def test_odometry_from_encoders_reproduces_the_firmwares(tmp_path, recorded):
    _, seen = recorded
    path = tmp_path / "encoders_only.log"
    record_sim_run(path, steps=150, readings=["encoders", "imu"])
    with connect_replay(log=path) as robot:
        computed = []
        while not robot.inner.finished:
            robot.step()
            computed.append(robot.odometry())
        v = robot.velocity()
    firmware = seen["odometry"]                             # what the sim's firmware model reported
    assert computed[-1].utime == firmware[-1].utime
    assert computed[-1].x == pytest.approx(firmware[-1].x, abs=1e-9)
    assert computed[-1].y == pytest.approx(firmware[-1].y, abs=1e-9)
    assert computed[-1].theta == pytest.approx(firmware[-1].theta, abs=1e-9)
    assert math.hypot(firmware[-1].x, firmware[-1].y) > 0.3
    assert v.vx == pytest.approx(seen["velocity"][-1].vx, abs=1e-9)
    assert v.wz == pytest.approx(seen["velocity"][-1].wz, abs=1e-9)


def write_maebot_log(path):
    """A Maebot-style log: encoder totals at 50 Hz, 1 s straight (+1200 ticks per wheel) then
    1 s turning in place (left -300, right +300)."""
    with LogWriter(path, timestamp_offset=1_450_000_000_000_000) as w:
        left = right = 0
        utime = 1_447_000_000_000_000
        for k in range(101):
            if 0 < k <= 50:
                left, right = left + 24, right + 24
            elif k > 50:
                left, right = left - 6, right + 6
            w.write("MAEBOT_ENCODERS", {"utime": utime, "left_ticks_total": left, "right_ticks_total": right})
            if k % 10 == 0:
                w.write("SLAM_POSE", Pose2D(utime, 0.0, 0.0, 0.0), type="maebot2018.pose_xyt_t")
            utime += 20_000


def test_a_maebot_log_picks_the_maebot_profile_and_dead_reckons_with_it(tmp_path):
    path = tmp_path / "maebot.log"
    write_maebot_log(path)
    with connect_replay(log=path, dt=0.02, truth_channel="SLAM_POSE") as robot:
        assert robot.info.extras["profile"] == "maebot"
        assert robot.info.wheel_radius == pytest.approx(0.100528 / (2 * math.pi))
        for _ in range(50):                                 # 1 s: messages k = 0..50
            robot.step()
        straight = robot.odometry()
        enc = robot.encoders()
        for _ in range(61):
            robot.step()
        turned = robot.odometry()
        assert robot.inner.finished and robot.ground_truth().theta == 0.0
    assert straight.x == pytest.approx(0.100528, rel=1e-9) and abs(straight.y) < 1e-12
    assert enc.delta_ticks == (24, 24, 0) and enc.delta_time == 20_000
    assert turned.theta == pytest.approx(600 * 0.100528 / 1200 / 0.08, rel=1e-9)
    assert turned.x == pytest.approx(straight.x, abs=1e-12)
    # the same log read as an MBot Classic's: another geometry, another answer
    with connect_replay(log=path, robot="mbot_classic") as robot:
        for _ in range(50):
            robot.step()
        assert robot.odometry().x == pytest.approx(0.0, abs=1e-12)   # right wheel counts as backwards


def test_profiles_hold_the_reference_figures_and_names_are_checked():
    assert MBOT_CLASSIC.wheel_radius == 0.04185 and MBOT_CLASSIC.base_radius == 0.07786
    assert MBOT_CLASSIC.ticks_per_rev == 3744 and MBOT_CLASSIC.encoder_polarity == (1, -1)
    assert MAEBOT.wheel_circumference == pytest.approx(0.100528) and MAEBOT.track == pytest.approx(0.08)
    assert MAEBOT.ticks_per_rev == 1200 and MAEBOT.encoder_polarity == (1, 1)
    assert get_profile("Maebot") is MAEBOT
    with pytest.raises(hal.HalError, match="did you mean 'maebot'"):
        get_profile("maebott")
    assert profile_for(["MAEBOT_ENCODERS", "RPLIDAR_LASER"]) is MAEBOT
    assert profile_for(["LIDAR", "MBOT_ENCODERS"]) is MBOT_CLASSIC
    odo = EncoderOdometry(MBOT_CLASSIC)
    vx, wz = odo.update(3744, -3744, 1.0)                   # one forward wheel turn in 1 s
    assert vx == pytest.approx(2 * math.pi * 0.04185) and wz == pytest.approx(0.0)
    assert odo.x == pytest.approx(2 * math.pi * 0.04185)


def test_the_replay_window_and_real_time_pacing(recorded):
    path, seen = recorded
    with connect_replay(log=path, start=1.0, end=1.5) as robot:
        assert robot.clock.now() == 1.0
        assert robot.odometry().utime == seen["odometry"][0].utime + 980_000   # seeded from before start
        assert robot.scans() == []
        steps = 0
        while not robot.inner.finished:
            robot.step()
            steps += 1
        assert steps == 25 and robot.clock.now() == pytest.approx(1.5)
        assert robot.odometry().utime == seen["odometry"][0].utime + 1_500_000



class FakeTime:
    """A monotonic clock that moves only when slept on: real-time pacing judged without a wall clock."""

    def __init__(self):
        self.now = 1000.0
        self.slept = 0.0

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds
        self.slept += seconds


def test_real_time_pacing_waits_for_the_wall_clock_at_the_rate_asked(recorded, monkeypatch):
    path, _ = recorded
    fake = FakeTime()
    monkeypatch.setattr("botlab.hal.backends.replay.time", fake)
    with connect_replay(log=path, rate=4.0, end=0.4) as robot:
        assert robot.info.realtime
        fake.sleep(1.0)                           # a user who waits before the first step
        fake.slept = 0.0
        began = fake.now
        while not robot.inner.finished:
            robot.step()
            assert robot.clock.now() / 4.0 <= fake.now - began + 1e-9     # never ahead of the wall
    assert fake.slept == pytest.approx(0.4 / 4.0)                          # 0.4 s of log at 4x


def test_bad_options_are_refused_with_a_clear_error(tmp_path):
    with pytest.raises(hal.HalError, match="did you mean 'rate'"):
        ReplayRobot(log="x.log", rtae=1.0)
    with pytest.raises(hal.HalError, match="log=PATH"):
        ReplayRobot()
    with pytest.raises(hal.HalError, match="not found"):
        ReplayRobot(log=tmp_path / "missing.log").connect()
    with pytest.raises(hal.HalError, match="did you mean 'maebot'"):
        ReplayRobot(log="x.log", robot="maebo")


def test_a_real_odometry_log_replays_end_to_end():
    path = shared_file("lcm/mbot_square_odometry.log")
    with connect_replay(log=path, dt=0.05) as robot:
        poses = []
        while not robot.inner.finished:
            robot.step()
            poses.append(robot.odometry())
        assert robot.clock.now() == pytest.approx(76.3, abs=0.06)
        assert robot.scan() is None and robot.velocity() is None and robot.encoders() is None
        with pytest.raises(hal.NotSupportedError):
            robot.ground_truth()
        summary = robot.inner.summary()         # the replay backend's own
    assert summary["replayed"] == summary["total"] == 1854 and summary["warning_count"] == 0
    assert 1742504101230994 <= poses[0].utime <= 1742504101230994 + 50_000   # first step: 50 ms of log
    assert poses[-1].utime == 1742504177499889
    assert all(-math.pi < p.theta <= math.pi for p in poses)


def test_a_real_velocity_log_replays_its_velocities():
    path = shared_file("lcm/drive_square_vel.log")
    with connect_replay(log=path, dt=0.1) as robot:
        top = 0.0
        while not robot.inner.finished:
            robot.step()
            top = max(top, abs(robot.velocity().vx))
        assert robot.odometry() is None
    assert 0.05 < top < 1.0


def test_robot_info_defaults_are_the_mbot_classic_profile():
    from botlab.hal.messages import RobotInfo
    info, p = RobotInfo(backend="x", period=0.02), MBOT_CLASSIC
    assert (info.wheel_radius, info.base_radius, info.ticks_per_rev) == (p.wheel_radius, p.base_radius, p.ticks_per_rev)
    assert info.footprint.clearance == p.footprint.clearance == p.body_radius + p.clearance_margin
    assert MAEBOT.footprint is None                       # a log's robot whose chassis nobody measured

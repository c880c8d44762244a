"""The sim backend behind the Robot contract: determinism, motion, encoders, safety."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab import hal
from botlab.hal.messages import Limits


def drive_for(robot, vx, wz, seconds):
    robot.drive(vx, wz)
    for _ in range(int(round(seconds / robot.info.period))):
        robot.step()


def record_run(seed: int, world: str = "empty"):
    """Poses and scans of a fixed 6 s manoeuvre."""
    poses, scans = [], []
    with hal.connect("sim", world=world, seed=seed) as robot:
        for vx, wz in ((0.3, 0.0), (0.1, 1.0), (0.25, -0.5)):
            robot.drive(vx, wz)
            for _ in range(100):
                robot.step()
                t = robot.ground_truth()
                poses.append((t.x, t.y, t.theta))
                scans.extend(robot.scans())
    return np.array(poses), scans


def test_the_same_seed_gives_the_identical_trajectory_and_scans():
    poses_a, scans_a = record_run(seed=1)
    poses_b, scans_b = record_run(seed=1)
    assert np.array_equal(poses_a, poses_b)
    assert len(scans_a) == len(scans_b) > 30
    for a, b in zip(scans_a, scans_b):
        assert a.utime == b.utime
        assert np.array_equal(a.ranges, b.ranges) and np.array_equal(a.thetas, b.thetas)
        assert np.array_equal(a.times, b.times)


def test_another_seed_gives_another_run():
    poses_a, _ = record_run(seed=1)
    poses_b, _ = record_run(seed=2)
    assert not np.array_equal(poses_a, poses_b)


def test_connect_drive_maze_with_seed_works():
    with hal.connect("sim", world="drive_maze", seed=1) as robot:
        assert robot.connected and robot.clock.now() == 0.0
        assert robot.scan() is None and robot.camera() is None and robot.odometry() is None
        robot.step()
        assert robot.clock.now() == pytest.approx(robot.info.period)
        assert robot.odometry() is not None and robot.encoders() is not None and robot.imu() is not None


NO_SLIP = {"slip": 0.0, "turn_slip": 0.0}


def test_driving_0_2_m_s_for_5_s_moves_1_m_within_5_percent():
    with hal.connect("sim", world="empty", seed=1, robot=NO_SLIP) as robot:
        start = robot.ground_truth()
        drive_for(robot, 0.2, 0.0, 5.0)
        end = robot.ground_truth()
    moved = math.hypot(end.x - start.x, end.y - start.y)
    assert moved == pytest.approx(1.0, rel=0.05), moved


def test_encoder_ticks_match_the_distance_through_the_wheel_geometry():
    with hal.connect("sim", world="empty", seed=3, robot=NO_SLIP) as robot:
        start = robot.ground_truth()
        first = robot.encoders()
        robot.step()
        first = robot.encoders()
        drive_for(robot, 0.2, 0.0, 5.0)
        last = robot.encoders()
        end = robot.ground_truth()
        info = robot.info
    metres_per_tick = 2 * math.pi * info.wheel_radius / info.ticks_per_rev
    left = (last.ticks[0] - first.ticks[0]) * metres_per_tick
    right = -(last.ticks[1] - first.ticks[1]) * metres_per_tick     # right wheel counts down forward
    moved = math.hypot(end.x - start.x, end.y - start.y)
    assert left == pytest.approx(moved, abs=0.01)
    assert right == pytest.approx(moved, abs=0.01)
    assert info.ticks_per_rev == 3744


def test_slip_makes_the_wheels_turn_more_than_the_robot_moves():
    with hal.connect("sim", world="empty", seed=1, robot={"slip": 0.2, "turn_slip": 0.0}) as robot:
        drive_for(robot, 0.2, 0.0, 5.0)
        truth, odo = robot.ground_truth(), robot.odometry()
    assert truth.x == pytest.approx(0.8 * odo.x, rel=0.02)


def test_the_conformance_check_passes_on_sim():
    robot = hal.connect("sim", world="empty", seed=5)
    report = hal.check_backend(robot)
    assert report.ok and len(report.passed) == 11, str(report)
    assert not robot.connected


def test_commands_before_connect_are_refused_with_a_clear_error():
    robot = hal.make("sim", world="empty")
    with pytest.raises(hal.NotConnectedError, match="not connected.*hal.connect"):
        robot.drive(0.1, 0.0)
    with pytest.raises(hal.NotConnectedError):
        robot.scan()


def test_commands_after_close_are_refused_and_close_twice_is_safe():
    robot = hal.connect("sim", world="empty")
    robot.close()
    robot.close()
    with pytest.raises(hal.NotConnectedError):
        robot.step()


def test_commands_are_clamped_to_the_limits():
    with hal.connect("sim", world="empty", seed=1, limits=Limits(max_vx=0.3, max_wz=1.0)) as robot:
        drive_for(robot, 5.0, 0.0, 2.0)
        assert robot.velocity().vx == pytest.approx(0.3, rel=0.1)
        drive_for(robot, 0.0, -50.0, 2.0)
        assert robot.velocity().wz == pytest.approx(-1.0, rel=0.1)
        assert robot.clamped == 2
        with pytest.raises(hal.HalError, match="not a finite number"):
            robot.drive(float("nan"), 0.0)


def test_default_limits_are_0_8_m_s_and_pi_rad_s():
    limits = Limits()
    assert limits.max_vx == 0.8 and limits.max_wz == math.pi


def test_the_watchdog_stops_a_robot_whose_ticks_stall():
    import time
    with hal.connect("sim", world="empty", seed=1, watchdog=True, limits=Limits(stall_timeout=0.2)) as robot:
        drive_for(robot, 0.3, 0.0, 1.0)
        # The mission "hangs": no step until the watchdog has stopped the robot (a loaded machine
        # may also have stalled a tick of the drive above: that is a stall too, and counted).
        stalls, hung = robot.stalls, time.monotonic()
        deadline = hung + 30.0
        while robot.stalls == stalls and time.monotonic() < deadline:
            time.sleep(0.01)
        assert robot.stalls == stalls + 1
        before = robot.ground_truth()
        for _ in range(50):                   # the stop latched: the robot coasts to rest
            robot.step()
        after_coast = robot.ground_truth()
        for _ in range(50):
            robot.step()
        after = robot.ground_truth()
    assert math.hypot(after.x - after_coast.x, after.y - after_coast.y) < 1e-3
    assert math.hypot(after_coast.x - before.x, after_coast.y - before.y) < 0.05


def test_leaving_the_with_block_on_interrupt_stops_and_closes():
    robot = hal.connect("sim", world="empty", seed=1)
    with pytest.raises(KeyboardInterrupt):
        with robot:
            drive_for(robot, 0.3, 0.0, 0.5)
            raise KeyboardInterrupt
    assert not robot.connected
    assert robot.inner.sim.drivetrain.duty == [0.0, 0.0]


def test_unknown_backend_and_option_names_suggest_the_right_one():
    with pytest.raises(hal.HalError, match="did you mean 'sim'"):
        hal.connect("simm")
    with pytest.raises(hal.HalError, match="did you mean 'seed'"):
        hal.connect("sim", sed=1)
    with pytest.raises(hal.HalError, match=r"robot.slp.*did you mean 'robot.slip'"):
        hal.connect("sim", robot={"slp": 0.1})


@pytest.mark.parametrize("options, key, suggestion", [
    ({"slip": 0.1}, "slip", "robot.slip"),                    # a group's field given at the top
    ({"spin_rate": 5.0}, "spin_rate", "lidar.spin_rate"),
    ({"robot": {"spinrate": 5.0}}, "robot.spinrate", "lidar.spin_rate"),   # in the wrong group, misspelt
    ({"wrld": "empty"}, "wrld", "world"),
])
def test_an_unknown_sim_option_suggests_the_real_key_over_every_group(options, key, suggestion):
    for make in (lambda: hal.make("sim", **options), lambda: hal.footprint("sim", **options)):
        with pytest.raises(hal.UnknownOptionError) as e:
            make()
        assert (e.value.key, e.value.suggestion) == (key, suggestion)
        assert str(e.value) == f"sim backend: unknown option '{key}' (did you mean '{suggestion}'?)"


def test_ground_truth_is_wrapped_and_odometry_follows_the_firmware_convention():
    with hal.connect("sim", world="empty", seed=1, robot=NO_SLIP) as robot:
        drive_for(robot, 0.0, 2.0, 3.0)       # more than a full turn
        truth, odo = robot.ground_truth(), robot.odometry()
    assert -math.pi < truth.theta <= math.pi and -math.pi < odo.theta <= math.pi
    assert abs(math.remainder(truth.theta - odo.theta, 2 * math.pi)) < 0.1


def test_camera_frames_arrive_at_the_configured_rate_and_carry_intrinsics():
    with hal.connect("sim", world="maze_small", seed=1, camera_rate=10.0) as robot:
        for _ in range(250):                  # 5 s of sim time
            robot.step()
        frame = robot.camera()
        assert frame.image.shape == (480, 640, 3) and frame.image.dtype == np.uint8
        assert frame.K.shape == (3, 3)
        assert abs(robot.sim_extras.summary()["camera_frames"] - 50) <= 1


def test_realtime_pacing_goes_on_at_real_speed_after_a_pause():
    # A run paused in the viewer (or a CPU too slow for a while) leaves the sim behind wall
    # time; it must not then race through the missed seconds, as a real robot could not.
    import time

    from botlab.hal.backends.sim import SimRobot
    robot = SimRobot(world="empty", seed=1, realtime=True)      # the backend alone: its pacing
    robot.connect()
    try:
        dt = robot.info.period
        for _ in range(30):                               # past the first lidar scans (compiled once)
            robot.step()
        time.sleep(1.0)                                   # the pause: 50 periods
        t0 = time.monotonic()
        for _ in range(25):
            robot.step()
        # paced: 25 periods (0.5 s); racing to catch up: 25 steps of CPU (a few ms here)
        assert time.monotonic() - t0 >= 20 * dt
    finally:
        robot.close()


def test_the_footprint_is_the_simulated_chassis_plus_the_mbot_classics_clearance_margin():
    from botlab.hal.profiles import MBOT_CLASSIC
    from botlab.sim2d.mbot import MBotParams
    # Known before anything is built, and the same as the connected robot tells.
    before = hal.footprint("sim", world="empty")
    assert before.body_radius == MBotParams().body_radius == MBOT_CLASSIC.body_radius
    assert before.clearance_margin == MBOT_CLASSIC.clearance_margin > 0
    with hal.connect("sim", world="empty") as robot:
        assert (robot.info.body_radius, robot.info.clearance_margin) == (before.body_radius, before.clearance_margin)
        assert robot.info.clearance == pytest.approx(before.clearance)
    # A bigger simulated chassis: the footprint follows it, the margin stays.
    big = hal.footprint("sim", robot={"body_radius": 0.12})
    assert big.clearance == pytest.approx(0.12 + MBOT_CLASSIC.clearance_margin)
    with pytest.raises(hal.HalError, match="did you mean 'robot.body_radius'"):
        hal.footprint("sim", robot={"body_radus": 0.12})
    # The real MBot and a replayed log drive (or recorded) the same robot.
    assert hal.footprint("mbot") == hal.footprint("replay") == MBOT_CLASSIC.footprint


@pytest.mark.parametrize("field, value", [("max_vx", float("nan")), ("max_wz", float("inf")), ("max_duty", 2.0),
                                           ("stall_timeout", 0.0), ("stall_timeout", -1.0),
                                           ("stall_timeout", float("nan")), ("stall_timeout", float("inf"))])
def test_limits_that_would_switch_clamping_or_the_watchdog_off_are_refused(field, value):
    with pytest.raises(ValueError, match=f"Limits.{field}"):
        Limits(**{field: value})


def test_teleport_refuses_a_pose_that_is_not_finite():
    with hal.connect("sim", world="empty", seed=1) as robot:
        with pytest.raises(hal.HalError, match="finite"):
            robot.sim_extras.teleport(float("nan"), 0.0, 0.0)

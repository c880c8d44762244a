"""The `mbot` backend against the firmware and lidar emulators, in process, over real ptys.

The emulators run in this process (their own threads), so a test can look inside: the commands
the emulated firmware accepted (`PicoEmulator.commands`), its watchdog, the simulator behind it.
Every wait has a deadline; every emulator and robot is closed in teardown.
"""

from __future__ import annotations

import math
import os
import re
import threading
import time
import tty
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from botlab import hal
from botlab.hal.backends.mbot.ports import LIDAR_UDEV_LINK, PICO_UDEV_LINK, find_lidar_port, find_pico_port
from botlab.hal.backends.mbot.robot import MbotLinkError, MbotRobot
from botlab.hal.emulator.pico import PERIOD_US, PicoEmulator
from botlab.hal.emulator.rplidar import RplidarEmulator, queue_source
from botlab.hal.lcm import LogReader
from botlab.hal.mbot.rplidar import HEALTH_ERROR
from botlab.hal.mbot.servos import PwmServo, PwmServoBus
from botlab.hal.mbot.topics import BodyVelocityCommand, MotorPwmCommand, MotorVelocityCommand, OdometryReset
from botlab.hal.messages import Encoders, Imu, LidarScan, Pose2D, Twist2D


class Emulated:
    """A PicoEmulator and an RplidarEmulator sharing one simulator, started."""

    def __init__(self, lidar_health: int | None = None, **pico_options):
        self.pico = PicoEmulator(world="empty", seed=1, **pico_options)
        self.lidar = RplidarEmulator(queue_source(self.pico.subscribe_scans()))
        if lidar_health is not None:
            self.lidar.set_health(lidar_health, 0x8001)
        self.lidar.start()
        self.pico.start()
        self.robots = []

    def connect(self, wrapped: bool = True, **options):
        # A test that is not about the telemetry watchdog gives it 5 s, not the robot's 0.3 s: a
        # loaded machine can starve the emulator's threads for half a second (seen: 0.48 s).
        options = {"port": self.pico.port, "lidar_port": self.lidar.port, "log": None,
                   "telemetry_timeout": 5.0, **options}
        robot = hal.connect("mbot", **options) if wrapped else MbotRobot(**options)
        self.robots.append(robot)
        if not wrapped:
            robot.connect()
        return robot

    def close(self):
        for robot in self.robots:
            robot.close()
        self.pico.close()
        self.lidar.close()


@pytest.fixture
def emulated():
    made = []

    def make(**options):
        e = Emulated(**options)
        made.append(e)
        return e

    yield make
    for e in made:
        e.close()


def steps(robot, seconds: float) -> None:
    for _ in range(int(round(seconds / robot.info.period))):
        robot.step()


# --- finding the ports ----------------------------------------------------------------------

def _port(device, vid, pid, location=None):
    return SimpleNamespace(device=device, vid=vid, pid=pid, location=location, usb_interface_path=None)


def test_the_pico_protocol_port_is_interface_2_or_the_udev_link():
    pico_debug = _port("/dev/ttyACM0", 0x2E8A, 0x000B, "1-1.3:1.0")
    pico_data = _port("/dev/ttyACM1", 0x2E8A, 0x000B, "1-1.3:1.2")
    lidar = _port("/dev/ttyUSB0", 0x10C4, 0xEA60, "1-1.4:1.0")
    choice = find_pico_port([pico_debug, pico_data, lidar], exists=lambda p: False, usb=set())
    assert choice.path == "/dev/ttyACM1" and "interface 2" in choice.how
    # the udev link wins when it exists
    assert find_pico_port([pico_debug, pico_data], exists=lambda p: p == PICO_UDEV_LINK).path == PICO_UDEV_LINK
    # only the debug console: not the protocol port, and the notes say why
    only_debug = find_pico_port([pico_debug], exists=lambda p: False, usb=set())
    assert only_debug.path is None and "interface 2" in only_debug.notes[0] and "/dev/ttyACM0" in only_debug.notes[0]
    # a Pico in BOOTSEL (2e8a:0003) is not a tty, but the miss says so
    bootsel = find_pico_port([], exists=lambda p: False, usb={(0x2E8A, 0x0003)})
    assert bootsel.path is None and "bootloader" in bootsel.notes[0]
    assert "plugged in" in find_pico_port([], exists=lambda p: False, usb=set()).notes[0]
    assert find_lidar_port([pico_data, lidar], exists=lambda p: False).path == "/dev/ttyUSB0"
    assert find_lidar_port([], exists=lambda p: p == LIDAR_UDEV_LINK).path == LIDAR_UDEV_LINK
    assert find_lidar_port([pico_data], exists=lambda p: False).path is None


def test_backend_is_registered_and_refuses_bad_options():
    assert "mbot" in hal.backend_names()
    with pytest.raises(hal.HalError, match="1200 is refused.*bootloader"):
        hal.make("mbot", baudrate=1200)
    with pytest.raises(hal.HalError, match="did you mean 'lidar_port'"):
        hal.make("mbot", lidar_prot="/dev/x")
    with pytest.raises(hal.HalError, match="timesync_rate must be >= 2"):
        hal.make("mbot", timesync_rate=1.0)
    # a mission's simulator options are ignored, not refused
    robot = hal.make("mbot", world="empty", seed=3, lidar={"dropout": 0.0})
    assert sorted(robot.inner.options.ignored) == ["lidar", "seed", "world"]


def test_the_backend_package_gives_the_names_the_module_gave():
    """hal/backends/mbot.py became a package; what it exported is still importable from it
    (hal.BACKENDS and behaviors/doctor.py import from there)."""
    import botlab.hal.backends.mbot as mbot
    from botlab.hal.backends.mbot import forklift_loop, options, ports, robot
    assert sorted(mbot.__all__) == ["MbotLinkError", "MbotRobot", "OPTIONS", "PortChoice", "SIM_OPTIONS", "find_camera",
                                    "find_lidar_port", "find_pico_port", "make_servo_bus", "usb_ids"]
    assert (mbot.MbotRobot, mbot.MbotLinkError) == (robot.MbotRobot, robot.MbotLinkError)
    assert (mbot.find_pico_port, mbot.find_lidar_port, mbot.find_camera, mbot.usb_ids, mbot.PortChoice) == (
        ports.find_pico_port, ports.find_lidar_port, ports.find_camera, ports.usb_ids, ports.PortChoice)
    assert mbot.make_servo_bus is forklift_loop.make_servo_bus
    assert (mbot.OPTIONS, mbot.SIM_OPTIONS) == (options.OPTIONS, options.SIM_OPTIONS)
    assert type(hal.make("mbot", log=None).inner) is robot.MbotRobot


# --- connecting -------------------------------------------------------------------------------

def test_connect_converts_telemetry_and_measures_the_tick_rate(emulated):
    e = emulated()
    robot = e.connect(start=(0.5, -0.25, 1.0))
    assert robot.info.realtime and robot.info.backend == "mbot"
    steps(robot, 0.3)
    odo = robot.odometry()
    assert isinstance(odo, Pose2D) and odo.x == pytest.approx(0.5, abs=1e-6) and odo.theta == pytest.approx(1.0, abs=1e-6)
    assert isinstance(robot.encoders(), Encoders) and isinstance(robot.imu(), Imu)
    assert isinstance(robot.velocity(), Twist2D) and isinstance(robot.scan(), LidarScan)
    # message times are host epoch microseconds, as on the robot (timesync'd firmware, lidar stamped by the host)
    assert abs(odo.utime - time.time() * 1e6) < 1e6 and abs(robot.scan().utime - odo.utime) < 1e6
    inner = robot.inner
    rate = inner.telemetry_rate()
    # measured from the firmware's own utimes: its 40 ms repeat delay (plus the callback's time)
    # bounds it from above, give or take a timesync's re-offset; a loaded machine only slows it
    assert 0 < rate <= 1e6 / PERIOD_US * 1.04, rate
    assert inner.battery_volts() == pytest.approx(11.1, abs=0.01)
    report = inner.link_report()
    assert report["first_tick_discarded"] >= 7          # the first tick after sync (7 topics) is dropped
    assert report["decoder"]["bad_checksum"] == 0 and report["nonfinite_dropped"] == 0
    assert set(report["received"]) == {"Encoders", "Odometry", "Imu", "BodyVelocity", "MotorVelocity", "AnalogIn",
                                       "MotorPwm"}
    # the zero command went out before anything else, and the odometry was reset to the start
    sent = [m for _, m in e.pico.commands]
    assert sent[0] == BodyVelocityCommand(sent[0].utime) and isinstance(sent[1], OdometryReset)
    assert robot.places()["home"] == pytest.approx((0.5, -0.25, 1.0))


def test_check_backend_passes_against_the_emulator(emulated, tmp_path):
    """The HAL conformance checks, forklift included (hobby servos on a sysfs PWM tree in tmp)."""
    for channel in (0, 1):
        d = tmp_path / "pwmchip0" / f"pwm{channel}"
        d.mkdir(parents=True)
        for name in ("period", "duty_cycle", "enable"):
            (d / name).write_text("0\n")
    (tmp_path / "pwmchip0" / "export").write_text("")
    bus = PwmServoBus([PwmServo(0, 0), PwmServo(0, 1)], sysfs_root=tmp_path)
    e = emulated()
    robot = e.connect(servos=bus)
    report = hal.check_backend(robot, raise_on_failure=False)
    assert report.ok, str(report)
    assert len(report.passed) == 11


def test_commands_are_packets_the_firmware_obeys_and_close_stops_first(emulated, tmp_path):
    e = emulated()
    log = tmp_path / "mbot.lcm"
    robot = e.connect(log=log)
    robot.drive(0.2, 0.5)
    steps(robot, 0.1)
    last = e.pico.last_command
    assert isinstance(last, BodyVelocityCommand) and (last.vx, last.wz) == (pytest.approx(0.2), pytest.approx(0.5))
    robot.set_motor_pwm(0.3, -0.4)
    robot.set_wheel_velocity(2.0, -2.0)
    steps(robot, 0.06)
    kinds = [type(m) for _, m in list(e.pico.commands)[-2:]]
    assert kinds == [MotorPwmCommand, MotorVelocityCommand]
    robot.close()
    robot.close()                                        # safe twice
    last = e.pico.last_command
    assert isinstance(last, BodyVelocityCommand) and (last.vx, last.wz) == (0.0, 0.0)
    syncs = e.pico.stats.timesyncs
    time.sleep(0.5)
    assert e.pico.stats.timesyncs == syncs               # timesync stopped with close()
    with pytest.raises(hal.NotConnectedError):
        robot.drive(0.1, 0.0)
    # the recording: every topic both ways, in order; the zero command is the last command
    msgs = list(LogReader(log).messages())
    channels = {m.channel for m in msgs}
    assert {"MBOT_ENCODERS", "MBOT_ODOMETRY", "MBOT_IMU", "MBOT_VEL", "MBOT_MOTOR_VEL", "MBOT_MOTOR_PWM",
            "MBOT_ANALOG_IN", "MBOT_TIMESYNC", "MBOT_VEL_CMD", "MBOT_MOTOR_PWM_CMD", "MBOT_MOTOR_VEL_CMD",
            "MBOT_ODOMETRY_RESET", "LIDAR"} <= channels
    commands = [m for m in msgs if m.channel.endswith("_CMD")]
    assert commands[-1].channel == "MBOT_VEL_CMD" and commands[-1].value["vx"] == 0.0
    ts = [m.timestamp for m in msgs]
    assert ts == sorted(ts)
    # ... which the replay backend reads back
    with hal.connect("replay", log=str(log)) as replay:
        odometry, scans = [], 0
        while not replay.inner.finished:
            replay.step()
            scans += len(replay.scans())
            if replay.odometry() is not None:
                odometry.append(replay.odometry())
    assert scans >= 1 and odometry[-1].x > 0.01
    assert replay.inner.log_summary["warning_count"] == 0


def test_camera_frames_come_with_their_intrinsics(emulated, tmp_path):
    video = tmp_path / "camera.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (64, 48))
    for i in range(20):
        writer.write(np.full((48, 64, 3), i * 10, np.uint8))
    writer.release()
    K = np.array([[50.0, 0, 32], [0, 50.0, 24], [0, 0, 1]])
    e = emulated()
    robot = e.connect(lidar_port=False, camera=str(video), camera_options={"K": K, "width": 64, "height": 48})
    steps(robot, 0.2)
    frame = robot.camera()
    assert frame.image.shape == (48, 64, 3) and np.allclose(frame.K, K)
    assert robot.scan() is None and robot.info.extras["lidar"] == "off"


# --- bad input ------------------------------------------------------------------------------

def test_a_port_that_does_not_exist():
    robot = hal.make("mbot", port="/dev/ttyNOPE", log=None)
    with pytest.raises(hal.HalError, match="/dev/ttyNOPE does not exist"):
        robot.connect()


@pytest.mark.parametrize("noise", [b"", b"MBot debug console\r\n\x1b[2J" * 20])
def test_a_pty_that_is_not_an_mbot(noise):
    master, slave = os.openpty()
    tty.setraw(slave)
    stop = threading.Event()

    def chatter():
        while noise and not stop.wait(0.05):
            os.write(master, noise)

    thread = threading.Thread(target=chatter, daemon=True)
    thread.start()
    try:
        robot = hal.make("mbot", port=os.ttyname(slave), lidar_port=False, log=None)
        t0 = time.monotonic()
        with pytest.raises(hal.HalError, match="not answering as an MBot") as err:
            robot.connect()
        # it gave the port its connect_timeout (1 s) to answer, then gave up (no hang)
        timeout = robot.inner.options.connect_timeout
        assert timeout <= time.monotonic() - t0 < timeout + 10.0
        assert ("stayed silent" if not noise else "bytes arrived but not one valid frame") in str(err.value)
        assert not robot.connected
        # the host still sent a zero command and timesync: what an MBot would have needed
        os.set_blocking(master, False)
        sent = os.read(master, 4096)
        assert sent.startswith(bytes.fromhex("ff fe 14 00 eb d6 00"))
    finally:
        stop.set()
        thread.join(timeout=1)
        os.close(master)
        os.close(slave)


def test_a_lidar_in_protection_stop(emulated):
    e = emulated(lidar_health=HEALTH_ERROR)
    with pytest.raises(hal.HalError, match=r"lidar on .*RPLidar health is error \(protection stop\), error code 0x8001"):
        e.connect()
    # the Pico was left with a zero command: it was written before the port closed, and the
    # emulator's reader takes it in its own time (under load, after connect() has returned)
    deadline = time.monotonic() + 5.0
    while not (isinstance(e.pico.last_command, BodyVelocityCommand) and e.pico.last_command.vx == 0.0) \
            and time.monotonic() < deadline:
        time.sleep(0.01)
    last = e.pico.last_command
    assert isinstance(last, BodyVelocityCommand) and last.vx == 0.0


# --- failures mid-run -----------------------------------------------------------------------

def test_firmware_falling_silent_mid_run_stops_the_robot_then_raises(emulated):
    e = emulated()
    robot = e.connect(lidar_port=False, telemetry_timeout=0.3)
    robot.drive(0.2, 0.0)
    steps(robot, 0.3)
    e.pico.stop()                           # the firmware hangs: no telemetry, bytes pile up unread
    inner = robot.inner
    steps_taken = 0
    with pytest.raises(MbotLinkError, match="no telemetry from the MBot .* for .* s.*a stop command was sent") as err:
        for _ in range(100):
            steps_taken += 1
            robot.step()
    silence = float(re.search(r"for (\d+\.\d+) s", str(err.value)).group(1))
    assert silence >= inner.options.telemetry_timeout                  # not before the configured timeout
    # Each step waits for the next 20 ms period (never sooner; a late one does not race to catch
    # up), so the silence is found within the timeout's worth of steps, however late they come.
    assert steps_taken <= math.ceil(inner.options.telemetry_timeout / inner.options.period) + 2, steps_taken
    assert inner.stop_sent_at is not None and inner.failed_at <= inner.stop_sent_at   # stop sent once found
    odo = robot.odometry()                  # readings keep their last values
    assert odo is not None and odo.x > 0.02
    with pytest.raises(MbotLinkError):      # and every later step says so again
        robot.step()
    e.pico.step_once(input_timeout=0.2)     # the firmware wakes up and reads what the host sent
    drives = [m for _, m in e.pico.commands if isinstance(m, BodyVelocityCommand)]
    assert drives[-2].vx == pytest.approx(0.2) and (drives[-1].vx, drives[-1].wz) == (0.0, 0.0)


def test_the_port_vanishing_mid_run_is_a_clear_error_and_close_still_works(emulated):
    e = emulated()
    robot = e.connect()
    robot.drive(0.1, 0.0)
    steps(robot, 0.2)
    e.pico.close()                          # the USB cable: reads fail at once
    with pytest.raises(MbotLinkError, match="MBot link lost: reading /dev/pts/.* failed"):
        for _ in range(50):
            robot.step()
    robot.stop()                            # best effort, never raises
    robot.close()
    robot.close()


def test_commands_beyond_the_wheels_reach_the_firmware_scaled_keeping_their_curvature(emulated):
    from botlab.hal.mbot.topics import MotorVelocityCommand
    e = emulated()
    robot = e.connect(lidar_port=False)
    wl, base = robot.info.wheel_limits, robot.info.base_radius
    assert wl.right_forward == pytest.approx(0.6883, abs=1e-4)       # Table II, the backend's default
    robot.drive(0.8, 1.0)                                            # the right wheel would need 0.878 m/s
    steps(robot, 0.1)
    last = e.pico.last_command
    assert isinstance(last, BodyVelocityCommand)
    assert last.wz / last.vx == pytest.approx(1.0 / 0.8) and last.vx + base * last.wz == pytest.approx(wl.right_forward)
    robot.set_wheel_velocity(19.0, -19.0)                            # 0.795 m/s ahead, in the wheels' frames
    steps(robot, 0.1)
    last = e.pico.last_command
    assert isinstance(last, MotorVelocityCommand)
    left, right = last.velocity[0], last.velocity[1]
    assert left == pytest.approx(-right) and -right * robot.info.wheel_radius == pytest.approx(wl.right_forward)
    robot.stop()


def test_runner_ends_the_mission_cleanly_when_the_link_dies(emulated, tmp_path):
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    mission_file = tmp_path / "drive.yaml"
    mission_file.write_text("mission: drive\nrobot: {backend: sim, world: empty}\n"
                            "tree:\n  drive_to: {goal: [1.5, 0.0], max_speed: 0.1}\n")
    e = emulated()
    done = threading.Event()

    def unplug_once_driving():
        # The cable goes once the mission drives (not at a wall-clock time: a loaded machine may
        # still be connecting then).
        while not done.is_set():
            last = e.pico.last_command
            if getattr(last, "vx", 0.0) > 0.0:
                e.pico.close()
                return
            time.sleep(0.01)

    unplug = threading.Thread(target=unplug_once_driving, daemon=True)
    unplug.start()
    try:
        summary = run_mission(load_mission(mission_file), tmp_path / "run", backend="mbot", view=False,
                              robot_options={"port": e.pico.port, "lidar_port": False, "log": None}, timeout=10)
    finally:
        done.set()
        unplug.join()
    assert summary["status"] == "ERROR" and "MBot link lost" in summary["reason"]
    assert summary["link"]["failure"] and summary["sim_time_s"] < 10.0       # ended by the loss, not the timeout
    assert (tmp_path / "run" / "summary.json").exists()


def test_a_check_that_cannot_be_evaluated_fails_the_mission_on_the_robot_as_in_sim(emulated, tmp_path):
    """A check naming a figure this run does not give (`tracked_crates`: no crate was tracked)
    fails the run with the reason (a typo is refused before, at validate); the expectations
    under `ground_truth:` are not judged on the robot, and the summary says so."""
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    mission_file = tmp_path / "drive.yaml"
    mission_file.write_text("mission: drive\nrobot: {backend: sim, world: empty}\n"
                            "tree:\n  drive_to: {goal: [0.1, 0.0], max_speed: 0.2}\n"
                            "expect:\n  status: SUCCESS\n  checks: ['link.telemetry_hz > 0', 'len(tracked_crates) > 0']\n"
                            "  ground_truth: {final_pose_error: 0.05}\n")
    e = emulated()
    summary = run_mission(load_mission(mission_file), tmp_path / "run", backend="mbot", view=False,
                          robot_options={"port": e.pico.port, "lidar_port": False, "log": None}, timeout=30)
    assert summary["status"] == "SUCCESS"
    exp = summary["expectations"]
    assert not exp["passed"] and exp["failures"] == [
        "check 'len(tracked_crates) > 0': cannot evaluate: the summary has no 'tracked_crates' (this run did "
        "not give it)"]
    assert exp["not_judged"] == ["final_pose_error"] and "no ground truth on the mbot backend" in exp["not_judged_why"]


def test_timesync_silence_trips_the_firmware_watchdog_after_one_second(emulated):
    e = emulated()
    robot = e.connect(wrapped=False, lidar_port=False)      # no host stall watchdog, no step(): only the firmware acts
    robot.drive(0.2, 0.0)
    time.sleep(0.5)
    robot.set_timesync(False)
    deadline = time.monotonic() + 3.0
    while e.pico.comms_ok and time.monotonic() < deadline:
        time.sleep(0.005)
    assert not e.pico.comms_ok and e.pico.stats.watchdog_trips == 1
    silence = robot.clock.now() - robot.last_timesync        # since the last timesync went out
    # Not before 1 s (the firmware's watchdog); within a generous bound after, however loaded the
    # machine (the trip is seen by polling from this thread).
    assert 1.0 <= silence < 2.0, silence
    sent = e.pico.stats.packets_sent
    with e.pico.lock:
        assert e.pico.sim.drivetrain.duty == [0.0, 0.0]       # motors off at once, bypassing any filter
        x0 = e.pico.sim.true_pose()[0]
    time.sleep(0.3)                                           # the motors spin down (their lag) ...
    with e.pico.lock:
        x1 = e.pico.sim.true_pose()[0]
    time.sleep(0.2)
    with e.pico.lock:
        assert abs(e.pico.sim.true_pose()[0] - x1) < 0.003    # ... and the robot stands still
        assert max(abs(w) for w in e.pico.sim.drivetrain.omega) < 0.1
        x0 = e.pico.sim.true_pose()[0]
    assert e.pico.stats.packets_sent == sent                  # and the firmware went silent
    # the latched command resumes with the next timesync: that is why stopping means a zero command
    robot.set_timesync(True)
    time.sleep(0.4)
    with e.pico.lock:
        assert e.pico.comms_ok and e.pico.sim.true_pose()[0] > x0 + 0.02
    robot.close()
    with e.pico.lock:
        assert e.pico.last_command.vx == 0.0
    assert math.isfinite(silence)

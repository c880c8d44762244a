"""`botlab doctor` against the emulated MBot (in process): it finds what is there, measures the
firmware's tick rate, reads the battery and the lidar, and says what a mission needs that the
robot lacks — all before anything moves."""

from __future__ import annotations

import json
import os
import tty
from pathlib import Path

import pytest

from botlab.behaviors.cli import main
from botlab.hal.emulator.pico import PERIOD_US
from botlab.hal.emulator.program import build
from tests.hal.mbot._missions import robot_square

ROOT = Path(__file__).resolve().parents[3]
STACK = str(ROOT / "missions" / "stack_crates.yaml")


@pytest.fixture
def robot():
    made = []

    def start(**options):
        pico, lidar = build(**options)
        lidar.start()
        pico.start()
        made.append((pico, lidar))
        return pico, lidar

    yield start
    for pico, lidar in made:
        pico.close()
        lidar.close()


def doctor(capsys, *args) -> tuple[int, dict]:
    code = main(["doctor", "--json", "--duration", "0.5", *args])
    result = json.loads(capsys.readouterr().out)
    return code, {c["name"]: c for c in result["checks"]}


def firmware_rule_holds(fw: dict) -> bool:
    """The doctor's verdict on the tick rate it measured: the release loop's 20-26 Hz is "ok",
    a rate that fits no firmware (an emulator starved by a loaded machine) is a warning."""
    rate = fw["data"]["telemetry_hz"]
    if 20 <= rate <= 26:
        return fw["status"] == "ok" and "25 Hz loop of releases v1.0-v1.2" in fw["detail"]
    return fw["status"] == "warn" and "a stalled host or firmware?" in fw["detail"]


def test_doctor_measures_the_firmware_and_the_lidar_and_passes_a_mission_that_fits(robot, capsys, tmp_path):
    pico, lidar = robot()
    commands = len(pico.commands)
    code, checks = doctor(capsys, "--port", pico.port, "--lidar-port", lidar.port, "--mission",
                          str(robot_square(tmp_path)))
    assert code == 0                                   # a warning (a slow emulator) is no failure
    fw = checks["firmware"]
    # Measured from the firmware's own timestamps, not assumed: the emulated loop's 40 ms repeat
    # delay bounds it from above (a loaded machine only slows it), and the verdict follows the rate.
    assert 0 < fw["data"]["telemetry_hz"] <= 1e6 / PERIOD_US * 1.04 and firmware_rule_holds(fw)
    assert f"{fw['data']['telemetry_hz']:.1f} Hz telemetry measured over 0.5 s (Pico clock" in fw["detail"]
    assert fw["data"]["analog"]
    assert checks["battery"]["status"] == "ok" and checks["battery"]["data"]["volts"] == pytest.approx(11.1, abs=0.01)
    li = checks["lidar"]
    assert li["status"] == "ok" and "model 24" in li["data"]["info"] and li["data"]["health"]["status"] == "good"
    # revolutions counted from the scans' stamps; rays per revolution are the emulated lidar's
    # 2000 samples/s over its ~6.8 Hz spin, in sim time (whatever the machine's load)
    assert li["data"]["revolutions_hz"] > 0 and f"{li['data']['revolutions_hz']:.1f} revolutions/s" in li["detail"]
    assert 250 < li["data"]["rays_per_revolution"] < 350
    assert checks["camera"]["status"] == "skip" and checks["mission"]["status"] == "ok"
    # nothing moved: the only commands the firmware got were zero commands (no odometry reset either)
    sent = [m for _, m in list(pico.commands)[commands:]]
    assert sent and all(type(m).__name__ == "BodyVelocityCommand" and m.vx == 0.0 and m.wz == 0.0 for m in sent)


def test_doctor_says_what_a_mission_needs_that_the_robot_lacks(robot, capsys):
    pico, lidar = robot()
    code, checks = doctor(capsys, "--port", pico.port, "--lidar-port", "none", "--mission", STACK)
    assert code == 1
    m = checks["mission"]
    assert m["status"] == "fail"
    assert "StackCrates/slam needs a lidar" in m["detail"]
    assert "lift_crate" in m["detail"] and "need forklift servos" in m["detail"]
    assert "track_crates needs a camera" in m["detail"]
    assert "the place 'stack'" in m["detail"]
    assert "expect.max_collisions" in m["detail"] and "need ground truth" in m["detail"]
    assert m["data"]["needs"]["lidar"] == ["StackCrates/slam"]
    # the same mission fits the simulator
    code, checks = doctor(capsys, "--backend", "sim", "--mission", STACK)
    assert code == 0 and checks["mission"]["status"] == "ok"


def test_doctor_on_bad_ports_and_a_sick_lidar(robot, capsys, tmp_path):
    code, checks = doctor(capsys, "--port", "/dev/ttyNOPE", "--lidar-port", "none")
    assert code == 1 and checks["pico_port"]["status"] == "fail"
    assert "/dev/ttyNOPE does not exist" in checks["pico_port"]["detail"]
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        code, checks = doctor(capsys, "--port", os.ttyname(slave), "--lidar-port", "none")
    finally:
        os.close(master)
        os.close(slave)
    assert code == 1 and checks["firmware"]["status"] == "fail"
    assert "is not answering as an MBot" in checks["firmware"]["detail"]
    pico, lidar = robot(lidar_health="error", battery=0.0)
    code, checks = doctor(capsys, "--port", pico.port, "--lidar-port", lidar.port)
    assert code == 1
    assert checks["lidar"]["status"] == "fail" and "health is error (protection stop), error code 0x8001" in checks["lidar"]["detail"]
    assert checks["battery"]["status"] == "fail" and "no motor supply" in checks["battery"]["detail"]
    assert firmware_rule_holds(checks["firmware"])            # the firmware itself answers


def test_doctor_human_report(robot, capsys):
    pico, lidar = robot(lidar_health="warning")
    assert main(["doctor", "--port", pico.port, "--lidar-port", lidar.port, "--duration", "0.3"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("botlab doctor (mbot backend): ready")
    assert "WARN  lidar" in text and "health warning" in text
    assert main(["doctor", "--mission", str(ROOT / "missions" / "nope.yaml")]) == 2


def test_doctor_reads_the_camera_and_checks_its_calibration_size(capsys, tmp_path):
    import cv2
    import numpy as np
    video = tmp_path / "camera.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (64, 48))
    for i in range(40):
        writer.write(np.full((48, 64, 3), i * 5, np.uint8))
    writer.release()
    calibration = tmp_path / "camera.yaml"
    calibration.write_text("K: [[50, 0, 32], [0, 50, 24], [0, 0, 1]]\ndist: [0, 0, 0, 0, 0]\nwidth: 640\nheight: 480\n")
    code, checks = doctor(capsys, "--port", "/dev/ttyNOPE", "--lidar-port", "none", "--camera", str(video),
                          "--intrinsics", str(calibration))
    cam = checks["camera"]
    assert code == 1 and cam["status"] == "fail"
    assert cam["data"]["width"] == 64 and cam["data"]["height"] == 48 and cam["data"]["fps"] > 0   # it read frames
    assert "is for 640x480 images, not 64x48" in cam["detail"]


def test_doctor_without_a_mission_takes_robot_options_and_refuses_mission_parameters(capsys):
    assert main(["doctor", "--backend", "sim", "--set", "robot.world=maze_small"]) == 0
    assert "world maze_small" in capsys.readouterr().out
    assert main(["doctor", "--backend", "sim", "--set", "robot.world=nosuch"]) == 2
    assert "nosuch: no built-in world" in capsys.readouterr().err
    assert main(["doctor", "--backend", "sim", "--set", "speed=2"]) == 2
    assert "needs --mission" in capsys.readouterr().err


def test_the_lidar_checks_sentence_and_data_give_the_same_rate():
    # 6.6498 revolutions/s: the sentence said "6.6", the data 6.65 (read "6.7") — a loaded run of
    # the test above landed there.
    import numpy as np

    from botlab.behaviors.cli.doctor import lidar_result
    from botlab.hal.messages import LidarScan
    from types import SimpleNamespace
    n = 290
    period_us = 1e6 / 6.6498
    scans = [LidarScan(int(round(k * period_us)), np.ones(n), np.linspace(0, 6.28, n), np.zeros(n, np.int64),
                       np.zeros(n)) for k in range(3)]
    check = lidar_result("/dev/ttyUSB0", "RPLidar model 24", SimpleNamespace(status_name="good"), scans, {})
    rate = check.data["revolutions_hz"]
    assert rate == 6.65 and f"{rate:.1f} revolutions/s, 290 rays each" in check.detail

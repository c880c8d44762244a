"""End to end over pseudo-terminals: `botlab emulate` in one process, `botlab run --backend mbot`
in another, as a user would run them without a robot.

Wall time matters (the mbot backend runs in real time): the square mission runs one loop of a
0.3 m square (`--set loops=1 --set side=0.3`, about 22 s of robot time) instead of four 1 m loops
(115 s). Every subprocess is killed in teardown; every wait has a timeout. What is asserted is
order and presence, with bounds tied to the configured periods and tolerances, never how fast
this machine happened to be.
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import subprocess
import sys
import time
import tty
from pathlib import Path

import pytest

from botlab.behaviors.cli import main
from botlab.hal.emulator.pico import PERIOD_US
from botlab.hal.lcm import LogReader
from tests.hal.mbot._missions import SQUARE, robot_square

ROOT = Path(__file__).resolve().parents[3]
_SCRIPT = Path(sys.executable).with_name("botlab")
BOTLAB = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "botlab.behaviors.cli"]
SHORT = {"loops": 1, "side": 0.3}
#: [s] telemetry silence that ends a run here (the backend's default is 0.3 s).
LINK_TIMEOUT = 1.0
PICO_CHANNELS = ("MBOT_ENCODERS", "MBOT_ODOMETRY", "MBOT_IMU", "MBOT_VEL", "MBOT_MOTOR_VEL", "MBOT_ANALOG_IN",
                 "MBOT_MOTOR_PWM")


class EmulatorProcess:
    """`botlab emulate` (or `python -m botlab.hal.emulator`) as a subprocess; `ports` from its first line."""

    def __init__(self, tmp: Path, *extra: str, module: bool = False):
        self.report_path = tmp / "emulator.json"
        self.stderr = open(tmp / "emulator.err", "w")
        command = [sys.executable, "-m", "botlab.hal.emulator"] if module else [*BOTLAB, "emulate"]
        self.proc = subprocess.Popen([*command, "--report", str(self.report_path), *extra], cwd=ROOT,
                                     stdout=subprocess.PIPE, stderr=self.stderr, text=True)
        ready, _, _ = select.select([self.proc.stdout], [], [], 20.0)
        assert ready, "the emulator printed nothing within 20 s"
        self.first_line = self.proc.stdout.readline().strip()
        self.ports = dict(item.split("=", 1) for item in self.first_line.split())

    def stop(self, sig=signal.SIGTERM) -> dict | None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self.stderr.close()
        return json.loads(self.report_path.read_text()) if self.report_path.exists() else None


@pytest.fixture
def emulator(tmp_path):
    made = []

    def start(*extra, module=False):
        e = EmulatorProcess(tmp_path, *extra, module=module)
        made.append(e)
        return e

    yield start
    for e in made:
        if e.proc.poll() is None:
            e.proc.kill()
            e.proc.wait(timeout=5)
        if not e.stderr.closed:
            e.stderr.close()


def run_command(args, tmp: Path) -> subprocess.Popen:
    return subprocess.Popen([*BOTLAB, *args], cwd=tmp, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def last_waypoint(summary: dict) -> list[float]:
    """The pose estimate when the square's controller finished its last waypoint (its event)."""
    return [e for e in summary["events"] if e["kind"] == "waypoint_reached"][-1]["estimate"]


def test_square_mission_over_ptys_matches_the_sim_run(emulator, tmp_path):
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    square = robot_square(tmp_path)
    # The sim run of the same mission first: nothing else then competes with the mbot run's
    # real-time loop for the CPU.
    sim = run_mission(load_mission(square, overrides=SHORT), tmp_path / "sim", view=False)
    emu = emulator("--world", "empty", "--seed", "1")
    assert emu.first_line.startswith("pico=/dev/pts/") and " lidar=/dev/pts/" in emu.first_line
    out = tmp_path / "mbot"
    # A loaded machine can starve the emulator's process for longer than the default 0.3 s of
    # telemetry silence that ends a run (the rule has its own test, below): 1 s here.
    sets = [a for k, v in {**SHORT, "robot.telemetry_timeout": LINK_TIMEOUT}.items() for a in ("--set", f"{k}={v}")]
    proc = run_command(["run", str(square), "--backend", "mbot", "--port", emu.ports["pico"],
                        "--lidar-port", emu.ports["lidar"], *sets, "--out", str(out), "--json"], tmp_path)
    try:
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    report = emu.stop()
    assert proc.returncode == 0, stderr
    mbot = json.loads(stdout)

    assert mbot["status"] == sim["status"] == "SUCCESS"
    assert sim["expectations"]["passed"] and "not_judged" not in sim["expectations"]   # sim judges them all
    # Both controllers finish the last waypoint (the start) with the estimate within
    # `turn_tolerance` (0.02 rad) of its heading, having come within `tolerance` (0.02 m) of it
    # before the final turn on the spot; both estimates start at (0, 0, 0) (the mbot backend
    # resets the firmware odometry to the start), so the waypoints are the same. At that moment
    # the headings agree within 2 x 0.02 rad however loaded the machine, the positions within
    # 2 x 0.02 m and what the forward speed's ramp-down adds during the final turn.
    (xm, ym, tm), (xs, ys, ts) = last_waypoint(mbot), last_waypoint(sim)
    assert abs(math.remainder(tm - ts, 2 * math.pi)) < 2 * 0.02
    assert math.hypot(xm - xs, ym - ys) < 0.05
    # Then the turn command ramps down (max_turn_accel) and `stop` waits until the robot is still;
    # on the emulator each command takes effect at the firmware's next 40 ms tick and the motors
    # lag, and a loaded machine's late host ticks stretch the ramp (measured: 0.005 rad in sim,
    # 0.02 rad on an idle emulator, 0.06-0.11 rad on a loaded one): the robot stops, it does not
    # turn on.
    (xf, yf, tf) = mbot["final_pose"]
    assert math.hypot(xf - xm, yf - ym) < 0.05 and abs(math.remainder(tf - tm, 2 * math.pi)) < 0.25
    # The emulated robot really went round: the emulator's true pose is where the estimate says,
    # within the mission's own final_pose_error (0.1 m; the expectation the robot run does not
    # judge, for want of ground truth), so the two true end poses agree within 0.05 + 0.1 m + the
    # sim run's own error. (Measured on an idle machine: 0.002 m mbot estimate error; on a loaded
    # one the emulator's ticks jitter and the gyro integration drifts a few cm more.)
    xt, yt, tt = report["true_pose"]
    assert math.hypot(xf - xt, yf - yt) < 0.1
    assert math.hypot(xt - sim["true_pose"][0], yt - sim["true_pose"][1]) < 0.15 + sim["pose_error_m"]
    # the expectations needing ground truth are not judged on the robot, and said so; the rest are
    exp = mbot["expectations"]
    assert exp["passed"] and exp["failures"] == []
    assert exp["not_judged"] == ["final_pose_error", "max_collisions", "poses.gyrodometry.error < 0.5 * "
                                 "poses.encoders.error"]
    assert exp["not_judged_why"] == "expect.ground_truth: no ground truth on the mbot backend"
    link = mbot["link"]
    # the measured tick rate is the firmware's own (its 40 ms repeat delay: never above 25 Hz,
    # give or take a timesync's re-offset), not an assumed figure
    assert 0 < link["telemetry_hz"] <= 1e6 / PERIOD_US * 1.04
    assert link["decoder"]["bad_checksum"] == 0 and link["failure"] is None
    assert link["last_command"]["type"] == "BodyVelocityCommand" and link["last_command"]["vx"] == 0.0
    assert report["last_command"]["type"] == "BodyVelocityCommand" and report["last_command"]["vx"] == 0.0
    # The firmware's 1 s timesync watchdog never tripped while the host was syncing: at most once,
    # after the host closed (it stops timesync then, and the emulator is stopped only later).
    trips = report["pico"]["watchdog_trips"]
    assert trips == 0 or (trips == 1 and not report["comms_ok"]), report["pico"]
    assert report["pico"]["packets_dropped"] == 0
    # every run records all traffic as an LCM log, which `botlab replay` reads
    log = Path(link["log"])
    summary = LogReader(log).summary()
    assert set(PICO_CHANNELS) | {"LIDAR", "MBOT_TIMESYNC", "MBOT_VEL_CMD", "MBOT_ODOMETRY_RESET"} <= set(summary["channels"])
    assert summary["warning_count"] == 0
    assert main(["replay", str(log), "--slam", "none", "--out", str(tmp_path / "replay"), "--json"]) == 0


# The speed run on the emulated robot in real time is a benchmark (`botlab bench emulated`): its
# accuracy depends on how loaded the host is, so it is printed with the load, not asserted here.


def test_a_frozen_emulator_ends_the_run_with_a_stop_the_firmware_receives(emulator, tmp_path):
    """SIGSTOP the emulator mid-drive: the host hears nothing for telemetry_timeout (set to
    LINK_TIMEOUT: a loaded machine can starve the emulator for the default 0.3 s), writes a zero
    command and ends the run; the emulated firmware reads the bytes it was sent before it
    reports, and its last command is that zero command."""
    mission = tmp_path / "drive.yaml"
    mission.write_text("mission: drive\nrobot: {backend: sim, world: empty, seed: 1}\n"
                       "tree:\n  drive_to: {goal: [1.5, 0.0], max_speed: 0.1}\n")
    emu = emulator(module=True)                       # python -m botlab.hal.emulator
    out = tmp_path / "run"
    proc = run_command(["run", str(mission), "--backend", "mbot", "--port", emu.ports["pico"],
                        "--lidar-port", emu.ports["lidar"], "--set", f"robot.telemetry_timeout={LINK_TIMEOUT}",
                        "--out", str(out), "--json"], tmp_path)
    try:
        log = out / "mbot.lcm"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:            # the log is flushed every second: wait until it shows driving
            time.sleep(0.1)
            if log.exists() and any(m.value["vx"] > 0.05 for m in LogReader(log).messages(["MBOT_VEL_CMD"])):
                break
        else:
            pytest.fail("the run never started driving")
        emu.proc.send_signal(signal.SIGSTOP)
        stdout, stderr = proc.communicate(timeout=60)   # it ends by itself: no hang
    finally:
        if proc.poll() is None:
            proc.kill()
        if emu.proc.poll() is None:
            emu.proc.send_signal(signal.SIGCONT)
    assert proc.returncode == 1, stderr               # the work failed: exit 1, summary written
    summary = json.loads(stdout)
    assert summary["status"] == "ERROR"
    assert summary["reason"].startswith("MBot link lost: no telemetry from the MBot on /dev/pts/")
    assert "a stop command was sent" in summary["reason"]
    report = emu.stop()                               # it reads what it was sent before it reports
    last = report["last_command"]
    assert last["type"] == "BodyVelocityCommand" and (last["vx"], last["wz"]) == (0.0, 0.0)
    assert any(c["vx"] > 0.05 for c in report["last_commands"] if c["type"] == "BodyVelocityCommand") or \
        report["commands_received"] > 5
    # The stop, in order: after the last telemetry frame the host received, not before the
    # configured telemetry timeout had passed, and nothing but zero commands after it; within a
    # generous bound (50 control periods of 20 ms) however late a loaded machine's ticks come.
    msgs = list(LogReader(log).messages())
    last_frame = max(m.timestamp for m in msgs if m.channel in PICO_CHANNELS)
    after = [m for m in msgs if m.channel.endswith("_CMD") and m.timestamp > last_frame]
    first_zero = next(i for i, m in enumerate(after) if m.channel == "MBOT_VEL_CMD" and m.value["vx"] == 0.0)
    stop = after[first_zero]
    assert all(m.channel == "MBOT_VEL_CMD" and (m.value["vx"], m.value["wz"]) == (0.0, 0.0)
               for m in after[first_zero:])
    latency = (stop.timestamp - last_frame) * 1e-6
    assert LINK_TIMEOUT <= latency < LINK_TIMEOUT + 50 * 0.02, latency


# --- bad input: clear messages, exit 2, nothing moved -----------------------------------------

def test_run_refuses_a_port_that_does_not_exist(tmp_path, capsys):
    code = main(["run", str(robot_square(tmp_path)), "--backend", "mbot", "--port", "/dev/ttyNOPE", "--lidar-port",
                 "none", "--out", str(tmp_path / "run")])
    assert code == 2
    assert "the MBot port /dev/ttyNOPE does not exist" in capsys.readouterr().err


def test_run_refuses_a_pty_that_is_not_an_mbot(tmp_path, capsys):
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        code = main(["run", str(robot_square(tmp_path)), "--backend", "mbot", "--port", os.ttyname(slave),
                     "--lidar-port", "none", "--out", str(tmp_path / "run")])
    finally:
        os.close(master)
        os.close(slave)
    assert code == 2
    assert "is not answering as an MBot: no valid frame within 1 s after timesync" in capsys.readouterr().err


def test_run_refuses_a_lidar_in_protection_stop(tmp_path, capsys):
    from botlab.hal.emulator.program import build
    pico, lidar = build(lidar_health="error")
    lidar.start()
    pico.start()
    try:
        code = main(["run", str(robot_square(tmp_path)), "--backend", "mbot", "--port", pico.port, "--lidar-port",
                     lidar.port, "--out", str(tmp_path / "run")])
    finally:
        pico.close()
        lidar.close()
    assert code == 2
    assert "RPLidar health is error (protection stop), error code 0x8001" in capsys.readouterr().err


def test_run_refuses_a_mission_needing_devices_the_robot_lacks_before_connecting(tmp_path, capsys):
    code = main(["run", str(ROOT / "missions" / "stack_crates.yaml"), "--backend", "mbot", "--port", "/dev/ttyNOPE",
                 "--lidar-port", "none", "--out", str(tmp_path / "run")])
    assert code == 2
    err = capsys.readouterr().err
    assert "cannot run on the mbot backend (nothing moved)" in err
    assert "Pick/lift_crate" in err and "need forklift servos (robot.servos)" in err
    assert "name the place 'stack', which the mbot backend does not know" in err
    assert "expect.max_collisions, expect.checks[0] (stack, crates), expect.checks[1] (stack) need ground truth" in err
    assert "does not exist" not in err                 # refused before touching any port
    assert main(["run", str(SQUARE), "--port", "/dev/ttyACM0", "--out", str(tmp_path / "run")]) == 2
    assert "--port is for --backend mbot" in capsys.readouterr().err


def test_bench_serial_over_the_emulator_judges_its_decoding_target(capsys):
    # A decoding target out of reach: the bench says so and exits 1, the figures all there.
    assert main(["bench", "serial", "--samples", "4", "--target", "decode_vs_head=1e12", "--json"]) == 1
    out, err = capsys.readouterr()
    result = json.loads(out)
    assert result["missed"][0].startswith("decode_vs_head: ") and "frames per CPU second" in result["missed"][0]
    assert "targets missed:\n  - decode_vs_head" in err
    # Every command was seen taking effect (within the bench's 0.5 s wait, 12 firmware ticks),
    # after it was sent; the two start commands turned the wheels.
    lat = result["latency_ms"]
    assert lat["applied"]["n"] == 4 and lat["applied"]["min"] > 0
    assert lat["wheels"]["n"] == 2 and lat["wheels"]["min"] > 0
    # Decoding is timed in the decoding thread's CPU seconds, the wall time beside it (never less).
    for chunking in ("usb_64B", "read_4KiB"):
        d = result["decode"][chunking]
        assert d["frames"] > 0 and 0 < d["cpu_s"] <= d["wall_s"]
        assert d["frames_per_s"] >= d["frames_per_wall_s"] > 0
    # Every telemetry tick brought the firmware's 7 topics (the last one may be cut by the end).
    live = result["live"]
    assert 7 * live["ticks"] - 6 <= live["frames"] <= 7 * live["ticks"] and live["ticks"] > 10
    assert live["decoder"]["bad_checksum"] == 0

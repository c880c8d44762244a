"""End to end over pseudo-terminals: `botlab emulate` in one process, `botlab run --backend mbot`
in another, as a user would run them without a robot.

Wall time matters (the mbot backend runs in real time): the square mission runs one loop of a
0.3 m square (`--set loops=1 --set side=0.3`, about 22 s of robot time) instead of four 1 m loops
(115 s). Every subprocess is killed in teardown; every wait has a timeout.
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

from behaviors.cli import main
from hal.lcmlog import LogReader

ROOT = Path(__file__).resolve().parents[3]
_SCRIPT = Path(sys.executable).with_name("botlab")
BOTLAB = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "behaviors.cli"]
SQUARE = ROOT / "missions" / "square.yaml"
SHORT = {"loops": 1, "side": 0.3}
PICO_CHANNELS = ("MBOT_ENCODERS", "MBOT_ODOMETRY", "MBOT_IMU", "MBOT_VEL", "MBOT_MOTOR_VEL", "MBOT_ANALOG_IN",
                 "MBOT_MOTOR_PWM")


class EmulatorProcess:
    """`botlab emulate` (or `python -m hal.emulator`) as a subprocess; `ports` from its first line."""

    def __init__(self, tmp: Path, *extra: str, module: bool = False):
        self.report_path = tmp / "emulator.json"
        self.stderr = open(tmp / "emulator.err", "w")
        command = [sys.executable, "-m", "hal.emulator"] if module else [*BOTLAB, "emulate"]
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


def test_square_mission_over_ptys_matches_the_sim_run(emulator, tmp_path):
    emu = emulator("--world", "empty", "--seed", "1")
    assert emu.first_line.startswith("pico=/dev/pts/") and " lidar=/dev/pts/" in emu.first_line
    out = tmp_path / "mbot"
    sets = [a for k, v in SHORT.items() for a in ("--set", f"{k}={v}")]
    proc = run_command(["run", str(SQUARE), "--backend", "mbot", "--port", emu.ports["pico"],
                        "--lidar-port", emu.ports["lidar"], *sets, "--out", str(out), "--json"], tmp_path)
    try:
        # The sim run of the same mission, meanwhile: it is done (~2 s of CPU) while the mbot run
        # still starts up and stands still for its 3 s gyro-bias wait, so it disturbs no motion.
        from behaviors.mission import load_mission
        from behaviors.runner import run_mission
        sim = run_mission(load_mission(SQUARE, overrides=SHORT), tmp_path / "sim", view=False)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    report = emu.stop()
    assert proc.returncode == 0, stderr
    mbot = json.loads(stdout)

    assert mbot["status"] == sim["status"] == "SUCCESS"
    # Both runs stop when the controller has the estimate within `tolerance` (0.02 m) of the final
    # waypoint, the start, and within `turn_tolerance` (0.02 rad) of its heading; both estimates
    # start at (0, 0, 0) (the mbot backend resets the firmware odometry to the start). So they agree
    # within 2 x 0.02 m and 2 x 0.02 rad, plus what the robot coasts after the final turn: on the
    # emulator the stop takes effect at the firmware's next 40 ms tick, then the motors spin down
    # (measured: 0.005 rad in sim, up to ~0.02 rad on the emulator) -> 0.05 m, 0.08 rad.
    (xm, ym, tm), (xs, ys, ts) = mbot["final_pose"], sim["final_pose"]
    assert math.hypot(xm - xs, ym - ys) < 0.05
    assert abs(math.remainder(tm - ts, 2 * math.pi)) < 0.08
    # The emulated robot really went round: the emulator's true pose is where the estimate says,
    # within the mission's own final_pose_error (0.1 m; the expectation the run itself had to skip
    # for want of ground truth), so the two true end poses agree within 0.05 + 0.1 m + the sim
    # run's own error. (Measured on an idle machine: 0.002 m mbot estimate error; on a loaded one
    # the emulator's ticks jitter and the gyro integration drifts a few cm more.)
    xt, yt, tt = report["true_pose"]
    assert math.hypot(xm - xt, ym - yt) < 0.1
    assert math.hypot(xt - sim["true_pose"][0], yt - sim["true_pose"][1]) < 0.15 + sim["pose_error_m"]
    # expectations needing ground truth are skipped, not failed, on the robot
    assert mbot["expectations"]["passed"] and "final_pose_error" in mbot["expectations"]["skipped"]
    link = mbot["link"]
    assert 20 < link["telemetry_hz"] < 26 and link["decoder"]["bad_checksum"] == 0 and link["failure"] is None
    assert link["last_command"]["type"] == "BodyVelocityCommand" and link["last_command"]["vx"] == 0.0
    assert report["last_command"]["type"] == "BodyVelocityCommand" and report["last_command"]["vx"] == 0.0
    assert report["pico"]["watchdog_trips"] == 0 and report["pico"]["packets_dropped"] == 0
    # every run records all traffic as an LCM log, which `botlab replay` reads
    log = Path(link["log"])
    summary = LogReader(log).summary()
    assert set(PICO_CHANNELS) | {"LIDAR", "MBOT_TIMESYNC", "MBOT_VEL_CMD", "MBOT_ODOMETRY_RESET"} <= set(summary["channels"])
    assert summary["warning_count"] == 0
    assert main(["replay", str(log), "--slam", "none", "--out", str(tmp_path / "replay"), "--json"]) == 0


SPEED_RUN = ROOT / "missions" / "compete_speed_run.yaml"
#: drive_maze's checkpoints: the emulated robot knows the world's places only through options.
CHECKPOINTS = {"cp1": [1.75, 0.05], "cp2": [1.25, -0.55], "cp3": [1.2, -1.2], "cp4": [-0.1, -1.35]}


def test_the_speed_run_over_ptys_passes_its_mapping_lap_checkpoints_within_5_cm(emulator, tmp_path):
    """The event-1 mission as on the robot, in real time: SLAM on the emulated lidar, the pursuit
    controller through the checkpoints. One lap (the mapping lap, 23-31 s here) is scored: the
    emulator's true pose at each checkpoint's estimate time (`--truth`) is within the event's 5 cm.
    Measured on this 2-core machine shared at a load of 5-11: worst checkpoints 4.1-4.9 cm;
    the emulated robot's timing (its lidar and telemetry reach a loaded host late) makes its
    SLAM about twice as far off as the simulator's."""
    from behaviors.emulated import load_truth, true_errors
    truth_file = tmp_path / "truth.csv"
    emu = emulator("--world", "drive_maze", "--seed", "1", "--truth", str(truth_file))
    out = tmp_path / "mbot"
    places = [a for name, xy in CHECKPOINTS.items() for a in ("--set", f"robot.places.{name}={xy}")]
    proc = run_command(["run", str(SPEED_RUN), "--backend", "mbot", "--port", emu.ports["pico"],
                        "--lidar-port", emu.ports["lidar"], *places, "--timeout", "60", "--out", str(out), "--json",
                        # a shared test machine may hold the emulator's process up for a few tenths
                        # of a second: a robot's link would not stall so
                        "--set", "robot.telemetry_timeout=1.0"],
                       tmp_path)
    try:
        stdout, stderr = proc.communicate(timeout=150)
    finally:
        if proc.poll() is None:
            proc.kill()
    emu.stop()
    summary = json.loads(stdout)
    assert summary["status"] in ("TIMEOUT", "SUCCESS"), (summary["status"], summary["reason"], stderr[-2000:])
    rows = [r for r in true_errors(summary, load_truth(truth_file)) if r["node"].endswith("MappingLap")]
    assert [r["index"] for r in rows] == list(range(8)), (rows, summary["status"], summary["reason"])
    assert max(r["true_error_m"] for r in rows) <= 0.05, rows
    assert summary["link"]["failure"] is None


def test_a_frozen_emulator_ends_the_run_with_a_stop_the_firmware_receives(emulator, tmp_path):
    """SIGSTOP the emulator mid-drive: the host hears nothing for telemetry_timeout, writes a zero
    command and ends the run; after SIGCONT the emulated firmware reads the bytes it was sent, and
    its last command is that zero command."""
    mission = tmp_path / "drive.yaml"
    mission.write_text("mission: drive\nrobot: {backend: sim, world: empty, seed: 1}\n"
                       "tree:\n  drive_to: {goal: [1.5, 0.0], max_speed: 0.1}\n")
    emu = emulator(module=True)                       # python -m hal.emulator
    out = tmp_path / "run"
    proc = run_command(["run", str(mission), "--backend", "mbot", "--port", emu.ports["pico"],
                        "--lidar-port", emu.ports["lidar"], "--out", str(out), "--json"], tmp_path)
    try:
        log = out / "mbot.lcm"
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:            # the log is flushed every second: wait until it shows driving
            time.sleep(0.1)
            if log.exists() and any(m.value["vx"] > 0.05 for m in LogReader(log).messages(["MBOT_VEL_CMD"])):
                break
        else:
            pytest.fail("the run never started driving")
        emu.proc.send_signal(signal.SIGSTOP)
        frozen = time.monotonic()
        stdout, stderr = proc.communicate(timeout=20)
        ended = time.monotonic() - frozen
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
    assert ended < 5.0
    time.sleep(0.5)                                   # let the woken emulator read its input
    report = emu.stop()
    last = report["last_command"]
    assert last["type"] == "BodyVelocityCommand" and (last["vx"], last["wz"]) == (0.0, 0.0)
    assert any(c["vx"] > 0.05 for c in report["last_commands"] if c["type"] == "BodyVelocityCommand") or \
        report["commands_received"] > 5
    # stop latency: from the last telemetry frame the host received to the zero command it wrote
    msgs = list(LogReader(log).messages())
    last_frame = max(m.timestamp for m in msgs if m.channel in PICO_CHANNELS)
    stop = next(m for m in msgs if m.channel == "MBOT_VEL_CMD" and m.timestamp > last_frame and m.value["vx"] == 0.0)
    latency = (stop.timestamp - last_frame) * 1e-6
    assert 0.3 <= latency <= 0.3 + 0.25, latency              # telemetry_timeout + a period (+ scheduling)


# --- bad input: clear messages, exit 2, nothing moved -----------------------------------------

def test_run_refuses_a_port_that_does_not_exist(tmp_path, capsys):
    code = main(["run", str(SQUARE), "--backend", "mbot", "--port", "/dev/ttyNOPE", "--lidar-port", "none",
                 "--out", str(tmp_path)])
    assert code == 2
    assert "the MBot port /dev/ttyNOPE does not exist" in capsys.readouterr().err


def test_run_refuses_a_pty_that_is_not_an_mbot(tmp_path, capsys):
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        code = main(["run", str(SQUARE), "--backend", "mbot", "--port", os.ttyname(slave), "--lidar-port", "none",
                     "--out", str(tmp_path)])
    finally:
        os.close(master)
        os.close(slave)
    assert code == 2
    assert "is not answering as an MBot: no valid frame within 1 s after timesync" in capsys.readouterr().err


def test_run_refuses_a_lidar_in_protection_stop(tmp_path, capsys):
    from hal.emulator.program import build
    pico, lidar = build(lidar_health="error")
    lidar.start()
    pico.start()
    try:
        code = main(["run", str(SQUARE), "--backend", "mbot", "--port", pico.port, "--lidar-port", lidar.port,
                     "--out", str(tmp_path)])
    finally:
        pico.close()
        lidar.close()
    assert code == 2
    assert "RPLidar health is error (protection stop), error code 0x8001" in capsys.readouterr().err


def test_run_refuses_a_mission_needing_devices_the_robot_lacks_before_connecting(tmp_path, capsys):
    code = main(["run", str(ROOT / "missions" / "stack_crates.yaml"), "--backend", "mbot", "--port", "/dev/ttyNOPE",
                 "--lidar-port", "none", "--out", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err
    assert "cannot run on the mbot backend (nothing moved)" in err
    assert "Pick/lift_crate" in err and "need forklift servos (robot.servos)" in err
    assert "name the place 'stack', which the mbot backend does not know" in err
    assert "does not exist" not in err                 # refused before touching any port
    assert main(["run", str(SQUARE), "--port", "/dev/ttyACM0", "--out", str(tmp_path)]) == 2
    assert "--port is for --backend mbot" in capsys.readouterr().err


def test_bench_serial_over_the_emulator(capsys):
    assert main(["bench", "serial", "--samples", "4", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    lat = result["latency_ms"]
    assert lat["applied"]["n"] == 4 and 0 < lat["applied"]["median"] < 80     # applied at the next 40 ms tick
    assert lat["wheels"]["n"] == 2 and lat["wheels"]["median"] < 150
    assert result["decode"]["ratio_vs_release"] > 10                         # >> 25 Hz x 7 topics
    assert 150 < result["live"]["frames_per_s"] < 185

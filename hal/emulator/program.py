"""`botlab emulate`: an emulated MBot on pseudo-terminals, to try the `mbot` backend without a robot.

    $ botlab emulate --world empty --seed 1
    pico=/dev/pts/3 lidar=/dev/pts/4
    $ botlab run missions/square.yaml --backend mbot --port /dev/pts/3 --lidar-port /dev/pts/4

One `sim2d.Simulator` is the robot: a `PicoEmulator` (the Pico firmware's bytes on one pty)
steps it in wall time, and an `RplidarEmulator` (the RPLidar A1's bytes on another) turns the
revolutions it completes into samples. The first line on stdout is `pico=PATH lidar=PATH`
(flushed), so a script can read the ports; then it runs until SIGINT or SIGTERM, and prints what
happened to stderr (and, with `--report FILE`, writes it as JSON: the true pose, the firmware
counters, the last commands the firmware accepted; with `--truth FILE`, the true pose at every
published tick as CSV, stamped with the telemetry's utimes, to score a run's pose estimates and
checkpoints: `tools/emulated_checkpoints.py`).

Also `python -m botlab.hal.emulator ...`. Exit status 0 after a signal, 1 if the emulator failed, 2 for
bad input (an unknown world).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from dataclasses import asdict

HEALTH = {"ok": 0, "warning": 1, "error": 2}
#: The error code the emulated lidar reports with --lidar-health warning/error.
HEALTH_CODE = 0x8001


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("--world", default="empty", help="sim2d world name or file (default empty)")
    parser.add_argument("--seed", type=int, default=1, help="the simulator's seed (default 1)")
    parser.add_argument("--lidar-health", choices=sorted(HEALTH), default="ok",
                        help="what the lidar answers GET_HEALTH (error: it refuses to scan)")
    parser.add_argument("--battery", type=float, default=11.1, help="battery voltage MBOT_ANALOG_IN reports [V]")
    parser.add_argument("--report", metavar="FILE", default=None, help="on exit, write what happened as JSON here")
    parser.add_argument("--truth", metavar="FILE", default=None,
                        help="on exit, write the robot's true pose at every published tick here (CSV: utime_us, x_m, "
                             "y_m, theta_rad; the utimes of the telemetry, so a run's estimates can be scored)")
    return parser


def build(world: str = "empty", seed: int = 1, lidar_health: str = "ok", battery: float = 11.1,
          record_truth: bool = False):
    """(pico, lidar): the two emulators sharing one simulator, not started."""
    from botlab.hal.mbot.rplidar import DeviceHealth
    from .pico import PicoEmulator
    from .rplidar import RplidarEmulator, queue_source
    pico = PicoEmulator(world=world, seed=seed, battery_volts=battery, record_truth=record_truth)
    status = HEALTH[lidar_health]
    # Each simulated revolution goes out as soon as it is complete, so its rays reach the host
    # about when they were measured, as a device's do (RplidarEmulator's `pacing`).
    lidar = RplidarEmulator(queue_source(pico.subscribe_scans()),
                            health=DeviceHealth(status, HEALTH_CODE if status else 0), pacing="measured")
    return pico, lidar


def _command_dict(t_us: int, msg) -> dict:
    out = {"pico_time_s": round(t_us * 1e-6, 6), "type": type(msg).__name__}
    for key, value in asdict(msg).items():
        if key != "utime":
            out[key] = list(value) if isinstance(value, tuple) else value
    return out


def report(pico, lidar, wall: float) -> dict:
    """What the emulated robot did: true pose, odometry, firmware counters, last commands."""
    with pico.lock:
        x, y, th = pico.sim.true_pose()
        commands = list(pico.commands)
        odo = list(pico._odometry)
    return {
        "wall_time_s": round(wall, 3),
        "true_pose": [round(x, 5), round(y, 5), round(th, 5)],
        "firmware_odometry": [round(v, 5) for v in odo],
        "comms_ok": pico.comms_ok,
        "fault": pico.fault,
        "pico": asdict(pico.stats),
        "lidar": {"revolutions_sent": lidar.revolutions_sent, "samples_sent": lidar.samples_sent,
                  "requests": len(lidar.requests)},
        "commands_received": len(commands),
        "last_command": _command_dict(*commands[-1]) if commands else None,
        "last_commands": [_command_dict(t, m) for t, m in commands[-5:]],
    }


def write_truth(path, truth) -> None:
    """The emulator's true poses (`PicoEmulator.truth`) as CSV: utime_us, x_m, y_m, theta_rad."""
    with open(path, "w") as f:
        f.write("utime_us,x_m,y_m,theta_rad\n")
        for utime, x, y, th in truth or ():
            f.write(f"{utime},{x:.6f},{y:.6f},{th:.6f}\n")


def run(args) -> int:
    """Run the emulators until SIGINT/SIGTERM (the `botlab emulate` command)."""
    from botlab import sim2d
    try:
        pico, lidar = build(args.world, args.seed, args.lidar_health, args.battery,
                            record_truth=bool(getattr(args, "truth", None)))
    except sim2d.WorldError as e:
        print("botlab emulate: " + "\n".join(e.problems), file=sys.stderr)
        return 2
    except (sim2d.Sim2dError, ValueError, FileNotFoundError) as e:
        print(f"botlab emulate: {e}", file=sys.stderr)
        return 2
    done = threading.Event()
    previous = {}

    def on_signal(signum, frame):
        done.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, on_signal)
    wall0 = time.monotonic()
    failed = None
    try:
        lidar.start()
        pico.start()
        print(f"pico={pico.port} lidar={lidar.port}", flush=True)
        print(f"emulating an MBot in world '{args.world}' (seed {args.seed}); lidar health {args.lidar_health}; "
              f"Ctrl-C to stop", file=sys.stderr, flush=True)
        while not done.wait(0.2):
            if not pico.running:
                failed = "the Pico emulator stopped"
                break
    finally:
        try:
            pico.stop()
            pico.drain_input()               # what the host wrote last (a stop) is in the report
        except RuntimeError as e:
            failed = f"{e}: {e.__cause__}"
        summary = report(pico, lidar, time.monotonic() - wall0)
        try:
            pico.close()
        except RuntimeError as e:
            failed = failed or f"{e}: {e.__cause__}"
        try:
            lidar.close()
        except RuntimeError as e:
            failed = failed or str(e)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    summary["failed"] = failed
    if getattr(args, "truth", None):
        write_truth(args.truth, pico.truth)
    if args.report:
        with open(args.report, "w") as f:
            json.dump(summary, f, indent=2)
            f.write("\n")
    s = summary["pico"]
    print(f"emulator stopped after {summary['wall_time_s']:.1f} s: {s['ticks_published']} ticks published, "
          f"{s['timesyncs']} timesyncs, {summary['commands_received']} commands, {s['watchdog_trips']} watchdog "
          f"trips; true pose {summary['true_pose']}" + (f"; FAILED: {failed}" if failed else ""),
          file=sys.stderr, flush=True)
    return 1 if failed else 0


def main(argv=None) -> int:
    parser = add_arguments(argparse.ArgumentParser(
        prog="python -m botlab.hal.emulator", description="An emulated MBot (Pico firmware + RPLidar) on pseudo-terminals."))
    return run(parser.parse_args(argv))


__all__ = ["add_arguments", "build", "main", "report", "run", "write_truth"]

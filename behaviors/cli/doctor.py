"""`botlab doctor`: is this robot ready for this mission? Every check runs before anything moves.

    botlab doctor                                   # find the ports, check the firmware and lidar
    botlab doctor --port /dev/mbot_lcm --lidar-port /dev/rplidar --camera 0 --mission missions/square.yaml
    botlab doctor --json                            # one JSON object: {"ok": ..., "checks": [...]}

Checks, each `ok`, `warn`, `fail` or `skip` with what was seen and what to do:

* pico_port: where the Pico's protocol port is (given, the udev link /dev/mbot_lcm, or USB
  2e8a:000b interface 2), that it exists, and that no other program holds it open;
* firmware: connect (a zero command and timesync only), then the telemetry tick rate *measured*
  from the firmware's own timestamps over `--duration` seconds, the topics it sends (MBOT_ANALOG_IN
  only from v1.2.0), decoder errors;
* battery: the motor supply from MBOT_ANALOG_IN (ADC3 through its 1/5 divider);
* lidar: the RPLidar's info and health (an error status is a protection stop: it refuses to
  scan), then a short scan: revolutions per second and rays per revolution;
* camera: opens it (when one is given, or the mission needs one) and reads frames; with
  `--intrinsics`, that the calibration's image size is the camera's;
* forklift: the servos of the mission's `robot.servos`, pinged and read (not moved);
* mission: the mission validates, and uses only what this backend has — lidar nodes need a lidar,
  camera nodes a camera, fork nodes servos, mapping from given poses the ground truth only a
  simulator has, named places a place this robot knows.

Exit status 0 when nothing failed (warnings allowed), 1 when a check failed, 2 for bad usage (a
mission that does not validate, an unknown backend).

`run_options(...)` applies the same device rules to `botlab run --backend mbot`, so a run refuses to
start, before anything moves, when the mission needs a device that is not there.
"""

from __future__ import annotations

import glob
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..registry import Registry
from .common import EXIT_FAILED, EXIT_OK, UsageError, emit, mission_overrides, parse_sets, positive_float

#: Node types that command the fork (they need servos).
FORK_NODES = frozenset({"set_fork", "raise_fork", "lower_fork", "lift_crate", "place_on"})
#: Blackboard keys the runner fills from a device, and the device.
DEVICE_KEYS = {"/scan": "lidar", "/camera": "camera", "/forklift": "forklift"}
DEVICES = ("lidar", "camera", "forklift", "ground_truth")
#: Firmware tick rates (reference §3.1): releases v1.0-v1.2 run at 25 Hz (a 40 ms repeat delay
#: counted from the end of each tick: a little under); HEAD at 150-250 Hz.
RELEASE_RATE = (20.0, 26.0)
HEAD_RATE = (120.0, 260.0)
BATTERY_LOW_V, BATTERY_NONE_V = 10.0, 1.0


@dataclass
class Check:
    """One check's outcome: name, status (ok / warn / fail / skip), a sentence, and figures."""

    name: str
    status: str
    detail: str
    data: dict = field(default_factory=dict)


# =========================================================================================
# What a mission needs
# =========================================================================================

def mission_requirements(mission, registry: Registry | None = None) -> dict:
    """{device: [node paths]} for lidar, camera, forklift and ground_truth (the nodes, and the
    expectations outside `expect.ground_truth` that need it), and {"places": {name: [node
    paths]}} for the named places its pose parameters use."""
    from ..expect import truth_needs
    registry = registry or Registry.default()
    needs: dict = {d: [] for d in DEVICES}
    places: dict[str, list[str]] = {}
    for node in mission.nodes():
        spec = registry.nodes[node.type]
        for role in spec.reads:
            device = DEVICE_KEYS.get(node.keys.get(role))
            if device:
                needs[device].append(node.path)
        if node.type in FORK_NODES:
            needs["forklift"].append(node.path)
        if "/true_pose" in (node.keys.get(r) for r in spec.reads) and _uses_given_pose(node, mission):
            needs["ground_truth"].append(node.path)
        for p in spec.params:
            value = node.params.get(p.name)
            if p.type == "pose" and isinstance(value, str):
                places.setdefault(value, []).append(node.path)
            elif p.type == "poses" and isinstance(value, (list, tuple)):
                for v in value:
                    if isinstance(v, str):
                        places.setdefault(v, []).append(node.path)
    needs = {d: sorted(set(paths)) for d, paths in needs.items()}
    needs["ground_truth"] += truth_needs(mission.expect)
    needs["places"] = {k: sorted(set(v)) for k, v in places.items()}
    return needs


def _uses_given_pose(node, mission) -> bool:
    """Whether a node reading the `given_pose` role really uses it: `map` always, `slam` in
    mapping mode only."""
    if node.type == "map":
        return True
    if node.type == "slam":
        plugin = mission.plugins.get(node.params.get("plugin"))
        return plugin is not None and plugin[1].get("mode", "full") == "mapping"
    return False


def unmet(needs: dict, available: dict, backend: str) -> list[str]:
    """One sentence per requirement the robot cannot meet. `available`: {device: bool or a reason
    string (falsy = missing)} and {"places": set of names}."""
    problems = []
    what = {"lidar": "a lidar", "camera": "a camera", "forklift": "forklift servos (robot.servos)",
            "ground_truth": "ground truth (only a simulator has it)"}
    for device in DEVICES:
        if needs.get(device) and not available.get(device):
            why = available.get(f"{device}_why")
            problems.append(f"{', '.join(needs[device])} need{'s' if len(needs[device]) == 1 else ''} "
                            f"{what[device]}; the {backend} backend has none" + (f" ({why})" if why else "")
                            + (" (expectations needing it go under expect.ground_truth: judged in sim only)"
                               if device == "ground_truth" and any(n.startswith("expect.") for n in needs[device])
                               else ""))
    known = available.get("places", set())
    for name, paths in needs.get("places", {}).items():
        if name not in known:
            problems.append(f"{', '.join(paths)} name{'s' if len(paths) == 1 else ''} the place '{name}', which the "
                            f"{backend} backend does not know (places: {', '.join(sorted(known)) or 'none'}; add "
                            f"robot.places.{name}: [x, y, theta])")
    return problems


def _robot_places(robot_options: dict) -> set[str]:
    return {"home", "start"} | set((robot_options.get("places") or {}))


# =========================================================================================
# botlab run --backend mbot: the device options
# =========================================================================================

def _camera_source(value):
    if value is None:
        return None
    return int(value) if isinstance(value, str) and value.isdigit() else value


def run_options(args, mission, backend: str, out: Path) -> dict:
    """Robot options for `botlab run` from --port, --lidar-port, --camera, --intrinsics; checks
    the mission's devices before anything connects (UsageError when one is missing)."""
    flags = {"--port": getattr(args, "port", None), "--lidar-port": getattr(args, "lidar_port", None),
             "--camera": getattr(args, "camera", None), "--intrinsics": getattr(args, "intrinsics", None)}
    if backend != "mbot":
        used = [k for k, v in flags.items() if v]
        if used:
            raise UsageError(f"{', '.join(used)} {'is' if len(used) == 1 else 'are'} for --backend mbot; "
                             f"this run uses the {backend} backend")
        return {}
    from botlab.hal.backends.mbot import find_lidar_port
    robot = {k: v for k, v in mission.robot.items() if k != "backend"}
    needs = mission_requirements(mission)
    opts: dict = {"log": str(out / "mbot.lcm")}
    if args.port:
        opts["port"] = args.port
    lidar = args.lidar_port
    if lidar:
        opts["lidar_port"] = False if lidar == "none" else lidar
    camera = _camera_source(args.camera) or ("auto" if needs["camera"] else None)
    if camera is not None:
        opts["camera"] = camera
    if args.intrinsics:
        from botlab.plugins.vision import IntrinsicsError, load_intrinsics
        try:
            intr = load_intrinsics(args.intrinsics)
        except (IntrinsicsError, OSError) as e:
            raise UsageError(f"--intrinsics: {e}") from None
        cam = dict(robot.get("camera_options") or {})
        cam.update(K=intr.K, dist=intr.dist)
        if intr.width and intr.height:
            cam.setdefault("width", intr.width)
            cam.setdefault("height", intr.height)
        opts["camera_options"] = cam
    if lidar == "none":
        has_lidar, why = False, "--lidar-port none"
    elif lidar or robot.get("lidar_port"):
        has_lidar, why = True, None
    else:
        choice = find_lidar_port()
        has_lidar, why = choice.path is not None, "; ".join(choice.notes)
    has_camera, camera_why = camera is not None, None
    if camera == "auto":
        from botlab.hal.backends.mbot import find_camera
        found = find_camera()
        has_camera, camera_why = found.path is not None, "; ".join(found.notes)
    available = {"lidar": has_lidar, "lidar_why": why, "camera": has_camera, "camera_why": camera_why,
                 "forklift": bool(robot.get("servos")), "ground_truth": False, "places": _robot_places(robot)}
    problems = unmet(needs, available, "mbot")
    if problems:
        raise UsageError(f"{mission.path}: cannot run on the mbot backend (nothing moved):\n  " + "\n  ".join(problems))
    return opts


# =========================================================================================
# The checks
# =========================================================================================

def _holders(port: str) -> list[str]:
    """Other processes with `port` open ("PID (name)"), from /proc."""
    try:
        target = os.path.realpath(port)
    except OSError:
        return []
    out = []
    me = os.getpid()
    for fd_dir in glob.glob("/proc/[0-9]*/fd"):
        pid = int(fd_dir.split("/")[2])
        if pid == me:
            continue
        try:
            for fd in os.listdir(fd_dir):
                if os.path.realpath(os.path.join(fd_dir, fd)) == target:
                    name = Path(f"/proc/{pid}/comm").read_text().strip()
                    out.append(f"{pid} ({name})")
                    break
        except OSError:
            continue
    return out


def _port(port: str | None, find) -> tuple[str | None, str, tuple]:
    """(path, how it was found, notes): the given port, or what `find()` (a port finder of the
    mbot backend) chooses."""
    if port:
        return port, "given", ()
    choice = find()
    return choice.path, choice.how, tuple(choice.notes)


def check_pico_port(port: str | None) -> tuple[Check, str | None]:
    from botlab.hal.backends.mbot import find_pico_port
    path, how, notes = _port(port, find_pico_port)
    if path is None:
        return Check("pico_port", "fail", "no MBot found: " + "; ".join(notes)), None
    if not os.path.exists(path):
        return Check("pico_port", "fail", f"{path} does not exist: is the Pico plugged in?", {"port": path}), None
    data: dict = {"port": path, "found_by": how}
    if path.startswith("/dev/pts/"):
        return Check("pico_port", "ok", f"{path} ({how}; a pseudo-terminal: an emulator)", data), path
    holders = _holders(path)
    if holders:
        data["held_by"] = holders
        return Check("pico_port", "fail", f"{path} is open in {', '.join(holders)}: two readers race for the bytes; "
                                          "stop it (sudo systemctl stop mbot-lcm-serial)", data), None
    return Check("pico_port", "ok", f"{path} ({how})", data), path


def check_firmware(port: str, duration: float, connect_timeout: float = 1.0) -> tuple[list[Check], dict]:
    """Connect (no motion), measure the tick rate, read the battery."""
    from botlab import hal
    from botlab.hal.backends.mbot import MbotRobot
    robot = MbotRobot(port=port, lidar_port=False, log=None, reset_odometry=False, connect_timeout=connect_timeout)
    try:
        robot.connect()
    except hal.HalError as e:
        robot.close()
        return [Check("firmware", "fail", str(e), {"port": port}),
                Check("battery", "skip", "no firmware telemetry")], {"connected": False}
    try:
        t_end = time.monotonic() + duration
        while time.monotonic() < t_end:
            robot.step()
        report = robot.link_report()
        rate, arrival = robot.telemetry_rate(), robot.arrival_rate()
        volts = robot.battery_volts()
    except hal.HalError as e:
        return [Check("firmware", "fail", str(e), {"port": port}),
                Check("battery", "skip", "no firmware telemetry")], {"connected": True}
    finally:
        robot.close()
    received = report["received"]
    decoder = report["decoder"]
    expected = {"Encoders", "Odometry", "Imu", "BodyVelocity", "MotorVelocity", "MotorPwm"}
    missing = sorted(expected - set(received))
    has_analog = "AnalogIn" in received
    # Rounded once: the detail and the data then say the same figure (24.0496 was "24.0" in the
    # sentence and 24.05, read "24.1", in the data).
    rate = None if rate is None else round(rate, 2)
    arrival = None if arrival is None else round(arrival, 2)
    data = {"telemetry_hz": rate, "arrival_hz": arrival, "measured_s": duration,
            "received": received, "decoder": decoder, "analog": has_analog}
    bad = decoder["bad_checksum"] + decoder["wrong_size"] + decoder["unknown_topic"]
    if rate is None:
        status, detail = "fail", "fewer than two telemetry ticks arrived"
    else:
        if RELEASE_RATE[0] <= rate <= RELEASE_RATE[1]:
            build = "the 25 Hz loop of releases v1.0-v1.2" + (" (v1.2.0: it sends MBOT_ANALOG_IN)" if has_analog
                                                               else " (before v1.2.0: no MBOT_ANALOG_IN)")
            status = "ok"
        elif HEAD_RATE[0] <= rate <= HEAD_RATE[1]:
            build, status = "a ~200 Hz loop (firmware HEAD after June 2025)", "ok"
        else:
            build, status = "neither the 25 Hz release loop nor the ~200 Hz HEAD loop: a stalled host or firmware?", "warn"
        detail = f"{rate:.1f} Hz telemetry measured over {duration:g} s (Pico clock; {arrival or 0:.1f} Hz arriving): {build}"
        if missing:
            status, detail = "warn", detail + f"; missing topics {', '.join(missing)}"
        if bad:
            status, detail = "warn", detail + f"; {bad} damaged frames"
    checks = [Check("firmware", status, detail, data)]
    if volts is None:
        checks.append(Check("battery", "warn", "no MBOT_ANALOG_IN: firmware older than v1.2.0, battery unknown"))
    elif volts < BATTERY_NONE_V:
        checks.append(Check("battery", "fail", f"{volts:.2f} V: no motor supply (battery off or unplugged); the "
                                               "wheels will not turn", {"volts": round(volts, 3)}))
    elif volts < BATTERY_LOW_V:
        checks.append(Check("battery", "warn", f"{volts:.2f} V: low, charge it", {"volts": round(volts, 3)}))
    else:
        checks.append(Check("battery", "ok", f"{volts:.2f} V", {"volts": round(volts, 3)}))
    return checks, {"connected": True}


def check_lidar(port: str | None, scan_seconds: float = 1.0) -> tuple[Check, bool]:
    from botlab.hal.backends.mbot import find_lidar_port
    from botlab.hal.mbot.rplidar import Rplidar, RplidarError, RplidarHealthError
    if port == "none":
        return Check("lidar", "skip", "--lidar-port none"), False
    path, how, notes = _port(port, find_lidar_port)
    if path is None:
        return Check("lidar", "warn", "no lidar found: " + "; ".join(notes)), False
    if not os.path.exists(path):
        return Check("lidar", "fail", f"{path} does not exist: is the RPLidar plugged in?", {"port": path}), False
    lidar = Rplidar(path)
    data: dict = {"port": path, "found_by": how}
    try:
        lidar.connect()
        info = lidar.get_info()
        data["info"] = str(info)
        try:
            health = lidar.get_health()
        except RplidarHealthError as e:
            data["health"] = {"status": e.health.status_name, "error_code": e.health.error_code}
            return Check("lidar", "fail", f"{path}: {info}; {e}", data), False
        data["health"] = {"status": health.status_name, "error_code": health.error_code}
        lidar.start_scan(check_health=False)
        t0 = time.monotonic()
        scans = lidar.wait_for_scans(1, timeout=3.0)
        while time.monotonic() - t0 < scan_seconds:
            scans += lidar.wait_for_scans(1, timeout=max(0.05, scan_seconds - (time.monotonic() - t0)))
        lidar.stop_scan()
    except RplidarError as e:
        return Check("lidar", "fail", f"{path}: {e}", data), False
    finally:
        lidar.close()
    if len(scans) < 2:
        return Check("lidar", "fail", f"{path}: {info}, health {health.status_name}, but {len(scans)} revolutions in "
                                      f"{scan_seconds:g} s (is the motor spinning?)", data), False
    return lidar_result(path, info, health, scans, data), True


def lidar_result(path: str, info, health, scans, data: dict) -> Check:
    """The lidar check from two or more revolutions (`LidarScan`s, stamped [us]): their rate
    [revolutions/s] and median rays each, rounded once, so the sentence and the data say the
    same figure (6.6498 was "6.6" in the sentence and 6.65, read "6.7", in the data)."""
    span = (scans[-1].utime - scans[0].utime) * 1e-6
    rate = round((len(scans) - 1) / span, 2) if span > 0 else float("nan")
    rays = sorted(s.num_ranges for s in scans)[len(scans) // 2]
    data.update(revolutions_hz=rate, rays_per_revolution=rays)
    status = "ok" if health.status_name == "good" else "warn"
    return Check("lidar", status, f"{path}: {info}, health {health.status_name}; {rate:.1f} revolutions/s, "
                                  f"{rays} rays each", data)


def check_camera(source, intrinsics: str | None, seconds: float = 1.0) -> tuple[Check, bool]:
    from botlab.hal.backends.mbot import find_camera
    from botlab.hal.mbot.camera import Camera, CameraError
    if source in (None, "auto"):
        choice = find_camera()
        if choice.path is None:
            return Check("camera", "fail" if source == "auto" else "skip", "; ".join(choice.notes)), False
        source = choice.path
    source = _camera_source(source)
    cam = Camera(source, clock=lambda: int(time.monotonic() * 1e6))
    data: dict = {"source": str(source)}
    try:
        cam.connect()
        n0, t0 = cam.frames_grabbed, time.monotonic()
        time.sleep(seconds)
        fps = (cam.frames_grabbed - n0) / (time.monotonic() - t0)
        frame = cam.latest()
    except CameraError as e:
        return Check("camera", "fail", str(e), data), False
    finally:
        cam.close()
    if frame is None:           # the device opened but sent nothing within the window
        return Check("camera", "fail", f"{source}: opened, but no frame came in {seconds:g} s", data), False
    w, h = frame.width, frame.height
    fps = round(fps, 2)                 # once: the sentence and the data say the same figure
    data.update(width=w, height=h, fps=fps)
    detail, status = f"{source}: {w}x{h} at {fps:.1f} frames/s", "ok"
    if intrinsics:
        from botlab.plugins.vision import IntrinsicsError, load_intrinsics
        try:
            intr = load_intrinsics(intrinsics)
        except (IntrinsicsError, OSError) as e:
            return Check("camera", "fail", f"{detail}; --intrinsics: {e}", data), True
        if intr.width and intr.height and (intr.width, intr.height) != (w, h):
            status = "fail"
            detail += f"; the calibration {intrinsics} is for {intr.width}x{intr.height} images, not {w}x{h}"
        else:
            detail += f"; calibration {intrinsics}"
    return Check("camera", status, detail, data), status != "fail"


def check_forklift(robot_options: dict) -> tuple[Check, bool]:
    spec = robot_options.get("servos")
    if not spec:
        return Check("forklift", "skip", "no servos configured (robot.servos)"), False
    from botlab import hal
    from botlab.hal.backends.mbot import make_servo_bus
    from botlab.hal.forklift import ForkliftConfig
    from botlab.hal.mbot.servos import ForkliftServos, ServoError
    try:
        bus = make_servo_bus(spec)
        cfg = robot_options.get("forklift_config")
        fork = ForkliftServos(bus, ForkliftConfig.from_dict(cfg) if cfg else ForkliftConfig())
        with bus:
            try:
                height = fork.height()
            except ServoError:
                height = None
    except (ServoError, hal.HalError) as e:
        return Check("forklift", "fail", str(e)), False
    return Check("forklift", "ok", f"{bus.count} servos answer; fork at "
                                   + ("an unknown height (never commanded)" if height is None else f"{height:.3f} m"),
                 {"height": height}), True


def diagnose(backend: str = "mbot", port: str | None = None, lidar_port: str | None = None, camera=None,
             intrinsics: str | None = None, mission_path: str | None = None, duration: float = 1.0,
             sets: list | None = None) -> dict:
    """Every check; {"ok": bool, "checks": [Check as dict, ...], "backend": ...}. Raises MissionError
    for a mission that does not validate, UsageError for other bad input."""
    from ..mission import load_mission
    mission = needs = None
    if mission_path:
        # the robot options checked against the backend checked, not the mission's own (a
        # MissionError, one line per problem, when it does not validate)
        mission = load_mission(mission_path, overrides=mission_overrides(sets, backend=backend))
        needs = mission_requirements(mission)
    robot_options = {k: v for k, v in (mission.robot if mission else {}).items() if k != "backend"}
    if mission is None and sets:
        # No mission: only robot options mean something (the world, the ports, the servos).
        given = parse_sets(sets)
        others = sorted(k for k in given if k != "robot")
        if others:
            raise UsageError(f"--set {others[0]}=...: a mission parameter needs --mission M "
                             "(without one, only robot.* options apply)")
        robot_options.update(given.get("robot") or {})
    checks: list[Check] = []
    if backend == "sim":
        from botlab.hal.backends import sim as sim_backend
        world = robot_options.get("world", "drive_maze")
        try:
            w = sim_backend.describe_world(world)
        except sim_backend.WorldError as e:
            raise UsageError(f"world {world}: {e}") from None
        available: dict = {d: True for d in DEVICES}
        available["places"] = set(w["places"]) | {"home", "start"}
        checks.append(Check("sim", "ok", f"world {w['name']}: every device, ground truth, places "
                                         f"{', '.join(sorted(available['places']))}"))
    elif backend == "mbot":
        port_check, path = check_pico_port(port)
        checks.append(port_check)
        if path is not None:
            checks.extend(check_firmware(path, duration)[0])
        else:
            checks.append(Check("firmware", "skip", "no port"))
            checks.append(Check("battery", "skip", "no port"))
        lidar_check, has_lidar = check_lidar(lidar_port or robot_options.get("lidar_port"),
                                             scan_seconds=max(0.5, duration))
        checks.append(lidar_check)
        wants_camera = camera is not None or (needs is not None and needs["camera"])
        if wants_camera:
            cam_check, has_camera = check_camera(camera if camera is not None else "auto", intrinsics)
        else:
            cam_check, has_camera = Check("camera", "skip", "none given (--camera DEV) and the mission needs none"), False
        checks.append(cam_check)
        fork_check, has_fork = check_forklift(robot_options)
        checks.append(fork_check)
        available = {"lidar": has_lidar, "lidar_why": None if has_lidar else lidar_check.detail,
                     "camera": has_camera, "camera_why": None if has_camera else cam_check.detail,
                     "forklift": has_fork, "ground_truth": False, "places": _robot_places(robot_options)}
    else:
        raise UsageError(f"botlab doctor checks the mbot (or sim) backend, not '{backend}'")
    if mission is not None and needs is not None:      # needs is set with mission
        problems = unmet(needs, available, backend)
        used = [d for d in DEVICES if needs[d]]
        data = {"mission": str(mission.path), "needs": {d: needs[d] for d in DEVICES}, "places": needs["places"]}
        if problems:
            checks.append(Check("mission", "fail", f"{mission.name}: " + "; ".join(problems), data))
        else:
            checks.append(Check("mission", "ok", f"{mission.name}: validates; uses "
                                + (", ".join(used) if used else "no lidar, camera or forklift")
                                + (f" and places {', '.join(needs['places'])}" if needs["places"] else ""), data))
    ok = not any(c.status == "fail" for c in checks)
    return {"command": "doctor", "backend": backend, "ok": ok, "checks": [asdict(c) for c in checks]}


MARK = {"ok": "ok  ", "warn": "WARN", "fail": "FAIL", "skip": "skip"}


def format_report(result: dict) -> str:
    lines = [f"botlab doctor ({result['backend']} backend): " + ("ready" if result["ok"] else "NOT READY")]
    for c in result["checks"]:
        lines.append(f"  {MARK[c['status']]}  {c['name']:10s} {c['detail']}")
    return "\n".join(lines)


def run(args) -> int:
    result = diagnose(backend=args.backend, port=args.port, lidar_port=args.lidar_port, camera=args.camera,
                      intrinsics=args.intrinsics, mission_path=args.mission, duration=args.duration, sets=args.set)
    emit(args, result, format_report(result))
    if not args.json:
        sys.stdout.flush()
    return EXIT_OK if result["ok"] else EXIT_FAILED


def add_parser(sub) -> None:
    p = sub.add_parser("doctor", help="check the robot (ports, firmware rate, battery, lidar, camera) and that a "
                                      "mission fits it, before anything moves")
    p.add_argument("--backend", default="mbot", choices=["mbot", "sim"], help="the backend to check (default mbot)")
    p.add_argument("--port", default=None, help="the Pico's port (default: /dev/mbot_lcm, else found by USB id)")
    p.add_argument("--lidar-port", default=None, help="the RPLidar's port (default: /dev/rplidar, else by USB id); none: skip")
    p.add_argument("--camera", default=None, help="camera device index, path, pipeline or video file")
    p.add_argument("--intrinsics", default=None, metavar="FILE", help="camera calibration to check against the camera")
    p.add_argument("--mission", default=None, metavar="M", help="mission file whose nodes and devices to check")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="mission parameter or robot.option (repeatable)")
    p.add_argument("--duration", type=positive_float, default=1.0, help="seconds of telemetry to measure the rate over (default 1)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


__all__ = ["Check", "DEVICES", "FORK_NODES", "add_parser", "check_camera", "check_firmware", "check_forklift",
           "check_lidar", "check_pico_port", "run", "diagnose", "format_report", "mission_requirements",
           "run_options", "unmet"]

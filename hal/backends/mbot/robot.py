"""The `mbot` backend: the real MBot Classic, its Pico over USB serial, its RPLidar, camera and
forklift servos, behind the Robot contract.

    hal.connect("mbot")                                   # ports found by USB id / udev link
    hal.connect("mbot", port="/dev/mbot_lcm", lidar_port="/dev/rplidar", camera=0,
                camera_options={"width": 640, "height": 480, "rotate": 180, "K": K, "dist": dist},
                servos={"type": "dynamixel", "port": "/dev/ttyAMA0", "ids": [1, 2], "model": "XL320"},
                log="runs/today/mbot.lcm")

What it does on the wire (reference/mbot_serial_protocol.md §4.8, the host checklist):

* opens the Pico's binary protocol port (USB 2e8a:000b interface 2, `/dev/mbot_lcm`) with
  pyserial, 115200 8N1 raw, DTR on (never 1200 baud: that reboots the Pico to its bootloader);
* a reader thread never stops draining the port and decodes with the resynchronizing
  `StreamDecoder`; the first telemetry tick (a garbage `delta_time` after the first sync) and
  anything before it is dropped;
* a zero command goes out first, then a timesync thread starts at once and sends MBOT_TIMESYNC
  (host epoch microseconds) at `timesync_rate` >= 2 Hz; only timesync feeds the firmware's 1 s
  watchdog;
* every packet is one `write()`, only the ids a host may send (`encode_for_pico`);
* `stop()` is an explicit zero command (commands latch in the firmware with no timeout);
  `close()` sends a zero command, then stops timesync, then closes the ports (safe twice).

Time: `clock.now()` is wall seconds since connect; `step()` sleeps until the next control period
(`period`, default 0.02 s; the firmware publishes at ~25 Hz, so about every other step sees new
telemetry). Message `utime`s are host epoch microseconds, as on the robot: the firmware stamps
telemetry with the timesync'd clock, and lidar scans and camera frames are stamped with the same
host clock (`utime_now()`).

Failure is loud and safe: a port that does not exist, a port that is no MBot (no valid frame
within `connect_timeout` after the first timesync), a lidar in protection stop, a camera that
gives no frame — `connect()` raises `HalError` saying which and what to try, with nothing
moved. Telemetry that stops mid-run (port gone, firmware silent for `telemetry_timeout`), a lidar
that dies or falls silent, servos that fail: the next `step()` sends a zero command, then raises
`MbotLinkError` naming the cause; readings keep their last values.

Recording: with `log` (default "auto": `logs/mbot-YYYYmmdd-HHMMSS.lcm`; None to turn it off)
every packet in both directions goes to an LCM event log under the MBot channel names and types
(MBOT_ENCODERS, MBOT_ODOMETRY, MBOT_IMU, MBOT_VEL, MBOT_MOTOR_VEL, MBOT_MOTOR_PWM,
MBOT_ANALOG_IN, MBOT_TIMESYNC, MBOT_VEL_CMD, MBOT_MOTOR_PWM_CMD, MBOT_MOTOR_VEL_CMD,
MBOT_ODOMETRY_RESET, MBOT_ENCODERS_RESET) plus LIDAR, stamped with the host receive/send time,
as lcm-logger writes them; `botlab replay` and the `replay` backend read it.

Options:
  port               the Pico's protocol port; None: /dev/mbot_lcm, else USB 2e8a:000b interface 2
  baudrate           115200 (irrelevant for USB CDC; 1200 is refused)
  lidar_port         the RPLidar's port; None: /dev/rplidar, else USB 10c4:ea60 (none found: no
                     lidar); False: no lidar
  lidar_options      dict of `hal.mbot.rplidar.Rplidar` options (mount_yaw, ray_times, timeout)
  camera             None (no camera), a device index or path, a GStreamer pipeline, a video file,
                     "libcamera" (the Pi camera through libcamerasrc) or "auto" (first V4L2 camera)
  camera_options     dict of `hal.mbot.camera.Camera` options (width, height, fps, rotate, K, dist,
                     fourcc, api); K and dist as arrays (load them with plugins.vision.load_intrinsics)
  servos             None (no forklift), a `hal.mbot.servos.ServoBus`, or a dict:
                     {type: dynamixel, port, ids, model, baudrate, direction_gpio, max_speed} or
                     {type: pwm, channels: [[chip, channel], ...], frequency, sysfs_root}
  forklift_config    a `hal.forklift.ForkliftConfig` or its dict (default ForkliftConfig())
  period             control period [s] (default 0.02)
  timesync_rate      MBOT_TIMESYNC per second (default 5; at least 2)
  connect_timeout    [s] for the first valid frame after the first timesync (default 1.0)
  telemetry_timeout  [s] of telemetry silence mid-run that ends the run (default 0.3)
  lidar_timeout      [s] for the first revolution, and of lidar silence mid-run (default 3.0)
  start              (x, y, theta) the odometry is reset to on connect (default (0, 0, 0))
  reset_odometry     send MBOT_ODOMETRY_RESET(start) on connect (default True; the Pico keeps
                     its pose across host sessions otherwise)
  places             named places {name: [x, y, theta]}; `home` and `start` default to `start`
  log                LCM log path, "auto" (default) or None
  motor_calibration  the duty/speed lines the Pico's FRAM holds, {left: {slope_pos, intercept_pos,
                     slope_neg, intercept_neg}, right: {...}} (`botlab calibrate --json` prints
                     them); they give `info.wheel_limits`, the wheel speeds the host's safety layer
                     keeps body commands within (default: the report's Table II,
                     `hal.profiles.MBOT_CLASSIC_CALIBRATION`; None: no wheel limits)
  response_lag       [s] from a drive command to the motion it asks for showing in the odometry
                     read, as `info.response_lag` (default 0.1: the firmware acts on it at its
                     next 40 ms tick, 20 ms on average; the motors' lag, ~50 ms; the telemetry
                     read is 0-40 ms old; `botlab bench serial` measures the link's part)

Options a mission gives its simulator (world, seed, dt, substeps, camera_rate, realtime, robot,
lidar, imu, forklift) are ignored, so `botlab run mission.yaml --backend mbot` runs a mission
written for sim as it is.
"""

from __future__ import annotations

import dataclasses
import difflib
import glob
import logging
import math
import os
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import serial
from serial.tools import list_ports

from ..forklift import ForkliftConfig
from ..messages import (
    CameraFrame, Encoders, ForkliftState, Imu, LidarScan, MotorPwm, MotorVelocity, Pose2D, RobotInfo, Twist2D,
    WheelLimits, wrap_angle,
)
from ..mbot import topics
from ..mbot.protocol import StreamDecoder, encode_for_pico
from ..profiles import MBOT_CLASSIC, MBOT_CLASSIC_CALIBRATION
from ..robot import Clock, HalError, NotConnectedError, NotSupportedError, Robot, WallClock

log = logging.getLogger(__name__)

OPTIONS = ("port", "baudrate", "lidar_port", "lidar_options", "camera", "camera_options", "servos",
           "forklift_config", "period", "timesync_rate", "connect_timeout", "telemetry_timeout", "lidar_timeout",
           "start", "reset_odometry", "places", "log", "motor_calibration", "response_lag")
#: Options of the sim backend that a mission may carry; the mbot backend ignores them.
SIM_OPTIONS = ("world", "seed", "dt", "substeps", "camera_rate", "realtime", "robot", "lidar", "imu", "forklift")

PICO_VID, PICO_PID, PICO_BOOTSEL_PID = 0x2E8A, 0x000B, 0x0003
#: The binary protocol is CDC #1 = USB interfaces 2 (control) and 3 (data); 0/1 is the debug console.
PICO_DATA_INTERFACE = 2
LIDAR_VID, LIDAR_PID = 0x10C4, 0xEA60          # the CP210x on the RPLidar's USB adapter
PICO_UDEV_LINK, LIDAR_UDEV_LINK = "/dev/mbot_lcm", "/dev/rplidar"
DEFAULT_BAUDRATE = 115200
FORBIDDEN_BAUDRATE = 1200                      # reboots the Pico into BOOTSEL (§1.3)
MIN_TIMESYNC_RATE = 2.0                        # Hz: the firmware's watchdog is 1 s (§4.2)
FORK_PERIOD = 0.05                             # [s] the forklift thread's step
LOG_FLUSH_PERIOD = 0.25                        # [s] the recording reaches the disk at least this often
DEFAULT_RESPONSE_LAG = 0.1                     # [s] see the response_lag option

#: Pico -> host topic class -> LCM channel and type of the recording.
TELEMETRY_CHANNELS = {
    topics.Encoders: "MBOT_ENCODERS", topics.Odometry: "MBOT_ODOMETRY", topics.Imu: "MBOT_IMU",
    topics.BodyVelocity: "MBOT_VEL", topics.MotorVelocity: "MBOT_MOTOR_VEL", topics.MotorPwm: "MBOT_MOTOR_PWM",
    topics.AnalogIn: "MBOT_ANALOG_IN",
}
COMMAND_CHANNELS = {
    topics.Timesync: "MBOT_TIMESYNC", topics.BodyVelocityCommand: "MBOT_VEL_CMD",
    topics.MotorPwmCommand: "MBOT_MOTOR_PWM_CMD", topics.MotorVelocityCommand: "MBOT_MOTOR_VEL_CMD",
    topics.OdometryReset: "MBOT_ODOMETRY_RESET", topics.EncodersReset: "MBOT_ENCODERS_RESET",
}


class MbotLinkError(HalError):
    """The robot stopped answering mid-run (the Pico's port failed or fell silent, the lidar died,
    the servos failed). Raised by `step()` after a zero command was sent (when the port allowed)."""


# =========================================================================================
# Finding the devices
# =========================================================================================

@dataclass(frozen=True)
class PortChoice:
    """Where a device was found: `path` (None: not found), how it was found, and notes that
    explain a miss (a Pico in its bootloader, a Pico whose protocol interface is missing)."""

    path: str | None
    how: str
    notes: tuple[str, ...] = ()


def _interface_number(info) -> int | None:
    """The USB interface number of a pyserial ListPortInfo: from its location ("1-1.3:1.2" ->
    2), else from sysfs (bInterfaceNumber)."""
    location = getattr(info, "location", None) or ""
    if ":" in location:
        tail = location.rsplit(":", 1)[1].split(".")
        if len(tail) >= 2 and tail[-1].isdigit():
            return int(tail[-1])
    iface_path = getattr(info, "usb_interface_path", None)
    if iface_path:
        try:
            return int(Path(iface_path, "bInterfaceNumber").read_text().strip(), 16)
        except (OSError, ValueError):
            pass
    return None


def usb_ids(sysfs_root: str = "/sys/bus/usb/devices") -> set[tuple[int, int]]:
    """(vid, pid) of every USB device (from sysfs; empty where there is none)."""
    out = set()
    for d in glob.glob(os.path.join(sysfs_root, "*")):
        try:
            vid = int(Path(d, "idVendor").read_text().strip(), 16)
            pid = int(Path(d, "idProduct").read_text().strip(), 16)
        except (OSError, ValueError):
            continue
        out.add((vid, pid))
    return out


def find_pico_port(comports=None, exists=os.path.exists, usb=None) -> PortChoice:
    """The Pico's binary protocol port: the udev link /dev/mbot_lcm, else the tty of USB
    2e8a:000b whose interface number is 2 (never the debug console, interface 0). `comports`,
    `exists` and `usb` (a set of (vid, pid)) are injectable for tests."""
    if exists(PICO_UDEV_LINK):
        return PortChoice(PICO_UDEV_LINK, f"udev link {PICO_UDEV_LINK}")
    ports = list(list_ports.comports()) if comports is None else list(comports)
    picos = [p for p in ports if p.vid == PICO_VID and p.pid == PICO_PID]
    data = sorted((p for p in picos if _interface_number(p) == PICO_DATA_INTERFACE), key=lambda p: p.device)
    if data:
        return PortChoice(data[0].device, f"USB {PICO_VID:04x}:{PICO_PID:04x} interface {PICO_DATA_INTERFACE}")
    notes = []
    if picos:
        notes.append(f"a Pico is on USB ({', '.join(sorted(p.device for p in picos))}) but none of its ports is "
                     f"interface {PICO_DATA_INTERFACE} (the binary protocol): is the MBot firmware flashed? "
                     f"(interface 0 is the debug console, never the protocol)")
    ids = usb_ids() if usb is None else usb
    if (PICO_VID, PICO_BOOTSEL_PID) in ids:
        notes.append(f"a Pico is in its bootloader (USB {PICO_VID:04x}:{PICO_BOOTSEL_PID:04x}, BOOTSEL): flash the "
                     "MBot firmware or reboot it (mbot-upload-firmware run)")
    if not notes:
        notes.append(f"no {PICO_UDEV_LINK} and no USB {PICO_VID:04x}:{PICO_PID:04x}: is the Pico plugged in and "
                     "powered? (the MBot udev rules create /dev/mbot_lcm)")
    return PortChoice(None, "not found", tuple(notes))


def find_lidar_port(comports=None, exists=os.path.exists) -> PortChoice:
    """The RPLidar's port: the udev link /dev/rplidar, else the tty of its CP210x (10c4:ea60)."""
    if exists(LIDAR_UDEV_LINK):
        return PortChoice(LIDAR_UDEV_LINK, f"udev link {LIDAR_UDEV_LINK}")
    ports = list(list_ports.comports()) if comports is None else list(comports)
    found = sorted((p for p in ports if p.vid == LIDAR_VID and p.pid == LIDAR_PID), key=lambda p: p.device)
    if found:
        return PortChoice(found[0].device, f"USB {LIDAR_VID:04x}:{LIDAR_PID:04x} (CP210x)")
    return PortChoice(None, "not found", (f"no {LIDAR_UDEV_LINK} and no USB {LIDAR_VID:04x}:{LIDAR_PID:04x} "
                                          "(the RPLidar's CP210x adapter): is the lidar plugged in?",))


def find_camera(exists=os.path.exists) -> PortChoice:
    """The first V4L2 camera: a USB camera's /dev/v4l/by-id/*-video-index0, else /dev/video0. (A
    Pi CSI camera is read through libcamera: use camera="libcamera".)"""
    by_id = sorted(glob.glob("/dev/v4l/by-id/*-video-index0"))
    if by_id:
        return PortChoice(by_id[0], "V4L2 by-id")
    if exists("/dev/video0"):
        return PortChoice("/dev/video0", "/dev/video0")
    return PortChoice(None, "not found", ("no V4L2 camera (/dev/video*); a Pi CSI camera needs camera=libcamera",))


def _pose3(value, what: str) -> tuple[float, float, float]:
    try:
        v = [float(x) for x in value]
    except (TypeError, ValueError):
        raise HalError(f"mbot option {what} must be [x, y] or [x, y, theta] (m, m, rad), got {value!r}") from None
    if len(v) == 2:
        v.append(0.0)
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise HalError(f"mbot option {what} must be [x, y] or [x, y, theta] (m, m, rad), got {value!r}")
    return v[0], v[1], wrap_angle(v[2])


def make_servo_bus(spec):
    """A ServoBus from the `servos` option (an instance, or a dict; see the module docstring)."""
    from ..mbot import servos as sv
    if spec is None or isinstance(spec, sv.ServoBus):
        return spec
    if not isinstance(spec, dict):
        raise HalError(f"mbot option servos must be a dict or a ServoBus, got {spec!r}")
    spec = dict(spec)
    kind = spec.pop("type", "dynamixel")
    try:
        if kind == "dynamixel":
            model = spec.pop("model", "XL320")
            ids = spec.pop("ids", [1, 2])
            gpio = spec.pop("direction_gpio", 18)
            direction = sv.GpiodDirection(line=int(gpio)) if gpio is not None else None
            return sv.DynamixelBus(spec.pop("port", "/dev/ttyAMA0"), [sv.DynamixelServo(int(i), model) for i in ids],
                                   direction=direction, **spec)
        if kind == "pwm":
            channels = spec.pop("channels", [[0, 0], [0, 1]])
            return sv.PwmServoBus([sv.PwmServo(chip=int(c), channel=int(n)) for c, n in channels], **spec)
    except TypeError as e:
        raise HalError(f"mbot option servos: {e}") from None
    raise HalError(f"mbot option servos.type must be 'dynamixel' or 'pwm', got {kind!r}")


# =========================================================================================
# The backend
# =========================================================================================

class MbotRobot(Robot):
    """The MBot Classic over its serial ports. Built unconnected; see the module docstring."""

    backend = "mbot"

    def __init__(self, **options):
        unknown = [k for k in options if k not in OPTIONS and k not in SIM_OPTIONS]
        if unknown:
            hint = difflib.get_close_matches(unknown[0], OPTIONS, n=1)
            suggestion = f" (did you mean '{hint[0]}'?)" if hint else f" (options: {', '.join(OPTIONS)})"
            raise HalError(f"mbot backend: unknown option '{unknown[0]}'{suggestion}")
        self.ignored_options = {k: options[k] for k in SIM_OPTIONS if k in options}
        if self.ignored_options:
            log.info("mbot backend: ignoring the simulator's options %s", ", ".join(self.ignored_options))
        self.options = {k: v for k, v in options.items() if k in OPTIONS}
        self.port_option = options.get("port")
        self.baudrate = int(options.get("baudrate", DEFAULT_BAUDRATE))
        if self.baudrate == FORBIDDEN_BAUDRATE:
            raise HalError("mbot option baudrate=1200 is refused: on the MBot's Pico, 1200 baud reboots it into "
                           "its bootloader (BOOTSEL); the rate is irrelevant for USB CDC, use 115200")
        lidar_port = options.get("lidar_port")
        self.lidar_option = False if lidar_port in (False, "none", "off", "") else lidar_port
        self.lidar_options = dict(options.get("lidar_options") or {})
        self.camera_option = options.get("camera")
        self.camera_options = dict(options.get("camera_options") or {})
        self.servos_option = options.get("servos")
        fc = options.get("forklift_config")
        try:
            self.forklift_config = fc if isinstance(fc, ForkliftConfig) else (
                ForkliftConfig.from_dict(fc) if fc else ForkliftConfig())
        except TypeError as e:
            raise HalError(f"mbot option forklift_config: {e}") from None
        self.period = float(options.get("period", 0.02))
        if not 0.001 <= self.period <= 1.0:
            raise HalError(f"mbot option period must be in [0.001, 1] s, got {self.period}")
        self.timesync_rate = float(options.get("timesync_rate", 5.0))
        if not self.timesync_rate >= MIN_TIMESYNC_RATE:
            raise HalError(f"mbot option timesync_rate must be >= {MIN_TIMESYNC_RATE:g} Hz (the firmware stops the "
                           f"motors after 1 s without timesync), got {self.timesync_rate}")
        self.connect_timeout = float(options.get("connect_timeout", 1.0))
        self.telemetry_timeout = float(options.get("telemetry_timeout", 0.3))
        self.lidar_timeout = float(options.get("lidar_timeout", 3.0))
        for name in ("connect_timeout", "telemetry_timeout", "lidar_timeout"):
            if not getattr(self, name) > 0:
                raise HalError(f"mbot option {name} must be > 0 s, got {getattr(self, name)}")
        self.start = _pose3(options.get("start", (0.0, 0.0, 0.0)), "start")
        self.reset_on_connect = bool(options.get("reset_odometry", True))
        self._places = {"home": self.start, "start": self.start}
        for name, pose in (options.get("places") or {}).items():
            self._places[str(name)] = _pose3(pose, f"places.{name}")
        cal = options.get("motor_calibration", MBOT_CLASSIC_CALIBRATION)
        try:
            self.wheel_limits = None if cal is None else WheelLimits.from_calibration(
                cal["left"], cal["right"], MBOT_CLASSIC.wheel_radius)
        except (KeyError, TypeError, ValueError, ZeroDivisionError) as e:
            raise HalError(f"mbot option motor_calibration: expected {{left: {{slope_pos, intercept_pos, slope_neg, "
                           f"intercept_neg}}, right: {{...}}}} with slopes > 0 and |intercepts| < 1 ({e})") from None
        self.response_lag = float(options.get("response_lag", DEFAULT_RESPONSE_LAG))
        if not 0.0 <= self.response_lag <= 1.0:
            raise HalError(f"mbot option response_lag must be in [0, 1] s, got {self.response_lag}")
        log_opt = options.get("log", "auto")
        if log_opt == "auto":
            log_opt = Path("logs") / time.strftime("mbot-%Y%m%d-%H%M%S.lcm")
        self.log_path = Path(log_opt) if log_opt else None

        self.port: str | None = None
        self.port_how = ""
        self.lidar_port: str | None = None
        self.lidar_how = ""
        self.lidar_info = None
        self.lidar_health = None
        self.camera_source = None
        self._serial: serial.Serial | None = None
        self._decoder = StreamDecoder()
        self._clock = WallClock()
        self._mono0 = time.monotonic()
        self._epoch0_us = int(time.time() * 1e6)
        self._connected = False
        self._closed = False
        # threads
        self._write_lock = threading.Lock()
        self._log_lock = threading.Lock()
        self._cond = threading.Condition()          # guards the telemetry state below
        self._reader: threading.Thread | None = None
        self._reader_stop = threading.Event()
        self._timesync: threading.Thread | None = None
        self._timesync_stop = threading.Event()
        self._timesync_enabled = True
        self._fork_thread: threading.Thread | None = None
        self._fork_stop = threading.Event()
        # telemetry state (reader thread), under _cond
        self._latest: dict[str, object] = {}
        self._frames = 0
        self._bytes_in = 0
        self._encoder_messages = 0
        self._discarding = True
        self._discarded = 0
        self._nonfinite = 0
        self._received: Counter = Counter()
        self._tick_utimes: deque = deque(maxlen=100)      # Pico utimes of MBOT_ENCODERS [us]
        self._tick_arrivals: deque = deque(maxlen=100)    # host arrival times of MBOT_ENCODERS [s]
        self._last_frame: float | None = None             # host monotonic time of the last frame
        self._link_error: str | None = None
        # what the host sent
        self._sent: Counter = Counter()
        self.last_command: tuple[float, topics.Message] | None = None   # (clock s, message)
        self.last_timesync: float | None = None                           # clock s
        self._write_errors = 0
        # readings of the current tick (snapshots taken in step())
        self._current: dict[str, object] = {}
        self._scan: LidarScan | None = None
        self._new_scans: list[LidarScan] = []
        self._last_scan_at: float | None = None
        self._frame: CameraFrame | None = None
        self._ticks = 0
        self._late_ticks = 0
        self._last_flush = 0.0
        self._next_tick = 0.0
        # failure
        self.failure: str | None = None
        self.failed_at: float | None = None        # clock s
        self.stop_sent_at: float | None = None     # clock s of the zero command sent on failure
        # devices
        self._lidar = None
        self._camera = None
        self._bus = None
        self._fork = None
        self._fork_target: float | None = None
        self._fork_cmd: float | None = None
        self._fork_height: float | None = None
        self._fork_error: str | None = None
        self._fork_lock = threading.Lock()
        self._log = None
        self._log_counts: Counter = Counter()

    # --- time -------------------------------------------------------------------------------
    def utime_now(self) -> int:
        """Host epoch microseconds, advancing with the monotonic clock (no NTP jumps mid-run):
        what timesync sends, so telemetry, scans and frames share one timebase."""
        return self._epoch0_us + int((time.monotonic() - self._mono0) * 1e6)

    def _epoch_of(self, mono: float) -> int:
        return self._epoch0_us + int((mono - self._mono0) * 1e6)

    # --- lifecycle ----------------------------------------------------------------------------
    def connect(self) -> None:
        if self._connected:
            return
        if self._closed:
            raise NotConnectedError("this mbot robot was closed; connect a new one")
        try:
            self._open_pico()
            self._handshake()
            self._open_lidar()
            self._open_camera()
            self._open_forklift()
        except BaseException:
            self._shutdown()
            self._closed = True
            raise
        self._connected = True
        self._take_snapshot()
        self._next_tick = time.monotonic() + self.period

    def _open_pico(self) -> None:
        if self.port_option:
            choice = PortChoice(str(self.port_option), "given")
        else:
            choice = find_pico_port()
            if choice.path is None:
                raise HalError("no MBot found: " + "; ".join(choice.notes) + " (or give the port: --port / port=)")
        self.port, self.port_how = choice.path, choice.how
        if not os.path.exists(self.port):
            hint = (" (the MBot udev rules make this link for USB 2e8a:000b interface 2; without them pass the "
                    "ttyACM port)") if self.port == PICO_UDEV_LINK else ""
            raise HalError(f"the MBot port {self.port} does not exist: is the Pico plugged in?{hint}")
        ser = serial.Serial()
        ser.port = self.port
        ser.baudrate = self.baudrate
        ser.bytesize, ser.parity, ser.stopbits = serial.EIGHTBITS, serial.PARITY_NONE, serial.STOPBITS_ONE
        ser.xonxoff = ser.rtscts = ser.dsrdtr = False
        ser.timeout = 0.05
        ser.write_timeout = 0.5
        ser.exclusive = True
        ser.dtr = True          # the firmware reads and writes the port only while DTR is set (§1.3)
        try:
            ser.open()
        except (serial.SerialException, OSError, ValueError) as e:
            raise HalError(f"cannot open the MBot port {self.port}: {e} (is it in use, e.g. by "
                           "mbot-lcm-serial.service? `sudo systemctl stop mbot-lcm-serial`)") from None
        try:
            ser.reset_input_buffer()
        except (serial.SerialException, OSError):
            pass
        self._serial = ser
        self._clock = WallClock()
        self._mono0 = time.monotonic()
        self._epoch0_us = int(time.time() * 1e6)
        if self.log_path is not None:
            from ..lcm import LogWriter
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            self._log = LogWriter(self.log_path)
        self._reader_stop.clear()
        self._reader = threading.Thread(target=self._read_loop, name=f"mbot-reader-{self.port}", daemon=True)
        self._reader.start()
        # A zero command before timesync resumes: the Pico may hold a latched command (§4.2).
        self._send(topics.BodyVelocityCommand(self.utime_now()))
        self._timesync_stop.clear()
        self._timesync = threading.Thread(target=self._timesync_loop, name="mbot-timesync", daemon=True)
        self._timesync.start()

    def _handshake(self) -> None:
        """Wait for valid telemetry, drop the first tick, and reset the odometry to `start`."""
        deadline = time.monotonic() + self.connect_timeout
        with self._cond:
            self._cond.wait_for(lambda: self._frames > 0 or self._link_error is not None,
                                max(0.0, deadline - time.monotonic()))
            frames, got, error = self._frames, self._bytes_in, self._link_error
        if error is not None:
            raise HalError(f"the MBot port {self.port}: {error}")
        if frames == 0:
            what = (f"{got} bytes arrived but not one valid frame (is this the debug console /dev/mbot_tty, "
                    f"or another device?)") if got else "it stayed silent"
            raise HalError(
                f"{self.port} is not answering as an MBot: no valid frame within {self.connect_timeout:g} s after "
                f"timesync; {what}. Check that it is the Pico's protocol port (USB 2e8a:000b interface 2, "
                f"/dev/mbot_lcm), that the MBot firmware is flashed and calibrated, and that no other program "
                f"(mbot-lcm-serial.service) reads the port")
        with self._cond:      # the first tick dropped, and two kept: the tick rate is known from here on
            self._cond.wait_for(lambda: (not self._discarding and len(self._tick_utimes) >= 2)
                                or self._link_error is not None, self.connect_timeout)
            discarding, error = self._discarding or len(self._tick_utimes) < 2, self._link_error
        if error is not None:
            raise HalError(f"the MBot port {self.port}: {error}")
        if discarding:
            raise HalError(f"the MBot on {self.port} sent {frames} frames but no complete telemetry tick within "
                           f"{self.connect_timeout:g} s")
        if self.reset_on_connect:
            x, y, th = self.start
            self._send(topics.OdometryReset(self.utime_now(), x, y, th))
            sent_at = time.monotonic()

            def reset_seen() -> bool:
                o = self._latest.get("odometry_msg")
                return (o is not None and o[1] > sent_at and abs(o[0].x - x) < 2e-3 and abs(o[0].y - y) < 2e-3
                        and abs(math.remainder(o[0].theta - th, 2 * math.pi)) < 2e-3) or self._link_error is not None

            with self._cond:
                ok = self._cond.wait_for(reset_seen, max(0.3, 8 * self._nominal_tick()))
            if not ok:
                log.warning("mbot: the odometry did not read %s within a few ticks of MBOT_ODOMETRY_RESET", self.start)

    def _nominal_tick(self) -> float:
        rate = self.telemetry_rate()
        return 1.0 / rate if rate else 0.04

    def _open_lidar(self) -> None:
        if self.lidar_option is False:
            self.lidar_how = "off"
            return
        if self.lidar_option:
            choice = PortChoice(str(self.lidar_option), "given")
        else:
            choice = find_lidar_port()
            if choice.path is None:
                self.lidar_how = "not found: " + "; ".join(choice.notes)
                log.warning("mbot: running without a lidar (%s)", self.lidar_how)
                return
        from ..mbot.rplidar import Rplidar, RplidarError
        self.lidar_port, self.lidar_how = choice.path, choice.how
        if not os.path.exists(self.lidar_port):
            raise HalError(f"the lidar port {self.lidar_port} does not exist: is the RPLidar plugged in?")
        options = {"clock": self.utime_now, **self.lidar_options}
        try:
            lidar = Rplidar(self.lidar_port, **options)
        except TypeError as e:
            raise HalError(f"mbot option lidar_options: {e}") from None
        self._lidar = lidar
        try:
            lidar.connect()
            self.lidar_info = lidar.get_info()
            self.lidar_health = lidar.get_health()       # RplidarHealthError on status error
            lidar.start_scan(check_health=False)
            first = lidar.wait_for_scans(1, timeout=self.lidar_timeout)
        except RplidarError as e:
            raise HalError(f"lidar on {self.lidar_port}: {e}") from None
        if not first:
            raise HalError(f"the RPLidar on {self.lidar_port} answered but gave no scan within "
                           f"{self.lidar_timeout:g} s (is its motor spinning?)")
        for s in first:
            self._record("LIDAR", s, s.utime)
        self._scan = first[-1]
        self._last_scan_at = time.monotonic()

    def _open_camera(self) -> None:
        source = self.camera_option
        if source is None or source is False:
            return
        from ..mbot.camera import Camera, CameraError, libcamera_pipeline
        opts = dict(self.camera_options)
        if source == "auto":
            choice = find_camera()
            if choice.path is None:
                raise HalError("camera=auto: " + "; ".join(choice.notes))
            source = choice.path
        elif source == "libcamera":
            source = libcamera_pipeline(opts.get("width", 640), opts.get("height", 480), opts.get("fps", 10.0))
        elif isinstance(source, str) and source.isdigit():
            source = int(source)
        self.camera_source = source
        try:
            cam = Camera(source, clock=self.utime_now, **opts)
        except TypeError as e:
            raise HalError(f"mbot option camera_options: {e}") from None
        except CameraError as e:
            raise HalError(str(e)) from None
        self._camera = cam
        cam.connect()                   # CameraError (a HalError) names the camera

    def _open_forklift(self) -> None:
        bus = make_servo_bus(self.servos_option)
        if bus is None:
            return
        from ..mbot.servos import ForkliftServos, ServoError
        self._bus = bus
        try:
            self._fork = ForkliftServos(bus, self.forklift_config)
            bus.connect()
            bus.set_torque(True)
            try:
                h = self._fork.height()
            except ServoError:
                h = None                  # a PWM servo that was never commanded: no position known
            cfg = self.forklift_config
            if h is None:
                h = float(cfg.heights.get("down", cfg.min_height))
                self._fork.command(h)
            h = min(max(h, cfg.min_height), cfg.max_height)
        except ServoError as e:
            raise HalError(f"forklift servos: {e}") from None
        self._fork_cmd = self._fork_target = self._fork_height = h
        self._fork_stop.clear()
        self._fork_thread = threading.Thread(target=self._fork_loop, name="mbot-forklift", daemon=True)
        self._fork_thread.start()

    def close(self) -> None:
        """Zero command, then stop timesync, then close every port (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._connected = False
        self._shutdown()

    def _shutdown(self) -> None:
        if self._serial is not None:
            self._send(topics.BodyVelocityCommand(self.utime_now()))         # stop first
        self._timesync_stop.set()
        if self._timesync is not None and self._timesync is not threading.current_thread():
            self._timesync.join(timeout=2.0)
        self._timesync = None
        self._fork_stop.set()
        if self._fork_thread is not None:
            self._fork_thread.join(timeout=2.0)
        self._fork_thread = None
        for device in (self._bus, self._lidar, self._camera):
            if device is not None:
                try:
                    device.close()
                except Exception as e:          # closing must go on whatever one device says
                    log.warning("mbot: closing %s: %s", type(device).__name__, e)
        self._bus = self._lidar = self._camera = None
        self._reader_stop.set()
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        self._reader = None
        if self._serial is not None:
            with self._write_lock:
                try:
                    self._serial.close()
                except (serial.SerialException, OSError):
                    pass
                self._serial = None
        with self._log_lock:
            if self._log is not None:
                self._log.close()
                self._log = None

    @property
    def connected(self) -> bool:
        return self._connected and not self._closed

    def _require(self) -> None:
        if not self.connected:
            raise NotConnectedError("mbot robot is not connected")

    @property
    def clock(self) -> Clock:
        return self._clock

    @property
    def info(self) -> RobotInfo:
        extras = {"port": self.port, "port_found_by": self.port_how, "lidar_port": self.lidar_port,
                  "lidar": self.lidar_how, "camera": None if self.camera_source is None else str(self.camera_source),
                  "telemetry_hz": self.telemetry_rate(), "log": str(self.log_path) if self.log_path else None}
        if self.servos_option is not None:
            extras["forklift"] = dataclasses.asdict(self.forklift_config)
        c = MBOT_CLASSIC
        return RobotInfo(backend="mbot", period=self.period, realtime=True, wheel_radius=c.wheel_radius,
                         base_radius=c.base_radius, body_radius=c.body_radius, clearance_margin=c.clearance_margin,
                         ticks_per_rev=c.ticks_per_rev, wheel_limits=self.wheel_limits,
                         response_lag=self.response_lag, extras=extras)

    # --- the wire -------------------------------------------------------------------------------
    def _send(self, msg: topics.Message) -> bool:
        """Write one packet with one write(); False (and the link marked failed) when it cannot."""
        packet = encode_for_pico(msg)
        with self._write_lock:
            ser = self._serial
            if ser is None:
                return False
            try:
                ser.write(packet)
            except (serial.SerialException, OSError) as e:
                self._write_errors += 1
                self._fail_link(f"writing to {self.port} failed: {e}")
                return False
            now = self._clock.now()
            self._sent[type(msg).__name__] += 1
            if isinstance(msg, topics.Timesync):
                self.last_timesync = now
            else:
                self.last_command = (now, msg)
        self._record(COMMAND_CHANNELS[type(msg)], msg, self.utime_now())
        return True

    def _fail_link(self, why: str) -> None:
        with self._cond:
            if self._link_error is None:
                self._link_error = why
            self._cond.notify_all()

    def _read_loop(self) -> None:
        ser = self._serial
        while not self._reader_stop.is_set():
            try:
                waiting = ser.in_waiting
                data = ser.read(waiting or 1)
                if data and not waiting:
                    data += ser.read(ser.in_waiting)
            except (serial.SerialException, OSError, TypeError, AttributeError) as e:
                if not self._reader_stop.is_set():
                    self._fail_link(f"reading {self.port} failed: {e} (the Pico was unplugged or reset?)")
                return
            if not data:
                continue
            arrived = time.monotonic()
            messages = self._decoder.feed(data)
            with self._cond:
                self._bytes_in += len(data)
                if messages:
                    self._on_messages(messages, arrived)
                    self._cond.notify_all()
            if messages and self._log is not None:
                stamp = self._epoch_of(arrived)
                for m in messages:
                    channel = TELEMETRY_CHANNELS.get(type(m))
                    if channel is not None:
                        self._record(channel, m, stamp)

    def _on_messages(self, messages, arrived: float) -> None:
        """Telemetry -> hal.messages (under _cond)."""
        latest = self._latest
        for m in messages:
            self._frames += 1
            self._last_frame = arrived
            self._received[type(m).__name__] += 1
            if isinstance(m, topics.Encoders):
                self._encoder_messages += 1
                if self._encoder_messages >= 2:
                    self._discarding = False
            if self._discarding:           # the first tick after sync, and any part tick before it
                self._discarded += 1
                continue
            if isinstance(m, topics.Encoders):
                latest["encoders"] = Encoders(m.utime, tuple(m.ticks), tuple(m.delta_ticks), m.delta_time)
                self._tick_utimes.append(m.utime)
                self._tick_arrivals.append(arrived)
            elif isinstance(m, topics.Odometry):
                pose = Pose2D(m.utime, m.x, m.y, wrap_angle(m.theta))
                latest["odometry"] = pose
                latest["odometry_msg"] = (pose, arrived)
            elif isinstance(m, topics.Imu):
                latest["imu"] = Imu(m.utime, tuple(m.gyro), tuple(m.accel), tuple(m.mag), tuple(m.angles_rpy),
                                    tuple(m.angles_quat), m.temp)
            elif isinstance(m, topics.BodyVelocity):
                if math.isfinite(m.vx) and math.isfinite(m.wz):
                    latest["velocity"] = Twist2D(m.utime, m.vx, m.vy, m.wz)
                else:
                    self._nonfinite += 1
            elif isinstance(m, topics.MotorVelocity):
                if all(math.isfinite(v) for v in m.velocity):
                    latest["motor_velocity"] = MotorVelocity(m.utime, tuple(m.velocity))
                else:
                    self._nonfinite += 1
            elif isinstance(m, topics.MotorPwm):
                latest["motor_pwm"] = MotorPwm(m.utime, tuple(m.pwm))
            elif isinstance(m, topics.AnalogIn):
                latest["analog"] = m

    def _timesync_loop(self) -> None:
        interval = 1.0 / self.timesync_rate
        due = time.monotonic()
        while True:
            if self._timesync_enabled:
                self._send(topics.Timesync(self.utime_now()))
            due += interval
            wait = due - time.monotonic()
            if wait < 0:                 # held up: send again now, then keep the rate
                due, wait = time.monotonic(), 0.0
            if self._timesync_stop.wait(wait):
                return

    def set_timesync(self, enabled: bool) -> None:
        """Pause (False) or resume (True) the timesync thread. A diagnostic: without timesync the
        firmware stops the motors and goes silent after 1 s, and `step()` then raises."""
        self._timesync_enabled = bool(enabled)

    def _record(self, channel: str, msg, stamp: int) -> None:
        if self._log is None:
            return
        value = _lcm_value(msg)
        with self._log_lock:
            if self._log is None:
                return
            # Three threads record (reader, commands, lidar), each stamping before it takes the
            # lock: keep the log's timestamps in file order, as lcm-logger writes them.
            stamp = max(int(stamp), self._log.last_timestamp)
            if isinstance(value, tuple):
                self._log.write(channel, value[0], type=value[1], timestamp=stamp)
            else:
                self._log.write(channel, value, timestamp=stamp)
            self._log_counts[channel] += 1

    # --- time -------------------------------------------------------------------------------
    def step(self) -> None:
        """Wait for the next control period, check the link, and take this tick's readings."""
        self._require()
        now = time.monotonic()
        if self._next_tick > now:
            time.sleep(self._next_tick - now)
            now = time.monotonic()
        self._next_tick += self.period
        if self._next_tick < now:                  # fell behind (a slow tick): do not race to catch up
            self._late_ticks += 1
            self._next_tick = now + self.period
        self._check_link(now)
        self._take_snapshot()
        self._ticks += 1
        if self._log is not None and now - self._last_flush > LOG_FLUSH_PERIOD:
            self._last_flush = now
            with self._log_lock:
                if self._log is not None:
                    self._log.flush()

    def _check_link(self, now: float) -> None:
        why = self._link_error
        if why is None and self._last_frame is not None and now - self._last_frame > self.telemetry_timeout:
            why = (f"no telemetry from the MBot on {self.port} for {now - self._last_frame:.2f} s (the firmware "
                   f"stopped, or its 1 s timesync watchdog tripped, or the USB cable)")
        if why is None and self._lidar is not None:
            from ..mbot.rplidar import RplidarError
            try:
                scans = self._lidar.pop_scans()
            except RplidarError as e:
                why = f"lidar on {self.lidar_port}: {e}"
            else:
                if scans:
                    self._last_scan_at = now
                    for s in scans:
                        self._record("LIDAR", s, s.utime)
                self._new_scans = scans
                if scans:
                    self._scan = scans[-1]
                elif self._last_scan_at is not None and now - self._last_scan_at > self.lidar_timeout:
                    why = f"no lidar scan from {self.lidar_port} for {now - self._last_scan_at:.1f} s"
        if why is None and self._fork_error is not None:
            why = f"forklift servos: {self._fork_error}"
        if why is None:
            return
        if self.failure is None:
            self.failure = why
            self.failed_at = self._clock.now()
            if self._send(topics.BodyVelocityCommand(self.utime_now())):
                self.stop_sent_at = self._clock.now()
        self._new_scans = []
        stopped = ("a stop command was sent" if self.stop_sent_at is not None
                   else "no stop command could be sent (the port is gone; the firmware's watchdog stops the "
                        "motors 1 s after the last timesync)")
        raise MbotLinkError(f"MBot link lost: {why}; {stopped}")

    def _take_snapshot(self) -> None:
        with self._cond:
            self._current = dict(self._latest)
        if self._camera is not None:
            self._frame = self._camera.latest()

    # --- commands ----------------------------------------------------------------------------
    def drive(self, vx: float, wz: float) -> None:
        self._require()
        self._send(topics.BodyVelocityCommand(self.utime_now(), float(vx), 0.0, float(wz)))

    def stop(self) -> None:
        """An explicit zero body-velocity command (never raises for a failed port: best effort)."""
        if self._serial is None:
            self._require()
        self._send(topics.BodyVelocityCommand(self.utime_now()))

    def set_motor_pwm(self, left: float, right: float) -> None:
        self._require()
        duty = [max(-1.0, min(1.0, float(v))) for v in (left, right)]
        self._send(topics.MotorPwmCommand(self.utime_now(), (duty[0], duty[1], 0.0)))

    def set_wheel_velocity(self, left: float, right: float) -> None:
        self._require()
        self._send(topics.MotorVelocityCommand(self.utime_now(), (float(left), float(right), 0.0)))

    def set_forklift(self, height: float) -> None:
        self._require()
        if self._fork is None:
            raise NotSupportedError("the mbot backend has no forklift servos configured (option servos=..., "
                                    "e.g. {type: dynamixel, port: /dev/ttyAMA0, ids: [1, 2]})")
        h = self.forklift_config.check(height)
        with self._fork_lock:
            self._fork_target = h

    def reset_odometry(self, x: float, y: float, theta: float) -> None:
        self._require()
        self._send(topics.OdometryReset(self.utime_now(), float(x), float(y), float(theta)))

    def _fork_loop(self) -> None:
        from ..mbot.servos import ServoError
        cfg, last = self.forklift_config, time.monotonic()
        while not self._fork_stop.wait(FORK_PERIOD):
            now = time.monotonic()
            dt, last = now - last, now
            try:
                with self._fork_lock:
                    target, cmd = self._fork_target, self._fork_cmd
                if target is not None and cmd is not None and abs(target - cmd) > 1e-9:
                    cmd = cfg.rate_limited(cmd, target, dt)
                    self._fork.command(cmd)
                    with self._fork_lock:
                        self._fork_cmd = cmd
                height = self._fork.height() if self._bus.has_feedback else cmd
                with self._fork_lock:
                    self._fork_height = height
            except ServoError as e:
                self._fork_error = str(e)
                return

    # --- readings ----------------------------------------------------------------------------
    def _get(self, key: str):
        self._require()
        return self._current.get(key)

    def scan(self) -> LidarScan | None:
        self._require()
        return self._scan

    def scans(self) -> list[LidarScan]:
        self._require()
        return list(self._new_scans)

    def odometry(self) -> Pose2D | None:
        return self._get("odometry")

    def velocity(self) -> Twist2D | None:
        return self._get("velocity")

    def encoders(self) -> Encoders | None:
        return self._get("encoders")

    def imu(self) -> Imu | None:
        return self._get("imu")

    def camera(self) -> CameraFrame | None:
        self._require()
        return self._frame

    def forklift(self) -> ForkliftState | None:
        self._require()
        if self._fork is None:
            return None
        with self._fork_lock:
            height, target, cmd = self._fork_height, self._fork_target, self._fork_cmd
        moving = abs(target - cmd) > 1e-6 or abs(height - cmd) > 0.005
        return ForkliftState(self.utime_now(), float(height), float(target), moving=moving, loaded=None)

    # --- mbot-only extras ------------------------------------------------------------------
    def motor_pwm(self) -> MotorPwm | None:
        """The duties the firmware applied in its last tick (MBOT_MOTOR_PWM)."""
        return self._get("motor_pwm")

    def motor_velocity(self) -> MotorVelocity | None:
        """The wheel rates the firmware measured in its last tick (MBOT_MOTOR_VEL) [rad/s]."""
        return self._get("motor_velocity")

    def analog(self) -> topics.AnalogIn | None:
        """The last MBOT_ANALOG_IN (firmware >= v1.2.0), or None."""
        with self._cond:
            return self._latest.get("analog")

    def battery_volts(self) -> float | None:
        """The battery / motor supply [V] (ADC3 through its 1/5 divider), or None without analog telemetry."""
        a = self.analog()
        return None if a is None else float(a.volts[3])

    def telemetry_rate(self) -> float | None:
        """The firmware's tick rate [Hz], measured from the last ~100 MBOT_ENCODERS utimes (the
        Pico's clock), or None before two ticks."""
        with self._cond:
            u = list(self._tick_utimes)
        if len(u) < 2 or u[-1] <= u[0]:
            return None
        return (len(u) - 1) / ((u[-1] - u[0]) * 1e-6)

    def arrival_rate(self) -> float | None:
        """The tick rate [Hz] as the host receives it (the ticks' arrival times)."""
        with self._cond:
            t = list(self._tick_arrivals)
        if len(t) < 2 or t[-1] <= t[0]:
            return None
        return (len(t) - 1) / (t[-1] - t[0])

    def places(self) -> dict[str, tuple[float, float, float]]:
        """Named places: `home` and `start` (the pose the odometry was reset to) and the `places` option."""
        return dict(self._places)

    def link_report(self) -> dict:
        """Figures of the link for the run summary: ports, what was received and sent, decoder
        counters, the measured tick rate, the battery, failures."""
        with self._cond:
            received = dict(self._received)
            frames, bytes_in, discarded, nonfinite = self._frames, self._bytes_in, self._discarded, self._nonfinite
        stats = dataclasses.asdict(self._decoder.stats)
        last = self.last_command
        rate = self.telemetry_rate()
        report = {
            "port": self.port, "port_found_by": self.port_how,
            "lidar_port": self.lidar_port, "lidar": self.lidar_how,
            "lidar_info": str(self.lidar_info) if self.lidar_info is not None else None,
            "camera": None if self.camera_source is None else str(self.camera_source),
            "forklift": self._fork is not None,
            "telemetry_hz": None if rate is None else round(rate, 3),
            "frames": frames, "bytes_in": bytes_in, "first_tick_discarded": discarded,
            "nonfinite_dropped": nonfinite, "received": received, "decoder": stats,
            "sent": dict(self._sent), "write_errors": self._write_errors,
            "last_command": None if last is None else {"t": round(last[0], 4), "type": type(last[1]).__name__,
                                                       **_command_fields(last[1])},
            "battery_v": None if self.battery_volts() is None else round(self.battery_volts(), 3),
            "ticks": self._ticks, "late_ticks": self._late_ticks,
            "failure": self.failure,
            "failed_at_s": None if self.failed_at is None else round(self.failed_at, 4),
            "stop_sent_at_s": None if self.stop_sent_at is None else round(self.stop_sent_at, 4),
            "log": str(self.log_path) if self.log_path else None,
            "log_events": dict(self._log_counts),
            "ignored_options": sorted(self.ignored_options),
        }
        return report


def _command_fields(msg: topics.Message) -> dict:
    out = {}
    for name, _, _ in msg.LAYOUT:
        if name == "utime":
            continue
        v = getattr(msg, name)
        out[name] = [round(float(x), 6) for x in v] if isinstance(v, tuple) else round(float(v), 6)
    return out


def _lcm_value(msg):
    """A hal.messages dataclass (or (dict, type) pair) to write a topic message or scan as its LCM type."""
    if isinstance(msg, LidarScan):
        return msg
    if isinstance(msg, (topics.Odometry, topics.OdometryReset)):
        return Pose2D(msg.utime, msg.x, msg.y, msg.theta)
    if isinstance(msg, (topics.BodyVelocity, topics.BodyVelocityCommand)):
        return Twist2D(msg.utime, msg.vx, msg.vy, msg.wz)
    if isinstance(msg, (topics.Encoders, topics.EncodersReset)):
        return Encoders(msg.utime, tuple(msg.ticks), tuple(msg.delta_ticks), msg.delta_time)
    if isinstance(msg, topics.Imu):
        return Imu(msg.utime, msg.gyro, msg.accel, msg.mag, msg.angles_rpy, msg.angles_quat, msg.temp)
    if isinstance(msg, (topics.MotorPwm, topics.MotorPwmCommand)):
        return MotorPwm(msg.utime, tuple(msg.pwm))
    if isinstance(msg, (topics.MotorVelocity, topics.MotorVelocityCommand)):
        return MotorVelocity(msg.utime, tuple(msg.velocity))
    if isinstance(msg, topics.AnalogIn):
        return ({"utime": msg.utime, "raw": np.asarray(msg.raw, np.int16), "volts": np.asarray(msg.volts, np.float32)},
                "mbot_analog_t")
    if isinstance(msg, topics.Timesync):
        return ({"utime": msg.utime}, "timestamp_t")
    raise HalError(f"no LCM type for {type(msg).__name__}")


__all__ = ["MbotLinkError", "MbotRobot", "OPTIONS", "PortChoice", "SIM_OPTIONS", "find_camera", "find_lidar_port",
           "find_pico_port", "make_servo_bus", "usb_ids"]

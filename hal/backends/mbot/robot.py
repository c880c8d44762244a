"""`MbotRobot`: the real MBot Classic behind the Robot contract, composed of the package's parts
(the options, the ports, the Pico link, the wire log, the forklift loop) and the RPLidar and
camera of `hal.mbot`.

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
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time

from ...mbot import topics
from ...messages import CameraFrame, Encoders, ForkliftState, Imu, LidarScan, MotorPwm, MotorVelocity, Pose2D, RobotInfo, Twist2D
from ...profiles import MBOT_CLASSIC
from ...robot import Clock, HalError, NotConnectedError, NotSupportedError, Robot
from .forklift_loop import ForkliftLoop, make_servo_bus
from .link import PicoLink
from .options import MbotOptions
from .ports import PortChoice, choose_pico_port, find_camera, find_lidar_port, open_pico_port
from .wire_log import WireLog

log = logging.getLogger(__package__)

LOG_FLUSH_PERIOD = 0.25                        # [s] the recording reaches the disk at least this often


class MbotLinkError(HalError):
    """The robot stopped answering mid-run (the Pico's port failed or fell silent, the lidar died,
    the servos failed). Raised by `step()` after a zero command was sent (when the port allowed)."""


class MbotRobot(Robot):
    """The MBot Classic over its serial ports. Built unconnected (the options checked, nothing
    opened); see the package docstring, and `options` for each option."""

    backend = "mbot"

    def __init__(self, **options):
        self.options = MbotOptions.parse(options)
        o = self.options
        self._wire_log = WireLog(o.log_path)
        self._link = PicoLink(o.timesync_rate, o.telemetry_timeout, self._wire_log)
        self._connected = False
        self._closed = False
        # where the devices were found
        self.port: str | None = None
        self.port_how = ""
        self.lidar_port: str | None = None
        self.lidar_how = ""
        self.lidar_info = None
        self.lidar_health = None
        self.camera_source = None
        # the devices besides the Pico
        self._lidar = None
        self._camera = None
        self._fork_loop: ForkliftLoop | None = None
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

    # --- time -------------------------------------------------------------------------------
    def utime_now(self) -> int:
        """Host epoch microseconds, advancing with the monotonic clock (no NTP jumps mid-run):
        what timesync sends, so telemetry, scans and frames share one timebase."""
        return self._link.time.utime_now()

    # --- lifecycle ----------------------------------------------------------------------------
    def connect(self) -> None:
        if self._connected:
            return
        if self._closed:
            raise NotConnectedError("this mbot robot was closed; connect a new one")
        try:
            self._open_pico()
            self._link.handshake(self.options.connect_timeout,
                                 self.options.start if self.options.reset_odometry else None)
            self._open_lidar()
            self._open_camera()
            self._open_forklift()
        except BaseException:
            self._shutdown()
            self._closed = True
            raise
        self._connected = True
        self._take_snapshot()
        self._next_tick = time.monotonic() + self.options.period

    def _open_pico(self) -> None:
        choice = choose_pico_port(self.options.port)
        self.port, self.port_how = choice.path, choice.how
        self._link.attach(open_pico_port(self.port, self.options.baudrate), self.port)  # type: ignore[arg-type]  # choose_pico_port raises when it finds none
        self._wire_log.open()
        self._link.start()

    def _open_lidar(self) -> None:
        option = self.options.lidar_port
        if option is False:
            self.lidar_how = "off"
            return
        if option:
            choice = PortChoice(str(option), "given")
        else:
            choice = find_lidar_port()
            if choice.path is None:
                self.lidar_how = "not found: " + "; ".join(choice.notes)
                log.warning("mbot: running without a lidar (%s)", self.lidar_how)
                return
        from ...mbot.rplidar import Rplidar, RplidarError
        self.lidar_port, self.lidar_how = choice.path, choice.how
        if not os.path.exists(self.lidar_port):  # type: ignore[arg-type]  # a path here (none returned above)
            raise HalError(f"the lidar port {self.lidar_port} does not exist: is the RPLidar plugged in?")
        options = {"clock": self.utime_now, **self.options.lidar_options}
        try:
            lidar = Rplidar(self.lidar_port, **options)  # type: ignore[arg-type]  # a path here (none returned above)
        except TypeError as e:
            raise HalError(f"mbot option lidar_options: {e}") from None
        self._lidar = lidar
        timeout = self.options.lidar_timeout
        try:
            lidar.connect()
            self.lidar_info = lidar.get_info()
            self.lidar_health = lidar.get_health()       # RplidarHealthError on status error
            lidar.start_scan(check_health=False)
            first = lidar.wait_for_scans(1, timeout=timeout)
        except RplidarError as e:
            raise HalError(f"lidar on {self.lidar_port}: {e}") from None
        if not first:
            raise HalError(f"the RPLidar on {self.lidar_port} answered but gave no scan within "
                           f"{timeout:g} s (is its motor spinning?)")
        for s in first:
            self._wire_log.record("LIDAR", s, s.utime)
        self._scan = first[-1]
        self._last_scan_at = time.monotonic()

    def _open_camera(self) -> None:
        source = self.options.camera
        if source is None or source is False:
            return
        from ...mbot.camera import Camera, CameraError, libcamera_pipeline
        opts = dict(self.options.camera_options)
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
        bus = make_servo_bus(self.options.servos)
        if bus is None:
            return
        self._fork_loop = ForkliftLoop(bus, self.options.forklift_config)
        self._fork_loop.start()

    def close(self) -> None:
        """Zero command, then stop timesync, then close every port (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._connected = False
        self._shutdown()

    def _shutdown(self) -> None:
        self._link.halt()                       # stop first
        bus = None
        if self._fork_loop is not None:
            self._fork_loop.stop()
            bus = self._fork_loop.bus
        for device in (bus, self._lidar, self._camera):
            if device is not None:
                try:
                    device.close()
                except Exception as e:          # closing must go on whatever one device says
                    log.warning("mbot: closing %s: %s", type(device).__name__, e)
        self._lidar = self._camera = None
        self._link.close()
        self._wire_log.close()

    @property
    def connected(self) -> bool:
        return self._connected and not self._closed

    def _require(self) -> None:
        if not self.connected:
            raise NotConnectedError("mbot robot is not connected")

    @property
    def clock(self) -> Clock:
        return self._link.time.clock

    @property
    def info(self) -> RobotInfo:
        o = self.options
        extras = {"port": self.port, "port_found_by": self.port_how, "lidar_port": self.lidar_port,
                  "lidar": self.lidar_how, "camera": None if self.camera_source is None else str(self.camera_source),
                  "telemetry_hz": self.telemetry_rate(), "log": str(o.log_path) if o.log_path else None}
        if o.servos is not None:
            extras["forklift"] = dataclasses.asdict(o.forklift_config)
        c = MBOT_CLASSIC
        return RobotInfo(backend="mbot", period=o.period, realtime=True, wheel_radius=c.wheel_radius,
                         base_radius=c.base_radius, body_radius=c.body_radius, clearance_margin=c.clearance_margin,  # type: ignore[arg-type]  # the MBot Classic's are set
                         ticks_per_rev=c.ticks_per_rev, wheel_limits=o.wheel_limits,
                         response_lag=o.response_lag, extras=extras)

    # --- what the host sent ------------------------------------------------------------------
    @property
    def last_command(self) -> tuple[float, topics.Message] | None:
        """(clock s, message) of the last command sent (timesync aside), or None."""
        return self._link.last_command

    @property
    def last_timesync(self) -> float | None:
        """Clock s of the last MBOT_TIMESYNC sent, or None."""
        return self._link.last_timesync

    def set_timesync(self, enabled: bool) -> None:
        """Pause (False) or resume (True) the timesync thread. A diagnostic: without timesync the
        firmware stops the motors and goes silent after 1 s, and `step()` then raises."""
        self._link.set_timesync(enabled)

    # --- time -------------------------------------------------------------------------------
    def step(self) -> None:
        """Wait for the next control period, check the link, and take this tick's readings."""
        self._require()
        period = self.options.period
        now = time.monotonic()
        if self._next_tick > now:
            time.sleep(self._next_tick - now)
            now = time.monotonic()
        self._next_tick += period
        if self._next_tick < now:                  # fell behind (a slow tick): do not race to catch up
            self._late_ticks += 1
            self._next_tick = now + period
        self._check_link(now)
        self._take_snapshot()
        self._ticks += 1
        if self._wire_log.recording and now - self._last_flush > LOG_FLUSH_PERIOD:
            self._last_flush = now
            self._wire_log.flush()

    def _check_link(self, now: float) -> None:
        why = self._link.check(now)
        if why is None and self._lidar is not None:
            from ...mbot.rplidar import RplidarError
            try:
                scans = self._lidar.pop_scans()
            except RplidarError as e:
                why = f"lidar on {self.lidar_port}: {e}"
            else:
                if scans:
                    self._last_scan_at = now
                    for s in scans:
                        self._wire_log.record("LIDAR", s, s.utime)
                self._new_scans = scans
                if scans:
                    self._scan = scans[-1]
                elif self._last_scan_at is not None and now - self._last_scan_at > self.options.lidar_timeout:
                    why = f"no lidar scan from {self.lidar_port} for {now - self._last_scan_at:.1f} s"
        if why is None and self._fork_loop is not None and self._fork_loop.error is not None:
            why = f"forklift servos: {self._fork_loop.error}"
        if why is None:
            return
        if self.failure is None:
            self.failure = why
            self.failed_at = self.clock.now()
            if self._link.send(topics.BodyVelocityCommand(self.utime_now())):
                self.stop_sent_at = self.clock.now()
        self._new_scans = []
        stopped = ("a stop command was sent" if self.stop_sent_at is not None
                   else "no stop command could be sent (the port is gone; the firmware's watchdog stops the "
                        "motors 1 s after the last timesync)")
        raise MbotLinkError(f"MBot link lost: {why}; {stopped}")

    def _take_snapshot(self) -> None:
        self._current = self._link.latest()
        if self._camera is not None:
            self._frame = self._camera.latest()

    # --- commands ----------------------------------------------------------------------------
    def drive(self, vx: float, wz: float) -> None:
        self._require()
        self._link.send(topics.BodyVelocityCommand(self.utime_now(), float(vx), 0.0, float(wz)))

    def stop(self) -> None:
        """An explicit zero body-velocity command (never raises for a failed port: best effort)."""
        if not self._link.attached:
            self._require()
        self._link.send(topics.BodyVelocityCommand(self.utime_now()))

    def set_motor_pwm(self, left: float, right: float) -> None:
        self._require()
        duty = [max(-1.0, min(1.0, float(v))) for v in (left, right)]
        self._link.send(topics.MotorPwmCommand(self.utime_now(), (duty[0], duty[1], 0.0)))

    def set_wheel_velocity(self, left: float, right: float) -> None:
        self._require()
        self._link.send(topics.MotorVelocityCommand(self.utime_now(), (float(left), float(right), 0.0)))

    def set_forklift(self, height: float) -> None:
        self._require()
        if self._fork_loop is None:
            raise NotSupportedError("the mbot backend has no forklift servos configured (option servos=..., "
                                    "e.g. {type: dynamixel, port: /dev/ttyAMA0, ids: [1, 2]})")
        self._fork_loop.set_target(height)

    def reset_odometry(self, x: float, y: float, theta: float) -> None:
        self._require()
        self._link.send(topics.OdometryReset(self.utime_now(), float(x), float(y), float(theta)))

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
        if self._fork_loop is None:
            return None
        return self._fork_loop.state(self.utime_now)

    # --- mbot-only extras ------------------------------------------------------------------
    def motor_pwm(self) -> MotorPwm | None:
        """The duties the firmware applied in its last tick (MBOT_MOTOR_PWM)."""
        return self._get("motor_pwm")

    def motor_velocity(self) -> MotorVelocity | None:
        """The wheel rates the firmware measured in its last tick (MBOT_MOTOR_VEL) [rad/s]."""
        return self._get("motor_velocity")

    def analog(self) -> topics.AnalogIn | None:
        """The last MBOT_ANALOG_IN (firmware >= v1.2.0), or None."""
        return self._link.analog()

    def battery_volts(self) -> float | None:
        """The battery / motor supply [V] (ADC3 through its 1/5 divider), or None without analog telemetry."""
        a = self.analog()
        return None if a is None else float(a.volts[3])

    def telemetry_rate(self) -> float | None:
        """The firmware's tick rate [Hz], measured from the last ~100 MBOT_ENCODERS utimes (the
        Pico's clock), or None before two ticks."""
        return self._link.telemetry_rate()

    def arrival_rate(self) -> float | None:
        """The tick rate [Hz] as the host receives it (the ticks' arrival times)."""
        return self._link.arrival_rate()

    def places(self) -> dict[str, tuple[float, float, float]]:
        """Named places: `home` and `start` (the pose the odometry was reset to) and the `places` option."""
        return dict(self.options.places)

    def link_report(self) -> dict:
        """Figures of the link for the run summary: ports, what was received and sent, decoder
        counters, the measured tick rate, the battery, failures."""
        counters = self._link.counters()
        rate = self.telemetry_rate()
        o = self.options
        report = {
            "port": self.port, "port_found_by": self.port_how,
            "lidar_port": self.lidar_port, "lidar": self.lidar_how,
            "lidar_info": str(self.lidar_info) if self.lidar_info is not None else None,
            "camera": None if self.camera_source is None else str(self.camera_source),
            "forklift": self._fork_loop is not None,
            "telemetry_hz": None if rate is None else round(rate, 3),
            **counters,
            "battery_v": None if self.battery_volts() is None else round(self.battery_volts(), 3),  # type: ignore[arg-type]  # checked just before
            "ticks": self._ticks, "late_ticks": self._late_ticks,
            "failure": self.failure,
            "failed_at_s": None if self.failed_at is None else round(self.failed_at, 4),
            "stop_sent_at_s": None if self.stop_sent_at is None else round(self.stop_sent_at, 4),
            "log": str(o.log_path) if o.log_path else None,
            "log_events": dict(self._wire_log.counts),
            "ignored_options": sorted(o.ignored),
        }
        return report

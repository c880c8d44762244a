"""The `replay` backend: an LCM event log behind the Robot contract, read-only.

    hal.connect("replay", log="drive_maze.log")                  # as fast as possible
    hal.connect("replay", log="convex.log", robot="maebot", rate=1.0, truth_channel="SLAM_POSE")

Options:
  log            path of the LCM log (required)
  robot          None (chosen from the log's channels/types), "mbot_classic" or "maebot": the
                 geometry used to compute odometry from encoders (see `hal.profiles`)
  rate           None: as fast as the caller steps; 1.0: paced to real time; 2.0: twice as fast
  start, end     replay window [s] from the log's first message (end None = to the end)
  dt             control period [s] (default 0.02)
  truth_channel  the channel `ground_truth()` reads (default GROUND_TRUTH_POSE, else TRUE_POSE,
                 when the log has one; SLAM_POSE only when named here)
  channels       extra channel -> LCM type entries for the reader, e.g. {"MY_POSE": "pose2D_t"}

Time is the messages' own `utime` (the formats reference: event timestamps are the logger's
receive time, and may be a replay's); a message without one (or with utime <= 0) takes the
event timestamp shifted by the utime-timestamp offset of the message before it. Messages are
replayed in utime order. `clock.now()` is seconds since the first replayed message's utime
(the earliest one of the channels read), starting at `start`; each `step()` advances it by `dt`
and makes current every message whose utime falls in the period. Messages before `start` only
set the latest readings.

Readings: scan/scans (LIDAR, RPLIDAR_LASER), odometry (MBOT_ODOMETRY, ODOMETRY), velocity
(MBOT_VEL), encoders (MBOT_ENCODERS, MAEBOT_ENCODERS), imu (MBOT_IMU, MAEBOT_IMU); camera and
forklift are always None. When the log has encoders but no odometry channel, odometry is
dead-reckoned from the encoders with the robot profile, as the MBot firmware does (Euler
integration of the encoder body velocity), starting at (0, 0, 0); without MBOT_VEL, velocity is
that encoder body velocity. Maebot encoders (totals only) get their deltas from consecutive
readings; `encoders()` keeps the log's raw counts (see the profile's `encoder_polarity`).

Commands (drive, stop, set_motor_pwm, set_wheel_velocity, set_forklift, reset_odometry) are
accepted, ignored and appended to `commands` as (clock seconds, name, args).

Conformance (`hal.check_backend`): connected, clock_advances, scan (when the log has lidar),
ground_truth and close apply and pass. readings_types needs a forklift (none in logs) and every
sensor channel; drive_and_stop, turn_sign, limits_clamp (its velocity half) and forklift_moves
command motion, which a log cannot obey.
"""

from __future__ import annotations

import bisect
import difflib
import time
from pathlib import Path

from ..lcmlog import LogReader, Message, to_hal
from ..messages import CameraFrame, Encoders, ForkliftState, Imu, LidarScan, Pose2D, RobotInfo, Twist2D, wrap_angle
from ..profiles import EncoderOdometry, RobotProfile, get_profile, profile_for
from ..robot import Clock, HalError, NotConnectedError, NotSupportedError, Robot

OPTIONS = ("log", "robot", "rate", "start", "end", "dt", "truth_channel", "channels")

SCAN_CHANNELS = ("LIDAR", "RPLIDAR_LASER")
ODOMETRY_CHANNELS = ("MBOT_ODOMETRY", "ODOMETRY")
VELOCITY_CHANNELS = ("MBOT_VEL",)
ENCODER_CHANNELS = ("MBOT_ENCODERS", "MAEBOT_ENCODERS")
IMU_CHANNELS = ("MBOT_IMU", "MAEBOT_IMU")
TRUTH_CHANNELS = ("GROUND_TRUTH_POSE", "TRUE_POSE")


class ReplayClock(Clock):
    """Log seconds since the first replayed message."""

    def __init__(self):
        self.t = 0.0

    def now(self) -> float:
        return self.t


class ReplayRobot(Robot):
    """A recorded LCM log as a read-only robot. See the module docstring."""

    backend = "replay"

    def __init__(self, **options):
        unknown = [k for k in options if k not in OPTIONS]
        if unknown:
            hint = difflib.get_close_matches(unknown[0], OPTIONS, n=1)
            suggestion = f" (did you mean '{hint[0]}'?)" if hint else f" (options: {', '.join(OPTIONS)})"
            raise HalError(f"replay backend: unknown option '{unknown[0]}'{suggestion}")
        if options.get("log") is None:
            raise HalError("replay backend: option log=PATH (an LCM event log) is required")
        self.log_path = Path(options["log"])
        self.profile_name = options.get("robot")
        self.profile: RobotProfile | None = get_profile(self.profile_name) if self.profile_name else None
        self.rate = options.get("rate")
        if self.rate is not None:
            self.rate = float(self.rate)
            if not self.rate > 0:
                raise HalError(f"replay option rate must be > 0 (or None), got {self.rate}")
        self.start = float(options.get("start", 0.0) or 0.0)
        self.end = options.get("end")
        self.end = None if self.end is None else float(self.end)
        if self.start < 0 or (self.end is not None and self.end < self.start):
            raise HalError(f"replay window start={self.start}, end={self.end} is not 0 <= start <= end")
        self.dt = float(options.get("dt", 0.02))
        if not 0 < self.dt <= 1.0:
            raise HalError(f"replay option dt must be in (0, 1] s, got {self.dt}")
        self.truth_option = options.get("truth_channel")
        self.extra_channels = options.get("channels")
        self.commands: list[tuple[float, str, tuple]] = []
        self._clock = ReplayClock()
        self._connected = False
        self._closed = False
        self.log_summary: dict | None = None

    # --- lifecycle ------------------------------------------------------------------------
    def connect(self) -> None:
        if self._closed:
            raise NotConnectedError("this replay robot was closed; connect a new one")
        if not self.log_path.is_file():
            raise HalError(f"replay: log file {self.log_path} not found")
        reader = LogReader(self.log_path, channels=self.extra_channels)
        summary = reader.summary()
        present = {ch for ch, c in summary["channels"].items() if c["decoded"]}
        self.log_summary = summary
        self.warnings = summary["warnings"]
        if self.truth_option is not None:
            if self.truth_option not in present:
                raise HalError(f"replay: truth_channel '{self.truth_option}' has no decodable messages in "
                               f"{self.log_path.name} (channels: {', '.join(sorted(present)) or 'none'})")
            self.truth_channel = self.truth_option
        else:
            self.truth_channel = next((c for c in TRUTH_CHANNELS if c in present), None)
        if self.profile is None:
            self.profile = profile_for(present, summary["types"])

        def first(cands):
            return next((c for c in cands if c in present), None)

        self.channel = {"scan": first(SCAN_CHANNELS), "odometry": first(ODOMETRY_CHANNELS),
                        "velocity": first(VELOCITY_CHANNELS), "encoders": first(ENCODER_CHANNELS),
                        "imu": first(IMU_CHANNELS), "truth": self.truth_channel}
        self.odometry_from_encoders = self.channel["odometry"] is None and self.channel["encoders"] is not None
        self.velocity_from_encoders = self.channel["velocity"] is None and self.channel["encoders"] is not None
        wanted = {c for c in self.channel.values() if c is not None}
        self._queue = self._load(reader, wanted)
        self._utimes = [u for u, _, _ in self._queue]
        self.t0 = self._queue[0][0] if self._queue else 0
        self._latest: dict[str, object] = {}
        self._new_scans: list[LidarScan] = []
        self._odo = EncoderOdometry(self.profile)
        self._prev_enc: Encoders | None = None
        self._clock.t = self.start
        self._index = 0
        self._deliver_until(self.t0 + int(round(self.start * 1e6)) - 1, keep_scans=False)
        self._wall_start = time.monotonic()
        self._connected = True

    def _load(self, reader: LogReader, wanted: set[str]) -> list[tuple[int, int, Message]]:
        """(utime, file order, message) of the channels read, sorted by utime."""
        out = []
        offset = None                       # utime - timestamp of the last message with a utime
        for i, msg in enumerate(reader.messages(wanted)):
            ut = msg.utime
            if msg.utime_from_event:
                ut = msg.timestamp + (offset or 0)
            else:
                offset = msg.utime - msg.timestamp
            out.append((ut, i, msg))
        out.sort(key=lambda e: (e[0], e[1]))
        return out

    def close(self) -> None:
        self._connected = False
        self._closed = True

    @property
    def connected(self) -> bool:
        return self._connected and not self._closed

    def _require(self) -> None:
        if not self.connected:
            raise NotConnectedError("replay robot is not connected")

    @property
    def clock(self) -> Clock:
        return self._clock

    @property
    def info(self) -> RobotInfo:
        p = self.profile or get_profile("mbot_classic")
        extras = {"log": str(self.log_path), "profile": p.name, "rate": self.rate}
        if self.log_summary is not None:
            extras.update(channels=dict(self.channel), truth_channel=self.truth_channel,
                          duration_s=self.log_summary["duration_s"], warnings=self.log_summary["warning_count"])
        return RobotInfo(backend="replay", period=self.dt, realtime=self.rate is not None,
                         wheel_radius=p.wheel_radius, base_radius=p.base_radius, ticks_per_rev=p.ticks_per_rev,
                         extras=extras)

    # --- time -----------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        """True once every message of the window has been replayed (or the clock passed `end`)."""
        if not hasattr(self, "_queue"):
            return False
        if self.end is not None and self._clock.t >= self.end - 1e-9:
            return True
        return self._index >= len(self._queue)

    def step(self) -> None:
        self._require()
        self._clock.t += self.dt
        now = self._clock.t
        if self.end is not None:
            now = min(now, self.end)
        self._deliver_until(self.t0 + int(round(now * 1e6)), keep_scans=True)
        if self.rate is not None:
            lag = (self._clock.t - self.start) / self.rate - (time.monotonic() - self._wall_start)
            if lag > 0:
                time.sleep(lag)

    def _deliver_until(self, utime: int, keep_scans: bool) -> None:
        stop = bisect.bisect_right(self._utimes, utime, lo=self._index)
        self._new_scans = []
        for _, _, msg in self._queue[self._index:stop]:
            self._apply(msg, keep_scans)
        self._index = max(self._index, stop)

    def _apply(self, msg: Message, keep_scans: bool) -> None:
        ch = msg.channel
        value = to_hal(msg.type, msg.value)
        if ch == self.channel["scan"]:
            self._latest["scan"] = value
            if keep_scans:
                self._new_scans.append(value)
        elif ch == self.channel["odometry"]:
            self._latest["odometry"] = Pose2D(value.utime, value.x, value.y, wrap_angle(value.theta))
        elif ch == self.channel["velocity"]:
            self._latest["velocity"] = value
        elif ch == self.channel["encoders"]:
            self._on_encoders(value)
        elif ch == self.channel["imu"]:
            self._latest["imu"] = value
        if ch == self.channel["truth"] and isinstance(value, Pose2D):
            self._latest["truth"] = Pose2D(value.utime, value.x, value.y, wrap_angle(value.theta))

    def _on_encoders(self, enc: Encoders) -> None:
        prev = self._prev_enc
        delta, dt_us = list(enc.delta_ticks[:2]), enc.delta_time
        if enc.delta_time == 0:
            # totals only (Maebot), or no delta_time (2019): differences of consecutive readings
            dt_us = 0 if prev is None else enc.utime - prev.utime
            if prev is not None and enc.delta_ticks[:2] == (0, 0):
                delta = [_wrap32(enc.ticks[i] - prev.ticks[i]) for i in (0, 1)]
            enc = Encoders(enc.utime, enc.ticks, (delta[0], delta[1], 0), dt_us)
        self._prev_enc = enc
        self._latest["encoders"] = enc
        if self.odometry_from_encoders:
            vx, wz = self._odo.update(delta[0], delta[1], dt_us * 1e-6)
            o = self._odo
            self._latest["odometry"] = Pose2D(enc.utime, o.x, o.y, o.theta)
        else:
            vx, wz = self.profile.body_velocity(delta[0], delta[1], dt_us * 1e-6)
        if self.velocity_from_encoders and dt_us > 0:
            self._latest["velocity"] = Twist2D(enc.utime, vx, 0.0, wz)

    # --- commands: accepted, recorded, ignored ---------------------------------------------
    def _command(self, name: str, *args) -> None:
        self._require()
        self.commands.append((self._clock.t, name, tuple(float(a) for a in args)))

    def drive(self, vx: float, wz: float) -> None:
        self._command("drive", vx, wz)

    def stop(self) -> None:
        if self.connected:
            self._command("stop")

    def set_motor_pwm(self, left: float, right: float) -> None:
        self._command("set_motor_pwm", left, right)

    def set_wheel_velocity(self, left: float, right: float) -> None:
        self._command("set_wheel_velocity", left, right)

    def set_forklift(self, height: float) -> None:
        self._command("set_forklift", height)

    def reset_odometry(self, x: float, y: float, theta: float) -> None:
        self._command("reset_odometry", x, y, theta)

    # --- readings -------------------------------------------------------------------------
    def _get(self, key: str):
        self._require()
        return self._latest.get(key)

    def scan(self) -> LidarScan | None:
        return self._get("scan")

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
        return None

    def forklift(self) -> ForkliftState | None:
        self._require()
        return None

    def ground_truth(self) -> Pose2D | None:
        """The latest pose of the log's reference channel (None before its first message)."""
        self._require()
        if self.truth_channel is None:
            raise NotSupportedError(
                f"the replayed log {self.log_path.name} has no ground-truth channel "
                f"({' or '.join(TRUTH_CHANNELS)}); pass truth_channel='SLAM_POSE' to use SLAM's poses")
        return self._latest.get("truth")

    # --- replay-only extras ---------------------------------------------------------------
    def summary(self) -> dict:
        """The log's summary (counts per channel/type, span, warnings) and the replay position."""
        self._require()
        return {**self.log_summary, "profile": self.profile.name, "clock_s": round(self._clock.t, 6),
                "replayed": self._index, "total": len(self._queue), "finished": self.finished,
                "commands": len(self.commands)}


def _wrap32(d: int) -> int:
    return ((d + 2**31) % 2**32) - 2**31

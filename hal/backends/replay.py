"""The `replay` backend: an LCM event log behind the Robot contract, read-only.

    hal.connect("replay", log="drive_maze.log")                  # as fast as possible
    hal.connect("replay", log="convex.log", rate=1.0, truth_channel="SLAM_POSE")

Options:
  log            path of the LCM log (required)
  robot          None (the robot of the log's message generation), "mbot_classic", "maebot" or
                 "maebot_eecs467": the geometry that turns encoder ticks into odometry (`hal.profiles`)
  rate           None: as fast as the caller steps; 1.0: paced to real time; 2.0: twice as fast
  start, end     replay window [s] from the log's first message (end None = to the end)
  dt             control period [s] (default 0.02)
  truth_channel  the channel `ground_truth()` reads (default: the first of `TRUTH_CHANNELS` the log
                 has, then a motion-capture channel, then SLAM_POSE; see `reference_channel`)
  channels       read only these channels (names; None = all)
  ignore         leave these channels out (names), as if the log did not have them
  channel_types  extra channel -> LCM type entries for the reader, e.g. {"MY_POSE": "pose2D_t"}
  generation     the log's message generation (`hal.lcm.GENERATIONS`; default: detected)

Which channel is which (`channel`): by the HAL message its type converts to, preferring the
course's names: the scan is the LidarScan channel (LIDAR, RPLIDAR_LASER, MAEBOT_LASER_SCAN, else the
busiest), odometry a Pose2D channel named for odometry (MBOT_ODOMETRY, ODOMETRY), encoders and IMU
their types' channels, velocity MBOT_VEL. Channels nobody documented are decoded by fingerprint.

Time: every channel is put on one clock first (`hal.logclock`): a channel on another machine's
clock is shifted onto the others', a frozen or meaningless utime is re-timed from its event
timestamps, a stray message's utime likewise; `clock_plan` holds what was done and `warnings()`
says it, a line per channel. Then messages are replayed in utime order. `clock.now()` is seconds
since the first replayed message (starting at `start`); each `step()` advances it by `dt` and
makes current every message whose utime falls in the period. A gap of more than `MAX_GAP_S`
without any message is jumped over (the clock moves to just before the next message), so a log
that is silent for days replays in its messages' time, not step by step. Messages before `start`
only set the latest readings.

Scans keep their rays' logged times: the 2015 Maebot's are the sample times; the 2017-2023
botlab driver stamped every ray after the revolution (saptadeb/botLab
src/mbot/rplidar_driver.cpp), so its rays count as taken at the scan's time.

Readings: scan/scans, odometry, velocity, encoders, imu; camera and forklift are always None.
When the log has encoders but no odometry channel, odometry is dead-reckoned from the encoders
with the robot profile, as the MBot firmware does (Euler integration of the encoder body
velocity), starting at (0, 0, 0); without MBOT_VEL, velocity is that encoder body velocity.
Encoders that carry totals only (the Maebots, the 2019 botlab) get their deltas from consecutive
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
import dataclasses
import difflib
import logging
import math
import re
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from ..lcm import GENERATIONS, LcmError, LogReader, Message, hal_class, to_hal
from ..logclock import ClockPlan, align_sensors, plan_clocks
from ..messages import CameraFrame, Encoders, Footprint, ForkliftState, Imu, LidarScan, Pose2D, RobotInfo, Twist2D, wrap_angle
from ..profiles import MBOT_CLASSIC, EncoderOdometry, RobotProfile, get_profile, profile_for
from ..robot import Clock, HalError, NotConnectedError, NotSupportedError, Robot

log = logging.getLogger(__name__)

OPTIONS = ("log", "robot", "rate", "start", "end", "dt", "truth_channel", "channels", "ignore", "channel_types",
           "generation")

SCAN_CHANNELS = ("LIDAR", "RPLIDAR_LASER", "MAEBOT_LASER_SCAN")
ODOMETRY_CHANNELS = ("MBOT_ODOMETRY", "ODOMETRY")
VELOCITY_CHANNELS = ("MBOT_VEL",)
ENCODER_CHANNELS = ("MBOT_ENCODERS", "MAEBOT_ENCODERS", "MAEBOT_MOTOR_FEEDBACK")
IMU_CHANNELS = ("MBOT_IMU", "MAEBOT_IMU")
#: Reference poses, best first: the sim's truth, the course's TRUE_POSE (motion capture or the
#: staff's), the 2014 EECS 467 staff pose; then motion-capture channels by name; SLAM_POSE last.
TRUTH_CHANNELS = ("GROUND_TRUTH_POSE", "TRUE_POSE", "MAEBOT_POSE")
MOTION_CAPTURE = re.compile(r"OPTITRACK|MOCAP|VICON|MOTION_?CAPTURE|GROUND_?TRUTH|TRUTH", re.I)
SLAM_POSE = "SLAM_POSE"
#: Channels whose name says they are resets or commands, never a reading of the robot.
NOT_READINGS = re.compile(r"RESET|CMD|COMMAND|REQUEST|TARGET|GOAL", re.I)

#: Longest stretch of log time [s] without any message that is replayed step by step.
MAX_GAP_S = 1.0

#: The readings measured on the robot: their channels are aligned on the lidar's clock.
SENSOR_ROLES = ("scan", "odometry", "velocity", "encoders", "imu")



class ReplayClock(Clock):
    """Log seconds since the first replayed message."""

    def __init__(self):
        self.t = 0.0

    def now(self) -> float:
        return self.t


def reference_channel(poses: dict[str, int]) -> str | None:
    """The reference-pose channel among `poses` (channel -> messages), as `truth_channel`
    defaults: `TRUTH_CHANNELS` in order, then motion-capture names, then SLAM_POSE."""
    for name in TRUTH_CHANNELS:
        if poses.get(name):
            return name
    mocap = sorted((n for n, k in poses.items() if k and MOTION_CAPTURE.search(n)), key=lambda n: (-poses[n], n))
    if mocap:
        return mocap[0]
    return SLAM_POSE if poses.get(SLAM_POSE) else None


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
        self.rate = _optional_positive(options.get("rate"), "rate")
        self.start = _finite(options.get("start", 0.0) or 0.0, "start")
        self.end = None if options.get("end") is None else _finite(options["end"], "end")
        if self.start < 0 or (self.end is not None and self.end < self.start):
            raise HalError(f"replay window start={self.start}, end={self.end} is not 0 <= start <= end")
        self.dt = _finite(options.get("dt", 0.02), "dt")
        if not 0 < self.dt <= 1.0:
            raise HalError(f"replay option dt must be in (0, 1] s, got {self.dt}")
        self.truth_option = options.get("truth_channel")
        self.only = _names(options.get("channels"), "channels")
        self.ignore = _names(options.get("ignore"), "ignore") or set()
        self.channel_types = options.get("channel_types")
        self.generation = options.get("generation")
        if self.generation is not None and self.generation not in GENERATIONS:
            hint = difflib.get_close_matches(str(self.generation), GENERATIONS, n=1)
            raise HalError(f"replay option generation '{self.generation}' is not one of {', '.join(GENERATIONS)}"
                           + (f" (did you mean '{hint[0]}'?)" if hint else ""))
        self.commands: list[tuple[float, str, tuple]] = []
        self._clock = ReplayClock()
        self._connected = False
        self._closed = False
        self.log_summary: dict | None = None
        self.clock_plan: ClockPlan | None = None
        self.gaps_skipped: list[float] = []
        self.non_finite: dict[str, int] = {}

    # --- lifecycle ------------------------------------------------------------------------
    def connect(self) -> None:
        if self._closed:
            raise NotConnectedError("this replay robot was closed; connect a new one")
        if not self.log_path.is_file():
            raise HalError(f"replay: log file {self.log_path} not found")
        try:
            first = LogReader(self.log_path, channels=self.channel_types)
            summary = first.summary()
            if self.generation is None:
                self.generation = summary["generation"]
            reader = LogReader(self.log_path, channels=self.channel_types, generation=self.generation)
            loaded = self._load(reader, summary)
        except LcmError as e:
            raise HalError(f"replay: {self.log_path.name}: {e}") from None
        self.log_summary = summary
        self.warnings = summary["warnings"]
        if self.profile is None:
            self.profile = profile_for(self.present, summary["types"], self.generation)
        self._queue = loaded
        self._utimes = [u for u, _, _, _ in self._queue]
        self.t0 = self._queue[0][0] if self._queue else 0
        self._latest: dict[str, Any] = {}
        self._new_scans: list[LidarScan] = []
        self._odo = EncoderOdometry(self.profile)
        self._prev_enc: Encoders | None = None
        self._clock.t = self.start
        self._index = 0
        self._deliver_until(self.t0 + int(round(self.start * 1e6)) - 1, keep_scans=False)
        self._wall_start: float | None = None     # real-time pacing starts at the first step
        self._connected = True

    def _load(self, reader: LogReader, summary: dict) -> list[tuple[int, int, Message, int]]:
        """The messages of the channels read, put on one clock, as (utime, file order, message,
        shift [us] of its time fields) sorted by utime. The clock plan looks at every channel
        that is not left out; the sensor channels are then aligned on the lidar's clock."""
        counts = Counter({ch: c["decoded"] for ch, c in summary["channels"].items() if self._reads(ch)})
        classes = {ch: hal_class(summary["channels"][ch]["type"]) for ch in counts if counts[ch]}
        self.present = {ch for ch, n in counts.items() if n}
        self.channel_counts = dict(counts)
        self.channel = self._choose_channels(counts, classes)
        wanted = {c for c in self.channel.values() if c is not None}
        sensors = {self.channel[r] for r in SENSOR_ROLES if self.channel[r] is not None}
        kept: list[tuple[int, Message]] = []
        samples: dict[str, list[tuple[int, int]]] = {}
        latest: dict[str, list[tuple[int, int]]] = {}
        for msg in reader.messages():
            ch = msg.channel
            if not self._reads(ch):
                continue
            own = samples.setdefault(ch, []) if not msg.utime_from_event else None
            if ch in wanted:
                kept.append((-1 if own is None else len(own), msg))
            if own is not None:
                own.append((msg.timestamp, msg.utime))
                if ch in sensors:
                    latest.setdefault(ch, []).append((msg.timestamp, _latest_moment(msg)))
        self.clock_plan = plan = plan_clocks(samples)
        if self.channel["scan"] is not None:
            align_sensors(plan, latest, self.channel["scan"])
        for line in plan.warnings():
            log.warning("%s: %s", self.log_path.name, line)
        out = []
        for order, (i, msg) in enumerate(kept):
            ut = plan.retime(msg.channel, msg.timestamp, None if i < 0 else msg.utime, None if i < 0 else i)
            out.append((ut, order, msg, ut - msg.utime))
        out.sort(key=lambda e: (e[0], e[1]))
        return out

    def _reads(self, channel: str) -> bool:
        return channel not in self.ignore and (self.only is None or channel in self.only)

    def _choose_channels(self, counts: Counter, classes: dict[str, type | None]) -> dict[str, str | None]:
        def of(cls, preferred=(), named=None):
            found = [c for c in counts if classes.get(c) is cls and not NOT_READINGS.search(c)]
            for name in preferred:
                if name in found:
                    return name
            if named is not None:
                found = [c for c in found if named(c)]
            return max(found, key=lambda c: (counts[c], c)) if found else None

        poses = {c: counts[c] for c in counts if classes.get(c) is Pose2D}
        if self.truth_option is not None:
            if not poses.get(self.truth_option):
                raise HalError(f"replay: truth_channel '{self.truth_option}' has no decodable pose messages in "
                               f"{self.log_path.name} (pose channels: {', '.join(sorted(poses)) or 'none'})")
            truth = self.truth_option
        else:
            truth = reference_channel(poses)
        self.truth_channel = truth
        odometry = of(Pose2D, ODOMETRY_CHANNELS, named=lambda c: "ODOM" in c.upper())
        return {"scan": of(LidarScan, SCAN_CHANNELS), "odometry": odometry,
                "velocity": next((c for c in VELOCITY_CHANNELS if counts.get(c)), None),
                "encoders": of(Encoders, ENCODER_CHANNELS), "imu": of(Imu, IMU_CHANNELS), "truth": truth}

    @property
    def odometry_from_encoders(self) -> bool:
        return self.channel["odometry"] is None and self.channel["encoders"] is not None

    @property
    def velocity_from_encoders(self) -> bool:
        return self.channel["velocity"] is None and self.channel["encoders"] is not None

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

    @classmethod
    def footprint(cls, **options) -> Footprint:
        """The `robot` profile's footprint; the MBot Classic's when the profile has none or is
        not given (a replayed robot does not move: its planning nodes only plan)."""
        name = options.get("robot")
        return (get_profile(name).footprint if name else None) or MBOT_CLASSIC.footprint  # type: ignore[return-value]  # the MBot Classic's footprint is set

    @property
    def info(self) -> RobotInfo:
        p = self.profile or get_profile("mbot_classic")
        extras = {"log": str(self.log_path), "profile": p.name, "rate": self.rate}
        if self.log_summary is not None:
            extras.update(channels=dict(self.channel), truth_channel=self.truth_channel, generation=self.generation,
                          duration_s=self.log_summary["duration_s"], warnings=self.log_summary["warning_count"])
        body = p.footprint or MBOT_CLASSIC.footprint     # a log's robot does not move here: any footprint
        return RobotInfo(backend="replay", period=self.dt, realtime=self.rate is not None,
                         wheel_radius=p.wheel_radius, base_radius=p.base_radius, ticks_per_rev=p.ticks_per_rev,
                         body_radius=body.body_radius, clearance_margin=body.clearance_margin,  # type: ignore[union-attr]  # the MBot Classic's footprint is set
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

    @property
    def duration(self) -> float:
        """Log seconds from the first to the last replayed message."""
        if not getattr(self, "_queue", None):
            return 0.0
        return (self._queue[-1][0] - self.t0) / 1e6

    def step(self) -> None:
        self._require()
        if self._wall_start is None:             # paced from the first step, not from connect
            self._wall_start = time.monotonic() - (self._clock.t - self.start) / (self.rate or 1.0)
        self._skip_gap()
        self._clock.t += self.dt
        now = self._clock.t
        if self.end is not None:
            now = min(now, self.end)
        self._deliver_until(self.t0 + int(round(now * 1e6)), keep_scans=True)
        if self.rate is not None:
            lag = (self._clock.t - self.start) / self.rate - (time.monotonic() - self._wall_start)
            if lag > 0:
                time.sleep(lag)

    def _skip_gap(self) -> None:
        """Jump over a silence longer than MAX_GAP_S: the clock moves to one period before the
        next message (and the real-time pacing, if any, starts afresh there)."""
        if self._index >= len(self._queue):
            return
        next_t = (self._utimes[self._index] - self.t0) / 1e6
        if next_t - self._clock.t > MAX_GAP_S:
            self.gaps_skipped.append(next_t - self._clock.t)
            self._clock.t = next_t - self.dt
            self._wall_start = time.monotonic() - (self._clock.t - self.start) / (self.rate or 1.0)

    def _deliver_until(self, utime: int, keep_scans: bool) -> None:
        stop = bisect.bisect_right(self._utimes, utime, lo=self._index)
        self._new_scans = []
        for _, _, msg, shift in self._queue[self._index:stop]:
            self._apply(msg, keep_scans, shift)
        self._index = max(self._index, stop)

    def _apply(self, msg: Message, keep_scans: bool, shift: int = 0) -> None:
        ch = msg.channel
        value = to_hal(msg.type, msg.value)
        if value is not None and not _finite_reading(value):
            # A pose, velocity or rate that is NaN or infinite is no reading (a damaged log): left
            # out, counted per channel.
            self.non_finite[ch] = self.non_finite.get(ch, 0) + 1
            return
        if shift and value is not None:
            value = _shifted(value, shift)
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
            vx, wz = self.profile.body_velocity(delta[0], delta[1], dt_us * 1e-6)  # type: ignore[union-attr]  # connect() set it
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
                f"the replayed log {self.log_path.name} has no reference pose channel "
                f"({', '.join(TRUTH_CHANNELS)}, a motion-capture channel or {SLAM_POSE}); pass truth_channel= "
                f"to name one")
        return self._latest.get("truth")

    # --- replay-only extras ---------------------------------------------------------------
    def summary(self) -> dict:
        """The log's summary (counts per channel/type, span, warnings), the channel chosen for
        each reading, the clock plan and the replay position."""
        self._require()
        return {**self.log_summary, "profile": self.profile.name, "generation": self.generation,  # type: ignore[dict-item, union-attr]  # connect() set them (_require above)
                "roles": dict(self.channel), "truth_channel": self.truth_channel,
                "ignored": sorted(self.ignore), "clock": self.clock_plan.as_dict(),  # type: ignore[union-attr]  # connect() set them (_require above)
                "non_finite_left_out": dict(self.non_finite),
                "clock_warnings": self.clock_plan.warnings(), "gaps_skipped": len(self.gaps_skipped),  # type: ignore[union-attr]  # connect() set them (_require above)
                "clock_s": round(self._clock.t, 6), "replayed": self._index, "total": len(self._queue),
                "finished": self.finished, "commands": len(self.commands)}


def _finite_reading(value) -> bool:
    """Whether the scalar fields of a HAL message are finite (a scan's ranges may hold NaN: the
    sensor and the mapper skip those rays themselves)."""
    if isinstance(value, (Pose2D,)):
        return math.isfinite(value.x) and math.isfinite(value.y) and math.isfinite(value.theta)
    if isinstance(value, Twist2D):
        return math.isfinite(value.vx) and math.isfinite(value.vy) and math.isfinite(value.wz)
    if isinstance(value, Imu):
        return all(math.isfinite(g) for g in value.gyro)
    return True


def _latest_moment(msg: Message) -> int:
    """The latest moment [us] a message describes: its utime, or a scan's last ray time."""
    times = msg.value.get("times")
    if times is not None and len(times) and hal_class(msg.type) is LidarScan:
        return max(msg.utime, int(np.max(times)))
    return msg.utime


def _shifted(value, shift: int):
    """A HAL message with its time fields moved by `shift` [us] (onto the log's one clock)."""
    if isinstance(value, LidarScan):
        return LidarScan(value.utime + shift, value.ranges, value.thetas, np.asarray(value.times) + shift,
                         value.intensities)
    return dataclasses.replace(value, utime=value.utime + shift)


def _wrap32(d: int) -> int:
    return ((d + 2**31) % 2**32) - 2**31


def _finite(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise HalError(f"replay option {name} must be a number, got {value!r}") from None
    if v != v or v in (float("inf"), float("-inf")):
        raise HalError(f"replay option {name} must be finite, got {value!r}")
    return v


def _optional_positive(value, name: str) -> float | None:
    if value is None:
        return None
    v = _finite(value, name)
    if not v > 0:
        raise HalError(f"replay option {name} must be > 0 (or None), got {v}")
    return v


def _names(value, name: str) -> set[str] | None:
    if value is None:
        return None
    if isinstance(value, str):
        value = [v for v in value.split(",") if v]
    try:
        return {str(v) for v in value}
    except TypeError:
        raise HalError(f"replay option {name} must be channel names, got {value!r}") from None

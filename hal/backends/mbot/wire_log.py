"""The recording of the wire: every packet in both directions, and the lidar's scans, as an LCM
event log under the MBot channel names and types, stamped with the host receive/send time, as
lcm-logger writes them (`botlab replay` and the `replay` backend read it).

Three threads record (the link's reader, the commands, the lidar's scans taken at each step):
`WireLog.record` is thread-safe and keeps the log's timestamps in file order.
"""

from __future__ import annotations

import threading
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from ...mbot import topics
from ...messages import Encoders, Imu, LidarScan, MotorPwm, MotorVelocity, Pose2D, Twist2D
from ...robot import HalError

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


class WireLog:
    """The LCM log at `path` (None: no recording, every call a no-op). Nothing is written before
    `open()`; `close()` is idempotent."""

    def __init__(self, path: Path | None):
        self.path = path
        self.counts: Counter = Counter()       # events written per channel
        self._log: Any = None                  # the LogWriter (imported on opening), while open
        self._lock = threading.Lock()

    def open(self) -> None:
        if self.path is None:
            return
        from ...lcm import LogWriter
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._log = LogWriter(self.path)

    @property
    def recording(self) -> bool:
        return self._log is not None

    def record(self, channel: str, msg, stamp: int) -> None:
        """Write `msg` (a topic message or a LidarScan) on `channel` at host time `stamp` [us]."""
        if self._log is None:
            return
        value = lcm_value(msg)
        with self._lock:
            if self._log is None:
                return
            # Three threads record (reader, commands, lidar), each stamping before it takes the
            # lock: keep the log's timestamps in file order, as lcm-logger writes them.
            stamp = max(int(stamp), self._log.last_timestamp)
            if isinstance(value, tuple):
                self._log.write(channel, value[0], type=value[1], timestamp=stamp)
            else:
                self._log.write(channel, value, timestamp=stamp)
            self.counts[channel] += 1

    def record_telemetry(self, messages, stamp: int) -> None:
        """Write the telemetry `messages` that arrived at host time `stamp` [us]."""
        for m in messages:
            channel = TELEMETRY_CHANNELS.get(type(m))
            if channel is not None:
                self.record(channel, m, stamp)

    def flush(self) -> None:
        with self._lock:
            if self._log is not None:
                self._log.flush()

    def close(self) -> None:
        with self._lock:
            if self._log is not None:
                self._log.close()
                self._log = None


def lcm_value(msg):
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

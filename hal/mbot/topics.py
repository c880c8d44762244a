"""The MBot Pico's serial topics: ids and packed little-endian payload structs.

Each topic is a frozen dataclass named after its channel, with the field names of the LCM
type it carries (`pose2D_t`, `twist2D_t`, `mbot_encoders_t`, ...). Its payload is the
in-memory image of the firmware's packed C struct: little-endian, no padding, fields in the
`.lcm` order (reference/mbot_serial_protocol.md §2.2, §3). Floats are float32 on the wire, so
a value survives a round trip only if it is float32-representable.

Topics that share a struct (odometry and its reset, encoders and their reset, the motor
commands and their feedback) are distinct classes, so that a message knows its topic id::

    >>> Odometry(utime=1, x=1.0, y=-0.5, theta=0.0).pack().hex(" ")
    '01 00 00 00 00 00 00 00 00 00 80 3f 00 00 00 bf 00 00 00 00'
    >>> TOPICS[210] is Odometry
    True

Framing (sync bytes, checksums) lives in `hal.mbot.protocol`.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, fields
from enum import IntEnum
from typing import ClassVar

from botlab.hal.robot import HalError


class ProtocolError(HalError, ValueError):
    """A message or packet that the MBot serial protocol cannot carry, or bytes that are not a
    valid packet. The message names the topic or the check that failed."""


class TopicId(IntEnum):
    """Topic ids of the LCM-era firmware (`src/mbot_channels.h`), §3.1."""

    MBOT_TIMESYNC = 201
    MBOT_ODOMETRY = 210
    MBOT_ODOMETRY_RESET = 211
    MBOT_VEL_CMD = 214
    MBOT_IMU = 220
    MBOT_ENCODERS = 221
    MBOT_ENCODERS_RESET = 222
    MBOT_ANALOG_IN = 223
    MBOT_MOTOR_PWM_CMD = 230
    MBOT_MOTOR_VEL_CMD = 231
    MBOT_MOTOR_VEL = 232
    MBOT_MOTOR_PWM = 233
    MBOT_VEL = 234
    MBOT_APRILTAG_ARRAY = 235      # LCM only (variable length): never on the serial link
    MBOT_BALBOT_FEEDBACK = 236     # balbot firmware only


#: A struct layout: (field name, struct code, element count); count > 1 is a tuple field.
Layout = tuple[tuple[str, str, int], ...]

_TIMESTAMP: Layout = (("utime", "q", 1),)
_POSE2D: Layout = (("utime", "q", 1), ("x", "f", 1), ("y", "f", 1), ("theta", "f", 1))
_TWIST2D: Layout = (("utime", "q", 1), ("vx", "f", 1), ("vy", "f", 1), ("wz", "f", 1))
_ENCODERS: Layout = (("utime", "q", 1), ("ticks", "q", 3), ("delta_ticks", "i", 3), ("delta_time", "i", 1))
_IMU: Layout = (("utime", "q", 1), ("gyro", "f", 3), ("accel", "f", 3), ("mag", "f", 3),
                ("angles_rpy", "f", 3), ("angles_quat", "f", 4), ("temp", "f", 1))
_MOTOR_PWM: Layout = (("utime", "q", 1), ("pwm", "f", 3))
_MOTOR_VEL: Layout = (("utime", "q", 1), ("velocity", "f", 3))
_ANALOG: Layout = (("utime", "q", 1), ("raw", "h", 4), ("volts", "f", 4))
_BALBOT: Layout = (("utime", "q", 1), ("enc_ticks", "i", 3), ("enc_delta_ticks", "i", 3), ("enc_delta_time", "i", 1),
                   ("imu_angles_rpy", "f", 3), ("volts", "f", 4))

#: Every topic class by id (the serial topics of §3.1; 235 never goes on the wire).
TOPICS: dict[int, type["Message"]] = {}

_Z3F = (0.0, 0.0, 0.0)
_Z4F = (0.0, 0.0, 0.0, 0.0)
_Z3I = (0, 0, 0)


class Message:
    """Base of the topic dataclasses: `pack()` to payload bytes, `unpack(payload)` back.

    Subclasses set `TOPIC_ID` and `LAYOUT` and are registered in `TOPICS` by id.
    """

    TOPIC_ID: ClassVar[TopicId]
    LAYOUT: ClassVar[Layout]
    STRUCT: ClassVar[struct.Struct]

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.TOPIC_ID in TOPICS:
            raise TypeError(f"topic {cls.TOPIC_ID} registered twice ({TOPICS[cls.TOPIC_ID].__name__}, {cls.__name__})")
        cls.STRUCT = struct.Struct("<" + "".join(f"{n}{c}" if n > 1 else c for _, c, n in cls.LAYOUT))
        TOPICS[cls.TOPIC_ID] = cls

    def pack(self) -> bytes:
        """The payload: the packed C struct, little-endian. Raises ProtocolError for a value the
        struct cannot hold (an int out of its range, a tuple of the wrong length)."""
        flat = []
        try:
            for name, _, count in self.LAYOUT:
                value = getattr(self, name)
                if count == 1:
                    flat.append(value)
                elif len(value) != count:
                    raise ProtocolError(f"{type(self).__name__}.{name} needs {count} values, got {len(value)}")
                else:
                    flat.extend(value)
            return self.STRUCT.pack(*flat)
        except (struct.error, OverflowError, TypeError) as e:
            raise ProtocolError(f"{type(self).__name__} (topic {int(self.TOPIC_ID)}) cannot be packed: {e}") from e

    @classmethod
    def unpack(cls, payload: bytes):
        """The message whose payload is `payload` (exactly `STRUCT.size` bytes)."""
        if len(payload) != cls.STRUCT.size:
            raise ProtocolError(f"{cls.__name__} (topic {int(cls.TOPIC_ID)}) payload is {cls.STRUCT.size} bytes, "
                                f"got {len(payload)}")
        flat = cls.STRUCT.unpack(payload)
        values, i = {}, 0
        for name, _, count in cls.LAYOUT:
            values[name] = flat[i] if count == 1 else tuple(flat[i:i + count])
            i += count
        return cls(**values)


# --- Pi -> Pico ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Timesync(Message):
    """MBOT_TIMESYNC (201), timestamp_t: `utime` = host Unix time [us]. The only message that
    feeds the Pico's 1 s watchdog; the Pico's published utimes become host epoch us."""

    TOPIC_ID = TopicId.MBOT_TIMESYNC
    LAYOUT = _TIMESTAMP
    utime: int = 0


@dataclass(frozen=True)
class OdometryReset(Message):
    """MBOT_ODOMETRY_RESET (211), pose2D_t: replace the odometry pose with x, y [m], theta
    [rad]. `utime` is ignored by the firmware."""

    TOPIC_ID = TopicId.MBOT_ODOMETRY_RESET
    LAYOUT = _POSE2D
    utime: int = 0
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0


@dataclass(frozen=True)
class BodyVelocityCommand(Message):
    """MBOT_VEL_CMD (214), twist2D_t: body velocity vx [m/s] forward, vy [m/s] left (ignored on
    the Classic), wz [rad/s] CCW. Latched with no timeout; `utime` is ignored."""

    TOPIC_ID = TopicId.MBOT_VEL_CMD
    LAYOUT = _TWIST2D
    utime: int = 0
    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0


@dataclass(frozen=True)
class EncodersReset(Message):
    """MBOT_ENCODERS_RESET (222), mbot_encoders_t: the firmware writes `ticks[i]` (truncated
    to int32) into counter i and ignores every other field."""

    TOPIC_ID = TopicId.MBOT_ENCODERS_RESET
    LAYOUT = _ENCODERS
    utime: int = 0
    ticks: tuple[int, int, int] = _Z3I
    delta_ticks: tuple[int, int, int] = _Z3I
    delta_time: int = 0


@dataclass(frozen=True)
class MotorPwmCommand(Message):
    """MBOT_MOTOR_PWM_CMD (230), mbot_motor_pwm_t: raw duty per motor slot, -1..1 (sign =
    direction; no polarity or calibration applied). Latched; the driver does not clamp."""

    TOPIC_ID = TopicId.MBOT_MOTOR_PWM_CMD
    LAYOUT = _MOTOR_PWM
    utime: int = 0
    pwm: tuple[float, float, float] = _Z3F


@dataclass(frozen=True)
class MotorVelocityCommand(Message):
    """MBOT_MOTOR_VEL_CMD (231), mbot_motor_vel_t: wheel rate per slot [rad/s] of the gearbox
    output, each in its wheel's outward-axis frame, open loop through the FRAM calibration
    (no motor-polarity correction). Latched."""

    TOPIC_ID = TopicId.MBOT_MOTOR_VEL_CMD
    LAYOUT = _MOTOR_VEL
    utime: int = 0
    velocity: tuple[float, float, float] = _Z3F


# --- Pico -> Pi ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Odometry(Message):
    """MBOT_ODOMETRY (210), pose2D_t: the firmware's dead-reckoned pose, x, y [m], theta [rad]
    wrapped to (-pi, pi]; `utime` [us] host-synchronised."""

    TOPIC_ID = TopicId.MBOT_ODOMETRY
    LAYOUT = _POSE2D
    utime: int = 0
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0


@dataclass(frozen=True)
class Imu(Message):
    """MBOT_IMU (220), mbot_imu_t: gyro [rad/s], accel [m/s^2], mag [uT], angles_rpy [rad]
    (roll, pitch, yaw of the BHI160B fusion), angles_quat (w, x, y, z), temp (always 0)."""

    TOPIC_ID = TopicId.MBOT_IMU
    LAYOUT = _IMU
    utime: int = 0
    gyro: tuple[float, float, float] = _Z3F
    accel: tuple[float, float, float] = _Z3F
    mag: tuple[float, float, float] = _Z3F
    angles_rpy: tuple[float, float, float] = _Z3F
    angles_quat: tuple[float, float, float, float] = _Z4F
    temp: float = 0.0


@dataclass(frozen=True)
class Encoders(Message):
    """MBOT_ENCODERS (221), mbot_encoders_t: raw counts per slot (0 left, 1 right, 2 unused on
    the Classic; 32-bit counters in int64 fields), their change since the previous tick, and
    `delta_time` [us] between the two ticks' synced utimes (includes timesync jumps)."""

    TOPIC_ID = TopicId.MBOT_ENCODERS
    LAYOUT = _ENCODERS
    utime: int = 0
    ticks: tuple[int, int, int] = _Z3I
    delta_ticks: tuple[int, int, int] = _Z3I
    delta_time: int = 0


@dataclass(frozen=True)
class AnalogIn(Message):
    """MBOT_ANALOG_IN (223, firmware >= v1.2.0), mbot_analog_t: 12-bit ADC counts of ADC0-3 and
    their voltages [V]; volts[3] is the battery seen through a 1/5 divider (5 * 3.0/4096 * raw)."""

    TOPIC_ID = TopicId.MBOT_ANALOG_IN
    LAYOUT = _ANALOG
    utime: int = 0
    raw: tuple[int, int, int, int] = (0, 0, 0, 0)
    volts: tuple[float, float, float, float] = _Z4F


@dataclass(frozen=True)
class MotorVelocity(Message):
    """MBOT_MOTOR_VEL (232), mbot_motor_vel_t: measured wheel rates [rad/s] from the encoders,
    each in its wheel's frame (the Classic's right wheel reads negative driving forward)."""

    TOPIC_ID = TopicId.MBOT_MOTOR_VEL
    LAYOUT = _MOTOR_VEL
    utime: int = 0
    velocity: tuple[float, float, float] = _Z3F


@dataclass(frozen=True)
class MotorPwm(Message):
    """MBOT_MOTOR_PWM (233), mbot_motor_pwm_t: the duties applied this tick, -1..1."""

    TOPIC_ID = TopicId.MBOT_MOTOR_PWM
    LAYOUT = _MOTOR_PWM
    utime: int = 0
    pwm: tuple[float, float, float] = _Z3F


@dataclass(frozen=True)
class BodyVelocity(Message):
    """MBOT_VEL (234), twist2D_t: body velocity from the encoders only (not the IMU): vx, vy
    [m/s], wz [rad/s]."""

    TOPIC_ID = TopicId.MBOT_VEL
    LAYOUT = _TWIST2D
    utime: int = 0
    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0


@dataclass(frozen=True)
class BalbotFeedback(Message):
    """MBOT_BALBOT_FEEDBACK (236, balbot firmware only), mbot_balbot_feedback_t: encoder counts,
    their change and `enc_delta_time` [us], IMU roll/pitch/yaw [rad], ADC voltages [V]."""

    TOPIC_ID = TopicId.MBOT_BALBOT_FEEDBACK
    LAYOUT = _BALBOT
    utime: int = 0
    enc_ticks: tuple[int, int, int] = _Z3I
    enc_delta_ticks: tuple[int, int, int] = _Z3I
    enc_delta_time: int = 0
    imu_angles_rpy: tuple[float, float, float] = _Z3F
    volts: tuple[float, float, float, float] = _Z4F


def _check_layouts() -> None:
    """Each class's fields are its layout's, in order, and its size is the doc's (§2.4)."""
    sizes = {201: 8, 210: 20, 211: 20, 214: 20, 220: 76, 221: 48, 222: 48, 223: 32, 230: 20, 231: 20,
             232: 20, 233: 20, 234: 20, 236: 64}
    for topic_id, cls in TOPICS.items():
        names = [f.name for f in fields(cls)]  # type: ignore[arg-type]  # every topic class is a dataclass
        if names != [name for name, _, _ in cls.LAYOUT]:
            raise TypeError(f"{cls.__name__}: fields {names} do not follow its layout")
        if cls.STRUCT.size != sizes[topic_id]:
            raise TypeError(f"{cls.__name__}: {cls.STRUCT.size} bytes, the firmware's struct is {sizes[topic_id]}")


_check_layouts()

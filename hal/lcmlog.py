"""LCM event logs (as `lcm-logger` writes them) and the BotLab message types, in pure Python.

No `lcm` package is needed at run time: the log framing, the type fingerprints and the message
encoding are reimplemented here from `shared/reference/botlab_data_formats.md` (sections a, b)
and cross-checked against the `lcm` wheel in the tests.

    from hal.lcmlog import LogReader, LogWriter
    reader = LogReader("drive_square.log")
    for msg in reader:                      # decoded messages, in file order
        print(msg.channel, msg.utime, msg.to_hal())
    print(reader.summary())                 # counts per channel/type, time span, warnings

    with LogWriter("run.log") as log:       # lcm-logplayer / lcm-logfilter open it
        log.write("MBOT_ODOMETRY", Pose2D(20000, 0.1, 0.0, 0.0))
        log.write("MBOT_TIMESYNC", {"utime": 20000}, type="timestamp_t")

Types are declared in LCM's own syntax (`LCM_SOURCES`, one string per generation) and parsed
into `StructType`s; fingerprints are computed from those declarations with lcm-gen's algorithm.
Generations: `mbot_lcm_msgs` (F23-W25), `botlab2019` (2017-2023, saptadeb/botLab, no package),
`maebot2018` (2015-2018 Maebot, tsnowak/rob550-botlab), `eecs467_2014` (the 2014-2015 EECS 467
Maebot). Several types share a fingerprint (pose2D_t = pose_xyt_t = 2019 odometry_t; lidar_t =
rplidar_laser_t), so the reader resolves an event's type from its fingerprint AND its channel
(`CHANNELS`), preferring the log's generation (`detect_generation`) when told it. A channel in no
table is decoded by its fingerprint alone.

Conventions that differ by generation are applied in `to_hal`: before F23 a scan's `thetas` are
the sensor's clockwise angles (`CLOCKWISE_SCAN_TYPES`: mirrored into the HAL's counter-clockwise,
increasing scan); the 2017-2021 MBot's gyro is in degrees per second.

Decoded values are plain dicts: integers and floats as Python numbers, booleans as bool, strings
as str, numeric arrays as numpy arrays (native byte order, LCM's element type), nested structs as
dicts and arrays of structs or strings as lists. `to_hal` / `from_hal` convert to and from the
`hal.messages` dataclasses.

Reader robustness (never stops on bad input; every skip is a counted warning, see
`LogReader.warning_counts`): a bad sync word resyncs at the next `ED A1 DA 01` (skipped bytes are
counted); an implausible header (channel length outside 1..999, negative payload length, a
channel name that is not printable text, or an event running past the end of the file while a
valid event follows) is treated the same way; so is an event not followed by a sync word while
another event starts inside the span it claims (a damaged length, `bad_length`); a truncated
last event is dropped; an unknown fingerprint (on any channel), a fingerprint that is not a type
the channel carries, and a payload that does not decode (short, trailing bytes, negative array
size, bad string) each skip that one event. `LCM_SELF_TEST` events (lcm's loopback check) are
not messages and are passed over.
"""

from __future__ import annotations

import dataclasses
import difflib
import logging
import math
import mmap
import re
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from .messages import Encoders, Imu, LidarScan, MotorPwm, MotorVelocity, Pose2D, Twist2D

log = logging.getLogger(__name__)

SYNC = 0xEDA1DA01
#: What lcm publishes on LCM_SELF_TEST when a process opens it (not a typed message).
LCM_SELF_TEST = b"lcm self test"
SYNC_BYTES = b"\xed\xa1\xda\x01"
_HEADER = struct.Struct(">Iqqii")          # sync, event number, timestamp, channel len, data len
HEADER_SIZE = _HEADER.size                 # 28
MAX_CHANNEL_LENGTH = 999

_U64 = (1 << 64) - 1


class LcmError(Exception):
    """A problem with an LCM type, a message or a log."""


class DecodeError(LcmError):
    """A payload that does not decode as its type."""


class EncodeError(LcmError):
    """A value that cannot be encoded as the type asked for."""


# =========================================================================================
# Types
# =========================================================================================

#: LCM primitive types: struct code, numpy dtype (big-endian), size in bytes. "string" is special.
PRIMITIVES: dict[str, tuple[str, str, int]] = {
    "int8_t": ("b", ">i1", 1),
    "int16_t": ("h", ">i2", 2),
    "int32_t": ("i", ">i4", 4),
    "int64_t": ("q", ">i8", 8),
    "byte": ("B", ">u1", 1),
    "boolean": ("b", ">i1", 1),
    "float": ("f", ">f4", 4),
    "double": ("d", ">f8", 8),
    "string": ("", "", 0),
}


@dataclass(frozen=True)
class Field:
    """One member of a struct: `type` is a primitive name or another struct's name; `dims`
    holds one entry per array dimension, an int (fixed size) or the name of an earlier integer
    field (variable size)."""

    name: str
    type: str
    dims: tuple[int | str, ...] = ()

    @property
    def is_primitive(self) -> bool:
        return self.type in PRIMITIVES


@dataclass(frozen=True, eq=False)
class StructType:
    """An LCM struct: its name, its generation (package), its non-const fields in order.

    `registry` resolves the names of nested struct types (same generation)."""

    name: str
    fields: tuple[Field, ...]
    package: str = ""
    registry: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def qualified_name(self) -> str:
        return f"{self.package}.{self.name}" if self.package else self.name

    def __repr__(self) -> str:
        return f"StructType({self.qualified_name}, {self.fingerprint:016x})"

    def field_names(self) -> list[str]:
        return [f.name for f in self.fields]

    def child(self, type_name: str) -> "StructType":
        try:
            return self.registry[type_name]
        except KeyError:
            raise LcmError(f"{self.qualified_name}: nested type '{type_name}' is not declared") from None

    # --- fingerprint (lcm-gen's algorithm; formats reference section b) -------------------
    def base_hash(self) -> int:
        v = 0x12345678
        for f in self.fields:
            v = _hash_string(v, f.name)
            if f.is_primitive:
                v = _hash_string(v, f.type)
            v = _hash_update(v, len(f.dims))
            for d in f.dims:
                v = _hash_update(v, 0 if isinstance(d, int) else 1)
                v = _hash_string(v, str(d))
        return v

    def _fingerprint(self, parents: tuple[str, ...]) -> int:
        if self.name in parents:
            return 0
        h = self.base_hash()
        for f in self.fields:
            if not f.is_primitive:
                h += self.child(f.type)._fingerprint(parents + (self.name,))
        h &= _U64
        return ((h << 1) + (h >> 63)) & _U64

    @property
    def fingerprint(self) -> int:
        cached = self.__dict__.get("_fp")
        if cached is None:
            cached = self._fingerprint(())
            object.__setattr__(self, "_fp", cached)
        return cached

    @property
    def has_utime(self) -> bool:
        return any(f.name == "utime" and f.type == "int64_t" and not f.dims for f in self.fields)

    # --- codec ----------------------------------------------------------------------------
    def decode(self, data: bytes | memoryview) -> dict:
        """A whole payload (8-byte fingerprint first) -> dict. Raises DecodeError."""
        buf = memoryview(data)
        if len(buf) < 8:
            raise DecodeError(f"{self.name}: payload of {len(buf)} bytes has no fingerprint")
        fp = struct.unpack_from(">Q", buf, 0)[0]
        if fp != self.fingerprint:
            raise DecodeError(f"{self.name}: fingerprint {fp:016x} is not {self.fingerprint:016x}")
        value, end = self.decode_fields(buf, 8)
        if end != len(buf):
            raise DecodeError(f"{self.name}: {len(buf) - end} trailing bytes after the message")
        return value

    def decode_fields(self, buf: memoryview, offset: int) -> tuple[dict, int]:
        try:
            return _decoder(self)(buf, offset)
        except (struct.error, ValueError, IndexError, UnicodeDecodeError) as e:
            raise DecodeError(f"{self.name}: {e}") from None

    def encode(self, value: dict) -> bytes:
        """dict -> payload (fingerprint first). Raises EncodeError."""
        out: list[bytes] = [struct.pack(">Q", self.fingerprint)]
        self.encode_fields(value, out)
        return b"".join(out)

    def encode_fields(self, value: dict, out: list[bytes]) -> None:
        if not isinstance(value, dict):
            raise EncodeError(f"{self.name}: expected a dict, got {type(value).__name__}")
        for f in self.fields:
            if f.name not in value:
                raise EncodeError(f"{self.name}: field '{f.name}' is missing")
            v = value[f.name]
            if not f.dims:
                _encode_scalar(self, f, v, out)
                continue
            shape = []
            for d in f.dims:
                if isinstance(d, int):
                    shape.append(d)
                else:
                    n = value.get(d)
                    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 0:
                        raise EncodeError(f"{self.name}.{f.name}: size field '{d}' = {n!r} is not a count")
                    shape.append(int(n))
            _encode_array(self, f, v, tuple(shape), out)


def _hash_update(v: int, c: int) -> int:
    if c > 127:
        c -= 256                            # lcm-gen hashes signed chars
    v = (((v << 8) ^ (v >> 55)) + c) & _U64
    return v - (1 << 64) if v >> 63 else v  # keep v a signed int64 (>> is arithmetic)


def _hash_string(v: int, s: str) -> int:
    raw = s.encode("utf-8")
    v = _hash_update(v, len(raw))
    for ch in raw:
        v = _hash_update(v, ch)
    return v


# --- decoding: a plan per struct, compiled once ---------------------------------------------

_DECODERS: dict[int, Any] = {}


def _decoder(st: StructType):
    fn = _DECODERS.get(id(st))
    if fn is None:
        fn = _compile_decoder(st)
        _DECODERS[id(st)] = fn
    return fn


def _compile_decoder(st: StructType):
    steps: list[tuple] = []
    run: list[Field] = []

    def flush():
        if run:
            fmt = ">" + "".join(PRIMITIVES[f.type][0] for f in run)
            bools = tuple(i for i, f in enumerate(run) if f.type == "boolean")
            steps.append(("scalars", struct.Struct(fmt), tuple(f.name for f in run), bools))
            run.clear()

    for f in st.fields:
        if not f.dims and f.is_primitive and f.type != "string":
            run.append(f)
            continue
        flush()
        if not f.dims:
            steps.append(("string", f.name) if f.type == "string" else ("struct", f.name, st.child(f.type)))
        else:
            elem = None if f.is_primitive else st.child(f.type)
            steps.append(("array", f, elem))

    flush()

    def decode(buf: memoryview, off: int) -> tuple[dict, int]:
        out: dict[str, Any] = {}
        for step in steps:
            kind = step[0]
            if kind == "scalars":
                _, s, names, bools = step
                vals = s.unpack_from(buf, off)
                off += s.size
                for name, v in zip(names, vals):
                    out[name] = v
                for i in bools:
                    out[names[i]] = bool(vals[i])
            elif kind == "string":
                out[step[1]], off = _decode_string(buf, off)
            elif kind == "struct":
                out[step[1]], off = _decoder(step[2])(buf, off)
            else:
                f, elem = step[1], step[2]
                shape = []
                for d in f.dims:
                    n = d if isinstance(d, int) else out.get(d)
                    if not isinstance(n, int) or n < 0:
                        raise DecodeError(f"{st.name}.{f.name}: array size {d} = {n!r}")
                    shape.append(n)
                out[f.name], off = _decode_array(buf, off, f, elem, tuple(shape))
        return out, off

    return decode


def _decode_string(buf: memoryview, off: int) -> tuple[str, int]:
    (n,) = struct.unpack_from(">i", buf, off)
    off += 4
    if n < 1 or off + n > len(buf):
        raise DecodeError(f"string length {n} does not fit the payload")
    raw = bytes(buf[off:off + n])
    if raw[-1] != 0:
        raise DecodeError("string is not NUL-terminated")
    return raw[:-1].decode("utf-8"), off + n


def _decode_array(buf, off, f: Field, elem: StructType | None, shape: tuple[int, ...]):
    count = int(np.prod(shape)) if shape else 1
    if f.is_primitive and f.type != "string":
        size = PRIMITIVES[f.type][2]
        end = off + count * size
        if end > len(buf):
            raise DecodeError(f"{f.name}: {count} elements run past the payload")
        arr = np.frombuffer(buf, dtype=PRIMITIVES[f.type][1], count=count, offset=off)
        arr = arr.astype(arr.dtype.newbyteorder("="))
        if f.type == "boolean":
            arr = arr.astype(bool)
        return arr.reshape(shape), end
    flat = []
    for _ in range(count):
        if elem is None:
            v, off = _decode_string(buf, off)
        else:
            v, off = _decoder(elem)(buf, off)
        flat.append(v)
    return _nest(flat, shape), off


def _nest(flat: list, shape: tuple[int, ...]):
    if len(shape) <= 1:
        return flat
    step = int(np.prod(shape[1:]))
    return [_nest(flat[i * step:(i + 1) * step], shape[1:]) for i in range(shape[0])]


# --- encoding ---------------------------------------------------------------------------------

def _encode_scalar(st: StructType, f: Field, v, out: list[bytes]) -> None:
    if f.type == "string":
        if not isinstance(v, str):
            raise EncodeError(f"{st.name}.{f.name}: expected str, got {type(v).__name__}")
        raw = v.encode("utf-8")
        out.append(struct.pack(">i", len(raw) + 1) + raw + b"\0")
    elif f.is_primitive:
        code = PRIMITIVES[f.type][0]
        try:
            if f.type == "boolean":
                v = 1 if v else 0
            elif code in "fd":
                v = float(v)
            else:
                if isinstance(v, (float, np.floating)) and not float(v).is_integer():
                    raise EncodeError(f"{st.name}.{f.name}: {v!r} is not an integer")
                v = int(v)
            out.append(struct.pack(">" + code, v))
        except struct.error as e:
            raise EncodeError(f"{st.name}.{f.name}: {e}") from None
        except TypeError:
            raise EncodeError(f"{st.name}.{f.name}: {v!r} is not a {f.type}") from None
    else:
        st.child(f.type).encode_fields(v, out)


def _encode_array(st: StructType, f: Field, v, shape: tuple[int, ...], out: list[bytes]) -> None:
    if f.is_primitive and f.type != "string":
        try:
            arr = np.asarray(v)
        except Exception:
            raise EncodeError(f"{st.name}.{f.name}: not an array") from None
        if arr.size == 0 and int(np.prod(shape)) == 0:
            return
        if arr.shape != shape:
            raise EncodeError(f"{st.name}.{f.name}: shape {arr.shape}, the declaration gives {shape}")
        if f.type == "boolean":
            arr = arr.astype(bool)
        out.append(arr.astype(PRIMITIVES[f.type][1]).tobytes())
        return
    flat = _flatten(v, shape, f"{st.name}.{f.name}")
    for item in flat:
        if f.type == "string":
            _encode_scalar(st, Field(f.name, "string"), item, out)
        else:
            st.child(f.type).encode_fields(item, out)


def _flatten(v, shape, where: str) -> list:
    if not shape:
        return [v]
    if not isinstance(v, (list, tuple)) or len(v) != shape[0]:
        n = len(v) if hasattr(v, "__len__") else "?"
        raise EncodeError(f"{where}: {n} elements, the declaration gives {shape[0]}")
    out = []
    for item in v:
        out.extend(_flatten(item, shape[1:], where))
    return out


# --- the LCM declaration parser -----------------------------------------------------------

_TOKEN = re.compile(r"\s*(?:([A-Za-z_][A-Za-z0-9_.]*)|(-?\d+)|(.))")


def parse_lcm(source: str, package: str = "") -> dict[str, StructType]:
    """Parse LCM type declarations (`struct name { type field[dims]; ... }`, `const` members,
    comments, `package`) into StructTypes sharing one registry (nested names resolve there)."""
    text = re.sub(r"//[^\n]*|/\*.*?\*/", " ", source, flags=re.S)
    tokens = [m.group(1) or m.group(2) or m.group(3) for m in _TOKEN.finditer(text) if m.group(0).strip()]
    registry: dict[str, StructType] = {}
    i = 0

    def expect(tok):
        nonlocal i
        if i >= len(tokens) or tokens[i] != tok:
            got = tokens[i] if i < len(tokens) else "end of text"
            raise LcmError(f"LCM declaration: expected '{tok}', got '{got}'")
        i += 1

    while i < len(tokens):
        if tokens[i] == "package":
            package = tokens[i + 1]
            i += 2
            expect(";")
            continue
        expect("struct")
        name = tokens[i]
        i += 1
        expect("{")
        fields: list[Field] = []
        while tokens[i] != "}":
            if tokens[i] == "const":           # constants are not encoded nor hashed
                while tokens[i] != ";":
                    i += 1
                i += 1
                continue
            ftype = tokens[i].split(".")[-1]
            i += 1
            while True:
                fname = tokens[i]
                i += 1
                dims: list[int | str] = []
                while tokens[i] == "[":
                    d = tokens[i + 1]
                    dims.append(int(d) if d.lstrip("-").isdigit() else d)
                    i += 2
                    expect("]")
                fields.append(Field(fname, ftype, tuple(dims)))
                if tokens[i] == ",":
                    i += 1
                    continue
                expect(";")
                break
        i += 1
        if i < len(tokens) and tokens[i] == ";":
            i += 1
        registry[name] = StructType(name, tuple(fields), package, registry)
    return registry


# =========================================================================================
# The BotLab types, generation by generation (field lists as in the course repositories)
# =========================================================================================

LCM_SOURCES = {
    # F23-W25: mbot-project/mbot_lcm_base, mbot_msgs/lcmtypes (package mbot_lcm_msgs)
    "mbot_lcm_msgs": """
        struct timestamp_t { int64_t utime; }
        struct pose2D_t { int64_t utime; float x; float y; float theta; }
        struct twist2D_t { int64_t utime; float vx; float vy; float wz; }
        struct point3D_t { int64_t utime; float x; float y; float z; }
        struct twist3D_t { int64_t utime; float vx; float vy; float vz; float wx; float wy; float wz; }
        struct pose3D_t { int64_t utime; float x; float y; float z; float angles_rpy[3]; float angles_quat[4]; }
        struct lidar_t {
            int64_t utime; int32_t num_ranges;
            float ranges[num_ranges]; float thetas[num_ranges];
            int64_t times[num_ranges]; float intensities[num_ranges];
        }
        struct mbot_encoders_t { int64_t utime; int64_t ticks[3]; int32_t delta_ticks[3]; int32_t delta_time; }
        struct mbot_imu_t {
            int64_t utime; float gyro[3]; float accel[3]; float mag[3];
            float angles_rpy[3]; float angles_quat[4]; float temp;
        }
        struct mbot_motor_pwm_t { int64_t utime; float pwm[3]; }
        struct mbot_motor_vel_t { int64_t utime; float velocity[3]; }
        struct occupancy_grid_t {
            int64_t utime; float origin_x; float origin_y; float meters_per_cell;
            int32_t width; int32_t height; int32_t num_cells; int8_t cells[num_cells];
        }
        struct particle_t { pose2D_t pose; pose2D_t parent_pose; double weight; }
        struct particles_t { int64_t utime; int32_t num_particles; particle_t particles[num_particles]; }
        struct path2D_t { int64_t utime; int32_t path_length; pose2D_t path[path_length]; }
        struct slam_status_t {
            const int32_t MAPPING_ONLY = 0; const int32_t ACTION_ONLY = 1;
            const int32_t LOCALIZATION_ONLY = 2; const int32_t FULL_SLAM = 3;
            int64_t utime; int32_t slam_mode; string map_path;
        }
        struct mbot_slam_reset_t { int64_t utime; int32_t slam_mode; string slam_map_location; boolean retain_pose; }
        struct exploration_status_t {
            const int8_t STATE_INITIALIZING = 0; const int8_t STATE_EXPLORING_MAP = 1;
            const int8_t STATE_RETURNING_HOME = 2; const int8_t STATE_COMPLETED_EXPLORATION = 3;
            const int8_t STATE_FAILED_EXPLORATION = 4;
            const int8_t STATUS_IN_PROGRESS = 0; const int8_t STATUS_COMPLETE = 1; const int8_t STATUS_FAILED = 2;
            int64_t utime; int8_t state; int8_t status;
        }
        struct planner_request_t { int64_t utime; pose2D_t goal; boolean require_plan; }
        struct mbot_analog_t { int64_t utime; int16_t raw[4]; float volts[4]; }
        struct mbot_message_received_t { int64_t utime; int64_t creation_time; string channel; }
        struct mbot_apriltag_t { int32_t tag_id; pose3D_t pose; }
        struct mbot_apriltag_array_t { int64_t utime; int32_t array_size; mbot_apriltag_t detections[array_size]; }
    """,
    # 2019-2021: saptadeb/botLab lcmtypes/ (no package)
    "botlab2019": """
        struct timestamp_t { int64_t utime; }
        struct pose_xyt_t { int64_t utime; float x; float y; float theta; }
        struct odometry_t { int64_t utime; float x; float y; float theta; }
        struct lidar_t {
            int64_t utime; int32_t num_ranges;
            float ranges[num_ranges]; float thetas[num_ranges];
            int64_t times[num_ranges]; float intensities[num_ranges];
        }
        struct mbot_encoder_t {
            int64_t utime; int64_t leftticks; int64_t rightticks; int16_t left_delta; int16_t right_delta;
        }
        struct mbot_imu_t {
            int64_t utime; float gyro[3]; float accel[3]; float mag[3]; float tb_angles[3]; float temp;
        }
        struct mbot_motor_command_t { int64_t utime; float trans_v; float angular_v; }
        struct reset_odometry_t { float x; float y; float theta; }
        struct robot_path_t { int64_t utime; int32_t path_length; pose_xyt_t path[path_length]; }
        struct occupancy_grid_t {
            int64_t utime; float origin_x; float origin_y; float meters_per_cell;
            int32_t width; int32_t height; int32_t num_cells; int8_t cells[num_cells];
        }
        struct particle_t { pose_xyt_t pose; pose_xyt_t parent_pose; double weight; }
        struct particles_t { int64_t utime; int32_t num_particles; particle_t particles[num_particles]; }
        struct exploration_status_t { int64_t utime; int32_t team_number; int8_t state; int8_t status; }
        struct message_received_t { int64_t utime; int64_t creation_time; string channel; }
    """,
    # 2018 Maebot: tsnowak/rob550-botlab lcmtypes/
    "maebot2018": """
        struct pose_xyt_t { int64_t utime; float x; float y; float theta; }
        struct rplidar_laser_t {
            int64_t utime; int32_t num_ranges;
            float ranges[num_ranges]; float thetas[num_ranges];
            int64_t times[num_ranges]; float intensities[num_ranges];
        }
        struct maebot_encoders_t { int64_t utime; int32_t left_ticks_total; int32_t right_ticks_total; }
        struct maebot_imu_t {
            int64_t utime; double raw_acceleration[3]; double raw_angular_velocity[3]; double raw_orientation[3];
        }
        struct odometry_t {
            int64_t utime; float x; float y; float theta;
            float total_left_distance; float total_right_distance; float wheelbase;
            float left_wheel_speed; float right_wheel_speed;
        }
    """,
    # 2014-2015 EECS 467 Maebot: the course tree's lcmtypes/ (daranday/eecs467proj3; the feedback
    # and sensor types as in hymanc/botlab), checked against the fingerprints of a W15 log.
    "eecs467_2014": """
        struct maebot_laser_scan_t {
            int64_t utime; int32_t num_ranges;
            float ranges[num_ranges]; float thetas[num_ranges];
            int64_t times[num_ranges]; float intensities[num_ranges];
        }
        struct maebot_pose_t { int64_t utime; float x; float y; float theta; }
        struct maebot_motor_feedback_t {
            int64_t utime; int32_t encoder_left_ticks; int32_t encoder_right_ticks;
            int32_t motor_current_left; int32_t motor_current_right;
            float motor_left_commanded_speed; float motor_right_commanded_speed;
            float motor_left_actual_speed; float motor_right_actual_speed;
        }
        struct maebot_sensor_data_t {
            int64_t utime; int16_t accel[3]; int16_t gyro[3]; int64_t gyro_int[3];
            int32_t line_sensors[3]; int32_t range; boolean user_button_pressed; boolean power_button_pressed;
        }
        struct maebot_motor_command_t { int64_t utime; float motor_left_speed; float motor_right_speed; }
        struct maebot_velocity_command_t { int64_t utime; float linear_velocity; float angular_velocity; }
    """,
}

#: Generations, newest first: the order short type names resolve in.
GENERATIONS = ("mbot_lcm_msgs", "botlab2019", "maebot2018", "eecs467_2014")

#: Types whose fingerprint the formats reference gives but whose fields it does not
#: (`joy_t`: "see lcmtypes"); the reader names them in its warnings instead of "unknown".
UNDECODABLE_FINGERPRINTS = {0x823AB9F4BE9F4706: "mbot_lcm_msgs.joy_t"}

#: qualified name ("mbot_lcm_msgs.pose2D_t") -> StructType
TYPES: dict[str, StructType] = {}
for _gen in GENERATIONS:
    for _t in parse_lcm(LCM_SOURCES[_gen], _gen).values():
        TYPES[_t.qualified_name] = _t

#: fingerprint -> every type with it (newest generation first)
TYPES_BY_FINGERPRINT: dict[int, list[StructType]] = {}
for _t in TYPES.values():
    TYPES_BY_FINGERPRINT.setdefault(_t.fingerprint, []).append(_t)


def get_type(name: "str | StructType") -> StructType:
    """A type by qualified name ("botlab2019.odometry_t") or short name ("pose2D_t", which
    resolves to the newest generation that has it)."""
    if isinstance(name, StructType):
        return name
    if name in TYPES:
        return TYPES[name]
    for gen in GENERATIONS:
        t = TYPES.get(f"{gen}.{name}")
        if t is not None:
            return t
    short = sorted({t.name for t in TYPES.values()} | set(TYPES))
    hint = difflib.get_close_matches(name, short, n=1)
    raise LcmError(f"unknown LCM type '{name}'" + (f" (did you mean '{hint[0]}'?)" if hint else ""))


def detect_generation(channel_fingerprints: dict[str, "set[int] | Iterable[int]"]) -> str:
    """The message generation a log was written in, from its channels and the fingerprints each
    carried: the generation whose own types (fingerprints no other generation has) appear most,
    then whose own channel names (in `CHANNELS`, carried only by that generation's types) appear
    most; ties and logs with no such evidence (a lidar and a pose only) resolve to the newest."""
    def score(gen: str) -> tuple[int, int]:
        own_types = 0
        own_names = 0
        for channel, fps in channel_fingerprints.items():
            for fp in fps:
                owners = {t.package for t in TYPES_BY_FINGERPRINT.get(fp, ())}
                if owners == {gen}:
                    own_types += 1
            names = CHANNELS.get(channel, ())
            if names and all(n.split(".")[0] == gen for n in names):
                own_names += 1
        return own_types, own_names

    scores = {gen: score(gen) for gen in GENERATIONS}
    best = max(scores.values())
    return next(gen for gen in GENERATIONS if scores[gen] == best)


def type_names_for(fingerprint: int) -> list[str]:
    """Qualified names of every known type with this fingerprint."""
    names = [t.qualified_name for t in TYPES_BY_FINGERPRINT.get(fingerprint, [])]
    if fingerprint in UNDECODABLE_FINGERPRINTS:
        names.append(UNDECODABLE_FINGERPRINTS[fingerprint] + " (layout unknown)")
    return names


def decode(data: bytes, type: "str | StructType | None" = None, channel: str | None = None) -> dict:
    """Decode one payload: as `type`, or as the type its channel and fingerprint say."""
    if type is None:
        if len(data) < 8:
            raise DecodeError(f"payload of {len(data)} bytes has no fingerprint")
        fp = struct.unpack_from(">Q", data)[0]
        t = resolve(channel, fp)
        if t is None:
            raise DecodeError(f"no known type for fingerprint {fp:016x}"
                              + (f" on channel {channel}" if channel else ""))
    else:
        t = get_type(type)
    return t.decode(data)


def encode(value: dict, type: "str | StructType") -> bytes:
    return get_type(type).encode(value)


# =========================================================================================
# Channels (formats reference section c)
# =========================================================================================

#: channel -> the types it carries, in preference order (qualified names). The first whose
#: fingerprint matches an event is its type.
CHANNELS: dict[str, tuple[str, ...]] = {
    # F23-W25 stack (and the older generations on the same names)
    "LIDAR": ("mbot_lcm_msgs.lidar_t", "botlab2019.lidar_t"),
    "MBOT_ODOMETRY": ("mbot_lcm_msgs.pose2D_t",),
    "MBOT_ODOMETRY_RESET": ("mbot_lcm_msgs.pose2D_t",),
    "MBOT_ENCODERS": ("mbot_lcm_msgs.mbot_encoders_t", "botlab2019.mbot_encoder_t"),
    "MBOT_ENCODERS_RESET": ("mbot_lcm_msgs.mbot_encoders_t",),
    "MBOT_IMU": ("mbot_lcm_msgs.mbot_imu_t", "botlab2019.mbot_imu_t"),
    "MBOT_VEL": ("mbot_lcm_msgs.twist2D_t",),
    "MBOT_VEL_CMD": ("mbot_lcm_msgs.twist2D_t",),
    "MBOT_MOTOR_VEL": ("mbot_lcm_msgs.mbot_motor_vel_t",),
    "MBOT_MOTOR_VEL_CMD": ("mbot_lcm_msgs.mbot_motor_vel_t",),
    "MBOT_MOTOR_PWM": ("mbot_lcm_msgs.mbot_motor_pwm_t",),
    "MBOT_MOTOR_PWM_CMD": ("mbot_lcm_msgs.mbot_motor_pwm_t",),
    "MBOT_ANALOG_IN": ("mbot_lcm_msgs.mbot_analog_t",),
    "MBOT_TIMESYNC": ("mbot_lcm_msgs.timestamp_t", "botlab2019.timestamp_t"),
    "MBOT_SYSTEM_RESET": ("mbot_lcm_msgs.mbot_slam_reset_t",),
    "SLAM_POSE": ("mbot_lcm_msgs.pose2D_t", "botlab2019.pose_xyt_t", "maebot2018.pose_xyt_t"),
    "SLAM_MAP": ("mbot_lcm_msgs.occupancy_grid_t", "botlab2019.occupancy_grid_t"),
    "SLAM_PARTICLES": ("mbot_lcm_msgs.particles_t", "botlab2019.particles_t"),
    "SLAM_STATUS": ("mbot_lcm_msgs.slam_status_t",),
    "GROUND_TRUTH_POSE": ("mbot_lcm_msgs.pose2D_t",),
    "TRUE_POSE": ("mbot_lcm_msgs.pose2D_t", "botlab2019.pose_xyt_t"),
    "CONTROLLER_PATH": ("mbot_lcm_msgs.path2D_t", "botlab2019.robot_path_t"),
    "EXPLORATION_STATUS": ("mbot_lcm_msgs.exploration_status_t", "botlab2019.exploration_status_t"),
    # 2019-2021
    "ODOMETRY": ("botlab2019.odometry_t", "maebot2018.odometry_t"),
    "MBOT_MOTOR_COMMAND": ("botlab2019.mbot_motor_command_t",),
    # 2018 Maebot
    "MAEBOT_ENCODERS": ("maebot2018.maebot_encoders_t",),
    "MAEBOT_IMU": ("maebot2018.maebot_imu_t",),
    "RPLIDAR_LASER": ("maebot2018.rplidar_laser_t",),
    # 2014-2015 EECS 467 Maebot
    "MAEBOT_LASER_SCAN": ("eecs467_2014.maebot_laser_scan_t",),
    "MAEBOT_POSE": ("eecs467_2014.maebot_pose_t",),
    "MAEBOT_MOTOR_FEEDBACK": ("eecs467_2014.maebot_motor_feedback_t",),
    "MAEBOT_SENSOR_DATA": ("eecs467_2014.maebot_sensor_data_t",),
    "MAEBOT_MOTOR_COMMAND": ("eecs467_2014.maebot_motor_command_t",),
    "MAEBOT_VELOCITY_COMMAND": ("eecs467_2014.maebot_velocity_command_t",),
}


def resolve(channel: str | None, fingerprint: int, channels: dict | None = None,
            generation: str | None = None) -> StructType | None:
    """The type of an event from its channel and fingerprint (None when they do not agree).
    Without a channel (or on a channel not in the table), the newest type with the fingerprint.

    Several generations share layouts (lidar_t = rplidar_laser_t, pose2D_t = pose_xyt_t): with
    `generation` (a package name of GENERATIONS), a type of that generation with the same
    fingerprint is preferred, so a 2017 log's LIDAR is `botlab2019.lidar_t`, with that
    generation's conventions (see `to_hal`)."""
    table = CHANNELS if channels is None else channels
    names = table.get(channel, ()) if channel is not None else ()
    found = [t for t in (get_type(n) for n in names) if t.fingerprint == fingerprint]
    if not found and (channel is None or channel not in table):
        found = list(TYPES_BY_FINGERPRINT.get(fingerprint, ()))
    if not found:
        return None
    if generation is not None and found[0].package != generation:
        same = [t for t in found if t.package == generation] or \
               [t for t in TYPES_BY_FINGERPRINT.get(fingerprint, ()) if t.package == generation]
        if same:
            return same[0]
    return found[0]


# =========================================================================================
# hal.messages <-> dicts
# =========================================================================================

def _pose(v: dict) -> Pose2D:
    return Pose2D(int(v["utime"]), float(v["x"]), float(v["y"]), float(v["theta"]))


def _t(a) -> tuple:
    return tuple(float(x) for x in a)


def _to_imu_new(v: dict) -> Imu:
    return Imu(int(v["utime"]), _t(v["gyro"]), _t(v["accel"]), _t(v["mag"]), _t(v["angles_rpy"]),
               _t(v["angles_quat"]), float(v["temp"]))


_TO_HAL = {
    "mbot_lcm_msgs.pose2D_t": _pose,
    "botlab2019.pose_xyt_t": _pose,
    "botlab2019.odometry_t": _pose,
    "maebot2018.pose_xyt_t": _pose,
    "maebot2018.odometry_t": _pose,
    "mbot_lcm_msgs.twist2D_t": lambda v: Twist2D(int(v["utime"]), float(v["vx"]), float(v["vy"]), float(v["wz"])),
    "botlab2019.mbot_motor_command_t": lambda v: Twist2D(int(v["utime"]), float(v["trans_v"]), 0.0,
                                                         float(v["angular_v"])),
    "mbot_lcm_msgs.lidar_t": lambda v: LidarScan(int(v["utime"]), v["ranges"], v["thetas"], v["times"],
                                                 v["intensities"]),
    "mbot_lcm_msgs.mbot_encoders_t": lambda v: Encoders(int(v["utime"]), tuple(int(x) for x in v["ticks"]),
                                                        tuple(int(x) for x in v["delta_ticks"]),
                                                        int(v["delta_time"])),
    # 2019 encoders carry no delta_time (0 here); the Maebot's carry totals only (deltas 0 here,
    # the replay backend fills them in from consecutive messages).
    "botlab2019.mbot_encoder_t": lambda v: Encoders(int(v["utime"]), (int(v["leftticks"]), int(v["rightticks"]), 0),
                                                    (int(v["left_delta"]), int(v["right_delta"]), 0), 0),
    "maebot2018.maebot_encoders_t": lambda v: Encoders(int(v["utime"]),
                                                       (int(v["left_ticks_total"]), int(v["right_ticks_total"]), 0),
                                                       (0, 0, 0), 0),
    "mbot_lcm_msgs.mbot_imu_t": _to_imu_new,
    # The 2017-2021 MBot (BeagleBone Blue) logs its gyro in degrees/s (its mbot_state_t says so;
    # in the 2017 logs the z rate integrates to TRUE_POSE's turns in degrees: 108 vs 117, 267
    # vs 261): converted to rad/s. tb_angles are radians.
    "botlab2019.mbot_imu_t": lambda v: Imu(int(v["utime"]), tuple(math.radians(float(g)) for g in v["gyro"]),
                                           _t(v["accel"]), _t(v["mag"]), _t(v["tb_angles"]), temp=float(v["temp"])),
    # raw sensor units as logged
    "maebot2018.maebot_imu_t": lambda v: Imu(int(v["utime"]), _t(v["raw_angular_velocity"]),
                                             _t(v["raw_acceleration"]), angles_rpy=_t(v["raw_orientation"])),
    # 2014 EECS 467: encoder totals (deltas filled in by the replay backend); the motor command is
    # a duty per wheel; the IMU's raw counts have no documented scale and are not converted.
    "eecs467_2014.maebot_pose_t": _pose,
    "eecs467_2014.maebot_motor_feedback_t": lambda v: Encoders(
        int(v["utime"]), (int(v["encoder_left_ticks"]), int(v["encoder_right_ticks"]), 0), (0, 0, 0), 0),
    "eecs467_2014.maebot_motor_command_t": lambda v: MotorPwm(
        int(v["utime"]), (float(v["motor_left_speed"]), float(v["motor_right_speed"]), 0.0)),
    "eecs467_2014.maebot_velocity_command_t": lambda v: Twist2D(
        int(v["utime"]), float(v["linear_velocity"]), 0.0, float(v["angular_velocity"])),
    "mbot_lcm_msgs.mbot_motor_pwm_t": lambda v: MotorPwm(int(v["utime"]), _t(v["pwm"])),
    "mbot_lcm_msgs.mbot_motor_vel_t": lambda v: MotorVelocity(int(v["utime"]), _t(v["velocity"])),
}


def _clockwise_scan(v: dict) -> LidarScan:
    """A scan whose `thetas` are the sensor's clockwise angles (every generation before F23: the
    course code places a ray at pose.theta - thetas[n]) as a counter-clockwise LidarScan, rays
    in increasing theta in [0, 2 pi) as the HAL contract has them (each ray keeps its time)."""
    th = np.remainder(-np.asarray(v["thetas"], dtype=np.float64), 2.0 * np.pi)
    th[th >= 2.0 * np.pi] = 0.0                 # -tiny wraps to 2 pi in float
    order = np.argsort(th, kind="stable")
    return LidarScan(int(v["utime"]), np.asarray(v["ranges"])[order], th[order].astype(np.float32),
                     np.asarray(v["times"])[order], np.asarray(v["intensities"])[order])


#: Scan types whose thetas are clockwise: the 2017-2023 botlab lidar_t (saptadeb/botLab,
#: src/slam/moving_laser_scan.cpp: `rayPose.theta - scan.thetas[n]`), the 2015-2018 Maebot's
#: rplidar_laser_t (tsnowak/rob550-botlab, the same), the 2014-2015 EECS 467 maebot_laser_scan_t
#: (its driver publishes the RPLidar's raw clockwise angle). F23 on (mbot_lcm_msgs) the driver
#: publishes 2 pi - angle: counter-clockwise.
CLOCKWISE_SCAN_TYPES = ("botlab2019.lidar_t", "maebot2018.rplidar_laser_t", "eecs467_2014.maebot_laser_scan_t")
for _name in CLOCKWISE_SCAN_TYPES:
    _TO_HAL[_name] = _clockwise_scan


#: qualified type name -> the hal.messages class `to_hal` makes of it
HAL_CLASS_OF: dict[str, type] = {
    **dict.fromkeys(("mbot_lcm_msgs.pose2D_t", "botlab2019.pose_xyt_t", "botlab2019.odometry_t",
                     "maebot2018.pose_xyt_t", "maebot2018.odometry_t", "eecs467_2014.maebot_pose_t"), Pose2D),
    **dict.fromkeys(("mbot_lcm_msgs.twist2D_t", "botlab2019.mbot_motor_command_t",
                     "eecs467_2014.maebot_velocity_command_t"), Twist2D),
    **dict.fromkeys(("mbot_lcm_msgs.lidar_t",) + CLOCKWISE_SCAN_TYPES, LidarScan),
    **dict.fromkeys(("mbot_lcm_msgs.mbot_encoders_t", "botlab2019.mbot_encoder_t", "maebot2018.maebot_encoders_t",
                     "eecs467_2014.maebot_motor_feedback_t"), Encoders),
    **dict.fromkeys(("mbot_lcm_msgs.mbot_imu_t", "botlab2019.mbot_imu_t", "maebot2018.maebot_imu_t"), Imu),
    **dict.fromkeys(("mbot_lcm_msgs.mbot_motor_pwm_t", "eecs467_2014.maebot_motor_command_t"), MotorPwm),
    "mbot_lcm_msgs.mbot_motor_vel_t": MotorVelocity,
}
assert set(HAL_CLASS_OF) == set(_TO_HAL), "every converted type has its class"


def hal_class(type: "str | StructType") -> type | None:
    """The hal.messages class a type converts to (None when it has none)."""
    return HAL_CLASS_OF.get(get_type(type).qualified_name)


def to_hal(type: "str | StructType", value: dict):
    """The hal.messages dataclass for a decoded value, or None when there is none for the type."""
    fn = _TO_HAL.get(get_type(type).qualified_name)
    return None if fn is None else fn(value)


#: hal message class -> the LCM type it is written as by default
HAL_TYPES = {
    Pose2D: "mbot_lcm_msgs.pose2D_t",
    Twist2D: "mbot_lcm_msgs.twist2D_t",
    LidarScan: "mbot_lcm_msgs.lidar_t",
    Encoders: "mbot_lcm_msgs.mbot_encoders_t",
    Imu: "mbot_lcm_msgs.mbot_imu_t",
    MotorPwm: "mbot_lcm_msgs.mbot_motor_pwm_t",
    MotorVelocity: "mbot_lcm_msgs.mbot_motor_vel_t",
}


def from_hal(message, type: "str | StructType | None" = None) -> tuple[StructType, dict]:
    """(type, dict) for a hal.messages dataclass; `type` picks another layout-compatible type
    (e.g. "botlab2019.pose_xyt_t" for a Pose2D, "botlab2019.mbot_motor_command_t" for a Twist2D)."""
    cls = type_ = None
    for klass, default in HAL_TYPES.items():
        if isinstance(message, klass):
            cls, type_ = klass, default
    if cls is None:
        raise EncodeError(f"no LCM type for {message.__class__.__name__}")
    t = get_type(type or type_)
    if isinstance(message, LidarScan):
        v = {"utime": int(message.utime), "num_ranges": message.num_ranges,
             "ranges": np.asarray(message.ranges), "thetas": np.asarray(message.thetas),
             "times": np.asarray(message.times), "intensities": np.asarray(message.intensities)}
    elif isinstance(message, Twist2D) and t.name == "mbot_motor_command_t":
        v = {"utime": int(message.utime), "trans_v": message.vx, "angular_v": message.wz}
    elif isinstance(message, Encoders) and t.name == "mbot_encoder_t":
        v = {"utime": int(message.utime), "leftticks": message.ticks[0], "rightticks": message.ticks[1],
             "left_delta": message.delta_ticks[0], "right_delta": message.delta_ticks[1]}
    elif isinstance(message, Encoders) and t.name == "maebot_encoders_t":
        v = {"utime": int(message.utime), "left_ticks_total": message.ticks[0],
             "right_ticks_total": message.ticks[1]}
    elif isinstance(message, Imu) and t.qualified_name == "botlab2019.mbot_imu_t":
        v = {"utime": int(message.utime), "gyro": tuple(math.degrees(g) for g in message.gyro),    # deg/s
             "accel": message.accel, "mag": message.mag, "tb_angles": message.angles_rpy, "temp": message.temp}
    else:
        v = {f.name: getattr(message, f.name) for f in dataclasses.fields(message)}
        missing = [f.name for f in t.fields if f.name not in v]
        if missing:
            raise EncodeError(f"{cls.__name__} cannot be written as {t.qualified_name}: no {', '.join(missing)}")
        v = {f.name: v[f.name] for f in t.fields}
    for f in t.fields:                      # tuples -> arrays for the array fields
        if f.dims and f.is_primitive and not isinstance(v[f.name], np.ndarray):
            v[f.name] = np.asarray(v[f.name])
    return t, v


# =========================================================================================
# Reading logs
# =========================================================================================

@dataclass(frozen=True)
class Event:
    """One record of a log: event number, logger timestamp [us], channel, raw payload, and the
    byte offset where the record starts."""

    number: int
    timestamp: int
    channel: str
    data: bytes
    offset: int = 0

    @property
    def fingerprint(self) -> int | None:
        return struct.unpack_from(">Q", self.data)[0] if len(self.data) >= 8 else None


@dataclass(frozen=True, eq=False)
class Message:
    """A decoded event. `utime` is the message's own utime (the time to replay and evaluate
    by), or the event timestamp when the type has none (`utime_from_event`)."""

    event: Event
    type: StructType
    value: dict
    utime: int
    utime_from_event: bool = False

    @property
    def channel(self) -> str:
        return self.event.channel

    @property
    def number(self) -> int:
        return self.event.number

    @property
    def timestamp(self) -> int:
        return self.event.timestamp

    def to_hal(self):
        """The hal.messages dataclass for this message, or None when there is none."""
        return to_hal(self.type, self.value)


@dataclass(frozen=True)
class LogWarning:
    kind: str           # resync, bad_header, bad_length, truncated, short_payload, unknown_channel,
                        # unknown_fingerprint, wrong_type, decode_error
    offset: int
    message: str
    channel: str | None = None

    def __str__(self) -> str:
        return f"byte {self.offset}: {self.message}"


class LogReader:
    """Read an LCM event log: `events()` (framing only), `messages()` (decoded), `summary()`.

    `channels`: extra or replacement channel -> type entries, e.g. {"MY_POSE": "pose2D_t"}.
    A channel in neither table is decoded by its fingerprint alone (`by_fingerprint` names them).
    `generation`: the message generation the log was written in (see `resolve`; None: the
    channel table's first type that fits, newest generation first).
    Counters (`warnings`, `warning_counts`, `skipped_bytes`) describe the latest pass; each call
    of events()/messages() starts a new pass. Nothing raises on bad data; see the module doc.
    """

    #: warnings beyond this many per kind are counted, not stored nor logged
    KEEP_WARNINGS = 50

    def __init__(self, path, channels: dict[str, "str | Iterable[str]"] | None = None,
                 generation: str | None = None):
        self.path = Path(path)
        if generation is not None and generation not in GENERATIONS:
            hint = difflib.get_close_matches(str(generation), GENERATIONS, n=1)
            raise LcmError(f"unknown message generation '{generation}'"
                           + (f" (did you mean '{hint[0]}'?)" if hint else f"; generations: {', '.join(GENERATIONS)}"))
        self.generation = generation
        self.channels = dict(CHANNELS)
        for ch, types in (channels or {}).items():
            names = (types,) if isinstance(types, (str, StructType)) else tuple(types)
            self.channels[ch] = tuple(get_type(n).qualified_name for n in names)
        self._reset()

    def _reset(self) -> None:
        self.warnings: list[LogWarning] = []
        self.warning_counts: Counter = Counter()
        self.by_fingerprint: set[str] = set()
        self.self_tests = 0
        self.skipped_bytes = 0
        self.size = 0

    def _warn(self, kind: str, offset: int, message: str, channel: str | None = None) -> None:
        self.warning_counts[kind] += 1
        if self.warning_counts[kind] <= self.KEEP_WARNINGS:
            w = LogWarning(kind, offset, message, channel)
            self.warnings.append(w)
            log.warning("%s: %s", self.path.name, w)

    @property
    def warning_total(self) -> int:
        return sum(self.warning_counts.values())

    # --- framing --------------------------------------------------------------------------
    def events(self) -> Iterator[Event]:
        """Every well-framed event in file order."""
        self._reset()
        with open(self.path, "rb") as fh:
            size = self.size = fh.seek(0, 2)
            if size == 0:
                return
            with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as buf:
                yield from self._frame(buf, size)

    def _plausible(self, buf, pos: int, size: int) -> tuple | None:
        """(number, timestamp, channel, data start, end) if a full, sane event starts at pos."""
        if size - pos < HEADER_SIZE or buf[pos:pos + 4] != SYNC_BYTES:
            return None
        _, num, ts, clen, dlen = _HEADER.unpack_from(buf, pos)
        if not 0 < clen <= MAX_CHANNEL_LENGTH or dlen < 0:
            return None
        start = pos + HEADER_SIZE
        end = start + clen + dlen
        if end > size:
            return None
        try:
            channel = bytes(buf[start:start + clen]).decode("utf-8")
        except UnicodeDecodeError:
            return None
        if not channel.isprintable():
            return None
        return num, ts, channel, start + clen, end

    def _next_sync(self, buf, start: int, size: int) -> int:
        """Offset of the next plausible event at or after start, or -1."""
        pos = start
        while True:
            pos = buf.find(SYNC_BYTES, pos)
            if pos < 0:
                return -1
            if self._plausible(buf, pos, size) is not None:
                return pos
            pos += 1

    def _skip_to(self, buf, pos: int, size: int, kind: str, why: str) -> int:
        nxt = self._next_sync(buf, pos + 1, size)
        skipped = (nxt if nxt >= 0 else size) - pos
        self.skipped_bytes += skipped
        where = f"resynced at byte {nxt}" if nxt >= 0 else "no event follows"
        self._warn(kind, pos, f"{why}: skipped {skipped} bytes, {where}")
        return nxt

    def _frame(self, buf, size: int) -> Iterator[Event]:
        pos = 0
        while pos < size:
            remaining = size - pos
            if remaining < HEADER_SIZE:
                if buf[pos:pos + min(4, remaining)] == SYNC_BYTES[:min(4, remaining)]:
                    self._warn("truncated", pos, f"the last event is cut off in its header ({remaining} bytes)")
                else:
                    self._warn("resync", pos, f"{remaining} stray bytes at the end of the log")
                self.skipped_bytes += remaining
                return
            if buf[pos:pos + 4] != SYNC_BYTES:
                pos = self._skip_to(buf, pos, size, "resync", "no sync word")
                if pos < 0:
                    return
                continue
            ok = self._plausible(buf, pos, size)
            if ok is None:
                _, num, ts, clen, dlen = _HEADER.unpack_from(buf, pos)
                sane = 0 < clen <= MAX_CHANNEL_LENGTH and dlen >= 0
                if sane and pos + HEADER_SIZE + clen + dlen > size and self._next_sync(buf, pos + 1, size) < 0:
                    have = size - pos
                    self._warn("truncated", pos, f"the last event (number {num}) is cut off: {have} of "
                                                 f"{HEADER_SIZE + clen + dlen} bytes")
                    self.skipped_bytes += have
                    return
                pos = self._skip_to(buf, pos, size, "bad_header",
                                    f"implausible event header (channel length {clen}, payload length {dlen})")
                if pos < 0:
                    return
                continue
            num, ts, channel, dstart, end = ok
            if end + 4 <= size and buf[end:end + 4] != SYNC_BYTES:
                # No sync word where this event says it ends: when another event starts inside
                # the span it claims, its length is damaged (a flipped bit would swallow the
                # events behind it); resync there instead of trusting it.
                nxt = self._next_sync(buf, pos + 1, size)
                if 0 <= nxt < end:
                    self.skipped_bytes += nxt - pos
                    self._warn("bad_length", pos, f"event {num} on {channel} claims {end - pos} bytes but the "
                                                  f"next event starts {nxt - pos} bytes in: skipped to it")
                    pos = nxt
                    continue
            yield Event(num, ts, channel, bytes(buf[dstart:end]), pos)
            pos = end

    # --- decoding -------------------------------------------------------------------------
    def messages(self, channels: Iterable[str] | None = None) -> Iterator[Message]:
        """Decoded messages in file order; `channels` limits decoding to those channels (other
        events are passed over silently)."""
        wanted = None if channels is None else set(channels)
        self.channel_events: Counter = Counter()
        self.channel_types: dict[str, set[str]] = {}
        self.channel_fingerprints: dict[str, set[int]] = {}
        for ev in self.events():
            self.channel_events[ev.channel] += 1
            if wanted is not None and ev.channel not in wanted:
                continue
            msg = self._decode_event(ev)
            if msg is not None:
                yield msg

    __iter__ = messages

    def _decode_event(self, ev: Event) -> Message | None:
        if ev.channel == "LCM_SELF_TEST" and ev.data == LCM_SELF_TEST:
            self.self_tests += 1            # lcm's own loopback check when a process starts: no message
            return None
        fp = ev.fingerprint
        if fp is None:
            self._warn("short_payload", ev.offset, f"event {ev.number} on {ev.channel}: payload of "
                                                   f"{len(ev.data)} bytes has no fingerprint", ev.channel)
            return None
        known = type_names_for(fp)
        self.channel_types.setdefault(ev.channel, set()).update(known or [f"unknown {fp:016x}"])
        self.channel_fingerprints.setdefault(ev.channel, set()).add(fp)
        expected = self.channels.get(ev.channel)
        if expected is None and not TYPES_BY_FINGERPRINT.get(fp):
            what = " = ".join(known) if known else "an unknown type"
            self._warn("unknown_channel", ev.offset, f"event {ev.number}: unknown channel '{ev.channel}' "
                                                     f"(fingerprint {fp:016x}, {what}); skipped", ev.channel)
            return None
        # A channel nobody documented (OPTITRACK_CHANNEL, a team's own names) is decoded by
        # its fingerprint alone.
        t = resolve(ev.channel, fp, self.channels, self.generation)
        if expected is None:
            self.by_fingerprint.add(ev.channel)
        if t is None:
            if known:
                self._warn("wrong_type", ev.offset, f"event {ev.number} on {ev.channel} carries "
                                                    f"{' = '.join(known)}, expected {' or '.join(expected)}; "
                                                    f"skipped", ev.channel)
            else:
                self._warn("unknown_fingerprint", ev.offset, f"event {ev.number} on {ev.channel}: unknown "
                                                             f"fingerprint {fp:016x}; skipped", ev.channel)
            return None
        try:
            value = t.decode(ev.data)
        except DecodeError as e:
            self._warn("decode_error", ev.offset, f"event {ev.number} on {ev.channel}: {e}; skipped", ev.channel)
            return None
        ut = value.get("utime") if t.has_utime else None
        if isinstance(ut, int) and ut > 0:
            return Message(ev, t, value, ut)
        return Message(ev, t, value, ev.timestamp, utime_from_event=True)

    # --- summary --------------------------------------------------------------------------
    def summary(self) -> dict:
        """One full pass: counts per channel and type, time spans, warnings."""
        per: dict[str, dict] = {}
        types: Counter = Counter()
        first_ts = last_ts = None
        first_ut = last_ut = None
        decoded = 0
        for msg in self.messages():
            decoded += 1
            types[msg.type.qualified_name] += 1
            c = per.setdefault(msg.channel, {"decoded": 0, "type": msg.type.qualified_name,
                                             "first_utime": msg.utime, "last_utime": msg.utime})
            c["decoded"] += 1
            c["first_utime"] = min(c["first_utime"], msg.utime)
            c["last_utime"] = max(c["last_utime"], msg.utime)
            first_ut = msg.utime if first_ut is None else min(first_ut, msg.utime)
            last_ut = msg.utime if last_ut is None else max(last_ut, msg.utime)
            first_ts = msg.timestamp if first_ts is None else min(first_ts, msg.timestamp)
            last_ts = msg.timestamp if last_ts is None else max(last_ts, msg.timestamp)
        channels = {}
        for ch in sorted(self.channel_events):
            c = per.get(ch, {"decoded": 0, "type": None})
            entry = {"events": self.channel_events[ch], "decoded": c["decoded"], "type": c["type"],
                     "fingerprint_types": sorted(self.channel_types.get(ch, ()))}
            if c["decoded"]:
                span = (c["last_utime"] - c["first_utime"]) / 1e6
                entry.update(first_utime=c["first_utime"], last_utime=c["last_utime"], span_s=round(span, 6),
                             rate_hz=round((c["decoded"] - 1) / span, 3) if span > 0 else None)
            channels[ch] = entry
        return {
            "path": str(self.path),
            "bytes": self.size,
            "events": sum(self.channel_events.values()),
            "decoded": decoded,
            "channels": channels,
            "types": dict(sorted(types.items())),
            "generation": self.generation or detect_generation(self.channel_fingerprints),
            "by_fingerprint": sorted(self.by_fingerprint),
            "first_utime": first_ut,
            "last_utime": last_ut,
            "duration_s": round((last_ut - first_ut) / 1e6, 6) if decoded else 0.0,
            "first_timestamp": first_ts,
            "last_timestamp": last_ts,
            "warnings": dict(sorted(self.warning_counts.items())),
            "warning_count": self.warning_total,
            "skipped_bytes": self.skipped_bytes,
            "warning_messages": [str(w) for w in self.warnings[:20]],
        }


# =========================================================================================
# Writing logs
# =========================================================================================

class LogWriter:
    """Write an LCM event log, as lcm-logger does: events numbered 0, 1, 2, ... and stamped
    with a receive time [us] (here, by default, `timestamp_offset` + the message's utime, kept
    non-decreasing; pass `timestamp=` to set it).

    `write(channel, message)` takes a hal.messages dataclass (type from `HAL_TYPES`, or `type=`),
    a dict with `type=`, or an already encoded payload (bytes).
    """

    def __init__(self, path, timestamp_offset: int = 0, overwrite: bool = True):
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise LcmError(f"{self.path} exists (pass overwrite=True to replace it)")
        self.timestamp_offset = int(timestamp_offset)
        self._fh = open(self.path, "wb")
        self.events_written = 0
        self.last_timestamp = self.timestamp_offset
        self.counts: Counter = Counter()

    def write_event(self, channel: str, data: bytes, timestamp: int) -> int:
        """Append one raw event; returns its event number."""
        if self._fh is None:
            raise LcmError(f"{self.path}: the log is closed")
        raw = channel.encode("utf-8")
        if not 0 < len(raw) <= MAX_CHANNEL_LENGTH:
            raise LcmError(f"channel name of {len(raw)} bytes")
        num = self.events_written
        self._fh.write(_HEADER.pack(SYNC, num, int(timestamp), len(raw), len(data)) + raw + bytes(data))
        self.events_written += 1
        self.last_timestamp = max(self.last_timestamp, int(timestamp))
        self.counts[channel] += 1
        return num

    def write(self, channel: str, message, type: "str | StructType | None" = None,
              timestamp: int | None = None) -> int:
        if isinstance(message, (bytes, bytearray, memoryview)):
            data = bytes(message)
            utime = None
        elif isinstance(message, dict):
            if type is None:
                found = CHANNELS.get(channel)
                if not found:
                    raise EncodeError(f"write({channel!r}, dict): pass type= (the channel is not a known one)")
                type = found[0]
            t = get_type(type)
            data = t.encode(message)
            utime = message.get("utime") if t.has_utime else None
        else:
            t, value = from_hal(message, type)
            data = t.encode(value)
            utime = value.get("utime")
        if timestamp is None:
            ts = self.timestamp_offset + int(utime) if utime is not None else self.last_timestamp
            timestamp = max(ts, self.last_timestamp)
        return self.write_event(channel, data, timestamp)

    def flush(self) -> None:
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    @property
    def closed(self) -> bool:
        return self._fh is None

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_log(path, channels: Iterable[str] | None = None) -> list[Message]:
    """Every decoded message of a log, in file order (convenience for small logs)."""
    return list(LogReader(path).messages(channels))


__all__ = ["CHANNELS", "DecodeError", "EncodeError", "Event", "Field", "GENERATIONS", "HAL_TYPES", "LCM_SOURCES",
           "LcmError", "LogReader", "LogWarning", "LogWriter", "Message", "StructType", "TYPES",
           "TYPES_BY_FINGERPRINT", "UNDECODABLE_FINGERPRINTS", "decode", "detect_generation", "encode",
           "from_hal", "get_type", "hal_class", "parse_lcm", "read_log", "resolve", "to_hal", "type_names_for"]

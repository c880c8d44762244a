"""Slamtec RPLidar A1 over its serial protocol (legacy standard SCAN mode), on pyserial.

    lidar = Rplidar("/dev/rplidar", clock=robot.clock.utime)
    lidar.connect()
    print(lidar.get_info(), lidar.get_health())    # get_health raises RplidarHealthError on error
    lidar.start_scan()                             # motor on, SCAN, reader thread
    ...
    for scan in lidar.pop_scans():                 # one hal.messages.LidarScan per revolution
        ...
    lidar.close()                                  # STOP, motor off, port closed (idempotent)

Protocol facts (Slamtec "RPLIDAR Interface Protocol and Application Notes", A1 & A2, and the
vendor SDK `rplidar_driver.cpp`); all multi-byte fields are little-endian:

* A request is `A5 cmd`, or `A5 cmd size payload... checksum` when cmd has bit 0x80 set
  (checksum = XOR of every byte before it).
* A response starts with a 7-byte descriptor `A5 5A` + u32 (bits 0-29: length of each data
  packet, bits 30-31: send mode, 0 single / 1 multiple) + a data type byte.
* STOP (0x25) and RESET (0x40) get no response; wait >= 1 ms / >= 2 ms before the next request.
  A device that was reset prints a boot text, which the host has to skip.
* GET_INFO (0x50) -> `A5 5A 14 00 00 00 04` + model, firmware minor, firmware major, hardware,
  serial number[16].
* GET_HEALTH (0x52) -> `A5 5A 03 00 00 00 06` + status (0 good, 1 warning, 2 error = protection
  stop) + u16 error code. A device in protection stop ignores SCAN.
* SCAN (0x20) -> `A5 5A 05 00 00 40 81`, then one 5-byte sample per measurement until the next
  request, only once the motor turns at a stable speed:

      byte 0   quality[7:2] | !S | S     S = 1 on the first sample of a new 360 degree revolution
      byte 1   angle_q6[6:0] | C         C = 1 always
      byte 2   angle_q6[14:7]            angle [deg] = angle_q6 / 64, clockwise seen from above
      byte 3-4 distance_q2               distance [mm] = distance_q2 / 4; 0 = no return

* The A1 has no motor command: its USB adapter drives the motor from DTR. The SDK starts the A1's
  motor by clearing DTR (pyserial `dtr = False`) and stops it by setting DTR (it turns the motor off
  when it connects). A CP210x drives DTR active-low, so "DTR cleared" is the pin high.

Frames and layout of the scans (as the MBot's LCM driver writes `lidar_t`, reference §5.3):
ranges [m] = distance_q2 / 4000 (0 = no return); thetas [rad] counter-clockwise in the robot
frame, `mount_yaw - device angle`, wrapped to [0, 2 pi) and increasing; intensities = the 6-bit
quality; times [us] per ray (see `ray_times`); utime = when the revolution was read.

This module is pure protocol plus one reader thread; it knows nothing of sim2d.
"""

from __future__ import annotations

import errno
import logging
import math
import struct
import termios
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np
import serial

from ..messages import LidarScan
from ..robot import HalError, WallClock

log = logging.getLogger(__name__)

# --- protocol constants -------------------------------------------------------------------------
SYNC_BYTE = 0xA5           # first byte of every request and of every response descriptor
SYNC_BYTE2 = 0x5A          # second byte of a response descriptor
CMDFLAG_HAS_PAYLOAD = 0x80

CMD_STOP = 0x25
CMD_RESET = 0x40
CMD_SCAN = 0x20
CMD_FORCE_SCAN = 0x21
CMD_GET_INFO = 0x50
CMD_GET_HEALTH = 0x52

ANS_TYPE_DEVINFO = 0x04
ANS_TYPE_DEVHEALTH = 0x06
ANS_TYPE_MEASUREMENT = 0x81

SEND_MODE_SINGLE = 0
SEND_MODE_MULTIPLE = 1

DESCRIPTOR_SIZE = 7
INFO_SIZE = 20
HEALTH_SIZE = 3
SAMPLE_SIZE = 5

HEALTH_GOOD = 0
HEALTH_WARNING = 1
HEALTH_ERROR = 2
HEALTH_NAMES = {HEALTH_GOOD: "good", HEALTH_WARNING: "warning", HEALTH_ERROR: "error (protection stop)"}

#: angle_q6 units in a full turn: 360 degrees * 64. A sample at or above it is corrupt.
ANGLE_Q6_TURN = 360 * 64
#: distance_q2 units per metre: 4 per millimetre.
DISTANCE_Q2_PER_M = 4000.0

#: The vendor SDK's standard-scan sample period [us] (LEGACY_SAMPLE_DURATION), ~2.1 kHz. Only used
#: to spread the samples of one read over time; the revolution's own timing is measured.
A1_SAMPLE_PERIOD_US = 476.0

DEFAULT_PORT = "/dev/rplidar"
DEFAULT_BAUDRATE = 115200

#: Yaw [rad] of the laser frame in the MBot Classic URDF (reference §5.1: "yaw pi, mounted backwards").
URDF_LASER_YAW = math.pi
#: The Slamtec ROS driver (rplidar_ros / sllidar_ros publish_scan) publishes device angle a at
#: pi - a: its laser frame is turned by pi from the device's own 0 degree mark.
ROS_DRIVER_ANGLE_OFFSET = math.pi
#: Yaw [rad] of the device's 0 degree mark in the robot frame on the MBot Classic: pi + (pi - a)
#: = -a, the device's 0 points forward. The course LCM driver agrees (2 pi - a, no offset, §5.3).
MBOT_MOUNT_YAW = math.fmod(URDF_LASER_YAW + ROS_DRIVER_ANGLE_OFFSET, 2.0 * math.pi)

TWO_PI = 2.0 * math.pi


# --- errors -------------------------------------------------------------------------------------
class RplidarError(HalError):
    """The lidar did not answer as the protocol says, or the port failed."""


class RplidarTimeout(RplidarError):
    """No (complete) answer within the timeout."""


class RplidarHealthError(RplidarError):
    """The lidar reports health status error (protection stop): it refuses to scan."""

    def __init__(self, health: "DeviceHealth"):
        self.health = health
        super().__init__(
            f"RPLidar health is {health.status_name}, error code 0x{health.error_code:04X}: "
            f"the device refuses to scan; reset it (Rplidar.reset()) or power-cycle it")


# --- packets ------------------------------------------------------------------------------------
def encode_request(cmd: int, payload: bytes = b"") -> bytes:
    """A request packet: `A5 cmd`, plus `size payload checksum` for commands with a payload."""
    if not 0 <= cmd <= 0xFF:
        raise ValueError(f"command must be a byte, got {cmd!r}")
    if not payload:
        return bytes((SYNC_BYTE, cmd))
    if len(payload) > 255:
        raise ValueError(f"payload is {len(payload)} bytes; at most 255")
    packet = bytes((SYNC_BYTE, cmd | CMDFLAG_HAS_PAYLOAD, len(payload))) + bytes(payload)
    checksum = 0
    for b in packet:
        checksum ^= b
    return packet + bytes((checksum,))


class Descriptor(NamedTuple):
    """A response descriptor: data packet length [bytes], send mode, data type."""

    length: int
    mode: int
    data_type: int

    def encode(self) -> bytes:
        return struct.pack("<BBIB", SYNC_BYTE, SYNC_BYTE2, (self.mode << 30) | self.length, self.data_type)

    @classmethod
    def decode(cls, data: bytes) -> "Descriptor":
        if len(data) != DESCRIPTOR_SIZE or data[0] != SYNC_BYTE or data[1] != SYNC_BYTE2:
            raise RplidarError(f"not a response descriptor: {bytes(data).hex(' ')}")
        _, _, size_mode, data_type = struct.unpack("<BBIB", data)
        return cls(size_mode & 0x3FFFFFFF, size_mode >> 30, data_type)


INFO_DESCRIPTOR = Descriptor(INFO_SIZE, SEND_MODE_SINGLE, ANS_TYPE_DEVINFO)
HEALTH_DESCRIPTOR = Descriptor(HEALTH_SIZE, SEND_MODE_SINGLE, ANS_TYPE_DEVHEALTH)
SCAN_DESCRIPTOR = Descriptor(SAMPLE_SIZE, SEND_MODE_MULTIPLE, ANS_TYPE_MEASUREMENT)


@dataclass(frozen=True)
class DeviceInfo:
    """GET_INFO answer: model id, firmware (major, minor), hardware revision, 16-byte serial."""

    model: int
    firmware: tuple[int, int]
    hardware: int
    serial: bytes

    @property
    def serial_hex(self) -> str:
        """The serial number as the SDK prints it (least significant byte first)."""
        return self.serial.hex().upper()

    def encode(self) -> bytes:
        if len(self.serial) != 16:
            raise ValueError(f"serial must be 16 bytes, got {len(self.serial)}")
        major, minor = self.firmware
        return bytes((self.model, minor, major, self.hardware)) + bytes(self.serial)

    @classmethod
    def decode(cls, data: bytes) -> "DeviceInfo":
        if len(data) != INFO_SIZE:
            raise RplidarError(f"device info is {INFO_SIZE} bytes, got {len(data)}")
        return cls(data[0], (data[2], data[1]), data[3], bytes(data[4:20]))

    def __str__(self) -> str:
        return (f"RPLidar model {self.model}, firmware {self.firmware[0]}.{self.firmware[1]:02d}, "
                f"hardware {self.hardware}, S/N {self.serial_hex}")


@dataclass(frozen=True)
class DeviceHealth:
    """GET_HEALTH answer: status (HEALTH_GOOD / _WARNING / _ERROR) and the device's error code."""

    status: int
    error_code: int = 0

    @property
    def status_name(self) -> str:
        return HEALTH_NAMES.get(self.status, f"unknown status {self.status}")

    def encode(self) -> bytes:
        return struct.pack("<BH", self.status, self.error_code)

    @classmethod
    def decode(cls, data: bytes) -> "DeviceHealth":
        if len(data) != HEALTH_SIZE:
            raise RplidarError(f"device health is {HEALTH_SIZE} bytes, got {len(data)}")
        status, code = struct.unpack("<BH", data)
        return cls(status, code)


class Samples(NamedTuple):
    """Standard-scan samples as arrays of equal length: start flag S, quality (0-63),
    angle_q6 (1/64 degree, clockwise), distance_q2 (1/4 mm, 0 = no return)."""

    start: np.ndarray        # bool
    quality: np.ndarray      # uint8
    angle_q6: np.ndarray     # uint16
    distance_q2: np.ndarray  # uint16

    def __len__(self) -> int:
        return len(self.start)

    @classmethod
    def empty(cls) -> "Samples":
        return cls(np.zeros(0, bool), np.zeros(0, np.uint8), np.zeros(0, np.uint16), np.zeros(0, np.uint16))

    @classmethod
    def concat(cls, parts: list["Samples"]) -> "Samples":
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate(col) for col in zip(*parts)))


def encode_samples(start, quality, angle_q6, distance_q2) -> bytes:
    """The 5-byte standard-scan samples for these arrays (see `Samples` for units)."""
    start = np.asarray(start, bool)
    quality = np.asarray(quality, np.int64)
    angle_q6 = np.asarray(angle_q6, np.int64)
    distance_q2 = np.asarray(distance_q2, np.int64)
    if quality.size and not (0 <= quality.min() and quality.max() <= 63):
        raise ValueError("quality is 6 bits (0-63)")
    if angle_q6.size and not (0 <= angle_q6.min() and angle_q6.max() < 1 << 15):
        raise ValueError("angle_q6 is 15 bits")
    if distance_q2.size and not (0 <= distance_q2.min() and distance_q2.max() <= 0xFFFF):
        raise ValueError("distance_q2 is 16 bits")
    s = start.astype(np.int64)
    out = np.empty((len(s), SAMPLE_SIZE), np.uint8)
    out[:, 0] = (quality << 2) | ((1 - s) << 1) | s
    out[:, 1] = ((angle_q6 & 0x7F) << 1) | 1
    out[:, 2] = angle_q6 >> 7
    out[:, 3] = distance_q2 & 0xFF
    out[:, 4] = distance_q2 >> 8
    return out.tobytes()


def encode_sample(start: bool, quality: int, angle_deg: float, distance_mm: float) -> bytes:
    """One sample from physical values: angle [deg] clockwise, distance [mm] (0 = no return)."""
    q6 = int(round(angle_deg * 64.0)) % ANGLE_Q6_TURN
    return encode_samples([start], [quality], [q6], [int(round(distance_mm * 4.0))])


def _valid_at(buf: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Whether the 5 bytes at each index pass the sample checks: S != !S, C == 1, angle < 360."""
    b0 = buf[idx]
    b1 = buf[idx + 1].astype(np.uint16)
    b2 = buf[idx + 2].astype(np.uint16)
    angle = (b1 >> 1) | (b2 << 7)
    return (((b0 ^ (b0 >> 1)) & 1) == 1) & ((b1 & 1) == 1) & (angle < ANGLE_Q6_TURN)


def decode_samples(data: bytes) -> tuple[Samples, np.ndarray]:
    """Decode whole 5-byte samples (aligned, no resync): the samples and a mask of those that pass
    their check bits."""
    n = len(data) // SAMPLE_SIZE
    buf = np.frombuffer(data, np.uint8, count=n * SAMPLE_SIZE)
    return _unpack(buf, SAMPLE_SIZE * np.arange(n)), _valid_at(buf, SAMPLE_SIZE * np.arange(n))


def _unpack(buf: np.ndarray, idx: np.ndarray) -> Samples:
    b0 = buf[idx]
    b1 = buf[idx + 1].astype(np.uint16)
    b2 = buf[idx + 2].astype(np.uint16)
    dist = buf[idx + 3].astype(np.uint16) | (buf[idx + 4].astype(np.uint16) << 8)
    return Samples((b0 & 1).astype(bool), (b0 >> 2).astype(np.uint8), ((b1 >> 1) | (b2 << 7)).astype(np.uint16),
                   dist.astype(np.uint16))


# --- stream parsing -----------------------------------------------------------------------------
@dataclass
class ScanStats:
    """Counters of one scanning session: samples decoded, times sync was lost on a sample that failed
    its checks (`bad_samples`), bytes dropped while hunting for sync, revolutions published, too
    short ones dropped, scans dropped because nobody popped them."""

    samples: int = 0
    bad_samples: int = 0
    skipped_bytes: int = 0
    revolutions: int = 0
    short_revolutions: int = 0
    dropped_scans: int = 0


class SampleParser:
    """Splits a byte stream into standard-scan samples, resyncing after corrupt bytes.

    Locked on the stream, each 5-byte window must pass the checks (S != !S, C = 1, angle < 360
    degrees). The first window that fails counts as one bad sample and starts a hunt: a position
    is accepted only when `confirm` consecutive windows from it pass, since one window passes by
    chance about one time in eight.
    """

    def __init__(self, stats: ScanStats | None = None, confirm: int = 4):
        self.stats = stats if stats is not None else ScanStats()
        self.confirm = int(confirm)
        self._pending = b""
        self._locked = False

    def reset(self) -> None:
        """Forget buffered bytes (after a new SCAN request)."""
        self._pending = b""
        self._locked = False

    def feed(self, data: bytes) -> Samples:
        """The samples completed by `data` (bytes as read from the port)."""
        buf = np.frombuffer(self._pending + bytes(data), np.uint8)
        pos, taken = 0, []
        while True:
            if self._locked:
                count = (len(buf) - pos) // SAMPLE_SIZE
                idx = pos + SAMPLE_SIZE * np.arange(count)
                bad = np.flatnonzero(~_valid_at(buf, idx))
                good = int(bad[0]) if len(bad) else count
                taken.append(idx[:good])
                pos += SAMPLE_SIZE * good
                if good == count:
                    break
                self._locked = False
                self.stats.bad_samples += 1
            need = SAMPLE_SIZE * self.confirm
            if len(buf) - pos < need:
                break
            cand = np.arange(pos, len(buf) - need + 1)
            ok = np.ones(len(cand), bool)
            for j in range(self.confirm):
                ok &= _valid_at(buf, cand + SAMPLE_SIZE * j)
            hit = np.flatnonzero(ok)
            if not len(hit):
                self.stats.skipped_bytes += len(cand)
                pos = int(cand[-1]) + 1
                break
            self.stats.skipped_bytes += int(hit[0])
            pos = int(cand[hit[0]])
            self._locked = True
        self._pending = bytes(buf[pos:])
        idx = np.concatenate(taken) if taken else np.zeros(0, np.int64)
        self.stats.samples += len(idx)
        return _unpack(buf, idx.astype(np.int64))


class RevolutionAssembler:
    """Gathers samples into revolutions (start flag to start flag) and makes one `LidarScan` each.

    `add(samples, utime)` takes the samples of one read and the time they were read [us]; each
    sample's time is estimated as the read time less the samples read after it times
    `sample_period_us`, then a straight line through a revolution's estimates gives its rays' times.

    `ray_times`:
      * "sweep" (default): times rise evenly along the array, from the revolution's first sample
        time to its last, as the course LCM driver stamps them and as `hal.checks` expects. The A1
        spins clockwise, so the truth runs the other way through the CCW-sorted array.
      * "sample": each ray's own estimated time (so they fall along the CCW-sorted array).

    Samples with no return have their angle re-derived from the others (the vendor SDK does the same;
    their angle is not trusted). Rays that share a quantized angle keep one (a return before none).
    """

    def __init__(self, mount_yaw: float = MBOT_MOUNT_YAW, ray_times: str = "sweep",
                 sample_period_us: float = A1_SAMPLE_PERIOD_US, min_samples: int = 20,
                 stats: ScanStats | None = None):
        if ray_times not in ("sweep", "sample"):
            raise ValueError(f"ray_times must be 'sweep' or 'sample', got {ray_times!r}")
        if not math.isfinite(mount_yaw):
            raise ValueError(f"mount_yaw must be finite [rad], got {mount_yaw!r}")
        if not sample_period_us > 0:
            raise ValueError(f"sample_period_us must be > 0, got {sample_period_us!r}")
        self.mount_yaw = float(mount_yaw)
        self.ray_times = ray_times
        self.sample_period_us = float(sample_period_us)
        self.min_samples = int(min_samples)
        self.stats = stats if stats is not None else ScanStats()
        self.reset()

    def reset(self) -> None:
        """Drop the revolution in progress (after a new SCAN request)."""
        self._parts: list[Samples] = []
        self._times: list[np.ndarray] = []
        self._started = False
        self._last_time = -math.inf

    def add(self, samples: Samples, utime: int) -> list[LidarScan]:
        """The revolutions completed by these samples, read at `utime` [us]."""
        n = len(samples)
        if n == 0:
            return []
        est = utime - self.sample_period_us * np.arange(n - 1, -1, -1, dtype=np.float64)
        est = np.maximum.accumulate(np.maximum(est, self._last_time))   # never back in time
        self._last_time = float(est[-1])
        scans = []
        bounds = sorted({0, n, *np.flatnonzero(samples.start).tolist()})
        for a, b in zip(bounds[:-1], bounds[1:]):
            if samples.start[a]:                      # a new revolution begins at sample a
                if self._parts:
                    scan = self._finish(utime)
                    if scan is not None:
                        scans.append(scan)
                self._started = True
            if self._started:                         # samples before the first start: a partial turn
                self._parts.append(Samples(*(col[a:b] for col in samples)))
                self._times.append(est[a:b])
        return scans

    def _finish(self, utime: int) -> LidarScan | None:
        rev = Samples.concat(self._parts)
        est = np.concatenate(self._times)
        self._parts, self._times = [], []
        if len(rev) < self.min_samples:
            self.stats.short_revolutions += 1
            return None
        self.stats.revolutions += 1
        return self._scan(rev, est, utime)

    def _scan(self, rev: Samples, est: np.ndarray, utime: int) -> LidarScan:
        n = len(rev)
        i = np.arange(n, dtype=np.float64)
        dist = rev.distance_q2.astype(np.float64)
        valid = dist > 0
        # Device angle [rad], clockwise; the returns' unwrapped through the turn, and a straight
        # line through them (the head turns at a steady rate) for the samples without one.
        device = rev.angle_q6.astype(np.float64) * (TWO_PI / ANGLE_Q6_TURN)
        if valid.any():
            device[valid] = np.unwrap(device[valid])
            if valid.sum() >= 2 and not valid.all():
                slope, offset = np.polyfit(i[valid], device[valid], 1)
                device[~valid] = offset + slope * i[~valid]
        # Sample times: a least-squares line through the estimates smooths the reads' jitter.
        t = est
        if n >= 2 and np.ptp(est) > 0:
            slope, offset = np.polyfit(i, est - est[0], 1)
            t = est[0] + offset + slope * i
        t = np.minimum(t, float(utime))
        theta = np.mod(self.mount_yaw - device, TWO_PI)
        theta = np.where(theta >= TWO_PI, 0.0, theta).astype(np.float32)
        order = np.lexsort((~valid, theta))                      # by angle, a return first
        keep = np.ones(n, bool)
        keep[1:] = np.diff(theta[order]) > 0                     # strictly increasing, as published
        order = order[keep]
        if self.ray_times == "sweep":
            times = np.linspace(t[0], t[-1], len(order))
        else:
            times = t[order]
        return LidarScan(
            utime=int(utime),
            ranges=(dist[order] / DISTANCE_Q2_PER_M).astype(np.float32),
            thetas=theta[order],
            times=np.round(times).astype(np.int64),
            intensities=rev.quality[order].astype(np.float32),
        )


# --- the driver ---------------------------------------------------------------------------------
def _keep_modem_lines_on_close(port: serial.Serial) -> None:
    """Clear HUPCL so that closing the port leaves DTR as it is. Linux lowers DTR on the last close
    of a tty with HUPCL set (the default), and a lowered (cleared) DTR spins the A1's motor up."""
    try:
        attrs = termios.tcgetattr(port.fileno())
        attrs[2] &= ~termios.HUPCL
        termios.tcsetattr(port.fileno(), termios.TCSANOW, attrs)
    except (termios.error, OSError, ValueError, serial.SerialException) as e:
        log.debug("RPLidar: cannot clear HUPCL on %s: %s", port.port, e)


class Rplidar:
    """An RPLidar A1 on a serial port: requests, motor (DTR), and a reader thread that publishes
    one `LidarScan` per revolution.

    Nothing is opened in `__init__`; `connect()` opens the port (motor off, as the SDK does),
    `close()` stops scanning, turns the motor off and closes it (safe to call twice). Requests
    (`get_info`, `get_health`, `reset`) are refused while scanning: the device leaves scanning on
    any request, so call `stop_scan()` first.

    Parameters: `port`, `baudrate` (115200 for the A1); `clock`, a callable giving the time in
    integer microseconds (default: a `hal.WallClock` from construction), used to stamp scans;
    `mount_yaw` [rad], the yaw of the device's 0 degree mark in the robot frame (default
    `MBOT_MOUNT_YAW`, see its comment); `ray_times` ("sweep" or "sample", see
    `RevolutionAssembler`); `timeout` [s] for each answer; `max_pending` scans kept until popped
    (older ones are dropped and counted).
    """

    def __init__(self, port: str = DEFAULT_PORT, baudrate: int = DEFAULT_BAUDRATE, *,
                 clock: Callable[[], int] | None = None, mount_yaw: float = MBOT_MOUNT_YAW,
                 ray_times: str = "sweep", timeout: float = 1.0, max_pending: int = 16):
        if not timeout > 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout!r}")
        if int(max_pending) < 1:
            raise ValueError(f"max_pending must be >= 1, got {max_pending!r}")
        self.port = port
        self.baudrate = int(baudrate)
        self.clock = clock if clock is not None else WallClock().utime
        self.timeout = float(timeout)
        self.stats = ScanStats()
        self._parser = SampleParser(self.stats)
        self._assembler = RevolutionAssembler(mount_yaw, ray_times, stats=self.stats)
        self._serial: serial.Serial | None = None
        self._scans: deque[LidarScan] = deque()
        self._max_pending = int(max_pending)
        self._latest: LidarScan | None = None
        self._cond = threading.Condition()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._reader_error: BaseException | None = None
        #: False once the port turned out to have no DTR line (a pseudo-terminal): the motor
        #: cannot be switched from here.
        self.motor_control = True
        self.motor_on = False

    # --- lifecycle ---------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._serial is not None and self._serial.is_open

    @property
    def scanning(self) -> bool:
        return self._thread is not None

    def connect(self) -> None:
        """Open the port with the motor off (DTR set) and an empty input buffer."""
        if self.connected:
            return
        port = serial.Serial()
        port.port, port.baudrate, port.timeout = self.port, self.baudrate, 0.05
        port.dtr = True                                   # applied on open: A1 motor off
        try:
            port.open()
        except (serial.SerialException, OSError) as e:
            raise RplidarError(f"cannot open the RPLidar port {self.port!r}: {e} "
                               f"(is it plugged in, and does the /dev/rplidar udev link exist?)") from e
        self._serial = port
        self.motor_on = False
        port.reset_input_buffer()

    def close(self) -> None:
        """Stop scanning, turn the motor off and close the port. Idempotent."""
        if self._serial is None:
            return
        try:
            if self.scanning:
                self.stop_scan()
            self.set_motor(False)
        except (RplidarError, serial.SerialException, OSError) as e:
            log.warning("RPLidar on %s: error while closing: %s", self.port, e)
        finally:
            self._stop_reader()
            try:
                _keep_modem_lines_on_close(self._serial)
                self._serial.close()
            finally:
                self._serial = None

    def __enter__(self) -> "Rplidar":
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- requests ----------------------------------------------------------------------------
    def get_info(self) -> DeviceInfo:
        """Model, firmware, hardware and serial number (GET_INFO)."""
        self._send(CMD_GET_INFO)
        return DeviceInfo.decode(self._answer(INFO_DESCRIPTOR, "GET_INFO"))

    def get_health(self) -> DeviceHealth:
        """The device health (GET_HEALTH). Raises `RplidarHealthError` on status error; logs a warning
        on status warning (the device still works)."""
        self._send(CMD_GET_HEALTH)
        health = DeviceHealth.decode(self._answer(HEALTH_DESCRIPTOR, "GET_HEALTH"))
        if health.status == HEALTH_ERROR:
            raise RplidarHealthError(health)
        if health.status != HEALTH_GOOD:
            log.warning("RPLidar on %s: health %s, error code 0x%04X", self.port, health.status_name,
                        health.error_code)
        return health

    def reset(self) -> None:
        """Reboot the device core (RESET) and skip its boot text."""
        self._send(CMD_RESET)
        time.sleep(0.002)                              # the protocol's minimum after RESET
        self._drain(quiet=0.1, after="RESET")

    def set_motor(self, on: bool) -> None:
        """Spin the A1's motor up or down through DTR (cleared = on). On a port without modem lines
        (a pseudo-terminal) this only records the wish, once with a log line."""
        self._require_port()
        if self.motor_control:
            try:
                self._serial.dtr = not on  # type: ignore[union-attr]  # _require_port() above
            except (OSError, serial.SerialException) as e:
                if getattr(e, "errno", None) not in (errno.ENOTTY, errno.EINVAL):
                    raise RplidarError(f"cannot set DTR on {self.port!r}: {e}") from e
                self.motor_control = False
                log.info("RPLidar on %s: the port has no DTR line (%s); motor control is off", self.port, e)
        self.motor_on = bool(on)

    def start_scan(self, check_health: bool = True) -> None:
        """Motor on, SCAN, and start reading revolutions in a thread.

        With `check_health`, asks GET_HEALTH first and raises `RplidarHealthError` on an error."""
        if self.scanning:
            return
        if check_health:
            self.get_health()
        self.set_motor(True)
        self._send(CMD_SCAN)
        desc = self._descriptor("SCAN (a lidar in protection stop ignores it)")
        if desc != SCAN_DESCRIPTOR:
            raise RplidarError(f"SCAN answered with {desc}, expected {SCAN_DESCRIPTOR}")
        self._parser.reset()
        self._assembler.reset()
        self._reader_error = None
        self._stop.clear()
        self._thread = threading.Thread(target=self._read_loop, name=f"rplidar-{self.port}", daemon=True)
        self._thread.start()

    def stop_scan(self) -> None:
        """STOP, and wait until the samples in flight have arrived and been dropped."""
        if not self.scanning:
            return
        self._stop_reader()
        self._send(CMD_STOP, allow_while_scanning=True)
        time.sleep(0.002)                              # the protocol's minimum after STOP
        self._drain(quiet=0.03, after="STOP")

    # --- scans -------------------------------------------------------------------------------
    def latest(self) -> LidarScan | None:
        """The last completed revolution (None before the first); raises what stopped the reader."""
        self._raise_reader_error()
        return self._latest

    def pop_scans(self) -> list[LidarScan]:
        """The revolutions completed since the last call, oldest first."""
        self._raise_reader_error()
        with self._cond:
            scans = list(self._scans)
            self._scans.clear()
        return scans

    def wait_for_scans(self, count: int = 1, timeout: float = 2.0) -> list[LidarScan]:
        """Block until `count` revolutions are pending (or `timeout` [s] passed), then pop them all."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while len(self._scans) < count and self._reader_error is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(left)
        return self.pop_scans()

    # --- internals ---------------------------------------------------------------------------
    def _require_port(self) -> serial.Serial:
        if self._serial is None:
            raise RplidarError(f"RPLidar on {self.port!r} is not connected: call connect() first")
        return self._serial

    def _send(self, cmd: int, payload: bytes = b"", allow_while_scanning: bool = False) -> None:
        port = self._require_port()
        if self.scanning and not allow_while_scanning:
            raise RplidarError(f"request 0x{cmd:02X} while scanning: the lidar would leave scanning; "
                               f"call stop_scan() first")
        try:
            port.write(encode_request(cmd, payload))
            port.flush()
        except (serial.SerialException, OSError) as e:
            raise RplidarError(f"cannot write to the RPLidar port {self.port!r}: {e}") from e

    def _read(self, n: int, deadline: float, what: str) -> bytes:
        # I/O deadlines use the monotonic clock, never the injected one: a fake clock must not hang a read.
        port, data = self._require_port(), b""
        while len(data) < n:
            if time.monotonic() > deadline:
                raise RplidarTimeout(f"RPLidar on {self.port!r}: no complete answer to {what} within "
                                     f"{self.timeout} s ({len(data)} of {n} bytes)")
            data += port.read(n - len(data))
        return data

    def _descriptor(self, what: str) -> Descriptor:
        """The next response descriptor, skipping anything before its `A5 5A` (boot text, old samples)."""
        deadline = time.monotonic() + self.timeout
        prev = None
        while True:
            b = self._read(1, deadline, what)[0]
            if prev == SYNC_BYTE and b == SYNC_BYTE2:
                return Descriptor.decode(bytes((SYNC_BYTE, SYNC_BYTE2)) + self._read(5, deadline, what))
            prev = b

    def _answer(self, expected: Descriptor, what: str) -> bytes:
        desc = self._descriptor(what)
        if desc.data_type != expected.data_type or desc.length < expected.length:
            raise RplidarError(f"{what} answered with {desc}, expected {expected}")
        data = self._read(desc.length, time.monotonic() + self.timeout, what)
        return data[:expected.length]

    def _drain(self, quiet: float, after: str) -> None:
        """Read and drop input until none arrived for `quiet` [s]; raise if it still flows after `timeout`."""
        port = self._require_port()
        deadline = time.monotonic() + self.timeout
        last = time.monotonic()
        while time.monotonic() - last < quiet:
            if time.monotonic() > deadline:
                raise RplidarError(f"RPLidar on {self.port!r} still sends data {self.timeout} s after {after}")
            if port.read(max(port.in_waiting, 1)):
                last = time.monotonic()
        port.reset_input_buffer()

    def _read_loop(self) -> None:
        port: serial.Serial = self._serial      # open: the reader starts after it
        try:
            while not self._stop.is_set():
                data = port.read(1)
                if not data:
                    continue
                data += port.read(port.in_waiting)
                utime = int(self.clock())
                scans = self._assembler.add(self._parser.feed(data), utime)
                if scans:
                    with self._cond:
                        for scan in scans:
                            if len(self._scans) >= self._max_pending:
                                self._scans.popleft()
                                self.stats.dropped_scans += 1
                            self._scans.append(scan)
                        self._latest = scans[-1]
                        self._cond.notify_all()
        except Exception as e:       # handed to the caller by latest()/pop_scans()
            with self._cond:
                self._reader_error = e
                self._cond.notify_all()

    def _stop_reader(self) -> None:
        thread, self._thread = self._thread, None
        if thread is not None:
            self._stop.set()
            thread.join(timeout=2.0)

    def _raise_reader_error(self) -> None:
        e = self._reader_error
        if e is not None:
            raise RplidarError(f"RPLidar reader on {self.port!r} stopped: {e}") from e


__all__ = [
    "A1_SAMPLE_PERIOD_US", "ANGLE_Q6_TURN", "CMD_FORCE_SCAN", "CMD_GET_HEALTH", "CMD_GET_INFO", "CMD_RESET",
    "CMD_SCAN", "CMD_STOP", "DEFAULT_BAUDRATE", "DEFAULT_PORT", "DISTANCE_Q2_PER_M", "Descriptor",
    "DeviceHealth", "DeviceInfo", "HEALTH_DESCRIPTOR", "HEALTH_ERROR", "HEALTH_GOOD", "HEALTH_WARNING",
    "INFO_DESCRIPTOR", "MBOT_MOUNT_YAW", "RevolutionAssembler", "Rplidar", "RplidarError",
    "RplidarHealthError", "RplidarTimeout", "SAMPLE_SIZE", "SCAN_DESCRIPTOR", "SYNC_BYTE", "SYNC_BYTE2",
    "SampleParser", "Samples", "ScanStats", "decode_samples", "encode_request", "encode_sample",
    "encode_samples",
]

"""An RPLidar A1 on a pseudo-terminal: the device's bytes, from a scene you give it.

    with RplidarEmulator(revolution) as emu:          # revolution() -> (ranges_m, thetas_rad_ccw)
        lidar = Rplidar(emu.port)                     # hal.mbot.rplidar, as on the robot
        ...

It answers GET_INFO, GET_HEALTH (good, warning or error, settable with `set_health`), SCAN and
FORCE_SCAN (5-byte samples paced in wall time at `sample_rate`, or each revolution as soon as the
source completed it with `pacing="measured"`; the start flag on the first sample of each revolution), STOP and RESET (which prints a boot text, as the device does). Any
request ends a scan, as on the device; a device in protection stop (health error) ignores SCAN.
Other requests (EXPRESS_SCAN, GET_SAMPLERATE, motor PWM, ...) are recorded in `requests` and
not answered.

The scene: `revolution()` returns one full revolution in the robot frame, ranges [m] (0 = no
return) and thetas [rad] counter-clockwise. Each ray becomes one sample, in the device's order:
device angle = mount_yaw - theta, clockwise from the device's 0 mark, quantized to 1/64 degree,
and distance to 1/4 mm. So the rays per revolution set the spin rate: at 2000 samples/s, 286
rays give 7 Hz, and sim2d's ~294 rays its own 6.8 Hz. `simulator_source` (a simulator this
thread may pop) and `queue_source` (a queue of its scans, such as the Pico emulator's) build such
a source from a `sim2d.Simulator`; `ScanRelay` is the source anything can push revolutions to.

The motor: a pseudo-terminal has no modem lines (TIOCMGET / TIOCMSET fail with ENOTTY on both
ends on Linux, and the driver's DTR write fails the same way), so the emulator cannot see the
driver switch the motor. `motor_on` stands in for it (default True, spinning): with it False a
SCAN is acknowledged but no samples flow, as on the device, which sends samples only once its
motor turns at a stable speed; FORCE_SCAN streams regardless.
"""

from __future__ import annotations

import errno
import logging
import math
import os
import queue
import select
import threading
import tty
from typing import TYPE_CHECKING, Callable, Iterable

import numpy as np

from ..mbot.rplidar import (
    ANGLE_Q6_TURN, CMD_FORCE_SCAN, CMD_GET_HEALTH, CMD_GET_INFO, CMD_RESET, CMD_SCAN, CMD_STOP,
    CMDFLAG_HAS_PAYLOAD, DISTANCE_Q2_PER_M, HEALTH_DESCRIPTOR, HEALTH_ERROR, HEALTH_GOOD, INFO_DESCRIPTOR,
    MBOT_MOUNT_YAW, SAMPLE_SIZE, SCAN_DESCRIPTOR, SYNC_BYTE, DeviceHealth, DeviceInfo, encode_samples,
)
from ..robot import WallClock

if TYPE_CHECKING:
    from botlab.sim2d import Simulator

log = logging.getLogger(__name__)

#: What an A1M8 reports (model 24, firmware 1.29, hardware 7, as printed by A1 owners' tools); the
#: serial number is made up.
A1_INFO = DeviceInfo(model=24, firmware=(1, 29), hardware=7, serial=bytes(range(0x10, 0x20)))

#: One revolution in the robot frame: (ranges [m], 0 = no return; thetas [rad], CCW).
Revolution = Callable[[], "tuple[np.ndarray, np.ndarray]"]

#: Quality the emulated device gives a return (of 0-63; sim2d's model uses the same).
DEFAULT_QUALITY = 47

#: Longest burst [s of samples] sent at once after the thread was held up; older samples are lost.
_MAX_BURST = 0.25
#: Revolutions a ScanRelay keeps for `take_new` (a reader held up loses older ones, as a device's
#: host would).
NEW_KEPT = 4


def encode_revolution(ranges, thetas, mount_yaw: float = MBOT_MOUNT_YAW, quality: int = DEFAULT_QUALITY) -> bytes:
    """One revolution given in the robot frame (ranges [m], thetas [rad] CCW) as the device sends
    it: samples sorted by device angle (clockwise from its 0 mark, `mount_yaw - theta`), the start
    flag on the first; distances beyond the 16-bit field (16.38 m) or not finite become no return."""
    r = np.asarray(ranges, np.float64)
    th = np.asarray(thetas, np.float64)
    if r.ndim != 1 or r.shape != th.shape or len(r) < 2:
        raise ValueError(f"a revolution needs equal 1-D ranges and thetas (>= 2 rays), got {r.shape}, {th.shape}")
    q6 = np.round(np.degrees(np.mod(mount_yaw - th, 2.0 * math.pi)) * 64.0).astype(np.int64) % ANGLE_Q6_TURN
    q2 = np.round(np.where(np.isfinite(r) & (r > 0), r, 0.0) * DISTANCE_Q2_PER_M).astype(np.int64)
    q2 = np.where(q2 <= 0xFFFF, q2, 0)
    order = np.argsort(q6, kind="stable")
    start = np.zeros(len(r), bool)
    start[0] = True
    return encode_samples(start, np.where(q2 > 0, quality, 0)[order], q6[order], q2[order])


class RplidarEmulator:
    """An emulated RPLidar A1 behind a pseudo-terminal (see the module docstring).

    Parameters: `revolution`, the scene source; `info`, the GET_INFO answer; `health`, the
    GET_HEALTH answer; `sample_rate` [samples/s]; `mount_yaw` [rad] of the device's 0 mark in the
    robot frame (use the driver's); `quality` of a return (0-63); `time_fn`, seconds (default a
    `hal.WallClock`), which paces the samples; `tick` [s], how often the thread wakes up.

    `pacing`: "wall" (default) streams the source's latest revolution sample by sample at
    `sample_rate`, as a device sends them; "measured" sends each new revolution of a `ScanRelay`
    whole as soon as the source completes it (`ScanRelay.take_new`). A simulator completes a
    revolution only at its end, so with "wall" its rays reach the host one to two revolutions
    after they were measured (the host stamps them as they arrive: 0.15-0.3 s late at 6.8 Hz,
    15-20 cm at 0.7 m/s for a SLAM); with "measured" they arrive together right after the last
    one was measured, and the driver, which dates each read's samples back from the read at the
    sample period, stamps them within a few milliseconds of their true times, as a device's.

    `start()` opens the pty and the thread, `port` is the path to open, `close()` ends both
    (idempotent) and re-raises an error the scene source raised in the thread.
    """

    def __init__(self, revolution: Revolution, *, info: DeviceInfo = A1_INFO,
                 health: DeviceHealth = DeviceHealth(HEALTH_GOOD), sample_rate: float = 2000.0,
                 mount_yaw: float = MBOT_MOUNT_YAW, quality: int = DEFAULT_QUALITY,
                 time_fn: Callable[[], float] | None = None, tick: float = 0.004, pacing: str = "wall"):
        if not sample_rate > 0:
            raise ValueError(f"sample_rate must be > 0 samples/s, got {sample_rate!r}")
        if pacing not in ("wall", "measured"):
            raise ValueError(f"pacing must be 'wall' or 'measured', got {pacing!r}")
        if pacing == "measured" and not hasattr(revolution, "take_new"):
            raise ValueError("pacing='measured' needs a source that tells new revolutions (a ScanRelay)")
        self.pacing = pacing
        if not 0 <= int(quality) <= 63:
            raise ValueError(f"quality is 6 bits (0-63), got {quality!r}")
        self.revolution = revolution
        self.info = info
        self.health = health
        self.sample_rate = float(sample_rate)
        self.mount_yaw = float(mount_yaw)
        self.quality = int(quality)
        self.time_fn = time_fn if time_fn is not None else WallClock().now
        self.tick = float(tick)
        #: Every request's command byte, in order of arrival.
        self.requests: list[int] = []
        self.samples_sent = 0
        self.revolutions_sent = 0
        self.bytes_dropped = 0          # written while nobody read and the pty buffer was full
        self.error: BaseException | None = None
        self._motor_on = True
        self._scanning = False
        self._force = False
        self._rev = b""
        self._rev_pos = 0
        self._t_stream: float | None = None
        self._sent_since = 0
        self._inject = bytearray()
        self._rx = b""
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._master = self._slave = -1
        self.port = ""

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self) -> "RplidarEmulator":
        """Open the pseudo-terminal (slave raw) and start answering."""
        if self._thread is not None:
            return self
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)       # a full pty drops bytes, as a UART nobody reads
        self.port = os.ttyname(self._slave)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="rplidar-emulator", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the thread and close the pty. Idempotent; re-raises the scene source's error."""
        self._stop_thread()
        for fd in (self._master, self._slave):
            if fd >= 0:
                os.close(fd)
        self._master = self._slave = -1
        if self.error is not None:
            error, self.error = self.error, None
            raise RuntimeError(f"the RPLidar emulator's scene source failed: {error}") from error

    def unplug(self) -> None:
        """Pull the USB cable: stop answering and hang up the pty, so the driver's reads fail."""
        self._stop_thread()
        if self._master >= 0:
            os.close(self._master)
            self._master = -1

    def _stop_thread(self) -> None:
        thread, self._thread = self._thread, None
        if thread is not None:
            self._stop.set()
            thread.join(timeout=2.0)

    def __enter__(self) -> "RplidarEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # --- what a test may change --------------------------------------------------------------
    def set_health(self, status: int, error_code: int = 0) -> None:
        """What GET_HEALTH answers from now on (HEALTH_GOOD / _WARNING / _ERROR and a code)."""
        with self._lock:
            self.health = DeviceHealth(int(status), int(error_code))

    @property
    def motor_on(self) -> bool:
        """Whether the motor turns (the stand-in for the DTR line a pty does not carry)."""
        return self._motor_on

    @motor_on.setter
    def motor_on(self, on: bool) -> None:
        with self._lock:
            self._motor_on = bool(on)

    @property
    def scanning(self) -> bool:
        """Whether a SCAN is in progress (samples flow when the motor turns too)."""
        return self._scanning

    def inject(self, data: bytes) -> None:
        """Send these raw bytes after the next sample of the stream (or now, when not streaming),
        for example corrupt samples."""
        with self._lock:
            self._inject += bytes(data)

    # --- the thread --------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                ready, _, _ = select.select([self._master], [], [], self.tick)
                if ready:
                    try:
                        data = os.read(self._master, 4096)
                    except BlockingIOError:
                        data = b""
                    except OSError as e:           # EIO: no one holds the slave open right now
                        if e.errno != errno.EIO:
                            raise
                        data = b""
                    if data:
                        self._on_bytes(data)
                self._stream()
        except Exception as e:
            log.exception("RPLidar emulator stopped")
            self.error = e

    def _on_bytes(self, data: bytes) -> None:
        rx = self._rx + data
        while True:
            i = rx.find(bytes((SYNC_BYTE,)))
            if i < 0:
                rx = b""
                break
            rx = rx[i:]
            if len(rx) < 2:
                break
            cmd = rx[1]
            if cmd & CMDFLAG_HAS_PAYLOAD:
                if len(rx) < 3 or len(rx) < 4 + rx[2]:
                    break
                size = rx[2]
                packet, rx = rx[:4 + size], rx[4 + size:]
                checksum = 0
                for b in packet[:-1]:
                    checksum ^= b
                if checksum != packet[-1]:
                    continue                           # the device drops a request with a bad checksum
            else:
                rx = rx[2:]
            self._handle(cmd)
        self._rx = rx

    def _handle(self, cmd: int) -> None:
        with self._lock:
            self.requests.append(cmd)
            self._scanning = False                     # any request ends a scan
            health = self.health
        if cmd == CMD_GET_INFO:
            self._write(INFO_DESCRIPTOR.encode() + self.info.encode())
        elif cmd == CMD_GET_HEALTH:
            self._write(HEALTH_DESCRIPTOR.encode() + health.encode())
        elif cmd in (CMD_SCAN, CMD_FORCE_SCAN):
            if health.status == HEALTH_ERROR:
                return                                 # protection stop: SCAN is ignored
            self._write(SCAN_DESCRIPTOR.encode())
            with self._lock:
                self._scanning, self._force = True, cmd == CMD_FORCE_SCAN
                self._rev, self._rev_pos, self._t_stream = b"", 0, None
        elif cmd == CMD_STOP:
            pass                                       # the scan already ended above
        elif cmd == CMD_RESET:
            major, minor = self.info.firmware
            self._write(f"RP LIDAR System.\r\nFirmware Ver {major}.{minor:02d}, HW Ver {self.info.hardware}\r\n"
                        .encode("ascii"))
        # Anything else (EXPRESS_SCAN, GET_SAMPLERATE, motor PWM, ...) is not emulated.

    def _stream(self) -> None:
        with self._lock:
            flowing = self._scanning and (self._motor_on or self._force)
            inject = b""
            if not flowing:
                inject, self._inject = bytes(self._inject), bytearray()
        if not flowing:
            if inject:
                self._write(inject)
            self._t_stream = None
            if self.pacing == "measured":
                self.revolution.take_new()  # type: ignore[attr-defined]  # a ScanRelay (__init__ checks); not scanning: these revolutions are never sent
            return
        if self.pacing == "measured":
            out = bytearray()
            for ranges, thetas in self.revolution.take_new():  # type: ignore[attr-defined]  # a ScanRelay: __init__ checks it for pacing=measured
                rev = encode_revolution(ranges, thetas, self.mount_yaw, self.quality)
                out += rev
                self.revolutions_sent += 1
                self.samples_sent += len(rev) // SAMPLE_SIZE
            with self._lock:
                out += self._inject
                self._inject = bytearray()
            if out:
                self._write(bytes(out))
            return
        now = self.time_fn()
        if self._t_stream is None:
            self._t_stream, self._sent_since = now, 0
        due = int((now - self._t_stream) * self.sample_rate) - self._sent_since
        cap = max(int(_MAX_BURST * self.sample_rate), 1)
        if due > cap:                                  # held up: skip the backlog, as a device would
            self._sent_since += due - cap
            due = cap
        out = bytearray()
        while due > 0:
            if self._rev_pos >= len(self._rev):
                self._rev, self._rev_pos = self._next_revolution(), 0
            take = min(due, (len(self._rev) - self._rev_pos) // SAMPLE_SIZE)
            out += self._rev[self._rev_pos:self._rev_pos + take * SAMPLE_SIZE]
            self._rev_pos += take * SAMPLE_SIZE
            self._sent_since += take
            self.samples_sent += take
            due -= take
        if out:
            with self._lock:
                out += self._inject
                self._inject = bytearray()
            self._write(bytes(out))

    def _next_revolution(self) -> bytes:
        ranges, thetas = self.revolution()
        self.revolutions_sent += 1
        return encode_revolution(ranges, thetas, self.mount_yaw, self.quality)

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self._master, view)
            except BlockingIOError:
                self.bytes_dropped += len(view)
                return
            view = view[n:]


# --- sources --------------------------------------------------------------------------------------
class ScanRelay:
    """A revolution source fed from elsewhere: `push(ranges, thetas)` or `push_scan(scan)` (for
    example from the thread that steps a simulator), or pulled from `pull()` (an iterable of scans,
    such as `sim.pop_scans`) each time it is asked. Calling it gives the latest revolution, again
    and again until a newer one comes (the head keeps turning over a world that did not change),
    and before the first one `rays` rays with no return. Thread-safe."""

    def __init__(self, rays: int = 294, pull: Callable[[], Iterable] | None = None):
        if int(rays) < 2:
            raise ValueError(f"rays must be >= 2, got {rays!r}")
        thetas = np.arange(int(rays)) * (2.0 * math.pi / int(rays))
        self._latest = (np.zeros(int(rays)), thetas)
        self._new: list = []                 # revolutions pushed since the last take_new()
        self._pull = pull
        self._lock = threading.Lock()
        self.pushed = 0

    def push(self, ranges, thetas) -> None:
        """A new revolution: ranges [m] (0 = no return), thetas [rad] CCW in the robot frame."""
        r = np.array(ranges, np.float64)
        th = np.array(thetas, np.float64)
        if r.ndim != 1 or r.shape != th.shape or len(r) < 2:
            raise ValueError(f"a revolution needs equal 1-D ranges and thetas (>= 2 rays), got {r.shape}, {th.shape}")
        with self._lock:
            self._latest = (r, th)
            self._new.append(self._latest)
            del self._new[:-NEW_KEPT]
            self.pushed += 1

    def push_scan(self, scan) -> None:
        """A scan with `ranges` and `thetas` (a `sim2d.lidar.RawScan` or a `hal.messages.LidarScan`)."""
        self.push(scan.ranges, scan.thetas)

    def __call__(self) -> tuple[np.ndarray, np.ndarray]:
        if self._pull is not None:
            for scan in self._pull():
                self.push_scan(scan)
        with self._lock:
            return self._latest

    def take_new(self) -> list:
        """The revolutions pushed (or pulled now) since the last call, oldest first, as
        (ranges, thetas); at most the last NEW_KEPT of them."""
        if self._pull is not None:
            for scan in self._pull():
                self.push_scan(scan)
        with self._lock:
            out, self._new = self._new, []
        return out


def simulator_source(sim: "Simulator", rays: int = 294) -> ScanRelay:
    """A revolution source that, each time it is asked, takes the revolutions `sim` completed
    (`sim.pop_scans()`) and gives the latest.

    Only for a simulator that nothing else pops and whose stepping cannot race with the emulator's
    thread. When another thread steps it (the Pico emulator), use `queue_source` on its scan queue
    (`PicoEmulator.subscribe_scans()`), or a plain `ScanRelay()` that the stepping thread pushes to.
    The simulator's thetas are in the robot frame already (its lidar mount included), so give the
    emulator and the driver the same `mount_yaw`.
    """
    return ScanRelay(rays, pull=sim.pop_scans)


def queue_source(scans: "queue.Queue", rays: int = 294) -> ScanRelay:
    """A revolution source that drains a queue of scans (objects with `ranges` and `thetas`) each
    time it is asked and gives the latest: for example `PicoEmulator.subscribe_scans()`, whose
    simulator steps in another thread."""

    def drain() -> list:
        got = []
        while True:
            try:
                got.append(scans.get_nowait())
            except queue.Empty:
                return got

    return ScanRelay(rays, pull=drain)


__all__ = ["A1_INFO", "DEFAULT_QUALITY", "Revolution", "RplidarEmulator", "ScanRelay", "encode_revolution",
           "queue_source", "simulator_source"]

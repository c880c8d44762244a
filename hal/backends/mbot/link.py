"""The link to the Pico: its binary protocol over the opened port, kept alive by two threads.

* the reader never stops draining the port and decodes with the resynchronizing
  `StreamDecoder` (`hal.mbot.protocol`); the first telemetry tick (a garbage `delta_time` after
  the first sync) and anything before it is dropped; the rest becomes `hal.messages` values;
* a zero command goes out first, then the timesync thread starts at once and sends
  MBOT_TIMESYNC (host epoch microseconds) at `timesync_rate` >= 2 Hz: only timesync feeds the
  firmware's 1 s watchdog;
* every packet is one `write()`, only the ids a host may send (`encode_for_pico`);
* the host's watchdog: `check(now)` names why the link is lost (the port failed, or no
  telemetry for `telemetry_timeout`), or None.

`HostTime` is the time base the link syncs the firmware to; lidar scans and camera frames are
stamped with it too, so every message of a run shares one clock.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections import Counter, deque
from typing import Any

import serial

from ...mbot import topics
from ...mbot.protocol import StreamDecoder, encode_for_pico
from ...messages import Encoders, Imu, MotorPwm, MotorVelocity, Pose2D, Twist2D, wrap_angle
from ...robot import HalError, WallClock
from .wire_log import COMMAND_CHANNELS, WireLog

log = logging.getLogger(__package__)


class HostTime:
    """The host's clocks from the moment it is made: `clock` (wall seconds since then, a
    `WallClock`) and `utime_now()`, host epoch microseconds advancing with the monotonic clock
    (no NTP jumps mid-run)."""

    def __init__(self):
        self.clock = WallClock()
        self._mono0 = time.monotonic()
        self._epoch0_us = int(time.time() * 1e6)

    def utime_now(self) -> int:
        return self._epoch0_us + int((time.monotonic() - self._mono0) * 1e6)

    def epoch_of(self, mono: float) -> int:
        """Host epoch microseconds of monotonic time `mono` [s]."""
        return self._epoch0_us + int((mono - self._mono0) * 1e6)


class PicoLink:
    """The Pico's protocol link. Built without a port; `attach(serial, port)` takes the opened
    port (and restarts the host's clocks), `start()` starts the threads, `handshake()` waits for
    telemetry; `halt()` then `close()` end it. Telemetry state is guarded by one condition
    variable (the reader thread writes it)."""

    def __init__(self, timesync_rate: float, telemetry_timeout: float, wire_log: WireLog):
        self.timesync_rate = timesync_rate
        self.telemetry_timeout = telemetry_timeout
        self.port: str | None = None
        self.time = HostTime()
        self._wire_log = wire_log
        self._serial: serial.Serial | None = None
        self._decoder = StreamDecoder()
        # threads
        self._write_lock = threading.Lock()
        self._cond = threading.Condition()          # guards the telemetry state below
        self._reader: threading.Thread | None = None
        self._reader_stop = threading.Event()
        self._timesync: threading.Thread | None = None
        self._timesync_stop = threading.Event()
        self._timesync_enabled = True
        # telemetry state (reader thread), under _cond
        self._latest: dict[str, Any] = {}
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

    # --- lifecycle ----------------------------------------------------------------------------
    @property
    def attached(self) -> bool:
        return self._serial is not None

    def attach(self, ser: serial.Serial, port: str) -> None:
        """Take the opened port; the host's clocks start again from here."""
        self._serial, self.port = ser, port
        self.time = HostTime()

    def start(self) -> None:
        """Start the reader, send a zero command, start timesync."""
        self._reader_stop.clear()
        self._reader = threading.Thread(target=self._read_loop, name=f"mbot-reader-{self.port}", daemon=True)
        self._reader.start()
        # A zero command before timesync resumes: the Pico may hold a latched command (§4.2).
        self.send(topics.BodyVelocityCommand(self.time.utime_now()))
        self._timesync_stop.clear()
        self._timesync = threading.Thread(target=self._timesync_loop, name="mbot-timesync", daemon=True)
        self._timesync.start()

    def handshake(self, connect_timeout: float, reset_to: tuple[float, float, float] | None) -> None:
        """Wait for valid telemetry, drop the first tick, and reset the odometry to `reset_to`
        (None: leave it); a HalError saying what arrived when the port does not answer as an MBot."""
        deadline = time.monotonic() + connect_timeout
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
                f"{self.port} is not answering as an MBot: no valid frame within {connect_timeout:g} s after "
                f"timesync; {what}. Check that it is the Pico's protocol port (USB 2e8a:000b interface 2, "
                f"/dev/mbot_lcm), that the MBot firmware is flashed and calibrated, and that no other program "
                f"(mbot-lcm-serial.service) reads the port")
        with self._cond:      # the first tick dropped, and two kept: the tick rate is known from here on
            self._cond.wait_for(lambda: (not self._discarding and len(self._tick_utimes) >= 2)
                                or self._link_error is not None, connect_timeout)
            discarding, error = self._discarding or len(self._tick_utimes) < 2, self._link_error
        if error is not None:
            raise HalError(f"the MBot port {self.port}: {error}")
        if discarding:
            raise HalError(f"the MBot on {self.port} sent {frames} frames but no complete telemetry tick within "
                           f"{connect_timeout:g} s")
        if reset_to is not None:
            x, y, th = reset_to
            self.send(topics.OdometryReset(self.time.utime_now(), x, y, th))
            sent_at = time.monotonic()

            def reset_seen() -> bool:
                o = self._latest.get("odometry_msg")
                return (o is not None and o[1] > sent_at and abs(o[0].x - x) < 2e-3 and abs(o[0].y - y) < 2e-3
                        and abs(math.remainder(o[0].theta - th, 2 * math.pi)) < 2e-3) or self._link_error is not None

            with self._cond:
                ok = self._cond.wait_for(reset_seen, max(0.3, 8 * self._nominal_tick()))
            if not ok:
                log.warning("mbot: the odometry did not read %s within a few ticks of MBOT_ODOMETRY_RESET", reset_to)

    def _nominal_tick(self) -> float:
        rate = self.telemetry_rate()
        return 1.0 / rate if rate else 0.04

    def halt(self) -> None:
        """A zero command (when the port is open), then timesync stops: the firmware's watchdog
        holds the motors from here."""
        if self._serial is not None:
            self.send(topics.BodyVelocityCommand(self.time.utime_now()))         # stop first
        self._timesync_stop.set()
        if self._timesync is not None and self._timesync is not threading.current_thread():
            self._timesync.join(timeout=2.0)
        self._timesync = None

    def close(self) -> None:
        """Stop the reader and close the port (after `halt()`; safe twice)."""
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

    # --- the wire -------------------------------------------------------------------------------
    def send(self, msg: topics.Message) -> bool:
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
                self.fail(f"writing to {self.port} failed: {e}")
                return False
            now = self.time.clock.now()
            self._sent[type(msg).__name__] += 1
            if isinstance(msg, topics.Timesync):
                self.last_timesync = now
            else:
                self.last_command = (now, msg)
        self._wire_log.record(COMMAND_CHANNELS[type(msg)], msg, self.time.utime_now())
        return True

    def fail(self, why: str) -> None:
        """Mark the link lost (the first reason is kept) and wake whoever waits on telemetry."""
        with self._cond:
            if self._link_error is None:
                self._link_error = why
            self._cond.notify_all()

    def _read_loop(self) -> None:
        ser: serial.Serial = self._serial   # open: the reader starts after it
        while not self._reader_stop.is_set():
            try:
                waiting = ser.in_waiting
                data = ser.read(waiting or 1)
                if data and not waiting:
                    data += ser.read(ser.in_waiting)
            except (serial.SerialException, OSError, TypeError, AttributeError) as e:
                if not self._reader_stop.is_set():
                    self.fail(f"reading {self.port} failed: {e} (the Pico was unplugged or reset?)")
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
            if messages and self._wire_log.recording:
                self._wire_log.record_telemetry(messages, self.time.epoch_of(arrived))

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
                latest["encoders"] = Encoders(m.utime, tuple(m.ticks), tuple(m.delta_ticks), m.delta_time)  # type: ignore[arg-type]  # 3 wheels
                self._tick_utimes.append(m.utime)
                self._tick_arrivals.append(arrived)
            elif isinstance(m, topics.Odometry):
                pose = Pose2D(m.utime, m.x, m.y, wrap_angle(m.theta))
                latest["odometry"] = pose
                latest["odometry_msg"] = (pose, arrived)
            elif isinstance(m, topics.Imu):
                # the decoder's fixed-length arrays: 3 axes, 4 quaternion components
                latest["imu"] = Imu(m.utime, tuple(m.gyro), tuple(m.accel), tuple(m.mag), tuple(m.angles_rpy),  # type: ignore[arg-type]
                                    tuple(m.angles_quat), m.temp)  # type: ignore[arg-type]
            elif isinstance(m, topics.BodyVelocity):
                if math.isfinite(m.vx) and math.isfinite(m.wz):
                    latest["velocity"] = Twist2D(m.utime, m.vx, m.vy, m.wz)
                else:
                    self._nonfinite += 1
            elif isinstance(m, topics.MotorVelocity):
                if all(math.isfinite(v) for v in m.velocity):
                    latest["motor_velocity"] = MotorVelocity(m.utime, tuple(m.velocity))  # type: ignore[arg-type]  # 3 motors
                else:
                    self._nonfinite += 1
            elif isinstance(m, topics.MotorPwm):
                latest["motor_pwm"] = MotorPwm(m.utime, tuple(m.pwm))  # type: ignore[arg-type]  # 3 motors
            elif isinstance(m, topics.AnalogIn):
                latest["analog"] = m

    def _timesync_loop(self) -> None:
        interval = 1.0 / self.timesync_rate
        due = time.monotonic()
        while True:
            if self._timesync_enabled:
                self.send(topics.Timesync(self.time.utime_now()))
            due += interval
            wait = due - time.monotonic()
            if wait < 0:                 # held up: send again now, then keep the rate
                due, wait = time.monotonic(), 0.0
            if self._timesync_stop.wait(wait):
                return

    def set_timesync(self, enabled: bool) -> None:
        """Pause (False) or resume (True) the timesync thread."""
        self._timesync_enabled = bool(enabled)

    # --- the host's watchdog and the readings ---------------------------------------------------
    def check(self, now: float) -> str | None:
        """Why the link is lost at host monotonic time `now` [s] (the port failed, or the
        firmware fell silent for `telemetry_timeout`), or None while it is alive."""
        why = self._link_error
        if why is None and self._last_frame is not None and now - self._last_frame > self.telemetry_timeout:
            why = (f"no telemetry from the MBot on {self.port} for {now - self._last_frame:.2f} s (the firmware "
                   f"stopped, or its 1 s timesync watchdog tripped, or the USB cable)")
        return why

    def latest(self) -> dict[str, object]:
        """A snapshot of the last reading of each kind (keys encoders, odometry, imu, velocity,
        motor_velocity, motor_pwm, analog; odometry_msg: (odometry, host arrival time))."""
        with self._cond:
            return dict(self._latest)

    def analog(self) -> topics.AnalogIn | None:
        with self._cond:
            return self._latest.get("analog")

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

    def counters(self) -> dict:
        """What was received and sent, the decoder's counters, and the last command, for the
        link report."""
        with self._cond:
            received = dict(self._received)
            frames, bytes_in, discarded, nonfinite = self._frames, self._bytes_in, self._discarded, self._nonfinite
        stats = dataclasses.asdict(self._decoder.stats)
        last = self.last_command
        return {
            "frames": frames, "bytes_in": bytes_in, "first_tick_discarded": discarded,
            "nonfinite_dropped": nonfinite, "received": received, "decoder": stats,
            "sent": dict(self._sent), "write_errors": self._write_errors,
            "last_command": None if last is None else {"t": round(last[0], 4), "type": type(last[1]).__name__,
                                                       **_command_fields(last[1])},
        }


def _command_fields(msg: topics.Message) -> dict:
    out = {}
    for name, _, _ in msg.LAYOUT:
        if name == "utime":
            continue
        v = getattr(msg, name)
        out[name] = [round(float(x), 6) for x in v] if isinstance(v, tuple) else round(float(v), 6)
    return out

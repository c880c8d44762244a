"""An emulated MBot Pico (LCM-era firmware v1.2.0, Classic) on a pseudo-terminal.

`PicoEmulator` opens a pty and behaves on its slave end (`.port`) as the Pico's binary protocol
port `/dev/mbot_lcm` does (reference/mbot_serial_protocol.md §2-§4), with a `sim2d.Simulator`
as the motors, wheels, encoders and IMU:

* silent until the first MBOT_TIMESYNC; then, every control tick (40 ms repeat delay counted
  from the end of the previous tick, so slightly under 25 Hz), the seven telemetry packets in
  the firmware's order: encoders, odometry, IMU, body velocity, motor velocity, analog, PWM;
* published utimes are Pico time + the offset of the last timesync (replaced, never filtered),
  and the first tick after the first sync carries a garbage `delta_time`, as on the robot;
* the 1 s watchdog is fed only by timesync: when it lapses the motors stop at once, telemetry
  stops, the latched command is kept and resumes with the next timesync;
* commands latch with no timeout; the last command type sets the drive mode (PWM, wheel
  velocity open loop, body velocity), through the sim's stored calibration as the FRAM's;
* the firmware computes wheel rates from encoder deltas over the synced `delta_time`, body
  velocity from those, and odometry by Euler integration over the *nominal* 40 ms (from
  (0, 0, 0) at boot, in every comms state); odometry and encoder resets act as its callbacks
  (no acknowledgement);
* the receive side is the firmware's listener, weaknesses included (§2 steps 1-5): it hunts
  for 0xFF, takes the header from whatever bytes have arrived (a lone 0xFF loses the packet,
  stale bytes fill a split header), waits for N+1 bytes after any header that passes its
  checksum (Q4; for ever if N+1 exceeds the 512-byte RX FIFO), and an unregistered topic id
  kills the listener (Q3). A dead listener obeys nothing, so the watchdog trips and the
  robot goes silent until the emulator is rebuilt ("reset");
* setting the line to 1200 baud drops it into the bootloader: silent, motors off, for good.

Time: `start()` runs it in a background thread paced to wall time (`time_scale` > 1 runs
the Pico clock faster); `run_for(seconds)` does the same in the caller's thread; `step_once()`
runs one tick in virtual time (no waiting) for deterministic tests. The simulator is exposed
as `.sim` (hold `.lock` while touching it from another thread) and its completed lidar
revolutions are handed to every `subscribe_scans()` queue, for the RPLidar emulator.

Not emulated: the 5 s boot delay, DTR (a pty has none), the 0.5 s TX stall of a host that
stops reading (full pty buffer -> packets dropped and counted), HEAD's 220 Hz loop and PWM
low-pass, the debug console.
"""

from __future__ import annotations

import math
import os
import queue
import select
import termios
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from botlab import sim2d
from botlab.sim2d.raycast import cast_rays
from botlab.hal.mbot.protocol import HEADER_SIZE, SYNC_FLAG, VERSION_FLAG, checksum, encode, length_checksum
from botlab.hal.mbot.topics import (
    TOPICS,
    AnalogIn,
    BodyVelocity,
    BodyVelocityCommand,
    Encoders,
    EncodersReset,
    Imu,
    MotorPwm,
    MotorPwmCommand,
    MotorVelocity,
    MotorVelocityCommand,
    Odometry,
    OdometryReset,
    Timesync,
    TopicId,
)

PERIOD_US = 40_000            # control-loop repeat delay of v1.0-v1.2 [us] (MAIN_LOOP_PERIOD)
WATCHDOG_US = 1_000_000       # MBOT_TIMEOUT_US: longest gap between timesyncs [us]
MODE_MOTOR_PWM, MODE_MOTOR_VEL_OL, MODE_MOTOR_VEL_PID, MODE_MBOT_VEL = 0, 1, 2, 3
ADC_VOLTS_PER_COUNT = 3.0 / 4096   # 12-bit ADC, 3.0 V reference [V/count]
BATTERY_DIVIDER = 5.0              # ADC3 sees the battery through 1/5
#: Catch-up limit: more physics steps than this in one tick means the host machine stalled;
#: the physics then skips the lost time instead of racing to catch up.
MAX_STEPS_PER_TICK = 10
RX_FIFO_SIZE = 512            # TinyUSB CDC receive FIFO of the MBot pico-sdk fork [bytes]
COMMAND_LOG_SIZE = 1000       # commands kept in `PicoEmulator.commands`
TRUTH_LOG_SIZE = 90_000       # true poses kept in `PicoEmulator.truth` (an hour of 40 ms ticks)

#: Ids the v1.2.0 Classic firmware registers (payload sizes); any other id faults it (Q3).
REGISTERED_SIZES: dict[int, int] = {int(t): TOPICS[t].STRUCT.size for t in (
    TopicId.MBOT_TIMESYNC, TopicId.MBOT_ODOMETRY, TopicId.MBOT_ODOMETRY_RESET, TopicId.MBOT_VEL_CMD,
    TopicId.MBOT_IMU, TopicId.MBOT_ENCODERS, TopicId.MBOT_ENCODERS_RESET, TopicId.MBOT_ANALOG_IN,
    TopicId.MBOT_MOTOR_PWM_CMD, TopicId.MBOT_MOTOR_VEL_CMD, TopicId.MBOT_MOTOR_VEL, TopicId.MBOT_MOTOR_PWM,
    TopicId.MBOT_VEL)}


def _int32(value: int) -> int:
    """Two's-complement truncation to int32, as C does assigning a wider integer."""
    return ((value + 2**31) % 2**32) - 2**31


def _int64(value: int) -> int:
    """Two's-complement wrap to int64 (the firmware's utime arithmetic is 64-bit)."""
    return ((value + 2**63) % 2**64) - 2**63


def _c_div(numerator: float, denominator: int) -> float:
    """numerator / denominator in float arithmetic: +-inf or nan for 0, as in C, not an exception."""
    if denominator == 0:
        return math.nan if numerator == 0 else math.copysign(math.inf, numerator)
    return numerator / denominator


@dataclass
class PicoStats:
    """Counters of an emulator run."""

    ticks: int = 0               # control-loop ticks run
    ticks_published: int = 0     # ticks whose telemetry was written (comms OK)
    packets_sent: int = 0
    packets_dropped: int = 0     # the host did not drain the port: the pty buffer was full
    rx_packets: int = 0          # packets that passed both checksums
    rx_bad_header: int = 0       # 0xFF followed by a header that failed its checks
    rx_bad_checksum: int = 0
    rx_wrong_size: int = 0       # a registered id with another payload size (ignored)
    timesyncs: int = 0
    watchdog_trips: int = 0      # OK -> ERROR transitions


class _FirmwareListener:
    """The Pico's receive loop (core 1, `comms/src/listener.c`), state by state.

    HUNT: drop bytes until 0xFF. HEADER: at once, take up to 6 more bytes from what has
    arrived; none -> the packet is lost; fewer -> the missing positions keep the previous
    header's bytes (the firmware's buffer outlives the loop). Accept if byte1 == 0xFE and byte4
    is the length checksum, else hunt again (the bytes read are consumed). BODY: wait for N+1
    bytes however long it takes; if N+1 exceeds the 512-byte USB RX FIFO they can never all be
    buffered and the listener spins for ever. Then check the data checksum.
    """

    _HUNT, _BODY, _STUCK = range(3)

    def __init__(self, stats: PicoStats):
        self._stats = stats
        self._buf = bytearray()
        self._header = bytearray(HEADER_SIZE)
        self._state = self._HUNT
        self._need = 0

    @property
    def stuck(self) -> bool:
        """Whether a header promised more bytes than the RX FIFO can hold."""
        return self._state == self._STUCK

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        """Add received bytes; return (topic id, payload) of each packet that passed both checks."""
        buf = self._buf
        buf += data
        out = []
        while buf and self._state != self._STUCK:
            if self._state == self._HUNT:
                i = buf.find(SYNC_FLAG)
                if i < 0:
                    buf.clear()
                    break
                del buf[:i + 1]
                k = min(HEADER_SIZE - 1, len(buf))
                if k == 0:                      # PICO_ERROR_NO_DATA: this packet is lost
                    self._stats.rx_bad_header += 1
                    break
                h = self._header
                h[0] = SYNC_FLAG
                h[1:1 + k] = buf[:k]
                del buf[:k]
                length = h[2] | h[3] << 8
                if h[1] != VERSION_FLAG or h[4] != length_checksum(length):
                    self._stats.rx_bad_header += 1
                    continue
                self._need = length + 1
                self._state = self._STUCK if self._need > RX_FIFO_SIZE else self._BODY
            else:
                if len(buf) < self._need:
                    break
                body = bytes(buf[:self._need])
                del buf[:self._need]
                self._state = self._HUNT
                h = self._header
                if body[-1] != checksum(bytes((h[5], h[6])) + body[:-1]):
                    self._stats.rx_bad_checksum += 1
                    continue
                self._stats.rx_packets += 1
                out.append((h[5] | h[6] << 8, body[:-1]))
        return out


class PicoEmulator:
    """The MBot Pico firmware (v1.2.0, Classic) on a pty, driving a `sim2d.Simulator`.

    Arguments:
        sim: the simulator to drive; built from `world` and `seed` when None. Its `dt` must
            not exceed the 40 ms tick; wheel counts are interpolated between its steps.
        world: a sim2d world name or file, when `sim` is None.
        seed: the simulator's seed, when `sim` is None.
        time_scale: Pico seconds per wall second in real-time runs (1.0 = real time).
        battery_volts: the battery voltage that MBOT_ANALOG_IN reports [V].
        clock: monotonic wall clock [s] for pacing (injected for tests).

    Use as a context manager, or call `close()` (idempotent). See the module docstring.
    """

    def __init__(self, sim: sim2d.Simulator | None = None, *, world: str = "empty", seed: int | None = 0,
                 time_scale: float = 1.0, battery_volts: float = 11.1,
                 clock: Callable[[], float] = time.monotonic, record_truth: bool = False):
        if not time_scale > 0:
            raise ValueError(f"time_scale must be > 0, got {time_scale}")
        if seed is not None and not (isinstance(seed, int) and seed >= 0):
            raise ValueError(f"seed must be a whole number >= 0, got {seed!r}")
        if not 0.0 <= battery_volts <= BATTERY_DIVIDER * 3.0:     # the ADC's range; NaN fails too
            raise ValueError(f"battery_volts must be within what the ADC reads, 0..{BATTERY_DIVIDER * 3.0:g} V, "
                             f"got {battery_volts}")
        self.sim = sim if sim is not None else sim2d.Simulator(sim2d.load_world(world), seed=seed)
        dt_us = self.sim.config.dt * 1e6
        if dt_us > PERIOD_US:
            raise ValueError(f"the simulator's dt {self.sim.config.dt} s is longer than the 40 ms control tick")
        self.time_scale = float(time_scale)
        self.stats = PicoStats()
        #: Held while the simulator is stepped or read; take it to touch `.sim` from elsewhere.
        self.lock = threading.RLock()
        self._clock = clock
        self._params = self.sim.config.robot
        self._calibration = self._params.stored_calibration()   # what the FRAM holds
        self._battery_raw = int(round(battery_volts / (BATTERY_DIVIDER * ADC_VOLTS_PER_COUNT)))
        # The lidar's compiled ray caster loads on its first call (~0.7 s): load it now rather
        # than inside a tick, where the stall would hold up timesyncs and trip the watchdog.
        cast_rays(np.zeros((1, 2)), np.zeros(1), np.array([[1.0, -1.0, 1.0, 1.0]]))

        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self._closed = False

        # Time: Pico microseconds since boot; virtual unless a real-time run is on.
        self._virtual_us = 0
        self._wall_base: float | None = None
        self._pico_base_us = 0
        self._next_tick_us = PERIOD_US        # the repeating timer's first expiry
        self._sim_t0 = self.sim.time
        self._sim_skipped = 0.0               # physics time given up after stalls [s]
        # Wheel counts before the last physics step, to interpolate between steps: (t [s], ticks).
        self._before_step = (0.0, self.sim.drivetrain.ticks())

        # Firmware state (globals of mbot_classic.c / mbot_comms.c).
        self._comms_ok = False
        self._offset_us = 0                   # timestamp_offset
        self._last_sync_us = 0                # global_pico_time
        self._drive_mode = MODE_MOTOR_PWM
        self._vel_cmd = (0.0, 0.0)            # vx [m/s], wz [rad/s]
        self._motor_vel_cmd = [0.0, 0.0, 0.0] # [rad/s]
        self._pwm_cmd = [0.0, 0.0, 0.0]       # duty
        self._pwm_out = MotorPwm()
        self._enc_utime = 0                   # mbot_encoders.utime of the previous tick
        self._enc_offset = [0, 0]             # counter value - physical count, after resets
        self._last_raw = self.sim.drivetrain.ticks()   # the PIO decoders' counts at the last read
        self._odometry = [0.0, 0.0, 0.0]      # mbot_odometry x [m], y [m], theta [rad]: 0 at boot
        self._listener = _FirmwareListener(self.stats)
        #: The last COMMAND_LOG_SIZE commands the firmware accepted (every registered host id but
        #: timesync), oldest first, as (Pico time [us], message): what the host told the robot.
        self.commands: deque = deque(maxlen=COMMAND_LOG_SIZE)
        #: With `record_truth`: the simulated robot's true pose at every published tick, as
        #: (utime [us] of that tick's telemetry, x [m], y [m], theta [rad]): what a run's pose
        #: estimates (stamped with the same utimes) are scored against. None otherwise.
        self.truth: deque | None = deque(maxlen=TRUTH_LOG_SIZE) if record_truth else None
        self._truth_before = (0.0, self.sim.true_pose())   # (sim time since start [s], pose) before the last step
        self._fault: str | None = None
        self._bootloader = False

        self._subscribers: list[queue.Queue] = []
        #: Revolutions the simulator completed, held until the Pico clock reaches their end (the
        #: simulator runs up to a step ahead): (Pico time [us] of the last ray, scan).
        self._pending_scans: deque = deque()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._error: BaseException | None = None

    # --- state seen from outside --------------------------------------------------------
    @property
    def comms_ok(self) -> bool:
        """Whether the firmware's comms state is OK (a timesync within the last second)."""
        return self._comms_ok

    @property
    def drive_mode(self) -> int:
        """MODE_MOTOR_PWM (0), MODE_MOTOR_VEL_OL (1) or MODE_MBOT_VEL (3)."""
        return self._drive_mode

    @property
    def fault(self) -> str | None:
        """Why the listener died (an unregistered topic id, or a header asking for more than
        the RX FIFO holds), or None."""
        return self._fault

    @property
    def last_command(self):
        """The last command the firmware accepted (not counting timesync), or None."""
        return self.commands[-1][1] if self.commands else None

    @property
    def in_bootloader(self) -> bool:
        """Whether a 1200-baud line setting rebooted the Pico into BOOTSEL."""
        return self._bootloader

    @property
    def pico_time_us(self) -> int:
        """Pico time: microseconds since the emulator was built ("boot")."""
        return self._now_us()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def subscribe_scans(self, maxsize: int = 8) -> queue.Queue:
        """A queue receiving every full lidar revolution (`sim2d` RawScan) the physics completes
        from now on; when full, the oldest scan is dropped."""
        q: queue.Queue = queue.Queue(maxsize=maxsize)
        self._subscribers.append(q)
        return q

    # --- running ------------------------------------------------------------------------
    def start(self) -> "PicoEmulator":
        """Run in a background thread, paced to wall time, until `stop()` or `close()`."""
        if self._closed:
            raise RuntimeError("the emulator is closed")
        if self.running:
            return self
        self._stop.clear()
        self._thread = threading.Thread(target=self._thread_main, name="pico-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the background thread (the Pico's state is kept; `start()` resumes it).
        Re-raises an exception that ended the thread."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
        if self._error is not None:
            error, self._error = self._error, None
            raise RuntimeError("the Pico emulator thread failed") from error

    def run_for(self, seconds: float) -> None:
        """Run in this thread, paced to wall time, for `seconds` of Pico time."""
        if self.running:
            raise RuntimeError("run_for() while the background thread runs")
        self._serve(int(seconds * 1e6))

    def step_once(self, input_timeout: float = 0.0) -> None:
        """Jump (virtual time, no pacing) to the next tick: handle the bytes the host has
        written, then run that tick. `input_timeout` [wall s]: wait up to this long for the
        first of the host's bytes (a pty hands written bytes over asynchronously)."""
        if self.running:
            raise RuntimeError("step_once() while the background thread runs")
        self._virtual_us = max(self._virtual_us, self._next_tick_us)
        if input_timeout > 0:
            select.select([self._master], [], [], input_timeout)
        self._receive()
        self._tick()
        self._next_tick_us = self._virtual_us + PERIOD_US

    def drain_input(self) -> None:
        """Handle the bytes the host has written and the firmware has not read yet, at the
        current Pico time (no tick runs): at shutdown, so that a report counts every command the
        host sent before the emulator stopped. Not while the background thread runs."""
        if self.running:
            raise RuntimeError("drain_input() while the background thread runs")
        if not self._closed:
            self._receive()

    def close(self) -> None:
        """Stop and release the pty (safe to call twice)."""
        if self._closed:
            return
        try:
            self.stop()
        finally:
            self._closed = True
            for fd in (self._master, self._slave):
                try:
                    os.close(fd)
                except OSError:
                    pass

    def __enter__(self) -> "PicoEmulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- the loop -----------------------------------------------------------------------
    def _thread_main(self) -> None:
        try:
            self._serve(None)
        except BaseException as e:   # surfaced by stop()
            self._error = e

    def _now_us(self) -> int:
        if self._wall_base is None:
            return self._virtual_us
        return self._pico_base_us + int((self._clock() - self._wall_base) * self.time_scale * 1e6)

    def _serve(self, duration_us: int | None) -> None:
        self._pico_base_us, self._wall_base = self._virtual_us, self._clock()
        stop_at = None if duration_us is None else self._pico_base_us + duration_us
        try:
            while not self._stop.is_set():
                now = self._now_us()
                if stop_at is not None and now >= stop_at:
                    break
                if now >= self._next_tick_us:
                    self._tick()
                    # The SDK's repeating timer counts its delay from the end of the callback.
                    self._next_tick_us = self._now_us() + PERIOD_US
                    continue
                # Between ticks the world goes on: physics in its own steps, and each lidar
                # revolution handed out when the clock reaches its last ray, as a device's
                # samples go out when measured (not at the next 40 ms tick: at 3 rad/s that
                # would turn a scan by up to 0.1 rad for a host that stamps it on arrival).
                with self.lock:
                    if now >= self._sim_reached_us():
                        self._advance_physics(now)
                    self._release_scans(now)
                    due = [self._next_tick_us, max(self._sim_reached_us(), now + 1)]
                    if self._pending_scans:
                        due.append(self._pending_scans[0][0])
                wake = min(due) if stop_at is None else min(*due, stop_at)
                timeout = min((wake - now) / 1e6 / self.time_scale, 0.05)
                ready, _, _ = select.select([self._master], [], [], max(timeout, 0.0))
                if ready:
                    self._receive()
        finally:
            self._virtual_us, self._wall_base = self._now_us(), None

    def _receive(self) -> None:
        """Read what the host wrote and run the callbacks, at the current Pico time."""
        while True:
            try:
                data = os.read(self._master, 4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:          # EIO: no slave end open (cannot happen while we hold one)
                return
            if not data:
                return
            if self._fault is not None or self._bootloader:
                continue             # nobody is listening any more
            for topic, payload in self._listener.feed(data):
                self._dispatch(topic, payload)
                if self._fault is not None:
                    break
            if self._listener.stuck and self._fault is None:
                self._fault = (f"listener stuck: a header that passed its checksum asked for more bytes than the "
                               f"{RX_FIFO_SIZE}-byte RX FIFO holds (quirk Q4); the Pico obeys nothing until it is reset")

    def _dispatch(self, topic: int, payload: bytes) -> None:
        size = REGISTERED_SIZES.get(topic)
        if size is None:
            self._fault = (f"listener hard fault: topic id {topic} is not registered (quirk Q3); "
                           "the Pico obeys nothing until it is reset")
            return
        if len(payload) != size:
            self.stats.rx_wrong_size += 1
            return
        msg = TOPICS[topic].unpack(payload)
        if isinstance(msg, (BodyVelocityCommand, MotorVelocityCommand, MotorPwmCommand, OdometryReset, EncodersReset)):
            self.commands.append((self._now_us(), msg))
        if isinstance(msg, Timesync):
            now = self._now_us()
            self._last_sync_us = now
            self._offset_us = _int64(msg.utime - now)
            self._comms_ok = True
            self.stats.timesyncs += 1
        elif isinstance(msg, BodyVelocityCommand):
            self._vel_cmd = (msg.vx, msg.wz)
            self._drive_mode = MODE_MBOT_VEL
        elif isinstance(msg, MotorVelocityCommand):
            self._motor_vel_cmd = list(msg.velocity)
            self._drive_mode = MODE_MOTOR_VEL_OL
        elif isinstance(msg, MotorPwmCommand):
            self._pwm_cmd = list(msg.pwm)
            self._drive_mode = MODE_MOTOR_PWM
        elif isinstance(msg, OdometryReset):
            self._odometry = [msg.x, msg.y, msg.theta]
        elif isinstance(msg, EncodersReset):
            # The counters take the new values; the PIO's own deltas are not disturbed. (The
            # wheels' motion since the last tick is neglected: exact for a robot at rest.)
            self._enc_offset = [_int32(msg.ticks[i]) - self._last_raw[i] for i in (0, 1)]
        # Telemetry ids are registered with no callback: receiving them does nothing.

    def _tick(self) -> None:
        """One run of `mbot_loop`: sense, (if comms OK) drive and publish, then the watchdog."""
        self.stats.ticks += 1
        now = self._now_us()
        with self.lock:
            self._advance_physics(now)
            if self._check_bootloader():
                return
            utime = _int64(now + self._offset_us)
            encoders, motor_vel, body_vel = self._read_encoders(utime, self._wheel_counts(now))
            odometry = self._integrate_odometry(utime, body_vel)
            imu = self._read_imu(utime)
            analog = self._read_adc(utime)
            if self._comms_ok:
                self._drive(utime)
                self._publish((encoders, odometry, imu, body_vel, motor_vel, analog, self._pwm_out))
                if self.truth is not None:
                    self.truth.append((utime, *self._true_pose_at(now)))
            if self._now_us() - self._last_sync_us > WATCHDOG_US:
                self.sim.command_pwm(0.0, 0.0)
                if self._comms_ok:
                    self.stats.watchdog_trips += 1
                self._comms_ok = False

    def _advance_physics(self, now_us: int) -> None:
        """Step the simulator until its time reaches the Pico's (it ends up less than one step
        ahead; `_wheel_counts` interpolates back)."""
        sim = self.sim
        target = now_us * 1e-6 - self._sim_skipped
        steps = 0
        while sim.time - self._sim_t0 < target:
            if steps == MAX_STEPS_PER_TICK:
                self._sim_skipped += target - (sim.time - self._sim_t0)
                break
            self._before_step = (sim.time - self._sim_t0, sim.drivetrain.ticks())
            if self.truth is not None:
                self._truth_before = (sim.time - self._sim_t0, sim.true_pose())
            sim.step()
            steps += 1
        if steps:
            for scan in sim.pop_scans():
                end = int(scan.times[-1]) if len(scan.times) else int(scan.utime)
                self._pending_scans.append((int(round(end - self._sim_t0 * 1e6 + self._sim_skipped * 1e6)), scan))
        self._release_scans(now_us)

    def _sim_reached_us(self) -> int:
        """The Pico time [us] the simulator has been stepped to."""
        return int((self.sim.time - self._sim_t0 + self._sim_skipped) * 1e6)

    def _release_scans(self, now_us: int) -> None:
        """Hand out the held revolutions whose last ray the Pico clock has reached."""
        ready = []
        while self._pending_scans and self._pending_scans[0][0] <= now_us:
            ready.append(self._pending_scans.popleft()[1])
        if ready:
            self._hand_out_scans(ready)

    def _true_pose_at(self, now_us: int) -> tuple[float, float, float]:
        """The true pose at Pico time `now_us`, interpolated within the last physics step (the
        simulator runs up to one step ahead of the Pico, as `_wheel_counts` allows for)."""
        t0, (x0, y0, th0) = self._truth_before
        t1 = self.sim.time - self._sim_t0
        x1, y1, th1 = self.sim.true_pose()
        f = 1.0 if t1 <= t0 else min(max((now_us * 1e-6 - self._sim_skipped - t0) / (t1 - t0), 0.0), 1.0)
        th = th0 + f * math.remainder(th1 - th0, 2.0 * math.pi)
        return x0 + f * (x1 - x0), y0 + f * (y1 - y0), math.remainder(th, 2.0 * math.pi)

    def _hand_out_scans(self, scans) -> None:
        for q in self._subscribers:
            for scan in scans:
                while True:
                    try:
                        q.put_nowait(scan)
                        break
                    except queue.Full:
                        try:
                            q.get_nowait()
                        except queue.Empty:
                            pass

    def _wheel_counts(self, now_us: int) -> tuple[int, int]:
        """The raw wheel counts at Pico time `now_us`, interpolated within the physics step that
        contains it, so that counts follow the Pico clock and not the 20 ms physics grid
        (whole steps would make every ~40th tick see 60 ms of motion)."""
        t1, after = self.sim.time - self._sim_t0, self.sim.drivetrain.ticks()
        t0, before = self._before_step
        target = now_us * 1e-6 - self._sim_skipped
        if t1 <= t0 or target >= t1:
            return after
        frac = max(0.0, (target - t0) / (t1 - t0))
        return tuple(_int32(before[i] + math.floor(frac * _int32(after[i] - before[i]))) for i in (0, 1))  # type: ignore[return-value]  # two wheels

    def _read_encoders(self, utime: int, raw: tuple[int, int]) -> tuple[Encoders, MotorVelocity, BodyVelocity]:
        """mbot_read_encoders, mbot_calculate_motor_vel and the forward kinematics."""
        delta = [_int32(raw[i] - self._last_raw[i]) for i in (0, 1)]
        self._last_raw = raw
        counts = [_int32(raw[i] + self._enc_offset[i]) for i in (0, 1)]
        # int64 difference stored in the int32 field: garbage on the first tick after the sync.
        delta_time = _int32(utime - self._enc_utime)
        self._enc_utime = utime
        p = self._params
        conversion = 2.0 * math.pi * 1e6 / (p.gear_ratio * p.encoder_res)
        omega = [p.encoder_polarity[i] * _c_div(conversion, delta_time) * delta[i] for i in (0, 1)]
        if all(math.isfinite(w) for w in omega):
            vx, wz = p.body_velocity(omega[0], omega[1])
        else:
            vx = wz = math.nan
        encoders = Encoders(utime, (counts[0], counts[1], 0), (delta[0], delta[1], 0), delta_time)
        return encoders, MotorVelocity(utime, (omega[0], omega[1], 0.0)), BodyVelocity(utime, vx, 0.0, wz)

    def _integrate_odometry(self, utime: int, vel: BodyVelocity) -> Odometry:
        """mbot_calculate_odometry: forward Euler of the encoder velocity over the *nominal*
        period (not the measured one), theta wrapped to (-pi, pi]; runs in every comms state."""
        x, y, theta = self._odometry
        if math.isfinite(vel.vx) and math.isfinite(vel.wz):   # a NaN would poison the pose for good
            dt = PERIOD_US * 1e-6
            x += (vel.vx * math.cos(theta) - vel.vy * math.sin(theta)) * dt
            y += (vel.vx * math.sin(theta) + vel.vy * math.cos(theta)) * dt
            theta = math.remainder(theta + vel.wz * dt, 2.0 * math.pi)
            theta = math.pi if theta == -math.pi else theta
            self._odometry = [x, y, theta]
        return Odometry(utime, x, y, theta)

    def _read_imu(self, utime: int) -> Imu:
        reading = self.sim.imu()
        if reading is None:
            return Imu(utime)
        return Imu(utime, reading.gyro, reading.accel, (0.0, 0.0, 0.0), reading.angles_rpy, reading.angles_quat, 0.0)

    def _read_adc(self, utime: int) -> AnalogIn:
        raw = (0, 0, 0, self._battery_raw)
        volts = tuple(r * ADC_VOLTS_PER_COUNT for r in raw[:3]) + (BATTERY_DIVIDER * ADC_VOLTS_PER_COUNT * raw[3],)
        return AnalogIn(utime, raw, volts)  # type: ignore[arg-type]  # four channels

    def _drive(self, utime: int) -> None:
        """The drive-mode switch of the loop: duties from the latched command, to the motors."""
        cal = self._calibration
        if self._drive_mode == MODE_MOTOR_VEL_OL:
            duties = [cal[i].duty_for(self._motor_vel_cmd[i]) for i in (0, 1)]
        elif self._drive_mode == MODE_MBOT_VEL:
            wheels = self._params.wheel_speeds(*self._vel_cmd)
            self._motor_vel_cmd[0:2] = wheels
            duties = [cal[i].duty_for(wheels[i]) for i in (0, 1)]   # motor polarity +1 in the sim
        else:
            self._drive_mode = MODE_MOTOR_PWM
            duties = self._pwm_cmd[0:2]
        self._pwm_cmd[0:2] = duties
        self.sim.command_pwm(duties[0], duties[1])    # the sim saturates at +-1 as the driver does
        self._pwm_out = MotorPwm(utime, (duties[0], duties[1], 0.0))

    def _publish(self, messages) -> None:
        """Write each packet with its own write, as `comms_write_topic` does; a full pty buffer
        (a host that stopped reading) drops packets."""
        self.stats.ticks_published += 1
        for msg in messages:
            packet = encode(msg)
            try:
                written = os.write(self._master, packet)
            except (BlockingIOError, InterruptedError):
                written = 0
            if written == len(packet):
                self.stats.packets_sent += 1
            else:
                self.stats.packets_dropped += 1

    def _check_bootloader(self) -> bool:
        """1200 baud on the line reboots the Pico into BOOTSEL (§1.3): from then on, nothing."""
        if not self._bootloader:
            try:
                attrs = termios.tcgetattr(self._slave)
            except termios.error:
                return False
            if termios.B1200 in (attrs[4], attrs[5]):
                self._bootloader = True
                self._comms_ok = False
                self.sim.command_pwm(0.0, 0.0)
        return self._bootloader

"""The Pico firmware emulator, driven with real bytes over its pty through pyserial.

Two kinds of test: in wall time (the emulator's thread paces itself; a host thread sends
timesync at 5 Hz and decodes telemetry), for the firmware's behaviour as a host sees it; and
in virtual time (`step_once`), for exact, fast checks of the firmware rules. The wall-time tests
count ticks and read the firmware's own timestamps (Pico time), never the host's wall clock: a
loaded machine delays the emulator's ticks, it does not change what each tick does.
"""

from __future__ import annotations

import math
import statistics
import struct
import threading
import time

import pytest
import serial

from botlab.hal.emulator.pico import MODE_MBOT_VEL, MODE_MOTOR_PWM, MODE_MOTOR_VEL_OL, PERIOD_US, PicoEmulator
from botlab.hal.mbot.protocol import TELEMETRY_ORDER, StreamDecoder, encode_for_pico, encode_packet, length_checksum
from botlab.hal.mbot.topics import (
    BodyVelocity,
    BodyVelocityCommand,
    Encoders,
    EncodersReset,
    Message,
    MotorPwm,
    MotorPwmCommand,
    MotorVelocity,
    MotorVelocityCommand,
    Odometry,
    OdometryReset,
    Timesync,
)

EPOCH_US = 1_700_000_000_000_000     # host epoch used in virtual-time tests [us]
TICK_PACKETS = len(TELEMETRY_ORDER)


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def int32(v: int) -> int:
    return ((v + 2**31) % 2**32) - 2**31


@pytest.fixture
def emulator():
    emu = PicoEmulator(world="empty", seed=3)
    yield emu
    emu.close()


# --- wall time ------------------------------------------------------------------------------

class Host:
    """The host over pyserial: one thread reads and decodes telemetry (stamped with its arrival
    time) and, while `syncing`, sends MBOT_TIMESYNC every `sync_period` seconds."""

    def __init__(self, port: str, sync_period: float = 0.2):
        self.ser = serial.Serial(port, 115200, timeout=0.01)
        self.decoder = StreamDecoder()
        self.log: list[tuple[float, Message]] = []
        self.sync_times: list[float] = []
        self.sync_utimes: list[int] = []          # the utime each timesync carried [us]
        self.sync_period = sync_period
        self.syncing = False
        self._write_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def send(self, msg: Message) -> None:
        with self._write_lock:
            self.ser.write(encode_for_pico(msg))     # one write per packet (Q4)

    def _run(self) -> None:
        next_sync = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if self.syncing and now >= next_sync:
                utime = time.time_ns() // 1000
                self.send(Timesync(utime))
                self.sync_times.append(now)
                self.sync_utimes.append(utime)
                next_sync = now + self.sync_period
            data = self.ser.read(4096)
            arrived = time.monotonic()
            for msg in self.decoder.feed(data):
                self.log.append((arrived, msg))

    def of(self, cls: type, since: float = 0.0) -> list:
        return [m for t, m in list(self.log) if t >= since and isinstance(m, cls)]

    def wait_for(self, cls: type, n: int = 1, since: float = 0.0, timeout: float = 15.0) -> list:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = self.of(cls, since)
            if len(found) >= n:
                return found
            time.sleep(0.01)
        raise AssertionError(f"fewer than {n} {cls.__name__} within {timeout} s")

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.ser.close()


@pytest.fixture
def host(emulator):
    emulator.start()
    h = Host(emulator.port)
    yield h
    h.close()


def wait_until(predicate, timeout: float = 15.0, what: str = "condition"):
    """Poll `predicate` until it holds (a generous deadline: a hang guard, not a speed check)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def test_silent_until_the_first_timesync_then_telemetry_every_40_ms_tick(emulator, host):
    wait_until(lambda: emulator.stats.ticks >= 8, what="8 silent ticks")       # 0.3 s of Pico time
    assert host.log == [] and host.decoder.stats.bytes_skipped == 0    # not a byte before the sync
    host.syncing = True
    host.wait_for(Encoders, n=35)
    log = list(host.log)
    encoders = [m for _, m in log if isinstance(m, Encoders)]
    first_tick = [type(m) for _, m in log[:TICK_PACKETS]]
    assert [cls.TOPIC_ID for cls in first_tick] == list(TELEMETRY_ORDER)
    # The first tick after the sync carries a delta_time from the boot time base: garbage.
    assert not 20_000 < encoders[0].delta_time < 100_000
    # Then the 40 ms repeat delay counted from the end of each tick: never sooner (a loaded
    # machine only delays ticks; each timesync re-offsets the clock, hence the median).
    ticks = encoders[1:]
    assert statistics.median(e.delta_time for e in ticks) >= PERIOD_US - 1_000
    assert statistics.median(b.utime - a.utime for a, b in zip(ticks, ticks[1:])) >= PERIOD_US - 1_000
    # every tick is the seven topics in the firmware's order
    kinds = [m.TOPIC_ID for _, m in log]
    whole = len(kinds) // TICK_PACKETS * TICK_PACKETS
    assert kinds[:whole] == list(TELEMETRY_ORDER) * (whole // TICK_PACKETS)
    assert host.decoder.stats.bytes_skipped == 0 and host.decoder.stats.bad_checksum == 0


def test_body_velocity_command_moves_the_robot_and_stays_latched(emulator, host):
    host.syncing = True
    host.wait_for(Odometry, n=2)
    host.send(BodyVelocityCommand(0, 0.25, 0.0, 0.0))          # sent once, never repeated
    sent = time.monotonic()
    odometry = host.wait_for(Odometry, n=40, since=sent)       # 40 ticks: 1.6 s of Pico time or more
    assert emulator.drive_mode == MODE_MBOT_VEL
    # The firmware integrates its odometry over the nominal 40 ms a tick: 0.25 m/s is 1 cm a tick,
    # once the motors are up to speed (their lag: allow 10 ticks).
    n = len(odometry) - 1
    assert 0.25 * 0.04 * (n - 10) < odometry[-1].x - odometry[0].x < 0.25 * 0.04 * n * 1.05
    assert abs(odometry[-1].y) < 0.05
    # Still driving, 15 ticks on: the command latched. (Each timesync replaces the clock offset,
    # so the host's latency jitter shows in delta_time and thus in single velocity samples.)
    velocity = host.wait_for(BodyVelocity, n=15, since=time.monotonic())
    assert 0.23 < statistics.median(v.vx for v in velocity) < 0.27
    pwm = host.of(MotorPwm, since=sent)[-1].pwm
    assert pwm[0] > 0.1 and pwm[1] < -0.1 and pwm[2] == 0.0   # the right wheel turns backwards in its frame
    with emulator.lock:
        x, _, _ = emulator.sim.true_pose()
    assert x > 0.25 * 0.04 * (n - 10)                           # the physics follows the Pico's clock


def test_timesync_lapse_stops_the_motors_and_silences_telemetry_until_it_resumes(emulator, host):
    host.syncing = True
    host.wait_for(Odometry)
    host.send(BodyVelocityCommand(0, 0.25, 0.0, 0.0))
    host.wait_for(BodyVelocity, n=15, since=time.monotonic())
    host.syncing = False
    time.sleep(0.05)
    last_sync_utime = host.sync_utimes[-1]
    wait_until(lambda: not emulator.comms_ok, what="the watchdog")
    assert emulator.stats.watchdog_trips == 1
    tripped_at = emulator.stats.ticks
    # Telemetry went on for 1 s of Pico time past the last timesync, and one tick more: the
    # watchdog checks at each tick's end, so the last tick published began after a check that
    # passed (its delta_time before it). The utimes are Pico time since that sync's offset.
    last = [m for _, m in list(host.log) if isinstance(m, Encoders)][-1]
    assert last.utime - last.delta_time - last_sync_utime <= 1e6, (last, last_sync_utime)
    assert last.utime - last_sync_utime > 0.5e6, (last, last_sync_utime)
    with emulator.lock:
        assert emulator.sim.drivetrain.duty == [0.0, 0.0]
    published = emulator.stats.ticks_published
    wait_until(lambda: emulator.stats.ticks >= tripped_at + 15, what="15 ticks")   # the wheels spin down
    with emulator.lock:
        vx, wz = emulator.sim.true_velocity()
    assert abs(vx) < 0.01 and abs(wz) < 0.05
    assert emulator.stats.ticks_published == published         # 15 ticks, not one of them published
    # Timesync again: telemetry comes back and the latched command resumes by itself.
    resumed = time.monotonic()
    host.syncing = True
    velocity = host.wait_for(BodyVelocity, n=12, since=resumed)
    assert velocity[-1].vx > 0.2 and emulator.comms_ok


def test_an_explicit_zero_command_stops_the_robot(emulator, host):
    host.syncing = True
    host.wait_for(Odometry)
    host.send(BodyVelocityCommand(0, 0.25, 0.0, 0.5))
    host.wait_for(BodyVelocity, n=15, since=time.monotonic())
    assert host.of(BodyVelocity)[-1].vx > 0.2
    host.send(BodyVelocityCommand(0, 0.0, 0.0, 0.0))
    stopped = time.monotonic()
    after = host.wait_for(BodyVelocity, n=15, since=stopped)
    settled = after[8:]                                        # 8 ticks for the motors to spin down
    assert settled and all(abs(v.vx) < 0.005 and abs(v.wz) < 0.05 for v in settled)
    assert host.of(MotorPwm)[-1].pwm == (0.0, 0.0, 0.0)
    assert emulator.comms_ok                                   # still synced: stopped by the command


class StepClock:
    """An injected monotonic clock [s] that advances `step` at every reading."""

    def __init__(self, step: float):
        self.now, self.step = 0.0, step

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def test_run_for_and_time_scale_pace_the_pico_clock():
    clock = StepClock(0.0025)                                  # the wall clock, injected
    with PicoEmulator(world="empty", time_scale=4.0, clock=clock) as emu:
        start = clock.now
        emu.run_for(1.0)                                       # 1 s of Pico time in 0.25 s of wall time
        wall = clock.now - start
        assert 0.25 <= wall < 0.25 + 3 * clock.step
        assert 1.0e6 <= emu.pico_time_us < 1.0e6 + 3 * clock.step * 4.0 * 1e6
        # a tick 40 ms of Pico time after the end of the last: never more than 25 in 1 s, fewer as
        # each tick's own run time (here the injected clock's readings) delays the next
        assert 10 <= emu.stats.ticks <= 25


# --- virtual time ---------------------------------------------------------------------------

class Bench:
    """A host stepping the emulator tick by tick (virtual time): writes bytes, runs one tick,
    reads back that tick's telemetry. While `syncing`, a timesync goes out on the first tick
    and then every `sync_every` ticks."""

    def __init__(self, emu: PicoEmulator, sync_every: int = 10):
        self.emu = emu
        self.ser = serial.Serial(emu.port, 115200, timeout=0.5)
        self.decoder = StreamDecoder()
        self.sync_every = sync_every
        self.syncing = True
        self._since_sync: int | None = None
        self._wrote = False

    def write(self, data: bytes) -> None:
        """Raw bytes for the next tick to receive."""
        self.ser.write(data)
        self._wrote = True

    def tick(self, n: int = 1, send: tuple[Message, ...] = ()) -> list[list[Message]]:
        """Run `n` ticks (sending `send` before the first); the telemetry of each tick."""
        out = []
        for i in range(n):
            if self.syncing and (self._since_sync is None or self._since_sync >= self.sync_every):
                self.write(encode_for_pico(Timesync(EPOCH_US + self.emu.pico_time_us)))
                self._since_sync = 0
            for msg in send if i == 0 else ():
                self.write(encode_for_pico(msg))
            published = self.emu.stats.ticks_published
            self.emu.step_once(input_timeout=1.0 if self._wrote else 0.0)
            self._wrote = False
            if self._since_sync is not None:
                self._since_sync += 1
            messages: list[Message] = []
            deadline = time.monotonic() + 10.0              # a hang guard: the pty hands bytes over
            while self.emu.stats.ticks_published > published and len(messages) < TICK_PACKETS:
                assert time.monotonic() < deadline, f"tick telemetry incomplete: {messages}"
                messages += self.decoder.feed(self.ser.read(max(1, self.ser.in_waiting)))
            out.append(messages)
        return out

    def quiet(self) -> bool:
        """No byte is waiting on the port."""
        time.sleep(0.02)
        return self.ser.in_waiting == 0

    def close(self) -> None:
        self.ser.close()


@pytest.fixture
def bench(emulator):
    b = Bench(emulator)
    yield b
    b.close()


def last(ticks: list[list[Message]], cls: type):
    return [m for tick in ticks for m in tick if isinstance(m, cls)][-1]


def test_nothing_is_published_before_the_first_timesync(emulator, bench):
    bench.syncing = False
    assert bench.tick(10) == [[]] * 10
    assert bench.quiet() and not emulator.comms_ok
    ticks = bench.tick(2, send=(Timesync(EPOCH_US),))
    assert [len(t) for t in ticks] == [TICK_PACKETS, TICK_PACKETS]


def test_first_tick_after_sync_has_a_garbage_delta_time_then_exact_periods(emulator, bench):
    bench.syncing = False
    bench.tick(5)
    before = emulator.pico_time_us                      # the last unsynced tick's utime (offset 0)
    bench.syncing = True
    ticks = bench.tick(3)
    encoders = [last([t], Encoders) for t in ticks]
    assert encoders[0].delta_time == int32(encoders[0].utime - before)
    assert [e.delta_time for e in encoders[1:]] == [PERIOD_US, PERIOD_US]
    assert encoders[1].utime - encoders[0].utime == PERIOD_US


def test_watchdog_trips_after_one_second_without_timesync(emulator, bench):
    bench.tick(1, send=(BodyVelocityCommand(0, 0.3, 0.0, 0.0),))
    bench.syncing = False                              # the sync of tick 0 was the last one
    ticks = bench.tick(40)
    published = [len(t) > 0 for t in ticks]
    # Synced at tick 0 (t0); ticks at t0 + 40 ms * k publish while now - t0 <= 1 s at the
    # previous tick's end: k = 1 .. 26 (the tick at 1.04 s publishes, then trips).
    assert published == [True] * 26 + [False] * 14
    assert emulator.stats.watchdog_trips == 1 and not emulator.comms_ok
    assert emulator.sim.drivetrain.duty == [0.0, 0.0]
    assert abs(emulator.sim.true_velocity()[0]) < 0.01
    assert emulator.drive_mode == MODE_MBOT_VEL          # the command is still latched...
    bench.syncing = True
    ticks = bench.tick(15)
    assert all(ticks) and last(ticks, BodyVelocity).vx > 0.2   # ...and resumes with timesync


def test_wheel_velocity_mode_is_open_loop_through_the_calibration(emulator, bench):
    ticks = bench.tick(25, send=(MotorVelocityCommand(0, (5.0, -5.0, 0.0)),))
    assert emulator.drive_mode == MODE_MOTOR_VEL_OL
    cal = emulator.sim.config.robot.stored_calibration()
    assert last(ticks, MotorPwm).pwm == (f32(cal[0].duty_for(5.0)), f32(cal[1].duty_for(-5.0)), 0.0)
    left, right, back = last(ticks, MotorVelocity).velocity
    assert left == pytest.approx(5.0, rel=0.08) and right == pytest.approx(-5.0, rel=0.08) and back == 0.0
    assert last(ticks, BodyVelocity).vx == pytest.approx(0.04185 * 5.0, rel=0.08)


def test_pwm_mode_applies_raw_duties(emulator, bench):
    ticks = bench.tick(25, send=(MotorPwmCommand(0, (0.5, -0.5, 0.0)),))
    assert emulator.drive_mode == MODE_MOTOR_PWM
    assert last(ticks, MotorPwm).pwm == (0.5, -0.5, 0.0)
    true = emulator.sim.config.robot.calibration
    left, right, _ = last(ticks, MotorVelocity).velocity
    assert left == pytest.approx(true[0].speed_for(0.5), rel=0.08)
    assert right == pytest.approx(true[1].speed_for(-0.5), rel=0.08)


def test_the_last_command_type_sets_the_drive_mode(emulator, bench):
    modes = []
    for cmd in (BodyVelocityCommand(0, 0.1, 0.0, 0.0), MotorPwmCommand(0, (0.2, 0.2, 0.0)),
                MotorVelocityCommand(0, (1.0, 1.0, 0.0)), BodyVelocityCommand(0, 0.0, 0.0, 0.0)):
        bench.tick(1, send=(cmd,))
        modes.append(emulator.drive_mode)
    assert modes == [MODE_MBOT_VEL, MODE_MOTOR_PWM, MODE_MOTOR_VEL_OL, MODE_MBOT_VEL]


def test_encoder_reset_sets_the_counters_and_leaves_the_deltas_alone(emulator, bench):
    ticks = bench.tick(2, send=(EncodersReset(0, (1000, -2000, 77)),))
    enc = last(ticks, Encoders)
    assert enc.ticks == (1000, -2000, 0) and enc.delta_ticks == (0, 0, 0)
    ticks = bench.tick(20, send=(MotorPwmCommand(0, (0.4, -0.4, 0.0)),))
    encoders = [m for t in ticks for m in t if isinstance(m, Encoders)]
    moved = [sum(e.delta_ticks[i] for e in encoders) for i in (0, 1)]
    assert moved[0] > 100 and moved[1] < -100        # driving forward, the right wheel counts down
    assert encoders[-1].ticks[:2] == (1000 + moved[0], -2000 + moved[1])


def test_odometry_reset_replaces_the_pose(emulator, bench):
    ticks = bench.tick(2, send=(OdometryReset(0, 1.0, 2.0, 0.5),))
    odo = last(ticks, Odometry)
    assert (odo.x, odo.y, odo.theta) == (1.0, 2.0, f32(0.5))
    ticks = bench.tick(25, send=(BodyVelocityCommand(0, 0.2, 0.0, 0.0),))
    odo = last(ticks, Odometry)
    travelled = math.hypot(odo.x - 1.0, odo.y - 2.0)
    assert 0.1 < travelled < 0.25
    assert math.atan2(odo.y - 2.0, odo.x - 1.0) == pytest.approx(0.5, abs=0.05)


def test_an_unregistered_topic_kills_the_listener(emulator, bench):
    bench.tick(3, send=(BodyVelocityCommand(0, 0.2, 0.0, 0.0),))
    bench.write(encode_packet(235, bytes(4)))        # what encode_for_pico would refuse (Q3)
    ticks = bench.tick(40)
    assert emulator.fault is not None and "235" in emulator.fault
    assert not ticks[-1] and not emulator.comms_ok  # timesyncs ignored: the watchdog tripped
    assert emulator.sim.drivetrain.duty == [0.0, 0.0]


def test_a_false_header_longer_than_the_rx_fifo_hangs_the_listener(emulator, bench):
    n = 600
    bench.write(bytes((0xFF, 0xFE, n & 0xFF, n >> 8, length_checksum(n), 0xC9, 0x00)))
    bench.tick(40)
    assert emulator.fault is not None and "RX FIFO" in emulator.fault
    assert not emulator.comms_ok


def test_a_header_split_across_writes_is_lost(emulator, bench):
    """Q4: write each packet with one write(). A lone 0xFF finds no header bytes behind it."""
    bench.syncing = False
    packet = encode_for_pico(Timesync(EPOCH_US))
    bench.write(packet[:1])
    bench.tick(1)
    bench.write(packet[1:])
    bench.tick(1)
    assert emulator.stats.timesyncs == 0 and emulator.stats.rx_bad_header == 1
    bench.write(packet)
    bench.tick(1)
    assert emulator.stats.timesyncs == 1


def test_1200_baud_reboots_the_pico_into_its_bootloader(emulator, bench):
    assert bench.tick(2)[-1]
    bench.ser.baudrate = 1200
    ticks = bench.tick(30)
    assert emulator.in_bootloader and not any(ticks)


def test_a_host_that_stops_reading_loses_packets_not_the_emulator(emulator, bench):
    bench.tick(1)
    for i in range(120):                               # 4.8 s of telemetry, never read
        if i % 10 == 0:
            bench.ser.write(encode_for_pico(Timesync(EPOCH_US + emulator.pico_time_us)))
            emulator.step_once(input_timeout=1.0)
        else:
            emulator.step_once()
    assert emulator.stats.packets_dropped > 0 and emulator.comms_ok
    bench.ser.reset_input_buffer()
    bench.decoder = StreamDecoder()
    ticks = bench.tick(3)
    assert all(len(t) >= TICK_PACKETS for t in ticks)
    assert [m.TOPIC_ID for m in ticks[-1][-TICK_PACKETS:]] == list(TELEMETRY_ORDER)


def test_lidar_revolutions_go_to_every_subscriber(emulator, bench):
    first, second = emulator.subscribe_scans(), emulator.subscribe_scans()
    bench.tick(25)                                     # 1 s at ~6.8 revolutions per second
    scans = [first.get_nowait() for _ in range(first.qsize())]
    assert 5 <= len(scans) <= 8 and second.qsize() == len(scans)
    assert all(len(s.ranges) > 200 for s in scans)

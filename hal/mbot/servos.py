"""Forklift servo drivers behind one small interface, `ServoBus`.

Angles are radians in each servo's own frame, 0 at the centre of its travel, positive the way the
servo counts up. Which way the fork moves, the flipped mount and the horn offsets belong to
`hal.forklift.ForkliftConfig`; `ForkliftServos` joins the two (height [m] <-> servo angles).

* `DynamixelBus`: Dynamixel smart servos over Protocol 2.0 through the official `dynamixel_sdk`
  (the ROB550 forklift: two XL320, or XL330-M288 / XL430-W250, on the Pi's `/dev/ttyAMA0` at
  1 Mbit/s, half duplex with the direction on GPIO18: low = transmit, high = receive).
* `PwmServoBus`: hobby servos driven by pulse width through Linux sysfs PWM
  (`/sys/class/pwm/pwmchipN/pwmM/{period,duty_cycle,enable}`, nanoseconds). No feedback.

    bus = DynamixelBus("/dev/ttyAMA0", [DynamixelServo(1, "XL320"), DynamixelServo(2, "XL320")],
                       direction=GpiodDirection(line=18))
    fork = ForkliftServos(bus, ForkliftConfig())
    with bus:                        # connect() pings every servo, close() releases the port
        bus.set_torque(True)
        fork.command(0.05)           # [m] -> one goal angle per servo, flipped one mirrored
        fork.height()                # [m] from the present positions

Control-table addresses are the Robotis e-manual's (emanual.robotis.com, dxl/x/xl320,
dxl/x/xl330-m288, dxl/x/xl430-w250).
"""

from __future__ import annotations

import abc
import difflib
import math
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from ..forklift import ForkliftConfig
from ..robot import HalError


class ServoError(HalError):
    """A servo that does not answer, refuses a command, or a command out of its range."""


class ServoBus(abc.ABC):
    """The forklift's servos, in a fixed order (the order of `ForkliftConfig.servos`).

    Lifecycle: built with no hardware touched; `connect()` opens the bus and checks every servo is
    there; `close()` releases it (idempotent) and leaves the servos as they are: a fork holding a
    crate keeps holding it unless the caller turns the torque off first.
    """

    #: Whether `read_angles` measures (True) or only reports what was commanded.
    has_feedback: bool = True

    @property
    @abc.abstractmethod
    def count(self) -> int:
        """How many servos."""

    @abc.abstractmethod
    def connect(self) -> None:
        """Open the bus and check every servo; raises ServoError naming the one that fails."""

    @abc.abstractmethod
    def set_angles(self, angles: Sequence[float]) -> None:
        """Goal angle [rad] per servo. Every angle is checked before anything is sent."""

    @abc.abstractmethod
    def read_angles(self) -> tuple[float, ...]:
        """Present angle [rad] per servo."""

    @abc.abstractmethod
    def set_torque(self, on: bool) -> None:
        """Hold position (True) or go limp (False), all servos."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the bus. Safe to call twice."""

    def __enter__(self) -> "ServoBus":
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _check_count(self, angles: Sequence[float]) -> list[float]:
        values = [float(a) for a in angles]
        if len(values) != self.count:
            raise ServoError(f"expected {self.count} servo angles, got {len(values)}")
        return values


# --- Dynamixel ------------------------------------------------------------------------------

@dataclass(frozen=True)
class DynamixelModel:
    """One model's control table (addresses, sizes [bytes]) and position scale.

    Positions are ticks `0..max_position`; `center` is the tick at angle 0 and `ticks_per_rad` the
    scale. The speed register limits how fast the servo moves to a goal, in `speed_unit` [rpm] per
    count (0 means "as fast as it can" on both families).
    """

    name: str
    model_number: int
    torque_enable: int
    goal_position: int
    present_position: int
    position_bytes: int
    max_position: int
    center: int
    ticks_per_rad: float
    speed_address: int
    speed_bytes: int
    speed_unit: float
    speed_max: int
    mode_address: int
    position_modes: tuple[int, ...]

    def to_ticks(self, angle: float) -> int:
        """Goal ticks for `angle` [rad], or ServoError when outside the model's travel."""
        if not math.isfinite(angle):
            raise ServoError(f"{self.name}: angle {angle!r} is not a number")
        ticks = round(self.center + angle * self.ticks_per_rad)
        if not 0 <= ticks <= self.max_position:
            lo, hi = self.to_angle(0), self.to_angle(self.max_position)
            raise ServoError(f"{self.name}: angle {angle:.3f} rad is outside its travel {lo:.3f}..{hi:.3f} rad")
        return ticks

    def to_angle(self, ticks: int) -> float:
        """The angle [rad] of a position in ticks."""
        return (ticks - self.center) / self.ticks_per_rad

    def speed_counts(self, speed: float) -> int:
        """Speed-register counts for `speed` [rad/s] (at least 1: 0 would mean unlimited)."""
        rpm = abs(speed) * 60.0 / (2.0 * math.pi)
        return max(1, min(self.speed_max, round(rpm / self.speed_unit)))


def _x_series(name: str, model_number: int) -> DynamixelModel:
    # XL330-M288 and XL430-W250 share the X-series RAM table: 4096 ticks per turn, 2048 = centre.
    return DynamixelModel(name, model_number, torque_enable=64, goal_position=116, present_position=132,
                          position_bytes=4, max_position=4095, center=2048, ticks_per_rad=4096 / (2 * math.pi),
                          speed_address=112, speed_bytes=4, speed_unit=0.229, speed_max=32767,
                          mode_address=11, position_modes=(3, 4, 5))


#: Models by name. XL320: 0..1023 over 300 degrees (0.29 deg per tick), 512 = centre; "Moving
#: Speed" (32) in 0.111 rpm; "Control Mode" (11) 2 = joint. X series: "Profile Velocity" (112) in
#: 0.229 rpm; "Operating Mode" (11) 3 position, 4 extended position, 5 current-based position.
MODELS: dict[str, DynamixelModel] = {
    "XL320": DynamixelModel("XL320", 350, torque_enable=24, goal_position=30, present_position=37,
                            position_bytes=2, max_position=1023, center=512,
                            ticks_per_rad=1023 / math.radians(300.0), speed_address=32, speed_bytes=2,
                            speed_unit=0.111, speed_max=1023, mode_address=11, position_modes=(2,)),
    "XL330-M288": _x_series("XL330-M288", 1200),
    "XL430-W250": _x_series("XL430-W250", 1060),
}

_BY_NUMBER = {m.model_number: m.name for m in MODELS.values()}


@dataclass(frozen=True)
class DynamixelServo:
    """One servo on the bus: its id (0..252) and model name (a key of MODELS)."""

    id: int
    model: str = "XL320"

    def __post_init__(self):
        if not (isinstance(self.id, int) and 0 <= self.id <= 252):
            raise ServoError(f"Dynamixel id must be an integer 0..252, got {self.id!r}")
        if self.model not in MODELS:
            hint = difflib.get_close_matches(str(self.model), MODELS, n=1)
            suggestion = f" (did you mean '{hint[0]}'?)" if hint else ""
            raise ServoError(f"unknown Dynamixel model '{self.model}'{suggestion}; models: {', '.join(MODELS)}")

    @property
    def table(self) -> DynamixelModel:
        return MODELS[self.model]


class DirectionLine(abc.ABC):
    """The half-duplex direction line of a UART-to-Dynamixel board (not needed with a U2D2,
    which switches by itself). `set_transmit(True)` before a packet goes out, False after."""

    def open(self) -> None:
        """Acquire the line, left in receive."""

    @abc.abstractmethod
    def set_transmit(self, transmit: bool) -> None:
        """Drive the line to transmit (True) or receive (False)."""

    def close(self) -> None:
        """Release the line."""


class GpiodDirection(DirectionLine):
    """A GPIO line through libgpiod's Python bindings (the `gpiod` package, v2 API), as on the
    MBot: BCM line 18, low = transmit, high = receive. On a Pi 5 the header's lines are on
    `/dev/gpiochip0` with current kernels (`gpiochip4` on early ones; `gpioinfo` tells)."""

    def __init__(self, line: int = 18, chip: str = "/dev/gpiochip0", transmit_high: bool = False):
        self.line, self.chip, self.transmit_high = line, chip, transmit_high
        self._request: Any = None               # the gpiod line request, while open

    def open(self) -> None:
        try:
            import gpiod
            from gpiod.line import Direction, Value
        except ImportError as e:
            raise ServoError("the servo direction line needs the 'gpiod' package (pip install gpiod)") from e
        self._levels = {True: Value.ACTIVE if self.transmit_high else Value.INACTIVE,
                        False: Value.INACTIVE if self.transmit_high else Value.ACTIVE}
        try:
            self._request = gpiod.request_lines(self.chip, consumer="botlab-servos", config={
                self.line: gpiod.LineSettings(direction=Direction.OUTPUT, output_value=self._levels[False])})
        except OSError as e:
            raise ServoError(f"cannot claim GPIO line {self.line} on {self.chip}: {e.strerror or e}") from e

    def set_transmit(self, transmit: bool) -> None:
        self._request.set_value(self.line, self._levels[bool(transmit)])

    def close(self) -> None:
        if self._request is not None:
            self._request.release()
            self._request = None


def _port_handler(port: str, direction: DirectionLine | None, reply_timeout: float | None):
    """The SDK's PortHandler, switching `direction` around every write when there is one, and
    waiting at least `reply_timeout` [s] for a status packet when given."""
    from dynamixel_sdk import PortHandler

    class HalfDuplexPort(PortHandler):
        def setPacketTimeout(self, packet_length):
            super().setPacketTimeout(packet_length)
            if reply_timeout is not None:     # the SDK counts in milliseconds
                self.packet_timeout = max(self.packet_timeout, reply_timeout * 1000.0)

        def writePort(self, packet):
            if direction is None:
                return super().writePort(packet)
            direction.set_transmit(True)
            try:
                written = self.ser.write(bytes(packet))
                # tcdrain: return only once the UART has shifted the last byte out, so the line
                # is turned round before the servo answers (after its return delay, 500 us default).
                self.ser.flush()
            finally:
                direction.set_transmit(False)
            return written

    return HalfDuplexPort(port)


class DynamixelBus(ServoBus):
    """Dynamixel servos (Protocol 2.0) on one serial port.

    `port` e.g. "/dev/ttyAMA0"; `baudrate` [bit/s] as set in the servos (1 Mbit/s on the MBot);
    `direction` the half-duplex direction line, None when the adapter switches by itself;
    `max_speed` [rad/s] written to each servo's speed register on connect (None leaves it);
    `sync_write` sends the goals of same-model servos in one Sync Write packet (they start
    together; the packet gets no reply), else one Write per servo, each acknowledged;
    `reply_timeout` [s] the least time to wait for a servo's answer (None: the SDK's estimate,
    about 34 ms at 1 Mbit/s; more helps a heavily loaded host).
    """

    has_feedback = True

    def __init__(self, port: str = "/dev/ttyAMA0",
                 servos: Sequence[DynamixelServo] = (DynamixelServo(1), DynamixelServo(2)),
                 baudrate: int = 1_000_000, direction: DirectionLine | None = None, max_speed: float | None = None,
                 sync_write: bool = True, reply_timeout: float | None = None):
        self.port_name, self.baudrate = str(port), int(baudrate)
        self.servos = tuple(servos)
        if not self.servos:
            raise ServoError("a Dynamixel bus needs at least one servo")
        ids = [s.id for s in self.servos]
        if len(set(ids)) != len(ids):
            raise ServoError(f"Dynamixel ids must differ on one bus, got {ids}")
        if max_speed is not None and not (math.isfinite(max_speed) and max_speed > 0):
            raise ServoError(f"max_speed must be > 0 rad/s, got {max_speed!r}")
        if reply_timeout is not None and not reply_timeout > 0:
            raise ServoError(f"reply_timeout must be > 0 s, got {reply_timeout!r}")
        self.direction, self.max_speed, self.sync_write = direction, max_speed, bool(sync_write)
        self.reply_timeout = reply_timeout
        self._port: Any = None                  # dynamixel_sdk's PortHandler and PacketHandler, while open
        self._packet: Any = None
        self._lock = threading.Lock()

    @property
    def count(self) -> int:
        return len(self.servos)

    @property
    def connected(self) -> bool:
        return self._port is not None

    def connect(self) -> None:
        from dynamixel_sdk import PacketHandler
        from serial import SerialException

        if self._port is not None:
            return
        if self.direction is not None:
            self.direction.open()
        port = _port_handler(self.port_name, self.direction, self.reply_timeout)
        try:
            ok = port.setBaudRate(self.baudrate)       # opens the port at that rate
        except (SerialException, OSError) as e:
            self._release_direction()
            raise ServoError(f"cannot open the servo port {self.port_name}: {e}") from e
        if not ok:
            self._release_direction()
            raise ServoError(f"dynamixel_sdk does not support {self.baudrate} baud on {self.port_name}")
        self._port, self._packet = port, PacketHandler(2.0)
        try:
            for servo in self.servos:
                self._check_servo(servo)
            if self.max_speed is not None:
                for servo in self.servos:
                    t = servo.table
                    self._write(servo, t.speed_address, t.speed_bytes, t.speed_counts(self.max_speed))
        except BaseException:
            self.close()
            raise

    def _check_servo(self, servo: DynamixelServo) -> None:
        model_number, result, error = self._packet.ping(self._port, servo.id)
        if result != 0:
            raise ServoError(f"Dynamixel servo id {servo.id} does not answer on {self.port_name} at "
                             f"{self.baudrate} baud ({self._packet.getTxRxResult(result)}); check its id, "
                             "baud rate, power and the half-duplex direction line")
        if model_number != servo.table.model_number:
            found = _BY_NUMBER.get(model_number, "an unknown model")
            raise ServoError(f"Dynamixel servo id {servo.id} on {self.port_name} is model {model_number} ({found}), "
                             f"configured as {servo.model} ({servo.table.model_number})")
        mode = self._read(servo, servo.table.mode_address, 1)
        if mode not in servo.table.position_modes:
            raise ServoError(f"Dynamixel servo id {servo.id} ({servo.model}) on {self.port_name} is in mode {mode} at "
                             f"address {servo.table.mode_address}, not a position mode {servo.table.position_modes}")

    def set_angles(self, angles: Sequence[float]) -> None:
        values = self._check_count(angles)
        ticks = []
        for servo, angle in zip(self.servos, values):
            try:
                ticks.append(servo.table.to_ticks(angle))
            except ServoError as e:
                raise ServoError(f"servo id {servo.id}: {e}") from None
        self._require()
        models = {s.model for s in self.servos}
        if self.sync_write and self.count > 1 and len(models) == 1:
            self._sync_write_goals(ticks)
        else:
            for servo, tick in zip(self.servos, ticks):
                self._write(servo, servo.table.goal_position, servo.table.position_bytes, tick)

    def _sync_write_goals(self, ticks: list[int]) -> None:
        from dynamixel_sdk import GroupSyncWrite

        table = self.servos[0].table
        group = GroupSyncWrite(self._port, self._packet, table.goal_position, table.position_bytes)
        for servo, tick in zip(self.servos, ticks):
            group.addParam(servo.id, list(int(tick).to_bytes(table.position_bytes, "little")))
        with self._lock:
            result = group.txPacket()
        if result != 0:
            raise ServoError(f"sync write of goal positions on {self.port_name} failed: "
                             f"{self._packet.getTxRxResult(result)}")

    def read_angles(self) -> tuple[float, ...]:
        self._require()
        out = []
        for servo in self.servos:
            t = servo.table
            raw = self._read(servo, t.present_position, t.position_bytes)
            if t.position_bytes == 4 and raw >= 2 ** 31:      # X series: signed 32-bit
                raw -= 2 ** 32
            out.append(t.to_angle(raw))
        return tuple(out)

    def set_torque(self, on: bool) -> None:
        self._require()
        for servo in self.servos:
            self._write(servo, servo.table.torque_enable, 1, 1 if on else 0)

    def close(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            port.closePort()
        self._release_direction()

    # --- transactions -----------------------------------------------------------------------
    def _require(self) -> None:
        if self._port is None:
            raise ServoError(f"servo bus {self.port_name} is not connected")

    def _read(self, servo: DynamixelServo, address: int, size: int) -> int:
        with self._lock:
            data, result, error = self._packet.readTxRx(self._port, servo.id, address, size)
        self._raise_on_failure(servo, f"read of {size} bytes at address {address}", result, error)
        return int.from_bytes(bytes(data), "little")

    def _write(self, servo: DynamixelServo, address: int, size: int, value: int) -> None:
        payload = list(int(value).to_bytes(size, "little"))
        with self._lock:
            result, error = self._packet.writeTxRx(self._port, servo.id, address, size, payload)
        self._raise_on_failure(servo, f"write of {value} at address {address}", result, error)

    def _raise_on_failure(self, servo: DynamixelServo, what: str, result: int, error: int) -> None:
        if result != 0:
            raise ServoError(f"servo id {servo.id} on {self.port_name}: {what} failed: "
                             f"{self._packet.getTxRxResult(result)}")
        if error & 0x7F:       # bit 7 is the hardware-alert flag, reported but not a refusal
            raise ServoError(f"servo id {servo.id} on {self.port_name} refused the {what}: "
                             f"{self._packet.getRxPacketError(error)}")

    def _release_direction(self) -> None:
        if self.direction is not None:
            self.direction.close()


# --- hobby PWM servos -----------------------------------------------------------------------

#: Pulse widths [us] a hobby servo channel accepts at all (as the MBot firmware's servo library).
PULSE_LIMITS_US = (0.0, 2500.0)


@dataclass(frozen=True)
class PwmServo:
    """A hobby servo on sysfs PWM channel `pwmchip{chip}/pwm{channel}`.

    The pulse width is `center_us + angle * us_per_rad` [us] (a negative scale reverses it),
    allowed within `min_us..max_us` (nominal 1000..2000, at most 0..2500). The default scale puts
    1000..2000 us at -45..+45 degrees, a common hobby servo; measure yours.
    """

    chip: int = 0
    channel: int = 0
    center_us: float = 1500.0
    us_per_rad: float = 1000.0 / (math.pi / 2)
    min_us: float = 1000.0
    max_us: float = 2000.0

    def __post_init__(self):
        lo, hi = PULSE_LIMITS_US
        if not lo <= self.min_us < self.max_us <= hi:
            raise ServoError(f"PWM servo pulse range must lie in {lo:g}..{hi:g} us with min < max, "
                             f"got {self.min_us:g}..{self.max_us:g}")
        if not (math.isfinite(self.us_per_rad) and self.us_per_rad != 0):
            raise ServoError(f"PWM servo us_per_rad must be a non-zero number, got {self.us_per_rad!r}")

    @property
    def name(self) -> str:
        return f"pwmchip{self.chip}/pwm{self.channel}"

    def pulse_us(self, angle: float) -> float:
        """Pulse width [us] for `angle` [rad], or ServoError outside min_us..max_us."""
        pulse = self.center_us + float(angle) * self.us_per_rad
        if not (math.isfinite(pulse) and self.min_us - 1e-9 <= pulse <= self.max_us + 1e-9):
            raise ServoError(f"{self.name}: angle {angle!r} rad needs a {pulse:g} us pulse, outside "
                             f"{self.min_us:g}..{self.max_us:g} us")
        return pulse

    def angle(self, pulse_us: float) -> float:
        """The angle [rad] a pulse width [us] commands."""
        return (pulse_us - self.center_us) / self.us_per_rad


class PwmServoBus(ServoBus):
    """Hobby servos through Linux sysfs PWM (`sysfs_root`, injectable for tests), at
    `frequency` [Hz] (100 Hz as the MBot firmware, 50 Hz for many servos).

    No feedback: `read_angles` reads back the pulse now configured. `set_torque(True)` enables
    the pulses, False disables them (the servo goes limp). `connect()` exports channels as needed
    and sets the period without disturbing a pulse already running (a fork left holding).
    """

    has_feedback = False

    def __init__(self, servos: Sequence[PwmServo], frequency: float = 100.0,
                 sysfs_root: str | os.PathLike = "/sys/class/pwm", export_timeout: float = 1.0):
        self.servos = tuple(servos)
        if not self.servos:
            raise ServoError("a PWM servo bus needs at least one servo")
        if not (math.isfinite(frequency) and 0 < frequency <= 1000):
            raise ServoError(f"PWM servo frequency must be in (0, 1000] Hz, got {frequency!r}")
        self.period_ns = round(1e9 / frequency)
        if PULSE_LIMITS_US[1] * 1000 > self.period_ns:
            raise ServoError(f"a {frequency:g} Hz period ({self.period_ns} ns) is shorter than a "
                             f"{PULSE_LIMITS_US[1]:g} us pulse")
        self.root, self.export_timeout = Path(sysfs_root), float(export_timeout)
        self._connected = False

    @property
    def count(self) -> int:
        return len(self.servos)

    def _dir(self, servo: PwmServo) -> Path:
        return self.root / f"pwmchip{servo.chip}" / f"pwm{servo.channel}"

    def connect(self) -> None:
        for servo in self.servos:
            self._export(servo)
            d = self._dir(servo)
            period = self._read_int(d / "period")
            if period != self.period_ns:
                # The kernel refuses a period shorter than the duty cycle: clear a longer one first.
                if self._read_int(d / "duty_cycle") > self.period_ns:
                    self._write(d / "duty_cycle", 0)
                self._write(d / "period", self.period_ns)
        self._connected = True

    def _export(self, servo: PwmServo) -> None:
        chip = self.root / f"pwmchip{servo.chip}"
        if not chip.is_dir():
            raise ServoError(f"no PWM chip {chip} (is the PWM overlay enabled?)")
        d = self._dir(servo)
        if d.is_dir():
            return
        self._write(chip / "export", servo.channel)
        # The channel directory appears, and udev makes it writable, a moment after the export.
        deadline = time.monotonic() + self.export_timeout
        while not (d.is_dir() and os.access(d / "period", os.W_OK)):
            if time.monotonic() > deadline:
                raise ServoError(f"{d} did not appear (or is not writable) {self.export_timeout:g} s after export")
            time.sleep(0.01)

    def set_angles(self, angles: Sequence[float]) -> None:
        values = self._check_count(angles)
        pulses = [s.pulse_us(a) for s, a in zip(self.servos, values)]
        self._require()
        for servo, pulse in zip(self.servos, pulses):
            self._write(self._dir(servo) / "duty_cycle", round(pulse * 1000))

    def read_angles(self) -> tuple[float, ...]:
        self._require()
        out = []
        for servo in self.servos:
            duty = self._read_int(self._dir(servo) / "duty_cycle")
            if duty <= 0:
                raise ServoError(f"{servo.name}: no pulse has been commanded yet")
            out.append(servo.angle(duty / 1000.0))
        return tuple(out)

    def set_torque(self, on: bool) -> None:
        self._require()
        for servo in self.servos:
            self._write(self._dir(servo) / "enable", 1 if on else 0)

    def close(self) -> None:
        self._connected = False   # nothing held open; channels stay exported and as they are

    def _require(self) -> None:
        if not self._connected:
            raise ServoError("PWM servo bus is not connected")

    @staticmethod
    def _write(path: Path, value: int) -> None:
        try:
            with open(path, "w") as f:
                f.write(f"{int(value)}\n")
        except OSError as e:
            raise ServoError(f"cannot write {value} to {path}: {e.strerror or e}") from e

    @staticmethod
    def _read_int(path: Path) -> int:
        try:
            return int(path.read_text().strip() or 0)
        except (OSError, ValueError) as e:
            raise ServoError(f"cannot read {path}: {e}") from e


# --- the fork -------------------------------------------------------------------------------

class ForkliftServos:
    """The fork height [m] on a ServoBus, through a ForkliftConfig (linkage table, per-servo
    direction and offset). The caller owns time: rate-limit targets with `config.rate_limited`."""

    def __init__(self, bus: ServoBus, config: ForkliftConfig):
        if bus.count != len(config.servos):
            raise ServoError(f"the forklift configuration has {len(config.servos)} servos, the bus {bus.count}")
        self.bus, self.config = bus, config

    def command(self, height: float) -> tuple[float, ...]:
        """Send the servo angles [rad] for fork `height` [m] (ForkliftError if out of range)."""
        angles = self.config.servo_angles(height)
        self.bus.set_angles(angles)
        return angles

    def height(self) -> float:
        """The fork height [m] from the servos' present angles (commanded ones without feedback)."""
        return self.config.height_from_servo_angles(self.bus.read_angles())

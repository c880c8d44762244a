"""Forklift servo drivers against real bytes.

Dynamixel: a small emulated bus on a pseudo-terminal parses Protocol 2.0 instruction packets and
answers status packets; `dynamixel_sdk` opens the pty's path as it would /dev/ttyAMA0. The
emulator's CRC is written here from the e-manual's definition (CRC-16, polynomial 0x8005, initial
value 0, not reflected), independently of the SDK, and checked against the e-manual's example
packets. `PortHandler.setBaudRate(1000000)` works on a Linux pty (termios accepts B1000000 and
reads it back), so the tests run at the MBot's real rate.

PWM: a temporary directory laid out like /sys/class/pwm.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import select
import threading
import tty

import pytest

from botlab.hal.forklift import ForkliftConfig, ForkliftError
from botlab.hal.mbot.servos import (DirectionLine, DynamixelBus, DynamixelServo, ForkliftServos, PwmServo, PwmServoBus,
                             ServoError)

HEADER = b"\xff\xff\xfd\x00"


def crc16(data: bytes) -> int:
    """Dynamixel Protocol 2.0 CRC: CRC-16 with polynomial 0x8005, initial value 0, MSB first."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


@pytest.mark.parametrize("hex_packet", [
    "FF FF FD 00 01 03 00 01 19 4E",                     # Ping, id 1
    "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D",          # its status: model 1030, firmware 38
    "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15",          # Read 4 bytes at 132
    "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89",    # Write 512 to 116
    "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87",   # Sync Write
])
def test_emulator_crc_matches_the_e_manual_examples(hex_packet):
    packet = bytes.fromhex(hex_packet)
    assert crc16(packet[:-2]) == int.from_bytes(packet[-2:], "little")


def stuff(body: bytes) -> bytes:
    """Byte stuffing: FF FF FD -> FF FF FD FD (from the instruction field on)."""
    out = bytearray()
    for b in body:
        out.append(b)
        if out[-3:] == b"\xff\xff\xfd":
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def test_emulator_byte_stuffing_round_trips():
    assert stuff(b"\x03\xff\xff\xfd\x01") == b"\x03\xff\xff\xfd\xfd\x01"
    assert unstuff(stuff(b"\xff\xff\xfd\xff\xff\xfd")) == b"\xff\xff\xfd\xff\xff\xfd"


#: The emulator's own control tables (e-manual addresses): model number, goal, present, size,
#: torque enable, and the position-control mode value at address 11.
TABLES = {"XL320": (350, 30, 37, 2, 24, 2), "XL330-M288": (1200, 116, 132, 4, 64, 3)}


class DynamixelEmulator:
    """Servos (id -> model) behind a pty. A servo with torque on reaches its goal at once.

    The servos run in a child process: the SDK busy-waits for a reply holding the GIL, so an
    emulator thread in the test process could miss the SDK's ~34 ms reply timeout on a loaded
    machine. The test reads and changes the servos' memory over a pipe.
    """

    def __init__(self, servos: dict[int, str]):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.models = dict(servos)
        self._ctrl, child_end = multiprocessing.Pipe()
        wire = _Wire(self.master, self.models, child_end)
        self._process = multiprocessing.get_context("fork").Process(target=wire.serve, daemon=True)
        self._process.start()
        child_end.close()

    def _call(self, *request):
        self._ctrl.send(request)
        return self._ctrl.recv()

    def close(self):
        self._call("stop")
        self._process.join(timeout=2)
        self._ctrl.close()
        os.close(self.master)
        os.close(self.slave)

    @property
    def received(self) -> list[bytes]:
        """Every instruction packet the servos got, as sent on the wire."""
        return self._call("received")

    def peek(self, sid: int, address: int, size: int) -> int:
        return int.from_bytes(self._call("peek", sid, address, size), "little")

    def poke(self, sid: int, address: int, value: int, size: int):
        self._call("poke", sid, address, value.to_bytes(size, "little"))

    def field(self, sid: int, which: str) -> int:
        _, goal, present, size, torque, _ = TABLES[self.models[sid]]
        address, n = {"goal": (goal, size), "present": (present, size), "torque": (torque, 1)}[which]
        return self.peek(sid, address, n)

    def instructions(self, code: int) -> list[bytes]:
        return [p for p in self.received if p[7] == code]

    def wait_for(self, code: int, count: int = 1, timeout: float = 1.0) -> list[bytes]:
        """The packets of instruction `code` once `count` have arrived (a Sync Write gets no
        reply, so the driver returns before the emulator has read it)."""
        pause = threading.Event()
        for _ in range(int(timeout / 0.005)):
            if len(self.instructions(code)) >= count:
                break
            pause.wait(0.005)
        return self.instructions(code)


class _Wire:
    """The emulator's child process: the servos' memory, the pty and the control pipe."""

    def __init__(self, master: int, models: dict[int, str], ctrl):
        self.master, self.models, self.ctrl = master, models, ctrl
        self.memory = {}
        for sid, model in models.items():
            mem = bytearray(256)
            number, _, _, _, _, mode = TABLES[model]
            mem[0:2] = number.to_bytes(2, "little")
            mem[11] = mode
            self.memory[sid] = mem
        self.received: list[bytes] = []

    def serve(self):
        buf = bytearray()
        while True:
            ready, _, _ = select.select([self.master, self.ctrl], [], [], 1.0)
            if self.ctrl in ready:
                request = self.ctrl.recv()
                if request[0] == "stop":
                    self.ctrl.send(None)
                    return
                if request[0] == "received":
                    self.ctrl.send(list(self.received))
                elif request[0] == "peek":
                    _, sid, address, size = request
                    self.ctrl.send(bytes(self.memory[sid][address:address + size]))
                elif request[0] == "poke":
                    _, sid, address, data = request
                    self.memory[sid][address:address + len(data)] = data
                    self.ctrl.send(None)
            if self.master not in ready:
                continue
            buf += os.read(self.master, 4096)
            while True:
                start = buf.find(HEADER)
                if start < 0 or len(buf) < start + 7:
                    break
                del buf[:start]
                total = 7 + int.from_bytes(buf[5:7], "little")
                if len(buf) < total:
                    break
                packet = bytes(buf[:total])
                del buf[:total]
                if crc16(packet[:-2]) != int.from_bytes(packet[-2:], "little"):
                    continue                     # a real servo ignores a corrupt packet
                # Update the table and the record before answering, so that a test that has
                # its reply sees both.
                reply = self._handle(packet[4], packet[7], unstuff(packet[8:-2]))
                self.received.append(packet)
                if reply:
                    os.write(self.master, reply)

    @staticmethod
    def _status(sid: int, error: int = 0, params: bytes = b"") -> bytes:
        body = stuff(bytes([0x55, error]) + params)
        packet = HEADER + bytes([sid]) + (len(body) + 2).to_bytes(2, "little") + body
        return packet + crc16(packet).to_bytes(2, "little")

    def _store(self, sid: int, address: int, data: bytes):
        mem = self.memory[sid]
        mem[address:address + len(data)] = data
        _, goal, present, size, torque, _ = TABLES[self.models[sid]]
        if mem[torque] and address <= goal < address + len(data):
            mem[present:present + size] = mem[goal:goal + size]

    def _handle(self, sid: int, instruction: int, params: bytes) -> bytes | None:
        """Apply one instruction; the status packet to answer, or None."""
        if instruction == 0x83 and sid == 0xFE:                      # Sync Write: no reply
            address, n = int.from_bytes(params[0:2], "little"), int.from_bytes(params[2:4], "little")
            for i in range(4, len(params), n + 1):
                if params[i] in self.memory:
                    self._store(params[i], address, params[i + 1:i + 1 + n])
            return None
        if sid not in self.memory:
            return None                                             # nobody home: silence
        if instruction == 0x01:                                      # Ping: model number, firmware
            return self._status(sid, params=bytes(self.memory[sid][0:2]) + b"\x2a")
        if instruction == 0x02:                                      # Read
            address, n = int.from_bytes(params[0:2], "little"), int.from_bytes(params[2:4], "little")
            return self._status(sid, params=bytes(self.memory[sid][address:address + n]))
        if instruction == 0x03:                                      # Write
            self._store(sid, int.from_bytes(params[0:2], "little"), params[2:])
            return self._status(sid)
        return self._status(sid, error=0x02)                         # instruction error



class RecordingDirection(DirectionLine):
    def __init__(self):
        self.events = []

    def open(self):
        self.events.append("open")

    def set_transmit(self, transmit):
        self.events.append("tx" if transmit else "rx")

    def close(self):
        self.events.append("close")


@pytest.fixture
def emulator(request):
    emu = DynamixelEmulator(getattr(request, "param", {1: "XL320", 2: "XL320"}))
    yield emu
    emu.close()


def sync_write_packet(address: int, size: int, blocks: list[tuple[int, int]]) -> bytes:
    """The expected Sync Write packet, built by hand from the e-manual's layout."""
    params = address.to_bytes(2, "little") + size.to_bytes(2, "little")
    for sid, value in blocks:
        params += bytes([sid]) + value.to_bytes(size, "little")
    body = bytes([0x83]) + params
    packet = HEADER + b"\xfe" + (len(body) + 2).to_bytes(2, "little") + body
    return packet + crc16(packet).to_bytes(2, "little")


# --- Dynamixel ------------------------------------------------------------------------------

#: Time for the emulator's answer [s]: the SDK's own estimate (about 34 ms) can pass on a
#: loaded test machine before the emulator process is scheduled.
REPLY_TIMEOUT = 0.3


def bus_on(emulator, servos, **options) -> DynamixelBus:
    return DynamixelBus(emulator.path, servos, reply_timeout=REPLY_TIMEOUT, **options)


def test_connect_pings_every_servo_and_a_missing_id_is_named_with_the_port(emulator):
    bus = bus_on(emulator, [DynamixelServo(1), DynamixelServo(3)])
    with pytest.raises(ServoError, match=rf"id 3 does not answer on {emulator.path} at 1000000 baud"):
        bus.connect()
    assert not bus.connected
    pings = emulator.instructions(0x01)
    assert pings[0] == bytes.fromhex("FF FF FD 00 01 03 00 01 19 4E")   # the e-manual's ping, byte for byte
    assert [p[4] for p in pings] == [1, 3]


def test_a_wrong_model_or_mode_is_refused_on_connect(emulator):
    with pytest.raises(ServoError, match=r"id 2 .* is model 350 \(XL320\), configured as XL330-M288"):
        bus_on(emulator, [DynamixelServo(1), DynamixelServo(2, "XL330-M288")]).connect()
    emulator.poke(2, 11, 1, size=1)                                   # XL320 wheel mode
    with pytest.raises(ServoError, match=r"id 2 \(XL320\).* mode 1"):
        bus_on(emulator, [DynamixelServo(1), DynamixelServo(2)]).connect()


def test_xl320_pair_gets_one_sync_write_with_the_flipped_servo_mirrored(emulator):
    config = ForkliftConfig()                      # linkage 0..pi/2 rad for 0..0.35 m; servo 2 flipped
    direction = RecordingDirection()
    with bus_on(emulator, [DynamixelServo(1), DynamixelServo(2)], direction=direction) as bus:
        fork = ForkliftServos(bus, config)
        bus.set_torque(True)
        angles = fork.command(0.175)               # linkage pi/4: servo 1 +pi/4, servo 2 -pi/4
        assert angles == pytest.approx((math.pi / 4, -math.pi / 4))
        # XL320: 512 + (pi/4) * 1023 / 300 deg = 665.45 -> 665 = 0x0299; 512 - 153.45 -> 359 = 0x0167
        assert emulator.wait_for(0x83) == [sync_write_packet(30, 2, [(1, 665), (2, 359)])]
        assert emulator.instructions(0x83)[0][7:-2] == bytes.fromhex("83 1E 00 02 00 01 99 02 02 67 01")
        assert (emulator.field(1, "torque"), emulator.field(2, "torque")) == (1, 1)
        assert (emulator.field(1, "present"), emulator.field(2, "present")) == (665, 359)
        left, right = bus.read_angles()
        assert left == pytest.approx(math.pi / 4, abs=0.003) and right == pytest.approx(-math.pi / 4, abs=0.003)
        assert fork.height() == pytest.approx(0.175, abs=0.001)
    assert direction.events[0] == "open" and direction.events[-1] == "close"
    switches = direction.events[1:-1]
    assert switches == ["tx", "rx"] * (len(switches) // 2) and len(switches) // 2 == len(emulator.received)


@pytest.mark.parametrize("emulator", [{1: "XL330-M288", 2: "XL330-M288"}], indirect=True)
def test_xl330_pair_gets_four_byte_goals_and_reads_back_present_positions(emulator):
    with bus_on(emulator, [DynamixelServo(1, "XL330-M288"), DynamixelServo(2, "XL330-M288")],
                      max_speed=math.pi) as bus:
        # Profile Velocity (112): pi rad/s = 30 rpm = 131 counts of 0.229 rpm
        assert emulator.peek(1, 112, 4) == 131
        bus.set_torque(True)
        ForkliftServos(bus, ForkliftConfig()).command(0.175)
        # 2048 +- (pi/4) * 4096 / (2 pi) = 2560 (0x0A00), 1536 (0x0600)
        assert emulator.wait_for(0x83) == [sync_write_packet(116, 4, [(1, 2560), (2, 1536)])]
        emulator.poke(2, 132, 1600, size=4)                          # the servo sagged under load
        assert bus.read_angles() == pytest.approx((math.pi / 4, (1600 - 2048) * 2 * math.pi / 4096))


@pytest.mark.parametrize("emulator", [{1: "XL320", 2: "XL330-M288"}], indirect=True)
def test_mixed_models_get_one_acknowledged_write_each(emulator):
    with bus_on(emulator, [DynamixelServo(1, "XL320"), DynamixelServo(2, "XL330-M288")]) as bus:
        bus.set_angles([0.0, 0.0])
    writes = emulator.instructions(0x03)
    assert [(p[4], p[8:-2].hex(" ")) for p in writes] == [(1, "1e 00 00 02"), (2, "74 00 00 08 00 00")]
    assert emulator.instructions(0x83) == []


def test_an_angle_out_of_travel_is_refused_before_any_byte_is_sent(emulator):
    with bus_on(emulator, [DynamixelServo(1), DynamixelServo(2)]) as bus:
        sent = len(emulator.received)
        with pytest.raises(ServoError, match=r"servo id 2: XL320: angle 2\.700 rad is outside its travel"):
            bus.set_angles([0.0, 2.7])             # XL320 travel is about +-150 deg = +-2.62 rad
        with pytest.raises(ServoError, match="expected 2 servo angles"):
            bus.set_angles([0.0])
        with pytest.raises(ForkliftError, match="outside the fork's range"):
            ForkliftServos(bus, ForkliftConfig()).command(0.5)
        assert len(emulator.received) == sent
    with pytest.raises(ServoError, match="not connected"):
        bus.set_angles([0.0, 0.0])


def test_a_missing_port_is_a_clear_error(tmp_path):
    with pytest.raises(ServoError, match="cannot open the servo port .*ttyNONE"):
        DynamixelBus(str(tmp_path / "ttyNONE")).connect()


# --- PWM ------------------------------------------------------------------------------------

@pytest.fixture
def sysfs(tmp_path):
    """/sys/class/pwm with pwmchip0 exporting channel 0 (channel 1 not exported)."""
    chip = tmp_path / "pwmchip0"
    (chip / "pwm0").mkdir(parents=True)
    (chip / "export").write_text("")
    for name in ("period", "duty_cycle", "enable"):
        (chip / "pwm0" / name).write_text("0\n")
    return tmp_path


def test_pwm_servo_writes_period_duty_and_enable_in_nanoseconds(sysfs):
    channel = sysfs / "pwmchip0" / "pwm0"
    with PwmServoBus([PwmServo(chip=0, channel=0)], frequency=100.0, sysfs_root=sysfs) as bus:
        assert (channel / "period").read_text().strip() == "10000000"          # 100 Hz
        bus.set_angles([math.pi / 8])              # 1500 + (pi/8) * 1000 / (pi/2) = 1750 us
        assert (channel / "duty_cycle").read_text().strip() == "1750000"
        assert (channel / "enable").read_text().strip() == "0"                 # pulses only on torque
        bus.set_torque(True)
        assert (channel / "enable").read_text().strip() == "1"
        assert bus.read_angles() == pytest.approx((math.pi / 8,))
        with pytest.raises(ServoError, match=r"needs a 2136.* us pulse, outside 1000..2000 us"):
            bus.set_angles([1.0])
        assert (channel / "duty_cycle").read_text().strip() == "1750000"
        bus.set_torque(False)
        assert (channel / "enable").read_text().strip() == "0"


def test_pwm_mapping_is_configurable_and_limits_are_checked(sysfs):
    reversed_wide = PwmServo(center_us=1500, us_per_rad=-2000 / math.pi, min_us=500, max_us=2500)
    with PwmServoBus([reversed_wide], sysfs_root=sysfs) as bus:
        bus.set_angles([math.pi / 2])              # reversed: +90 deg -> 500 us
        assert (sysfs / "pwmchip0" / "pwm0" / "duty_cycle").read_text().strip() == "500000"
    with pytest.raises(ServoError, match="must lie in 0..2500 us"):
        PwmServo(max_us=3000)


def test_pwm_channel_is_exported_and_a_missing_one_is_named(sysfs):
    with pytest.raises(ServoError, match=r"pwmchip0/pwm1 did not appear"):
        PwmServoBus([PwmServo(channel=1)], sysfs_root=sysfs, export_timeout=0.05).connect()
    assert (sysfs / "pwmchip0" / "export").read_text() == "1\n"
    with pytest.raises(ServoError, match="no PWM chip .*pwmchip3"):
        PwmServoBus([PwmServo(chip=3)], sysfs_root=sysfs).connect()
    with pytest.raises(ServoError, match="no pulse has been commanded"):
        with PwmServoBus([PwmServo()], sysfs_root=sysfs) as bus:
            bus.read_angles()

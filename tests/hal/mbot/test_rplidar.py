"""The RPLidar A1 driver (hal.mbot.rplidar) against the spec's bytes and, over a pseudo-terminal,
against the emulated device (hal.emulator.rplidar).

Byte vectors are worked out by hand from the Slamtec protocol document (A1/A2, rev 1.1):
request `A5 cmd [size payload xor]`, descriptor `A5 5A len30|mode2 type`, sample
`quality<<2 | !S<<1 | S`, `angle_q6[6:0]<<1 | C`, `angle_q6[14:7]`, distance_q2 (little-endian).
"""

from __future__ import annotations

import math
import queue
import time
from types import SimpleNamespace

import numpy as np
import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.hal.emulator.rplidar import (
    A1_INFO, RplidarEmulator, ScanRelay, encode_revolution, queue_source, simulator_source,
)
from botlab.hal.mbot.rplidar import (
    CMD_GET_HEALTH, CMD_GET_INFO, CMD_RESET, CMD_SCAN, CMD_STOP, HEALTH_ERROR, HEALTH_WARNING, MBOT_MOUNT_YAW,
    SCAN_DESCRIPTOR, Descriptor, DeviceHealth, DeviceInfo, RevolutionAssembler, Rplidar, RplidarError,
    RplidarHealthError, RplidarTimeout, SampleParser, Samples, ScanStats, decode_samples, encode_request,
    encode_sample, encode_samples,
)

Q6_HALF_STEP = math.radians(1.0 / 128.0)     # angle quantization: 1/64 degree
Q2_HALF_STEP = 1.0 / 8000.0                  # range quantization: 1/4 mm
F32 = 2e-6                                   # float32 rounding of values up to 2 pi / 10 m

# ------------------------------------------------------------------------------ spec byte vectors


def test_requests_are_a5_then_the_command_and_payload_requests_carry_size_and_xor():
    assert encode_request(CMD_STOP) == bytes.fromhex("A5 25")
    assert encode_request(CMD_RESET) == bytes.fromhex("A5 40")
    assert encode_request(CMD_SCAN) == bytes.fromhex("A5 20")
    assert encode_request(CMD_GET_INFO) == bytes.fromhex("A5 50")
    assert encode_request(CMD_GET_HEALTH) == bytes.fromhex("A5 52")
    # SET_MOTOR_PWM 0xF0, pwm 660 = 0x0294: A5^F0^02^94^02 = C1
    assert encode_request(0xF0, bytes.fromhex("94 02")) == bytes.fromhex("A5 F0 02 94 02 C1")


def test_response_descriptors_match_the_spec():
    assert Descriptor(20, 0, 0x04).encode() == bytes.fromhex("A5 5A 14 00 00 00 04")   # GET_INFO
    assert Descriptor(3, 0, 0x06).encode() == bytes.fromhex("A5 5A 03 00 00 00 06")    # GET_HEALTH
    assert SCAN_DESCRIPTOR.encode() == bytes.fromhex("A5 5A 05 00 00 40 81")           # SCAN, multiple
    assert Descriptor.decode(bytes.fromhex("A5 5A 05 00 00 40 81")) == (5, 1, 0x81)
    with pytest.raises(RplidarError, match="not a response descriptor"):
        Descriptor.decode(bytes.fromhex("A5 25 05 00 00 40 81"))


def test_info_and_health_payloads_decode_field_by_field():
    info = DeviceInfo.decode(bytes.fromhex("18 1D 01 07") + bytes(range(16)))
    assert (info.model, info.firmware, info.hardware) == (24, (1, 29), 7)
    assert info.serial_hex == "000102030405060708090A0B0C0D0E0F"      # least significant byte first
    assert "firmware 1.29" in str(info)
    assert DeviceInfo.decode(info.encode()) == info
    health = DeviceHealth.decode(bytes.fromhex("02 34 12"))
    assert (health.status, health.error_code) == (HEALTH_ERROR, 0x1234)
    assert health.encode() == bytes.fromhex("02 34 12")


def test_standard_samples_encode_to_the_bytes_worked_out_from_the_spec():
    # S=1, quality 47, 90 deg (q6 5760 = 45 << 7), 1500 mm (q2 6000 = 0x1770)
    assert encode_sample(True, 47, 90.0, 1500.0) == bytes.fromhex("BD 01 2D 70 17")
    # S=0, quality 15, q6 23039 (the largest angle below 360 deg), no return
    assert encode_sample(False, 15, 23039 / 64, 0.0) == bytes.fromhex("3E FF B3 00 00")
    samples, ok = decode_samples(bytes.fromhex("BD 01 2D 70 17 3E FF B3 00 00"))
    assert ok.tolist() == [True, True]
    assert samples.start.tolist() == [True, False]
    assert samples.quality.tolist() == [47, 15]
    assert samples.angle_q6.tolist() == [5760, 23039]
    assert samples.distance_q2.tolist() == [6000, 0]


@pytest.mark.parametrize("bad, why", [
    ("BC 01 2D 70 17", "S and !S both 0"),
    ("BF 01 2D 70 17", "S and !S both 1"),
    ("BD 00 2D 70 17", "check bit C is 0"),
    ("BD 01 B4 70 17", "angle_q6 = 23040, 360 degrees"),
])
def test_samples_failing_their_check_bits_are_flagged(bad, why):
    _, ok = decode_samples(bytes.fromhex(bad))
    assert ok.tolist() == [False], why


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.integers(0, 63), st.integers(0, 23039), st.integers(0, 0xFFFF)),
                min_size=1, max_size=40))
def test_samples_round_trip(rows):
    start, quality, angle, dist = (np.array(col) for col in zip(*rows))
    samples, ok = decode_samples(encode_samples(start, quality, angle, dist))
    assert ok.all()
    assert samples.start.tolist() == start.tolist() and samples.quality.tolist() == quality.tolist()
    assert samples.angle_q6.tolist() == angle.tolist() and samples.distance_q2.tolist() == dist.tolist()

# ------------------------------------------------------------------------------ parser, assembler


def revolution_bytes(n: int, dist_q2=6000, quality=47) -> bytes:
    """n samples evenly round the turn, start flag on the first."""
    q6 = np.arange(n) * 23040 // n
    return encode_samples(np.arange(n) == 0, np.full(n, quality), q6, np.broadcast_to(dist_q2, (n,)))


#: A sample with its check bit cleared and no distance, then 3 zero bytes: no window inside these
#: 8 bytes passes the checks, so the parser skips exactly 8 bytes and counts one bad sample.
CORRUPT = bytes.fromhex("BE 00 2D 00 00 00 00 00")


def test_the_parser_resyncs_after_corrupt_bytes_and_counts_them():
    good = revolution_bytes(200)
    stream = good[:300] + CORRUPT + good[300:700] + b"\xAA\x00" + good[700:]   # 2 stray bytes mid-way
    stats = ScanStats()
    parser = SampleParser(stats)
    rng = np.random.default_rng(3)
    cuts = np.sort(rng.choice(len(stream), 40, replace=False))
    got = Samples.concat([parser.feed(stream[a:b]) for a, b in zip([0, *cuts], [*cuts, len(stream)])])
    want, _ = decode_samples(good)
    assert got.angle_q6.tolist() == want.angle_q6.tolist()          # every good sample, in order
    assert (stats.samples, stats.bad_samples, stats.skipped_bytes) == (200, 2, 10)


def test_the_parser_drops_a_truncated_sample_and_locks_on_again():
    good = revolution_bytes(50)
    stats = ScanStats()
    got = SampleParser(stats).feed(good[:102] + good[105:])          # sample 20 lost 3 bytes
    assert len(got) == 49 and stats.bad_samples == 1 and stats.skipped_bytes == 2


def assemble(data: bytes, chunk: int = 50, **kw) -> tuple[list, ScanStats]:
    """Feed bytes in chunks read every chunk/5 sample periods of 500 us; the scans and counters."""
    stats = ScanStats()
    parser, asm = SampleParser(stats), RevolutionAssembler(stats=stats, **kw)
    scans, utime = [], 1_000_000
    for k in range(0, len(data), chunk):
        utime += chunk // 5 * 500
        scans += asm.add(parser.feed(data[k:k + chunk]), utime)
    return scans, stats


def test_device_angles_become_ccw_robot_angles_through_the_mounting_yaw():
    data = revolution_bytes(200) * 3
    (scan, _), _ = assemble(data, mount_yaw=0.0)
    device = np.arange(200) * 23040 // 200 * (2 * math.pi / 23040)
    assert np.all(np.diff(scan.thetas) > 0) and scan.thetas.min() >= 0 and scan.thetas.max() < 2 * math.pi
    np.testing.assert_allclose(np.sort(scan.thetas), np.sort(np.mod(-device, 2 * math.pi)), atol=F32)
    (turned, _), _ = assemble(data, mount_yaw=math.pi)
    np.testing.assert_allclose(np.sort(turned.thetas), np.sort(np.mod(math.pi - device, 2 * math.pi)), atol=F32)
    np.testing.assert_allclose(scan.ranges, 1.5, atol=F32)
    assert scan.num_ranges == 200 and np.all(scan.intensities == 47)


def test_ray_times_sweep_the_array_by_default_and_can_be_the_samples_own():
    data = revolution_bytes(200) * 3
    (sweep, _), _ = assemble(data)
    span = (sweep.times[-1] - sweep.times[0]) / 1e6
    assert np.all(np.diff(sweep.times) >= 0) and span == pytest.approx(199 * 500e-6, rel=0.02)
    assert sweep.times[-1] <= sweep.utime
    (own, _), _ = assemble(data, mount_yaw=0.0, ray_times="sample")
    # The head turns clockwise: along the CCW-sorted array the sample times fall.
    order = np.argsort(own.thetas)
    assert np.all(np.diff(own.times[order][1:]) < 0)                 # past the 0 ray, where the turn began
    assert (own.times.max() - own.times.min()) / 1e6 == pytest.approx(199 * 500e-6, rel=0.02)


def test_a_partial_first_turn_is_dropped_and_no_return_angles_are_rederived():
    n = 200
    q6 = np.arange(n) * 23040 // n
    dist = np.where(np.arange(n) % 10 == 5, 0, 6000)
    q6_sent = np.where(dist == 0, 0, q6)                             # a device may not fill in their angle
    rev = encode_samples(np.arange(n) == 0, np.where(dist > 0, 47, 0), q6_sent, dist)
    scans, stats = assemble(revolution_bytes(n)[500:] + rev * 2)     # starts mid-turn
    assert len(scans) == 1 and stats.revolutions == 1
    scan = scans[0]
    assert scan.num_ranges == n and np.all(np.diff(scan.thetas) > 0)
    none = scan.ranges == 0
    assert none.sum() == 20 and np.all(scan.intensities[none] == 0)
    want = np.sort(np.mod(-q6 * 2 * math.pi / 23040, 2 * math.pi))
    np.testing.assert_allclose(scan.thetas[~none], want[~none], atol=F32)                 # as sent
    np.testing.assert_allclose(scan.thetas[none], want[none], atol=2 * math.pi / 23040)   # fitted: within a q6 step


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="ray_times"):
        RevolutionAssembler(ray_times="arrival")
    with pytest.raises(ValueError, match="timeout"):
        Rplidar("/dev/null", timeout=0)


def test_the_mbot_mount_yaw_is_the_urdf_pi_less_the_ros_drivers_pi():
    assert MBOT_MOUNT_YAW == 0.0

# ------------------------------------------------------------------------------ over the pty

RAYS = 200                       # 10 revolutions per second at the A1's 2000 samples/s, 25 at the tests' 5000
ROOM = (-1.2, 2.0, -0.8, 1.5)    # xmin, xmax, ymin, ymax [m] around the lidar


def room_revolution(rays: int = RAYS, phase: float = 0.37):
    """Rays CCW in the robot frame inside the rectangle ROOM; every 17th ray has no return."""
    thetas = np.mod((np.arange(rays) + phase) * 2 * math.pi / rays, 2 * math.pi)
    c, s = np.cos(thetas), np.sin(thetas)
    xmin, xmax, ymin, ymax = ROOM
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, xmax / c, np.where(c < 0, xmin / c, np.inf))
        ty = np.where(s > 0, ymax / s, np.where(s < 0, ymin / s, np.inf))
    ranges = np.minimum(tx, ty)
    ranges[::17] = 0.0
    return ranges, thetas


@pytest.fixture
def device():
    """Start an emulator on a scene; yields a factory; closes everything it made."""
    made = []

    def make(source=None, sample_rate=5000.0, **kw):
        if source is None:
            scene = room_revolution()
            source = lambda: scene                      # noqa: E731
        emu = RplidarEmulator(source, sample_rate=sample_rate, **kw).start()
        made.append(emu)
        return emu

    yield make
    for emu in made:
        emu.close()


def driver(emu, **kw) -> Rplidar:
    lidar = Rplidar(emu.port, timeout=kw.pop("timeout", 0.5), **kw)
    lidar.connect()
    return lidar


def matches_scene(scan, ranges, thetas) -> None:
    """Every ray of `scan` is a ray of the scene, within the device's quantization."""
    assert scan.num_ranges == len(thetas)
    assert np.all(np.diff(scan.thetas) > 0) and 0 <= scan.thetas.min() and scan.thetas.max() < 2 * math.pi + F32
    order = np.argsort(thetas)
    want_th, want_r = thetas[order], ranges[order]
    d = np.abs(np.mod(scan.thetas - want_th + math.pi, 2 * math.pi) - math.pi)
    hit = want_r > 0
    assert d[hit].max() <= Q6_HALF_STEP + F32
    assert d[~hit].max(initial=0.0) <= 2 * Q6_HALF_STEP + F32      # no-return angles are re-derived
    assert np.abs(scan.ranges - want_r).max() <= Q2_HALF_STEP + F32
    assert np.array_equal(scan.intensities > 0, want_r > 0)


def test_info_and_health_come_back_over_the_pty(device):
    emu = device()
    with driver(emu) as lidar:
        assert lidar.get_info() == A1_INFO
        assert lidar.get_health() == DeviceHealth(0, 0)
        emu.set_health(HEALTH_WARNING, 0x0042)
        assert lidar.get_health() == DeviceHealth(HEALTH_WARNING, 0x0042)    # a warning still works
    assert emu.requests == [CMD_GET_INFO, CMD_GET_HEALTH, CMD_GET_HEALTH]


def test_a_failing_lidar_raises_a_health_error_and_does_not_scan(device):
    emu = device(health=DeviceHealth(HEALTH_ERROR, 0x1234))
    with driver(emu, timeout=0.3) as lidar:
        with pytest.raises(RplidarHealthError, match=r"error \(protection stop\), error code 0x1234.*reset") as e:
            lidar.get_health()
        assert e.value.health.error_code == 0x1234
        with pytest.raises(RplidarHealthError):
            lidar.start_scan()
        with pytest.raises(RplidarTimeout, match="protection stop ignores it"):
            lidar.start_scan(check_health=False)      # the device ignores SCAN in protection stop
        assert not lidar.scanning


@pytest.mark.parametrize("mount_yaw", [MBOT_MOUNT_YAW, math.pi], ids=["mbot", "yaw_pi"])
def test_a_square_room_comes_back_with_its_ranges_and_ccw_angles(device, mount_yaw):
    ranges, thetas = room_revolution()
    emu = device(mount_yaw=mount_yaw, sample_rate=2000.0)
    start = 10**9
    lidar = driver(emu, mount_yaw=mount_yaw, clock=lambda: start + int(time.monotonic() * 1e6) % 10**9)
    with lidar:
        lidar.start_scan()
        scans = lidar.wait_for_scans(2, timeout=2.0)
        assert len(scans) == 2, lidar.stats
        for scan in scans:
            matches_scene(scan, ranges, thetas)
            t = scan.times
            assert np.all(np.diff(t) >= 0) and t[-1] <= scan.utime and scan.utime >= start
            # about one turn of RAYS samples at 2000 a second, from the reads' times (a read a
            # loaded machine delays mid-turn stretches the estimate: a generous upper bound)
            assert 0.5 * RAYS / 2000 < (t[-1] - t[0]) / 1e6 < 3.0 * RAYS / 2000
        assert lidar.latest() is scans[-1]
        assert lidar.stats.bad_samples == 0 and lidar.stats.skipped_bytes == 0


def test_corrupt_bytes_in_the_stream_are_skipped_counted_and_scans_stay_right(device):
    ranges, thetas = room_revolution()
    emu = device()
    with driver(emu) as lidar:
        lidar.start_scan()
        assert lidar.wait_for_scans(1)
        for _ in range(2):
            emu.inject(CORRUPT)
            assert lidar.wait_for_scans(1)
        scans = lidar.wait_for_scans(1)
        assert scans
        assert (lidar.stats.bad_samples, lidar.stats.skipped_bytes) == (2, 2 * len(CORRUPT))
        matches_scene(scans[-1], ranges, thetas)


def test_stop_and_close_leave_the_port_quiet(device):
    emu = device()
    lidar = driver(emu)
    lidar.start_scan()
    assert lidar.wait_for_scans(1)
    lidar.stop_scan()
    assert not emu.scanning and emu.requests[-1] == CMD_STOP
    sent = emu.samples_sent
    assert lidar.get_health().status == 0            # the answer is not buried under old samples
    time.sleep(0.05)
    assert emu.samples_sent == sent
    lidar.start_scan()
    assert lidar.wait_for_scans(1)
    lidar.close()
    lidar.close()                                    # idempotent
    assert not lidar.connected and not emu.scanning and emu.requests[-1] == CMD_STOP
    with serial.Serial(emu.port, 115200, timeout=0.1) as port:
        assert port.read(64) == b""                  # nothing more comes from the device
    with pytest.raises(RplidarError, match="not connected"):
        lidar.get_info()


def test_no_samples_flow_while_the_motor_is_stopped(device):
    emu = device()
    emu.motor_on = False                             # what a cleared DTR would do on the real adapter
    with driver(emu) as lidar:
        lidar.start_scan()
        assert lidar.wait_for_scans(1, timeout=0.25) == [] and emu.samples_sent == 0
        emu.motor_on = True
        assert lidar.wait_for_scans(1)


def test_requests_while_scanning_are_refused_and_reset_skips_the_boot_text(device):
    emu = device()
    with driver(emu) as lidar:
        lidar.start_scan()
        with pytest.raises(RplidarError, match="stop_scan"):
            lidar.get_info()
        lidar.stop_scan()
        lidar.reset()
        assert emu.requests[-1] == CMD_RESET
        assert lidar.get_info() == A1_INFO


def test_a_lost_port_surfaces_from_pop_scans(device):
    emu = device()
    lidar = driver(emu)
    try:
        lidar.start_scan()
        assert lidar.wait_for_scans(1)
        emu.unplug()
        deadline = time.monotonic() + 2.0
        with pytest.raises(RplidarError, match="reader"):
            while time.monotonic() < deadline:
                lidar.pop_scans()
                time.sleep(0.02)
    finally:
        lidar.close()


def test_a_simulator_feeds_the_emulator_through_the_adapter(device):
    sim2d = pytest.importorskip("sim2d")
    sim = sim2d.Simulator(sim2d.load_world("drive_square"), seed=0)
    source = simulator_source(sim)
    raw = None
    while raw is None:                               # the first revolution the simulator completes
        sim.step()
        scans = sim.pop_scans()
        raw = scans[-1] if scans else None
    source.push_scan(raw)
    ranges, thetas = source()
    assert np.array_equal(ranges, raw.ranges) and np.array_equal(thetas, raw.thetas)
    emu = device(source)
    with driver(emu) as lidar:
        lidar.start_scan()
        scans = lidar.wait_for_scans(1)
        assert scans
        matches_scene(scans[-1], np.asarray(raw.ranges, float), np.asarray(raw.thetas, float))


def test_a_relay_repeats_its_latest_revolution_and_has_none_before_the_first():
    relay = ScanRelay(rays=10)
    ranges, thetas = relay()
    assert len(ranges) == 10 and not ranges.any()
    relay.push([1.0, 2.0], [0.0, 1.0])
    assert relay()[0].tolist() == [1.0, 2.0] == relay()[0].tolist()
    scans = queue.Queue()
    source = queue_source(scans)
    for r in (3.0, 4.0):
        scans.put(SimpleNamespace(ranges=[r, r], thetas=[0.0, 1.0]))
    assert source()[0].tolist() == [4.0, 4.0] and scans.empty()       # drained, the latest wins
    with pytest.raises(ValueError, match="equal 1-D"):
        encode_revolution([1.0, 2.0], [0.0])

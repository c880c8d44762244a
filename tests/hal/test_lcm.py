"""hal.lcm: fingerprints, the message codec, reading and writing LCM event logs."""

from __future__ import annotations

import importlib
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from botlab import hal
from botlab.hal import lcm
from botlab.hal.lcm import types as lcm_types
from botlab.hal.lcm import (
    TYPES, UNDECODABLE_FINGERPRINTS, LogReader, LogWriter, decode, from_hal, get_type, parse_lcm, to_hal,
)
from botlab.hal.messages import Encoders, Imu, LidarScan, MotorPwm, MotorVelocity, Pose2D, Twist2D
from botlab.hal.recorder import RunRecorder
from tests.conftest import shared_file

# Every fingerprint of botlab_data_formats.md section (b), generation by generation.
REFERENCE_FINGERPRINTS = {
    "mbot_lcm_msgs.timestamp_t": "4d0d41c1f105b12f",
    "mbot_lcm_msgs.pose2D_t": "1f317af1246276ac",
    "mbot_lcm_msgs.twist2D_t": "85d72aee83523195",
    "mbot_lcm_msgs.lidar_t": "89dc5b879a5056cf",
    "mbot_lcm_msgs.mbot_encoders_t": "aefa0bcd9e362081",
    "mbot_lcm_msgs.mbot_imu_t": "9ef39a5ffc75e462",
    "mbot_lcm_msgs.mbot_motor_pwm_t": "76800874d953b1e9",
    "mbot_lcm_msgs.mbot_motor_vel_t": "8119c7c9136961b1",
    "mbot_lcm_msgs.occupancy_grid_t": "d5447e494a66cc92",
    "mbot_lcm_msgs.particle_t": "acc8b8b271c80480",
    "mbot_lcm_msgs.particles_t": "e2a767ec6d2ab420",
    "mbot_lcm_msgs.path2D_t": "efadf583af374079",
    "mbot_lcm_msgs.slam_status_t": "a45a83d6c1ab3dd6",
    "mbot_lcm_msgs.mbot_slam_reset_t": "41b599f392e6d5c1",
    "mbot_lcm_msgs.exploration_status_t": "046ac19319764a5d",
    "mbot_lcm_msgs.planner_request_t": "f0e8bae380b1d5fa",
    "mbot_lcm_msgs.mbot_analog_t": "734fe8798a71f022",
    "mbot_lcm_msgs.mbot_message_received_t": "1eae5c6080a6edc7",
    "mbot_lcm_msgs.mbot_apriltag_t": "b287f45fe95a36c6",
    "mbot_lcm_msgs.mbot_apriltag_array_t": "815931ba2e0b44c2",
    "mbot_lcm_msgs.pose3D_t": "0732e21117350cf0",
    "mbot_lcm_msgs.point3D_t": "183436663a799608",
    "mbot_lcm_msgs.twist3D_t": "73dcef9fdef937d7",
    # 2019-2021
    "botlab2019.pose_xyt_t": "1f317af1246276ac",
    "botlab2019.odometry_t": "1f317af1246276ac",
    "botlab2019.lidar_t": "89dc5b879a5056cf",
    "botlab2019.mbot_encoder_t": "a8b04e85ffa9d1d1",
    "botlab2019.mbot_imu_t": "5d3f1ec742142382",
    "botlab2019.mbot_motor_command_t": "e817386df0c405a3",
    "botlab2019.robot_path_t": "efadf583af374079",
    "botlab2019.reset_odometry_t": "67ef3ce1a09f5795",
    # 2018 Maebot
    "maebot2018.pose_xyt_t": "1f317af1246276ac",
    "maebot2018.rplidar_laser_t": "89dc5b879a5056cf",
    "maebot2018.maebot_encoders_t": "7d090bfb221d74f9",
    "maebot2018.maebot_imu_t": "ed966784146237ec",
    "maebot2018.odometry_t": "5bfe6712e31ee3a9",
}


# --- fingerprints --------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(REFERENCE_FINGERPRINTS))
def test_fingerprint_matches_the_formats_reference(name):
    assert f"{TYPES[name].fingerprint:016x}" == REFERENCE_FINGERPRINTS[name]


def test_joy_t_is_known_by_fingerprint_only():
    # The reference gives joy_t's fingerprint but not its fields ("see lcmtypes").
    assert UNDECODABLE_FINGERPRINTS == {0x823AB9F4BE9F4706: "mbot_lcm_msgs.joy_t"}
    assert "mbot_lcm_msgs.joy_t (layout unknown)" in lcm.type_names_for(0x823AB9F4BE9F4706)


def test_shared_fingerprints_are_told_apart_by_channel():
    fp = TYPES["mbot_lcm_msgs.pose2D_t"].fingerprint
    assert lcm.resolve("MBOT_ODOMETRY", fp).qualified_name == "mbot_lcm_msgs.pose2D_t"
    assert lcm.resolve("ODOMETRY", fp).qualified_name == "botlab2019.odometry_t"
    assert lcm.resolve("ODOMETRY", TYPES["maebot2018.odometry_t"].fingerprint).qualified_name == \
        "maebot2018.odometry_t"
    assert lcm.resolve("MBOT_VEL", fp) is None
    lidar = TYPES["mbot_lcm_msgs.lidar_t"].fingerprint
    assert lcm.resolve("RPLIDAR_LASER", lidar).qualified_name == "maebot2018.rplidar_laser_t"


def _lcm_gen():
    pytest.importorskip("lcm", reason="the lcm wheel is not installed (pip install lcm) for the cross-check")
    exe = Path(sys.prefix) / "bin" / "lcm-gen"
    if not exe.exists():
        pytest.skip(f"lcm-gen not found at {exe}")
    return exe


@pytest.fixture(scope="module")
def lcm_gen_classes(tmp_path_factory):
    """Every declared type compiled by lcm-gen (from the lcm wheel) into Python classes."""
    exe = _lcm_gen()
    out = tmp_path_factory.mktemp("lcmgen")
    files = []
    for gen, src in lcm.LCM_SOURCES.items():
        f = out / f"{gen}.lcm"
        f.write_text(f"package {gen};\n{src}")
        files.append(str(f))
    done = subprocess.run([str(exe), "-p", "--ppath", str(out / "py"), *files], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    sys.path.insert(0, str(out / "py"))
    try:
        classes = {}
        for q in TYPES:
            gen, name = q.split(".")
            classes[q] = getattr(importlib.import_module(f"{gen}.{name}"), name)
        yield classes
    finally:
        sys.path.remove(str(out / "py"))
        for gen in lcm.LCM_SOURCES:
            for mod in [m for m in sys.modules if m == gen or m.startswith(gen + ".")]:
                del sys.modules[mod]


def test_every_declared_fingerprint_equals_lcm_gens(lcm_gen_classes):
    for q, cls in lcm_gen_classes.items():
        assert int.from_bytes(cls._get_packed_fingerprint(), "big") == TYPES[q].fingerprint, q


def test_our_encoding_is_byte_identical_to_lcm_gens(lcm_gen_classes):
    rng = np.random.default_rng(7)
    for q in ("mbot_lcm_msgs.lidar_t", "mbot_lcm_msgs.particles_t", "mbot_lcm_msgs.mbot_slam_reset_t",
              "mbot_lcm_msgs.mbot_imu_t", "maebot2018.maebot_imu_t", "mbot_lcm_msgs.mbot_apriltag_array_t"):
        value = sample_value(TYPES[q], rng)
        ours = TYPES[q].encode(value)
        theirs = lcm_gen_classes[q].decode(ours)
        assert theirs.encode() == ours, q


# --- declarations and the codec ------------------------------------------------------------

def test_the_declaration_parser_handles_comments_consts_lists_and_dims():
    types = parse_lcm("""
        package demo;
        // a comment
        struct inner_t { int16_t a, b; /* block */ }
        struct outer_t {
            const int32_t LIMIT = 3;
            int64_t utime;
            int32_t rows;
            float grid[rows][2];
            inner_t items[rows];
            string names[2];
            boolean ok;
        };
    """)
    outer = types["outer_t"]
    assert outer.package == "demo" and outer.field_names() == ["utime", "rows", "grid", "items", "names", "ok"]
    assert outer.fields[2].dims == ("rows", 2)
    value = {"utime": 5, "rows": 2, "grid": np.array([[1, 2], [3, 4]], np.float32),
             "items": [{"a": 1, "b": -2}, {"a": 3, "b": 4}], "names": ["x", "héllo"], "ok": True}
    back = outer.decode(outer.encode(value))
    assert_same(back, value)


def sample_value(t, rng, sizes=(0, 1, 3)):
    """A random value of struct type t (seeded), with consistent array-size fields."""
    size_fields = {d for f in t.fields for d in f.dims if isinstance(d, str)}
    v = {}
    for f in t.fields:
        if f.name in size_fields:
            v[f.name] = int(rng.choice(sizes))
            continue
        shape = tuple(d if isinstance(d, int) else v[d] for d in f.dims)
        v[f.name] = _sample(t, f.type, shape, rng)
    return v


def _sample(t, type_name, shape, rng):
    def one():
        if type_name == "string":
            return "".join(chr(c) for c in rng.integers(32, 127, size=int(rng.integers(0, 8))))
        if type_name == "boolean":
            return bool(rng.integers(0, 2))
        if type_name in ("float", "double"):
            x = rng.normal() * 100
            return float(np.float32(x)) if type_name == "float" else float(x)
        if type_name in lcm_types.PRIMITIVES:
            info = np.iinfo(np.dtype(lcm_types.PRIMITIVES[type_name][1]))
            return int(rng.integers(info.min, info.max, endpoint=True))
        return sample_value(t.child(type_name), rng)

    if not shape:
        return one()
    n = int(np.prod(shape))
    items = [one() for _ in range(n)]
    if type_name in lcm_types.PRIMITIVES and type_name != "string":
        dtype = np.dtype(lcm_types.PRIMITIVES[type_name][1]).newbyteorder("=")
        return np.array(items, dtype=bool if type_name == "boolean" else dtype).reshape(shape)
    return lcm_types._nest(items, shape)


def assert_same(a, b, where="value"):
    if isinstance(b, dict):
        assert isinstance(a, dict) and set(a) == set(b), where
        for k in b:
            assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(b, np.ndarray):
        assert isinstance(a, np.ndarray) and a.shape == b.shape and np.array_equal(a, b), where
    elif isinstance(b, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    else:
        assert a == b and type(a) is type(b), f"{where}: {a!r} != {b!r}"


@pytest.mark.parametrize("name", sorted(TYPES))
def test_every_type_round_trips_through_encode_and_decode(name):
    t = TYPES[name]
    rng = np.random.default_rng(sorted(TYPES).index(name))
    for _ in range(3):
        value = sample_value(t, rng)
        data = t.encode(value)
        back = t.decode(data)
        assert_same(back, value)
        assert t.encode(back) == data


def test_decoding_rejects_short_trailing_and_foreign_payloads():
    t = get_type("pose2D_t")
    data = t.encode({"utime": 1, "x": 0.5, "y": 0.0, "theta": 1.0})
    with pytest.raises(lcm.DecodeError):
        t.decode(data[:-1])
    with pytest.raises(lcm.DecodeError, match="trailing"):
        t.decode(data + b"\0")
    with pytest.raises(lcm.DecodeError, match="fingerprint"):
        get_type("twist2D_t").decode(data)
    lidar = get_type("lidar_t")
    bad = bytearray(lidar.encode({"utime": 1, "num_ranges": 0, "ranges": [], "thetas": [], "times": [],
                                  "intensities": []}))
    bad[16:20] = struct.pack(">i", -5)                           # negative array size
    with pytest.raises(lcm.DecodeError):
        lidar.decode(bytes(bad))


def test_encoding_errors_name_the_field():
    with pytest.raises(lcm.EncodeError, match="'theta' is missing"):
        get_type("pose2D_t").encode({"utime": 1, "x": 0.0, "y": 0.0})
    with pytest.raises(lcm.EncodeError, match="ranges"):
        get_type("lidar_t").encode({"utime": 1, "num_ranges": 2, "ranges": [1.0], "thetas": [0, 1], "times": [0, 1],
                                    "intensities": [0, 0]})
    with pytest.raises(lcm.LcmError, match="did you mean 'pose2D_t'"):
        get_type("pose2d_t")


def test_hal_messages_convert_both_ways():
    scan = LidarScan(123, np.array([0.5, 0.0, 2.25], np.float32), np.array([0.0, 1.0, 2.0], np.float32),
                     np.array([100, 110, 123], np.int64), np.array([47, 0, 47], np.float32))
    msgs = [Pose2D(5, 0.25, -1.5, 3.0), Twist2D(6, 0.125, 0.0, -0.5), scan,
            Encoders(7, (100, -200, 0), (3, -4, 0), 20000),
            Imu(8, (0.0, 0.0, 0.5), (0.25, 0.0, 9.75), angles_rpy=(0.0, 0.0, 1.5), angles_quat=(1.0, 0.0, 0.0, 0.0)),
            MotorPwm(9, (0.5, -0.5, 0.0)), MotorVelocity(10, (1.5, -1.5, 0.0))]
    for m in msgs:
        t, value = from_hal(m)
        back = to_hal(t, t.decode(t.encode(value)))
        assert type(back) is type(m)
        if isinstance(m, LidarScan):
            for k in ("ranges", "thetas", "times", "intensities"):
                assert np.array_equal(getattr(back, k), getattr(m, k))
            assert back.utime == m.utime and back.ranges.dtype == np.float32 and back.times.dtype == np.int64
        else:
            assert back == m
    # older layouts
    t, v = from_hal(Pose2D(1, 1.0, 2.0, 0.5), "botlab2019.pose_xyt_t")
    assert t.name == "pose_xyt_t" and to_hal(t, v) == Pose2D(1, 1.0, 2.0, 0.5)
    t, v = from_hal(Twist2D(1, 0.5, 0.0, 1.0), "botlab2019.mbot_motor_command_t")
    assert to_hal(t, t.decode(t.encode(v))) == Twist2D(1, 0.5, 0.0, 1.0)
    enc = to_hal("maebot2018.maebot_encoders_t", {"utime": 3, "left_ticks_total": 10, "right_ticks_total": 12})
    assert enc == Encoders(3, (10, 12, 0), (0, 0, 0), 0)
    odo = to_hal("maebot2018.odometry_t", sample_value(TYPES["maebot2018.odometry_t"], np.random.default_rng(1)))
    assert isinstance(odo, Pose2D)
    assert to_hal("timestamp_t", {"utime": 1}) is None


# --- the real course logs ------------------------------------------------------------------

REAL_LOGS = [
    ("lcm/mbot_square_odometry.log", "MBOT_ODOMETRY", 1854, "mbot_lcm_msgs.pose2D_t", Pose2D, 76.3),
    ("lcm/drive_square_vel.log", "MBOT_VEL", 777, "mbot_lcm_msgs.twist2D_t", Twist2D, 32.0),
]


@pytest.mark.parametrize("relative,channel,count,type_name,cls,seconds", REAL_LOGS)
def test_the_real_logs_decode_completely_without_warnings(relative, channel, count, type_name, cls, seconds):
    path = shared_file(relative)
    reader = LogReader(path)
    summary = reader.summary()
    assert summary["warnings"] == {} and summary["warning_count"] == 0 and summary["skipped_bytes"] == 0
    assert summary["events"] == summary["decoded"] == count
    assert summary["channels"][channel]["decoded"] == count
    assert summary["types"] == {type_name: count}
    assert summary["duration_s"] == pytest.approx(seconds, abs=0.1)
    assert summary["channels"][channel]["rate_hz"] == pytest.approx(24, abs=1.0)
    msgs = list(reader)
    assert [m.number for m in msgs] == list(range(count))
    assert all(isinstance(m.to_hal(), cls) for m in msgs)
    assert all(not m.utime_from_event and 0 < m.timestamp - m.utime < 100_000 for m in msgs)
    assert all(b.utime > a.utime for a, b in zip(msgs, msgs[1:]))


def test_the_real_logs_read_the_same_through_the_lcm_package():
    lcm = pytest.importorskip("lcm", reason="the lcm wheel is not installed (pip install lcm)")
    path = shared_file("lcm/mbot_square_odometry.log")
    theirs = [(e.eventnum, e.timestamp, e.channel, e.data) for e in lcm.EventLog(str(path), "r")]
    ours = [(e.number, e.timestamp, e.channel, e.data) for e in LogReader(path).events()]
    assert ours == theirs


# --- logs we write -------------------------------------------------------------------------

def record_sim_run(path, steps=150, seed=1, readings=None, world="empty"):
    """A short deterministic sim run recorded with RunRecorder; returns what the robot reported
    after each step: {"odometry": [...], "ground_truth": [...], "scans": [...], ...}."""
    seen = {"odometry": [], "velocity": [], "encoders": [], "imu": [], "ground_truth": [], "scans": []}
    with hal.connect("sim", world=world, seed=seed) as robot, RunRecorder(path, readings=readings) as rec:
        for i in range(steps):
            robot.drive(0.25, 0.0 if i < steps // 2 else 1.0)
            robot.step()
            rec.record(robot)
            seen["odometry"].append(robot.odometry())
            seen["velocity"].append(robot.velocity())
            seen["encoders"].append(robot.encoders())
            seen["imu"].append(robot.imu())
            seen["ground_truth"].append(robot.ground_truth())
            seen["scans"].extend(robot.scans())
        seen["counts"] = dict(rec.counts)
    return seen


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("simlog") / "run.log"
    return path, record_sim_run(path)


def f32(x):
    return float(np.float32(x))


def test_a_recorded_sim_run_round_trips_through_our_reader(sim_log):
    path, seen = sim_log
    assert seen["counts"]["LIDAR"] >= 15 and seen["counts"]["MBOT_ODOMETRY"] == 150
    reader = LogReader(path)
    summary = reader.summary()
    assert summary["warning_count"] == 0
    assert {ch: c["decoded"] for ch, c in summary["channels"].items()} == seen["counts"]
    got: dict[str, list] = {}
    for m in reader:
        got.setdefault(m.channel, []).append(m.to_hal())
    assert [m.number for m in reader] == list(range(sum(seen["counts"].values())))
    odo = seen["odometry"]
    assert [(p.utime, p.x, p.y, p.theta) for p in got["MBOT_ODOMETRY"]] == \
        [(p.utime, f32(p.x), f32(p.y), f32(p.theta)) for p in odo]
    assert [(p.utime, p.x, p.y, p.theta) for p in got["GROUND_TRUTH_POSE"]] == \
        [(p.utime, f32(p.x), f32(p.y), f32(p.theta)) for p in seen["ground_truth"]]
    assert got["MBOT_ENCODERS"] == seen["encoders"]
    assert [i.gyro for i in got["MBOT_IMU"]] == [tuple(f32(g) for g in i.gyro) for i in seen["imu"]]
    assert len(got["LIDAR"]) == len(seen["scans"])
    for a, b in zip(got["LIDAR"], seen["scans"]):
        assert a.utime == b.utime and np.array_equal(a.ranges, b.ranges) and np.array_equal(a.thetas, b.thetas)
        assert np.array_equal(a.times, b.times) and np.array_equal(a.intensities, b.intensities)
    # lcm-logger's conventions: event numbers 0.., timestamps non-decreasing (here offset 0 + utime)
    events = list(reader.events())
    assert all(b.timestamp >= a.timestamp for a, b in zip(events, events[1:]))
    assert events[0].timestamp == 20000


def test_the_same_seed_writes_the_same_bytes(sim_log, tmp_path):
    path, _ = sim_log
    again = tmp_path / "again.log"
    record_sim_run(again)
    assert again.read_bytes() == path.read_bytes()


def test_a_recorded_sim_run_reads_through_the_lcm_package(sim_log):
    lcm = pytest.importorskip("lcm", reason="the lcm wheel is not installed (pip install lcm)")
    path, seen = sim_log
    theirs = list(lcm.EventLog(str(path), "r"))
    ours = list(LogReader(path).events())
    assert len(theirs) == len(ours) == sum(seen["counts"].values())
    for e, o in zip(theirs, ours):
        assert (e.eventnum, e.timestamp, e.channel, e.data) == (o.number, o.timestamp, o.channel, o.data)
        value = decode(e.data, channel=e.channel)            # our decoder on lcm's events
        assert value["utime"] > 0
    lidar = [decode(e.data, channel=e.channel) for e in theirs if e.channel == "LIDAR"]
    assert np.array_equal(lidar[0]["ranges"], seen["scans"][0].ranges)


def test_lcm_logfilter_copies_our_log_byte_for_byte(sim_log, tmp_path):
    pytest.importorskip("lcm", reason="the lcm wheel is not installed (pip install lcm)")
    exe = Path(sys.prefix) / "bin" / "lcm-logfilter"
    if not exe.exists():
        pytest.skip(f"{exe} not found")
    path, _ = sim_log
    out = tmp_path / "copy.log"
    done = subprocess.run([str(exe), "-c", ".*", str(path), str(out)], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"lcm-logfilter does not run here: {done.stderr.strip()[:200]}")
    assert out.read_bytes() == path.read_bytes()


def test_the_writer_numbers_events_and_takes_dicts_bytes_and_explicit_timestamps(tmp_path):
    path = tmp_path / "w.log"
    with LogWriter(path, timestamp_offset=1_700_000_000_000_000) as w:
        assert w.write("MBOT_TIMESYNC", {"utime": 10}) == 0
        assert w.write("MY_GRID", {"utime": 20, "origin_x": -1.0, "origin_y": -1.0, "meters_per_cell": 0.5,
                                   "width": 2, "height": 1, "num_cells": 2, "cells": [-5, 7]},
                       type="occupancy_grid_t") == 1
        raw = get_type("pose2D_t").encode({"utime": 5, "x": 1.0, "y": 2.0, "theta": 0.0})
        assert w.write("SLAM_POSE", raw) == 2                      # timestamp: kept non-decreasing
        assert w.write("SLAM_POSE", Pose2D(30, 0.0, 0.0, 0.0), timestamp=42) == 3
    events = list(LogReader(path).events())
    assert [e.number for e in events] == [0, 1, 2, 3]
    assert [e.timestamp for e in events] == [1_700_000_000_000_010, 1_700_000_000_000_020,
                                             1_700_000_000_000_020, 42]
    reader = LogReader(path, channels={"MY_GRID": "occupancy_grid_t"})
    grid = [m for m in reader if m.channel == "MY_GRID"][0]
    assert grid.value["cells"].tolist() == [-5, 7] and grid.value["cells"].dtype == np.int8
    assert reader.warning_total == 0


# --- bad input -----------------------------------------------------------------------------

def _offsets(path):
    return [e.offset for e in LogReader(path).events()]


def test_a_truncated_last_event_is_dropped_with_one_warning(sim_log, tmp_path):
    path, seen = sim_log
    data = path.read_bytes()
    total = sum(seen["counts"].values())
    last = _offsets(path)[-1]
    for cut in (last + 40, last + 10):                      # in the payload, then in the header
        bad = tmp_path / f"cut{cut}.log"
        bad.write_bytes(data[:cut])
        reader = LogReader(bad)
        msgs = list(reader)
        assert len(msgs) == total - 1
        assert reader.warning_counts == {"truncated": 1}
        assert reader.skipped_bytes == cut - last


def test_garbage_between_events_is_skipped_by_resyncing(sim_log, tmp_path):
    path, seen = sim_log
    data = path.read_bytes()
    total = sum(seen["counts"].values())
    at = _offsets(path)[100]
    garbage = np.random.default_rng(3).integers(0, 256, 57, dtype=np.uint8).tobytes().replace(b"\xed", b"\x00")
    bad = tmp_path / "garbage.log"
    bad.write_bytes(data[:at] + garbage + data[at:])
    reader = LogReader(bad)
    assert len(list(reader)) == total
    assert reader.warning_counts == {"resync": 1} and reader.skipped_bytes == len(garbage)


def test_one_corrupted_event_is_lost_and_everything_else_is_read(sim_log, tmp_path):
    path, seen = sim_log
    data = path.read_bytes()
    total = sum(seen["counts"].values())
    offsets = _offsets(path)
    k = 200
    garbage = b"\xff" * 23                                # after the sync word: a nonsense header
    bad = tmp_path / "corrupt.log"
    bad.write_bytes(data[:offsets[k] + 4] + garbage + data[offsets[k] + 4:])
    reader = LogReader(bad)
    msgs = list(reader)
    assert len(msgs) == total - 1
    assert reader.warning_counts == {"bad_header": 1}
    assert reader.skipped_bytes == offsets[k + 1] - offsets[k] + len(garbage)
    good = list(LogReader(path))
    assert [m.event.data for m in msgs] == [m.event.data for i, m in enumerate(good) if i != k]
    # a smashed sync word: that event is lost, the reader resyncs at the next one
    smashed = bytearray(data)
    smashed[offsets[k]:offsets[k] + 4] = b"\0\0\0\0"
    bad.write_bytes(bytes(smashed))
    reader = LogReader(bad)
    assert len(list(reader)) == total - 1 and reader.warning_counts == {"resync": 1}


def test_a_flipped_length_byte_loses_one_event_not_the_events_it_claims(sim_log, tmp_path):
    path, seen = sim_log
    data = bytearray(path.read_bytes())
    total = sum(seen["counts"].values())
    offsets = _offsets(path)
    k = 300
    data[offsets[k] + 26] ^= 0x10                         # the payload length: +4096 bytes, inside the file
    bad = tmp_path / "long.log"
    bad.write_bytes(bytes(data))
    reader = LogReader(bad)
    assert len(list(reader)) == total - 1
    assert reader.warning_counts == {"bad_length": 1}


def test_undocumented_channels_decode_by_fingerprint_and_bad_payloads_are_skipped_and_counted(tmp_path):
    path = tmp_path / "mixed.log"
    pose = get_type("pose2D_t")
    with LogWriter(path) as w:
        w.write("MBOT_ODOMETRY", Pose2D(1, 0.0, 0.0, 0.0))
        w.write_event("MYSTERY", pose.encode({"utime": 2, "x": 0.0, "y": 0.0, "theta": 0.0}), 2)   # undocumented name
        w.write_event("MBOT_ODOMETRY", struct.pack(">Qq", 0x0123456789ABCDEF, 3), 3)  # unknown fingerprint
        w.write("MBOT_VEL", Pose2D(4, 0.0, 0.0, 0.0))             # a pose on a twist channel
        w.write_event("MBOT_ODOMETRY", pose.encode({"utime": 5, "x": 0, "y": 0, "theta": 0})[:-2], 5)  # short
        w.write_event("MBOT_ODOMETRY", b"\x01\x02", 6)            # no fingerprint at all
        w.write_event("JOYSTICK", struct.pack(">Q", 0x823AB9F4BE9F4706), 7)
        w.write_event("LCM_SELF_TEST", b"lcm self test", 7)       # lcm's loopback check: not a message
        w.write("MBOT_ODOMETRY", Pose2D(8, 1.0, 0.0, 0.0))
    reader = LogReader(path)
    msgs = list(reader)
    assert [(m.channel, m.utime) for m in msgs] == [("MBOT_ODOMETRY", 1), ("MYSTERY", 2), ("MBOT_ODOMETRY", 8)]
    assert msgs[1].type.name == "pose2D_t" and msgs[1].to_hal() == Pose2D(2, 0.0, 0.0, 0.0)
    assert reader.warning_counts == {"unknown_channel": 1, "unknown_fingerprint": 1, "wrong_type": 1,
                                     "decode_error": 1, "short_payload": 1}
    summary = reader.summary()
    assert summary["channels"]["MYSTERY"]["events"] == 1 and summary["channels"]["MYSTERY"]["decoded"] == 1
    assert summary["by_fingerprint"] == ["MYSTERY"]
    assert summary["channels"]["MBOT_ODOMETRY"]["events"] == 5
    assert summary["warning_count"] == 5 and summary["events"] == 9 and summary["decoded"] == 3
    assert any("joy_t" in m for m in summary["warning_messages"])
    # a declared type wins over the fingerprint's newest
    declared = list(LogReader(path, channels={"MYSTERY": "botlab2019.pose_xyt_t"}))
    assert declared[1].type.qualified_name == "botlab2019.pose_xyt_t"


def test_random_garbage_never_stops_the_reader(tmp_path, sim_log):
    path, _ = sim_log
    data = bytearray(path.read_bytes()[:20000])
    rng = np.random.default_rng(11)
    for pos in rng.integers(0, len(data), 40):               # flip bytes all over the log
        data[pos] = int(rng.integers(0, 256))
    bad = tmp_path / "noisy.log"
    bad.write_bytes(bytes(data) + rng.integers(0, 256, 500, dtype=np.uint8).tobytes())
    reader = LogReader(bad)
    msgs = list(reader)
    assert len(msgs) > 80 and reader.warning_total > 0
    empty = tmp_path / "empty.log"
    empty.write_bytes(b"")
    assert list(LogReader(empty)) == [] and LogReader(empty).summary()["events"] == 0

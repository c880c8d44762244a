"""Full SLAM on the real logs of four robot generations in ../shared/data/lcm/real (skipped where
the course data is absent), and the same replay on damaged copies of one of them."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from botlab.behaviors.bench.replay import TARGET_ATE_M, bench_replay
from botlab.hal.lcm import LogReader, LogWriter
from botlab.hal.messages import Pose2D
from tests.conftest import SHARED_DATA, shared_file

REAL = "lcm/real"


@pytest.fixture(scope="module")
def table():
    shared_file(REAL)
    # Accuracy only: the bench's wall-time target is the bench's (a loaded machine is no fault
    # of the code), so it is lifted here.
    payload, text = bench_replay(SHARED_DATA / REAL, targets={"wall_s_per_70s": math.inf})
    print("\n" + text)
    return payload


def test_every_real_log_maps_and_localizes_better_than_its_dead_reckoning(table):
    assert len(table["logs"]) >= 5
    for row in table["logs"]:
        assert not row["problems"], row
        assert row["scans"] > 50, row
        if row["travel_m"] > 0.05:                       # the 2023 robot never moved
            assert row["ate_slam_m"] < TARGET_ATE_M, row
            assert row["ate_slam_m"] < row["ate_dead_reckoning_m"], row
    # (the speed target is the bench's: `botlab bench replay`; a test does not time)
    generations = {r["generation"] for r in table["logs"]}
    assert {"botlab2019", "maebot2018", "eecs467_2014"} <= generations


def test_the_2014_eecs467_log_decodes_into_a_map_and_a_trajectory(tmp_path):
    log = shared_file(f"{REAL}/eecs467_2014_empty_environment.log")
    r = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "replay", str(log), "--out", str(tmp_path), "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["generation"] == "eecs467_2014" and s["roles"]["scan"] == "MAEBOT_LASER_SCAN"
    assert s["reference"]["channel"] == "MAEBOT_POSE" and s["scans"] > 400
    from botlab.plugins.mapping import OccupancyGrid
    assert (OccupancyGrid.load(tmp_path / "map.map").cells > 0).sum() > 300
    assert len(np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1)) > 2000


def replay_json(log, out):
    r = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "replay", str(log), "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    return json.loads(r.stdout)


def test_a_real_log_cut_at_a_random_byte_still_replays_and_counts_what_it_lost(tmp_path):
    log = shared_file(f"{REAL}/maebot2015_convex.log")
    data = log.read_bytes()
    starts = [e.offset for e in LogReader(log).events()]
    rng = np.random.default_rng(14)
    for k, i in enumerate(rng.integers(len(starts) // 3, len(starts) - 1, 2)):
        cut = int(rng.integers(starts[i] + 1, starts[i + 1]))          # inside an event
        part = tmp_path / f"cut{k}.log"
        part.write_bytes(data[:cut])
        s = replay_json(part, tmp_path / f"out{k}")
        assert s["log_summary"]["warnings"].get("truncated", 0) + s["log_summary"]["warnings"].get("resync", 0) == 1
        assert s["scans"] > 100 and s["ate"]["rms"] < TARGET_ATE_M


def test_an_extra_channel_on_a_foreign_clock_is_re_timed_with_one_warning(tmp_path):
    log = shared_file(f"{REAL}/botlab2017_drive_square_no_slam.log")
    events = list(LogReader(log).events())
    mixed = tmp_path / "mixed.log"
    with LogWriter(mixed) as w:
        for i, ev in enumerate(events):
            w.write_event(ev.channel, ev.data, ev.timestamp)
            if i % 20 == 0:                              # a channel stamped by a clock 41 days ahead
                w.write("VISITOR_POSE", Pose2D(ev.timestamp + 41 * 86400 * 1_000_000, 0.0, 0.0, 0.0),
                        timestamp=ev.timestamp)
    s = replay_json(mixed, tmp_path / "out")
    visitor = [w for w in s["clock_warnings"] if w.startswith("VISITOR_POSE")]
    # the log's own channels run 138.7 days behind its event timestamps (it was re-recorded)
    assert len(visitor) == 1 and "179.7 days ahead of the other channels'" in visitor[0]
    assert s["ate"]["rms"] < TARGET_ATE_M and s["wall_time_s"] < 60

"""`botlab bench ...` gates: each bench judges the targets it prints, exits 1 naming the ones it
missed and 0 otherwise, and keeps its figures in the JSON. The speed figures are the benches'
business, not these tests': a test sets a target out of reach (or one no figure can miss) and
checks the verdict and the exit status, never how fast this machine was."""

from __future__ import annotations

import json
import math

import pytest

from botlab.behaviors.bench.planning import bench_planning
from botlab.behaviors.bench.sim import bench_sim
from botlab.behaviors.bench.slam import bench_slam
from botlab.behaviors.cli import main
from botlab.behaviors.bench.targets import Target, TargetError, judge, parse_overrides, report, resolve
from tests.conftest import shared_file


def botlab(capsys, *args) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


# --- the targets themselves ------------------------------------------------------------------

def test_a_target_is_met_or_missed_each_way_and_a_figure_not_measured_misses():
    fast = Target("rate", 10.0, ">=", "Hz", "ticks per wall second")
    slow = Target("ms", 5.0, "<", "ms", "wall time per call")
    assert fast.miss(10.0) is None and slow.miss(4.99) is None
    assert fast.miss(9.5) == "rate: 9.5 Hz, target >= 10 Hz (ticks per wall second)"
    assert slow.miss(5.0) == "ms: 5 ms, target < 5 ms (wall time per call)"
    assert slow.miss(None) == "ms: not measured, target < 5 ms (wall time per call)"
    assert fast.miss(float("nan")).startswith("rate: not measured")
    targets = resolve((fast, slow))
    missed = judge(targets, {"rate": 12.0})                    # ms absent: not measured
    assert missed == [slow.miss(None)]
    assert report(targets, {"rate": 12.0}, missed) == {
        "targets": {"rate": 10.0, "ms": 5.0}, "judged": {"rate": 12.0, "ms": None},
        "missed": missed, "meets_targets": False}


def test_overrides_replace_a_default_and_a_wrong_name_suggests_the_right_one():
    targets = resolve((Target("overhead", 2.0, "<", "x", "ratio"),), {"overhead": 0.5})
    assert targets["overhead"].value == 0.5 and targets["overhead"].miss(1.0)
    with pytest.raises(TargetError, match="no target 'overhed' \\(did you mean 'overhead'\\?\\); this bench's targets: "
                                          "overhead"):
        resolve((Target("overhead", 2.0, "<", "x", "ratio"),), {"overhed": 1.0})
    assert parse_overrides(["overhead=1.5", "rtf_lidar=50"]) == {"overhead": 1.5, "rtf_lidar": 50.0}
    for bad in ("overhead", "overhead=fast", "=3", "overhead=nan"):
        with pytest.raises(TargetError, match="expected NAME=NUMBER"):
            parse_overrides([bad])


def test_a_bad_target_on_the_command_line_is_exit_2_before_any_work(capsys):
    code, out, err = botlab(capsys, "bench", "runner", "--target", "overhed=1")
    assert (code, out) == (2, "")
    assert err == ("botlab bench: runner: no target 'overhed' (did you mean 'overhead'?); this bench's targets: "
                   "overhead\n")
    code, _, err = botlab(capsys, "bench", "sim", "--target", "rtf_lidar")
    assert code == 2 and "expected NAME=NUMBER" in err


# --- every bench judges what it prints ---------------------------------------------------------

def test_a_bench_whose_target_is_out_of_reach_exits_1_and_names_it(capsys):
    code, out, err = botlab(capsys, "bench", "runner", "--duration", "0.5", "--target", "overhead=0.001", "--json")
    assert code == 1
    r = json.loads(out)                                     # the figures are kept
    assert r["ticks"] == 25 and r["botlab_ticks_per_s"] > 0 and r["bare_py_trees_ticks_per_s"] > 0
    assert r["targets"] == {"overhead": 0.001} and not r["meets_targets"]
    assert len(r["missed"]) == 1 and r["missed"][0].startswith(f"overhead: {r['judged']['overhead']:.4g}x, "
                                                               "target < 0.001x (botlab runner wall time")
    assert "targets missed:\n  - overhead: " in err            # --json: said on stderr too


def test_the_same_bench_with_a_target_no_figure_can_miss_exits_0(capsys):
    code, out, _ = botlab(capsys, "bench", "runner", "--duration", "0.5", "--target", "overhead=1e9")
    assert code == 0
    assert "every target met: overhead < 1,000,000,000x" in out and "targets missed" not in out


def test_bench_sim_names_each_real_time_factor_it_misses():
    payload, human = bench_sim("empty", duration=0.5, targets={"rtf_lidar": 1e12, "rtf_camera": 0.0})
    assert [m.split(":")[0] for m in payload["missed"]] == ["rtf_lidar"]
    assert payload["judged"]["rtf_lidar"] == payload["lidar_on_camera_off"]["real_time_factor"] > 0
    assert "sim seconds per wall second" in payload["missed"][0] and "targets missed:\n  - rtf_lidar" in human


def test_bench_slam_misses_an_update_time_out_of_reach_and_a_count_it_did_not_measure():
    payload, human = bench_slam(targets={"ms_per_update_20k": 1e-9, "mapper_scans_per_s": 0.0}, counts=(20000,),
                                repeats=1, n_scans=5)
    assert [m.split(":")[0] for m in payload["missed"]] == ["ms_per_update_20k"]
    assert payload["judged"]["ms_per_update_20k"] == payload["filter"][0]["ms"]
    payload, _ = bench_slam(targets={"mapper_scans_per_s": 0.0}, counts=(100,), repeats=1, n_scans=5)
    assert payload["missed"] == ["ms_per_update_20k: not measured, target < 100 ms (median wall time of one "
                                 "particle-filter update, 20 000 particles, all 300 beams: 10 Hz)"]


def test_bench_planning_judges_the_peers_costs_and_the_course_astar_test():
    folder = shared_file("botlab/astar/narrow.map").parent
    small = dict(size=64, densities=(0.2,), mazes=1, problems=2, repeats=1, frontier_repeats=1)
    payload, human = bench_planning(str(folder), targets={"course_ms": math.inf}, **small)
    assert payload["missed"] == [] and payload["meets_targets"]
    assert payload["judged"]["cost_mismatches"] == 0 and payload["judged"]["course_wrong"] == 0
    assert payload["astar_test"]["problems"] == 27 and payload["astar_test"]["correct"] == 27
    assert "course astar_test: 27/27 correct" in human
    assert payload["frontiers"]["maze_3x3_known_frontiers"] == 2 and "find_frontiers on the 800 x 800" in human
    payload, _ = bench_planning(str(folder), targets={"course_ms": 1e-9}, **small)
    assert [m.split(":")[0] for m in payload["missed"]] == ["course_ms"]
    payload, _ = bench_planning(str(folder.parent / "no_such_folder"), **small)   # nothing to judge: a miss
    assert {m.split(":")[0] for m in payload["missed"]} == {"course_wrong", "course_ms"}

"""A mission's `expect:` block on every backend: an expectation that cannot be evaluated fails
the run with the reason, wherever it runs; one that needs ground truth is refused, before anything
moves, for a backend without it, unless it sits under `expect.ground_truth:` (judged in sim,
listed as not judged on the robot)."""

from __future__ import annotations

import json
import textwrap

import pytest

from botlab.behaviors.cli import main
from botlab.behaviors.expect import check_truth_figures, judge, truth_needs
from botlab.behaviors.mission import MissionError, load_mission
from botlab.behaviors.runner import RunError, run_mission

SUMMARY = {"status": "SUCCESS", "sim_time_s": 12.0, "ticks": 600, "robot": {"backend": "mbot"},
           "pose_error_m": None, "poses": {"fused": {"key": "/pose", "final": [1.0, 0.0, 0.0]}},
           "link": {"telemetry_hz": 24.4}}


def mission_file(tmp_path, expect: str, name: str = "drive") -> str:
    path = tmp_path / f"{name}.yaml"
    path.write_text(textwrap.dedent(f"""\
        mission: {name}
        robot: {{backend: sim, world: empty, seed: 1}}
        record: {{poses: {{fused: /pose}}}}
        tree:
          drive_to: {{goal: [0.3, 0.0], max_speed: 0.2}}
        expect:
        """) + textwrap.indent(textwrap.dedent(expect), "  "))
    return str(path)


# --- what needs ground truth -------------------------------------------------------------------

def test_the_figures_a_check_needs_truth_for_are_found_in_it():
    assert check_truth_figures("poses.gyrodometry.error < 0.5 * poses.encoders.error") == [
        "poses.gyrodometry.error", "poses.encoders.error"]
    assert check_truth_figures("collisions == 0 and len(collision_events) < 2") == ["collisions", "collision_events"]
    assert check_truth_figures("stack.height >= 2 and map_accuracy.recall > 0.9") == ["stack", "map_accuracy"]
    assert check_truth_figures("poses.fused.final[0] > 0.5 and ticks > 10 and link.telemetry_hz > 20") == []
    # a key in brackets is the same figure (it must not slip past the robot's refusal)
    assert check_truth_figures("poses['encoders'].error < 0.1 and poses.fused['heading_error'] < 1") == [
        "poses.encoders.error", "poses.fused.heading_error"]
    assert truth_needs({"status": "SUCCESS", "final_pose_error": 0.1, "max_collisions": 0,
                        "checks": ["ticks > 1", "home_error_m < 0.1"],
                        "ground_truth": {"checks": ["collisions == 0"]}}) == [
        "expect.final_pose_error", "expect.max_collisions", "expect.checks[1] (home_error_m)"]


# --- judged on every backend ---------------------------------------------------------------------

@pytest.mark.parametrize("has_truth", [True, False], ids=["sim", "robot"])
def test_a_check_that_cannot_be_evaluated_fails_the_run_with_the_reason(has_truth):
    expect = {"status": "SUCCESS", "checks": ["tickz > 10", "link.telemetry_hzz > 20", "ticks > 10"]}
    summary = {**SUMMARY, "robot": {"backend": "sim" if has_truth else "mbot"}}
    assert judge(expect, summary, has_truth)["failures"] == [
        "check 'tickz > 10': cannot evaluate: the summary has no 'tickz' (did you mean 'ticks'?)",
        "check 'link.telemetry_hzz > 20': cannot evaluate: no 'telemetry_hzz' in link (did you mean "
        "'telemetry_hz'?)"]


def test_ground_truth_expectations_are_judged_in_sim_and_listed_unjudged_on_the_robot():
    expect = {"status": "SUCCESS", "checks": ["ticks > 10"],
              "ground_truth": {"final_pose_error": 0.05, "checks": ["poses.fused.error < 0.05"]}}
    sim = {**SUMMARY, "robot": {"backend": "sim"}, "pose_error_m": 0.08,
           "poses": {"fused": {"key": "/pose", "final": [1.0, 0.0, 0.0], "error": 0.08}}}
    assert judge(expect, sim, True) == {"failures": [
        "final_pose_error: expected at most 0.05 m, got 0.0800 m", "check 'poses.fused.error < 0.05' is false: poses.fused.error = 0.08"]}
    assert judge(expect, SUMMARY, False) == {
        "failures": [], "not_judged": ["final_pose_error", "poses.fused.error < 0.05"],
        "not_judged_why": "expect.ground_truth: no ground truth on the mbot backend"}
    # the same block's typo still fails where it is judged
    typo = {"ground_truth": {"checks": ["poses.fused.eror < 0.05"]}}
    assert judge(typo, sim, True)["failures"] == [
        "check 'poses.fused.eror < 0.05': cannot evaluate: no 'eror' in poses.fused (did you mean 'error'?)"]


def test_a_truth_expectation_outside_the_block_fails_where_there_is_no_truth():
    # (validate and run refuse such a mission first; judged anyway, it cannot pass)
    failures = judge({"max_collisions": 0, "checks": ["collisions == 0", "ticks > 1"]}, SUMMARY, False)["failures"]
    assert failures == [
        "expect.max_collisions: needs ground truth, which the mbot backend does not have (move it under "
        "expect.ground_truth)",
        "expect.checks[0] (collisions): needs ground truth, which the mbot backend does not have (move it under "
        "expect.ground_truth)"]


def test_a_sim_run_judges_its_ground_truth_block(tmp_path):
    path = mission_file(tmp_path, """\
        status: SUCCESS
        checks: ["ticks > 5"]
        ground_truth:
          final_pose_error: 0.000001
          max_collisions: 0
        """)
    summary = run_mission(load_mission(path), tmp_path / "run", view=False)
    assert summary["status"] == "SUCCESS" and not summary["expectations"]["passed"]
    [failure] = summary["expectations"]["failures"]
    assert failure.startswith("final_pose_error: expected at most 1e-06 m, got ")


# --- refused before anything moves ----------------------------------------------------------------

def test_validate_for_the_robot_refuses_truth_expectations_and_names_where_they_go(tmp_path, capsys):
    path = mission_file(tmp_path, """\
        status: SUCCESS
        final_pose_error: 0.1
        checks: ["poses.fused.error < 0.1", "ticks > 5"]
        """)
    assert main(["validate", path]) == 0                       # for its own backend, sim
    capsys.readouterr()
    assert main(["validate", path, "--backend", "mbot", "--json"]) == 2           # bad input (DESIGN)
    out, err = capsys.readouterr()
    assert json.loads(out)["files"][path] == [
        f"{path}: expect.final_pose_error: needs ground truth, which the mbot backend does not have (move it "
        "under expect.ground_truth: judged in sim only)",
        f"{path}: expect.checks[0] (poses.fused.error): needs ground truth, which the mbot backend does not have "
        "(move it under expect.ground_truth: judged in sim only)"]
    assert "expect.checks[1]" not in err
    scoped = mission_file(tmp_path, """\
        status: SUCCESS
        checks: ["ticks > 5"]
        ground_truth: {final_pose_error: 0.1, checks: ["poses.fused.error < 0.1"]}
        """, name="scoped")
    assert main(["validate", scoped, "--backend", "mbot"]) == 0
    assert "ok (1 nodes) for the mbot backend" in capsys.readouterr().err


def test_run_on_the_robot_refuses_truth_expectations_before_touching_the_port(tmp_path, capsys):
    path = mission_file(tmp_path, """\
        status: SUCCESS
        max_collisions: 0
        """)
    assert main(["run", path, "--backend", "mbot", "--port", "/dev/ttyNOPE", "--lidar-port", "none",
                 "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "cannot run on the mbot backend (nothing moved)" in err
    assert "expect.max_collisions needs ground truth (only a simulator has it); the mbot backend has none" in err
    assert "does not exist" not in err                          # refused before the port was opened
    with pytest.raises(RunError, match=r"expect.max_collisions needs ground truth, which the mbot backend does not "
                                       r"have; move them under expect.ground_truth"):
        run_mission(load_mission(path), tmp_path / "run2", backend="mbot", robot_options={"port": "/dev/ttyNOPE"},
                    view=False)


def test_the_ground_truth_block_takes_only_truth_expectations_once(tmp_path):
    path = mission_file(tmp_path, """\
        final_pose_error: 0.1
        ground_truth: {final_pose_error: 0.1, within: 20, max_colisions: 0, checks: ["ticks >"]}
        """)
    with pytest.raises(MissionError) as err:
        load_mission(path)
    problems = "\n".join(err.value.problems)
    assert "expect.ground_truth.final_pose_error: also given at expect.final_pose_error: keep one" in problems
    assert "expect.ground_truth: unknown key 'within' (only final_pose_error, max_collisions, checks go here)" \
        in problems
    assert "unknown key 'max_colisions' (did you mean 'max_collisions'?)" in problems
    assert "expect.ground_truth.checks[0]: not an expression" in problems

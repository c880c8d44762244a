"""The `expect.checks` language (behaviors/checklang.py): only the summary's fields, no way out
to Python's objects, bounded numbers, text and time; compiled and type-checked at validate
against the summary's schema (behaviors/summary_schema.py), with file:line:col and did-you-mean;
a false check names its operands' values. The reproducers of issue 19 (security: expect) and
issue 18 (messages: expect) are here."""

from __future__ import annotations

import json
import textwrap
import time

import pytest

from botlab.behaviors.checklang import CheckError, compile_check, evaluate_check
from botlab.behaviors.expect import evaluate, judge
from botlab.behaviors.mission import MissionError, load_mission
from botlab.behaviors.runner import run_mission
from botlab.behaviors.summary_schema import SUMMARY, Type

ESCAPE = ("abs.__self__.__dict__[abs.__self__.__loader__.create_module.__globals__['sys'].modules['os']"
          ".environ['BOTLAB_PROBE_SECRET']] == 0")


def mission_with_checks(tmp_path, *checks: str, name: str = "drive") -> str:
    """A one-leaf sim mission whose expect.checks are `checks` (one per line, double-quoted)."""
    path = tmp_path / f"{name}.yaml"
    lines = "".join(f"    - {json.dumps(c)}\n" for c in checks)
    path.write_text(textwrap.dedent("""\
        mission: drive
        robot: {backend: sim, world: empty, seed: 1}
        record: {poses: {fused: /pose}}
        tree:
          drive_to: {goal: [0.3, 0.0], max_speed: 0.2}
        expect:
          checks:
        """) + lines)
    return str(path)


def refusal(tmp_path, check: str) -> str:
    """The one problem `botlab validate` finds in a mission with `check` (on line 8)."""
    path = mission_with_checks(tmp_path, check)
    with pytest.raises(MissionError) as err:
        load_mission(path)
    [problem] = err.value.problems
    return problem.replace(path, "M")


# --- issue 19, security: a check cannot reach Python's objects, nor hang, overflow or fill memory --

def test_a_check_cannot_climb_out_to_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("BOTLAB_PROBE_SECRET", "s3cr3t-value")
    # refused at validate, pointing at the first name that starts with '_'
    assert refusal(tmp_path, ESCAPE) == (
        "M:8:12: expect.checks[0]: '__self__': names that start with '_' are not allowed in a check")
    # and, judged anyway (a summary.json made by hand), it fails without reading anything
    failures = judge({"checks": [ESCAPE]}, {"ticks": 3, "robot": {"backend": "sim"}}, True)["failures"]
    assert failures == [f"check {ESCAPE!r}: cannot evaluate: '__self__': names that start with '_' are not "
                        "allowed in a check"]
    assert "s3cr3t" not in json.dumps(failures)


@pytest.mark.parametrize("check, col, message", [
    ("9**9**9**9 > 0", 3, "9 ** 9 ** 9: the result would exceed 1e+308"),
    ("10.0**400 > 1", 0, "10.0 ** 400: the result would exceed 1e+308"),
    ("'a' * 10**10 == ''", 0, "'a' * 10 ** 10: 10000000000 long, more than the 10000 a check may build"),
], ids=["power-tower", "float-overflow", "huge-text"])
def test_runaway_arithmetic_is_refused_at_validate_with_its_column(tmp_path, check, col, message):
    assert refusal(tmp_path, check) == f"M:8:{8 + col}: expect.checks[0]: {message}"     # the text starts at 8


@pytest.mark.parametrize("check", ["9**9**9**9 > ticks", "10.0**(400 + ticks) > 1", "'a' * 10**(10 + ticks) == ''",
                                   "ticks ** ticks ** ticks ** ticks > 1", "sqrt(ticks - 10) > 1", "1 / (ticks - 3) > 0"])
def test_runaway_arithmetic_that_reads_the_summary_fails_the_check_at_once(check):
    t0 = time.monotonic()
    [failure] = evaluate({"checks": [check]}, {"ticks": 3})
    assert time.monotonic() - t0 < 0.5
    assert failure.startswith(f"check {check!r}: cannot evaluate: ")


@pytest.mark.parametrize("check, message", [
    ("ticks.__class__ == 1", "'__class__': names that start with '_' are not allowed in a check"),
    ("robot['__x'] == 1", "'__x': names that start with '_' are not allowed in a check"),
    ("len.__call__(1) > 0", "'__call__': names that start with '_' are not allowed in a check"),
    ("open('/etc/passwd') == 1", "only abs, min, max, len, sqrt may be called"),
    ("(lambda: 1)() == 1", "only abs, min, max, len, sqrt may be called"),
    ("[t for t in events] == 1", "a comprehension is not allowed in a check"),
    ("'%999999999s' % ticks == ''", "'%' cannot combine text ('%999999999s') and a whole number (ticks)"),
    ("abs == 1", "'abs' is a function: call it, e.g. abs(...)"),
    ("events[0:9] == 1", "slices are not allowed in a check"),
    ("-" * 300 + "1 < 0", "nested deeper than 40 levels"),
    ("ticks > 1 and " * 40 + "ticks > 1", "569 characters: a check has at most 500"),
])
def test_only_the_summary_and_a_few_functions_are_reachable(check, message):
    with pytest.raises(CheckError) as err:
        compile_check(check)
    assert err.value.message == message


# --- issue 18, messages: names and types checked at validate, values shown when false --------------

def test_a_typo_is_a_located_error_at_validate_with_a_suggestion(tmp_path):
    assert refusal(tmp_path, "path_lenght_m < 5.0") == (
        "M:8:8: expect.checks[0]: the summary has no 'path_lenght_m' (did you mean 'path_length_m'?)")
    assert refusal(tmp_path, "ticks > 1 and poses.fusd.error < 0.1") == (
        "M:8:28: expect.checks[0]: no 'fusd' in poses (did you mean 'fused'?)")
    assert refusal(tmp_path, "ate.rsm < 0.03") == "M:8:12: expect.checks[0]: no 'rsm' in ate (did you mean 'rms'?)"


def test_a_mapping_compared_as_a_number_is_caught_at_validate_naming_its_field(tmp_path):
    assert refusal(tmp_path, "coverage >= 0.9") == (
        "M:8:8: expect.checks[0]: '>=' compares numbers, but coverage is a mapping (fraction, reachable_cells); "
        "compare one of its fields, e.g. coverage.fraction")
    assert refusal(tmp_path, "final_pose < 1.0").endswith(
        "final_pose is a list of numbers; compare an item (final_pose[0]) or its length (len(final_pose))")
    assert refusal(tmp_path, "status == 1") == (
        "M:8:8: expect.checks[0]: '==' compares text (status) with a whole number (1): never equal")
    assert refusal(tmp_path, "status == 'SUCESS'") == (
        "M:8:18: expect.checks[0]: status is never 'SUCESS' (did you mean 'SUCCESS'?) (it is one of SUCCESS, "
        "FAILURE, TIMEOUT, STUCK, STOPPED, ERROR, INTERRUPTED, RUNNING)")
    assert refusal(tmp_path, "ticks") == (
        "M:8:8: expect.checks[0]: a check is a condition (a comparison such as `ticks > 10`); this one is a whole "
        "number")


def test_a_false_check_names_its_operands_values():
    summary = {"pose_error_m": 0.071, "stack": {"height": 2, "capacity": 3}, "crates": [{}, {}, {}],
               "status": "TIMEOUT"}
    assert evaluate({"checks": ["pose_error_m < 0.05", "stack.height == min(len(crates), stack.capacity)",
                                "status == 'SUCCESS' or pose_error_m < 0.01"]}, summary) == [
        "check 'pose_error_m < 0.05' is false: pose_error_m = 0.071",
        "check 'stack.height == min(len(crates), stack.capacity)' is false: stack.height = 2, "
        "min(len(crates), stack.capacity) = 3",
        "check \"status == 'SUCCESS' or pose_error_m < 0.01\" is false: status = 'TIMEOUT', pose_error_m = 0.071"]


def test_null_is_named_and_and_short_circuits():
    robot = {"pose_error_m": None, "ticks": 5}
    assert evaluate({"checks": ["pose_error_m < 0.05"]}, robot) == [
        "check 'pose_error_m < 0.05': cannot evaluate: '<': pose_error_m is null"]
    assert evaluate({"checks": ["pose_error_m == None or pose_error_m < 0.05"]}, robot) == []
    assert evaluate({"checks": ["pose_error_m != None and pose_error_m < 0.05"]}, robot) == [
        "check 'pose_error_m != None and pose_error_m < 0.05' is false: pose_error_m = null"]


def test_the_shipped_checks_compile_and_mean_what_they_did():
    summary = {"coverage": {"fraction": 0.97, "reachable_cells": 900}, "home_error_m": 0.02,
               "stack": {"height": 3, "capacity": 3, "distance_to_place_m": 0.1}, "crates": [{}, {}, {}],
               "poses": {"gyrodometry": {"error": 0.01}, "encoders": {"error": 0.05}}, "ate": {"rms": 0.02},
               "waypoints_reached": 8, "not stuck": 0, "stuck": []}
    checks = ["coverage.fraction >= 0.95", "home_error_m < 0.05", "stack.height == min(len(crates), stack.capacity)",
              "stack.distance_to_place_m < 0.3", "poses.gyrodometry.error < 0.5 * poses.encoders.error",
              "ate.rms < 0.03", "waypoints_reached == 8", "not stuck", "poses['encoders'].error > 0.04",
              "abs(-2) == 2 and max(1, 2.5) == 2.5 and sqrt(16) == 4 and 7 // 2 == 3 and 7 % 2 == 1"]
    for check in checks:
        assert evaluate_check(compile_check(check), summary)[0], check


def test_every_refusal_is_quick():
    t0 = time.monotonic()
    for check in ["9**9**9**9 > 0", "'a' * 10**10 == ''", "(" * 199 + "1" + ")" * 199 + " > 0", "1" * 499,
                  "not " * 120 + "ticks", "ticks " + "+ ticks " * 61 + "> 0"]:
        try:
            compile_check(check)
        except CheckError:
            pass
    assert time.monotonic() - t0 < 1.0


# --- the schema is the summary's ------------------------------------------------------------------

def _conforms(value, t: Type, where: str) -> list[str]:
    """Where `value` is not of type `t` (the schema's)."""
    if value is None:
        return [] if t.nullable or t.kind == "any" else [f"{where}: null"]
    ok = {"num": isinstance(value, (int, float)) and not isinstance(value, bool),
          "int": isinstance(value, int) and not isinstance(value, bool), "bool": isinstance(value, bool),
          "str": isinstance(value, str), "list": isinstance(value, list), "record": isinstance(value, dict),
          "map": isinstance(value, dict), "any": True}[t.kind]
    if not ok:
        return [f"{where}: {type(value).__name__}, not {t.kind}"]
    out = []
    if t.kind == "list" and t.item:
        for i, v in enumerate(value):
            out += _conforms(v, t.item, f"{where}[{i}]")
    if t.kind == "map" and t.item:
        for k, v in value.items():
            out += _conforms(v, t.item, f"{where}.{k}")
    if t.kind == "record":
        for k, v in value.items():
            f = t.field(k)
            if f is None and not t.open:
                out.append(f"{where}.{k}: not in the schema")
            elif f is not None:
                out += _conforms(v, f, f"{where}.{k}")
    return out


def test_a_real_summary_is_what_the_schema_says(tmp_path):
    path = mission_with_checks(tmp_path, "ticks > 1")
    summary = run_mission(load_mission(path), tmp_path / "run", view=False)
    judged_after = {"expectations", "trace"}
    problems = [f"{k}: not in the schema" for k in summary if k not in SUMMARY and k not in judged_after]
    for key, value in summary.items():
        if key in SUMMARY:
            problems += _conforms(value, SUMMARY[key], key)
    assert problems == []
    assert {"ticks", "poses", "collisions", "ate", "final_pose"} <= set(summary)

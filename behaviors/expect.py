"""Expectations: a mission's `expect:` block checked against its run summary.

    expect:
      status: SUCCESS            # the root's final status
      within: 120                # sim seconds
      final_pose_error: 0.05     # metres between the pose estimate (pose_key, default /pose) and the truth
      max_collisions: 0          # broken: names each collision (time, place, what, leaf)
      checks:                    # expressions over the summary (names are its keys)
        - "path_length_m < 5.0"
      ground_truth:              # judged only where the backend has ground truth (sim)
        final_pose_error: 0.05
        checks: ["poses.gyrodometry.error < 0.5 * poses.encoders.error"]

A check is a condition in a small, safe language (behaviors/checklang.py): the summary's fields
(behaviors/summary_schema.py), numbers and text, arithmetic, comparisons, `and`/`or`/`not`, `.field`
and `[key]` on summary values, abs/min/max/len/sqrt; bounded in size, compiled and type-checked at
`botlab validate`. A check that is false names its operands' values
(`check 'pose_error_m < 0.05' is false: pose_error_m = 0.071`).

Every expectation is judged on every backend: one that cannot be evaluated (a figure the run's
summary lacks; a typo is refused before, at validate) fails the run with the reason. Expectations that need ground truth
(`final_pose_error`, `max_collisions`, checks naming `TRUTH_FIGURES` such as `poses.X.error`)
belong under `ground_truth:`, which a backend without it (the robot) does not judge and lists as
`not_judged`; anywhere else such an expectation makes the mission refused for that backend
(`truth_needs`, used by `botlab validate --backend`, `botlab run` and `botlab doctor`).
"""

from __future__ import annotations

import ast
import json
import math

from .checklang import MAX_CHARS, CheckError, compile_check, evaluate_check, parse
from .collisions import describe_collisions, first_collision
from .summary import RunSummary

#: Backends whose runs know where the robot truly is (and what it hit): the simulator.
BACKENDS_WITH_GROUND_TRUTH = frozenset({"sim"})
#: Expect keys that need ground truth.
TRUTH_KEYS = ("final_pose_error", "max_collisions")
#: Keys allowed in `expect.ground_truth`.
GROUND_TRUTH_KEYS = ("final_pose_error", "max_collisions", "checks")
#: Summary figures that only a backend with ground truth gives: the true pose and what is
#: measured against it, and the simulator's own counts (collisions, stuck periods, crates).
TRUTH_FIGURES = frozenset({"true_pose", "pose_error_m", "heading_error_rad", "home_error_m",
                           "waypoint_true_error_max_m", "ate", "trajectory_csv", "map_accuracy", "coverage",
                           "collisions", "collision_events", "stuck", "distance_m", "crates", "dockings", "stack"})
#: Fields of `poses.LABEL` measured against the truth.
TRUTH_POSE_FIELDS = frozenset({"error", "heading_error"})


def has_ground_truth(backend: str) -> bool:
    """Whether runs on `backend` have ground truth (the expectations under `ground_truth:` are judged)."""
    return backend in BACKENDS_WITH_GROUND_TRUTH


def _member(node) -> tuple[str, ast.AST] | None:
    """(name, owner) of `owner.name` or `owner['name']`, None for any other node."""
    if isinstance(node, ast.Attribute):
        return node.attr, node.value
    if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant) and isinstance(node.slice.value, str):
        return node.slice.value, node.value
    return None


def _dotted(node) -> list[str] | None:
    """["poses", "gyrodometry", "error"] for `poses.gyrodometry.error` (or `poses['gyrodometry'].error`),
    None if not a plain chain."""
    parts = []
    while (step := _member(node)) is not None:
        parts.append(step[0])
        node = step[1]
    if not isinstance(node, ast.Name):
        return None
    return [node.id, *reversed(parts)]


def check_truth_figures(check: str) -> list[str]:
    """The figures of `check` that need ground truth ("collisions", "poses.encoders.error"),
    in order of appearance; [] for a check that does not parse (validate says why)."""
    if not isinstance(check, str) or len(check) > MAX_CHARS:
        return []
    try:
        tree = parse(check.strip())
    except CheckError:
        return []
    found: list[str] = []
    inner = set()
    for node in ast.walk(tree):
        if _member(node) is not None and id(node) not in inner:
            chain = _dotted(node)
            sub = node
            while (step := _member(sub)) is not None:
                inner.add(id(step[1]))
                sub = step[1]
            if chain and chain[0] == "poses" and len(chain) >= 3 and chain[2] in TRUTH_POSE_FIELDS:
                found.append(".".join(chain[:3]))
            elif chain and chain[0] in TRUTH_FIGURES:
                found.append(chain[0])
        elif isinstance(node, ast.Name) and node.id in TRUTH_FIGURES:
            found.append(node.id)
    return list(dict.fromkeys(found))


def truth_needs(expect: dict | None) -> list[str]:
    """The expectations outside `ground_truth:` that need ground truth, each named as in the
    mission ("expect.final_pose_error", "expect.checks[0] (poses.encoders.error)")."""
    out = [f"expect.{key}" for key in TRUTH_KEYS if key in (expect or {})]
    for i, check in enumerate((expect or {}).get("checks") or ()):
        figures = check_truth_figures(check) if isinstance(check, str) else []
        if figures:
            out.append(f"expect.checks[{i}] ({', '.join(figures)})")
    return out


def parse_check(text, labels: dict | None = None) -> str | None:
    """None if `text` is a valid check (it compiles against the summary's schema, with the
    mission's `labels` such as {"poses": ["fused"]}), else what is wrong with it."""
    try:
        compile_check(text, labels)
    except CheckError as e:
        return e.message
    return None


def _names(check: str) -> set[str]:
    """The summary keys a check reads (its bare names)."""
    return {n.id for n in ast.walk(parse(check.strip())) if isinstance(n, ast.Name)}


def _show(value) -> str:
    """An operand's value, short: 0.071, null, 'SUCCESS', [1.0, 0.0, 0.0] (cut at 80 characters)."""
    if isinstance(value, float):
        return f"{value:.6g}"
    text = json.dumps(value) if isinstance(value, (dict, list)) or value is None else repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _judge_check(check, summary: RunSummary, data: dict) -> str | None:
    """None if `check` holds on `summary` (`data`: its fields as summary.json holds them), else
    the sentence saying why not: its operands' values, or why it cannot be evaluated."""
    try:
        ok, operands = evaluate_check(compile_check(check), data)
    except CheckError as e:
        return f"check {check!r}: cannot evaluate: {e.message}"
    except (ArithmeticError, ValueError) as e:
        return f"check {check!r}: cannot evaluate: {e}"
    if ok:
        return None
    shown = ", ".join(f"{expr} = {_show(v)}" for expr, v in operands)
    collided = first_collision(summary) if _names(check) & {"collisions", "collision_events"} else None
    return f"check {check!r} is false" + (f": {shown}" if shown else "") + (f" ({collided})" if collided else "")


def judge(expect: dict | None, summary: RunSummary | dict, has_truth: bool) -> dict:
    """The expect block judged against a run's summary: {"failures": [sentences], and without
    ground truth "not_judged": the keys and checks of `ground_truth:` left unjudged, and why}.
    Expectations needing ground truth outside `ground_truth:` fail on a backend without it
    (`botlab validate --backend` and `botlab run` refuse such a mission before it starts)."""
    expect = dict(expect or {})
    scoped = expect.pop("ground_truth", None) or {}
    if has_truth:
        merged = {**expect, **{k: v for k, v in scoped.items() if k != "checks"}}
        merged["checks"] = list(expect.get("checks") or ()) + list(scoped.get("checks") or ())
        return {"failures": evaluate(merged, summary)}
    backend = (RunSummary.of(summary).robot or {}).get("backend", "this")
    failures = [f"{need}: needs ground truth, which the {backend} backend does not have (move it under "
                "expect.ground_truth)" for need in truth_needs(expect)]
    kept = {k: v for k, v in expect.items() if k not in TRUTH_KEYS}
    kept["checks"] = [c for c in expect.get("checks") or () if not check_truth_figures(c)]
    failures += evaluate(kept, summary)
    not_judged = [k for k in scoped if k != "checks"] + list(scoped.get("checks") or ())
    out = {"failures": failures}
    if not_judged:
        out["not_judged"] = not_judged
        out["not_judged_why"] = f"expect.ground_truth: no ground truth on the {backend} backend"
    return out


def evaluate(expect: dict | None, summary: RunSummary | dict) -> list[str]:
    """Every broken expectation, as a sentence naming the expected and the actual value (the
    keys of `expect` at its top level; see `judge` for `ground_truth:`). A check that cannot be
    evaluated is broken, with the reason. `summary`: a RunSummary, or a dict of its fields."""
    if not expect:
        return []
    data = summary if isinstance(summary, dict) else summary.to_dict()     # what the checks read
    summary = RunSummary.of(summary)
    failures = []
    if "status" in expect and summary.status != expect["status"]:
        failures.append(f"status: expected {expect['status']}, got {summary.status}"
                        + (f" ({summary.reason})" if summary.reason else ""))
    sim_time = math.inf if summary.sim_time_s is None else summary.sim_time_s
    if "within" in expect and sim_time > expect["within"]:
        failures.append(f"within: expected at most {expect['within']:g} s, took {summary.sim_time_s:.2f} s")
    if "final_pose_error" in expect:
        err = summary.pose_error_m
        if err is None:
            failures.append("final_pose_error: no pose error (no ground truth or no pose estimate)")
        elif err > expect["final_pose_error"]:
            failures.append(f"final_pose_error: expected at most {expect['final_pose_error']:g} m, got {err:.4f} m")
    if "max_collisions" in expect and (summary.collisions or 0) > expect["max_collisions"]:
        failures.append(f"max_collisions: expected at most {expect['max_collisions']}, got {describe_collisions(summary)}")
    for check in expect.get("checks", []):
        failure = _judge_check(check, summary, data)
        if failure:
            failures.append(failure)
    return failures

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

A check is a small expression — comparisons, arithmetic, `and`/`or`/`not`, attribute access into
the summary, and abs/min/max/len — parsed with `ast` and evaluated without Python's builtins.

Every expectation is judged on every backend: one that cannot be evaluated (a name the summary
lacks, a typo included) fails the run with the reason. Expectations that need ground truth
(`final_pose_error`, `max_collisions`, checks naming `TRUTH_FIGURES` such as `poses.X.error`)
belong under `ground_truth:`, which a backend without it (the robot) does not judge and lists as
`not_judged`; anywhere else such an expectation makes the mission refused for that backend
(`truth_needs`, used by `botlab validate --backend`, `botlab run` and `botlab doctor`).
"""

from __future__ import annotations

import ast
import math
import operator
from types import SimpleNamespace

from .collisions import describe_collisions, first_collision

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow, ast.Mod: operator.mod}
_CMPOPS = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
           ast.Eq: operator.eq, ast.NotEq: operator.ne}
_FUNCS = {"abs": abs, "min": min, "max": max, "len": len, "sqrt": math.sqrt}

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


def _dotted(node) -> list[str] | None:
    """["poses", "gyrodometry", "error"] for `poses.gyrodometry.error`, None if not a plain chain."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return [node.id, *reversed(parts)]


def check_truth_figures(check: str) -> list[str]:
    """The figures of `check` that need ground truth ("collisions", "poses.encoders.error"),
    in order of appearance; [] for a check that does not parse."""
    try:
        tree = ast.parse(check, mode="eval")
    except SyntaxError:
        return []
    found: list[str] = []
    inner = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and id(node) not in inner:
            chain = _dotted(node)
            sub = node.value
            while isinstance(sub, ast.Attribute):
                inner.add(id(sub))
                sub = sub.value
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


def parse_check(text) -> str | None:
    """None if `text` is a valid check expression, else what is wrong with it."""
    if not isinstance(text, str):
        return "a check is an expression in quotes, e.g. \"collisions == 0\""
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as e:
        return f"not an expression: {e.msg}"
    for node in ast.walk(tree):
        if isinstance(node, (ast.Expression, ast.Compare, ast.BinOp, ast.UnaryOp, ast.BoolOp, ast.Name,
                             ast.Load, ast.Constant, ast.Attribute, ast.Subscript, ast.And, ast.Or, ast.Not,
                             ast.USub, ast.Call)) or type(node) in _BINOPS or type(node) in _CMPOPS:
            if isinstance(node, ast.Call) and not (isinstance(node.func, ast.Name) and node.func.id in _FUNCS):
                return f"only {', '.join(_FUNCS)} may be called"
            continue
        return f"'{type(node).__name__}' is not allowed in a check"
    return None


def _namespace(value):
    if isinstance(value, dict):
        return SimpleNamespace(**{str(k): _namespace(v) for k, v in value.items()})
    if isinstance(value, list):
        return [_namespace(v) for v in value]
    return value


def _eval(node, env):
    if isinstance(node, ast.Expression):
        return _eval(node.body, env)
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name):
        if node.id in _FUNCS:
            return _FUNCS[node.id]
        if not hasattr(env, node.id):
            raise NameError(f"the summary has no '{node.id}'")
        return getattr(env, node.id)
    if isinstance(node, ast.Attribute):
        base = _eval(node.value, env)
        if not hasattr(base, node.attr):
            raise NameError(f"no '{node.attr}' in {ast.unparse(node.value)}")
        return getattr(base, node.attr)
    if isinstance(node, ast.Subscript):
        return _eval(node.value, env)[_eval(node.slice, env)]
    if isinstance(node, ast.UnaryOp):
        v = _eval(node.operand, env)
        return -v if isinstance(node.op, ast.USub) else (not v)
    if isinstance(node, ast.BinOp):
        return _BINOPS[type(node.op)](_eval(node.left, env), _eval(node.right, env))
    if isinstance(node, ast.BoolOp):
        values = [_eval(v, env) for v in node.values]
        return all(values) if isinstance(node.op, ast.And) else any(values)
    if isinstance(node, ast.Compare):
        left = _eval(node.left, env)
        for op, comp in zip(node.ops, node.comparators):
            right = _eval(comp, env)
            if not _CMPOPS[type(op)](left, right):
                return False
            left = right
        return True
    if isinstance(node, ast.Call):
        return _eval(node.func, env)(*[_eval(a, env) for a in node.args])
    raise ValueError(f"cannot evaluate {type(node).__name__}")


def _names(check: str) -> set[str]:
    """The summary keys a check reads (its bare names)."""
    return {n.id for n in ast.walk(ast.parse(check, mode="eval")) if isinstance(n, ast.Name)}


def judge(expect: dict | None, summary: dict, has_truth: bool) -> dict:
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
    backend = (summary.get("robot") or {}).get("backend", "this")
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


def evaluate(expect: dict | None, summary: dict) -> list[str]:
    """Every broken expectation, as a sentence naming the expected and the actual value (the
    keys of `expect` at its top level; see `judge` for `ground_truth:`). A check that cannot be
    evaluated is broken, with the reason."""
    if not expect:
        return []
    failures = []
    if "status" in expect and summary.get("status") != expect["status"]:
        failures.append(f"status: expected {expect['status']}, got {summary.get('status')}"
                        + (f" ({summary.get('reason')})" if summary.get("reason") else ""))
    if "within" in expect and summary.get("sim_time_s", math.inf) > expect["within"]:
        failures.append(f"within: expected at most {expect['within']:g} s, took {summary.get('sim_time_s'):.2f} s")
    if "final_pose_error" in expect:
        err = summary.get("pose_error_m")
        if err is None:
            failures.append("final_pose_error: no pose error (no ground truth or no pose estimate)")
        elif err > expect["final_pose_error"]:
            failures.append(f"final_pose_error: expected at most {expect['final_pose_error']:g} m, got {err:.4f} m")
    if "max_collisions" in expect and (summary.get("collisions") or 0) > expect["max_collisions"]:
        failures.append(f"max_collisions: expected at most {expect['max_collisions']}, got {describe_collisions(summary)}")
    env = _namespace(summary)
    for check in expect.get("checks", []):
        try:
            ok = _eval(ast.parse(check, mode="eval"), env)
        except (NameError, TypeError, KeyError, IndexError, ZeroDivisionError, ValueError) as e:
            failures.append(f"check {check!r}: cannot evaluate: {e}")
            continue
        if not ok:
            collided = first_collision(summary) if _names(check) & {"collisions", "collision_events"} else None
            failures.append(f"check {check!r} is false" + (f" ({collided})" if collided else ""))
    return failures

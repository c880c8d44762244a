"""Scoring of one run of a competition event (`behaviors.compete.rules`) from its summary.

`score_run(event, summary, places)` scores one run from its summary (a `RunSummary`, as botlab's
runner returns it and writes it to summary.json; or any dict with the same fields) and returns a plain dict:
`success`, `score` (the weighted sum of `score.terms`), every metric of the kind, and the
broken `success` criteria as `failures` with a short `failure` group for reports.

Pure arithmetic on the summary: nothing here runs a robot.

Metrics (units in the names; `None` when the summary does not report the field):

* every kind: `status`, `sim_time_s`, `time_s` (= sim time), `collisions`, `distance_m`,
  `pose_error_m` (final estimate against the truth).
* `speed_run`: the mapping lap, then the timed lap through the checkpoints (laps are the
  `path_started` events of path-following nodes; `rules.timed_lap` / `rules.mapping_lap` name
  the nodes, by the last part of their tree path, or `last` / `previous`):
  `laps`, `mapping_lap_s`, `timed_lap_s` (start of the timed lap to its last checkpoint, or to
  the end of the run when it did not finish), `checkpoints_total`, `checkpoints_reached`,
  `checkpoints_missed`, `checkpoint_errors_m` (true distance to each checkpoint when the robot
  declared it reached), `checkpoint_error_max_m`, `checkpoint_error_mean_m`,
  `estimate_error_max_m` (pose estimate against the truth at the checkpoints).
* `stack`: from the summary's `crates` (`id`, `pose`, `level`, `resting_on`, `carried`):
  `stack_height` (crates in the tallest stack whose bottom crate lies within
  `rules.tolerance_m` of the place `rules.target`; anywhere when the world has no such place),
  `crates_stacked` (= stack_height - 1), `crates_total`, `crates_carried` (still on the fork),
  `stack_offset_m` (that bottom crate's distance from the target), `stack_capacity` (the
  tallest stack the robot's fork can build, from the summary's `stack.capacity`; None when not
  told), `stack_complete` (1 when the stack holds every crate of the arena, or as many as the
  fork can stack; else 0).
* `maze`: `coverage` (fraction of the reachable free space the map knows), `uncovered`
  (1 - coverage), `home_error_m` (true distance from home at the end), `ate_rms_m`,
  `map_precision`.
"""

from __future__ import annotations

import math

from ..summary import RunSummary
from .rules import Event

__all__ = ["rank_key", "score_run", "stacks_of"]


# --------------------------------------------------------------------------- scoring

def score_run(event: Event, summary: RunSummary | dict | None, places: dict | None = None,
              checkpoints: int | None = None) -> dict:
    """Score one run. `summary`: the run's summary dict (None when the run could not run at
    all); `places`: the world's named places {name: (x, y[, theta])} (the stack target);
    `checkpoints`: how many checkpoints the world's route has (a speed run whose timed lap
    never started missed them all).

    Returns {"success": bool, "score": float | None, "metrics": {...}, "failures": [why, ...],
    "failure": short group of the first failure or None}.
    """
    if summary is None:
        return {"success": False, "score": None, "metrics": {}, "failures": ["the run did not start"],
                "failure": "did not run"}
    summary = RunSummary.of(summary)
    metrics = _common(summary)
    metrics.update(_KIND_METRICS[event.kind](event, summary, places or {}, checkpoints))
    failures = [why for why in (c.check(metrics) for c in event.success) if why]
    score = None
    if all(metrics.get(k) is not None for k in event.terms):
        score = round(sum(w * float(metrics[k]) for k, w in event.terms.items()), 4)
    return {"success": not failures, "score": score, "metrics": metrics, "failures": failures,
            "failure": _group(failures[0], summary) if failures else None}


def rank_key(event: Event, result: dict) -> tuple:
    """Sort key of one scored run: successes first, then the better score; a run with no
    score last."""
    score = result.get("score")
    if score is None:
        return (0 if result.get("success") else 1, 1, 0.0)
    return (0 if result.get("success") else 1, 0, score if event.better == "lower" else -score)


def _group(first: str, summary: RunSummary) -> str:
    """A short, stable group name for a failure: the broken check without its measured value;
    for a mission that failed, the node that failed."""
    metric = first.split(" ", 1)[0]
    if metric == "status":
        status = "?" if summary.status is None else summary.status
        reason = str(summary.reason or "")
        node = reason.split(":", 1)[0].strip() if ":" in reason else ""
        return f"status {status}" + (f" at {node}" if node and status == "FAILURE" else "")
    if "not reported" in first:
        return f"{metric} not reported"
    return f"{metric} out of bounds ({first.split(', needs ', 1)[-1]})"


def _num(value):
    return None if value is None else float(value)


def _common(summary: RunSummary) -> dict:
    t = summary.sim_time_s
    return {"status": summary.status, "sim_time_s": _num(t), "time_s": _num(t),
            "collisions": summary.collisions, "distance_m": _num(summary.distance_m),
            "pose_error_m": _num(summary.pose_error_m)}


def _lap_nodes(events: list) -> list[str]:
    """Path-following nodes in the order they started a path (each once)."""
    out = []
    for e in events:
        if e.get("kind") == "path_started" and e.get("node") not in out:
            out.append(e.get("node"))
    return out


def _pick_lap(nodes: list[str], rule, default_index: int | None) -> str | None:
    if rule in (None, "none", False):
        return None
    if rule in ("last", "previous"):
        return nodes[default_index] if default_index is not None and -len(nodes) <= default_index < len(nodes) else None
    for node in nodes:
        if str(node).rsplit("/", 1)[-1] == str(rule):
            return node
    return None


def _speed_run(event: Event, summary: RunSummary, places: dict, checkpoints: int | None) -> dict:
    events = summary.events or []
    nodes = _lap_nodes(events)
    timed = _pick_lap(nodes, event.rules.get("timed_lap"), -1)
    mapping_rule = event.rules.get("mapping_lap")
    if mapping_rule == "previous":
        mapping = nodes[nodes.index(timed) - 1] if timed in nodes and nodes.index(timed) > 0 else None
    else:
        mapping = _pick_lap(nodes, mapping_rule, None)
    end = float(summary.sim_time_s or 0.0)
    out = {"laps": len(nodes), "mapping_lap_s": None, "timed_lap_s": None, "checkpoints_total": None,
           "checkpoints_reached": 0, "checkpoints_missed": None, "checkpoint_errors_m": [],
           "checkpoint_error_max_m": None, "checkpoint_error_mean_m": None, "estimate_error_max_m": None}

    def lap(node):
        started = [e for e in events if e.get("node") == node and e.get("kind") == "path_started"]
        reached = [e for e in events if e.get("node") == node and e.get("kind") == "waypoint_reached"]
        total = len(started[0].get("waypoints") or []) if started else 0
        t0 = float(started[0]["t"]) if started else None
        done = {e.get("index") for e in reached}
        finished = total > 0 and len(done) >= total
        t1 = float(reached[-1]["t"]) if finished else end
        return t0, t1, total, reached, done

    if mapping is not None:
        t0, t1, *_ = lap(mapping)
        out["mapping_lap_s"] = None if t0 is None else round(t1 - t0, 4)
    if timed is None:
        out["timed_lap_s"] = event.time_limit_s            # never started: the worst time
        out["checkpoints_total"] = out["checkpoints_missed"] = checkpoints
        return out
    t0, t1, total, reached, done = lap(timed)
    errors = [float(e["true_error_m"]) for e in reached if e.get("true_error_m") is not None]
    est = [math.hypot(e["estimate"][0] - e["true_pose"][0], e["estimate"][1] - e["true_pose"][1])
           for e in reached if e.get("estimate") is not None and e.get("true_pose") is not None]
    out.update({"timed_lap_s": round(min(t1 - t0, event.time_limit_s), 4), "checkpoints_total": total,
                "checkpoints_reached": len(done), "checkpoints_missed": max(total - len(done), 0),
                "checkpoint_errors_m": [round(v, 5) for v in errors],
                "checkpoint_error_max_m": round(max(errors), 5) if errors else None,
                "checkpoint_error_mean_m": round(sum(errors) / len(errors), 5) if errors else None,
                "estimate_error_max_m": round(max(est), 5) if est else None})
    return out


def stacks_of(crates: list[dict]) -> dict:
    """Stacks of a summary's `crates` (`id`, `pose`, `level`, `resting_on`, `carried`): base id ->
    ids in that stack, bottom first. Carried crates are in none. A summary without `resting_on`
    (older runs) puts a raised crate on the nearest floor crate."""
    by_id = {c["id"]: c for c in crates}

    def base_of(crate, seen=()):
        below = crate.get("resting_on")
        if below is None or below not in by_id or below in seen:
            return crate
        return base_of(by_id[below], seen + (crate["id"],))

    floor = [b for b in crates if b.get("level", 0) == 0 and not b.get("carried")]
    members: dict = {}
    for c in crates:
        if c.get("carried"):
            continue
        base = c
        if "resting_on" in c:
            base = base_of(c)
        elif c.get("level", 0) > 0 and floor:
            base = min(floor, key=lambda b: math.dist(b["pose"][:2], c["pose"][:2]))
        members.setdefault(base["id"], []).append(c)
    return {k: [c["id"] for c in sorted(v, key=lambda c: int(c.get("level", 0)))] for k, v in members.items()}


def _stack(event: Event, summary: RunSummary, places: dict, checkpoints: int | None) -> dict:
    crates = [c for c in (summary.crates or []) if isinstance(c, dict) and "id" in c]
    by_id = {c["id"]: c for c in crates}
    target = places.get(str(event.rules.get("target")))
    tolerance = float(event.rules.get("tolerance_m", 0.1))
    heights = {base: max(int(by_id[i].get("level", 0)) for i in ids) + 1 for base, ids in stacks_of(crates).items()}
    best, offset = 0, None
    for base_id, height in heights.items():
        d = math.dist(by_id[base_id]["pose"][:2], target[:2]) if target is not None else 0.0
        if d <= tolerance and (height > best or (height == best and (offset is None or d < offset))):
            best, offset = height, d
    capacity = (summary.stack or {}).get("capacity")
    possible = len(crates) if capacity is None else min(len(crates), int(capacity))
    return {"stack_height": best, "crates_stacked": max(best - 1, 0), "crates_total": len(crates),
            "crates_carried": sum(1 for c in crates if c.get("carried")),
            "stack_offset_m": None if offset is None or target is None else round(offset, 5),
            "stack_capacity": capacity, "stack_complete": int(best > 0 and best >= possible)}


def _maze(event: Event, summary: RunSummary, places: dict, checkpoints: int | None) -> dict:
    coverage = (summary.coverage or {}).get("fraction")
    coverage = 0.0 if coverage is None else float(coverage)
    return {"coverage": coverage, "uncovered": round(1.0 - coverage, 6),
            "home_error_m": _num(summary.home_error_m),
            "ate_rms_m": _num((summary.ate or {}).get("rms")),
            "map_precision": _num((summary.map_accuracy or {}).get("precision"))}


_KIND_METRICS = {"speed_run": _speed_run, "stack": _stack, "maze": _maze}

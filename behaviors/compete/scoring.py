"""Competition events as data: rules, arenas and scoring (the course's three events).

An event is a YAML file in `sim2d/events/` (`event_names()` lists them; a path to a file of
your own works too)::

    event: maze                      # its name (the file's stem for the shipped ones)
    kind: maze                       # which metrics are measured: speed_run | stack | maze
    title: "Event 3: maze exploration"
    mission: maze_explore            # the mission a team would start from (a shipped one's name, or a path)
    arenas: ["maze:rows=3,cols=3"]   # default worlds (built-in names, files, maze specs)
    time_limit_s: 600                # robot time; a run still going is stopped: TIMEOUT
    randomize: {start_xy_m: 0.03, start_theta_rad: 0.1}   # per episode, from its seed
    rules: {}                        # what the kind's metrics need (laps, target, ...)
    success: ["status == SUCCESS", "coverage >= 0.9"]     # all must hold
    score: {better: lower, unit: s, terms: {time_s: 1.0, uncovered: 300.0}}
    report: {time: time_s, pose_error: home_error_m, columns: [coverage]}   # what the report shows

`score_run(event, summary, places)` scores one run from its summary dict (the `summary.json`
that botlab's runner writes; any dict with the same fields will do) and returns a plain dict:
`success`, `score` (the weighted sum of `score.terms`), every metric of the kind, and the
broken `success` criteria as `failures` with a short `failure` group for reports.
`arena(world, seed, randomize)` builds the world of one episode: the start pose (and `home`
with it) and the crates are drawn from the episode seed, and a maze or crate-arena spec without
`seed=` takes the episode seed (a new layout per episode), so an episode is fully named by
(event, world, seed, overrides).

Pure data and arithmetic: nothing here runs a robot, and nothing imports the framework.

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

import dataclasses
import difflib
import math
import re
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .errors import Sim2dError
from .world import CrateSpec, Pose, World, wrap_angle

__all__ = ["EVENTS_DIR", "KINDS", "Criterion", "Event", "EventError", "Randomize", "arena", "event_names",
           "load_event", "rank_key", "score_run", "world_for_seed"]

EVENTS_DIR = Path(__file__).parent / "events"

#: Metrics every kind reports, then each kind's own.
COMMON_METRICS = ("status", "sim_time_s", "time_s", "collisions", "distance_m", "pose_error_m")
KINDS = {
    "speed_run": ("laps", "mapping_lap_s", "timed_lap_s", "checkpoints_total", "checkpoints_reached",
                  "checkpoints_missed", "checkpoint_errors_m", "checkpoint_error_max_m", "checkpoint_error_mean_m",
                  "estimate_error_max_m"),
    "stack": ("stack_height", "crates_stacked", "crates_total", "crates_carried", "stack_offset_m", "stack_capacity",
              "stack_complete"),
    "maze": ("coverage", "uncovered", "home_error_m", "ate_rms_m", "map_precision"),
}
#: Rules each kind understands, with their defaults.
KIND_RULES = {
    "speed_run": {"timed_lap": "last", "mapping_lap": "previous"},
    "stack": {"target": "stack", "tolerance_m": 0.10},
    "maze": {},
}
TOP_KEYS = ("event", "kind", "title", "description", "mission", "arenas", "time_limit_s", "randomize", "rules",
            "success", "score", "report")
OPS = {">=": lambda a, b: a >= b, "<=": lambda a, b: a <= b, "==": lambda a, b: a == b,
       "!=": lambda a, b: a != b, ">": lambda a, b: a > b, "<": lambda a, b: a < b}
_CRITERION = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(>=|<=|==|!=|>|<)\s*(\S+)\s*$")
#: A stream of the episode seed kept for the arena, apart from the robot's own noise streams.
ARENA_STREAM = zlib.crc32(b"sim2d.scoring.arena")
#: Draws tried for a randomized pose that keeps its clearance, before the nominal pose is kept.
MAX_DRAWS = 50


class EventError(Sim2dError):
    """An event file that cannot be loaded, or an unknown event; one line per problem."""

    def __init__(self, message: str, problems: list[str] | None = None):
        self.problems = problems or [message]
        super().__init__(message if problems is None else "\n".join(self.problems))


@dataclass(frozen=True)
class Criterion:
    """One success condition, `metric op value`, as written in the event file."""

    metric: str
    op: str
    value: float | str

    @property
    def text(self) -> str:
        return f"{self.metric} {self.op} {self.value}"

    def check(self, metrics: dict) -> str | None:
        """None when it holds, else why not (one line, with the value measured)."""
        got = metrics.get(self.metric)
        if got is None:
            return f"{self.metric} not reported (needs {self.text})"
        if isinstance(self.value, str) or isinstance(got, str):
            ok = OPS[self.op](str(got), str(self.value))
        else:
            ok = OPS[self.op](float(got), float(self.value))
        if ok:
            return None
        shown = f"{got:.4g}" if isinstance(got, float) else str(got)
        return f"{self.metric} {shown}, needs {self.op} {self.value}"


@dataclass(frozen=True)
class Randomize:
    """What each episode draws from its seed (uniformly within +-the given amounts).

    `start_xy_m` / `start_theta_rad`: the start pose (and `home` when it is the start);
    `crate_xy_m` / `crate_theta_rad`: every crate on the floor; `maze_start`: `fixed`, or `random`
    for a start cell drawn from the seed (maze specs that name no start_row/start_col);
    `clearance_m`: the least distance from the start to a wall or crate [m] (a draw closer than
    that is drawn again).
    """

    start_xy_m: float = 0.0
    start_theta_rad: float = 0.0
    crate_xy_m: float = 0.0
    crate_theta_rad: float = 0.0
    maze_start: str = "fixed"
    clearance_m: float = 0.13

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes) -> "Randomize":
        """A copy with `changes` (validated; raises EventError naming the bad key or value)."""
        problems = []
        for key, value in changes.items():
            if key not in self.keys():
                problems.append(f"randomize.{key}: unknown{_suggest(key, self.keys())}; keys: {', '.join(self.keys())}")
            elif key == "maze_start":
                if value not in ("fixed", "random"):
                    problems.append(f"randomize.maze_start: must be fixed or random, got {value!r}")
            elif isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                problems.append(f"randomize.{key}: must be a number >= 0, got {value!r}")
        if problems:
            raise EventError(problems[0], problems)
        return dataclasses.replace(self, **{k: (v if k == "maze_start" else float(v)) for k, v in changes.items()})


@dataclass(frozen=True)
class Event:
    """A competition event, as loaded from its YAML file (see the module docstring)."""

    name: str
    kind: str
    title: str
    description: str
    mission: str | None
    arenas: tuple[str, ...]
    time_limit_s: float
    randomize: Randomize
    rules: dict
    success: tuple[Criterion, ...]
    better: str                     # "lower" or "higher" score wins
    terms: dict                     # metric -> weight; score = sum(weight * metric)
    unit: str
    report: dict
    path: Path

    @property
    def metrics(self) -> tuple[str, ...]:
        return COMMON_METRICS + KINDS[self.kind]


# --------------------------------------------------------------------------- loading

def event_names() -> list[str]:
    """The events shipped with sim2d (`sim2d/events/*.yaml`)."""
    return sorted(p.stem for p in EVENTS_DIR.glob("*.yaml"))


def load_event(name_or_path: str | Path) -> Event:
    """A shipped event by name (`speed_run`, `stack`, `maze`) or an event file; raises
    `EventError` with every problem (file: key: what is wrong), or a "did you mean"."""
    text = str(name_or_path)
    path = Path(text)
    if path.suffix not in (".yaml", ".yml"):
        path = EVENTS_DIR / f"{text}.yaml"
        if not path.exists():
            names = event_names()
            raise EventError(f"unknown event '{text}'{_suggest(text, names)}; events: {', '.join(names)}")
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise EventError(f"{path}: no such event file") from None
    except yaml.YAMLError as e:
        raise EventError(f"{path}: not valid YAML: {e}") from None
    return _parse(doc, path)


def _parse(doc, path: Path) -> Event:
    problems: list[str] = []

    def bad(where: str, message: str) -> None:
        problems.append(f"{path}: {where}: {message}" if where else f"{path}: {message}")

    if not isinstance(doc, dict):
        raise EventError(f"{path}: an event is a mapping with at least 'event:', 'kind:', 'success:' and 'score:'")
    for key in doc:
        if key not in TOP_KEYS:
            bad(str(key), f"unknown key{_suggest(key, TOP_KEYS)}")
    for key in ("event", "kind", "success", "score"):
        if key not in doc:
            bad("", f"missing required key '{key}'")
    kind = doc.get("kind")
    if kind is not None and kind not in KINDS:
        bad("kind", f"unknown kind {kind!r}{_suggest(kind, KINDS)}; kinds: {', '.join(KINDS)}")
        kind = None
    metrics = COMMON_METRICS + (KINDS[kind] if kind else ())

    def metric_ok(where: str, name) -> bool:
        if kind is None:
            return False
        if name not in metrics:
            bad(where, f"unknown metric {name!r}{_suggest(name, metrics)}; {kind} metrics: {', '.join(metrics)}")
            return False
        return True

    rules = dict(KIND_RULES.get(kind, {}))
    given = doc.get("rules") or {}
    if not isinstance(given, dict):
        bad("rules", "expected a mapping")
        given = {}
    for key, value in given.items():
        if kind is not None and key not in rules:
            bad(f"rules.{key}", f"not a rule of {kind}{_suggest(key, rules)}; rules: {', '.join(rules) or 'none'}")
        rules[key] = value

    randomize = Randomize()
    given = doc.get("randomize") or {}
    if not isinstance(given, dict):
        bad("randomize", "expected a mapping")
    else:
        try:
            randomize = randomize.replace(**given)
        except EventError as e:
            problems.extend(f"{path}: {p}" for p in e.problems)

    success = []
    items = doc.get("success") or []
    if not isinstance(items, list):
        bad("success", "expected a list of checks such as 'coverage >= 0.9'")
        items = []
    for i, item in enumerate(items):
        m = _CRITERION.match(str(item))
        if not m:
            bad(f"success[{i}]", f"expected 'metric op value' (op one of {' '.join(OPS)}), got {item!r}")
            continue
        name, op, raw = m.groups()
        if metric_ok(f"success[{i}]", name):
            value = yaml.safe_load(raw)
            if isinstance(value, bool) or not isinstance(value, (int, float, str)):
                bad(f"success[{i}]", f"compare with a number or a word, got {raw!r}")
            else:
                success.append(Criterion(name, op, value))

    score = doc.get("score") or {}
    better, terms, unit = "lower", {}, ""
    if not isinstance(score, dict):
        bad("score", "expected {better: lower|higher, terms: {metric: weight}}")
    else:
        better = score.get("better", "lower")
        if better not in ("lower", "higher"):
            bad("score.better", f"must be lower or higher, got {better!r}")
        unit = str(score.get("unit", ""))
        for key in score:
            if key not in ("better", "terms", "unit"):
                bad(f"score.{key}", f"unknown key{_suggest(key, ('better', 'terms', 'unit'))}")
        raw_terms = score.get("terms") or {}
        if not isinstance(raw_terms, dict) or not raw_terms:
            bad("score.terms", "expected a mapping of metric: weight (at least one)")
            raw_terms = {}
        for name, weight in raw_terms.items():
            if metric_ok(f"score.terms.{name}", name):
                if isinstance(weight, bool) or not isinstance(weight, (int, float)):
                    bad(f"score.terms.{name}", f"weight must be a number, got {weight!r}")
                else:
                    terms[name] = float(weight)
    report = {"time": "time_s", "pose_error": "pose_error_m", "columns": [], **(doc.get("report") or {})}
    for key, name in report.items():
        if key not in ("time", "pose_error", "columns"):
            bad(f"report.{key}", f"unknown key{_suggest(key, ('time', 'pose_error', 'columns'))}")
        elif key == "columns":
            if not isinstance(name, list):
                bad("report.columns", "expected a list of metrics")
            else:
                for i, column in enumerate(name):
                    metric_ok(f"report.columns[{i}]", column)
        else:
            metric_ok(f"report.{key}", name)
    arenas = doc.get("arenas") or []
    if isinstance(arenas, str) or not isinstance(arenas, list):
        bad("arenas", "expected a list of worlds")
        arenas = []
    arenas = tuple(_resolve_arena(str(a), path) for a in arenas)
    limit = doc.get("time_limit_s", 600.0)
    if isinstance(limit, bool) or not isinstance(limit, (int, float)) or limit <= 0:
        bad("time_limit_s", f"must be a positive number of seconds, got {limit!r}")
        limit = 600.0
    if problems:
        raise EventError(problems[0], problems)
    return Event(name=str(doc["event"]), kind=kind, title=str(doc.get("title", doc["event"])),
                 description=str(doc.get("description", "")).strip(), mission=doc.get("mission"),
                 arenas=arenas, time_limit_s=float(limit), randomize=randomize, rules=rules,
                 success=tuple(success), better=better, terms=terms, unit=unit, report=report, path=path)


def _resolve_arena(name: str, event_path: Path) -> str:
    """Arena files named relative to the event file (`arenas/stack.yaml`) become absolute."""
    if name.endswith((".yaml", ".yml", ".map")) and not Path(name).is_absolute():
        candidate = event_path.parent / name
        if candidate.exists():
            return str(candidate)
    return name


# --------------------------------------------------------------------------- scoring

def score_run(event: Event, summary: dict | None, places: dict | None = None, checkpoints: int | None = None) -> dict:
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


def _group(first: str, summary: dict) -> str:
    """A short, stable group name for a failure: the broken check without its measured value;
    for a mission that failed, the node that failed."""
    metric = first.split(" ", 1)[0]
    if metric == "status":
        status = summary.get("status", "?")
        reason = str(summary.get("reason") or "")
        node = reason.split(":", 1)[0].strip() if ":" in reason else ""
        return f"status {status}" + (f" at {node}" if node and status == "FAILURE" else "")
    if "not reported" in first:
        return f"{metric} not reported"
    return f"{metric} out of bounds ({first.split(', needs ', 1)[-1]})"


def _num(value):
    return None if value is None else float(value)


def _common(summary: dict) -> dict:
    t = summary.get("sim_time_s")
    return {"status": summary.get("status"), "sim_time_s": _num(t), "time_s": _num(t),
            "collisions": summary.get("collisions"), "distance_m": _num(summary.get("distance_m")),
            "pose_error_m": _num(summary.get("pose_error_m"))}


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


def _speed_run(event: Event, summary: dict, places: dict, checkpoints: int | None) -> dict:
    events = summary.get("events") or []
    nodes = _lap_nodes(events)
    timed = _pick_lap(nodes, event.rules.get("timed_lap"), -1)
    mapping_rule = event.rules.get("mapping_lap")
    if mapping_rule == "previous":
        mapping = nodes[nodes.index(timed) - 1] if timed in nodes and nodes.index(timed) > 0 else None
    else:
        mapping = _pick_lap(nodes, mapping_rule, None)
    end = float(summary.get("sim_time_s") or 0.0)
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


def _stack(event: Event, summary: dict, places: dict, checkpoints: int | None) -> dict:
    crates = [c for c in (summary.get("crates") or []) if isinstance(c, dict) and "id" in c]
    by_id = {c["id"]: c for c in crates}
    target = places.get(str(event.rules.get("target")))
    tolerance = float(event.rules.get("tolerance_m", 0.1))
    heights = {base: max(int(by_id[i].get("level", 0)) for i in ids) + 1 for base, ids in stacks_of(crates).items()}
    best, offset = 0, None
    for base_id, height in heights.items():
        d = math.dist(by_id[base_id]["pose"][:2], target[:2]) if target is not None else 0.0
        if d <= tolerance and (height > best or (height == best and (offset is None or d < offset))):
            best, offset = height, d
    capacity = (summary.get("stack") or {}).get("capacity")
    possible = len(crates) if capacity is None else min(len(crates), int(capacity))
    return {"stack_height": best, "crates_stacked": max(best - 1, 0), "crates_total": len(crates),
            "crates_carried": sum(1 for c in crates if c.get("carried")),
            "stack_offset_m": None if offset is None or target is None else round(offset, 5),
            "stack_capacity": capacity, "stack_complete": int(best > 0 and best >= possible)}


def _maze(event: Event, summary: dict, places: dict, checkpoints: int | None) -> dict:
    coverage = (summary.get("coverage") or {}).get("fraction")
    coverage = 0.0 if coverage is None else float(coverage)
    return {"coverage": coverage, "uncovered": round(1.0 - coverage, 6),
            "home_error_m": _num(summary.get("home_error_m")),
            "ate_rms_m": _num((summary.get("ate") or {}).get("rms")),
            "map_precision": _num((summary.get("map_accuracy") or {}).get("precision"))}


_KIND_METRICS = {"speed_run": _speed_run, "stack": _stack, "maze": _maze}


# --------------------------------------------------------------------------- arenas

#: Procedural worlds whose spec takes a seed: a spec of these without `seed=` is a template.
SEEDED_WORLDS = ("maze", "crates")


def world_for_seed(spec: str, seed: int) -> str:
    """A procedural world spec (`maze:...`, `crates:...`) that names no `seed=` takes the
    episode seed (a new maze or crate layout per episode); any other world is returned as it is."""
    text = str(spec).strip()
    head, _, body = text.partition(":")
    if head.strip() not in SEEDED_WORLDS:
        return text
    keys = [item.partition("=")[0].strip() for item in body.split(",") if item.strip()]
    if "seed" in keys:
        return text
    return f"{head.strip()}:seed={int(seed)}" + (f",{body}" if body.strip() else "")


def arena(world: str, seed: int, randomize: Randomize | None = None) -> World:
    """The world of one episode: `world` (a built-in name, a file, or a maze or crate-arena spec;
    see `world_for_seed`) with the start pose, `home` and the crates drawn from `seed` within
    `randomize`'s amounts. Same arguments, same world. Raises `WorldError` for a bad world."""
    from . import load_world
    randomize = randomize or Randomize()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), ARENA_STREAM]))
    spec = world_for_seed(world, seed)
    if randomize.maze_start == "random" and spec.startswith("maze:") and "start_row" not in spec:
        name = load_world(spec).name                 # the canonical spec names rows and cols
        rows = int(re.search(r"rows=(\d+)", name).group(1))
        cols = int(re.search(r"cols=(\d+)", name).group(1))
        spec = f"{spec},start_row={int(rng.integers(rows))},start_col={int(rng.integers(cols))}"
    w = load_world(spec)
    crates = tuple(_draw_crate(c, w, rng, randomize) for c in w.crates)
    start = _draw_start(w, crates, rng, randomize)
    places = dict(w.places)
    if "home" not in places or places["home"] == w.start:
        places["home"] = start
    note = (f" Episode seed {seed}: start ({start.x:.3f}, {start.y:.3f}, {start.theta:.3f})."
            if start != w.start or crates != w.crates else "")
    return dataclasses.replace(w, start=start, places=places, crates=crates, description=w.description + note)


def _clearance(x: float, y: float, edges: np.ndarray) -> float:
    """Least distance [m] from (x, y) to the edges (N, 4)."""
    if len(edges) == 0:
        return math.inf
    a, b = edges[:, 0:2], edges[:, 2:4]
    ab = b - a
    t = np.clip(((x - a[:, 0]) * ab[:, 0] + (y - a[:, 1]) * ab[:, 1]) / np.maximum((ab ** 2).sum(1), 1e-12), 0, 1)
    d = np.hypot(a[:, 0] + t * ab[:, 0] - x, a[:, 1] + t * ab[:, 1] - y)
    return float(d.min())


def _draw_start(w: World, crates, rng, r: Randomize) -> Pose:
    if r.start_xy_m == 0 and r.start_theta_rad == 0:
        return w.start
    for _ in range(MAX_DRAWS):
        dx, dy = rng.uniform(-r.start_xy_m, r.start_xy_m, 2) if r.start_xy_m else (0.0, 0.0)
        dth = rng.uniform(-r.start_theta_rad, r.start_theta_rad) if r.start_theta_rad else 0.0
        x, y = w.start.x + float(dx), w.start.y + float(dy)
        near_crate = any(math.hypot(c.pose.x - x, c.pose.y - y) < r.clearance_m + c.size * 0.71 for c in crates)
        if _clearance(x, y, w.edges) >= r.clearance_m and not near_crate:
            return Pose(round(x, 6), round(y, 6), round(wrap_angle(w.start.theta + float(dth)), 6))
    return w.start


def _draw_crate(c: CrateSpec, w: World, rng, r: Randomize) -> CrateSpec:
    if c.level != 0 or (r.crate_xy_m == 0 and r.crate_theta_rad == 0):
        return c
    for _ in range(MAX_DRAWS):
        dx, dy = rng.uniform(-r.crate_xy_m, r.crate_xy_m, 2) if r.crate_xy_m else (0.0, 0.0)
        dth = rng.uniform(-r.crate_theta_rad, r.crate_theta_rad) if r.crate_theta_rad else 0.0
        x, y = c.pose.x + float(dx), c.pose.y + float(dy)
        if _clearance(x, y, w.edges) >= c.size * 0.71 + 0.01:
            return dataclasses.replace(c, pose=Pose(round(x, 6), round(y, 6),
                                                    round(wrap_angle(c.pose.theta + float(dth)), 6)))
    return c


def _suggest(name, names) -> str:
    hint = difflib.get_close_matches(str(name), [str(n) for n in names], n=1)
    return f" (did you mean '{hint[0]}'?)" if hint else ""


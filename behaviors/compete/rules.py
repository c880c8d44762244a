"""Competition events as data: their files, rules and success criteria (the course's three events).

An event is a YAML file in `behaviors/compete/events/` (`event_names()` lists them; a path to a
file of your own works too)::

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

`load_event(name_or_path)` reads one into an `Event`. `behaviors.compete.scoring` scores a run's
summary with it (the metrics of each kind are listed there); the world of an episode (its start
pose, `home` and crates drawn from the episode seed within `randomize`) is the simulator's
(`sim2d.arena`, reached through `hal.backends.sim.episode_world`).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from dataclasses import dataclass
from pathlib import Path

import yaml

from botlab.hal.backends import sim as sim_backend

__all__ = ["EVENTS_DIR", "KINDS", "Criterion", "Event", "EventError", "Randomize", "event_names", "load_event"]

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


class EventError(Exception):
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
class Randomize(sim_backend.Randomize):
    """An event's `randomize:` block: what each episode draws from its seed (the fields are
    sim2d.arena.Randomize's, which builds the episode's world), with `replace` validating a
    change (an event file's, or `--set arena.KEY=...`)."""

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
    """The events shipped with botlab (`behaviors/compete/events/*.yaml`)."""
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


def _suggest(name, names) -> str:
    hint = difflib.get_close_matches(str(name), [str(n) for n in names], n=1)
    return f" (did you mean '{hint[0]}'?)" if hint else ""

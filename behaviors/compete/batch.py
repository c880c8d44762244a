"""A batch: every (world, seed, sweep point) episode of one event and mission, planned,
checked before anything runs, then run on an engine into a resumable output folder.

`plan_batch(...)` turns the command line's words into a `Plan` and raises `PlanError` with
every problem (unknown event, a mission that does not validate at some sweep point, a bad
world, a seed range such as `5-1`, a bad sweep) before a single episode starts.
`run_batch(plan, out, engine)` runs the episodes that the folder does not hold yet (see
`table`), appending each result as it finishes, and returns what happened.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from botlab import hal

from ..errors import BotlabError
from .engines import WORKER_DIED
from .episode import NONDETERMINISTIC, Episode, file_sha256, split_overrides
from .progress import Progress
from .table import ResultsTable

#: Largest batch one command plans (a typo such as --seeds 1-1000000 fails at once).
MAX_EPISODES = 100_000
#: Times an episode is started again after the process running it died, before it counts as an error.
MAX_ATTEMPTS = 2
#: Keys compete sets itself.
RESERVED = {"robot.world": "--worlds", "robot.seed": "--seeds", "robot.backend": "(compete runs in sim)"}


class PlanError(BotlabError):
    """Bad input to a batch; `problems` has one line each. Exit status 2."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


@dataclass
class Plan:
    """A checked batch, ready to run."""

    event: object                # compete.rules.Event
    event_arg: str               # as given on the command line (for replay commands)
    mission: Path                # absolute
    mission_shown: str           # as given
    mission_sha256: str
    worlds: list[str]
    seeds: list[int]
    sweep: list[tuple[str, list]]
    sets: list[tuple[str, object]]
    episodes: list[Episode] = field(default_factory=list)

    @property
    def identity(self) -> dict:
        return {"event": self.event.name, "event_sha256": file_sha256(self.event.path),
                "mission_sha256": self.mission_sha256, "overrides": {k: v for k, v in self.sets}}

    @property
    def points(self) -> list[tuple]:
        keys = [k for k, _ in self.sweep]
        return [tuple(zip(keys, values)) for values in itertools.product(*[v for _, v in self.sweep])] or [()]


# --------------------------------------------------------------------------- parsing

def parse_seeds(text: str) -> list[int]:
    """`1-100`, `7`, `1,3,10-12` -> seeds in that order, each once. Raises ValueError."""
    seeds: list[int] = []
    if not str(text).strip():
        raise ValueError("--seeds: empty; write a range such as 1-100, or 1,3,10-12")
    for part in str(text).split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ValueError(f"--seeds {text}: {part!r} is not a seed or a range of seeds (such as 1-100)") from None
        if a < 0 or b < 0:
            raise ValueError(f"--seeds {text}: seeds are integers >= 0")
        if b < a:
            raise ValueError(f"--seeds {text}: the range {part} is empty (it starts after it ends); did you mean {b}-{a}?")
        if b - a + 1 > MAX_EPISODES:
            raise ValueError(f"--seeds {text}: {b - a + 1} seeds; at most {MAX_EPISODES}")
        seeds.extend(s for s in range(a, b + 1) if s not in seeds)
    return seeds


def _value(raw: str):
    try:
        return yaml.safe_load(raw)
    except yaml.YAMLError:
        return raw


def parse_sets(items) -> list[tuple[str, object]]:
    out = []
    for item in items or ():
        key, sep, raw = str(item).partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set {item!r}: expected key=value, for example --set speed=0.4")
        out.append((key.strip(), _value(raw)))
    return out


def parse_sweep(items) -> list[tuple[str, list]]:
    """`["speed=0.3,0.5", "radius=0.14,0.16"]` -> [("speed", [0.3, 0.5]), ("radius", [0.14, 0.16])]."""
    out = []
    for item in items or ():
        key, sep, raw = str(item).partition("=")
        values = [v.strip() for v in raw.split(",")]
        if not sep or not key.strip() or not raw.strip() or any(not v for v in values):
            raise ValueError(f"--sweep {item!r}: expected key=v1,v2,..., for example --sweep speed=0.3,0.45,0.6")
        parsed = [_value(v) for v in values]
        if len({json.dumps(v, sort_keys=True, default=str) for v in parsed}) != len(parsed):
            raise ValueError(f"--sweep {item!r}: a value is given twice")
        out.append((key.strip(), parsed))
    return out


# --------------------------------------------------------------------------- planning

def plan_batch(event: str, mission: str | None, worlds=None, seeds: str = "1-10", sweep=None, sets=None,
               traces: str = "failed", time_limit_s: float | None = None) -> Plan:
    """Check everything and list the episodes; raise `PlanError` naming every problem."""
    from botlab.hal.backends.sim import WorldError, episode_world

    from ..mission import MissionError, load_mission
    from .rules import EventError, load_event
    problems: list[str] = []
    try:
        ev = load_event(event)
    except EventError as e:
        raise PlanError(e.problems) from None
    try:
        seed_list = parse_seeds(seeds)
    except ValueError as e:
        problems.append(str(e))
        seed_list = []
    try:
        sweep_list = parse_sweep(sweep)
        set_list = parse_sets(sets)
    except ValueError as e:
        raise PlanError(problems + [str(e)]) from None
    keys = [k for k, _ in set_list] + [k for k, _ in sweep_list]
    for key in sorted({k for k in keys if keys.count(k) > 1}):
        problems.append(f"{key}: given more than once (in --set and --sweep together)")
    for key in keys:
        if key in RESERVED:
            problems.append(f"{key}: compete sets it itself; use {RESERVED[key]}")
    from ..shipped import resolve
    from_event = not mission
    mission = mission or ev.mission
    if not mission:
        problems.append(f"event {ev.name} names no mission; give one with --mission")
        raise PlanError(problems)
    path = resolve(mission, prefer_shipped=from_event)   # a file, or a shipped mission's name
    if not path.exists():
        hint = f" (the event's mission {ev.mission} is not written yet?)" if mission == ev.mission else ""
        raise PlanError(problems + [f"--mission {mission}: no such file{hint}"])
    plan = Plan(event=ev, event_arg=event, mission=path.resolve(), mission_shown=str(mission),
                mission_sha256=file_sha256(path), worlds=[], seeds=seed_list, sweep=sweep_list, sets=set_list)
    # Every sweep point must validate: the mission with its overrides, the arena changes.
    seen_problems: set = set()
    randomizes = []
    for point in plan.points:
        arena_changes, mission_overrides = split_overrides(list(plan.sets) + list(point))
        try:
            randomizes.append(ev.randomize.replace(**arena_changes))
        except EventError as e:
            for p in e.problems:
                if p not in seen_problems:
                    seen_problems.add(p)
                    problems.append(f"--set/--sweep arena.{p.removeprefix('randomize.')}")
            continue
        try:
            m = load_mission(path, overrides={k: v for k, v in mission_overrides.items()})
            backend = m.robot.get("backend", "sim")
            if backend != "sim":
                problems.append(f"{mission}: robot backend {backend!r}; compete runs missions in sim")
            else:                                   # robot options: built, not connected, so checked
                options = {k: v for k, v in m.robot.items() if k not in ("backend", "world", "seed")}
                try:
                    hal.make("sim", **options)
                except hal.HalError as e:
                    label = " ".join(f"{k}={v}" for k, v in point)
                    if str(e) not in seen_problems:
                        seen_problems.add(str(e))
                        problems.append(f"{e}" + (f" (sweep point {label})" if label else ""))
        except MissionError as e:
            label = " ".join(f"{k}={v}" for k, v in point)
            for p in e.problems:                    # each problem once, with the first sweep point that has it
                if p not in seen_problems:
                    seen_problems.add(p)
                    problems.append(p + (f" (sweep point {label})" if label and "--set" in p else ""))
    world_list = [str(w) for w in (worlds or ev.arenas)]
    if not world_list:
        problems.append(f"event {ev.name} names no arenas; give --worlds")
    resolved = []
    for w in world_list:
        if w.endswith((".yaml", ".yml", ".map")) and Path(w).exists():
            w = str(Path(w).resolve())              # workers may run elsewhere (another cwd, a Ray node)
        resolved.append(w)
        try:
            episode_world(w, seed_list[0] if seed_list else 1, randomizes[0] if randomizes else None)
        except WorldError as e:
            problems.extend(f"--worlds {w}: {p}" if not p.startswith(w) else p for p in e.problems)
        except Exception as e:                      # a world that fails to build in any other way
            problems.append(f"--worlds {w}: {type(e).__name__}: {e}")
    plan.worlds = list(dict.fromkeys(resolved))
    if traces not in ("failed", "all", "none"):
        problems.append(f"--traces {traces}: one of failed, all, none")
    n = len(seed_list) * len(plan.points) * len(plan.worlds)
    if n > MAX_EPISODES:
        problems.append(f"{n} episodes; at most {MAX_EPISODES} in one batch")
    if problems:
        raise PlanError(problems)
    for seed in seed_list:
        for point in plan.points:
            for world in plan.worlds:
                plan.episodes.append(Episode(event=str(ev.path), mission=str(plan.mission),
                                             mission_sha256=plan.mission_sha256, world=world, seed=seed,
                                             overrides=tuple(plan.sets) + tuple(point), point=tuple(point),
                                             time_limit_s=time_limit_s, traces=traces))
    return plan


# --------------------------------------------------------------------------- running

def outcome(result: dict) -> dict:
    """The part of a result that the same episode reproduces exactly (no timing, no worker)."""
    return {k: v for k, v in result.items() if k not in NONDETERMINISTIC and k != "traceback"}


def _error_result(plan: Plan, ep: Episode, why: str) -> dict:
    return {"id": ep.id, "event": plan.event.name, "world": ep.world, "world_name": None, "seed": ep.seed,
            "point": dict(ep.point), "point_label": ep.point_label, "overrides": dict(ep.overrides),
            "status": "ERROR", "reason": why, "success": False, "score": None, "metrics": {}, "failures": [why],
            "failure": "error: worker died", "sim_time_s": None, "ticks": None, "start_pose": None,
            "wall_time_s": None, "worker": None, "files": {}}


class _Terminate(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: stop the workers, keep every finished result."""


def run_batch(plan: Plan, out: str | Path, engine, progress: bool | None = None) -> dict:
    """Run the plan's episodes that `out` does not hold yet (see the module docstring).

    Returns {"results": [one per planned episode that has a result, in plan order], "ran",
    "skipped", "errors", "interrupted", "wall_time_s", "engine", "torn_lines_dropped"}.
    """
    out = Path(out)
    wall0 = time.monotonic()
    ran: dict[str, dict] = {}
    interrupted = False
    with ResultsTable(out) as table:
        old = table.check_batch(plan.identity)
        finished = table.load()
        table.write_batch(_batch_json(plan, old))
        pending = deque(ep for ep in plan.episodes if ep.id not in finished)
        skipped = len(plan.episodes) - len(pending)
        view = Progress(plan.event.name, total=len(plan.episodes), skipped=skipped,
                        enabled=progress)
        attempts: dict[str, int] = {}
        if pending:
            previous = None
            if threading.current_thread() is threading.main_thread():
                previous = signal.signal(signal.SIGTERM, _on_sigterm)
            try:
                engine.start()
                inflight: dict = {}
                while pending or inflight:
                    while pending and len(inflight) < engine.capacity:
                        ep = pending.popleft()
                        inflight[engine.submit(ep)] = ep
                        view.started()
                    view.draw()
                    for handle, result in engine.wait(list(inflight), timeout=0.25):
                        ep = inflight.pop(handle)
                        attempts[ep.id] = attempts.get(ep.id, 0) + 1
                        if result is WORKER_DIED:
                            if attempts[ep.id] < MAX_ATTEMPTS:
                                view.requeued()
                                pending.appendleft(ep)
                                continue
                            result = _error_result(plan, ep, f"the process running it died {attempts[ep.id]} times")
                        result["event"] = plan.event.name
                        result["replay"] = ep.replay_command(plan.event_arg, plan.mission_shown)
                        if attempts[ep.id] > 1:
                            result["attempts"] = attempts[ep.id]
                        table.append(result)
                        ran[ep.id] = result
                        view.finished(result)
                        view.draw()
            except KeyboardInterrupt:
                interrupted = True
            finally:
                engine.close(cancel=interrupted)
                if previous is not None:
                    signal.signal(signal.SIGTERM, previous)
                view.close()
        dropped = table.dropped_torn
        garbled = table.skipped_bad
    results = [ran.get(ep.id) or finished.get(ep.id) for ep in plan.episodes]
    results = [r for r in results if r is not None]
    return {"results": results, "ran": len(ran), "skipped": skipped, "planned": len(plan.episodes), "errors": sum(1 for r in results if r.get("status") == "ERROR"),
            "interrupted": interrupted, "wall_time_s": round(time.monotonic() - wall0, 3),
            "engine": engine.describe(), "torn_lines_dropped": dropped, "garbled_lines_moved": garbled}


def _on_sigterm(signum, frame):
    raise _Terminate()


def _batch_json(plan: Plan, old: dict | None) -> dict:
    old = old or {}
    sweep = {k: list(v) for k, v in (old.get("sweep") or {}).items()}
    for key, values in plan.sweep:
        sweep.setdefault(key, [])
        sweep[key] += [v for v in values if v not in sweep[key]]
    command = " ".join(sys.argv) if sys.argv and sys.argv[0] else ""
    return {**plan.identity, "event_title": plan.event.title, "event_file": str(plan.event.path),
            "kind": plan.event.kind, "mission": plan.mission_shown, "mission_path": str(plan.mission),
            "worlds": list(dict.fromkeys((old.get("worlds") or []) + plan.worlds)),
            "seeds": sorted(set(old.get("seeds") or []) | set(plan.seeds)),
            "sweep": sweep, "cwd": os.getcwd(),
            "commands": (old.get("commands") or []) + ([command] if command else [])}

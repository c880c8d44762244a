"""One episode of a competition batch, as a worker runs it.

An `Episode` names everything that decides the run: the event, the mission file (and its
SHA-256, so a worker on another machine refuses a different file), the world (a maze spec
without `seed=` becomes a new maze per seed), the seed, and the overrides (`--set` and the
sweep point; `arena.*` keys change the event's randomization, the rest go to the mission as
`--set` does). Same episode, same result: the simulator, the arena and every plugin draw from
the seed only.

`run_episode(episode)` runs in a worker process (a local pool or a Ray task): it builds the
arena, runs the mission in a temporary folder, scores the summary with the event's rules and
returns a plain dict, with the run's files (summary, picture, map; the trace when asked) as
bytes, so the parent alone writes the output folder, wherever the worker ran. It never raises:
an exception becomes a result with status ERROR and the traceback.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import os
import shlex
import socket
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

#: A worker's environment: every numeric library on one thread (N workers use N cores), and one
#: string-hash seed for every worker, so no set or dict of names iterates in a worker's own order.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMEXPR_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1", "NUMBA_NUM_THREADS": "1",
              "PYTHONHASHSEED": "0"}
#: Result fields that differ between two runs of the same episode (timing, where it ran).
NONDETERMINISTIC = ("wall_time_s", "cpu_time_s", "worker", "attempts")
#: Files of the run folder kept with every result (`trace.jsonl` per `traces`).
KEPT_FILES = ("summary.json", "topdown.png", "map.png")


@dataclass(frozen=True)
class Episode:
    """One (world, seed, sweep point) run of a batch. `overrides`: every override, fixed and
    swept, as (key, value) pairs; `point`: the swept ones only (the leaderboard's rows)."""

    event: str
    mission: str                 # absolute path
    mission_sha256: str
    world: str
    seed: int
    overrides: tuple = ()
    point: tuple = ()
    time_limit_s: float | None = None
    traces: str = "failed"       # keep trace.jsonl(.gz) for: failed | all | none
    id: str = field(default="", compare=False)

    def __post_init__(self):
        if not self.id:
            object.__setattr__(self, "id", episode_id(self.world, self.seed, self.overrides))

    @property
    def point_label(self) -> str:
        return point_label(self.point)

    def replay_command(self, event_name: str, mission_shown: str) -> str:
        """The command that runs this episode alone, keeping its trace."""
        parts = ["botlab", "compete", event_name, "--mission", mission_shown, "--worlds", self.world,
                 "--seeds", str(self.seed)]
        for key, value in self.overrides:
            parts += ["--set", f"{key}={_text(value)}"]
        parts += ["--traces", "all", "--out", f"runs/replay/{self.id}"]
        return " ".join(shlex.quote(p) for p in parts)


def episode_id(world: str, seed: int, overrides) -> str:
    """A short stable name of an episode: the same (world, seed, overrides) give the same id."""
    key = json.dumps([str(world), int(seed), [[k, v] for k, v in overrides]], sort_keys=True, default=str)
    return hashlib.sha1(key.encode()).hexdigest()[:12]


def point_label(point) -> str:
    return " ".join(f"{k}={_text(v)}" for k, v in point) or "default"


def _text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return str(value)


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def split_overrides(overrides) -> tuple[dict, dict]:
    """(arena randomization changes, mission overrides as `load_mission` takes them)."""
    arena, mission = {}, {}
    for key, value in overrides:
        if key.startswith("arena."):
            arena[key[len("arena."):]] = value
        else:
            mission[key] = value
    return arena, mission


def limit_threads() -> None:
    """Keep this process to one thread of numeric work (a worker of a pool of N on N cores)."""
    for key, value in WORKER_ENV.items():
        if key != "PYTHONHASHSEED":           # read at interpreter start only: the engines set it
            os.environ[key] = value
    try:
        import cv2
        cv2.setNumThreads(0)          # OpenCV: no worker threads of its own
    except ImportError:
        pass


def init_worker() -> None:
    """Initializer of a local pool's worker: one thread, Ctrl-C left to the parent (which stops
    the pool), and (Linux) killed with the parent, so a SIGKILLed batch leaves no orphans."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass
    limit_threads()


def run_episode(ep: Episode) -> dict:
    """Run one episode; return its result (see the module docstring). Never raises."""
    wall0, cpu0 = time.monotonic(), time.process_time()
    result = {"id": ep.id, "event": None, "world": ep.world, "world_name": None, "seed": ep.seed,
              "point": dict(ep.point), "point_label": ep.point_label, "overrides": dict(ep.overrides),
              "status": "ERROR", "reason": "", "success": False, "score": None, "metrics": {}, "failures": [],
              "failure": None, "sim_time_s": None, "ticks": None, "start_pose": None,
              "worker": f"{socket.gethostname()}:{os.getpid()}"}
    files: dict = {}
    try:
        from botlab.hal.backends.sim import episode_world

        from ..mission import MissionError, load_mission
        from ..runner import run_mission
        from .rules import load_event
        from .scoring import score_run
        limit_threads()
        event = load_event(ep.event)
        result["event"] = event.name
        arena_changes, mission_overrides = split_overrides(ep.overrides)
        world = episode_world(ep.world, ep.seed, event.randomize.replace(**arena_changes))
        result["world_name"] = world.name
        result["start_pose"] = [round(v, 5) for v in world.start.as_tuple()]
        if file_sha256(ep.mission) != ep.mission_sha256:
            raise RuntimeError(f"{ep.mission} on this worker differs from the batch's mission (SHA-256 mismatch)")
        try:
            mission = load_mission(ep.mission, overrides=mission_overrides)
        except MissionError as e:
            raise RuntimeError("mission does not validate:\n" + "\n".join(e.problems)) from None
        with tempfile.TemporaryDirectory(prefix=f"botlab-episode-{ep.id}-") as tmp:
            summary = run_mission(mission, tmp, backend="sim", robot_options={"world": world, "seed": ep.seed},
                                  timeout=ep.time_limit_s or event.time_limit_s, view=False)
            places = {name: p.as_tuple() for name, p in world.places.items()}
            scored = score_run(event, summary, places=places, checkpoints=len(world.checkpoints))
            result.update({"status": summary.status, "reason": summary.reason,
                           "sim_time_s": summary.sim_time_s, "ticks": summary.ticks, **scored})
            keep_trace = ep.traces == "all" or (ep.traces == "failed" and not scored["success"])
            files = _collect(Path(tmp), keep_trace)
    except Exception as e:              # a crashed episode is a result, never a crashed batch
        result.update({"status": "ERROR", "reason": f"{type(e).__name__}: {e}".splitlines()[0][:300],
                       "success": False, "failure": f"error: {type(e).__name__}",
                       "failures": [f"{type(e).__name__}: {e}"], "traceback": traceback.format_exc()})
    result["wall_time_s"] = round(time.monotonic() - wall0, 4)
    result["cpu_time_s"] = round(time.process_time() - cpu0, 4)
    result["files"] = files
    return result


def _collect(run: Path, keep_trace: bool) -> dict:
    """The run folder's kept files as bytes; paths inside summary.json made relative to it."""
    out = {}
    for name in KEPT_FILES:
        p = run / name
        if p.exists():
            data = p.read_bytes()
            if name == "summary.json":
                data = data.replace((str(run) + os.sep).encode(), b"")
            out[name] = data
    if keep_trace and (run / "trace.jsonl").exists():
        out["trace.jsonl.gz"] = gzip.compress((run / "trace.jsonl").read_bytes(), mtime=0)
        # What `botlab view` replays beyond the trace: the walls, places and tree, the map as it grew.
        for p in sorted((run / "view").glob("*")) if (run / "view").is_dir() else ():
            out[f"view/{p.name}"] = p.read_bytes()
    return out

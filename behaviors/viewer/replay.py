"""A recorded run, indexed for the viewer's timeline: any tick's world, tree and blackboard.

`RunReplay(run_dir)` reads the run folder that `botlab run` wrote, or a compete episode's
(`episodes/ID/`: the same files, the trace gzipped as `trace.jsonl.gz`, no trajectory.csv):

* `trace.jsonl`: each tick's status changes (every node every 100 ticks), the traced blackboard
  keys when they changed, failure reasons (`why`) and, every few ticks, the replay recorder's
  `view` records (`record.py`): poses, scan, particles, path, goals, crates, feedback, maps;
* `view/world.json` (walls, places, the tree) and `view/map_*.png` (the map as it grew);
* `summary.json` (status, events) and `trajectory.csv` (every tick's true pose, sim).

Each quantity is kept as a sorted list of (tick, value) changes, so `frame(tick)` is a few
bisections, and memory grows with what changed, not with ticks x nodes. A run recorded before
the viewer existed (no `view` records) still replays its statuses, traced keys and poses, with
the final map (`map.map`) shown throughout.
"""

from __future__ import annotations

import bisect
import gzip
import json
import re
from pathlib import Path

import numpy as np

from ..summary import RunSummary
from . import snapshot
from .errors import ViewerError

#: Trail points (true and estimated paths so far) sent per frame, at most.
MAX_TRAIL = 600
_MAP_FILE = re.compile(r"^view/map_\d{7}\.png$")


def _trace_file(folder: Path) -> Path:
    """The trace of a run folder (`trace.jsonl`) or of a compete episode's (`trace.jsonl.gz`)."""
    for name in ("trace.jsonl", "trace.jsonl.gz"):
        if (folder / name).is_file():
            return folder / name
    if (folder / "summary.json").is_file() and folder.parent.name == "episodes":
        raise ViewerError(f"{folder}: this compete episode's trace was not kept (botlab compete keeps the traces "
                          "of failed episodes; --traces all keeps every one)")
    raise ViewerError(f"{folder}: not a run folder (no trace.jsonl; `botlab run` writes one)")


class _Series:
    """Values that change at ticks: `at(tick)` is the last value set at or before `tick`."""

    __slots__ = ("ticks", "values")

    def __init__(self):
        self.ticks: list[int] = []
        self.values: list = []

    def add(self, tick: int, value) -> None:
        self.ticks.append(tick)
        self.values.append(value)

    def at(self, tick: int, default=None):
        i = bisect.bisect_right(self.ticks, tick) - 1
        return self.values[i] if i >= 0 else default

    def tick_at(self, tick: int):
        i = bisect.bisect_right(self.ticks, tick) - 1
        return self.ticks[i] if i >= 0 else None


class RunReplay:
    """A run folder for the viewer (module docstring). Raises ViewerError on a folder that is
    not a run."""

    def __init__(self, run_dir: str | Path):
        self.dir = Path(run_dir)
        if not self.dir.is_dir():
            raise ViewerError(f"{self.dir}: no such folder")
        trace = _trace_file(self.dir)
        data = self._json(self.dir / "summary.json")
        self.summary = RunSummary.from_dict(data if isinstance(data, dict) else {})
        self.world = self._json(self.dir / "view" / "world.json") or {}
        self.ticks: list[int] = []
        self.times: list[float] = []
        self.status: dict[str, _Series] = {}
        self.why: dict[str, _Series] = {}
        self.feedback: dict[str, _Series] = {}
        self.bb: dict[str, _Series] = {}
        self.described: dict[str, _Series] = {}
        self.view: dict[str, _Series] = {}
        self.order: list[str] = []                    # node paths as the trace lists them
        self._read(trace)
        if not self.ticks:
            raise ViewerError(f"{trace}: empty trace (the run did not tick)")
        self.pose_key = self.world.get("pose_key", "/pose")
        self.tree = self.world.get("tree") or _tree_from_postorder(self.order)
        self._truth = self._trajectory()
        self._map_cache: dict[str, bytes] = {}

    @staticmethod
    def _json(path: Path):
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise ViewerError(f"{path}: not valid JSON ({e.msg}, line {e.lineno})") from None

    def _read(self, trace: Path) -> None:
        current: dict[str, str] = {}
        # A compete episode's trace is gzipped (episodes/ID/trace.jsonl.gz); a run's is not.
        with (gzip.open(trace, "rt") if trace.suffix == ".gz" else open(trace)) as f:
            for n, text in enumerate(f, 1):
                if not text.strip():
                    continue
                try:
                    line = json.loads(text)
                    tick, t, statuses = int(line["tick"]), float(line["t"]), line["status"]
                except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
                    raise ViewerError(f"{trace}:{n}: not a trace line ({type(e).__name__}: {e})") from None
                self.ticks.append(tick)
                self.times.append(t)
                if line.get("full") and not self.order:
                    self.order = list(statuses)
                for path, s in statuses.items():
                    if current.get(path) != s:
                        current[path] = s
                        self.status.setdefault(path, _Series()).add(tick, s)
                for path, msg in (line.get("why") or {}).items():
                    self.why.setdefault(path, _Series()).add(tick, msg)
                for key, value in (line.get("bb") or {}).items():
                    self.bb.setdefault(key, _Series()).add(tick, value)
                for name, value in (line.get("view") or {}).items():
                    if name == "fb":
                        for path, msg in value.items():
                            self.feedback.setdefault(path, _Series()).add(tick, msg)
                    elif name == "bbd":
                        for key, text in value.items():
                            self.described.setdefault(key, _Series()).add(tick, text)
                    else:
                        self.view.setdefault(name, _Series()).add(tick, value)

    def _trajectory(self):
        """Every tick's true pose from trajectory.csv (sim), as (t, x, y, theta) columns."""
        path = self.dir / "trajectory.csv"
        if not path.is_file():
            return None
        try:
            arr = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        except ValueError:
            return None
        return arr[:, [0, 4, 5, 6]] if arr.shape[1] >= 7 and len(arr) else None

    # --- what the page asks -----------------------------------------------------------------
    def info(self) -> dict:
        events = [{"t": e.get("t"), "tick": self.tick_of_time(e.get("t", 0.0)), "kind": e.get("kind"),
                   "node": e.get("node")} for e in self.summary.events or [] if isinstance(e, dict)]
        failures = [{"tick": tk, "node": p, "why": msg} for p, s in self.why.items() for tk, msg in zip(s.ticks, s.values)]
        return {"mode": "replay", "run_dir": str(self.dir), "mission": self.summary.mission or self.world.get("mission"),
                "status": self.summary.status, "reason": "" if self.summary.reason is None else self.summary.reason,
                "world": self.world.get("world") or {"edges": [], "bounds": None, "places": {}},
                "tree": self.tree, "pose_key": self.pose_key, "has_truth": bool(self.world.get("has_truth", self._truth is not None)),
                "first_tick": self.ticks[0], "last_tick": self.ticks[-1], "t_end": self.times[-1],
                "events": events, "failures": sorted(failures, key=lambda f: f["tick"]),
                "recorded_view": bool(self.view)}

    def tick_of_time(self, t: float) -> int:
        i = min(bisect.bisect_left(self.times, float(t) - 1e-9), len(self.ticks) - 1)
        return self.ticks[i]

    def clamp(self, tick: int) -> int:
        return min(max(int(tick), self.ticks[0]), self.ticks[-1])

    def time_of(self, tick: int) -> float:
        i = bisect.bisect_right(self.ticks, tick) - 1
        return self.times[max(i, 0)]

    def frame(self, tick: int) -> dict:
        """The run at `tick` (clamped to the run), in the live frame's shape (snapshot.py)."""
        tick = self.clamp(tick)
        t = self.time_of(tick)
        v = {name: s.at(tick) for name, s in self.view.items()}
        est = self.bb[self.pose_key].at(tick) if self.pose_key in self.bb else None
        if est is None:
            est = v.get("est")
        true = v.get("true")
        if self._truth is not None:
            i = min(bisect.bisect_left(self._truth[:, 0], t - 1e-9), len(self._truth) - 1)
            if abs(self._truth[i, 0] - t) < 1e-6:
                true = [round(float(x), 4) for x in self._truth[i, 1:4]]
        scan, scan_pose = v.get("scan"), None
        if scan is not None and "pts" not in scan and self.pose_key in self.bb:
            # Recorded before the scan's world points (robot-frame rays): the page draws them
            # from the estimate at the tick they were recorded, as it did then.
            scan_pose = self.bb[self.pose_key].at(self.view["scan"].tick_at(tick))
        nodes = {}
        for node in self.tree:
            p = node["path"]
            s = self.status[p].at(tick, "-") if p in self.status else "-"
            fb = self.feedback[p].at(tick, "") if p in self.feedback else ""
            if s == "F" and p in self.why:
                why_tick = self.why[p].tick_at(tick)
                if why_tick is not None:
                    fb = fb or self.why[p].at(tick)
            nodes[p] = [s, fb]
        bb = {key: s.at(tick) for key, s in self.described.items() if s.tick_at(tick) is not None}
        bb.update({key: _describe_json(s.at(tick)) for key, s in self.bb.items() if s.tick_at(tick) is not None})
        bb = dict(sorted(bb.items()))
        return {
            "tick": tick, "t": round(t, 3), "true": true, "est": est,
            "cov": v.get("cov"), "particles": v.get("particles") or [], "vel": v.get("vel"),
            "scan": scan, "scan_pose": scan_pose,
            "path": v.get("path") or [], "marks": v.get("marks") or {}, "blacklist": v.get("blacklist") or [],
            "crates": v.get("crates") or [], "true_crates": v.get("true_crates") or [],
            "nodes": nodes, "bb": bb, "map": self._map_at(tick), "trail": self._trail(tick),
            "run": {"status": "RUNNING" if tick < self.ticks[-1] else (self.summary.status or "?"),
                    "paused": False, "estop": False},
        }

    def _map_at(self, tick: int) -> dict | None:
        if "map" in self.view:
            m = self.view["map"].at(tick)
            return None if m is None else {**m, "url": f"/api/map?file={m['file']}"}
        if not self.view and (self.dir / "map.map").is_file():
            meta = self._final_map_meta()
            return None if meta is None else {**meta, "url": "/api/map?file=map.map", "final": True}
        return None

    def _final_map_meta(self):
        crop = self._final_map_crop()
        return None if crop is None else {"file": "map.map", **snapshot.map_meta(crop)}

    def _final_map_crop(self):
        if not hasattr(self, "_final_crop"):
            from botlab.plugins.mapping import OccupancyGrid
            try:
                self._final_crop = snapshot.crop_map(OccupancyGrid.load(self.dir / "map.map"))
            except (OSError, ValueError):
                self._final_crop = None
        return self._final_crop

    def _trail(self, tick: int) -> dict:
        t = self.time_of(tick)
        out: dict = {"true": [], "est": []}
        if self._truth is not None:
            n = bisect.bisect_right(self._truth[:, 0], t + 1e-9)
            step = max(1, int(np.ceil(n / MAX_TRAIL)))
            out["true"] = np.round(self._truth[:n:step, 1:3], 3).tolist()
        elif "true" in self.view:
            s = self.view["true"]
            n = bisect.bisect_right(s.ticks, tick)
            step = max(1, int(np.ceil(n / MAX_TRAIL)))
            out["true"] = [p[:2] for p in s.values[:n:step] if p]
        if self.pose_key in self.bb:
            s = self.bb[self.pose_key]
            n = bisect.bisect_right(s.ticks, tick)
            step = max(1, int(np.ceil(n / MAX_TRAIL)))
            out["est"] = [p[:2] for p in s.values[:n:step] if isinstance(p, list) and len(p) >= 2]
        return out

    def node_changes(self, path: str) -> list[dict]:
        """Every status change of node `path`: [{tick, t, from, to, why}]."""
        if path not in self.status:
            return []
        s = self.status[path]
        out, prev = [], "-"
        for tick, letter in zip(s.ticks, s.values):
            if letter == prev:
                continue
            why = self.why[path].at(tick) if letter == "F" and path in self.why and self.why[path].tick_at(tick) == tick else ""
            out.append({"tick": tick, "t": round(self.time_of(tick), 3), "from": prev, "to": letter, "why": why})
            prev = letter
        return out

    def map_png(self, file: str) -> bytes | None:
        """The picture of a recorded map (`view/map_NNNNNNN.png`, or `map.map`), None if unknown."""
        if file in self._map_cache:
            return self._map_cache[file]
        if file == "map.map":
            crop = self._final_map_crop()
            if crop is None:
                return None
            data = snapshot.map_png(crop["cells"])
        else:
            if not _MAP_FILE.match(file) or not (self.dir / file).is_file():
                return None
            cells = snapshot.read_raw_map_png((self.dir / file).read_bytes())
            if cells is None:               # a damaged recording: no picture, not a crash
                return None
            data = snapshot.map_png(cells)
        if len(self._map_cache) > 64:
            self._map_cache.clear()
        self._map_cache[file] = data
        return data


def _describe_json(value) -> str:
    if isinstance(value, list) and len(value) == 3 and all(isinstance(v, (int, float)) for v in value):
        return f"({value[0]:.3f}, {value[1]:.3f}, {value[2]:.3f})"
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _tree_from_postorder(paths: list[str]) -> list[dict]:
    """The tree from the trace's node list (children before their parent, as the loader builds
    them): for runs without view/world.json."""
    if not paths:
        return []
    known = set(paths)

    def parent_of(path: str):
        head = path
        while "/" in head:
            head = head.rsplit("/", 1)[0]
            if head in known:
                return head
        return None

    children: dict = {p: [] for p in paths}
    roots: list = []
    for p in paths:
        parent = parent_of(p)
        (children[parent] if parent is not None else roots).append(p)
    out: list[dict] = []

    def walk(p, depth, parent):
        out.append({"path": p, "name": p.rsplit("/", 1)[-1], "type": "", "depth": depth, "parent": parent})
        for c in children[p]:
            walk(c, depth + 1, p)

    for r in roots:
        walk(r, 0, None)
    return out

"""The replay recorder: what `botlab view RUN_DIR` needs beyond the statuses, added to the trace.

A run observer (see `behaviors.observers.RunObserver`) that the runner attaches to every run. Every
`POSE_EVERY` ticks it adds a `"view"` object to that tick's trace line, with only what changed:

    true, vel             true pose [x, y, theta], velocity [vx, wz]   every POSE_EVERY ticks
                          (the estimate is the traced pose key, in "bb" every tick)
    scan                  {"pts": [[x, y], ...], "t"} (<= 72 rays, world points drawn from the
                          estimate at each ray's time, as snapshot.scan_world)
                                                                         every DETAIL_EVERY ticks
    cov, particles        the cloud's spread and <= 30 particles         every DETAIL_EVERY ticks
    fb                    {node path: feedback} of the nodes whose feedback changed: those
                          that changed status (on any tick), all every DETAIL_EVERY ticks
    bbd                   {key: short description} of the blackboard keys whose description
                          changed                                        every DETAIL_EVERY ticks
    path, marks, blacklist, crates, true_crates      when they changed
    map                   {file, origin, res, w, h}: the known part of /map as a lossless PNG in
                          view/, at most every MAP_EVERY ticks, when the map changed

and writes `view/world.json` (walls, bounds, places, the tree) once at the start. Keys of the
trace line that `read_trace` knows are untouched; older runs without `"view"` still replay
(statuses, the traced blackboard keys, map.map at the end).

Cost: on a tick it records nothing but a modulo; the tick it records does a few list builds
(the map's PNG every MAP_EVERY ticks, ~1 ms); the trace grows by about a third.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..observers import RunObserver
from . import snapshot

#: Poses every this many ticks (0.2 s at the sim's 50 Hz).
POSE_EVERY = 10
#: Scan, particles and the sim's crates every this many ticks (1 s at 50 Hz).
DETAIL_EVERY = 50
#: The map at most every this many ticks (3 s at 50 Hz).
MAP_EVERY = 150
#: Particles and lidar rays kept per record (particles to 2 decimals, cm and 10 mrad; the scan's
#: world points to mm).
RECORD_PARTICLES = 30
RECORD_RAYS = 72
#: The folder (inside the run folder) of the recorder's files.
VIEW_DIR = "view"
_NOTHING = object()


class ReplayRecorder(RunObserver):
    """Adds the `"view"` records to the trace (module docstring). One per run."""

    def start(self, run) -> None:
        self.run = run
        self.dir = Path(run.out) / VIEW_DIR
        self.dir.mkdir(parents=True, exist_ok=True)
        for old in self.dir.glob("map_*.png"):        # a run folder used again
            old.unlink()
        self.paths = list(run.by_path)
        self.behaviours = list(run.by_path.values())
        self.index = {p: i for i, p in enumerate(self.paths)}
        self.feedback = [""] * len(self.paths)
        self.versions: dict = {}
        self.described: dict = {}
        self.last: dict = {}
        self.map_version = _NOTHING
        self.map_tick = -MAP_EVERY
        info = {"mission": run.mission.name, "pose_key": run.pose_key, "has_truth": run.has_truth,
                "world": snapshot.world_info(run.robot, run.context.places),
                "tree": snapshot.tree_structure(run.root)}
        (self.dir / "world.json").write_text(json.dumps(info, separators=(",", ":")) + "\n")

    def before_tick(self):
        return None

    def after_tick(self, line: dict) -> None:
        tick = line["tick"]
        detail = tick % DETAIL_EVERY == 1
        if tick % POSE_EVERY != 1:
            changed = line["status"]
            if changed and not line.get("full"):          # feedback as a node changes status
                fb = self._feedback([self.index[p] for p in changed])
                if fb:
                    line["view"] = {"fb": fb}
            return
        run, bb = self.run, self.run.blackboard
        view: dict = {}
        if run.has_truth:
            view["true"] = snapshot.pose_of(bb.get("/true_pose"))
        vel = bb.get("/velocity")
        if vel is not None:
            view["vel"] = [round(float(vel.vx), 3), round(float(vel.wz), 3)]
        fb = self._feedback(range(len(self.paths)) if detail else [self.index[p] for p in line["status"]])
        if fb:
            view["fb"] = fb
        self._changed(view, "path", "/path", lambda: snapshot.path_points(bb.get("/path")))
        self._changed(view, "crates", "/crates", lambda: snapshot.tracked_crates(bb.get("/crates"), line["t"]))
        self._unless_same(view, "marks", snapshot.marks(bb))
        self._unless_same(view, "blacklist", snapshot.blacklist(bb))
        if detail:
            scan = snapshot.scan_world(bb.get("/scan"), run.estimates, snapshot.lidar_offset(run.robot), RECORD_RAYS)
            if scan is not None:
                view["scan"] = scan
            cov, sample = snapshot.particle_summary(bb.get("/particles"), RECORD_PARTICLES, digits=2)
            if cov is not None:
                view["cov"], view["particles"] = cov, sample
            if run.has_truth:
                self._unless_same(view, "true_crates", snapshot.true_crates(run.robot))
            described = {k: snapshot.describe(bb.get(k)) for k in bb.keys() if k != "/time"}
            changed = {k: d for k, d in described.items() if self.described.get(k) != d}
            if changed:
                view["bbd"] = changed
                self.described.update(changed)
        grid = bb.get("/map")
        version = getattr(grid, "version", bb.version.get("/map"))
        if grid is not None and tick - self.map_tick >= MAP_EVERY and version != self.map_version:
            crop = snapshot.crop_map(grid)
            if crop is not None:
                name = f"map_{tick:07d}.png"
                (self.dir / name).write_bytes(snapshot.raw_map_png(crop["cells"]))
                view["map"] = {"file": f"{VIEW_DIR}/{name}", **snapshot.map_meta(crop)}
                self.map_version, self.map_tick = version, tick
        line["view"] = view

    def _feedback(self, indices) -> dict:
        """{path: feedback} of the nodes among `indices` whose feedback changed since recorded."""
        fb = {}
        for i in indices:
            msg = (self.behaviours[i].feedback_message or "")[:snapshot.MAX_FEEDBACK]
            if msg != self.feedback[i]:
                fb[self.paths[i]] = msg
                self.feedback[i] = msg
        return fb

    def _changed(self, view: dict, name: str, key: str, make) -> None:
        """Add `make()` as `name` when blackboard `key` was written since the last record."""
        v = self.run.blackboard.version.get(key)
        if v != self.versions.get(key):
            self.versions[key] = v
            self._unless_same(view, name, make())

    def _unless_same(self, view: dict, name: str, value) -> None:
        """Add `value` as `name` unless it equals the last one recorded (or is empty at first)."""
        previous = self.last.get(name, _NOTHING)
        if value != previous and not (previous is _NOTHING and not value):
            view[name] = value
        self.last[name] = value

"""The runner: the one loop that owns time (DESIGN.md, "Runtime model").

Each tick: the robot steps (sim: physics in lock-step; robot: waits for the period), the fresh
sensor messages land on the run's blackboard, the tree ticks once, and the tick's node statuses
go to the trace. The run ends when the root succeeds or fails, at the time limit, or on Ctrl-C
(which stops the robot before anything else).

Output folder:
  summary.json   status, sim/wall time, final estimated and true pose, pose error, per-node time,
                 recorded poses and their errors, collisions (the count, and each one with its
                 time, place, what it hit and the leaf running: `collision_events`), the periods
                 the robot was stuck, overrides, expectation results
  trace.jsonl    one line per tick: time, the nodes whose status changed (S, F, R, - for idle),
                 the blackboard keys that changed; every 100th tick (and the first) lists every
                 node ("full": true), so any tick's statuses can be rebuilt (`read_trace`)
  topdown.png    the world, the true path, the mission's estimate (its pose key) and the last scan
                 drawn from it, the mission's waypoints in visiting order, each collision as a red
                 mark (sim); behaviors/pictures.py
  run.avi        with --video (sim): the same, 10 frames per second of robot time
  trajectory.png the estimate against the truth, and the position error over time (sim)
  view/          what `botlab view` replays beyond the trace (behaviors/viewer/record.py: the
                 walls and tree, the map as it grew); its poses, scan, path, ... ride in the
                 trace lines as "view" every few ticks

  trajectory.csv the estimate against the truth every tick (sim), and the summary's `ate`
  run.lcm        with --record: the sensor messages, as an LCM log

The runner is a loop over ticks; everything it writes but the summary is written by an observer
(`RunObserver`, behaviors/observers.py) it attaches to the run: the trace, the trajectory, the
LCM recording, the terminal view, the pictures and video, the replay recorder; and the web
viewer with `botlab run --view` (pause, step, emergency stop). The summary is a `RunSummary`
(behaviors/summary.py), which writes summary.json.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from botlab import hal
from botlab.hal.safety import SafetyWrapper

from .collisions import describe_stuck, with_leaves
from .errors import BotlabError
from .expect import has_ground_truth, judge, truth_needs
from .mission import Mission, build_tree
from .nodes.base import Blackboard, Leaf, RunContext
from .nodes.motion import MissionSetupError
from .observers import LcmRecording, RunObserver, RunState, TerminalView, TraceFile, TrajectoryLog
from .pictures import RunPictures
from .registry import Registry
from .summary import RunSummary
from .viewer.record import ReplayRecorder

__all__ = ["HALT_WINDOW_S", "RunError", "RunObserver", "RunState", "RunSummary", "TerminalView", "fresh_run_folder",
           "read_trace", "run_mission"]

STATUS_LETTER = {Status.SUCCESS: "S", Status.FAILURE: "F", Status.RUNNING: "R", Status.INVALID: "-"}
#: The trace stores each tick's status changes, and every node's status every this many ticks.
FULL_SNAPSHOT_EVERY = 100


class RunError(BotlabError):
    """A mission that cannot start (bad robot options, unknown place, ...); nothing moved."""


#: After an observer ends a run (emergency stop), the robot steps, the tree no longer ticking,
#: until it is at rest or this much robot time has passed [s].
HALT_WINDOW_S = 2.0


def _jsonable(value):
    """Blackboard values for the trace: poses as [x, y, theta], numbers as they are."""
    if hasattr(value, "x") and hasattr(value, "y") and hasattr(value, "theta"):
        return [round(value.x, 5), round(value.y, 5), round(value.theta, 5)]
    if isinstance(value, (int, float, str, bool)) or value is None:
        return value
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value][:20]
    return type(value).__name__


def _pose_error(est, truth) -> tuple[float, float]:
    return (math.hypot(est[0] - truth[0], est[1] - truth[1]),
            abs(math.remainder(est[2] - truth[2], 2 * math.pi)))


def instantiate_plugins(mission: Mission, ctx: RunContext) -> dict:
    """Build the mission's plugin instances; a factory that takes `rng` gets its own generator."""
    import inspect
    out = {}
    for name, (spec, params) in mission.plugins.items():
        kwargs = {k: v for k, v in params.items()}
        try:
            if "rng" in inspect.signature(spec.factory).parameters:
                kwargs["rng"] = ctx.rng(f"plugins.{name}")
        except (TypeError, ValueError):
            pass
        try:
            out[name] = spec.factory(**kwargs)
        except (TypeError, ValueError) as e:
            raise RunError(f"plugins.{name} ({spec.name}): {e}") from None
    return out


class TickLines:
    """Each tick's trace line: tick, t, the nodes whose status changed (every node's every
    FULL_SNAPSHOT_EVERY ticks, and on the first), why each node that failed did, the traced
    blackboard keys that changed. Keeps the last leaf failure: the root cause of a failed run."""

    def __init__(self, by_path: dict[str, Behaviour], bb: Blackboard, keys: set[str]):
        self.by_path = by_path
        self.behaviours = list(by_path.values())
        self.paths = list(by_path)
        self.bb = bb
        self.keys = sorted(keys)          # a set's order follows the string hash seed: a trace would not repeat
        self.last_statuses: list[str | None] = [None] * len(self.paths)
        self.versions: dict = {}
        #: The last leaf that failed, as {"path", "message", "t"}; None while none has.
        self.last_leaf_failure: dict | None = None

    def line(self, tick: int, t: float) -> dict:
        paths, behaviours, last = self.paths, self.behaviours, self.last_statuses
        statuses: list[str | None] = [STATUS_LETTER[b.status] for b in behaviours]
        line: dict = {"tick": tick, "t": round(t, 4)}
        if tick % FULL_SNAPSHOT_EVERY == 1:
            line["status"] = dict(zip(paths, statuses))
            line["full"] = True
        else:
            line["status"] = {paths[i]: s for i, s in enumerate(statuses) if s != last[i]}
        failed = {paths[i]: behaviours[i].feedback_message for i, s in enumerate(statuses)
                  if s == "F" and last[i] != "F" and behaviours[i].feedback_message}
        if failed:
            line["why"] = failed          # the reason of every failure, as it happens
            for path_, message in failed.items():
                if isinstance(self.by_path.get(path_), Leaf):
                    self.last_leaf_failure = {"path": path_, "message": message, "t": round(t, 4)}
        self.last_statuses = statuses
        bb = self.bb
        changed = {k: _jsonable(bb.get(k)) for k in self.keys if bb.version.get(k) != self.versions.get(k)}
        if changed:
            line["bb"] = changed
            self.versions.update({k: bb.version.get(k) for k in changed})
        return line


def run_mission(mission: Mission, out_dir: str | Path, backend: str | None = None, robot_options: dict | None = None,
                realtime: bool = False, video: bool = False, timeout: float | None = None,
                view: bool | None = None, registry: Registry | None = None, record: bool = False,
                observers: list[RunObserver] | None = None, watchdog: bool | None = None,
                overwrite: bool = False) -> RunSummary:
    """Run `mission`, write the run folder, return the summary (see the module docstring).
    `video`: also run.avi (sim); `view`: the tree on the terminal (None: when stderr is one);
    `record`: the sensor messages into run.lcm; `observers`: RunObservers to attach besides
    the runner's own; `watchdog`: the safety wrapper's stall watchdog (None: the backend's
    default; False only from the command line's --no-watchdog, never from a mission);
    `overwrite`: a previous run in `out_dir` is deleted instead of moved aside (see
    `fresh_run_folder`)."""
    out = Path(out_dir)
    moved = fresh_run_folder(out, overwrite)
    options = dict(mission.robot)
    options.update(robot_options or {})
    backend = backend or options.pop("backend", "sim")
    options.pop("backend", None)
    if backend == "sim" and realtime:
        options["realtime"] = True
    limit = timeout or (mission.expect or {}).get("within", 0) * 1.5 or 600.0
    root, by_path = build_tree(mission, registry)
    leaves = {p: b for p, b in by_path.items() if isinstance(b, Leaf)}
    tree = py_trees.trees.BehaviourTree(root)
    wall0 = time.monotonic()
    pose_key = (mission.expect or {}).get("pose_key", "/pose")
    writes_pose = any(mission_node_writes(mission, registry, "/pose"))
    for key in ("watchdog", "limits"):       # the safety wrapper's: never from a mission's options
        options.pop(key, None)
    if not has_ground_truth(backend) and truth_needs(mission.expect):
        needs = truth_needs(mission.expect)
        raise RunError(f"{mission.path}: cannot run on the {backend} backend (nothing moved): "
                       f"{', '.join(needs)} need{'s' if len(needs) == 1 else ''} ground truth, which the {backend} "
                       "backend does not have; move them under expect.ground_truth (judged in sim only)")
    try:
        robot = hal.connect(backend, watchdog=watchdog, **options)
    except hal.HalError as e:
        raise RunError(str(e)) from None
    with robot, TraceFile(out / "trace.jsonl") as trace:
        bb = Blackboard()
        places = robot.places()
        ctx = RunContext(robot=robot, clock=robot.clock, blackboard=bb, places=places,
                         parameters=mission.parameters, seed=options.get("seed", 0))
        ctx.plugins = instantiate_plugins(mission, ctx)
        try:
            tree.setup(timeout=15.0, context=ctx)
        except MissionSetupError as e:
            raise RunError(str(e)) from None
        has_truth = has_ground_truth(backend)
        run = RunState(mission, out, robot, bb, root, by_path, pose_key, has_truth, ctx)
        trajectory = TrajectoryLog()
        pictures = RunPictures(video=video, trajectory=trajectory)
        # after_tick in this order: who adds to the line before the trace writes it, then the rest.
        watchers = [ReplayRecorder(), pictures, *(observers or ()), trace, trajectory,
                    *([LcmRecording()] if record else []), TerminalView(root, sys.stderr.isatty() if view is None else view)]
        for w in watchers:
            w.start(run)
        keys_to_trace = set(mission.record["keys"]) | set(mission.record["poses"].values()) | {pose_key}
        lines = TickLines(by_path, bb, keys_to_trace)
        status, reason, ticks, collision_leaves = _tick_loop(run, tree, watchers, lines, limit, writes_pose)
        summary = _summary(mission, robot, bb, status, reason, ticks, wall0, pose_key, leaves, ctx, has_truth,
                           collision_leaves)
        # What the run really used: the mission's robot options with the command line's on top
        # (--world, --seed, the mbot ports), and those among the overrides.
        summary.robot = {"backend": robot.backend, **{k: _option_value(v) for k, v in options.items() if k != "backend"}}
        given = {f"robot.{k}": _option_value(v) for k, v in (robot_options or {}).items()}
        if moved is not None:
            summary.previous_run = str(moved)
        summary.overrides = {**mission.overrides, **given}
        if status == "FAILURE" and lines.last_leaf_failure is not None:
            summary.failed_leaf = lines.last_leaf_failure
        if status == "SUCCESS" and summary.stuck:
            # The tree believed its odometry; the robot did not move: that is no success.
            status = summary.status = "STUCK"
            periods = summary.stuck
            summary.reason = reason = ("the tree succeeded, but the robot was " +
                                       describe_stuck(periods[0], summary.sim_time_s) +
                                       (f" (and {len(periods) - 1} more time{'s' if len(periods) > 2 else ''})"
                                        if len(periods) > 1 else ""))
        summary.link = robot.link_report()
        _map_outputs(summary, bb.get("/map"), robot, out)
        for w in watchers:
            w.report(summary)
    summary.expectations = judge(mission.expect, summary, has_truth) if mission.expect else None
    if summary.expectations is not None:
        summary.expectations["passed"] = not summary.expectations["failures"]
    summary.trace = str(out / "trace.jsonl")
    (out / "summary.json").write_text(summary.to_json())
    for w in watchers:
        w.finish(summary)
    if status == "INTERRUPTED":
        raise KeyboardInterrupt
    return summary


def _tick_loop(run: RunState, tree: py_trees.trees.BehaviourTree, watchers: list[RunObserver], lines: TickLines,
               limit: float, writes_pose: bool) -> tuple[str, str, int, list]:
    """Tick until the root succeeds or fails, the time limit, an observer's stop, the robot's
    loss or Ctrl-C; returns (status, reason, ticks, the leaf running at each collision)."""
    robot, bb, root, ctx, has_truth = run.robot, run.blackboard, run.root, run.context, run.has_truth
    estimates = run.estimates
    status, reason, ticks = "RUNNING", "", 0
    stamped = 0
    halting = None                     # (reason, robot time limit) once an observer ended the run
    extras = robot.sim_extras
    collision_leaves: list = []        # the leaf running at each collision (tree path)
    try:
        while True:
            if halting is None:
                why = next((r for r in (w.before_tick() for w in watchers) if r), None)
                if why:
                    robot.stop()
                    halting = (why, robot.clock.now() + HALT_WINDOW_S)
            try:
                robot.step()
            except hal.HalError as e:          # the robot stopped answering (mbot: link lost)
                status, reason = "ERROR", str(e)
                break
            t = robot.clock.now()
            new = extras.collision_events(len(collision_leaves)) if extras is not None else ()
            if new:
                # The step ran on the commands of the last tick: the tip of the tree then was
                # the leaf running (py_trees' tip; in a parallel, its last running child's).
                tip = root.tip()
                collision_leaves += [None if tip is None else getattr(tip, "botlab_path", tip.name)] * len(new)
            _publish(robot, bb, t, has_truth, writes_pose)
            ctx.feed_near_field()
            if halting is None:
                tree.tick()
            ticks += 1
            if has_truth and len(ctx.events) > stamped:
                truth = robot.ground_truth()
                for ev in ctx.events[stamped:]:
                    ev["true_pose"] = [round(truth.x, 5), round(truth.y, 5), round(truth.theta, 5)]
                    if "goal" in ev:
                        ev["true_error_m"] = round(math.hypot(truth.x - ev["goal"][0], truth.y - ev["goal"][1]), 5)
                stamped = len(ctx.events)
            st = root.status
            line = lines.line(ticks, t)
            est = bb.get(run.pose_key)
            utime = getattr(est, "utime", None)
            if utime is not None and (not estimates or utime > estimates[-1].utime):
                estimates.append(est)
            for w in watchers:
                w.after_tick(line)
            if halting is not None:
                v = bb.get("/velocity")
                if t >= halting[1] or (v is not None and abs(v.vx) < 0.005 and abs(v.wz) < 0.01):
                    status, reason = "STOPPED", halting[0]
                    break
                continue
            if st in (Status.SUCCESS, Status.FAILURE):
                status = st.value
                if st == Status.FAILURE:
                    reason = _failure_reason(root, lines.last_leaf_failure)
                break
            if t >= limit:
                status, reason = "TIMEOUT", f"still running after {limit:g} s of robot time"
                break
    except KeyboardInterrupt:
        robot.stop()                       # first: the wheels
        status, reason = "INTERRUPTED", "Ctrl-C"
    finally:
        robot.stop()
        tree.interrupt()
    return status, reason, ticks, collision_leaves


def _map_outputs(summary: RunSummary, grid, robot: SafetyWrapper, out: Path) -> None:
    """map.map and map.png of a map on the blackboard, and (sim) how well it matches the walls."""
    if grid is None or not hasattr(grid, "save") or not hasattr(grid, "cells"):
        return
    import cv2
    import numpy as np
    grid.save(out / "map.map")
    known = np.argwhere(grid.cells != 0)
    image = grid.to_image()
    if len(known):                                # the picture shows the known part, with a margin
        (r0, c0), (r1, c1) = known.min(axis=0) - 20, known.max(axis=0) + 21
        h = grid.cells.shape[0]
        image = image[max(h - r1, 0):h - max(r0, 0), max(c0, 0):c1]
    scale = max(1, int(round(800 / max(image.shape))))
    cv2.imwrite(str(out / "map.png"), cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST))
    summary.map = {"file": str(out / "map.map"), "picture": str(out / "map.png"),
                      "shape": list(grid.cells.shape), "resolution": grid.resolution, "origin": list(grid.origin)}
    if robot.sim_extras is not None:
        from botlab.plugins.evaluation import map_accuracy
        truth = robot.sim_extras.true_occupancy(grid.cells.shape, grid.origin, grid.resolution)
        summary.map_accuracy = map_accuracy(grid.cells, truth, tolerance_cells=1)
        summary.coverage = _coverage(grid, truth, robot.places().get("start"))


def _tallest_stack(crates: list[dict], place) -> dict:
    """The tallest stack of crates (grouped by compete.scoring.stacks_of): ids bottom first,
    height (crates), where its base stands and how far that is from the `stack` place [m] (None
    without one); ties go to the one nearest the place."""
    from .compete.scoring import stacks_of
    by_id = {c["id"]: c for c in crates}
    stacks = []
    for base, ids in stacks_of(crates).items():
        x, y = by_id[base]["pose"][:2]
        d = None if place is None else round(math.hypot(x - place[0], y - place[1]), 4)
        stacks.append({"crates": ids, "height": len(ids), "base": [x, y], "distance_to_place_m": d})
    if not stacks:
        return {"crates": [], "height": 0, "base": None, "distance_to_place_m": None}
    return max(stacks, key=lambda st: (st["height"], -(st["distance_to_place_m"] or 0.0)))


def _coverage(grid, truth, start) -> dict | None:
    """How much of the free space reachable from the start the map knows (sim): truly free cells
    connected to the start cell, and the fraction of them that are known (log-odds != 0)."""
    import cv2
    import numpy as np
    if start is None:
        return None
    h, w = truth.shape
    c = int((start[0] - grid.origin[0]) / grid.resolution)
    r = int((start[1] - grid.origin[1]) / grid.resolution)
    if not (0 <= r < h and 0 <= c < w) or truth[r, c]:
        return None
    free = (~truth).astype(np.uint8)
    mask = np.zeros((h + 2, w + 2), np.uint8)
    cv2.floodFill(free, mask, (c, r), 2, flags=4)
    reachable = free == 2
    if reachable.mean() > 0.5:            # leaked out of an open world: not an enclosed arena
        return None
    known = grid.cells != 0
    n = int(reachable.sum())
    return {"fraction": round(float((known & reachable).sum() / n), 5), "reachable_cells": n}


def read_trace(path: str | Path) -> list[dict]:
    """The trace with each tick's full status map rebuilt from the changes."""
    out, current = [], {}
    with open(path) as f:
        for line in f:
            tick = json.loads(line)
            if tick.get("full"):
                current = dict(tick["status"])
            else:
                current.update(tick["status"])
            out.append({**tick, "status": dict(current)})
    return out


def mission_node_writes(mission: Mission, registry: Registry | None, key: str):
    registry = registry or Registry.default()
    for node in mission.nodes():
        spec = registry.nodes[node.type]
        for role in spec.writes:
            yield node.keys[role] == key


def _publish(robot, bb: Blackboard, t: float, has_truth: bool, writes_pose: bool) -> None:
    bb.set("/time", t)
    for key, reading in (("/odometry", robot.odometry()), ("/velocity", robot.velocity()),
                         ("/encoders", robot.encoders()), ("/imu", robot.imu()), ("/forklift", robot.forklift())):
        if reading is not None:
            bb.set(key, reading)
    scan = robot.scan()
    if scan is not None and bb.get("/scan") is not scan:
        bb.set("/scan", scan)
    frame = robot.camera()
    if frame is not None and bb.get("/camera") is not frame:
        bb.set("/camera", frame)
    if has_truth:
        bb.set("/true_pose", robot.ground_truth())
    if not writes_pose and bb.get("/odometry") is not None:
        # No node estimates the pose: the robot's own odometry is the estimate.
        bb.set("/pose", bb.get("/odometry"))


#: What marks a folder as holding a run (its files are never mixed with a new run's).
RUN_MARKERS = ("summary.json", "trace.jsonl")


def fresh_run_folder(out: Path, overwrite: bool = False) -> Path | None:
    """Make `out` an empty folder for a new run. A previous run there is moved to
    `OUT.previous` (replacing an older one), or deleted with `overwrite`; returns where it went.
    A folder holding anything else than a run is refused (RunError): nothing is lost."""
    import shutil
    if not out.exists():
        out.mkdir(parents=True)
        return None
    if not out.is_dir():
        raise RunError(f"{out}: exists and is not a folder")
    content = list(out.iterdir())
    if not content:
        return None
    if not any((out / m).exists() for m in RUN_MARKERS):
        raise RunError(f"{out}: holds files that are not a botlab run ({', '.join(p.name for p in content[:3])}"
                       f"{', ...' if len(content) > 3 else ''}); give another --out")
    if overwrite:
        shutil.rmtree(out)
        out.mkdir()
        return None
    aside = out.with_name(out.name + ".previous")
    if aside.exists():
        shutil.rmtree(aside)
    out.rename(aside)
    out.mkdir()
    return aside


def _option_value(value):
    """A robot option as the summary shows it: a World by its name, other objects as text."""
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, dict):
        return {k: _option_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_option_value(v) for v in value]
    return getattr(value, "name", None) or str(value)


def _failure_reason(root, leaf_failure: dict | None = None) -> str:
    """Why the run failed: the last leaf that failed, with its message and robot time (the root
    cause: the decorators and composites above only pass it on), then the outer node that
    gave up; without a leaf failure, the deepest node that failed."""
    outer = ""
    for node in root.iterate():
        if node.status == Status.FAILURE and node.feedback_message:
            outer = f"{getattr(node, 'botlab_path', node.name)}: {node.feedback_message}"
    if leaf_failure is None:
        return outer
    text = f"{leaf_failure['path']}: {leaf_failure['message']} (t={leaf_failure['t']:.2f} s)"
    if outer and not outer.startswith(leaf_failure["path"] + ":"):
        text += f"; then {outer}"
    return text


def _summary(mission: Mission, robot: SafetyWrapper, bb: Blackboard, status: str, reason: str, ticks: int,
             wall0: float, pose_key: str, leaves: dict, ctx: RunContext, has_truth: bool,
             collision_leaves=()) -> RunSummary:
    wall = time.monotonic() - wall0
    sim_time = robot.clock.now()
    est = bb.get(pose_key)
    truth = robot.ground_truth() if has_truth else None
    summary = RunSummary(
        mission=mission.name,
        file=str(mission.path),
        status=status,
        reason=reason,
        ticks=ticks,
        sim_time_s=round(sim_time, 4),
        wall_time_s=round(wall, 4),
        real_time_factor=round(sim_time / wall, 2) if wall > 0 else None,
        robot={"backend": robot.backend, **{k: v for k, v in mission.robot.items() if k != "backend"}},
        overrides=mission.overrides,
        parameters=mission.parameters,
        final_pose=None if est is None else [round(est.x, 5), round(est.y, 5), round(est.theta, 5)],
        true_pose=None if truth is None else [round(truth.x, 5), round(truth.y, 5), round(truth.theta, 5)],
        node_time_s={p: round(b.time_spent, 5) for p, b in leaves.items()},
        log=ctx.log,
        events=ctx.events,
    )
    reached = [e for e in ctx.events if e["kind"] == "waypoint_reached"]
    if reached:
        summary.waypoints_reached = len(reached)
        errors = [e["true_error_m"] for e in reached if "true_error_m" in e]
        if errors:
            summary.waypoint_true_error_max_m = max(errors)
    paths = [e for e in ctx.events if e["kind"] == "path_started"]
    if paths:
        summary.path_length_m = round(sum(e["length_m"] for e in paths), 4)
        summary.time_lower_bound_s = round(sum(e["lower_bound_s"] for e in paths), 3)
    if est is not None and truth is not None:
        d, h = _pose_error((est.x, est.y, est.theta), (truth.x, truth.y, truth.theta))
        summary.pose_error_m, summary.heading_error_rad = round(d, 5), round(h, 5)
    for label, key in mission.record["poses"].items():
        p = bb.get(key)
        entry = {"key": key, "final": None if p is None else [round(p.x, 5), round(p.y, 5), round(p.theta, 5)]}
        if p is not None and truth is not None:
            d, h = _pose_error((p.x, p.y, p.theta), (truth.x, truth.y, truth.theta))
            entry["error"], entry["heading_error"] = round(d, 5), round(h, 5)
        summary.poses[label] = entry
    home = ctx.places.get("home")
    if home is not None and truth is not None:
        summary.home_error_m = round(math.hypot(truth.x - home[0], truth.y - home[1]), 5)
    if robot.sim_extras is not None:
        sim = robot.sim_extras.summary()
        summary.world, summary.seed, summary.distance_m = sim["world"], sim["seed"], sim["distance_m"]
        summary.collisions = sim["collisions"]
        summary.collision_events = with_leaves(sim.get("collision_events", []), list(collision_leaves))
        summary.stuck = sim.get("stuck", [])
        if sim["crates"]:
            summary.crates = sim["crates"]
            summary.dockings = sim.get("dockings", 0)
            summary.stack = _tallest_stack(sim["crates"], ctx.places.get("stack"))
            summary.stack["capacity"] = robot.forklift_config.stack_capacity    # the tallest stack this fork can build
    tracked = bb.get("/crates")
    if isinstance(tracked, dict) and tracked:
        summary.tracked_crates = [{"id": int(k), "pose": [round(float(v), 4) for v in c.pose],
                                   "std_m": round(float(np.sqrt(max(c.covariance[0, 0], c.covariance[1, 1]))), 4),
                                   "last_seen_s": round(float(c.last_seen), 3), "sightings": int(c.sightings)}
                                  for k, c in sorted(tracked.items()) if hasattr(c, "pose")]
    for key in mission.record["keys"]:
        if summary.keys is None:
            summary.keys = {}
        summary.keys[key] = _jsonable(bb.get(key))
    return summary

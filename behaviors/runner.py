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

Observers (`RunObserver`) watch a run from inside the loop: the replay recorder and the pictures
on every run, the web viewer with `botlab run --view` (pause, step, emergency stop).
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import py_trees
from py_trees.common import Status

from botlab import hal

from .collisions import describe_stuck, with_leaves
from .expect import has_ground_truth, judge, truth_needs
from .mission import Mission, build_tree
from .nodes.base import Blackboard, Leaf, RunContext
from .nodes.motion import MissionSetupError
from .pictures import RunPictures
from .registry import Registry
from .viewer.record import ReplayRecorder

STATUS_LETTER = {Status.SUCCESS: "S", Status.FAILURE: "F", Status.RUNNING: "R", Status.INVALID: "-"}
#: The trace stores each tick's status changes, and every node's status every this many ticks.
FULL_SNAPSHOT_EVERY = 100


class RunError(Exception):
    """A mission that cannot start (bad robot options, unknown place, ...); nothing moved."""


#: After an observer ends a run (emergency stop), the robot steps, the tree no longer ticking,
#: until it is at rest or this much robot time has passed [s].
HALT_WINDOW_S = 2.0


@dataclass
class RunState:
    """What observers see of a run (read it; change nothing but through the robot's stop)."""

    mission: Mission
    out: Path
    robot: object
    blackboard: Blackboard
    root: object
    by_path: dict
    pose_key: str
    has_truth: bool
    context: RunContext
    #: The estimate (the pose key's Pose2D) of every tick so far whose utime moved on, oldest
    #: first: what pictures draw scans from (hal.messages.scan_to_world).
    estimates: list = field(default_factory=list)


class RunObserver:
    """Watches a run from inside the tick loop (the web viewer, the replay recorder). Every hook
    runs on the runner's thread, and the loop waits for it: keep it cheap, and never wait on
    anything outside (a network peer, a browser).

    * `start(run)`: once, after the tree's setup, before the first tick; `run` is a RunState.
    * `before_tick()`: before each tick, ahead of the robot's step. It may block (a pause). Return
      None to tick, or a reason (str) to end the run: the robot stops at once, steps with the tree
      no longer ticking until at rest (HALT_WINDOW_S at most), and the run ends STOPPED.
    * `after_tick(line)`: after the tree ticked, with the tick's trace line (a dict), before it
      is written: add keys to it, change none.
    * `finish(summary)`: once, after summary.json is written (not when the run raised).
    """

    def start(self, run: RunState) -> None:
        pass

    def before_tick(self) -> str | None:
        return None

    def after_tick(self, line: dict) -> None:
        pass

    def finish(self, summary: dict) -> None:
        pass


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


class TerminalView:
    """The tree with live statuses, redrawn in place on a terminal (stderr) twice a second."""

    def __init__(self, root, enabled: bool):
        self.root = root
        self.enabled = enabled
        self._last = 0.0

    def show(self, t: float, force: bool = False) -> None:
        if not self.enabled or (not force and time.monotonic() - self._last < 0.5):
            return
        self._last = time.monotonic()
        text = py_trees.display.unicode_tree(self.root, show_status=True)
        sys.stderr.write("\x1b[H\x1b[2J" + f"t = {t:7.2f} s\n" + text + "\n")
        sys.stderr.flush()


def run_mission(mission: Mission, out_dir: str | Path, backend: str | None = None, robot_options: dict | None = None,
                realtime: bool = False, video: bool = False, timeout: float | None = None,
                view: bool | None = None, registry: Registry | None = None, record: bool = False,
                observers: list | None = None, watchdog: bool | None = None, overwrite: bool = False) -> dict:
    """Run `mission`, write the run folder, return the summary (see the module docstring).
    `observers`: RunObserver-like objects to attach besides the replay recorder; `watchdog`:
    the safety wrapper's stall watchdog (None: the backend's default; False only from the
    command line's --no-watchdog, never from a mission); `overwrite`: a previous run in
    `out_dir` is deleted instead of moved aside (see `fresh_run_folder`)."""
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
    terminal = TerminalView(root, sys.stderr.isatty() if view is None else view)
    wall0 = time.monotonic()
    status, reason = "RUNNING", ""
    ticks = 0
    pose_key = (mission.expect or {}).get("pose_key", "/pose")
    trajectory: list = []          # t, estimate x y theta, truth x y theta (sim)
    recorder = None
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
    with robot, open(out / "trace.jsonl", "w") as trace:
        bb = Blackboard()
        places = robot.places() if hasattr(robot.inner, "places") else {}
        ctx = RunContext(robot=robot, clock=robot.clock, blackboard=bb, places=places,
                         parameters=mission.parameters, seed=options.get("seed", 0))
        ctx.plugins = instantiate_plugins(mission, ctx)
        try:
            tree.setup(timeout=15.0, context=ctx)
        except MissionSetupError as e:
            raise RunError(str(e)) from None
        has_truth = has_ground_truth(backend)
        if record:
            from botlab.hal.recorder import RunRecorder
            recorder = RunRecorder(out / "run.lcm")
        versions: dict = {}
        stamped = 0
        behaviours = list(by_path.values())
        paths = list(by_path)
        last_statuses = [None] * len(paths)
        last_leaf_failure: dict | None = None     # the root cause when the run fails: path, message, t
        keys_to_trace = set(mission.record["keys"]) | set(mission.record["poses"].values()) | {pose_key}
        pictures = RunPictures(video=video)
        watchers = [ReplayRecorder(), pictures, *(observers or ())]
        run_state = RunState(mission, out, robot, bb, root, by_path, pose_key, has_truth, ctx)
        estimates = run_state.estimates
        for w in watchers:
            w.start(run_state)
        halting = None                     # (reason, robot time limit) once an observer ended the run
        collision_events = getattr(robot, "collision_events", None)     # sim-only extra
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
                new = collision_events(len(collision_leaves)) if collision_events is not None else ()
                if new:
                    # The step ran on the commands of the last tick: the tip of the tree then was
                    # the leaf running (py_trees' tip; in a parallel, its last running child's).
                    tip = root.tip()
                    collision_leaves += [None if tip is None else getattr(tip, "botlab_path", tip.name)] * len(new)
                _publish(robot, bb, t, has_truth, writes_pose)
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
                statuses = [STATUS_LETTER[b.status] for b in behaviours]
                line = {"tick": ticks, "t": round(t, 4)}
                if ticks % FULL_SNAPSHOT_EVERY == 1:
                    line["status"] = dict(zip(paths, statuses))
                    line["full"] = True
                else:
                    line["status"] = {paths[i]: s for i, s in enumerate(statuses) if s != last_statuses[i]}
                failed = {paths[i]: behaviours[i].feedback_message for i, s in enumerate(statuses)
                          if s == "F" and last_statuses[i] != "F" and behaviours[i].feedback_message}
                if failed:
                    line["why"] = failed          # the reason of every failure, as it happens
                    for path_, message in failed.items():
                        if isinstance(by_path.get(path_), Leaf):
                            last_leaf_failure = {"path": path_, "message": message, "t": round(t, 4)}
                last_statuses = statuses
                changed = {k: _jsonable(bb.get(k)) for k in keys_to_trace if bb.version.get(k) != versions.get(k)}
                if changed:
                    line["bb"] = changed
                    versions.update({k: bb.version.get(k) for k in changed})
                est = bb.get(pose_key)
                utime = getattr(est, "utime", None)
                if utime is not None and (not estimates or utime > estimates[-1].utime):
                    estimates.append(est)
                for w in watchers:
                    w.after_tick(line)
                trace.write(json.dumps(line, separators=(",", ":")) + "\n")
                if est is not None and has_truth:
                    gt = bb.get("/true_pose")
                    trajectory.append((t, est.x, est.y, est.theta, gt.x, gt.y, gt.theta))
                if recorder is not None:
                    recorder.record(robot)
                terminal.show(t)
                if halting is not None:
                    v = bb.get("/velocity")
                    if t >= halting[1] or (v is not None and abs(v.vx) < 0.005 and abs(v.wz) < 0.01):
                        status, reason = "STOPPED", halting[0]
                        break
                    continue
                if st in (Status.SUCCESS, Status.FAILURE):
                    status = st.value
                    if st == Status.FAILURE:
                        reason = _failure_reason(root, last_leaf_failure)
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
        terminal.show(robot.clock.now(), force=True)
        if recorder is not None:
            recorder.close()
        summary = _summary(mission, robot, bb, status, reason, ticks, wall0, pose_key, leaves, ctx, has_truth,
                           collision_leaves)
        # What the run really used: the mission's robot options with the command line's on top
        # (--world, --seed, the mbot ports), and those among the overrides.
        summary["robot"] = {"backend": robot.backend,
                            **{k: _option_value(v) for k, v in options.items() if k != "backend"}}
        given = {f"robot.{k}": _option_value(v) for k, v in (robot_options or {}).items()}
        if moved is not None:
            summary["previous_run"] = str(moved)
        summary["overrides"] = {**mission.overrides, **given}
        if status == "FAILURE" and last_leaf_failure is not None:
            summary["failed_leaf"] = last_leaf_failure
        if status == "SUCCESS" and summary.get("stuck"):
            # The tree believed its odometry; the robot did not move: that is no success.
            status = summary["status"] = "STUCK"
            periods = summary["stuck"]
            summary["reason"] = reason = ("the tree succeeded, but the robot was " +
                                          describe_stuck(periods[0], summary.get("sim_time_s")) +
                                          (f" (and {len(periods) - 1} more time{'s' if len(periods) > 2 else ''})"
                                           if len(periods) > 1 else ""))
        if hasattr(robot.inner, "link_report"):
            summary["link"] = robot.link_report()
        if recorder is not None:
            summary["log"] = str(out / "run.lcm")
        _trajectory_outputs(summary, trajectory, out)
        _map_outputs(summary, bb.get("/map"), robot, out)
        summary.update(pictures.write(f"{mission.name}: {status}", trajectory))
    summary["expectations"] = _expectations(mission.expect, summary, has_truth) if mission.expect else None
    if summary["expectations"] is not None:
        summary["expectations"]["passed"] = not summary["expectations"]["failures"]
    summary["trace"] = str(out / "trace.jsonl")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    for w in watchers:
        w.finish(summary)
    if status == "INTERRUPTED":
        raise KeyboardInterrupt
    return summary


def _expectations(expect: dict, summary: dict, has_truth: bool) -> dict:
    """The expect block's failures (behaviors.expect.judge): every expectation is judged on every
    backend, one that cannot be evaluated fails with the reason; without ground truth (a real
    robot) the block's `ground_truth:` part is listed under `not_judged`."""
    return judge(expect, summary, has_truth)


def _trajectory_outputs(summary: dict, trajectory: list, out: Path) -> None:
    """trajectory.csv, and the absolute trajectory error of the estimate (report Table V)."""
    if not trajectory:
        return
    import numpy as np
    from botlab.plugins.evaluation import absolute_trajectory_error
    arr = np.array(trajectory)
    np.savetxt(out / "trajectory.csv", arr, delimiter=",", fmt="%.6f",
               header="t_s,est_x_m,est_y_m,est_theta_rad,true_x_m,true_y_m,true_theta_rad", comments="")
    err = absolute_trajectory_error(arr[:, 0:4], arr[:, [0, 4, 5, 6]], max_dt=1e-6)
    summary["ate"] = err.as_dict()
    summary["trajectory_csv"] = str(out / "trajectory.csv")


def _map_outputs(summary: dict, grid, robot, out: Path) -> None:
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
    summary["map"] = {"file": str(out / "map.map"), "picture": str(out / "map.png"),
                      "shape": list(grid.cells.shape), "resolution": grid.resolution, "origin": list(grid.origin)}
    if hasattr(robot.inner, "true_occupancy"):
        from botlab.plugins.evaluation import map_accuracy
        truth = robot.true_occupancy(grid.cells.shape, grid.origin, grid.resolution)
        summary["map_accuracy"] = map_accuracy(grid.cells, truth, tolerance_cells=1)
        summary["coverage"] = _coverage(grid, truth, robot.places().get("start"))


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


def _summary(mission, robot, bb, status, reason, ticks, wall0, pose_key, leaves, ctx, has_truth,
             collision_leaves=()) -> dict:
    wall = time.monotonic() - wall0
    sim_time = robot.clock.now()
    est = bb.get(pose_key)
    truth = robot.ground_truth() if has_truth else None
    summary = {
        "mission": mission.name,
        "file": str(mission.path),
        "status": status,
        "reason": reason,
        "ticks": ticks,
        "sim_time_s": round(sim_time, 4),
        "wall_time_s": round(wall, 4),
        "real_time_factor": round(sim_time / wall, 2) if wall > 0 else None,
        "robot": {"backend": robot.backend, **{k: v for k, v in mission.robot.items() if k != "backend"}},
        "overrides": mission.overrides,
        "parameters": mission.parameters,
        "final_pose": None if est is None else [round(est.x, 5), round(est.y, 5), round(est.theta, 5)],
        "true_pose": None if truth is None else [round(truth.x, 5), round(truth.y, 5), round(truth.theta, 5)],
        "pose_error_m": None,
        "heading_error_rad": None,
        "poses": {},
        "node_time_s": {p: round(b.time_spent, 5) for p, b in leaves.items()},
        "log": ctx.log,
        "events": ctx.events,
    }
    reached = [e for e in ctx.events if e["kind"] == "waypoint_reached"]
    if reached:
        summary["waypoints_reached"] = len(reached)
        errors = [e["true_error_m"] for e in reached if "true_error_m" in e]
        if errors:
            summary["waypoint_true_error_max_m"] = max(errors)
    paths = [e for e in ctx.events if e["kind"] == "path_started"]
    if paths:
        summary["path_length_m"] = round(sum(e["length_m"] for e in paths), 4)
        summary["time_lower_bound_s"] = round(sum(e["lower_bound_s"] for e in paths), 3)
    if est is not None and truth is not None:
        d, h = _pose_error((est.x, est.y, est.theta), (truth.x, truth.y, truth.theta))
        summary["pose_error_m"], summary["heading_error_rad"] = round(d, 5), round(h, 5)
    for label, key in mission.record["poses"].items():
        p = bb.get(key)
        entry = {"key": key, "final": None if p is None else [round(p.x, 5), round(p.y, 5), round(p.theta, 5)]}
        if p is not None and truth is not None:
            d, h = _pose_error((p.x, p.y, p.theta), (truth.x, truth.y, truth.theta))
            entry["error"], entry["heading_error"] = round(d, 5), round(h, 5)
        summary["poses"][label] = entry
    home = ctx.places.get("home")
    if home is not None and truth is not None:
        summary["home_error_m"] = round(math.hypot(truth.x - home[0], truth.y - home[1]), 5)
    if hasattr(robot.inner, "summary"):
        sim = robot.summary()
        summary.update({"world": sim["world"], "seed": sim["seed"], "distance_m": sim["distance_m"],
                        "collisions": sim["collisions"],
                        "collision_events": with_leaves(sim.get("collision_events", []), list(collision_leaves)),
                        "stuck": sim.get("stuck", [])})
        if sim["crates"]:
            summary["crates"] = sim["crates"]
            summary["dockings"] = sim.get("dockings", 0)
            summary["stack"] = _tallest_stack(sim["crates"], ctx.places.get("stack"))
            cfg = getattr(robot, "forklift_config", None)
            if cfg is not None:
                summary["stack"]["capacity"] = cfg.stack_capacity    # the tallest stack this fork can build
    tracked = bb.get("/crates")
    if isinstance(tracked, dict) and tracked:
        summary["tracked_crates"] = [{"id": int(k), "pose": [round(float(v), 4) for v in c.pose],
                                      "std_m": round(float(np.sqrt(max(c.covariance[0, 0], c.covariance[1, 1]))), 4),
                                      "last_seen_s": round(float(c.last_seen), 3), "sightings": int(c.sightings)}
                                     for k, c in sorted(tracked.items()) if hasattr(c, "pose")]
    for key in mission.record["keys"]:
        summary.setdefault("keys", {})[key] = _jsonable(bb.get(key))
    return summary

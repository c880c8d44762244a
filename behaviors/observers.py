"""Run observers: what watches a run from inside the runner's tick loop, and the runner's own.

The runner (behaviors/runner.py) is a loop over ticks that knows none of its outputs but the
summary: each of them is an observer (`RunObserver`) it attaches to the run:

* `TraceFile`: trace.jsonl, one line per tick (the runner's module docstring);
* `TrajectoryLog`: the estimate against the truth every tick (sim): trajectory.csv and the
  summary's `ate`;
* `LcmRecording`: with `record`, every tick's sensor messages into run.lcm (the summary's `log`);
* `TerminalView`: the tree with live statuses, redrawn on a terminal;
* and from elsewhere: the pictures and video (`behaviors.pictures.RunPictures`), the replay
  recorder (`behaviors.viewer.record.ReplayRecorder`), the web viewer
  (`behaviors.viewer.live.LiveViewer`), a test's own.

A hook runs on the runner's thread, and the loop waits for it: keep it cheap, and never wait on
anything outside (a network peer, a browser). Observers see the run through a `RunState` and
change nothing in it but through the robot's stop.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import py_trees
from py_trees.behaviour import Behaviour

from botlab.hal.messages import Pose2D
from botlab.hal.safety import SafetyWrapper

from .mission import Mission
from .nodes.base import Blackboard, RunContext
from .summary import RunSummary


@dataclass
class RunState:
    """What observers see of a run (read it; change nothing but through the robot's stop)."""

    mission: Mission
    out: Path
    robot: SafetyWrapper
    blackboard: Blackboard
    root: Behaviour
    by_path: dict[str, Behaviour]
    pose_key: str
    has_truth: bool
    context: RunContext
    #: The estimate (the pose key's Pose2D) of every tick so far whose utime moved on, oldest
    #: first: what pictures draw scans from (hal.messages.scan_to_world).
    estimates: list[Pose2D] = field(default_factory=list)


class RunObserver:
    """Watches a run from inside the tick loop. Subclass it and override the hooks you need;
    each runs on the runner's thread, in the order the observers were attached.

    * `start(run)`: once, after the tree's setup, before the first tick; `run` is a RunState.
    * `before_tick()`: before each tick, ahead of the robot's step. It may block (a pause). Return
      None to tick, or a reason (str) to end the run: the robot stops at once, steps with the tree
      no longer ticking until at rest (runner.HALT_WINDOW_S at most), and the run ends STOPPED.
    * `after_tick(line)`: after the tree ticked, with the tick's trace line (a dict: tick, t,
      status changes, ...), before it is written: add keys to it, change none.
    * `report(summary)`: once, when the run has ended (its status final, the robot still
      connected), before summary.json is written: write this observer's files and set the
      summary's fields it owns (a RunSummary). Nothing else of the summary changes here.
    * `finish(summary)`: once, after summary.json is written (not when the run raised).
    """

    def start(self, run: RunState) -> None:
        pass

    def before_tick(self) -> str | None:
        return None

    def after_tick(self, line: dict) -> None:
        pass

    def report(self, summary: RunSummary) -> None:
        pass

    def finish(self, summary: RunSummary) -> None:
        pass


class TraceFile(RunObserver):
    """trace.jsonl: each tick's line as the observers before it left it. Attach it after every
    observer that adds to the line. Opened when made (a run that fails at setup leaves it empty);
    a context manager that closes it however the run ended."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.file: IO[str] | None = open(self.path, "w")

    def __enter__(self) -> "TraceFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def after_tick(self, line: dict) -> None:
        self.file.write(json.dumps(line, separators=(",", ":")) + "\n")

    def close(self) -> None:
        """Close the file (twice is harmless)."""
        if self.file is not None:
            self.file.close()
            self.file = None

    def report(self, summary: RunSummary) -> None:
        self.close()


class TrajectoryLog(RunObserver):
    """The estimate (the pose key) against the truth every tick that has both (sim): rows of
    t [s], estimate x y [m] theta [rad], truth x y theta; at the end trajectory.csv and the
    summary's absolute trajectory error (report Table V)."""

    def __init__(self):
        self.rows: list[tuple[float, ...]] = []

    def start(self, run: RunState) -> None:
        self.run = run

    def after_tick(self, line: dict) -> None:
        run = self.run
        est = run.blackboard.get(run.pose_key)
        if est is not None and run.has_truth:
            gt = run.blackboard.get("/true_pose")
            self.rows.append((run.blackboard.get("/time"), est.x, est.y, est.theta, gt.x, gt.y, gt.theta))

    def report(self, summary: RunSummary) -> None:
        if not self.rows:
            return
        import numpy as np
        from botlab.plugins.evaluation import absolute_trajectory_error
        out = Path(self.run.out)
        arr = np.array(self.rows)
        np.savetxt(out / "trajectory.csv", arr, delimiter=",", fmt="%.6f",
                   header="t_s,est_x_m,est_y_m,est_theta_rad,true_x_m,true_y_m,true_theta_rad", comments="")
        err = absolute_trajectory_error(arr[:, 0:4], arr[:, [0, 4, 5, 6]], max_dt=1e-6)
        summary.ate = err.as_dict()
        summary.trajectory_csv = str(out / "trajectory.csv")


class LcmRecording(RunObserver):
    """`record`: every tick's sensor messages into run.lcm (hal.recorder.RunRecorder); the
    summary's `log` is then the file's path."""

    def start(self, run: RunState) -> None:
        from botlab.hal.recorder import RunRecorder
        self.run = run
        self.path = Path(run.out) / "run.lcm"
        self.recorder = RunRecorder(self.path)

    def after_tick(self, line: dict) -> None:
        self.recorder.record(self.run.robot)

    def report(self, summary: RunSummary) -> None:
        self.recorder.close()
        summary.log = str(self.path)


class TerminalView(RunObserver):
    """The tree with live statuses, redrawn in place on a terminal (stderr) twice a second."""

    def __init__(self, root: Behaviour, enabled: bool):
        self.root = root
        self.enabled = enabled
        self._last = 0.0

    def start(self, run: RunState) -> None:
        self.clock = run.robot.clock

    def after_tick(self, line: dict) -> None:
        self.show(line["t"])

    def report(self, summary: RunSummary) -> None:
        self.show(self.clock.now(), force=True)

    def show(self, t: float, force: bool = False) -> None:
        if not self.enabled or (not force and time.monotonic() - self._last < 0.5):
            return
        self._last = time.monotonic()
        text = py_trees.display.unicode_tree(self.root, show_status=True)
        sys.stderr.write("\x1b[H\x1b[2J" + f"t = {t:7.2f} s\n" + text + "\n")
        sys.stderr.flush()

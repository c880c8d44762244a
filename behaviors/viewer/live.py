"""The live viewer: a run observer that feeds the web server and obeys the page's buttons.

`LiveViewer` is what `botlab run --view` attaches to the runner (`run_mission(...,
observers=[viewer])`). On the runner's thread it

* `before_tick()`: holds the loop while paused (one tick per `step`), and ends the run on an
  emergency stop;
* `after_tick()`: when a page is connected, takes a snapshot at most `rate_hz` times a second of
  wall time (the map at most `map_hz`, the camera at most `camera_hz`) and hands it to the server,
  which encodes and sends it on its own thread. With no page connected it costs a comparison.

Buttons (`RunControl`, called from the server's thread):

* pause: the tick loop waits before the next tick. A lock-stepped simulator cannot move
  meanwhile, so a paused sim run goes on exactly as if it had not paused; a robot that moves in
  wall time (the real MBot) gets `robot.stop()` as the pause begins, and its driving node
  commands again on the first tick after resume.
* step: one tick, then paused again. resume: run on.
* emergency stop: `robot.stop()` at once, from the server's thread (it does not wait for the
  tick loop); then the runner stops ticking the tree, keeps stepping the robot until it is at
  rest (at most `runner.HALT_WINDOW_S` of robot time) and ends the run with status STOPPED.
"""

from __future__ import annotations

import threading
import time

from ..observers import RunObserver
from . import snapshot
from .server import ViewerServer

ESTOP_REASON = "emergency stop (viewer)"


class RunControl:
    """Pause / step / resume / emergency stop, shared by the page (server thread) and the tick
    loop (runner thread)."""

    def __init__(self, paused: bool = False):
        self._cond = threading.Condition()
        self.paused = bool(paused)
        self._steps = 0
        self.estopped = False
        self.robot = None

    def state(self) -> dict:
        return {"paused": self.paused, "estop": self.estopped}

    def pause(self) -> None:
        with self._cond:
            self.paused, self._steps = True, 0
            self._cond.notify_all()

    def resume(self) -> None:
        with self._cond:
            self.paused, self._steps = False, 0
            self._cond.notify_all()

    def step(self) -> None:
        with self._cond:
            self.paused = True
            self._steps += 1
            self._cond.notify_all()

    def estop(self) -> None:
        robot = self.robot
        if robot is not None:
            try:
                robot.stop()                  # the wheels first, whatever the tick loop is doing
            except Exception:                 # noqa: BLE001 - closed already: nothing is moving
                pass
        with self._cond:
            self.estopped = True
            self._cond.notify_all()

    def wait_turn(self, on_pause=None) -> str | None:
        """The tick loop's gate: None to tick, or the reason to end the run."""
        with self._cond:
            if self.estopped:
                return ESTOP_REASON
            if not self.paused:
                return None
            if self._steps > 0:
                self._steps -= 1
                return None
        if on_pause is not None:
            on_pause()
        with self._cond:
            while self.paused and self._steps == 0 and not self.estopped:
                self._cond.wait(0.25)
            if self.estopped:
                return ESTOP_REASON
            if self.paused and self._steps > 0:
                self._steps -= 1
            return None


class LiveSource:
    """What the server serves for a live run: its static info and its control."""

    def __init__(self, info: dict, control: RunControl):
        self._info = info
        self.control = control

    def info(self) -> dict:
        return {**self._info, **self.control.state()}


class LiveViewer(RunObserver):
    """The web viewer of a live run (module docstring): a web server plus a run observer.

        with LiveViewer(port=0) as viewer:        # binds now (ViewerError if it cannot)
            print(viewer.url)
            run_mission(mission, out, observers=[viewer])
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, paused: bool = False,
                 rate_hz: float = 15.0, map_hz: float = 2.0, camera_hz: float = 5.0):
        self.control = RunControl(paused=paused)
        self.server = ViewerServer(host, port)
        self.server.start(LiveSource({"mode": "live", "mission": None, "tree": [], "world": {}}, self.control))
        self.period, self.map_period, self.camera_period = 1.0 / rate_hz, 1.0 / map_hz, 1.0 / camera_hz
        self.run = None
        self.summary = None

    @property
    def url(self) -> str:
        return self.server.url

    def close(self) -> None:
        self.server.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # --- the run observer ------------------------------------------------------------------
    def start(self, run) -> None:
        self.run = run
        self.control.robot = run.robot
        self.paths = list(run.by_path)
        self.behaviours = list(run.by_path.values())
        self.tick, self.t = 0, 0.0
        self._next = self._next_map = self._next_camera = 0.0
        self._map_version = self._camera_frame = None
        self._realtime = bool(getattr(run.robot.info, "realtime", False))
        info = {"mode": "live", "mission": run.mission.name, "pose_key": run.pose_key, "has_truth": run.has_truth,
                "world": snapshot.world_info(run.robot, run.context.places), "tree": snapshot.tree_structure(run.root)}
        self.server.set_source(LiveSource(info, self.control))      # pages already open get the tree
        self._send(status="RUNNING", force=True)

    def before_tick(self) -> str | None:
        return self.control.wait_turn(on_pause=self._on_pause)

    def _on_pause(self) -> None:
        if self._realtime:
            self.run.robot.stop()
        self._send(status="RUNNING", force=True)

    def after_tick(self, line: dict) -> None:
        self.tick, self.t = line["tick"], line["t"]
        if self.server.watchers == 0 and not self.control.paused:
            return
        self._send(status="RUNNING", force=self.control.paused)

    def finish(self, summary) -> None:
        self.summary = summary
        self._send(status=summary.status or "?", reason=summary.reason or "", force=True, ended=True)

    def _send(self, status: str, force: bool = False, reason: str = "", ended: bool = False) -> None:
        now = time.monotonic()
        if not force and now < self._next:
            return
        self._next = now + self.period
        run = self.run
        frame = snapshot.frame(run, self.tick, self.t, self.behaviours, self.paths)
        frame["run"] = {"status": status, "reason": reason, "ended": ended, **self.control.state()}
        crop = camera = None
        grid = run.blackboard.get("/map")
        version = getattr(grid, "version", run.blackboard.version.get("/map"))
        if grid is not None and version != self._map_version and (force or now >= self._next_map):
            crop = snapshot.crop_map(grid)
            self._map_version, self._next_map = version, now + self.map_period
        cam = run.blackboard.get("/camera")
        if cam is not None and cam is not self._camera_frame and (force or now >= self._next_camera):
            camera = snapshot.camera_thumbnail(cam)
            self._camera_frame, self._next_camera = cam, now + self.camera_period
        self.server.publish(frame, crop, camera)

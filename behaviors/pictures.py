"""The pictures of a run: topdown.png, run.avi (`--video`) and trajectory.png, all of the
mission's own estimate (its pose key, the one the summary judges), never the firmware's.

`RunPictures` is a run observer (behaviors.observers.RunObserver) that the runner attaches to
every run. It draws, through the simulator's extras (`robot.sim_extras`: `render_topdown`,
`start_video` / `video_frame`; a robot without them gets trajectory.png only):

* the estimate's path, labelled with its key (`estimate (/pose)`);
* the last scan drawn from that estimate, each ray from the estimate at its own time
  (`hal.messages.scan_to_world`, the transform the web viewer uses too), so a scan off the
  walls means a bad estimate, as on the viewer's page;
* the mission's own waypoints in visiting order (`mission_waypoints`: the goals the driving
  nodes started towards, as they recorded them in `path_started` events), a spot visited again
  labelled once ("1,5");
* beside them, what the backend knows: the true path, the robot, crates, collisions.

trajectory.png (`behaviors.plots.trajectory_plot`, matplotlib) shows the estimate against the
truth (sim) with the position error over time.

Cost: a list append per tick; with `--video`, one picture per frame (10 per second of robot time).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from botlab.hal.messages import scan_to_world

from .observers import RunObserver

#: Node types whose `path_started` waypoints are not places to visit (a turn's is where it stands).
NOT_WAYPOINTS = {"turn"}


def mission_waypoints(events: list[dict], by_path: dict | None = None) -> list[tuple[float, float]]:
    """The waypoints the mission's driving nodes set out for, (x, y) [m] in visiting order: the
    `waypoints` of each `path_started` event (drive_to, follow_path, drive_square record them as
    they start), but a turn's (its goal is a heading where the robot stands)."""
    out: list[tuple[float, float]] = []
    for event in events:
        if event.get("kind") != "path_started" or not event.get("waypoints"):
            continue
        node = (by_path or {}).get(event.get("node"))
        if getattr(node, "botlab_type", None) in NOT_WAYPOINTS:
            continue
        out += [(float(p[0]), float(p[1])) for p in event["waypoints"]]
    return out


class RunPictures(RunObserver):
    """The run's pictures (module docstring). `video`: also write run.avi at `fps` frames per
    second of robot time (when the backend can)."""

    def __init__(self, video: bool = False, fps: float = 10.0, trajectory=None):
        self.video = bool(video)
        self.fps = float(fps)
        self.trajectory = trajectory            # a TrajectoryLog (behaviors.observers): trajectory.png
        self.run = None
        self._xy = np.zeros((1024, 2))
        self._n = 0
        self._seen = 0

    # --- the run observer ------------------------------------------------------------------
    def start(self, run) -> None:
        self.run = run
        self.extras = run.robot.sim_extras          # the backend's pictures and video (sim)
        self.video = self.video and self.extras is not None
        if self.video:
            self.extras.start_video(Path(run.out) / "run.avi", fps=self.fps)

    def before_tick(self):
        return None

    def after_tick(self, line: dict) -> None:
        estimates = self.run.estimates
        for pose in estimates[self._seen:]:
            if self._n == len(self._xy):
                self._xy = np.concatenate([self._xy, np.zeros_like(self._xy)])
            self._xy[self._n] = (pose.x, pose.y)
            self._n += 1
        self._seen = len(estimates)
        if self.video:
            self.extras.video_frame(self.layers)

    def report(self, summary) -> None:
        """topdown.png, run.avi and trajectory.png (`write`), titled with the run's end; the
        summary's `picture`, `video`, `trajectory_picture`."""
        rows = self.trajectory.rows if self.trajectory is not None else None
        for key, path in self.write(f"{summary.mission}: {summary.status}", rows).items():
            setattr(summary, key, path)

    # --- what is drawn ---------------------------------------------------------------------
    def layers(self) -> dict:
        """The mission's layers of a picture now: its estimate's path, the last scan drawn from
        the estimate, its waypoints (the backend adds the truth, the robot, crates, collisions)."""
        run = self.run
        out = {"estimated": self._xy[:self._n].copy(), "estimate_label": f"estimate ({run.pose_key})",
               "waypoints": mission_waypoints(run.context.events, run.by_path)}
        scan = run.blackboard.get("/scan")
        if scan is not None and run.estimates:
            out["scan_points"] = scan_to_world(scan, run.estimates, run.robot.info.lidar_offset)
            out["scan_label"] = "scan (from estimate)"
        return out

    def write(self, title: str, trajectory=None) -> dict:
        """After the run: topdown.png (when the backend draws one), the video closed, and
        trajectory.png of `trajectory` (rows t, estimate x y theta, truth x y theta, as the
        runner's trajectory.csv) when there is one. Returns the summary's keys of what was written:
        picture, video, trajectory_picture."""
        run, out = self.run, Path(self.run.out)
        written = {}
        if self.extras is not None:
            written["picture"] = str(self.extras.render_topdown(out / "topdown.png", title=title, **self.layers()))
        if self.video:
            self.extras.stop_video()
            written["video"] = str(out / "run.avi")
        if trajectory is not None and len(trajectory) >= 2:
            from .plots import trajectory_plot
            arr = np.asarray(trajectory, dtype=np.float64)
            errors = np.hypot(arr[:, 1] - arr[:, 4], arr[:, 2] - arr[:, 5])
            written["trajectory_picture"] = str(trajectory_plot(
                out / "trajectory.png", arr[:, 1:3], arr[:, 4:6], errors=errors, times=arr[:, 0],
                title=title, estimate_label=f"estimate ({run.pose_key})", reference_label="true"))
        return written


"""SLAM as behaviour services: `slam` (a mission plugin in any mode), `localize` (a fixed map)
and `map` (poses given). Each runs for ever beside the task: every tick it notes the odometry,
processes each new lidar revolution, and publishes the map-frame pose (role `pose`, default
/pose), the map (role `map`, /map) and the particles (role `particles`, /particles)."""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from botlab.plugins.mapping import OccupancyGrid
from botlab.plugins.slam import Slam, SlamParams, forget_box, scan_end, without_box

from ..specs import REQUIRED, Param, node
from .base import Leaf
from .params import CRATE_SIZE, SLAM_IN, SLAM_OUT, SLAM_PARAMS, mapper_params


#: The crate on the fork (written by lift_crate, cleared by place_on): its returns are left out.
CARRIED = {"carried": "/carried"}


class _SlamService(Leaf):
    mode = "full"

    def make(self) -> Slam:
        raise NotImplementedError

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.slam = self.make()
        self._started = False
        self._last_scan = None
        self._pending: tuple | None = None       # (scan, robot time it arrived) waiting for odometry to cover it
        self._forgotten = None                   # id of the carried crate whose old cells were cleared

    def update(self) -> Status:
        odom = self.read("odometry")
        if odom is None:
            return Status.RUNNING
        slam = self.slam
        if not self._started:
            start = self.ctx.places.get("start", (odom.x, odom.y, odom.theta))
            # The map frame is the world frame when the backend knows the start (sim); on a
            # robot it is the odometry frame at the first tick (the course's SLAM origin).
            slam.start(start, odom)
            self._started = True
            self._offset = start
        slam.add_odometry(odom)
        scan = self.read("scan")
        if scan is not None and scan is not self._last_scan and self._pending is None:
            self._last_scan = scan
            self._pending = (scan, self.ctx.now())
        if self._pending is not None and self._ready(odom):
            scan, self._pending = self._pending[0], None
            given = self.read("given_pose") if "given_pose" in self.keys else None
            end = slam.update(self._without_carried(scan), given_pose=given)
            self._forget_lifted(end)
            self.write("map", slam.grid)
            if slam.particles is not None:
                self.write("particles", slam.particles)
        pose = slam.pose_at(odom) if slam.mode != "mapping" else self.read("given_pose")
        if pose is not None and "pose" in self.keys:
            self.write("pose", pose)
            self.feedback_message = f"{slam.mode}: ({pose.x:.3f}, {pose.y:.3f}, {pose.theta:.3f}), {slam.scans} scans"
        return Status.RUNNING


    def _without_carried(self, scan):
        """The scan without the returns off the crate on the tines (role `carried`): they move
        with the robot, and would pull the scan match and be mapped along the way it is carried."""
        carried = self.read("carried") if "carried" in self.keys else None
        if not carried or self.robot is None:
            return scan
        return without_box(scan, tuple(carried["offset"]), 0.5 * carried.get("size", CRATE_SIZE),
                           tuple(getattr(self.robot.info, "lidar_offset", (0.0, 0.0))))

    def _forget_lifted(self, pose) -> None:
        """Once per carry, at the first scan after the lift: the map's occupied cells where the
        carried crate stands are that crate as mapped before it was lifted; with its returns left
        out, no ray clears them, so they are set to unknown (plugins.slam `forget_box`)."""
        carried = self.read("carried") if "carried" in self.keys else None
        if not carried:
            self._forgotten = None
            return
        if self.slam.mapper is None or carried.get("id") == self._forgotten:
            return
        self._forgotten = carried.get("id")
        forget_box(self.slam.grid, (pose.x, pose.y, pose.theta), tuple(carried["offset"]),
                   0.5 * carried.get("size", CRATE_SIZE))

    def _ready(self, odom) -> bool:
        """Whether to process the pending scan now: once the odometry covers its time (its
        utime), so the scan's end pose is interpolated, not the last odometry held on: on a
        robot the scan is often newer than the latest telemetry (25 Hz), and holding a moving
        robot's pose for those 0-40 ms puts it v x 40 ms behind (2.7 cm at 0.68 m/s, 0.13 rad
        in a turn at pi rad/s) as the scan is matched. It waits at most SCAN_WAIT_S of robot
        time, and not at all when the odometry is further behind than that (a log whose
        channels keep other clocks) or in mapping mode (the given pose is the tick's)."""
        scan, since = self._pending  # type: ignore[misc]  # called only when a scan is pending
        lag = (scan_end(scan) - odom.utime) * 1e-6
        if lag <= 0.0 or lag > SCAN_WAIT_S or self.slam.mode == "mapping":
            return True
        return self.ctx.now() - since >= SCAN_WAIT_S


#: The longest a scan waits for the odometry to reach its time [s] (the MBot firmware publishes
#: odometry at 25 Hz: 40 ms between messages, plus the link's latency).
SCAN_WAIT_S = 0.1


@node("slam", reads={**SLAM_IN, "given_pose": "/true_pose"}, writes=SLAM_OUT, optional_reads=CARRIED,
      plugin_kind="slam",
      doc="Service: SLAM with a mission plugin (full, localization or mapping mode); publishes the "
          "pose, the map and the particles. RUNNING for ever.")
class SlamNode(_SlamService):
    """Service: the mission's `slam` plugin (mode full, localization or mapping)."""

    def make(self) -> Slam:
        return self.ctx.plugins[self.params["plugin"]]


@node("localize", params=(
    Param("map", "path", REQUIRED, "", "the .map file to localize in"), *SLAM_PARAMS,
    Param("global_start", "bool", SlamParams.global_start, "", "unknown start: particles over all free space")),
    reads=SLAM_IN, writes=SLAM_OUT, optional_reads=CARRIED,
    doc="Service: Monte Carlo localization on a fixed map; publishes the pose. RUNNING for ever.")
class Localize(_SlamService):
    """Service: MCL on a fixed map (`map`: a .map file), publishing the pose."""

    def make(self) -> Slam:
        grid = OccupancyGrid.load(self.params["map"])
        return Slam("localization", grid=grid, particles=self.params["particles"], rng=self.ctx.rng(self.path),
                    beam_stride=self.params["beam_stride"], k1=self.params["k1"], k2=self.params["k2"],
                    global_start=self.params["global_start"])


@node("map", params=mapper_params(),
    reads={**SLAM_IN, "given_pose": "/true_pose"}, writes={"map": "/map"}, optional_reads=CARRIED,
    doc="Service: occupancy-grid mapping from given poses (the sim's truth by default).")
class Map(_SlamService):
    """Service: occupancy-grid mapping from given poses (role `given_pose`, default the sim's
    /true_pose), publishing the map."""

    def make(self) -> Slam:
        return Slam("mapping", particles=1, rng=np.random.default_rng(0), hit_odds=self.params["hit_odds"],
                    miss_odds=self.params["miss_odds"], map_range=self.params["max_range"])


@node("freeze_map", plugin_kind="slam",
      doc="Stop a SLAM plugin's mapping: from now on its slam service localizes on the map built so "
          "far. SUCCESS at once.")
class FreezeMap(Leaf):
    """Stop a SLAM plugin's mapping (`Slam.freeze`): from the next scan on, the `slam` service
    running it localizes on the map built so far, which no longer changes. SUCCESS at once;
    FAILURE when the plugin is in mapping mode (it has no particle filter). The speed run's
    timed lap drives on the map of its mapping lap this way."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.slam = self.ctx.plugins[self.params["plugin"]]

    def update(self) -> Status:
        try:
            self.slam.freeze()
        except ValueError as e:
            return self.fail(str(e))
        self.ctx.event(self.path, "map_frozen", scans=self.slam.scans)
        self.feedback_message = f"mapping stopped after {self.slam.scans} scans; localizing on the map"
        return Status.SUCCESS

"""Vision services: camera frames -> AprilTag detections -> crate estimates on the blackboard.

`track_crates` runs for ever beside the task: for each new camera frame it detects the tags (its
`detector` plugin: the mission's, or the built-in AprilTag detector),
estimates each tag's pose relative to the robot (camera intrinsics from the frame, the camera
mounting from its parameters), moves it to the crate's centre (the tag sits on the crate's +x
face, the pallet side), and fuses it into a `CrateTracker` with the pose estimate at that moment.
The estimates (id -> CrateEstimate: map pose, covariance, last seen) go on role `crates`
(/crates); a crate out of sight is kept, with its covariance growing.
"""

from __future__ import annotations

import math

from py_trees.common import Status

from botlab.plugins.vision import CameraExtrinsics, TagPoseEstimator, TagSizes
from botlab.plugins.vision.tracking import CrateTracker

from ..specs import ROBOT_CLEARANCE, Param, node
from .base import DrivingLeaf, Leaf
from .params import CRATE_SIZE, DETECTOR_CHOICE, DETECTOR_PARAM


@node("track_crates", params=(
    Param("family", "str", "tag36h11", "", "AprilTag family (of the built-in detector)",
          choices=("tag36h11", "tag25h9", "tag16h5")),
    Param("backend", "str", "apriltag", "", "the built-in detector's backend", choices=("apriltag", "opencv")),
    DETECTOR_PARAM,
    Param("tag_size", "float", 0.08, "m", "side of the tags' black square", minimum=0.005),
    Param("crate_size", "float", CRATE_SIZE, "m", "side of the crates", minimum=0.01),
    Param("camera_x", "float", CameraExtrinsics.x, "m", "camera ahead of the robot centre"),
    Param("camera_z", "float", CameraExtrinsics.z, "m", "camera height"),
    Param("camera_pitch", "float", CameraExtrinsics.pitch, "rad", "camera tilt, positive down")),
    plugins=DETECTOR_CHOICE, reads={"camera": "/camera", "pose": "/pose"}, writes={"crates": "/crates"},
    doc="Service: AprilTags in the camera frames -> crate estimates (map pose, covariance, last seen) "
        "on /crates. RUNNING for ever.")
class TrackCrates(Leaf):
    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        p = self.params
        self.detector = self.plugin("detector")
        self.extrinsics = CameraExtrinsics(x=p["camera_x"], y=0.0, z=p["camera_z"], pitch=p["camera_pitch"])
        self.tracker = CrateTracker()
        self.estimator: TagPoseEstimator | None = None
        self._last = None

    def update(self) -> Status:
        frame, pose = self.read("camera"), self.read("pose")
        if frame is None or pose is None or frame is self._last:
            return Status.RUNNING
        self._last = frame
        if self.estimator is None:
            if frame.K is None:
                return self.fail("camera frames carry no intrinsics (K)")
            self.estimator = TagPoseEstimator(frame.K, None, TagSizes(default=self.params["tag_size"]),
                                              extrinsics=self.extrinsics)
        t = self.ctx.now()
        half = self.params["crate_size"] / 2.0
        seen = []
        for det in self.detector.detect(frame.image):
            tag = self.estimator.estimate(det)
            if tag is None or tag.t_robot is None:
                continue
            yaw: float = tag.yaw_robot  # type: ignore[assignment]  # set with t_robot; the pallet face's outward normal
            cx = float(tag.t_robot[0]) - half * math.cos(yaw)
            cy = float(tag.t_robot[1]) - half * math.sin(yaw)
            self.tracker.observe(int(det.tag_id), (cx, cy, yaw), pose, t)
            seen.append(int(det.tag_id))
        self.write("crates", dict(self.tracker.crates))
        self.feedback_message = f"{len(self.tracker.crates)} crates known, seen now: {sorted(seen)}"
        return Status.RUNNING


def _standoff(crate, distance: float, crate_size: float):
    """The pose `distance` [m] in front of a crate's pallet face, facing it (x, y, theta)."""
    th = crate.theta
    r = crate_size / 2.0 + distance
    return (crate.x + r * math.cos(th), crate.y + r * math.sin(th), math.remainder(th + math.pi, 2 * math.pi))


@node("find_crate", params=(
    Param("tag_id", "int", -1, "", "the crate's tag id; -1: the nearest crate seen", minimum=-1),
    Param("turn_rate", "float", 0.5, "rad/s", "search turn rate", minimum=0.05, maximum=3.0),
    Param("place", "pose", "stack", "m, rad", "the stack's place: crates standing there are in the stack")),
    reads={"crates": "/crates", "pose": "/pose"}, optional_reads={"skip": "/stack", "face": "/face"},
    writes={"target": "/target_crate"},
    doc="Turn on the spot until a crate (not on the stack) is known; write its id. FAILURE after a "
        "full turn without. With role `face` remapped to a pose (a lookout's), the turn goes the short "
        "way to that pose's heading first.")
class FindCrate(DrivingLeaf):
    """Turn on the spot until a crate (`tag_id`, or any when -1) is on role `crates` and not in
    the stack (role `skip`, default /stack, and the crates standing at the stack `place`);
    write its id to role `target`: of those known, one chosen the fewest times before (a crate
    whose pick failed waits for the others), the nearest among them. FAILURE after a full turn
    (plus a margin) without one. When role `face` holds a pose (a lookout's, which faces the
    obstacle to look at), the turn starts the short way round towards its heading: the tag, if
    on that side, shows within a fraction of the turn."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        from .forklift import _LazyPlace
        self.place = _LazyPlace(self)
        self._chosen: dict[int, int] = {}

    def initialise(self) -> None:
        self._turned = 0.0
        self._last_theta = None
        self._direction = 1.0
        face = self.read("face")
        pose = self.read("pose")
        if face is not None and pose is not None:
            if math.remainder(face.theta - pose.theta, 2 * math.pi) < 0:
                self._direction = -1.0

    def update(self) -> Status:
        from .forklift import stacked_ids
        crates = self.read("crates") or {}
        want = self.params["tag_id"]
        skip = set(stacked_ids(self, self.place, stack_role="skip"))    # crates already stacked
        known = [k for k in crates if (want < 0 or k == want) and k not in skip]
        if known:
            self.robot.stop()
            pose = self.read("pose")

            def preference(k):
                near = math.hypot(crates[k].x - pose.x, crates[k].y - pose.y) if pose else 0.0
                return (self._chosen.get(k, 0), near, k)

            pick = min(known, key=preference)
            self._chosen[pick] = self._chosen.get(pick, 0) + 1
            self.write("target", int(pick))
            self.feedback_message = f"crate {pick} found"
            return Status.SUCCESS
        pose = self.read("pose")
        if pose is not None:
            if self._last_theta is not None:
                self._turned += abs(math.remainder(pose.theta - self._last_theta, 2 * math.pi))
            self._last_theta = pose.theta
        if self._turned > 2 * math.pi + 0.5:
            self.robot.stop()
            return self.fail(f"no crate {'' if want < 0 else want} seen in a full turn".replace("  ", " "))
        self.robot.drive(0.0, self._direction * self.params["turn_rate"])
        self.feedback_message = f"looking for a crate: turned {self._turned:.2f} rad"
        return Status.RUNNING


@node("align_to_tag", params=(
    Param("standoff", "float", 0.20, "m", "distance in front of the pallet face", minimum=0.05, maximum=1.0),
    Param("crate_size", "float", CRATE_SIZE, "m", "side of the crates", minimum=0.01),
    Param("tolerance", "float", 0.01, "m", "position tolerance", minimum=0.001),
    Param("angle_tolerance", "float", 0.03, "rad", "heading tolerance", minimum=0.001),
    Param("max_speed", "float", 0.15, "m/s", "approach speed", minimum=0.01, maximum=0.5),
    Param("timeout", "float", 30.0, "s", "fail when not aligned by then", minimum=0.0)),
    reads={"crates": "/crates", "pose": "/pose", "target": "/target_crate"},
    doc="Drive to the standoff pose in front of the target crate's pallet, facing it.")
class AlignToTag(DrivingLeaf):
    """Drive to the standoff pose `standoff` [m] in front of the target crate's pallet face
    (role `target` holds its id, estimates on role `crates`), re-aiming as the estimate improves;
    SUCCESS within `tolerance` [m] and `angle_tolerance` [rad]."""

    def initialise(self) -> None:
        from botlab.plugins.control import GoToPoseController, GoToPoseParams, MotionLimits
        self.controller = GoToPoseController(None, GoToPoseParams(
            d_end_crit=self.params["tolerance"], angle_end_crit=self.params["angle_tolerance"],
            limits=MotionLimits(max_vx=self.params["max_speed"], max_wz=1.5)))
        self._t0 = self.ctx.now()
        self._goal = None

    def update(self) -> Status:
        crates, target, pose = self.read("crates") or {}, self.read("target"), self.read("pose")
        if target is None or target not in crates:
            return self.fail(f"no estimate of the target crate {target}")
        if pose is None:
            return self.fail("no pose")
        goal = _standoff(crates[target], self.params["standoff"], self.params["crate_size"])
        if self._goal is None or math.hypot(goal[0] - self._goal[0], goal[1] - self._goal[1]) > 0.01:
            self._goal = goal
            self.controller.reset(goal)
        vx, wz = self.controller.command((pose.x, pose.y, pose.theta), self.robot.info.period)
        if self.send(vx, wz, self.controller) == Status.SUCCESS:
            return Status.SUCCESS
        self.feedback_message = f"to ({goal[0]:.3f}, {goal[1]:.3f}, {goal[2]:.2f}): {self.controller.status}"
        if self.ctx.now() - self._t0 > self.params["timeout"]:
            self.robot.stop()
            return self.fail(f"not aligned after {self.params['timeout']:g} s")
        return Status.RUNNING


from .forklift import _LazyPlace  # noqa: E402  (shared with place_on)


#: How far the approach pose may move along its line [m] when `distance` is inside an obstacle's
#: clearance (a neighbouring crate, a wall): farther out first, then nearer.
APPROACH_SHIFTS = (0.05, 0.10, 0.15, 0.20, 0.25, 0.30, -0.05, -0.10)


@node("crate_approach", params=(
    Param("of", "str", "target", "", "the target crate's pallet, or the stack with the carried crate",
          choices=("target", "stack")),
    Param("distance", "float", 0.40, "m", "how far in front of the pallet face / short of the place pose",
          minimum=0.0, maximum=2.0),
    Param("place", "pose", "stack", "m, rad", "where the stack starts (a place or [x, y])"),
    Param("crate_size", "float", CRATE_SIZE, "m", "side of the crates", minimum=0.01),
    Param("robot_radius", "float", ROBOT_CLEARANCE, "m", "clearance the pose must keep from obstacles on the "
                                                         "map (the path planner's)", minimum=0.0),
    Param("min_distance", "float", 0.25, "m", "nearest the pose may move towards the crate or stack",
          minimum=0.0)),
    reads={"crates": "/crates", "pose": "/pose", "target": "/target_crate", "stack": "/stack",
           "carried": "/carried"},
    optional_reads={"map": "/map"},
    writes={"goal": "/approach"},
    doc="Write the pose in front of the target crate (or the stack) to plan a path to.")
class CrateApproach(Leaf):
    """Write on role `goal` the pose to plan a path to before the final approach: `distance` [m]
    in front of the target crate's pallet face (`of: target`), or of the stack's top crate —
    the floor `place` while the stack is empty — with the carried crate (`of: stack`). When
    that pose lies within `robot_radius` of an obstacle on the map (another crate stands in
    front of the pallet, a wall is near), the pose moves along the same line, farther out or
    nearer (`APPROACH_SHIFTS`, never nearer than `min_distance`), to the first one clear of
    them: the final straight approach is on that line whichever point of it the path ends."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.place = _LazyPlace(self)

    def update(self) -> Status:
        from botlab.hal.messages import Pose2D
        from .forklift import carried_offset, place_pose, stack_target
        pose = self.read("pose")
        if self.params["of"] == "target":
            crates, target = self.read("crates") or {}, self.read("target")
            if target not in crates:
                return self.fail(f"no estimate of the target crate {target}")

            def at(d):
                return _standoff(crates[target], d, self.params["crate_size"])
        else:
            from .motion import MissionSetupError
            try:
                target = stack_target(self, self.place)
            except MissionSetupError as e:
                return self.fail(str(e))
            if target is None:
                return self.fail("the stack's crates have no estimate")
            offset = carried_offset(self.read("carried"))

            def at(d):
                return place_pose(target, offset, d)
        d0 = self.params["distance"]
        goal, moved = self._clear_of_obstacles(at, d0)
        self.write("goal", Pose2D(0 if pose is None else pose.utime, *goal))
        self.feedback_message = f"approach ({goal[0]:.2f}, {goal[1]:.2f}, {goal[2]:.2f})" + (
            f", {moved:+.2f} m along the line: {d0:g} m is within {self.params['robot_radius']:g} m of an obstacle"
            if moved else "")
        return Status.SUCCESS

    def _clear_of_obstacles(self, at, d0: float):
        """(the pose at distance d0 or the first shift of it whose cell is farther than
        robot_radius from every obstacle of the map, the shift [m]); d0 itself without a map
        or when no shift is clear (the planner then says why)."""
        grid = self.read("map")
        first = at(d0)
        if grid is None:
            return first, 0.0
        from botlab.plugins.planning import obstacle_distance
        if getattr(self, "_dist_version", None) != (id(grid), grid.version):
            # occupied cells only: the pose may lie where the lidar has not looked yet (the path
            # to it then plans through unknown cells, `unknown: free`)
            self._dist = obstacle_distance(grid.cells, grid.resolution, unknown_is_obstacle=False)
            self._dist_version = (id(grid), grid.version)
        radius, h, w = self.params["robot_radius"], *self._dist.shape

        def clear(p) -> bool:
            ix, iy = grid.world_to_cell(p[0], p[1])
            return 0 <= ix < w and 0 <= iy < h and float(self._dist[iy, ix]) > radius

        if clear(first):
            return first, 0.0
        for shift in APPROACH_SHIFTS:
            d = d0 + shift
            if d >= self.params["min_distance"] and clear(at(d)):
                return at(d), shift
        return first, 0.0


#: Obstacles whose centres on the map are this close [m] are one obstacle (for the sides tried).
SAME_OBSTACLE_M = 0.15


@node("crate_lookout", params=(
    Param("distance", "float", 0.55, "m", "how far from the obstacle to look from", minimum=0.2, maximum=2.0),
    Param("max_extent", "float", 0.35, "m", "largest obstacle that may be a crate", minimum=0.05),
    Param("explained_radius", "float", 0.25, "m", "an obstacle this close to a known crate is that crate",
          minimum=0.0)),
    reads={"map": "/map", "pose": "/pose", "crates": "/crates"},
    writes={"goal": "/lookout", "exhausted": "/search_exhausted"},
    doc="Pick a lidar-mapped obstacle no crate estimate explains and a side of it not looked at yet; "
        "write the pose to look from. FAILURE when nothing is left to look at.")
class CrateLookout(Leaf):
    """Where to look next for a crate not seen yet: a small free-standing obstacle on the lidar
    map (plugins.exploration.small_obstacles) that no crate estimate explains, and around it the
    next of four lookout poses `distance` [m] away (a tag shows on one side only). Writes the
    pose on role `goal` (default /lookout); FAILURE "nothing left to look at" once every side of
    every unexplained obstacle was tried. Remembers what it tried for the whole run."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self._first_seen: dict[int, tuple[float, float]] = {}   # tag id -> where first seen [m]
        self._tried: dict = {}        # obstacle (x, y) when first tried [m] -> (first side's angle [rad], sides tried)

    def _free_spot(self, grid, blob, angle: float, crates):
        """A pose looking at `blob` from about `angle` [rad] whose surroundings (the robot's
        clearance: its radius + clearance margin) are not occupied on the map; None if the side
        has no such spot."""
        d0 = self.params["distance"]
        clearance = self.robot.info.clearance
        for d in (d0, d0 - 0.1, d0 + 0.12):
            for da in (0.0, 0.35, -0.35):
                a = angle + da
                x, y = blob.x + d * math.cos(a), blob.y + d * math.sin(a)
                near_crate = any(math.hypot(c.x - x, c.y - y) < 0.3 for c in crates.values())
                if not near_crate and self._clear(grid, x, y, clearance):
                    return (x, y, math.remainder(a + math.pi, 2 * math.pi))
        return None

    @staticmethod
    def _clear(grid, x: float, y: float, radius: float) -> bool:
        ix, iy = grid.world_to_cell(x, y)
        r = int(math.ceil(radius / grid.resolution))
        h, w = grid.cells.shape
        if not (r <= ix < w - r and r <= iy < h - r):
            return False
        window = grid.cells[iy - r:iy + r + 1, ix - r:ix + r + 1]
        return bool((window <= 10).all())     # not occupied (unknown counts as clear)

    def update(self) -> Status:
        from botlab.hal.messages import Pose2D
        from botlab.plugins.exploration import small_obstacles
        grid, pose, crates = self.read("map"), self.read("pose"), self.read("crates") or {}
        if grid is None or pose is None:
            return self.fail("no map or no pose yet")
        # An obstacle is explained by a crate where it is now, or where it was first seen (a
        # picked crate leaves its old cells on the map for a while) — not by the places a
        # carried crate passed through.
        for k, c in crates.items():
            self._first_seen.setdefault(k, (c.x, c.y))
        explained = [*self._first_seen.values(), *((c.x, c.y) for c in crates.values())]
        blobs = [b for b in small_obstacles(grid.cells, grid.origin, grid.resolution,
                                            max_extent=self.params["max_extent"])
                 if all(math.hypot(b.x - x, b.y - y) > self.params["explained_radius"] for x, y in explained)]
        blobs.sort(key=lambda b: math.hypot(b.x - pose.x, b.y - pose.y))
        for b in blobs:
            # The same obstacle, seen again: its centre on the map moves by a few cm as the map
            # grows, so it is matched by distance, not by a grid cell (a 10 cm grid split one
            # box into two "obstacles" and sent the robot to look at it eight times).
            key = next((k for k in self._tried if math.hypot(k[0] - b.x, k[1] - b.y) <= SAME_OBSTACLE_M),
                       (b.x, b.y))
            # The sides are fixed when an obstacle is first picked: the one facing the robot,
            # then those beside it, then the far one.
            start, tried = self._tried.get(key, (math.atan2(pose.y - b.y, pose.x - b.x), 0))
            spot = None                 # every side of it tried already: none
            while tried < 4:
                side = (0, 1, 3, 2)[tried]
                tried += 1
                spot = self._free_spot(grid, b, start + side * math.pi / 2, crates)
                if spot is not None:
                    break
            self._tried[key] = (start, tried)
            if spot is None:
                continue
            x, y, th = spot
            self.write("exhausted", False)
            self.write("goal", Pose2D(pose.utime, x, y, th))
            self.ctx.event(self.path, "lookout", obstacle=[round(b.x, 3), round(b.y, 3)], side=tried - 1,
                           goal=[round(x, 3), round(y, 3)])
            self.feedback_message = f"look at the obstacle at ({b.x:.2f}, {b.y:.2f}) from ({x:.2f}, {y:.2f})"
            return Status.SUCCESS
        self.write("exhausted", True)
        return self.fail(f"nothing left to look at ({len(blobs)} unexplained obstacles, every side tried)")

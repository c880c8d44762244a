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

import functools
import math
from collections.abc import Callable

from py_trees.common import Status

from botlab.plugins.exploration.views import ViewLog
from botlab.plugins.vision import CameraExtrinsics, TagPoseEstimator, TagSizes
from botlab.plugins.vision.tracking import CrateTracker

from ..specs import ROBOT_CLEARANCE, Param, node
from .base import DrivingLeaf, Leaf
from .explore import UNKNOWN_PARAM, _plan
from .params import CRATE_SIZE, DETECTOR_CHOICE, DETECTOR_PARAM, PLANNER_CHOICE, PLANNER_PARAM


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
    plugins=DETECTOR_CHOICE, reads={"camera": "/camera", "pose": "/pose"}, optional_reads={"carried": "/carried"},
    writes={"crates": "/crates", "views": "/camera_views"},
    doc="Service: AprilTags in the camera frames -> crate estimates (map pose, covariance, last seen) "
        "on /crates, and where the camera looked from on /camera_views (not while a crate is carried: it "
        "fills the image). The carried crate's estimate moves with the robot. RUNNING for ever.")
class TrackCrates(Leaf):
    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        p = self.params
        self.detector = self.plugin("detector")
        self.extrinsics = CameraExtrinsics(x=p["camera_x"], y=0.0, z=p["camera_z"], pitch=p["camera_pitch"])
        self.tracker = CrateTracker()
        self.estimator: TagPoseEstimator | None = None
        self.views: ViewLog | None = None     # the camera's poses, for crate_lookout
        self._last = None

    def update(self) -> Status:
        frame, pose = self.read("camera"), self.read("pose")
        carried = self.read("carried")
        if carried and pose is not None:
            # the crate on the tines goes where the robot takes it (its tag faces the robot,
            # out of the camera's sight): once set down, its estimate is where it was let go
            self.tracker.carry(int(carried["id"]), tuple(carried["offset"]), pose, self.ctx.now())
            self.write("crates", dict(self.tracker.crates))
        if frame is None or pose is None or frame is self._last:
            return Status.RUNNING
        self._last = frame
        if self.estimator is None:
            if frame.K is None:
                return self.fail("camera frames carry no intrinsics (K)")
            self.estimator = TagPoseEstimator(frame.K, None, TagSizes(default=self.params["tag_size"]),
                                              extrinsics=self.extrinsics)
            self.views = ViewLog(half_fov=math.atan2(frame.image.shape[1] / 2.0, float(frame.K[0][0])))
        assert self.views is not None
        if not carried:
            # A crate on the tines stands a centimetre in front of the lens and fills the image
            # (sim2d's camera draws it so too): a frame taken then shows nothing of the arena,
            # so it credits no obstacle's faces to the search.
            cam = self.extrinsics.x
            self.views.add(pose.x + cam * math.cos(pose.theta), pose.y + cam * math.sin(pose.theta), pose.theta)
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
        self.write("views", self.views)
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


from .forklift import _LazyPlace, place_pose  # noqa: E402  (shared with place_on)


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
    them: the final straight approach is on that line whichever point of it the path ends.

    With a crate on the tines (`of: stack`) the robot turns at that pose with the crate sticking
    out ahead: the pose keeps the circle the crate sweeps (its far corner's distance from the
    robot's centre, plus the clearance margin) clear when some point of the line does, the
    robot's own clearance otherwise. The empty stack's floor place can be approached from any
    heading (`forklift.stack_sides`: the robot's side first): the first line clear for the crate
    to turn is taken, else the first clear for the robot (seen: a crate standing 0.6 m from the
    place, right on the line from the place to the robot, put every pose of that line inside
    the clearance, and the mission tried the same line 30 times). A stack on a crate has one
    line, its pallet face's: from another face the chassis pushes the stack."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.place = _LazyPlace(self)

    def update(self) -> Status:
        from botlab.hal.messages import Pose2D
        from .forklift import carried_offset, stack_sides
        pose = self.read("pose")
        d0 = self.params["distance"]
        radius = self.params["robot_radius"]
        radii = [radius]
        sides: list = []
        lines: list[Callable[[float], tuple[float, float, float]]]   # distance [m] -> pose on a line
        if self.params["of"] == "target":
            crates, target = self.read("crates") or {}, self.read("target")
            if target not in crates:
                return self.fail(f"no estimate of the target crate {target}")
            lines = [lambda d: _standoff(crates[target], d, self.params["crate_size"])]
        else:
            from .motion import MissionSetupError
            try:
                sides = stack_sides(self, self.place)
            except MissionSetupError as e:
                return self.fail(str(e))
            if not sides:
                return self.fail("the stack's crates have no estimate")
            offset = carried_offset(self.read("carried"))
            lines = [functools.partial(place_pose, t, offset) for t in sides]
            half = self.params["crate_size"] / 2.0
            swept = math.hypot(abs(offset[0]) + half, abs(offset[1]) + half)
            margin = max(0.0, radius - self.robot.info.body_radius) if self.robot is not None else 0.0
            radii = [max(radius, swept + margin), radius]
        side = 0
        # the first side whose line has a clear pose for the crate to turn at, else for the robot
        for r in radii:
            for side, at in enumerate(lines):
                goal, moved, ok = self._clear_of_obstacles(at, d0, r)
                if ok:
                    break
            if ok:
                break
        if not ok:
            side, (goal, moved, _) = 0, self._clear_of_obstacles(lines[0], d0, radius)
        self.write("goal", Pose2D(0 if pose is None else pose.utime, *goal))
        self.feedback_message = f"approach ({goal[0]:.2f}, {goal[1]:.2f}, {goal[2]:.2f})" + (
            f", {moved:+.2f} m along the line: {d0:g} m is within {r:g} m of an obstacle"
            if moved else "") + (
            f"; from the stack's side at {math.degrees(sides[side][2]):.0f} deg: the first choice "
            f"has no pose clear of obstacles" if side else "")
        return Status.SUCCESS

    def _clear_of_obstacles(self, at, d0: float, radius: float):
        """(the pose at distance d0 or the first shift of it whose cell is farther than
        `radius` [m] from every obstacle of the map, the shift [m], True); (the pose at d0, 0,
        False) when no shift is clear (the planner then says why); True without a map."""
        grid = self.read("map")
        first = at(d0)
        if grid is None:
            return first, 0.0, True
        from botlab.plugins.planning import obstacle_distance
        if getattr(self, "_dist_version", None) != (id(grid), grid.version):
            # occupied cells only: the pose may lie where the lidar has not looked yet (the path
            # to it then plans through unknown cells, `unknown: free`)
            self._dist = obstacle_distance(grid.cells, grid.resolution, unknown_is_obstacle=False)
            self._dist_version = (id(grid), grid.version)
        h, w = self._dist.shape

        def clear(p) -> bool:
            ix, iy = grid.world_to_cell(p[0], p[1])
            return 0 <= ix < w and 0 <= iy < h and float(self._dist[iy, ix]) > radius

        if clear(first):
            return first, 0.0, True
        for shift in APPROACH_SHIFTS:
            d = d0 + shift
            if d >= self.params["min_distance"] and clear(at(d)):
                return at(d), shift, True
        return first, 0.0, False


#: Obstacles whose centres on the map are this close [m] are one obstacle (for what was tried).
SAME_OBSTACLE_M = 0.15
#: Lookouts sent to one obstacle at most (a look shows 2 x view_angle of its faces' normals:
#: three cover the full turn; one more for a look cut short).
MAX_LOOKS = 4
#: An arc of unshown normals narrower than this many bins (of 10 degrees) is not looked at.
MIN_ARC_BINS = 3
#: A lookout spot this close [m] to one sent before, for the same obstacle, is not sent again
#: (the robot did not get there, or got there and saw nothing new).
SAME_SPOT_M = 0.1


class _Looked:
    """What crate_lookout remembers of one obstacle: where it first stood [m] and the lookout
    spots sent for it [m]."""

    def __init__(self, x: float, y: float):
        self.at = (x, y)
        self.spots: list[tuple[float, float]] = []


@node("crate_lookout", params=(
    Param("distance", "float", 0.55, "m", "how far from the obstacle to look from", minimum=0.2, maximum=2.0),
    Param("max_extent", "float", 0.35, "m", "largest obstacle that may be a crate", minimum=0.05),
    Param("explained_radius", "float", 0.25, "m", "an obstacle this close to a known crate is that crate",
          minimum=0.0),
    Param("view_range", "float", 1.0, "m", "farthest a camera view shows a tag from (the obstacle's centre)",
          minimum=0.3),
    Param("view_angle", "float", round(math.radians(60.0), 4), "rad",
          "largest angle off a tag's normal at which the detector finds it", minimum=0.2, maximum=1.5),
    Param("robot_radius", "float", ROBOT_CLEARANCE, "m", "clearance of the path to a lookout (as plan_path's)",
          minimum=0.0),
    UNKNOWN_PARAM, PLANNER_PARAM), plugins=PLANNER_CHOICE,
    reads={"map": "/map", "pose": "/pose", "crates": "/crates"}, optional_reads={"views": "/camera_views"},
    writes={"goal": "/lookout", "exhausted": "/search_exhausted"},
    doc="Pick a lidar-mapped obstacle no crate estimate explains and the side of it no camera view has "
        "shown yet, nearest by path; write the pose to look from. FAILURE when nothing is left to look at.")
class CrateLookout(Leaf):
    """Where to look next for a crate not seen yet. Candidates are the small free-standing
    obstacles on the lidar map (plugins.exploration.small_obstacles) that no crate estimate
    explains. A tag shows on one face only, so for each the node works out which of its faces'
    normals the camera has shown so far — every view on role `views` (track_crates' log of the
    camera's poses) within `view_range` [m], in the image, not hidden behind a mapped obstacle,
    shows the normals within `view_angle` [rad] of its bearing (plugins.exploration.views) — and
    looks from the middle of the widest arc not shown, `distance` [m] away. Of all obstacles, the
    spot nearest along a path the planner finds (with `robot_radius` and `unknown`, as the
    plan_path that takes the robot there) is written on role `goal` (default /lookout).

    Without a view log, a spot sent counts as a full turn there. An arc no reachable spot shows
    is skipped; an obstacle gets MAX_LOOKS lookouts at most, and a spot is not sent twice.
    FAILURE "nothing left to look at" (and role `exhausted` True) when no unexplained obstacle
    has an arc left that a reachable spot shows."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.planner = self.plugin("planner")
        self._first_seen: dict[int, tuple[float, float]] = {}   # tag id -> where first seen [m]
        self._looked: list[_Looked] = []

    def _memory(self, blob) -> _Looked:
        """The obstacle's record: its centre on the map moves by a few cm as the map grows, so
        it is matched by distance, not by a grid cell (a 10 cm grid split one box into two
        "obstacles" and sent the robot to look at it eight times)."""
        for rec in self._looked:
            if math.hypot(rec.at[0] - blob.x, rec.at[1] - blob.y) <= SAME_OBSTACLE_M:
                return rec
        rec = _Looked(blob.x, blob.y)
        self._looked.append(rec)
        return rec

    def _spots(self, grid, blob, bearing: float, rec: _Looked, crates):
        """Poses looking at `blob` from about `bearing` [rad], nearest the nominal one first, whose
        surroundings (the robot's clearance) are not occupied on the map, from which no mapped
        obstacle hides it (one standing against it hides its faces on that side from every
        spot), and which were not sent before for this obstacle."""
        from botlab.plugins.exploration.views import segment_blocked
        blocked = segment_blocked(grid, spare=0.75 * blob.extent + grid.resolution)
        d0 = self.params["distance"]
        clearance = self.robot.info.clearance
        for d in (d0, d0 - 0.1, d0 + 0.12):
            for da in (0.0, 0.35, -0.35):
                a = bearing + da
                x, y = blob.x + d * math.cos(a), blob.y + d * math.sin(a)
                if any(math.hypot(c.x - x, c.y - y) < 0.3 for c in crates.values()):
                    continue
                if any(math.hypot(sx - x, sy - y) < SAME_SPOT_M for sx, sy in rec.spots):
                    continue
                if self._clear(grid, x, y, clearance) and not blocked(x, y, blob.x, blob.y):
                    yield (x, y, math.remainder(a + math.pi, 2 * math.pi))

    @staticmethod
    def _clear(grid, x: float, y: float, radius: float) -> bool:
        ix, iy = grid.world_to_cell(x, y)
        r = int(math.ceil(radius / grid.resolution))
        h, w = grid.cells.shape
        if not (r <= ix < w - r and r <= iy < h - r):
            return False
        window = grid.cells[iy - r:iy + r + 1, ix - r:ix + r + 1]
        return bool((window <= 10).all())     # not occupied (unknown counts as clear)

    def _open_normals(self, grid, blob, rec: _Looked, views):
        """The normal bins of `blob` no view has shown (bool array)."""
        import numpy as np
        from botlab.plugins.exploration.views import ViewLimits, drop_slivers, normals_shown, segment_blocked
        limits = ViewLimits(far=self.params["view_range"], view_angle=self.params["view_angle"])
        blocked = segment_blocked(grid, spare=0.75 * blob.extent + grid.resolution)
        if views is not None:
            shown = normals_shown(blob.x, blob.y, views.poses, views.half_fov, blocked, limits)
        else:                           # no camera log: a full turn at each spot sent
            spots = np.array([(x, y, 0.0) for x, y in rec.spots]).reshape(-1, 3)
            shown = normals_shown(blob.x, blob.y, spots, math.pi, blocked, limits, omnidirectional=True)
        return drop_slivers(~shown, MIN_ARC_BINS)

    def update(self) -> Status:
        import numpy as np
        from botlab.hal.messages import Pose2D
        from botlab.plugins.exploration import small_obstacles
        from botlab.plugins.exploration.views import bin_centres, widest_gap
        grid, pose, crates = self.read("map"), self.read("pose"), self.read("crates") or {}
        if grid is None or pose is None:
            return self.fail("no map or no pose yet")
        views = self.read("views")
        # An obstacle is explained by a crate where it is now, or where it was first seen (a
        # picked crate leaves its old cells on the map for a while) — not by the places a
        # carried crate passed through.
        for k, c in crates.items():
            self._first_seen.setdefault(k, (c.x, c.y))
        explained = [*self._first_seen.values(), *((c.x, c.y) for c in crates.values())]
        blobs = [b for b in small_obstacles(grid.cells, grid.origin, grid.resolution,
                                            max_extent=self.params["max_extent"])
                 if all(math.hypot(b.x - x, b.y - y) > self.params["explained_radius"] for x, y in explained)]
        span = 2.0 * self.params["view_angle"]          # what one look shows of the normals [rad]
        centres = bin_centres()
        # Every obstacle's next look, cheapest straight-line first; a path's length is at least
        # that, so the search stops once the next straight line is longer than the best path.
        looks = []
        for b in blobs:
            rec = self._memory(b)
            if len(rec.spots) >= MAX_LOOKS:
                continue
            open_bins = self._open_normals(grid, b, rec, views)
            if open_bins.any():
                looks.append((b, rec, open_bins))
        best = None                         # (path length [m], blob, its record, spot, open fraction)
        order = sorted(looks, key=lambda t: math.hypot(t[0].x - pose.x, t[0].y - pose.y))
        for b, rec, open_bins in order:
            if best is not None and math.hypot(b.x - pose.x, b.y - pose.y) - self.params["distance"] - 0.12 >= best[0]:
                break
            while open_bins.any():
                bearing = widest_gap(open_bins, span, first=math.atan2(pose.y - b.y, pose.x - b.x))
                assert bearing is not None
                found = None
                for spot in self._spots(grid, b, bearing, rec, crates):
                    result, _ = _plan(self, spot[:2])
                    if result is not None:
                        found = (result.length_m, spot)
                        break
                if found is not None:
                    if best is None or found[0] < best[0]:
                        best = (found[0], b, rec, found[1], float(open_bins.mean()))
                    break
                # no reachable spot shows this arc now: the next one (a tag facing a wall that
                # close could not be picked either)
                gap = np.abs(np.remainder(centres - bearing + math.pi, 2 * math.pi) - math.pi) <= span / 2
                open_bins = open_bins & ~gap
        if best is None:
            self.write("exhausted", True)
            return self.fail(f"nothing left to look at ({len(blobs)} unexplained obstacles, every face shown "
                             "or out of reach)")
        length, b, rec, (x, y, th), open_fraction = best
        rec.spots.append((x, y))
        self.write("exhausted", False)
        self.write("goal", Pose2D(pose.utime, x, y, th))
        self.ctx.event(self.path, "lookout", obstacle=[round(b.x, 3), round(b.y, 3)], look=len(rec.spots),
                       unseen=round(open_fraction, 2), goal=[round(x, 3), round(y, 3)], path_m=round(length, 2))
        self.feedback_message = (f"look at the obstacle at ({b.x:.2f}, {b.y:.2f}) from ({x:.2f}, {y:.2f}): "
                                 f"{open_fraction:.0%} of its faces not shown yet")
        return Status.SUCCESS

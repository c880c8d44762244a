"""Forklift leaves: move the fork, drive into a pallet, back off.

* `raise_fork` / `lower_fork` / `set_fork`: command a height (metres or a named height such as
  `carry` or `stack_2`) and wait until the fork is there; FAILURE when it does not get there
  within `timeout` seconds of robot time, or when the height is outside the fork's travel.
* `insert_fork`: drive straight forward `distance` metres slowly (the fork slides into the
  pallet); `back_off`: drive straight back `distance` metres. Both on the pose estimate, with a
  timeout, stopping the wheels when they end or are interrupted.
"""

from __future__ import annotations

import math

from py_trees.common import Status

from botlab import hal

from ..specs import REQUIRED, Param, node
from .base import DrivingLeaf, Leaf
from .params import POSE_IN

#: How the fork nodes wait for the fork.
FORK_PARAMS = (Param("tolerance", "float", 0.005, "m", "the fork counts as there within this", minimum=0.0),
               Param("timeout", "float", 10.0, "s", "fail when the fork is not there by then", minimum=0.0))
#: insert_fork's and back_off's straight drive.
STRAIGHT_PARAMS = (Param("distance", "float", REQUIRED, "m", "how far", minimum=0.0, maximum=2.0),
                   Param("speed", "float", 0.08, "m/s", "driving speed", minimum=0.01, maximum=0.3),
                   Param("tolerance", "float", 0.005, "m", "done within", minimum=0.0),
                   Param("timeout", "float", 15.0, "s", "fail when not done by then (blocked)", minimum=0.0))


@node("set_fork", params=(
    Param("height", "any", REQUIRED, "m", "a height [m] or a name: down, carry, up, stack_K"), *FORK_PARAMS),
    doc="Move the fork to a height and wait until it is there.")
class SetFork(Leaf):
    """Move the fork to `height` (m or a name) and wait until it is within `tolerance` [m]."""

    default_height: str | None = None

    def initialise(self) -> None:
        self._start = self.ctx.now()
        self._target = None
        height = self.params.get("height", self.default_height)
        try:
            self.robot.set_forklift(height)
            self._target = self.robot.forklift_config.height_of(height)
        except hal.HalError as e:
            self._error: str | None = str(e)
        else:
            self._error = None

    def update(self) -> Status:
        if self._error:
            return self.fail(self._error)
        state = self.robot.forklift()
        if state is not None and abs(state.height - self._target) <= self.params["tolerance"]:
            self.feedback_message = f"fork at {state.height:.3f} m"
            return Status.SUCCESS
        waited = self.ctx.now() - self._start
        if waited > self.params["timeout"]:
            got = "unknown" if state is None else f"{state.height:.3f} m"
            return self.fail(f"fork not at {self._target:.3f} m after {waited:.1f} s (at {got})")
        self.feedback_message = f"fork going to {self._target:.3f} m"
        return Status.RUNNING


@node("raise_fork", params=(Param("height", "any", "carry", "m", "a height [m] or a name"), *FORK_PARAMS),
      doc="Raise the fork (default: the carry height) and wait until it is there.")
class RaiseFork(SetFork):
    default_height = "carry"


@node("lower_fork", params=(Param("height", "any", "down", "m", "a height [m] or a name"), *FORK_PARAMS),
      doc="Lower the fork (default: all the way down) and wait until it is there.")
class LowerFork(SetFork):
    default_height = "down"


class _Straight(DrivingLeaf):
    """Drive straight by `distance` [m] (sign given by the subclass) at `speed` [m/s]."""

    sign = 1.0

    def initialise(self) -> None:
        pose = self.read("pose")
        self._start_pose = None if pose is None else (pose.x, pose.y, pose.theta)
        self._t0 = self.ctx.now()

    def update(self) -> Status:
        pose = self.read("pose")
        if pose is None or self._start_pose is None:
            return self.fail(f"no pose on {self.keys['pose']}")
        x0, y0, th0 = self._start_pose
        done = (pose.x - x0) * math.cos(th0) + (pose.y - y0) * math.sin(th0)
        left = self.params["distance"] - self.sign * done
        if left <= self.params["tolerance"]:
            self.robot.stop()
            self.feedback_message = f"moved {abs(done):.3f} m"
            return Status.SUCCESS
        if self.ctx.now() - self._t0 > self.params["timeout"]:
            self.robot.stop()
            return self.fail(f"moved only {abs(done):.3f} of {self.params['distance']:.3f} m "
                             f"in {self.params['timeout']:g} s (blocked?)")
        heading_error = math.remainder(th0 - pose.theta, 2 * math.pi)
        speed = min(self.params["speed"], max(0.03, 2.0 * left))
        self.robot.drive(self.sign * speed, 2.0 * heading_error)
        self.feedback_message = f"{left:.3f} m to go"
        return Status.RUNNING


@node("insert_fork", params=STRAIGHT_PARAMS, reads=POSE_IN,
      doc="Drive straight forward slowly (the fork slides into the pallet).")
class InsertFork(_Straight):
    sign = 1.0


#: What backing off keeps between the robot's body and what is behind it [m]: the lidar sees
#: nothing nearer than 0.15 m (0.05 m beyond the 0.10 m body), so the stop comes before that.
REAR_MARGIN = 0.08


def free_behind(scan, body_radius: float) -> float:
    """How far [m] the robot can back up straight before its body (a circle of `body_radius`
    [m]) touches a lidar return behind it; inf when the scan shows nothing in its way. The scan
    is in the robot frame (lidar at the centre): a return at (x, y) with x < 0 and |y| below the
    radius stops the body's rear arc after -x - sqrt(r^2 - y^2)."""
    if scan is None or not len(scan.ranges):
        return math.inf
    import numpy as np
    r = np.asarray(scan.ranges, dtype=np.float64)
    th = np.asarray(scan.thetas, dtype=np.float64)
    ok = r > 0.0
    x, y = r[ok] * np.cos(th[ok]), r[ok] * np.sin(th[ok])
    behind = (x < 0.0) & (np.abs(y) < body_radius)
    if not behind.any():
        return math.inf
    gap = -x[behind] - np.sqrt(body_radius ** 2 - y[behind] ** 2)
    return float(max(gap.min(), 0.0))


@node("back_off", params=STRAIGHT_PARAMS, reads=POSE_IN, doc="Drive straight backwards by a distance.")
class BackOff(_Straight):
    """Drive straight backwards by `distance` [m], watching the rear with the lidar: when a
    return behind the robot comes within REAR_MARGIN of its body, it stops there (SUCCESS, saying
    how far it got) rather than back into a crate or a wall it cannot see with the camera."""

    sign = -1.0

    def initialise(self) -> None:
        super().initialise()
        self._room: tuple[float, float] | None = None   # (room behind [m] at the last scan, distance backed then [m])
        self._scan = None

    def _backed(self) -> float:
        pose = self.read("pose")
        x0, y0, th0 = self._start_pose  # type: ignore[misc]  # set in initialise(); update() checks it first
        return abs((pose.x - x0) * math.cos(th0) + (pose.y - y0) * math.sin(th0))

    def update(self) -> Status:
        status = super().update()
        if status != Status.RUNNING:
            return status
        done = self._backed()
        scan = self.robot.scan()
        if scan is not None and scan is not self._scan:
            self._scan = scan
            seen = free_behind(scan, self.robot.info.body_radius)
            if math.isfinite(seen):
                self._room = (seen, done)
        # Nearer than the lidar's minimum range an obstacle drops out of the scan: count down
        # the room last seen by the distance backed since.
        room = math.inf if self._room is None else self._room[0] - (done - self._room[1])
        if room <= REAR_MARGIN:
            self.robot.stop()
            self.ctx.event(self.path, "rear_blocked", moved=round(done, 3))
            self.feedback_message = (f"backed off {done:.3f} of {self.params['distance']:.3f} m: something "
                                     f"{room + REAR_MARGIN:.2f} m behind the body")
            return Status.SUCCESS
        return status


# --- crates -----------------------------------------------------------------------------------
#: Where a crate sits on the tines relative to the robot when nobody measured it: x forward [m]
#: (the body front at the pallet face after `insert_fork`), y left [m], heading [rad].
DEFAULT_CARRIED_OFFSET = (0.165, 0.0, math.pi)


def carried_offset(carried) -> tuple[float, float, float]:
    """The carried crate's pose relative to the robot (x [m], y [m], theta [rad])."""
    return tuple(carried["offset"]) if carried else DEFAULT_CARRIED_OFFSET


@node("lift_crate", params=(Param("height", "any", "carry", "m", "a height [m] or a name"), *FORK_PARAMS),
      reads={"crates": "/crates", "pose": "/pose", "target": "/target_crate"}, writes={"carried": "/carried"},
      doc="Raise the fork and check it bears the target crate; FAILURE 'lift missed' when it comes up empty.")
class LiftCrate(SetFork):
    """Raise the fork to `height` and check that it bears the target crate; SUCCESS writes role
    `carried` ({id, offset: the crate's pose relative to the robot, from the crate estimate at
    the lift}); FAILURE "lift missed" when the fork comes up empty (the tines were not in the
    pallet), so a retry can back off and re-align."""

    default_height = "carry"

    def update(self) -> Status:
        status = super().update()
        if status != Status.SUCCESS:
            return status
        state = self.robot.forklift()
        target = self.read("target")
        if state.loaded is False:
            self.ctx.event(self.path, "lift_missed", crate=target)
            return self.fail(f"lift missed: the fork is at {state.height:.3f} m but carries nothing "
                             f"(crate {target} is not on the tines)")
        crate, pose = (self.read("crates") or {}).get(target), self.read("pose")
        offset = DEFAULT_CARRIED_OFFSET
        if crate is not None and pose is not None:
            c, s = math.cos(pose.theta), math.sin(pose.theta)
            dx, dy = crate.x - pose.x, crate.y - pose.y
            offset = (c * dx + s * dy, -s * dx + c * dy, math.remainder(crate.theta - pose.theta, 2 * math.pi))
            if not 0.05 < offset[0] < 0.35 or abs(offset[1]) > 0.08:
                offset = DEFAULT_CARRIED_OFFSET         # the estimate is off: trust the geometry
        self.write("carried", {"id": target, "offset": [round(v, 4) for v in offset]})
        self.ctx.event(self.path, "lifted", crate=target)
        self.feedback_message = f"carrying crate {target}"
        return Status.SUCCESS


class _LazyPlace:
    """A `place` parameter resolved when first needed (only an empty stack needs it), so a
    world without that place is an error only for a mission that uses it."""

    def __init__(self, leaf: Leaf):
        self.leaf = leaf
        self._value = None

    def get(self):
        if self._value is None:
            from .motion import resolve_pose
            self._value = resolve_pose(self.leaf.ctx, self.leaf.params["place"], self.leaf.path)
        return self._value


#: A crate whose estimate stands this close [m] to the stack place is part of the stack: the
#: course's own set-up has its bottom crate there from the start.
AT_PLACE_M = 0.10


def stacked_ids(leaf: Leaf, place, stack_role: str = "stack") -> list[int]:
    """The crates in the stack, bottom first as far as known: those the mission placed (role
    `stack_role`), after those it found standing at the stack `place` (within AT_PLACE_M; a
    world without that place has none). The carried crate (role `carried`, where the leaf has
    it) is never one of them."""
    stack = list(leaf.read(stack_role) or [])
    crates = leaf.read("crates") or {}
    carried = (leaf.read("carried") or {}).get("id") if "carried" in leaf.keys else None
    from .motion import MissionSetupError
    try:
        p = place.get() if isinstance(place, _LazyPlace) else place
    except MissionSetupError:           # no such place in this world: only the role counts
        p = None
    found = []
    if p is not None:
        found = sorted((k for k, c in crates.items()
                        if k not in stack and k != carried and math.hypot(c.x - p[0], c.y - p[1]) <= AT_PLACE_M),
                       key=lambda k: crates[k].last_seen)
    return found + [k for k in stack if k != carried]


@node("stack_complete", params=(
    Param("count", "int", None, "", "crates the arena holds, when known (null: until the search is over)",
          minimum=1),
    Param("place", "pose", "stack", "m, rad", "the stack's place: crates standing there are in the stack")),
    reads={"crates": "/crates"}, optional_reads={"stack": "/stack", "carried": "/carried",
                                                 "exhausted": "/search_exhausted"},
    doc="Condition: SUCCESS when every crate known is in the stack and all `count` of them are (or the "
        "search for more is over).")
class StackComplete(Leaf):
    """Condition: SUCCESS when every crate known (role `crates`) is in the stack (see
    `stacked_ids`), the stack holds one at least, and either `count` crates are in it or, with
    `count` null (the arena's crate count unknown), the search is over (role `exhausted`: the
    lookout found nothing left to look at); or when the stack is as tall as the robot's fork can
    build (`ForkliftConfig.stack_capacity`: the next crate would have to go higher than the fork
    reaches). FAILURE otherwise, saying what is missing."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.place = _LazyPlace(self)

    def update(self) -> Status:
        crates = self.read("crates") or {}
        stack = stacked_ids(self, self.place)
        carried = (self.read("carried") or {}).get("id")
        loose = sorted(k for k in crates if k not in stack)
        count = self.params["count"]
        if not stack:
            return self.fail("no crate in the stack yet")
        cfg = self.ctx.robot.forklift_config if self.ctx.robot is not None else None
        capacity = cfg.stack_capacity if cfg is not None else None
        if capacity is not None and len(stack) >= capacity:
            self.feedback_message = (f"the stack is as tall as the fork can build: {len(stack)} crates "  # type: ignore[union-attr]  # capacity is set only with cfg
                                     f"(level {len(stack)} would need the fork at "
                                     f"{len(stack) * cfg.crate_height + cfg.stack_clearance:.2f} m, it reaches "  # type: ignore[union-attr]  # capacity is set only with cfg
                                     f"{cfg.max_height:.2f} m)" + (f"; {len(loose)} left beside it" if loose else ""))
            return Status.SUCCESS
        if loose:
            return self.fail(f"crate{'s' if len(loose) > 1 else ''} {', '.join(map(str, loose))} not in the stack"
                             + (" (carried)" if loose == [carried] else ""))
        if count is not None:
            if len(stack) < count:
                return self.fail(f"{len(stack)} of {count} crates in the stack")
        elif not self.read("exhausted"):
            return self.fail(f"{len(stack)} crates in the stack; still looking for others")
        self.feedback_message = f"every crate known is in the stack: {stack}"
        return Status.SUCCESS


def stack_target(leaf: Leaf, place):
    """Where the next crate goes: (x, y, theta) of the stack's best-known crate estimate (see
    `_stack_top`) or, with an empty stack, the `place`. None when unknown. theta is the
    heading of the face the robot sets the crate on from (it faces -theta). On a crate that is
    its pallet face: the robot's chassis reaches over the bottom crate's footprint as the crate
    on the tines comes over the stack, which only its pallet lets it do (from another face it
    pushes the stack). On the floor place any heading does: the direction from the place to the
    robot, so the robot need not drive around it."""
    top = _stack_top(leaf, place)
    if top is None:
        return None
    x, y, theta, on_crate = top
    if on_crate:
        return (x, y, theta)
    pose = leaf.read("pose")
    return (x, y, math.atan2(pose.y - y, pose.x - x) if pose is not None else theta)


#: With an empty stack, the headings crate_approach tries around the floor place [rad]: the
#: robot's side first, then turning away from it either way in these steps.
FLOOR_SIDE_STEP = math.pi / 8


def stack_sides(leaf: Leaf, place) -> list[tuple[float, float, float]]:
    """The `stack_target`s to approach the stack from, the first choice first. On a crate, one:
    its pallet face (see `stack_target`). On the floor place, the robot's side, then every
    FLOOR_SIDE_STEP round either way: the first crate's heading there decides the stack's
    pallet face for good. Empty when the stack's crates have no estimate."""
    top = _stack_top(leaf, place)
    if top is None:
        return []
    x, y, theta, on_crate = top
    if on_crate:
        return [(x, y, theta)]
    pose = leaf.read("pose")
    bearing = math.atan2(pose.y - y, pose.x - x) if pose is not None else theta
    steps = round(math.pi / FLOOR_SIDE_STEP)
    turns = [0] + [j * sign for j in range(1, steps + 1) for sign in (1, -1)][:2 * steps - 1]
    return [(x, y, math.remainder(bearing + j * FLOOR_SIDE_STEP, 2 * math.pi)) for j in turns]


def _stack_top(leaf: Leaf, place):
    """(x, y, theta, on_crate) of what the next crate goes on: the estimate of the stack's crate
    known best now (they share one footprint and, placed from its pallet side, one pallet
    heading) with its pallet heading (on_crate True), or the floor place with its own heading
    (False); None when the stack's crates have no estimate. Not the one seen last: a single
    sighting from afar, a tag's pose flipped, once sent the robot to the stack's far side."""
    stack = stacked_ids(leaf, place)
    crates = leaf.read("crates") or {}
    known = [crates[k] for k in stack if k in crates]
    if stack:
        if not known:
            return None
        now = leaf.ctx.now() if leaf.ctx.clock is not None else max(c.last_seen for c in known)
        best = min(known, key=lambda c: _spread(c, now))
        return (best.x, best.y, best.theta, True)
    place = place.get() if isinstance(place, _LazyPlace) else place
    return (place[0], place[1], place[2] if len(place) > 2 else 0.0, False)


def _spread(crate, now: float) -> float:
    """The variance [m^2] of a crate estimate's position at `now` [s]: its covariance grown by
    the tracker's drift since it was last seen (`CrateTracker.predicted_covariance`, default
    noise); without a covariance, the time since (freshest first)."""
    if getattr(crate, "covariance", None) is None:
        return max(now - crate.last_seen, 0.0)
    from botlab.plugins.vision.tracking import CrateTracker
    p = CrateTracker().predicted_covariance(crate, now)
    return float(p[0, 0] + p[1, 1])


def place_pose(target, offset, back: float = 0.0):
    """The robot pose that holds a crate carried at `offset` right over `target` (x, y, theta:
    the robot faces the target's pallet side), moved `back` [m] away along the approach."""
    tx, ty, tth = target
    phi = math.remainder(tth + math.pi, 2 * math.pi)
    c, s = math.cos(phi), math.sin(phi)
    ox, oy = offset[0] + back, offset[1]
    return (tx - (c * ox - s * oy), ty - (s * ox + c * oy), phi)


@node("place_on", params=(
    Param("place", "pose", "stack", "m, rad", "where the stack starts when it is empty (a place or [x, y])"),
    Param("standoff", "float", 0.15, "m", "straight final approach length", minimum=0.0, maximum=1.0),
    Param("tolerance", "float", 0.008, "m", "position tolerance over the stack", minimum=0.001),
    Param("angle_tolerance", "float", 0.03, "rad", "heading tolerance", minimum=0.001),
    Param("max_speed", "float", 0.12, "m/s", "approach speed", minimum=0.01, maximum=0.5),
    Param("timeout", "float", 40.0, "s", "fail when not placed by then", minimum=0.0)),
    reads={"crates": "/crates", "pose": "/pose", "carried": "/carried", "stack": "/stack"},
    writes={"stack": "/stack", "carried": "/carried"},
    doc="Carry the crate over the stack (or the floor place) and lower it until it rests; appends it "
        "to the stack.")
class PlaceOn(DrivingLeaf):
    """Set the carried crate down on the stack (role `stack`: tag ids bottom first) or, when the
    stack is empty, on the floor at `place`: raise the fork clear of the stack, drive to a pose
    `standoff` [m] short of it, then in until the crate is over the stack's centre, and lower
    until the crate rests (the fork no longer bears it). SUCCESS appends the crate to the stack;
    FAILURE with the reason (not aligned in time, nothing under the crate, nothing carried)."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.place = _LazyPlace(self)

    def initialise(self) -> None:
        from botlab.plugins.control import GoToPoseController, GoToPoseParams, MotionLimits
        self._t0 = self.ctx.now()
        self._phase = "clear"
        self._error = None
        self._goal = None
        self._fixed_target = None
        p = self.params
        self._controller = GoToPoseController(None, GoToPoseParams(
            d_end_crit=p["tolerance"], angle_end_crit=p["angle_tolerance"],
            limits=MotionLimits(max_vx=p["max_speed"], max_wz=1.2)))
        carried = self.read("carried")
        self._level = len(stacked_ids(self, self.place))
        self._carried = carried
        cfg = self.robot.forklift_config
        try:
            clear = max(cfg.height_of("carry"), cfg.height_of(f"stack_{self._level}") if self._level else 0.0)
            self._clear_height = clear
            self._rest_height = cfg.check(self._level * cfg.crate_height, what=f"stack level {self._level}")
            self.robot.set_forklift(clear)
        except hal.HalError as e:
            self._error = str(e)

    def _target(self):
        if self._fixed_target is None and not stacked_ids(self, self.place):
            self._fixed_target = stack_target(self, self.place)   # the floor place: decide once
        return self._fixed_target or stack_target(self, self.place)

    def update(self) -> Status:
        from .motion import MissionSetupError
        try:
            return self._update()
        except MissionSetupError as e:                  # an empty stack and no such place
            self.robot.stop()
            return self.fail(str(e))

    def _update(self) -> Status:
        if self._error:
            return self.fail(self._error)
        if not self._carried:
            return self.fail("nothing carried (role carried is empty): lift a crate first")
        pose, state = self.read("pose"), self.robot.forklift()
        if pose is None:
            return self.fail(f"no pose on {self.keys['pose']}")
        if self.ctx.now() - self._t0 > self.params["timeout"]:
            self.robot.stop()
            return self.fail(f"crate {self._carried['id']} not placed after {self.params['timeout']:g} s "
                             f"(phase {self._phase})")
        if self._phase == "clear":
            if state is not None and state.height >= self._clear_height - 0.005:
                self._phase = "approach"
            self.feedback_message = f"raising the crate clear of level {self._level}"
            return Status.RUNNING
        if self._phase in ("approach", "in"):
            target = self._target()
            if target is None:
                return self.fail("the stack's crates have no estimate")
            back = self.params["standoff"] if self._phase == "approach" else 0.0
            goal = place_pose(target, carried_offset(self._carried), back)
            if self._goal is None or math.hypot(goal[0] - self._goal[0], goal[1] - self._goal[1]) > 0.005:
                self._goal = goal
                self._controller.reset(goal)
            vx, wz = self._controller.command((pose.x, pose.y, pose.theta), self.robot.info.period)
            if self._phase == "in":
                vx = min(vx, 0.06)
            self.feedback_message = f"{self._phase} to ({goal[0]:.3f}, {goal[1]:.3f}): {self._controller.status}"
            if self.send(vx, wz, self._controller) == Status.SUCCESS:
                self._phase = "in" if self._phase == "approach" else "lower"
                self._goal = None
                if self._phase == "lower":
                    self.robot.set_forklift(self._rest_height)
            return Status.RUNNING
        # Lowering: the crate rests once the fork no longer bears it.
        if state is not None and state.loaded is False:
            stack = list(self.read("stack") or [])
            stack.append(self._carried["id"])
            self.write("stack", stack)
            self.write("carried", None)
            self.ctx.event(self.path, "placed", crate=self._carried["id"], level=self._level)
            self.feedback_message = f"crate {self._carried['id']} placed at level {self._level}"
            return Status.SUCCESS
        if state is not None and abs(state.height - self._rest_height) <= 0.003:
            if state.loaded is None:                   # the hardware cannot tell: trust the height
                stack = list(self.read("stack") or [])
                self.write("stack", stack + [self._carried["id"]])
                self.write("carried", None)
                return Status.SUCCESS
            self.robot.set_forklift(self._clear_height)
            self.ctx.event(self.path, "place_missed", crate=self._carried["id"], level=self._level)
            return self.fail(f"crate {self._carried['id']} did not come to rest at level {self._level}: "
                             f"the stack is not under it")
        self.feedback_message = f"lowering to {self._rest_height:.3f} m"
        return Status.RUNNING

"""Small leaves every mission needs: wait, stop, log, blackboard writes and checks, fixed results."""

from __future__ import annotations

import math

from py_trees.common import Status

from ..specs import REQUIRED, Param, node
from .base import Leaf
from .params import POSE_IN

#: check_blackboard's comparisons, by the name a mission gives in `op:`.
CHECK_OPS = {"==": lambda a, b: a == b, "!=": lambda a, b: a != b, "<": lambda a, b: a < b,
             "<=": lambda a, b: a <= b, ">": lambda a, b: a > b, ">=": lambda a, b: a >= b,
             "exists": lambda a, b: a is not None}


@node("wait", params=(Param("duration", "float", REQUIRED, "s", "robot time to wait", minimum=0.0),),
      doc="RUNNING for `duration` seconds of robot time, then SUCCESS.")
class Wait(Leaf):
    """RUNNING for `duration` seconds of robot time, then SUCCESS."""

    def initialise(self) -> None:
        self._start = self.ctx.now()

    def update(self) -> Status:
        elapsed = self.ctx.now() - self._start
        self.feedback_message = f"{elapsed:.2f} / {self.params['duration']:g} s"
        return Status.SUCCESS if elapsed >= self.params["duration"] else Status.RUNNING


@node("stop", params=(Param("wait_still", "bool", True, "", "wait until the robot is still"),),
      doc="Command zero velocity (and wait until the wheels are still).")
class Stop(Leaf):
    """Command zero velocity; SUCCESS once the measured speed is below `settle` (or at once)."""

    def update(self) -> Status:
        self.robot.stop()
        v = self.robot.velocity()
        if not self.params["wait_still"] or v is None:
            return Status.SUCCESS
        still = abs(v.vx) < 0.01 and abs(v.wz) < 0.05
        return Status.SUCCESS if still else Status.RUNNING


@node("log", params=(Param("message", "str", REQUIRED, "", "text for the run's log"),),
      doc="Record a message in the run's log.")
class Log(Leaf):
    """Record a message (with robot time) in the run's log, then SUCCESS."""

    def update(self) -> Status:
        self.ctx.log.append({"t": round(self.ctx.now(), 4), "node": self.path, "message": self.params["message"]})
        self.feedback_message = self.params["message"]
        return Status.SUCCESS


@node("set_blackboard", params=(
    Param("key", "key", REQUIRED, "", "blackboard key"), Param("value", "any", REQUIRED, "", "value to write")),
    doc="Write a value to the blackboard.")
class SetBlackboard(Leaf):
    """Write `value` to the blackboard key `key`, then SUCCESS."""

    def update(self) -> Status:
        self.ctx.blackboard.set(self.params["key"], self.params["value"])
        return Status.SUCCESS


@node("check_blackboard", params=(
    Param("key", "key", REQUIRED, "", "blackboard key"),
    Param("op", "str", "==", "", "comparison", choices=tuple(CHECK_OPS)),
    Param("value", "any", None, "", "value to compare with")),
    doc="Condition on a blackboard value: SUCCESS when `key op value` holds.")
class CheckBlackboard(Leaf):
    """SUCCESS if the value at `key` compares true against `value` with `op`, else FAILURE."""

    OPS = CHECK_OPS

    def update(self) -> Status:
        value = self.ctx.blackboard.get(self.params["key"])
        op = self.params["op"]
        try:
            ok = self.OPS[op](value, self.params["value"])
        except TypeError:
            ok = False
        self.feedback_message = f"{self.params['key']} = {value!r} {op} {self.params['value']!r}: {ok}"
        return Status.SUCCESS if ok else Status.FAILURE


@node("result", params=(
    Param("status", "str", REQUIRED, "", "the status to return", choices=("success", "failure", "running")),),
    doc="Always return `status` (tests, placeholders).")
class Result(Leaf):
    """Always the configured status (success, failure or running): for tests and stubs of plans."""

    STATUSES = {"success": Status.SUCCESS, "failure": Status.FAILURE, "running": Status.RUNNING}

    def update(self) -> Status:
        return self.STATUSES[self.params["status"]]


@node("at_pose", params=(
    Param("goal", "pose", REQUIRED, "m, rad", "the pose to be at"),
    Param("tolerance", "float", 0.05, "m", "distance tolerance", minimum=0.0),
    Param("angle_tolerance", "float", 0.1, "rad", "heading tolerance (when the goal has a heading)", minimum=0.0)),
    reads=POSE_IN, doc="Condition: SUCCESS when the pose estimate is within tolerance of `goal`.")
class AtPose(Leaf):
    """Condition: SUCCESS if the pose on the blackboard is within `tolerance` [m] of `goal`
    (and within `angle_tolerance` [rad] of its heading when the goal has one), else FAILURE."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        from .motion import resolve_pose
        self.goal = resolve_pose(self.ctx, self.params["goal"], self.path)

    def update(self) -> Status:
        pose = self.read("pose")
        if pose is None:
            return self.fail(f"no pose on {self.keys['pose']} yet")
        goal = self.goal
        d = math.hypot(goal[0] - pose.x, goal[1] - pose.y)
        ok = d <= self.params["tolerance"]
        if ok and len(goal) == 3 and goal[2] is not None:
            ok = abs(math.remainder(goal[2] - pose.theta, 2 * math.pi)) <= self.params["angle_tolerance"]
        self.feedback_message = f"{d:.3f} m from goal"
        return Status.SUCCESS if ok else Status.FAILURE

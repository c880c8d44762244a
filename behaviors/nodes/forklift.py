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

import hal

from .base import DrivingLeaf, Leaf


class SetFork(Leaf):
    """Move the fork to `height` (m or a name) and wait until it is within `tolerance` [m]."""

    default_height = None

    def initialise(self) -> None:
        self._start = self.ctx.now()
        self._target = None
        height = self.params.get("height", self.default_height)
        try:
            self.robot.set_forklift(height)
            self._target = self.robot.forklift_config.height_of(height)
        except hal.HalError as e:
            self._error = str(e)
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


class RaiseFork(SetFork):
    default_height = "carry"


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


class InsertFork(_Straight):
    sign = 1.0


class BackOff(_Straight):
    sign = -1.0

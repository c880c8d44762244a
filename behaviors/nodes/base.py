"""What every botlab node shares: the run context, the per-run blackboard, the leaf base class.

Lifecycle of a botlab leaf (the py_trees one, with what belongs where):

* `__init__(build)`: when the mission is loaded. Store parameters; touch no hardware, no robot
  (a tree must build, render and validate with no robot attached).
* `setup(context=...)`: once, when the runner calls `tree.setup(context=...)`. Take the
  robot, the clock, the blackboard and plugin instances from the context here.
* `initialise()`: each time the node starts (first tick after being idle or interrupted).
* `update()`: every tick while running; return SUCCESS, FAILURE or RUNNING and set
  `self.feedback_message`. Raise only for programming or configuration errors.
* `terminate(new_status)`: when the node finishes or is interrupted; stop what it started
  (for example the wheels) here.
"""

from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field
from typing import Any

import py_trees
from py_trees.common import Status

from botlab.hal.robot import Clock
from botlab.hal.safety import SafetyWrapper


class Blackboard:
    """The per-run blackboard: a plain mapping of key -> value, created for each run and
    dropped with it (py_trees' own blackboard is process-global and leaks between runs).

    Keys are absolute paths such as `/pose`. Writes are counted so the trace can record only
    what changed.
    """

    def __init__(self):
        self._data: dict[str, Any] = {}
        self.version: dict[str, int] = {}

    def get(self, key: str, default: Any = None) -> Any:
        return self._data.get(key, default)

    def __contains__(self, key: str) -> bool:
        return key in self._data

    def set(self, key: str, value: Any) -> None:
        self._data[key] = value
        self.version[key] = self.version.get(key, 0) + 1

    def keys(self):
        return self._data.keys()


@dataclass
class RunContext:
    """What the runner hands every node at setup: robot (the safety-wrapped HAL robot, or None
    when only building), clock, blackboard, plugin instances by name, the world's named places
    (sim) and the mission's parameters."""

    robot: SafetyWrapper | None = None
    clock: Clock | None = None
    blackboard: Blackboard = field(default_factory=Blackboard)
    #: The mission's plugin instances by name (what each `PluginSpec.factory` built: a planner,
    #: a SLAM, a controller, ... of no common base class).
    plugins: dict[str, Any] = field(default_factory=dict)
    places: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)
    log: list = field(default_factory=list)
    events: list = field(default_factory=list)
    seed: int | None = 0
    #: The near field: a `plugins.control.ScanGuard` the runner feeds every tick (`feed_near_field`),
    #: so what came nearer than the lidar's minimum range while no guarded node ran is still
    #: known to the next one. None until the first tick with a robot, and in a tree where no
    #: node has its scan guard on (`guarded`: set by such a node at setup).
    near_field: Any = None
    guarded: bool = False

    def feed_near_field(self) -> None:
        """Move the near field by the robot's measured motion over the step just made and feed
        it the latest scan (once per tick, before the tree ticks; ~60 us, so only in a tree
        with a guarded node)."""
        robot = self.robot
        if robot is None or not self.guarded:
            return
        info = robot.info
        if self.near_field is None:
            from botlab.plugins.control import ScanGuard, ScanGuardParams
            self.near_field = ScanGuard(ScanGuardParams(body_radius=info.body_radius))
        twist = robot.velocity()
        if twist is not None:
            self.near_field.coast(twist.vx, twist.wz, info.period)
        self.near_field.observe_scan(robot.scan(), self.now(), info.lidar_offset,
                                     twist.vx if twist is not None else 0.0)

    def rng(self, name: str):
        """A random generator of its own for `name`, derived from the run's seed (so adding a
        node does not change the draws of another)."""
        import zlib
        import numpy as np
        return np.random.default_rng(np.random.SeedSequence([self.seed or 0, zlib.crc32(name.encode())]))

    def event(self, node: str, kind: str, **data) -> None:
        """Record something that happened (a waypoint reached, a path started). The runner
        stamps each event with the robot time and, in sim, the true pose at that tick."""
        self.events.append({"t": round(self.now(), 4), "node": node, "kind": kind, **data})

    def now(self) -> float:
        """Robot time [s] (sim time in sim)."""
        return self.clock.now() if self.clock is not None else 0.0


@dataclass
class NodeBuild:
    """Everything a node factory needs: name, resolved parameters, blackboard keys by role,
    built children, and its path in the tree (for messages)."""

    name: str
    type: str
    params: dict
    keys: dict
    children: list
    path: str
    robot_defaults: dict = field(default_factory=dict)   # param -> RobotDefault, left at the robot's
    plugin_defaults: dict = field(default_factory=dict)  # plugin choice -> (PluginSpec, params) of its built-in


class Leaf(py_trees.behaviour.Behaviour):
    """Base of botlab leaves: parameters from the build, context at setup, time accounting."""

    def __init__(self, build: NodeBuild):
        super().__init__(name=build.name)
        self.params = build.params
        self.keys = build.keys
        self.path = build.path
        self.robot_defaults = build.robot_defaults
        self.plugin_defaults = build.plugin_defaults
        # None until setup(context=...); update() and the helpers below run only after it, so
        # they take it as set (mypy cannot follow py_trees' setup-before-tick lifecycle).
        self.ctx: RunContext = None  # type: ignore[assignment]  # set in setup(), before any tick
        self.time_spent = 0.0       # wall seconds spent in update() [s]

    def setup(self, **kwargs) -> None:
        self.ctx = kwargs.get("context")  # type: ignore[assignment]  # None when set up with no context (a tree only built)
        robot = self.ctx.robot if self.ctx is not None else None
        if robot is not None:
            # Parameters left at the robot's default take the connected robot's figures (the
            # loader resolved them from the robot the mission names; --backend may differ).
            for name, default in self.robot_defaults.items():
                self.params[name] = default.resolve(robot.info.footprint)

    def tick(self):
        t0 = time.perf_counter()
        yield from super().tick()
        self.time_spent += time.perf_counter() - t0

    # --- helpers for subclasses -----------------------------------------------------------
    def read(self, role: str, default: Any = None) -> Any:
        return self.ctx.blackboard.get(self.keys[role], default)

    def write(self, role: str, value: Any) -> None:
        self.ctx.blackboard.set(self.keys[role], value)

    def plugin(self, choice: str):
        """The plugin the node's parameter `choice` chose (a `specs.PluginChoice`): the mission's
        instance of that name, or, when the mission declares none of its kind, the built-in one,
        built here for this node with its defaults (as the loader resolved them)."""
        name = self.params.get(choice)
        if name is not None:
            return self.ctx.plugins[name]
        if choice not in self.plugin_defaults:
            raise RuntimeError(f"{self.path}: no plugin for '{choice}' (the node was built without the loader)")
        spec, params = self.plugin_defaults[choice]
        kwargs = dict(params)
        if "rng" in inspect.signature(spec.factory).parameters:
            kwargs["rng"] = self.ctx.rng(f"{self.path}.{choice}")
        return spec.factory(**kwargs)

    @property
    def robot(self) -> SafetyWrapper:
        # None only in a tree built with no robot, which is rendered and validated, not ticked
        # (a node that may run without one checks `self.robot is None`).
        return self.ctx.robot  # type: ignore[return-value]  # see above

    def fail(self, message: str) -> Status:
        self.feedback_message = message
        return Status.FAILURE


class DrivingLeaf(Leaf):
    """A leaf that commands the wheels: the robot's drive command, sent each tick, and the stop
    when it finishes or is interrupted (a latched command would keep the wheels turning)."""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        if self.ctx is not None and self.params.get("scan_guard", False):
            self.ctx.guarded = True                 # the runner keeps the near field for it

    def scan_guard(self):
        """The node's `ScanGuard` (plugins.control.scan_guard) when its `scan_guard` parameter is
        on, fed with the robot's latest scan in the robot frame; None when off (docking nodes
        never use it: they drive the fork into what is in front of them)."""
        if not self.params.get("scan_guard", False) or self.robot is None:
            return None
        guard = getattr(self, "_scan_guard", None)
        info = self.robot.info
        if guard is None:
            from botlab.plugins.control import ScanGuard, ScanGuardParams
            guard = self._scan_guard = ScanGuard(ScanGuardParams(
                body_radius=info.body_radius, margin=self.params.get("guard_margin", ScanGuardParams.margin),
                decel=self.params.get("max_accel", ScanGuardParams.decel),
                latency=info.response_lag if info.response_lag is not None else ScanGuardParams.latency))
        guard.carry(self._carried_load())
        twist = self.robot.velocity()
        self._guard_motion = None if twist is None else (twist.vx, twist.wz)
        speed = twist.vx if twist is not None else self.robot.last_command[0]
        guard.observe_scan(self.robot.scan(), self.ctx.now(), info.lidar_offset, speed, near=self.ctx.near_field)
        return guard

    def _carried_load(self):
        """The crate on the tines (role `carried`, where the node reads it) as the guard's
        `Load`: it is part of the body while carried. None when nothing is carried."""
        carried = self.read("carried") if "carried" in self.keys else None
        if not carried or self.robot.forklift().loaded is False:    # a crate let go without place_on
            return None
        from botlab.plugins.control import Load
        from .params import CRATE_SIZE
        return Load.box(tuple(carried["offset"]), 0.5 * carried.get("size", CRATE_SIZE))

    def guarded(self, vx: float, wz: float) -> tuple[float, float]:
        """(vx, wz) as the scan guard lets them through (unchanged when it is off)."""
        guard = self.scan_guard()
        if guard is None:
            return vx, wz
        out = guard.limit(vx, wz, self.robot.info.period, moving=getattr(self, "_guard_motion", None))
        if guard.blocked and not getattr(self, "_guard_was_blocked", False):
            self.ctx.event(self.path, "scan_guard_stop", room_m=round(guard.room, 4), vx=round(vx, 4),
                           by=guard.nearest_in_way(vx))
        self._guard_was_blocked = guard.blocked
        return out

    def send(self, vx: float, wz: float, controller) -> Status:
        """Drive (vx [m/s], wz [rad/s]) through the scan guard (when on); SUCCESS (and stop) once
        `controller` is done."""
        vx, wz = self.guarded(vx, wz)
        self.robot.drive(vx, wz)
        self.feedback_message = controller.status
        if controller.done:
            self.robot.stop()
            return Status.SUCCESS
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.ctx is not None and self.robot is not None:
            self.robot.stop()

"""hal: the robot contract (messages, `Robot`, the safety wrapper) and its backends.

    from botlab import hal
    with hal.connect("sim", world="drive_maze", seed=1) as robot:
        robot.drive(0.2, 0.0)
        robot.step()

`hal.connect(backend, **options)` builds the backend, wraps it in `SafetyWrapper` and connects
it. `hal.make(...)` does the same without connecting. `hal.footprint(backend, **options)` says
how big the robot is and what clearance its paths keep by default, before anything is built.
Backends load lazily, so importing `hal.messages` (all that plugins may use) pulls in no
simulator and no serial port.
"""

from __future__ import annotations

import difflib
import importlib

from .messages import Footprint, Limits
from .robot import Clock, HalError, NotConnectedError, NotSupportedError, Robot, SimExtras, UnknownOptionError, WallClock
from .safety import SafetyWrapper

#: Backend name -> "module:Class", imported on first use.
BACKENDS = {
    "sim": "botlab.hal.backends.sim:SimRobot",
    "replay": "botlab.hal.backends.replay:ReplayRobot",
    "mbot": "botlab.hal.backends.mbot:MbotRobot",
}


def backend_names() -> list[str]:
    return sorted(BACKENDS)


def _backend_class(backend: str) -> type[Robot]:
    if backend not in BACKENDS:
        hint = difflib.get_close_matches(str(backend), BACKENDS, n=1)
        suggestion = f" (did you mean '{hint[0]}'?)" if hint else ""
        raise HalError(f"unknown robot backend '{backend}'{suggestion}; backends: {', '.join(backend_names())}")
    module_name, class_name = BACKENDS[backend].split(":")
    return getattr(importlib.import_module(module_name), class_name)


def make(backend: str, limits: Limits | None = None, watchdog: bool | None = None, **options) -> SafetyWrapper:
    """The backend `backend` built with `options`, inside the safety wrapper, not yet connected."""
    return SafetyWrapper(_backend_class(backend)(**options), limits=limits, watchdog=watchdog)


def footprint(backend: str, **options) -> Footprint:
    """The footprint (body radius, clearance margin [m]) of the robot `backend` drives with
    `options`, without building or connecting anything (see `Robot.footprint`)."""
    return _backend_class(backend).footprint(**options)


def connect(backend: str, limits: Limits | None = None, watchdog: bool | None = None, **options) -> SafetyWrapper:
    """A connected robot: `make(...)` then `connect()`. Use it as a context manager."""
    robot = make(backend, limits=limits, watchdog=watchdog, **options)
    robot.connect()
    return robot


def check_backend(robot: Robot, close: bool = True, raise_on_failure: bool = True):
    """Run the conformance checks on a connected robot (see `hal.checks`)."""
    from .checks import check_backend as _check
    return _check(robot, close=close, raise_on_failure=raise_on_failure)


__all__ = ["BACKENDS", "Clock", "Footprint", "HalError", "Limits", "NotConnectedError", "NotSupportedError", "Robot", "SimExtras",
           "SafetyWrapper", "UnknownOptionError", "WallClock", "backend_names", "check_backend", "connect", "footprint", "make"]

"""The safety wrapper every backend runs inside: limits, a stall watchdog, and connect checks.

* Commands are clamped to `Limits` (defaults 0.8 m/s, pi rad/s, duty 1) and non-finite values
  are refused, never passed on.
* Wheel saturation: a body command (vx, wz) that asks a wheel for more than its motor can give
  (`RobotInfo.wheel_limits`, from the calibration the firmware uses: report Table II on the
  MBot Classic) is scaled down, vx and wz by the same factor, so the robot keeps the curvature
  it was asked for and only goes slower. The firmware does not: it clamps each duty on its own,
  and a clamped wheel curves the robot off its line (at 0.8 m/s the right motor of Table II
  saturates near 0.69 m/s). Wheel-rate commands are scaled the same way (their ratio kept).
  `saturated` counts the commands scaled; `last_command` is the (vx, wz) last sent.
* A watchdog thread stops the robot when `step()` has not been called for `stall_timeout`
  seconds of wall time (a mission stuck in heavy work, a debugger stop, a dead loop): the
  firmware's own watchdog only watches timesync, and commands latch, so without this a
  stalled program leaves the robot driving.
* Interrupts: leaving the `with` block for any reason (Ctrl-C included) stops, then closes.
* Any command or reading before `connect()` or after `close()` raises `NotConnectedError`.
* Nothing passes through on its own: the wrapper is the Robot contract (with its `places()`,
  `link_report()` and `sim_extras`); what else one backend has is `inner`'s, by that name.
"""

from __future__ import annotations

import math
import threading
import time

from .messages import Limits
from .robot import HalError, NotConnectedError, Robot, SimExtras


class SafetyWrapper(Robot):
    """Wraps a backend `Robot`; same interface, with the protections of the module docstring."""

    def __init__(self, inner: Robot, limits: Limits | None = None, watchdog: bool | None = None):
        """`watchdog`: None (default) runs it only for backends that move on their own in wall
        time (`info.realtime`); a lock-stepped simulator cannot move between ticks, and a
        wall-time watchdog there would make runs depend on CPU speed."""
        self.inner = inner
        self.limits = limits or Limits()
        self.backend = inner.backend
        self._watchdog = watchdog
        self._last_tick = time.monotonic()
        self._lock = threading.Lock()
        self._stop_event = threading.Event()
        self._thread: threading.Thread | None = None
        self.stalls = 0            # times the watchdog stopped the robot
        self.clamped = 0           # commands that were clamped to the limits
        self.saturated = 0         # commands scaled into the wheel limits
        self.last_command = (0.0, 0.0)   # the last body command sent (vx [m/s], wz [rad/s])
        self._wheels = None        # (WheelLimits, base_radius [m], wheel_radius [m]) once connected
        self._forklift = None      # the fork's ForkliftConfig, read from the backend on first use

    # --- lifecycle ------------------------------------------------------------------------
    def connect(self) -> None:
        if self.inner.connected:
            return
        self.inner.connect()
        self._last_tick = time.monotonic()
        info = self.inner.info
        limits = getattr(info, "wheel_limits", None)
        self._wheels = (limits, info.base_radius, info.wheel_radius) if (
            limits is not None and self.limits.scale_to_wheels) else None
        enabled = self.inner.info.realtime if self._watchdog is None else self._watchdog
        if enabled and self.limits.stall_timeout > 0:
            self._stop_event.clear()
            self._thread = threading.Thread(target=self._watch, name="hal-watchdog", daemon=True)
            self._thread.start()

    def close(self) -> None:
        self._stop_event.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self._thread = None
        if self.inner.connected:
            with self._lock:
                try:
                    self.inner.stop()
                finally:
                    self.inner.close()

    @property
    def connected(self) -> bool:
        return self.inner.connected

    def __exit__(self, *exc) -> None:
        self.close()

    def _watch(self) -> None:
        period = max(self.limits.stall_timeout / 4.0, 0.01)
        tripped = False
        while not self._stop_event.wait(period):
            idle = time.monotonic() - self._last_tick
            if idle > self.limits.stall_timeout and not tripped:
                with self._lock:
                    if self.inner.connected:
                        self.inner.stop()
                self.stalls += 1
                tripped = True
            elif idle <= self.limits.stall_timeout:
                tripped = False

    def _require(self, what: str) -> None:
        if not self.inner.connected:
            raise NotConnectedError(
                f"robot.{what}() on a robot that is not connected: use `with hal.connect(...) as robot:` "
                f"or call robot.connect() first (and not after close())")

    # --- time -----------------------------------------------------------------------------
    @property
    def clock(self):
        return self.inner.clock

    @property
    def info(self):
        return self.inner.info

    def step(self) -> None:
        self._require("step")
        with self._lock:
            self.inner.step()
        self._last_tick = time.monotonic()

    # --- commands -------------------------------------------------------------------------
    def _clamp(self, name: str, value: float, limit: float) -> float:
        value = float(value)
        if not math.isfinite(value):
            raise HalError(f"robot command {name}={value} is not a finite number")
        if abs(value) > limit:
            self.clamped += 1
            return math.copysign(limit, value)
        return value

    def drive(self, vx: float, wz: float) -> None:
        self._require("drive")
        vx = self._clamp("vx", vx, self.limits.max_vx)
        wz = self._clamp("wz", wz, self.limits.max_wz)
        if self._wheels is not None:
            wheels, base, _ = self._wheels
            k = wheels.scale(vx, wz, base)
            if k < 1.0:
                self.saturated += 1
                vx, wz = vx * k, wz * k
        with self._lock:
            self.inner.drive(vx, wz)
        self.last_command = (vx, wz)

    def stop(self) -> None:
        self._require("stop")
        with self._lock:
            self.inner.stop()
        self.last_command = (0.0, 0.0)

    def set_motor_pwm(self, left: float, right: float) -> None:
        self._require("set_motor_pwm")
        m = self.limits.max_duty
        with self._lock:
            self.inner.set_motor_pwm(self._clamp("left", left, m), self._clamp("right", right, m))

    def set_wheel_velocity(self, left: float, right: float) -> None:
        self._require("set_wheel_velocity")
        # The wheel-rate limit that corresponds to max_vx on the Classic's wheels.
        limit = self.limits.max_vx / self.inner.info.wheel_radius
        left, right = self._clamp("left", left, limit), self._clamp("right", right, limit)
        if self._wheels is not None:
            # Wheel frames: the left wheel turns positive forward, the right one negative.
            wheels, base, radius = self._wheels
            vx, wz = radius * (left - right) / 2.0, radius * (-left - right) / (2.0 * base)
            k = wheels.scale(vx, wz, base)
            if k < 1.0:
                self.saturated += 1
                left, right = left * k, right * k
        with self._lock:
            self.inner.set_wheel_velocity(left, right)

    def set_forklift(self, height) -> None:
        """Fork target: a height [m] or a named height (`down`, `carry`, `stack_2`, ...). A height
        outside the fork's travel is refused (ForkliftError), never clamped or passed on."""
        self._require("set_forklift")
        target = self.forklift_config.height_of(height)
        with self._lock:
            self.inner.set_forklift(target)

    @property
    def forklift_config(self):
        """The fork's configuration: from the backend (`info.extras["forklift"]`) or the defaults."""
        if self._forklift is None:
            from .forklift import ForkliftConfig
            spec = dict(self.inner.info.extras.get("forklift") or {}) if self.inner.connected else {}
            self._forklift = ForkliftConfig.from_dict(spec) if spec else ForkliftConfig()
        return self._forklift

    def reset_odometry(self, x: float, y: float, theta: float) -> None:
        self._require("reset_odometry")
        for name, v in (("x", x), ("y", y), ("theta", theta)):
            if not math.isfinite(float(v)):
                raise HalError(f"reset_odometry {name}={v} is not a finite number")
        with self._lock:
            self.inner.reset_odometry(x, y, theta)

    # --- readings -------------------------------------------------------------------------
    def scan(self):
        self._require("scan")
        return self.inner.scan()

    def scans(self):
        self._require("scans")
        return self.inner.scans()

    def odometry(self):
        self._require("odometry")
        return self.inner.odometry()

    def velocity(self):
        self._require("velocity")
        return self.inner.velocity()

    def encoders(self):
        self._require("encoders")
        return self.inner.encoders()

    def imu(self):
        self._require("imu")
        return self.inner.imu()

    def camera(self):
        self._require("camera")
        return self.inner.camera()

    def forklift(self):
        self._require("forklift")
        return self.inner.forklift()

    def ground_truth(self):
        self._require("ground_truth")
        return self.inner.ground_truth()

    # --- what some backends have: explicit, as the contract names it ----------------------
    def places(self) -> dict[str, tuple[float, float, float]]:
        return self.inner.places()

    def link_report(self) -> dict | None:
        return self.inner.link_report()

    @property
    def sim_extras(self) -> SimExtras | None:
        """The simulator's extras (hal.robot.SimExtras), None on other backends. Anything else
        of one backend's own is `inner`'s (the wrapped backend), reached by that name."""
        return self.inner.sim_extras

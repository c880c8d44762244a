"""The forklift on the robot: its servo bus (from the `servos` option) and the thread that moves
the fork towards its target at the configured rate, every `FORK_PERIOD`.

`set_forklift(height)` only sets the target; the loop rate-limits the command
(`ForkliftConfig.rate_limited`), sends it, and reads the height back (servos with feedback) or
takes the command as the height (hobby PWM servos). A servo error stops the loop and is kept in
`error`, which the robot's next step raises.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from ...forklift import ForkliftConfig
from ...messages import ForkliftState
from ...robot import HalError

FORK_PERIOD = 0.05                             # [s] the forklift thread's step


def make_servo_bus(spec):
    """A ServoBus from the `servos` option (an instance, or a dict; see `options`)."""
    from ...mbot import servos as sv
    if spec is None or isinstance(spec, sv.ServoBus):
        return spec
    if not isinstance(spec, dict):
        raise HalError(f"mbot option servos must be a dict or a ServoBus, got {spec!r}")
    spec = dict(spec)
    kind = spec.pop("type", "dynamixel")
    try:
        if kind == "dynamixel":
            model = spec.pop("model", "XL320")
            ids = spec.pop("ids", [1, 2])
            gpio = spec.pop("direction_gpio", 18)
            direction = sv.GpiodDirection(line=int(gpio)) if gpio is not None else None
            return sv.DynamixelBus(spec.pop("port", "/dev/ttyAMA0"), [sv.DynamixelServo(int(i), model) for i in ids],
                                   direction=direction, **spec)
        if kind == "pwm":
            channels = spec.pop("channels", [[0, 0], [0, 1]])
            return sv.PwmServoBus([sv.PwmServo(chip=int(c), channel=int(n)) for c, n in channels], **spec)
    except TypeError as e:
        raise HalError(f"mbot option servos: {e}") from None
    raise HalError(f"mbot option servos.type must be 'dynamixel' or 'pwm', got {kind!r}")


class ForkliftLoop:
    """The fork on `bus` through `config`. Built without I/O; `start()` connects the bus, finds
    the height (or sends the fork down when a servo cannot tell) and starts the thread; `stop()`
    stops the thread (safe twice). The bus is closed by its owner, with the robot's other devices."""

    def __init__(self, bus, config: ForkliftConfig):
        self.bus, self.config = bus, config
        self.error: str | None = None              # the servo error that stopped the loop
        self._fork: Any = None                     # the ForkliftServos, once started
        self._target: float | None = None
        self._cmd: float | None = None
        self._height: float | None = None
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def start(self) -> None:
        from ...mbot.servos import ForkliftServos, ServoError
        try:
            self._fork = ForkliftServos(self.bus, self.config)
            self.bus.connect()
            self.bus.set_torque(True)
            try:
                h = self._fork.height()
            except ServoError:
                h = None                  # a PWM servo that was never commanded: no position known
            cfg = self.config
            if h is None:
                h = float(cfg.heights.get("down", cfg.min_height))
                self._fork.command(h)
            h = min(max(h, cfg.min_height), cfg.max_height)
        except ServoError as e:
            raise HalError(f"forklift servos: {e}") from None
        self._cmd = self._target = self._height = h
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="mbot-forklift", daemon=True)
        self._thread.start()

    def set_target(self, height: float) -> None:
        """Move towards `height` [m] (checked against the configuration: ForkliftError)."""
        h = self.config.check(height)
        with self._lock:
            self._target = h

    def state(self, utime_now) -> ForkliftState:
        """The fork's state, stamped by `utime_now()` [us]."""
        with self._lock:
            height, target, cmd = self._height, self._target, self._cmd
        moving = abs(target - cmd) > 1e-6 or abs(height - cmd) > 0.005  # type: ignore[operator]  # set by start()
        return ForkliftState(utime_now(), float(height), float(target), moving=moving, loaded=None)  # type: ignore[arg-type]  # set by start()

    def stop(self) -> None:
        """Stop the thread (the bus stays open)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None

    def _loop(self) -> None:
        from ...mbot.servos import ServoError
        cfg, last = self.config, time.monotonic()
        while not self._stop.wait(FORK_PERIOD):
            now = time.monotonic()
            dt, last = now - last, now
            try:
                with self._lock:
                    target, cmd = self._target, self._cmd
                if target is not None and cmd is not None and abs(target - cmd) > 1e-9:
                    cmd = cfg.rate_limited(cmd, target, dt)
                    self._fork.command(cmd)
                    with self._lock:
                        self._cmd = cmd
                height = self._fork.height() if self.bus.has_feedback else cmd
                with self._lock:
                    self._height = height
            except ServoError as e:
                self.error = str(e)
                return

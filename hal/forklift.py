"""The forklift's configuration: what the report's team had to calibrate by hand (section II-D,
IV-B), as data.

The MBot forklift is a 4-bar linkage lifted by two servos, one mounted flipped. Missions speak of
fork heights [m] or named heights (`down`, `carry`, `stack_1`, ...); the HAL turns a height into
one angle per servo through the linkage's measured angle <-> height table (interpolated), each
servo's direction and zero offset, and refuses anything outside the fork's travel. A rate limit
keeps a loaded fork from moving fast enough to tip the robot.

    config = ForkliftConfig.from_dict({"heights": {"down": 0.0, "carry": 0.05}, ...})
    config.height_of("stack_2")          # 2 * crate height + clearance [m]
    config.servo_angles(0.05)            # (left, right) [rad], the right one mirrored
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field

import numpy as np

from .robot import HalError


class ForkliftError(HalError):
    """A forklift command or configuration the fork cannot take (out of range, unknown name)."""


@dataclass(frozen=True)
class ServoConfig:
    """One servo: `direction` +1 or -1 (a flipped mount turns the other way), `offset` [rad]
    added after the direction (the horn's zero), and its own travel [rad]."""

    direction: int = 1
    offset: float = 0.0
    min_angle: float = -math.pi / 2
    max_angle: float = math.pi / 2

    def __post_init__(self):
        if self.direction not in (1, -1):
            raise ForkliftError(f"servo direction must be +1 or -1, got {self.direction!r}")
        if not self.min_angle < self.max_angle:
            raise ForkliftError(f"servo needs min_angle < max_angle, got {self.min_angle}, {self.max_angle}")


@dataclass(frozen=True)
class ForkliftConfig:
    """Fork travel [m], the linkage table (linkage angle [rad] -> fork height [m], monotonic),
    the servos, named heights [m], crate height [m] and the clearance [m] above a stack for
    `stack_k`, and the fastest fork speed [m/s] (loaded or not)."""

    min_height: float = 0.0
    max_height: float = 0.35
    linkage_angles: tuple[float, ...] = (0.0, math.pi / 2)
    linkage_heights: tuple[float, ...] = (0.0, 0.35)
    servos: tuple[ServoConfig, ...] = (ServoConfig(direction=1), ServoConfig(direction=-1))
    heights: dict = field(default_factory=lambda: {"down": 0.0, "carry": 0.05, "up": 0.35})
    crate_height: float = 0.15
    stack_clearance: float = 0.02
    max_rate: float = 0.10

    def __post_init__(self):
        if not self.min_height < self.max_height:
            raise ForkliftError(f"forklift needs min_height < max_height, got {self.min_height}, {self.max_height}")
        a, h = np.asarray(self.linkage_angles, float), np.asarray(self.linkage_heights, float)
        if len(a) < 2 or len(a) != len(h):
            raise ForkliftError("the linkage table needs two or more (angle, height) pairs of equal length")
        if not (np.all(np.diff(a) > 0) and np.all(np.diff(h) > 0)):
            raise ForkliftError("the linkage table must rise in both angle and height")
        if self.max_rate <= 0:
            raise ForkliftError(f"max_rate must be > 0 m/s, got {self.max_rate}")
        for name, value in self.heights.items():
            self.check(value, what=f"named height '{name}'")

    @classmethod
    def from_dict(cls, data: dict) -> "ForkliftConfig":
        """From a mapping (a robot's YAML), with servos as dicts; unknown keys are errors."""
        known = {f for f in cls.__dataclass_fields__}
        for key in data:
            if key not in known:
                hint = difflib.get_close_matches(key, known, n=1)
                raise ForkliftError(f"forklift: unknown key '{key}'" + (f" (did you mean '{hint[0]}'?)" if hint else ""))
        values = dict(data)
        if "servos" in values:
            values["servos"] = tuple(ServoConfig(**s) if isinstance(s, dict) else s for s in values["servos"])
        for key in ("linkage_angles", "linkage_heights"):
            if key in values:
                values[key] = tuple(float(v) for v in values[key])
        return cls(**values)

    # --- heights ----------------------------------------------------------------------------
    def check(self, height: float, what: str = "fork height") -> float:
        """`height` [m] if the fork can reach it, else a ForkliftError saying the range."""
        h = float(height)
        if not math.isfinite(h) or h < self.min_height - 1e-9 or h > self.max_height + 1e-9:
            raise ForkliftError(f"{what} {h:g} m is outside the fork's range "
                                f"{self.min_height:g}..{self.max_height:g} m")
        return h

    def height_of(self, name_or_height) -> float:
        """A named height (`down`, `carry`, `stack_k` = k crates + clearance, ...) or a number [m]."""
        if isinstance(name_or_height, (int, float)) and not isinstance(name_or_height, bool):
            return self.check(name_or_height)
        name = str(name_or_height)
        if name in self.heights:
            return float(self.heights[name])
        if name.startswith("stack_") and name[6:].isdigit():
            level = int(name[6:])
            return self.check(level * self.crate_height + self.stack_clearance, what=f"'{name}'")
        names = list(self.heights) + ["stack_1", "stack_2"]
        hint = difflib.get_close_matches(name, names, n=1)
        raise ForkliftError(f"no named fork height '{name}'" + (f" (did you mean '{hint[0]}'?)" if hint else "")
                            + f"; names: {', '.join(self.heights)}, stack_K")

    @property
    def stack_capacity(self) -> int:
        """The most crates a stack built with this fork holds: the floor crate, and every level
        k >= 1 whose `stack_k` (k crates + clearance) the fork reaches (3 for the default 0.35 m
        fork and 0.15 m crates)."""
        k = 1
        while (k * self.crate_height + self.stack_clearance) <= self.max_height + 1e-9:
            k += 1
        return k

    # --- servos -----------------------------------------------------------------------------
    def linkage_angle(self, height: float) -> float:
        """The linkage angle [rad] that puts the fork at `height` [m] (table interpolation)."""
        return float(np.interp(self.check(height), self.linkage_heights, self.linkage_angles))

    def height_at(self, linkage_angle: float) -> float:
        """The fork height [m] at a linkage angle [rad]."""
        return float(np.interp(linkage_angle, self.linkage_angles, self.linkage_heights))

    def servo_angles(self, height: float) -> tuple[float, ...]:
        """One command angle [rad] per servo for `height` [m]: direction and offset applied,
        each within its servo's travel (else a ForkliftError)."""
        a = self.linkage_angle(height)
        out = []
        for i, servo in enumerate(self.servos):
            cmd = servo.direction * a + servo.offset
            if not servo.min_angle - 1e-9 <= cmd <= servo.max_angle + 1e-9:
                raise ForkliftError(f"servo {i} would need {cmd:.3f} rad for {height:g} m, beyond its travel "
                                    f"{servo.min_angle:.3f}..{servo.max_angle:.3f} rad")
            out.append(cmd)
        return tuple(out)

    def height_from_servo_angles(self, angles) -> float:
        """The fork height [m] that servo angles [rad] (one per servo, as read back) put the fork at:
        each servo's direction and offset undone, then the linkage angles averaged (both servos
        turn one linkage, so they differ only by backlash and calibration)."""
        if len(angles) != len(self.servos):
            raise ForkliftError(f"expected {len(self.servos)} servo angles, got {len(angles)}")
        linkage = [(float(a) - s.offset) * s.direction for a, s in zip(angles, self.servos)]
        return self.height_at(sum(linkage) / len(linkage))

    def rate_limited(self, current: float, target: float, dt: float) -> float:
        """The next fork height [m] toward `target` moving at most `max_rate` for `dt` [s]."""
        step = self.max_rate * dt
        return current + max(-step, min(step, target - current))

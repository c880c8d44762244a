"""Go to a point: turn toward it, then drive while steering, then stop inside a tolerance.

A small proportional controller in the spirit of the course's TurnManeuver and
StraightManeuver controllers (turn_pid kp 3.0, fwd_pid kp 1.0), with speed limits and a
slow-down near the goal. Pure: a pose and a goal in, (vx, wz) out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class WaypointParams:
    """Gains and limits. Units in the comments."""

    max_speed: float = 0.3          # [m/s] (the course's low-speed limit)
    max_turn: float = 2.0           # [rad/s]
    k_distance: float = 1.0         # forward gain [1/s]
    k_heading: float = 3.0          # heading gain [1/s]
    turn_in_place: float = 0.6      # heading error above which the robot turns on the spot [rad]
    tolerance: float = 0.05         # goal reached within this distance [m]

    def __post_init__(self):
        for name in ("max_speed", "max_turn", "k_distance", "k_heading", "tolerance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"WaypointParams.{name} must be > 0, got {getattr(self, name)}")


class WaypointController:
    """Stateless but for its parameters: `command(pose, goal)` -> (vx [m/s], wz [rad/s], reached)."""

    def __init__(self, params: WaypointParams | None = None):
        self.params = params or WaypointParams()

    def command(self, pose: tuple[float, float, float], goal: tuple[float, float]) -> tuple[float, float, bool]:
        p = self.params
        x, y, th = pose
        dx, dy = goal[0] - x, goal[1] - y
        dist = math.hypot(dx, dy)
        if dist <= p.tolerance:
            return 0.0, 0.0, True
        err = math.remainder(math.atan2(dy, dx) - th, 2.0 * math.pi)
        wz = max(-p.max_turn, min(p.max_turn, p.k_heading * err))
        if abs(err) > p.turn_in_place:
            return 0.0, wz, False
        vx = min(p.max_speed, p.k_distance * dist) * math.cos(err)
        return vx, wz, False

"""Room to turn on the spot with a load: the crate on the tines swings round the robot's centre.

A crate on the fork sticks out ahead of the body (its far corners about 0.25 m from the MBot's
centre, the chassis' radius is 0.1 m) and hides what is ahead of it from the lidar, so no scan
guard sees what a turn would swing it into: the map is the only witness. A path planned with
the crate's clearance keeps that circle free along the path, but a robot that turns where it
stands now (a re-plan that sets off another way, a path that had to start in a tight place)
may have less. `turn_clear` tests the load's outline, turned about the centre through the
turn, against the map's obstacle distances; `room_to_turn` finds how far to back up, straight
along the heading (where the robot came from, which the lidar saw), to where the turn is clear.

Poses are (x [m], y [m], theta [rad]) in the map frame; the load is in the robot frame.
"""

from __future__ import annotations

import math

import numpy as np

from botlab.hal.messages import wrap_angle

from .pursuit import ObstacleMap
from .scan_guard import Load

#: Angle step of the turned outline [rad]: a far corner 0.25 m out moves 1.25 cm a step, less
#: than any sensible margin, so no obstacle slips between two steps.
SWEEP_STEP = 0.05
#: Spacing of the points along the load's outline [m].
OUTLINE_STEP = 0.01


def outline(load: Load, step: float = OUTLINE_STEP) -> np.ndarray:
    """(N, 2) points [m] along the load's rectangle, in the robot frame, at most `step` apart."""
    xs = np.linspace(load.x_min, load.x_max, max(2, math.ceil((load.x_max - load.x_min) / step) + 1))
    ys = np.linspace(load.y_min, load.y_max, max(2, math.ceil((load.y_max - load.y_min) / step) + 1))
    return np.concatenate([
        np.stack([xs, np.full_like(xs, load.y_min)], 1), np.stack([xs, np.full_like(xs, load.y_max)], 1),
        np.stack([np.full_like(ys, load.x_min), ys], 1), np.stack([np.full_like(ys, load.x_max), ys], 1)])


def turn_clear(load: Load, pose, turn: float, obstacles: ObstacleMap, margin: float) -> bool:
    """True when the load, turned on the spot at `pose` through `turn` [rad] (signed, CCW > 0),
    keeps more than `margin` [m] from every obstacle cell's centre (the distance grid measures to
    cell centres: an obstacle's face may be half a cell nearer, which the margin should cover)."""
    x, y, th = pose
    pts = outline(load)
    angles = th + np.linspace(0.0, turn, max(1, math.ceil(abs(turn) / SWEEP_STEP)) + 1)
    c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
    wx = x + c * pts[:, 0] - s * pts[:, 1]
    wy = y + s * pts[:, 0] + c * pts[:, 1]
    return bool(obstacles.at(wx, wy).min() > margin)


def room_to_turn(load: Load, pose, target, obstacles: ObstacleMap, margin: float, body_radius: float,
                 max_backup: float) -> float | None:
    """How far [m] to back up straight along the heading from `pose` so that the turn to face
    `target` (x, y [m]), the shorter way round, is clear (`turn_clear`): 0.0 when it is where the
    robot stands; None when no place within `max_backup` [m] is, or the way back comes nearer an
    obstacle than `body_radius` + `margin` (or than the robot stands now, if nearer) first: the
    chassis leads when backing up."""
    x, y, th = pose
    step = obstacles.resolution / 2.0
    back = (-math.cos(th), -math.sin(th))

    def distance(px: float, py: float) -> float:
        return float(obstacles.at(np.array([px]), np.array([py]))[0])

    keep = min(body_radius + margin, distance(x, y) - step)
    for k in range(int(max_backup / step) + 1):
        d = k * step
        px, py = x + d * back[0], y + d * back[1]
        if k and distance(px, py) < keep:
            return None
        turn = wrap_angle(math.atan2(target[1] - py, target[0] - px) - th)   # as MotionController turns
        if turn_clear(load, (px, py, th), turn, obstacles, margin):
            return d
    return None

"""Crate tracking: tag sightings fused over time into crate estimates in the map frame.

Each sighting is a tag's pose relative to the robot (x forward, y left [m], the crate's heading
[rad]) with the robot's map pose at that moment; the tracker moves it into the map frame and
fuses it with what it knew of that crate: a per-crate Kalman update with a constant-position
model (a crate stays where it is unless something pushes it) whose process noise lets a moved
crate be followed. A crate not seen for a while is kept, with its covariance growing: a briefly
occluded crate is not forgotten. Estimates carry id, pose, covariance and the time last seen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from botlab.hal.messages import Pose2D


@dataclass
class CrateEstimate:
    """One crate: tag id, map pose (x [m], y [m], theta [rad]), 3x3 covariance, the time it was
    last seen [s], and how many sightings went into it."""

    tag_id: int
    pose: np.ndarray
    covariance: np.ndarray
    last_seen: float
    sightings: int = 1

    @property
    def x(self) -> float:
        return float(self.pose[0])

    @property
    def y(self) -> float:
        return float(self.pose[1])

    @property
    def theta(self) -> float:
        return float(self.pose[2])

    def as_pose2d(self, utime: int = 0) -> Pose2D:
        return Pose2D(utime, self.x, self.y, self.theta)


@dataclass
class CrateTracker:
    """Fuses sightings into `crates` (by tag id). Noise (standard deviations): `sighting_std`
    (x, y [m], theta [rad]) of one sighting at 1 m, growing linearly with the distance;
    `drift_std` (m/s, rad/s) added per second between sightings."""

    sighting_std: tuple = (0.02, 0.02, 0.05)
    drift_std: tuple = (0.01, 0.01, 0.02)
    #: A sighting this far [m] from the estimate, and beyond `jump_sigmas` of its spread, means
    #: the crate was moved (carried, stacked, knocked): the estimate restarts from the sighting.
    jump_distance: float = 0.10
    jump_sigmas: float = 4.0
    crates: dict = field(default_factory=dict)

    def observe(self, tag_id: int, relative: tuple[float, float, float], robot_pose, t: float) -> CrateEstimate:
        """Fuse one sighting: `relative` (x forward, y left [m], heading [rad]) of the crate in
        the robot frame, `robot_pose` (Pose2D or (x, y, theta)) in the map, `t` [s]."""
        z = _to_map(relative, robot_pose)
        scale = max(math.hypot(relative[0], relative[1]), 0.2)
        r = np.diag((np.asarray(self.sighting_std) * scale) ** 2)
        est = self.crates.get(tag_id)
        if est is None:
            est = CrateEstimate(tag_id, z, r, t)
            self.crates[tag_id] = est
            return est
        p = self.predicted_covariance(est, t)
        innovation = z - est.pose
        innovation[2] = math.remainder(innovation[2], 2 * math.pi)
        jump = math.hypot(innovation[0], innovation[1])
        spread = math.sqrt(max(p[0, 0] + r[0, 0], p[1, 1] + r[1, 1]))
        if jump > self.jump_distance and jump > self.jump_sigmas * spread:
            moved = CrateEstimate(tag_id, z, r, t, sightings=1)
            self.crates[tag_id] = moved
            return moved
        gain = p @ np.linalg.inv(p + r)
        est.pose = est.pose + gain @ innovation
        est.pose[2] = math.remainder(est.pose[2], 2 * math.pi)
        est.covariance = (np.eye(3) - gain) @ p
        est.last_seen = t
        est.sightings += 1
        return est

    def predicted_covariance(self, est: CrateEstimate, t: float) -> np.ndarray:
        """The covariance of `est` at time `t` [s]: grown by the drift since it was last seen."""
        dt = max(t - est.last_seen, 0.0)
        return est.covariance + np.diag((np.asarray(self.drift_std) ** 2) * dt)

    def carry(self, tag_id: int, offset: tuple[float, float, float], robot_pose, t: float) -> CrateEstimate:
        """The crate is on the robot's tines at `offset` (x forward, y left [m], heading [rad] in
        the robot frame): its estimate goes where the robot's pose `robot_pose` puts it, as of
        `t` [s], as sure as a sighting at 1 m (the pose estimate and the set-down add their own
        error). A crate set down stays where it was let go, not where it was picked up, until the
        camera shows it again (a crate put on the stack's second level stands above the camera's
        view from close by)."""
        z = _to_map(offset, robot_pose)
        r = np.diag(np.asarray(self.sighting_std) ** 2)     # as sure as a sighting at 1 m
        est = self.crates.get(tag_id)
        if est is None:
            est = self.crates[tag_id] = CrateEstimate(tag_id, z, r, t, sightings=0)
        est.pose, est.covariance, est.last_seen = z, r, t
        return est

    def get(self, tag_id: int) -> CrateEstimate | None:
        return self.crates.get(tag_id)

    def forget(self, tag_id: int) -> None:
        """Drop a crate (for example once it is carried: it moves with the robot)."""
        self.crates.pop(tag_id, None)


def _to_map(relative, robot_pose) -> np.ndarray:
    """A pose relative to the robot (x forward, y left [m], heading [rad]) in the map frame, the
    robot at `robot_pose` (Pose2D or (x, y, theta))."""
    rx, ry, rt = (robot_pose.x, robot_pose.y, robot_pose.theta) if isinstance(robot_pose, Pose2D) else robot_pose
    c, s = math.cos(rt), math.sin(rt)
    x, y, th = relative
    return np.array([rx + c * x - s * y, ry + s * x + c * y, math.remainder(rt + th, 2 * math.pi)])

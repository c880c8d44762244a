"""MCL action model: the odometry motion model of the course report (section II-B-2-a, eq. 1-3).

Between two odometry poses (x, y, theta)_{t-1} -> (x, y, theta)_t, in the odometry frame:

    ds^2   = dx^2 + dy^2                                   (1)
    alpha  = atan2(dy, dx) - theta_{t-1}                   (2)
    u      = [alpha, ds, dtheta - alpha]  (rot1, trans, rot2)   (3)

and every particle (x, y, theta) moves by the noisy action

    x'     = x + (ds + e2) cos(theta + alpha + e1)
    y'     = y + (ds + e2) sin(theta + alpha + e1)
    theta' = theta + dtheta + e1 + e3

with e1 ~ N(0, k1 |alpha|), e2 ~ N(0, k2 |ds|), e3 ~ N(0, k1 |dtheta - alpha|), the second
argument being the *variance*, so the standard deviations are sqrt(k1 |rot|) [rad] and
sqrt(k2 |trans|) [m], as the course's students wrote it (Probabilistic Robotics section 5.4
with the variance proportional to the motion). Defaults are the course template's: k1 = 0.005,
k2 = 0.025, min_dist = 0.0025 m, min_theta = 0.02 rad. A motion with ds < min_dist and
|dtheta| < min_theta is "no motion": the course skips the whole filter update then.

Two details the report leaves open, resolved as most course implementations do:

* backwards driving: when |alpha| > pi/2 the motion is taken as a reversal (alpha - pi with a
  negative ds), so a robot backing up is not modelled as turning by pi twice (and drawing the
  rotational noise of a half turn); `reverse_aware=False` keeps the literal form;
* a rotation in place (ds < min_dist): alpha is meaningless (the direction of a near-zero
  displacement), so it is set to 0 and the whole rotation goes to rot2.

Pure and vectorized: arrays in, arrays out; randomness only from the `numpy.random.Generator`
passed to `apply`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

TWO_PI = 2.0 * math.pi


def _wrap(theta: float) -> float:
    """Wrap to (-pi, pi] [rad]."""
    w = math.remainder(theta, TWO_PI)
    return math.pi if w == -math.pi else w


def _xyt(pose) -> tuple[float, float, float]:
    """(x [m], y [m], theta [rad]) of a Pose2D (or anything with x, y, theta) or of a sequence."""
    if hasattr(pose, "theta"):
        return float(pose.x), float(pose.y), float(pose.theta)
    x, y, t = pose
    return float(x), float(y), float(t)


@dataclass(frozen=True)
class OdometryAction:
    """One action u = (rot1, trans, rot2) from an odometry delta.

    rot1, rot2 [rad], trans [m] (negative when reversing), dtheta = rot1 + rot2 [rad];
    `moved` is False when the motion is below min_dist and min_theta (the update is skipped).
    """

    rot1: float
    trans: float
    rot2: float
    moved: bool

    @property
    def dtheta(self) -> float:
        """Heading change [rad]."""
        return self.rot1 + self.rot2


@dataclass(frozen=True)
class ActionModelParams:
    """The action model's parameters; their defaults (the course template's) are written here
    only, and `ActionModel`, the SLAM plugin and the missions' specs read them from here.

    k1: rotational noise, variance per radian of rotation [rad^2/rad];
    k2: translational noise, variance per metre of translation [m^2/m];
    min_dist [m], min_theta [rad]: below both, the robot has not moved;
    reverse_aware: model backwards driving as a negative translation.
    """

    k1: float = 0.005
    k2: float = 0.025
    min_dist: float = 0.0025
    min_theta: float = 0.02
    reverse_aware: bool = True


class ActionModel:
    """Odometry motion model (report eq. 1-3). See the module docstring; the parameters and
    their defaults are `ActionModelParams`' (`ActionModel.from_params` takes one).
    """

    def __init__(self, k1: float = ActionModelParams.k1, k2: float = ActionModelParams.k2,
                 min_dist: float = ActionModelParams.min_dist, min_theta: float = ActionModelParams.min_theta,
                 reverse_aware: bool = ActionModelParams.reverse_aware):
        for name, value in (("k1", k1), ("k2", k2), ("min_dist", min_dist), ("min_theta", min_theta)):
            if not (value >= 0.0 and math.isfinite(value)):
                raise ValueError(f"action model {name} must be a finite number >= 0, got {value!r}")
        self.k1 = float(k1)
        self.k2 = float(k2)
        self.min_dist = float(min_dist)
        self.min_theta = float(min_theta)
        self.reverse_aware = bool(reverse_aware)
        self._noise: np.ndarray | None = None
        self._heading: np.ndarray | None = None

    @classmethod
    def from_params(cls, params: ActionModelParams) -> "ActionModel":
        """The model with these parameters."""
        return cls(**asdict(params))

    def __repr__(self) -> str:
        return (f"ActionModel(k1={self.k1}, k2={self.k2}, min_dist={self.min_dist}, "
                f"min_theta={self.min_theta}, reverse_aware={self.reverse_aware})")

    def action(self, previous, current) -> OdometryAction:
        """The action between two odometry poses (Pose2D or (x [m], y [m], theta [rad]))."""
        x0, y0, t0 = _xyt(previous)
        x1, y1, t1 = _xyt(current)
        dx, dy = x1 - x0, y1 - y0
        dtheta = _wrap(t1 - t0)
        ds = math.hypot(dx, dy)
        moved = ds >= self.min_dist or abs(dtheta) >= self.min_theta
        if ds < self.min_dist:
            alpha = 0.0                           # rotation in place: all of it in rot2
        else:
            alpha = _wrap(math.atan2(dy, dx) - t0)
            if self.reverse_aware and abs(alpha) > 0.5 * math.pi:
                alpha = _wrap(alpha - math.pi)    # driving backwards
                ds = -ds
        return OdometryAction(rot1=alpha, trans=ds, rot2=_wrap(dtheta - alpha), moved=moved)

    def stds(self, action: OdometryAction) -> tuple[float, float, float]:
        """Standard deviations (e1 [rad], e2 [m], e3 [rad]) of the noise of `action`."""
        return (math.sqrt(self.k1 * abs(action.rot1)),
                math.sqrt(self.k2 * abs(action.trans)),
                math.sqrt(self.k1 * abs(action.rot2)))

    def apply(self, particles: np.ndarray, action: OdometryAction, rng: np.random.Generator) -> np.ndarray:
        """Move every particle ((N, 3) float64 x [m], y [m], theta [rad]) by a noisy sample of
        `action`, in place; returns `particles`. Draws 3N standard normals from `rng`
        (none when the action has no noise)."""
        n = particles.shape[0]
        s1, s2, s3 = self.stds(action)
        if self._noise is None or self._noise.shape[1] != n:
            self._noise = np.empty((3, n), dtype=np.float64)
            self._heading = np.empty(n, dtype=np.float32)
        noise, heading = self._noise, self._heading
        if s1 > 0.0 or s2 > 0.0 or s3 > 0.0:
            rng.standard_normal(out=noise)
            e1, e2, e3 = noise[0], noise[1], noise[2]
            e1 *= s1
            e2 *= s2
            e3 *= s3
            e2 += action.trans
        else:
            noise[0] = 0.0
            noise[1] = action.trans
            noise[2] = 0.0
            e1, e2, e3 = noise[0], noise[1], noise[2]
        th = particles[:, 2]
        # float32 trigonometry (much faster here; the heading error is ~1e-7 rad).
        np.add(th, action.rot1, out=heading, casting="same_kind")
        heading += e1.astype(np.float32)
        particles[:, 0] += e2 * np.cos(heading)
        particles[:, 1] += e2 * np.sin(heading)
        th += action.rot1 + action.rot2
        th += e1
        th += e3
        wrap_angles(th)
        return particles


def wrap_angles(theta: np.ndarray) -> np.ndarray:
    """Wrap an array of angles to (-pi, pi] [rad], in place; returns it."""
    np.subtract(theta, math.pi, out=theta)
    np.mod(theta, -TWO_PI, out=theta)          # in (-2 pi, 0]
    np.add(theta, math.pi, out=theta)
    return theta

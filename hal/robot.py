"""The `Robot` contract: everything a mission may ask of a robot, and nothing more.

Lifecycle: a backend is built unconnected (no hardware touched in `__init__`), `connect()`
acquires it, `close()` releases it (safe to call twice). `hal.connect(...)` returns one already
connected and wrapped in the safety layer; use it as a context manager:

    with hal.connect("sim", world="drive_maze", seed=1) as robot:
        robot.drive(0.2, 0.0)
        for _ in range(250):
            robot.step()

Every backend implements the abstract methods below ("set these in ALL subclasses").
"""

from __future__ import annotations

import abc
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Protocol

if TYPE_CHECKING:
    import numpy as np

from .errors import HalError
from .messages import CameraFrame, Encoders, Footprint, ForkliftState, Imu, LidarScan, Pose2D, RobotInfo, Twist2D


class UnknownOptionError(HalError):
    """An option the backend does not have. `key` is dotted as the backend names its options
    (`slip`, `robot.slp`); `suggestion` the nearest real one (`robot.slip`), or None."""

    def __init__(self, backend: str, key: str, suggestion: str | None, known: list[str]):
        self.backend, self.key, self.suggestion = backend, key, suggestion
        hint = f" (did you mean '{suggestion}'?)" if suggestion else f" (options: {', '.join(known)})"
        super().__init__(f"{backend} backend: unknown option '{key}'{hint}")


class NotConnectedError(HalError):
    """A command or reading before `connect()` or after `close()`."""


class NotSupportedError(HalError):
    """The backend cannot do this (for example ground truth on a real robot)."""


class Clock(abc.ABC):
    """Where time comes from: simulated seconds in sim, monotonic wall seconds on a robot."""

    @abc.abstractmethod
    def now(self) -> float:
        """Seconds since the robot connected."""

    def utime(self) -> int:
        """`now()` in integer microseconds."""
        return int(round(self.now() * 1e6))


class WallClock(Clock):
    """Monotonic wall time since construction (the one place that reads the system clock)."""

    def __init__(self):
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0


class Robot(abc.ABC):
    """A differential-drive robot with lidar, encoders, IMU, camera and forklift.

    Readings return the latest message, or None before the first one arrived. Commands latch
    until replaced (as on the MBot firmware): send `stop()` to stop.
    """

    #: Set by every backend: its name as `hal.connect` knows it.
    backend: str = ""

    # --- lifecycle ------------------------------------------------------------------------
    @abc.abstractmethod
    def connect(self) -> None:
        """Acquire the robot (open ports, build the simulator). Called once, before anything else."""

    @abc.abstractmethod
    def close(self) -> None:
        """Stop and release the robot. Idempotent."""

    @property
    @abc.abstractmethod
    def connected(self) -> bool:
        """Whether connect() succeeded and close() has not been called."""

    def __enter__(self) -> "Robot":
        if not self.connected:
            self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- time -----------------------------------------------------------------------------
    @property
    @abc.abstractmethod
    def clock(self) -> Clock:
        """The robot's clock (sim time in sim)."""

    @abc.abstractmethod
    def step(self) -> None:
        """Advance one control period: the sim steps physics; a real robot waits for the period."""

    @property
    @abc.abstractmethod
    def info(self) -> RobotInfo:
        """Backend name, control period and geometry."""

    @classmethod
    def footprint(cls, **options) -> Footprint:
        """The footprint (body radius, clearance margin) of the robot this backend drives with
        these options, known before anything is built or connected: the mission loader resolves
        the nodes' default clearances and checks the mission's own against it. It must agree
        with `info.footprint` once connected. Default: the MBot Classic's
        (`hal.profiles.MBOT_CLASSIC`); a backend that drives another robot overrides it."""
        from .profiles import MBOT_CLASSIC
        return MBOT_CLASSIC.footprint

    # --- commands -------------------------------------------------------------------------
    @abc.abstractmethod
    def drive(self, vx: float, wz: float) -> None:
        """Body velocity: vx [m/s] forward, wz [rad/s] counter-clockwise."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Zero every motor now."""

    @abc.abstractmethod
    def set_motor_pwm(self, left: float, right: float) -> None:
        """Raw duty per motor, -1..1 (no calibration applied)."""

    @abc.abstractmethod
    def set_wheel_velocity(self, left: float, right: float) -> None:
        """Wheel rates [rad/s] in each wheel's own (outward-axis) frame."""

    @abc.abstractmethod
    def set_forklift(self, height: float) -> None:
        """Fork target height [m]."""

    @abc.abstractmethod
    def reset_odometry(self, x: float, y: float, theta: float) -> None:
        """Replace the robot's dead-reckoned pose [m, m, rad]."""

    # --- readings -------------------------------------------------------------------------
    @abc.abstractmethod
    def scan(self) -> LidarScan | None:
        """The latest complete lidar revolution."""

    @abc.abstractmethod
    def scans(self) -> list[LidarScan]:
        """Every revolution completed during the last `step()`, oldest first."""

    @abc.abstractmethod
    def odometry(self) -> Pose2D | None:
        """The robot's dead-reckoned pose (MBOT_ODOMETRY)."""

    @abc.abstractmethod
    def velocity(self) -> Twist2D | None:
        """The body velocity measured from the encoders (MBOT_VEL)."""

    @abc.abstractmethod
    def encoders(self) -> Encoders | None:
        """Raw encoder ticks (MBOT_ENCODERS)."""

    @abc.abstractmethod
    def imu(self) -> Imu | None:
        """The latest IMU sample (MBOT_IMU)."""

    @abc.abstractmethod
    def camera(self) -> CameraFrame | None:
        """The latest camera frame."""

    @abc.abstractmethod
    def forklift(self) -> ForkliftState | None:
        """The forklift's state."""

    def ground_truth(self) -> Pose2D:
        """The true pose; only a simulator knows it."""
        raise NotSupportedError(f"the {self.backend or type(self).__name__} backend has no ground truth")

    # --- what some backends have (explicit, never reached through a wrapper) ----------------
    def places(self) -> dict[str, tuple[float, float, float]]:
        """The named places of the robot's world (x [m], y [m], theta [rad]): the sim world's
        (`home` is the start by default), a real arena's from the backend's options (mbot);
        none by default."""
        return {}

    def link_report(self) -> dict | None:
        """How the link to a real robot went (ports, rates, counts, failures: the summary's
        `link`); None for a backend without one (the default)."""
        return None

    @property
    def sim_extras(self) -> "SimExtras | None":
        """What only a simulator has beside this contract (`SimExtras`: its figures, collisions,
        the true map, pictures and video, teleport); None on every other backend (the default)."""
        return None


class SimExtras(Protocol):
    """The simulator's capabilities beside the Robot contract, as `Robot.sim_extras` gives them
    (hal.backends.sim.SimRobot). Code that needs them asks for `robot.sim_extras` and does
    without when it is None (a real robot, a replayed log)."""

    def summary(self) -> dict:
        """Figures of the run so far: world, seed, sim time [s], distance [m], collisions (the
        count and `collision_events`), stuck periods, dockings, crates."""

    def collision_events(self, since: int = 0) -> list[dict]:
        """The collisions from the `since`-th on: {"t" [s], "x", "y" [m], "hit", "until" [s]}."""

    def stuck_periods(self, since: int = 0) -> list[dict]:
        """The periods the robot was stuck from the `since`-th on."""

    def true_occupancy(self, shape: tuple[int, int], origin: tuple[float, float],
                       resolution: float) -> "np.ndarray":
        """The world's obstacles as a boolean grid (rows = y) of the given geometry."""

    def true_motor_calibration(self) -> dict:
        """The simulated motors' true duty/speed lines, by wheel."""

    def teleport(self, x: float, y: float, theta: float) -> None:
        """Move the robot at once (odometry is not told)."""

    def route(self) -> list[tuple[float, float]]:
        """The world's checkpoints in order, (x, y) [m]."""

    def world_name(self) -> str:
        """The world's name."""

    def world_geometry(self) -> dict:
        """The world's walls: {"name", "edges": (N, 4) x1 y1 x2 y2 [m], "bounds": (x0, y0, x1, y1) [m]}."""

    def true_crates(self) -> list[dict]:
        """The crates as they are: {"id", "x", "y" [m], "theta" [rad], "size" [m], "level", "carried"}."""

    def render_topdown(self, path: str | Path, title: str = "", **layers: Any) -> Path:
        """A top-down picture of the world and the run (PNG); returns its path."""

    def odometry_layers(self) -> dict:
        """The picture layers of the firmware's odometry (its path, the last scan from it)."""

    def start_video(self, path: str | Path, fps: float = 10.0) -> Any:
        """Start a top-down video of the run (one frame per 1/fps s of sim time)."""

    def video_frame(self, layers: Callable[[], dict] | None = None) -> None:
        """Add a frame if one is due (call after each step)."""

    def stop_video(self) -> None:
        """Close the video (harmless without one)."""

"""The `sim` backend: the MBot in sim2d, stepped in lock-step with the caller.

    hal.connect("sim", world="drive_maze", seed=1, camera_rate=10.0,
                robot={"slip": 0.05}, lidar={"dropout": 0.0})

Options:
  world        built-in name, YAML or .map path, or a `sim2d.World` (default "drive_maze")
  seed         int: the same seed gives the same run, bit for bit (default 0)
  dt           control period [s] (default 0.02)
  substeps     physics steps per period (default 2)
  camera_rate  camera frames per second of sim time; 0 = camera off (default 0)
  realtime     pace steps to wall time (default False: as fast as the CPU allows)
  robot, lidar, imu, forklift, stuck
               dicts overriding fields of sim2d's MBotParams, LidarParams, ImuParams,
               ForkliftParams, StuckRule (for example robot={"slip": 0.1, "speed_noise": 0.0},
               stuck={"min_duration": 2.0})

Beside the Robot contract, `places()` (the world's) and the sim-only extras, `sim_extras`
(hal.robot.SimExtras: the robot itself): `summary()`, `collision_events()`, `stuck_periods()`,
`render_topdown()`, video, `route()`, `teleport()`, `true_occupancy()`, ...
"""

from __future__ import annotations

import dataclasses
import math
import difflib
import time
from pathlib import Path

import numpy as np

from botlab import sim2d
from botlab.sim2d.arena import Randomize
from botlab.sim2d.crates import ForkliftParams
from botlab.sim2d.lidar import LidarParams
from botlab.sim2d.mbot import MBotParams
from botlab.sim2d.simulator import ImuParams, SimConfig, StuckRule

from ..messages import (
    CameraFrame, Encoders, Footprint, ForkliftState, Imu, LidarScan, Pose2D, RobotInfo, Twist2D, WheelLimits,
    scan_to_world,
    wrap_angle,
)
from ..profiles import MBOT_CLASSIC
from ..robot import Clock, HalError, NotConnectedError, Robot, UnknownOptionError

#: With `realtime`, how far [s] the sim may fall behind wall time before pacing starts afresh.
MAX_PACE_LAG_S = 0.25
#: Odometry poses kept to draw the last scan from (a revolution is ~8 control periods).
ODOMETRY_TRAIL = 64
OPTIONS = ("world", "seed", "dt", "substeps", "camera_rate", "realtime", "robot", "lidar", "imu", "forklift",
           "stuck")


class SimClock(Clock):
    """Simulated seconds, read from the simulator."""

    def __init__(self, robot: "SimRobot"):
        self._robot = robot

    def now(self) -> float:
        sim = self._robot.sim
        return 0.0 if sim is None else sim.time


#: The option groups: each a dict overriding the fields of one of sim2d's parameter classes.
GROUPS = {"robot": MBotParams, "lidar": LidarParams, "imu": ImuParams, "forklift": ForkliftParams, "stuck": StuckRule}


def option_keys() -> list[str]:
    """Every option, dotted as `--set` on `botlab sim` takes it: `seed`, ..., `robot.slip`, `lidar.dropout`."""
    top = [k for k in OPTIONS if k not in GROUPS]
    return top + [f"{g}.{f.name}" for g, cls in GROUPS.items() for f in dataclasses.fields(cls)]


def _nearest_option(key: str) -> str | None:
    """The real option `key` (dotted) was meant to be: one with its last part (`slip` ->
    `robot.slip`, the group forgotten), else the closest spelling over every dotted key."""
    keys = option_keys()
    leaf = key.rsplit(".", 1)[-1]
    same_leaf = [k for k in keys if k.rsplit(".", 1)[-1] == leaf]
    if same_leaf:
        return same_leaf[0]
    close = difflib.get_close_matches(key, keys, n=1) or difflib.get_close_matches(
        leaf, [k.rsplit(".", 1)[-1] for k in keys], n=1)
    if not close:
        return None
    return close[0] if close[0] in keys else next(k for k in keys if k.rsplit(".", 1)[-1] == close[0])


def _unknown(key: str) -> UnknownOptionError:
    return UnknownOptionError("sim", key, _nearest_option(key), list(OPTIONS))


def _check_options(options: dict) -> None:
    """Refuse an option the sim does not have, top level or in a group, naming the nearest real one."""
    for key, value in options.items():
        if key not in OPTIONS:
            raise _unknown(key)
        if key in GROUPS and isinstance(value, dict):
            fields = {f.name for f in dataclasses.fields(GROUPS[key])}
            for field in value:
                if field not in fields:
                    raise _unknown(f"{key}.{field}")


def _override(cls, base, values: dict | None, group: str):
    if not values:
        return base
    try:
        return dataclasses.replace(base, **values)
    except TypeError as e:
        raise HalError(f"sim option {group}: {e}") from None


class SimRobot(Robot):
    """sim2d behind the Robot contract. Built unconnected; `connect()` builds the simulator."""

    backend = "sim"

    def __init__(self, **options):
        _check_options(options)
        self.options = options
        base = SimConfig()
        self.config = SimConfig(
            dt=float(options.get("dt", base.dt)),
            substeps=int(options.get("substeps", base.substeps)),
            robot=_override(MBotParams, base.robot, options.get("robot"), "robot"),
            lidar=_override(LidarParams, base.lidar, options.get("lidar"), "lidar"),
            imu=_override(ImuParams, base.imu, options.get("imu"), "imu"),
            forklift=_override(ForkliftParams, base.forklift, options.get("forklift"), "forklift"),
            stuck=_override(StuckRule, base.stuck, options.get("stuck"), "stuck"),
        )
        self.camera_rate = float(options.get("camera_rate", 0.0))
        if self.camera_rate < 0:
            raise HalError(f"sim option camera_rate must be >= 0 Hz, got {self.camera_rate}")
        self.realtime = bool(options.get("realtime", False))
        self.seed = options.get("seed", 0)
        self.sim: sim2d.Simulator | None = None
        self._clock = SimClock(self)
        self._closed = False

    # --- lifecycle ------------------------------------------------------------------------
    def connect(self) -> None:
        if self._closed:
            raise NotConnectedError("this sim robot was closed; connect a new one")
        world = self.options.get("world", "drive_maze")
        try:
            if not isinstance(world, sim2d.World):
                world = sim2d.load_world(world)
            self.sim = sim2d.Simulator(world, self.config, seed=self.seed)
        except sim2d.WorldError as e:
            raise HalError("\n".join(e.problems)) from None
        except sim2d.Sim2dError as e:
            raise HalError(f"sim: {e}") from None
        self._scan = None
        self._new_scans: list[LidarScan] = []
        self._frame = None
        self._next_frame = 0.0
        self._wall_start = time.monotonic()
        self._pace_start = self._wall_start       # realtime pacing: sim time t is due at _pace_start + t
        self.true_path: list[tuple[float, float, float]] = [self.sim.true_pose()]
        self.odometry_path: list[tuple[float, float, float]] = [world.start.as_tuple()]
        self._odometry_trail: list[Pose2D] = []
        self.camera_frames = 0

    def close(self) -> None:
        if self.sim is not None:
            self.sim.command_body_velocity(0.0, 0.0)
        self._closed = True

    @property
    def connected(self) -> bool:
        return self.sim is not None and not self._closed

    @property
    def clock(self) -> Clock:
        return self._clock

    @classmethod
    def footprint(cls, **options) -> Footprint:
        """The simulated MBot Classic's: sim2d's chassis circle (`robot.body_radius`, 0.10 m
        unless the `robot` option changes it) and the MBot Classic's clearance margin. Checks
        the options as `__init__` does, so a mission's unknown option is found at validate."""
        _check_options(options)
        body = _override(MBotParams, MBotParams(), options.get("robot"), "robot").body_radius
        return Footprint(body, MBOT_CLASSIC.clearance_margin, "mbot_classic in sim")

    def _wheel_limits(self) -> WheelLimits:
        """What the simulated motors can give through the calibration the simulated firmware
        stores (`MBotParams.stored_calibration`, which differs from the true lines by
        `calibration_error`), at `max_duty`: what a host that reads the robot's FRAM knows."""
        p = self.config.robot
        left, right = p.stored_calibration()
        return WheelLimits.from_calibration(left, right, p.wheel_radius, p.max_duty)

    @property
    def info(self) -> RobotInfo:
        p = self.config.robot
        return RobotInfo(backend="sim", period=self.config.dt, realtime=self.realtime,
                         wheel_radius=p.wheel_radius, base_radius=p.base_radius,
                         body_radius=p.body_radius, clearance_margin=MBOT_CLASSIC.clearance_margin,
                         ticks_per_rev=p.ticks_per_rev, wheel_limits=self._wheel_limits(),
                         lidar_offset=(self.config.lidar.mount_x, self.config.lidar.mount_y),
                         # a command acts from the next physics step, through the motors' lag
                         response_lag=self.config.dt + p.motor_time_constant,
                         extras={"world": self.sim.world.name if self.sim else None, "seed": self.seed,
                                 "forklift": {"min_height": self.config.forklift.min_height,
                                              "max_height": self.config.forklift.max_height,
                                              "max_rate": self.config.forklift.rate,
                                              "linkage_heights": (self.config.forklift.min_height,
                                                                  self.config.forklift.max_height),
                                              "heights": {"down": self.config.forklift.min_height,
                                                          "carry": 0.05,
                                                          "up": self.config.forklift.max_height}}})

    # --- time -----------------------------------------------------------------------------
    def step(self) -> None:
        sim = self._sim()
        sim.step()
        self._new_scans = [self._lidar_message(s) for s in sim.pop_scans()]
        if self._new_scans:
            self._scan = self._new_scans[-1]
        if self.camera_rate > 0 and sim.time + 1e-9 >= self._next_frame:
            self._frame = CameraFrame(sim.utime, sim.render_camera(), K=sim.camera_matrix())
            self._next_frame += 1.0 / self.camera_rate
            self.camera_frames += 1
        self.true_path.append(sim.true_pose())
        o = sim.odometry_state
        self.odometry_path.append((o.x, o.y, o.theta))
        self._odometry_trail.append(Pose2D(sim.utime, o.x, o.y, o.theta))
        if len(self._odometry_trail) > 2 * ODOMETRY_TRAIL:
            del self._odometry_trail[:-ODOMETRY_TRAIL]
        if self.realtime:
            lag = sim.time - (time.monotonic() - self._pace_start)
            if lag > 0:
                time.sleep(lag)
            elif lag < -MAX_PACE_LAG_S:
                # Behind wall time (the run was paused in the viewer, or the CPU is too slow):
                # go on at real speed from here; a burst to catch up is what a robot cannot do.
                self._pace_start = time.monotonic() - sim.time

    def _sim(self) -> sim2d.Simulator:
        if self.sim is None or self._closed:
            raise NotConnectedError("sim robot is not connected")
        return self.sim

    # --- commands -------------------------------------------------------------------------
    def drive(self, vx: float, wz: float) -> None:
        self._sim().command_body_velocity(vx, wz)

    def stop(self) -> None:
        self._sim().command_body_velocity(0.0, 0.0)

    def set_motor_pwm(self, left: float, right: float) -> None:
        self._sim().command_pwm(left, right)

    def set_wheel_velocity(self, left: float, right: float) -> None:
        self._sim().command_wheel_velocity(left, right)

    def set_forklift(self, height: float) -> None:
        self._sim().command_fork_height(height)

    def reset_odometry(self, x: float, y: float, theta: float) -> None:
        self._sim().reset_odometry(x, y, theta)

    # --- readings -------------------------------------------------------------------------
    @staticmethod
    def _lidar_message(raw) -> LidarScan:
        return LidarScan(utime=raw.utime, ranges=raw.ranges, thetas=raw.thetas, times=raw.times,
                         intensities=raw.intensities)

    def scan(self) -> LidarScan | None:
        self._sim()
        return self._scan

    def scans(self) -> list[LidarScan]:
        self._sim()
        return list(self._new_scans)

    def odometry(self) -> Pose2D | None:
        o = self._sim().odometry()
        return None if o is None else Pose2D(o.utime, o.x, o.y, o.theta)

    def velocity(self) -> Twist2D | None:
        o = self._sim().odometry()
        return None if o is None else Twist2D(o.utime, o.vx, 0.0, o.wz)

    def encoders(self) -> Encoders | None:
        e = self._sim().encoders()
        return None if e is None else Encoders(e.utime, e.ticks, e.delta_ticks, e.delta_time)

    def imu(self) -> Imu | None:
        m = self._sim().imu()
        return None if m is None else Imu(m.utime, m.gyro, m.accel, angles_rpy=m.angles_rpy,
                                          angles_quat=m.angles_quat)

    def camera(self) -> CameraFrame | None:
        self._sim()
        return self._frame

    def forklift(self) -> ForkliftState | None:
        sim = self._sim()
        f = sim.forklift
        return ForkliftState(sim.utime, f.height, f.target, moving=abs(f.target - f.height) > 1e-6,
                             loaded=f.holding is not None)

    def ground_truth(self) -> Pose2D:
        sim = self._sim()
        x, y, th = sim.true_pose()
        return Pose2D(sim.utime, x, y, wrap_angle(th))

    # --- sim-only extras (hal.robot.SimExtras) --------------------------------------------
    @property
    def sim_extras(self) -> "SimRobot":
        """The simulator's extras: this robot (it implements hal.robot.SimExtras)."""
        return self

    def collision_events(self, since: int = 0) -> list[dict]:
        """The collisions counted so far (`summary()["collisions"]` of them), from the `since`-th
        on, oldest first: {"t" [s], "x", "y" [m] (the robot's true position), "hit" ("wall" or
        "crate ID"), "until" [s] (when the contact ended; None while it lasts)}."""
        return [{"t": round(c.t, 4), "x": round(c.x, 4), "y": round(c.y, 4),
                 "hit": c.hit if c.crate is None else f"{c.hit} {c.crate}",
                 "until": None if c.until is None else round(c.until, 4)}
                for c in self._sim().collision_log[since:]]

    def stuck_periods(self, since: int = 0) -> list[dict]:
        """The periods the robot was stuck (sim2d's StuckRule), from the `since`-th on: {"t",
        "until" [s] (None while it lasts), "x", "y" [m] where it stuck, "wheels_m" (the wheels'
        travel meanwhile), "moved_m" (the robot's)}."""
        return [{"t": round(p.t, 4), "until": None if p.until is None else round(p.until, 4),
                 "x": round(p.x, 4), "y": round(p.y, 4), "wheels_m": round(p.wheels_m, 4),
                 "moved_m": round(p.moved_m, 4)}
                for p in self._sim().stuck_log[since:]]

    def summary(self) -> dict:
        """Figures of the run so far: sim time [s], distance [m], collisions (the count and each
        one, see `collision_events`), stuck periods, crates."""
        sim = self._sim()
        wall = time.monotonic() - self._wall_start
        return {
            "world": sim.world.name,
            "seed": self.seed,
            "sim_time_s": round(sim.time, 6),
            "wall_time_s": round(wall, 4),
            "real_time_factor": round(sim.time / wall, 2) if wall > 0 else None,
            "distance_m": round(sim.distance, 4),
            "collisions": sim.collisions,
            "collision_events": self.collision_events(),
            "stuck": self.stuck_periods(),
            "dockings": sim.dockings,
            "camera_frames": self.camera_frames,
            "true_pose": [round(v, 4) for v in sim.true_pose()],
            "odometry_pose": [round(v, 4) for v in (sim.odometry_state.x, sim.odometry_state.y,
                                                     sim.odometry_state.theta)],
            "crates": [{"id": c.tag_id, "pose": [round(c.x, 4), round(c.y, 4), round(c.theta, 4)],
                        "level": c.level, "carried": c.carried, "resting_on": c.resting_on}
                       for c in sim.crates()],
        }

    def render_topdown(self, path: str | Path, title: str = "", **layers) -> Path:
        """Write a PNG of the world with the true path, the robot (true pose), a red mark at each
        collision (labelled with its time) and the run's `layers` (see `odometry_layers`, the
        default: the firmware's odometry and the last scan drawn from it); returns the path.

        layers: `estimated` (N, 2+) x, y [m] and its `estimate_label` for the legend,
        `scan_points` (M, 2) world points [m] (hal.messages.scan_to_world) and its `scan_label`,
        `waypoints` (x, y) [m] in visiting order. A layer not given is not drawn, nor in the legend.
        """
        from botlab.sim2d.render import render_run
        sim = self._sim()
        return render_run(sim.world, path, **self._picture(layers or self.odometry_layers()), crates=sim.crates(),
                          robot_pose=sim.true_pose(), robot_radius=self.config.robot.body_radius, title=title,
                          collisions=self._collision_marks())

    def odometry_layers(self) -> dict:
        """The picture layers of the robot's own estimate, the firmware's odometry: its path and
        the last scan drawn from it (what `botlab sim` shows; a mission draws its own estimate)."""
        layers = {"estimated": np.array(self.odometry_path), "estimate_label": "odometry"}
        if self._scan is not None and self._odometry_trail:
            layers["scan_points"] = scan_to_world(self._scan, self._odometry_trail, self.info.lidar_offset)
            layers["scan_label"] = "scan (from odometry)"
        return layers

    def _picture(self, layers: dict) -> dict:
        """`layers` (render_topdown's names) as sim2d.render's, with the true path."""
        unknown = set(layers) - {"estimated", "estimate_label", "scan_points", "scan_label", "waypoints"}
        if unknown:
            raise TypeError(f"unknown picture layers: {', '.join(sorted(unknown))}")
        out = {k: v for k, v in layers.items() if k != "estimated"}
        if layers.get("estimated") is not None:
            out["estimated_path"] = np.asarray(layers["estimated"])
        return {"true_path": np.array(self.true_path), **out}

    def _collision_marks(self) -> list[tuple[float, float, float]]:
        return [(c.x, c.y, c.t) for c in self._sim().collision_log]

    def route(self) -> list[tuple[float, float]]:
        """The world's checkpoints in order, as (x, y) [m] (sim-only: a real arena has no file)."""
        return [(p.x, p.y) for p in self._sim().world.checkpoints]

    def world_name(self) -> str:
        return self._sim().world.name

    def _built(self) -> sim2d.Simulator:
        """The simulator once connected, closed or not (what it ended with stays readable)."""
        if self.sim is None:
            raise NotConnectedError("sim robot is not connected")
        return self.sim

    def world_geometry(self) -> dict:
        """The world's walls: {"name", "edges": (N, 4) x1 y1 x2 y2 [m], "bounds": (x0, y0, x1, y1) [m]}
        (after close too)."""
        world = self._built().world
        return {"name": world.name, "edges": world.edges, "bounds": world.bounds}

    def true_crates(self) -> list[dict]:
        """The crates as they are: {"id", "x", "y" [m], "theta" [rad], "size" [m], "level", "carried"}
        (after close too: where they ended)."""
        return [{"id": c.tag_id, "x": c.x, "y": c.y, "theta": c.theta, "size": c.size, "level": c.level,
                 "carried": c.carried} for c in self._built().crates()]

    def start_video(self, path: str | Path, fps: float = 10.0):
        """Start a top-down video of the run (one frame per 1/fps s of sim time)."""
        from botlab.sim2d.render import RunVideo
        self._video = RunVideo(self._sim().world, path, fps=fps)
        self._video_period = 1.0 / fps
        self._video_next = self._sim().time
        return self._video

    def video_frame(self, layers=None) -> None:
        """Add a frame if one is due; call after each step. `layers`: a callable that returns the
        frame's layers (as `render_topdown` takes them), called only when a frame is due; None:
        `odometry_layers()`."""
        video = getattr(self, "_video", None)
        sim = self._sim()
        if video is None or sim.time + 1e-9 < self._video_next:
            return
        self._video_next += self._video_period
        video.add(**self._picture(layers() if layers is not None else self.odometry_layers()), crates=sim.crates(),
                  robot_pose=sim.true_pose(), robot_radius=self.config.robot.body_radius,
                  collisions=self._collision_marks())

    def stop_video(self) -> None:
        video = getattr(self, "_video", None)
        if video is not None:
            video.close()
            self._video = None

    def places(self) -> dict[str, tuple[float, float, float]]:
        """The world's named places (x [m], y [m], theta [rad]); `home` is the start by default."""
        world = self._sim().world
        out = {name: p.as_tuple() for name, p in world.places.items()}
        out.setdefault("home", world.start.as_tuple())
        out.setdefault("start", world.start.as_tuple())
        return out

    def true_motor_calibration(self) -> dict:
        """The simulated motors' true duty/speed lines (sim-only: what `botlab calibrate` must
        recover): {"left": {slope_pos, intercept_pos, slope_neg, intercept_neg}, "right": {...}}."""
        left, right = self._sim().config.robot.calibration
        return {name: dataclasses.asdict(line) for name, line in (("left", left), ("right", right))}

    def teleport(self, x: float, y: float, theta: float) -> None:
        """Move the robot at once (sim only: the kidnapped-robot test); odometry is not told.
        x, y [m], theta [rad] must be finite."""
        values = (x, y, theta)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values):
            raise HalError(f"teleport needs finite x, y [m] and theta [rad], got {values}")
        self._sim().teleport(float(x), float(y), float(theta))

    def true_occupancy(self, shape: tuple[int, int], origin: tuple[float, float], resolution: float) -> np.ndarray:
        """The world's obstacles as a boolean grid (rows = y) of the given geometry (sim only: to
        score a SLAM map against the truth)."""
        from botlab.sim2d.world import rasterize
        return rasterize(self._sim().world, shape, origin, resolution)


class WorldError(HalError):
    """A sim world that does not load (an unknown name, a bad spec or file); the message says why,
    `problems` one line per problem."""

    def __init__(self, message: str, problems: list[str] | None = None):
        self.problems = problems or [message]
        super().__init__(message)


def builtin_worlds() -> list[str]:
    """The names of the worlds the sim backend ships (what `world:` may name besides a file or a
    generated `maze:`/`crates:` spec)."""
    return sim2d.builtin_worlds()


def episode_world(world: str, seed: int, randomize: Randomize | None = None) -> sim2d.World:
    """The world of one competition episode (sim2d.arena.arena): `world` (a built-in name, a
    file, a `maze:`/`crates:` spec, which takes `seed` when it names none) with its start pose,
    `home` and crates drawn from `seed` within `randomize`'s amounts; what `connect("sim",
    world=...)` takes. Same arguments, same world. Raises WorldError when the world does not load."""
    from botlab.sim2d.arena import arena
    try:
        return arena(world, seed, randomize)
    except sim2d.WorldError as e:
        raise WorldError(str(e), e.problems) from None


def describe_world(world: str) -> dict:
    """What a mission may use of a sim world, without starting a simulator: {name, description,
    places: {name: (x [m], y [m], theta [rad])} with `home` and `start` as `places()` gives them,
    checkpoints: count, crates: tag ids}. Raises WorldError when the world does not load."""
    try:
        w = sim2d.load_world(world)
    except sim2d.errors.Sim2dError as e:
        raise WorldError(str(e)) from None
    places = {name: p.as_tuple() for name, p in w.places.items()}
    places.setdefault("home", w.start.as_tuple())
    places.setdefault("start", w.start.as_tuple())
    return {"name": w.name, "description": w.description, "places": places,
            "checkpoints": len(w.checkpoints), "crates": [c.tag_id for c in w.crates]}

"""The simulator: a pymunk world with the MBot Classic, its sensors, crates and forklift.

Usable on its own, like a gym environment::

    from botlab.sim2d import Simulator, load_world
    sim = Simulator(load_world("drive_maze"), seed=1)
    sim.command_body_velocity(0.2, 0.0)
    for _ in range(250):
        sim.step()                       # one control period (default 0.02 s)
    print(sim.true_pose(), sim.encoders().ticks)

Deterministic for a seed: every random draw comes from one `numpy.random.Generator` per
component, derived from the seed. Time is simulated time [s]; nothing reads the wall clock.

Driving: the wheels' ground speed (after slip) moves a kinematic control body; the chassis is
tied to it by a pivot and a gear joint with bounded forces (the pymunk "tank" technique), so the
robot stops at a wall, pushes crates, and the wheels keep spinning (and the encoders counting)
when it is stuck, as on a real floor.

Collisions: `collisions` counts the contacts that began between the robot (its chassis, or the
crate it carries) and a wall edge or a crate on the floor, a crate touched with the fork in its
pallet excepted (`dockings`). A contact that lasts counts once, however many steps it lasts; a
wall edge touched while the robot still touches another (a corner, where two edges meet; the
joint of two edges along one wall, slid past) is the same collision, not a new one.
`collision_log` holds one `Collision` per count: when, where the robot was, what it hit, and when
the contact ended. `stuck_log` holds the periods the robot was stuck (`StuckRule`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymunk

from .crates import CrateState, Forklift, ForkliftParams
from .errors import ConfigError
from .lidar import Lidar, LidarParams, RawScan
from .mbot import Drivetrain, FirmwareOdometry, MBotParams, NormalStream
from .world import World, polygon_edges

WALL, ROBOT, CRATE = 1, 2, 3
#: Collision category bit of crates on the floor: a carried (raised) crate passes over them.
CRATE_CATEGORY = 0b100
GRAVITY = 9.80665  # [m/s^2]


@dataclass(frozen=True)
class ImuParams:
    """Gyro and accelerometer noise of the BHI160 on the MBot control board."""

    gyro_noise: float = 0.005        # white noise std [rad/s]
    gyro_bias: float = 0.002         # constant z bias [rad/s]
    accel_noise: float = 0.02        # [m/s^2]


@dataclass(frozen=True)
class StuckRule:
    """When the robot is stuck: for at least `min_duration` [s] of sim time in a row, in every
    control period its wheels turn (the faster wheel's rim speed, as the encoders see it, at least
    `min_wheel_speed` [m/s]) while its chassis moves at less than `max_ratio` times that speed
    (the chassis' speed: its centre's plus `base_radius` times its turn rate). Pressed against a
    wall or a corner, or pushing what does not move, the wheels spin and the odometry runs on
    while the robot stays where it is."""

    min_wheel_speed: float = 0.05    # [m/s]
    max_ratio: float = 0.25
    min_duration: float = 1.0        # [s]

    def validate(self) -> "StuckRule":
        if not self.min_wheel_speed > 0:
            raise ConfigError(f"stuck.min_wheel_speed must be > 0 m/s, got {self.min_wheel_speed}")
        if not 0 < self.max_ratio < 1:
            raise ConfigError(f"stuck.max_ratio must be in (0, 1), got {self.max_ratio}")
        if not self.min_duration > 0:
            raise ConfigError(f"stuck.min_duration must be > 0 s, got {self.min_duration}")
        return self


@dataclass
class Collision:
    """One counted collision (see the module docstring): `t` when the contact began [s], `x`, `y`,
    `theta` the robot's true pose then [m, rad], `hit` "wall" or "crate" (`crate` its tag id),
    `until` when the contact ended [s] (None while it lasts)."""

    t: float
    x: float
    y: float
    theta: float
    hit: str
    crate: int | None = None
    until: float | None = None


@dataclass
class StuckPeriod:
    """A period the robot was stuck (`StuckRule`): from `t` [s], at `x`, `y` [m], until `until`
    [s] (None while it lasts); meanwhile its wheels drove `wheels_m` [m] (rim travel) and its
    chassis moved `moved_m` [m]."""

    t: float
    x: float
    y: float
    until: float | None = None
    wheels_m: float = 0.0
    moved_m: float = 0.0


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulator can be told. Times in seconds."""

    dt: float = 0.02                 # control period: one `step()` [s]
    substeps: int = 1                # physics steps per control period (50 Hz physics is plenty at <= 0.8 m/s)
    robot: MBotParams = field(default_factory=MBotParams)
    lidar: LidarParams = field(default_factory=LidarParams)
    imu: ImuParams = field(default_factory=ImuParams)
    forklift: ForkliftParams = field(default_factory=ForkliftParams)
    lidar_sees_crates: bool = True
    floor_friction: float = 0.6      # crate-floor friction coefficient
    crate_mass: float = 0.3          # [kg]
    stuck: StuckRule = field(default_factory=StuckRule)

    def validate(self) -> "SimConfig":
        if not 0 < self.dt <= 0.2:
            raise ConfigError(f"dt must be in (0, 0.2] s, got {self.dt}")
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ConfigError(f"substeps must be an integer >= 1, got {self.substeps}")
        self.robot.validate()
        self.lidar.validate()
        self.forklift.validate()
        self.stuck.validate()
        return self


@dataclass(frozen=True)
class EncoderReading:
    """Like mbot_encoders_t: raw ticks and their change (slot 0 left, 1 right, 2 unused)."""

    utime: int
    ticks: tuple[int, int, int]
    delta_ticks: tuple[int, int, int]
    delta_time: int                  # [us]


@dataclass(frozen=True)
class ImuReading:
    """Like mbot_imu_t: gyro [rad/s], accel [m/s^2], yaw of the fusion output [rad]."""

    utime: int
    gyro: tuple[float, float, float]
    accel: tuple[float, float, float]
    angles_rpy: tuple[float, float, float]
    angles_quat: tuple[float, float, float, float]


@dataclass(frozen=True)
class OdometryReading:
    """The firmware's dead-reckoned pose and the body velocity it measured."""

    utime: int
    x: float
    y: float
    theta: float
    vx: float
    wz: float


def _seed_streams(seed: int | None, n: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


class Simulator:
    """One simulated MBot in one world. See the module docstring."""

    def __init__(self, world: World, config: SimConfig | None = None, seed: int | None = 0):
        self.world = world
        self.config = (config or SimConfig()).validate()
        rng_drive, rng_lidar, rng_imu, self._rng_camera = _seed_streams(seed, 4)
        self.seed = seed
        self.time = 0.0
        self.collisions = 0
        self.dockings = 0                   # crate contacts with the fork in its pallet
        self.collision_log: list[Collision] = []
        self._open_contacts: dict[tuple[int, int], Collision] = {}
        self._contact_time = 0.0            # the time at the end of the physics step under way [s]
        self.stuck_log: list[StuckPeriod] = []
        self._stuck_run: StuckPeriod | None = None   # the stuck-looking periods in a row so far
        self.distance = 0.0
        self._imu_noise = NormalStream(rng_imu)
        params = self.config.robot
        self.drivetrain = Drivetrain(params, rng_drive)
        self.odometry_state = FirmwareOdometry(params, world.start.x, world.start.y, world.start.theta)
        self._ticks = self.drivetrain.ticks()
        self._last_enc_utime = 0
        self._odo_v = (0.0, 0.0)
        self._space = self._build_space()
        self.lidar = Lidar(self.config.lidar, rng_lidar)
        self.lidar.record(0.0, *self.true_pose())
        self._scans: list[RawScan] = []
        self._yaw_integral = 0.0
        self._gyro_z = 0.0
        self._accel = (0.0, 0.0)
        self._last_v = (0.0, 0.0)
        self.events: list[tuple[float, str, int]] = []
        self._camera = None
        self._crates_dirty = True

    # --- construction ---------------------------------------------------------------------
    def _build_space(self) -> pymunk.Space:
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.collision_slop = 0.0005       # metres, not pixels (pymunk's default is 0.1)
        space.iterations = 10
        walls = []
        for x1, y1, x2, y2 in self.world.edges:
            seg = pymunk.Segment(space.static_body, (x1, y1), (x2, y2), 0.001)
            seg.collision_type = WALL
            seg.friction = 0.5
            walls.append(seg)
        space.add(*walls)
        p = self.config.robot
        moment = pymunk.moment_for_circle(p.mass, 0.0, p.body_radius)
        self.body = pymunk.Body(p.mass, moment)
        self.body.position = (self.world.start.x, self.world.start.y)
        self.body.angle = self.world.start.theta
        shape = pymunk.Circle(self.body, p.body_radius)
        shape.collision_type = ROBOT
        shape.friction = 0.3
        self._control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self._control.position = self.body.position
        pivot = pymunk.PivotJoint(self._control, self.body, (0.0, 0.0), (0.0, 0.0))
        pivot.max_bias = 0.0
        pivot.max_force = 30.0 * p.mass     # wheel traction [N]
        gear = pymunk.GearJoint(self._control, self.body, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = 3.0 * p.mass       # [N m]
        space.add(self.body, shape, self._control, pivot, gear)
        space.on_collision(ROBOT, WALL, begin=self._count_collision, separate=self._end_contact)
        space.on_collision(ROBOT, CRATE, begin=self._count_crate_contact, separate=self._end_contact)
        self.forklift = Forklift(self.config.forklift)
        self._crate_bodies: dict[int, pymunk.Body] = {}
        self._carried_shape: pymunk.Poly | None = None
        for spec in self.world.crates:
            crate = CrateState.from_spec(spec)
            self.forklift.crates[crate.tag_id] = crate
        for crate in self.forklift.crates.values():
            if crate.level == 0:
                self._add_crate_body(space, crate)
        return space

    def _add_crate_body(self, space: pymunk.Space, crate: CrateState) -> None:
        mass = self.config.crate_mass
        half = crate.size / 2.0
        body = pymunk.Body(mass, pymunk.moment_for_box(mass, (crate.size, crate.size)))
        body.position = (crate.x, crate.y)
        body.angle = crate.theta
        shape = pymunk.Poly.create_box(body, (crate.size, crate.size))
        shape.collision_type = CRATE
        shape.filter = pymunk.ShapeFilter(categories=CRATE_CATEGORY)
        shape.friction = 0.5
        # Floor friction: a velocity-only pivot and gear to the static body, force-bounded.
        pivot = pymunk.PivotJoint(space.static_body, body, (0.0, 0.0), (0.0, 0.0))
        pivot.max_bias = 0.0
        pivot.max_force = self.config.floor_friction * mass * GRAVITY
        gear = pymunk.GearJoint(space.static_body, body, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = self.config.floor_friction * mass * GRAVITY * half
        space.add(body, shape, pivot, gear)
        self._crate_bodies[crate.tag_id] = body

    def _count_collision(self, arbiter, space, data) -> None:
        # Still touching a wall: this edge is part of that collision (it ends with its last edge).
        touching = next((e for e in self._open_contacts.values() if e.hit == "wall"), None)
        if touching is not None:
            self._open_contacts[self._contact_key(arbiter)] = touching
            return
        self.collisions += 1
        self._log_collision(arbiter, "wall", None)

    def _count_crate_contact(self, arbiter, space, data) -> None:
        """A touch of a crate counts as a collision unless the robot is docking with it: the
        fork in the crate's pallet, as when picking it up or setting a crate on its stack."""
        body = next((sh.body for sh in arbiter.shapes if sh.collision_type == CRATE), None)
        tag = next((t for t, b in self._crate_bodies.items() if b is body), None)
        pose = (self.body.position.x, self.body.position.y, self.body.angle)
        crate = self.forklift.crates.get(tag)  # type: ignore[arg-type]  # None finds no crate
        if crate is not None and self.forklift.docked_with(crate, pose):
            self.dockings += 1
        else:
            self.collisions += 1
            self._log_collision(arbiter, "crate", tag)

    @staticmethod
    def _contact_key(arbiter) -> tuple[int, int]:
        a, b = arbiter.shapes
        return (id(a), id(b)) if id(a) < id(b) else (id(b), id(a))

    def _log_collision(self, arbiter, hit: str, crate: int | None) -> None:
        # Called while pymunk steps: the body is already at its pose at the end of the step.
        pos = self.body.position
        event = Collision(self._contact_time, pos.x, pos.y, math.remainder(self.body.angle, 2.0 * math.pi),
                          hit, crate)
        self.collision_log.append(event)
        self._open_contacts[self._contact_key(arbiter)] = event

    def _end_contact(self, arbiter, space, data) -> None:
        """A contact ended (also called when a shape in contact is removed): close its event once
        none of its edges is touched any more."""
        event = self._open_contacts.pop(self._contact_key(arbiter), None)
        if event is not None and not any(e is event for e in self._open_contacts.values()):
            event.until = self._contact_time

    # --- commands ---------------------------------------------------------------------------
    def command_body_velocity(self, vx: float, wz: float) -> None:
        """Body velocity command (MBOT_VEL_CMD): vx [m/s] forward, wz [rad/s] CCW."""
        self.drivetrain.command_body_velocity(float(vx), float(wz))

    def command_wheel_velocity(self, left: float, right: float) -> None:
        """Wheel rate command [rad/s] in each wheel's frame (MBOT_MOTOR_VEL_CMD)."""
        self.drivetrain.command_wheel_velocity(float(left), float(right))

    def command_pwm(self, left: float, right: float) -> None:
        """Raw duty command -1..1 per motor (MBOT_MOTOR_PWM_CMD)."""
        self.drivetrain.command_pwm(float(left), float(right))

    def command_fork_height(self, height: float) -> None:
        """Fork target height [m]; the fork moves there at the servo rate."""
        self.forklift.command(height)

    def reset_odometry(self, x: float, y: float, theta: float) -> None:
        """MBOT_ODOMETRY_RESET: replace the firmware's dead-reckoned pose."""
        self.odometry_state.reset(x, y, theta)

    def teleport(self, x: float, y: float, theta: float) -> None:
        """Move the robot to a pose at once (the kidnapped-robot test): the wheels, encoders and
        odometry notice nothing."""
        for body in (self.body, self._control):
            body.position = (float(x), float(y))
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
        self.body.angle = float(theta)
        self._space.reindex_shapes_for_body(self.body)
        self.lidar.record(self.time, float(x), float(y), float(theta))

    # --- time -------------------------------------------------------------------------------
    def step(self) -> None:
        """Advance one control period: motors, physics, forklift, then the sensors."""
        cfg = self.config
        h = cfg.dt / cfg.substeps
        body, control, drivetrain, forklift = self.body, self._control, self.drivetrain, self.forklift
        pos = body.position
        px, py, pth = pos.x, pos.y, body.angle
        rim, base = cfg.robot.wheel_radius, cfg.robot.base_radius
        wheels_d = moved_d = 0.0              # this period's wheel (rim) and chassis travel [m]
        for _ in range(cfg.substeps):
            drivetrain.step(h)
            vx, wz = drivetrain.ground_velocity()
            # Drive along the heading at mid-step: the chassis turns during the step, and the
            # heading at its start would make it skid sideways by vx * wz * h / 2 every step.
            th = body.angle + 0.5 * body.angular_velocity * h
            control.velocity = (vx * math.cos(th), vx * math.sin(th))
            control.angular_velocity = wz
            t_next = self.time + h
            self._contact_time = t_next
            self._space.step(h)
            self.time = t_next
            pos = body.position
            th = body.angle
            d = math.hypot(pos.x - px, pos.y - py)
            self.distance += d
            wl, wr = drivetrain.last_omega
            wheels_d += rim * max(abs(wl), abs(wr)) * h
            moved_d += d + base * abs(th - pth)
            px, py, pth = pos.x, pos.y, th
            self.lidar.record(self.time, px, py, th)
            if forklift.height != forklift.target or forklift.holding is not None:
                self._sync_crates()
                for kind, tag in forklift.step(h, (px, py, th)):
                    self._on_fork_event(kind, tag)
        self._crates_dirty = True
        self._update_stuck(wheels_d, moved_d)
        self._update_encoders_and_odometry()
        self._update_imu(th)
        self._scans.extend(self.lidar.advance(self.time, self._lidar_edges))

    def _update_stuck(self, wheels_d: float, moved_d: float) -> None:
        """Apply the StuckRule to the period just stepped (wheel and chassis travel [m])."""
        rule, dt = self.config.stuck, self.config.dt
        run = self._stuck_run
        if wheels_d >= rule.min_wheel_speed * dt and moved_d < rule.max_ratio * wheels_d:
            if run is None:
                pos = self.body.position
                run = self._stuck_run = StuckPeriod(self.time - dt, pos.x, pos.y)
            run.wheels_m += wheels_d
            run.moved_m += moved_d
            if self.time - run.t >= rule.min_duration - 1e-9 and (not self.stuck_log or self.stuck_log[-1] is not run):
                self.stuck_log.append(run)
        elif run is not None:
            if self.stuck_log and self.stuck_log[-1] is run:
                run.until = self.time - dt
            self._stuck_run = None

    @property
    def stuck(self) -> bool:
        """Whether the robot is stuck now (the last entry of `stuck_log` still lasts)."""
        return bool(self.stuck_log) and self.stuck_log[-1] is self._stuck_run

    def _update_encoders_and_odometry(self) -> None:
        ticks = self.drivetrain.ticks()
        delta = (ticks[0] - self._ticks[0], ticks[1] - self._ticks[1])
        self._ticks = ticks
        utime = self.utime
        dt_us = utime - self._last_enc_utime
        self._last_enc_utime = utime
        self._enc = EncoderReading(utime, (ticks[0], ticks[1], 0), (delta[0], delta[1], 0), dt_us)
        self._odo_v = self.odometry_state.update(delta, dt_us * 1e-6)

    def _update_imu(self, th: float) -> None:
        p = self.config.imu
        wz = self.body.angular_velocity
        v = self.body.velocity
        vx_body = v.x * math.cos(th) + v.y * math.sin(th)
        vy_body = -v.x * math.sin(th) + v.y * math.cos(th)
        dt = self.config.dt
        ax = (vx_body - self._last_v[0]) / dt - wz * vy_body
        ay = (vy_body - self._last_v[1]) / dt + wz * vx_body
        self._last_v = (vx_body, vy_body)
        n = self._imu_noise
        self._gyro_z = wz + p.gyro_bias + p.gyro_noise * n.next()
        self._accel = (ax + p.accel_noise * n.next(), ay + p.accel_noise * n.next())
        self._yaw_integral += self._gyro_z * dt

    # --- crates -----------------------------------------------------------------------------
    def _on_fork_event(self, kind: str, tag: int) -> None:
        crate = self.forklift.crates[tag]
        self.events.append((self.time, kind, tag))
        if kind == "lifted":
            body = self._crate_bodies.pop(tag, None)
            if body is not None:
                self._space.remove(body, *body.shapes, *body.constraints)
            # The crate becomes part of the robot: it collides with walls as the robot does.
            local = self.body.world_to_local((crate.x, crate.y))
            rel = crate.theta - self.body.angle
            c, s = math.cos(rel), math.sin(rel)
            half = crate.size / 2.0
            verts = [(local.x + c * dx - s * dy, local.y + s * dx + c * dy)
                     for dx, dy in ((half, half), (-half, half), (-half, -half), (half, -half))]
            shape = pymunk.Poly(self.body, verts)
            shape.collision_type = ROBOT
            shape.filter = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ CRATE_CATEGORY)
            self._space.add(shape)
            self._carried_shape = shape
            self._carried_offset = (local.x, local.y, rel)
        elif kind in ("placed", "fell"):
            if self._carried_shape is not None:
                self._space.remove(self._carried_shape)
                self._carried_shape = None
            if crate.level == 0:
                self._add_crate_body(self._space, crate)

    def _sync_crates(self) -> None:
        """Copy crate poses from their bodies (done lazily: crates are read far less often than
        the physics steps)."""
        self._crates_dirty = False
        if not self.forklift.crates:
            return
        for tag, body in self._crate_bodies.items():
            crate = self.forklift.crates[tag]
            crate.x, crate.y, crate.theta = body.position.x, body.position.y, body.angle
        held = self.forklift.holding
        if held is not None:
            lx, ly, rel = self._carried_offset
            pos = self.body.local_to_world((lx, ly))
            crate = self.forklift.crates[held]
            crate.x, crate.y, crate.theta = pos.x, pos.y, self.body.angle + rel
        # Stacked crates ride on the crate below them.
        for crate in self.forklift.crates.values():
            if crate.resting_on is not None and not crate.carried:
                below = self.forklift.crates[crate.resting_on]
                crate.x, crate.y = below.x, below.y

    def _lidar_edges(self) -> np.ndarray:
        if not self.config.lidar_sees_crates or not self.forklift.crates:
            return self.world.edges
        if self._crates_dirty:
            self._sync_crates()
        crate_edges = [polygon_edges(c.footprint()) for c in self.forklift.crates.values()
                       if c.level == 0 or c.carried]
        return np.vstack([self.world.edges, *crate_edges]) if crate_edges else self.world.edges

    # --- observations -----------------------------------------------------------------------
    @property
    def utime(self) -> int:
        """Simulated time in integer microseconds."""
        return int(round(self.time * 1e6))

    def true_pose(self) -> tuple[float, float, float]:
        """Ground truth (x [m], y [m], theta [rad] wrapped to (-pi, pi])."""
        th = math.remainder(self.body.angle, 2.0 * math.pi)
        return (self.body.position.x, self.body.position.y, math.pi if th == -math.pi else th)

    def true_velocity(self) -> tuple[float, float]:
        """Ground-truth body velocity (vx [m/s], wz [rad/s])."""
        v, th = self.body.velocity, self.body.angle
        return (v.x * math.cos(th) + v.y * math.sin(th), self.body.angular_velocity)

    def encoders(self) -> EncoderReading | None:
        """The last encoder reading (None before the first step)."""
        return getattr(self, "_enc", None)

    def odometry(self) -> OdometryReading | None:
        """The firmware's dead-reckoned pose (None before the first step)."""
        if not hasattr(self, "_enc"):
            return None
        o = self.odometry_state
        return OdometryReading(self._enc.utime, o.x, o.y, o.theta, *self._odo_v)

    def imu(self) -> ImuReading | None:
        """The last IMU sample (None before the first step)."""
        if not hasattr(self, "_enc"):
            return None
        yaw = math.remainder(self.world.start.theta + self._yaw_integral, 2.0 * math.pi)
        quat = (math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0))
        ax, ay = self._accel
        return ImuReading(self.utime, (0.0, 0.0, self._gyro_z), (ax, ay, GRAVITY), (0.0, 0.0, yaw), quat)

    def pop_scans(self) -> list[RawScan]:
        """Scans completed since the last call, oldest first."""
        scans, self._scans = self._scans, []
        return scans

    def crates(self) -> list[CrateState]:
        """Every crate's current state."""
        if self._crates_dirty:
            self._sync_crates()
        return list(self.forklift.crates.values())

    def render_camera(self):
        """The camera image now (BGR uint8, 640x480 by default); rendered only when asked."""
        if self._camera is None:
            from .camera import CameraRenderer   # optional: costs nothing unless used
            self._camera = CameraRenderer(self.world, seed=int(self._rng_camera.integers(2**31)))
        from .camera import CrateView
        if self._crates_dirty:
            self._sync_crates()
        views = [CrateView(tag_id=c.tag_id, x=c.x, y=c.y, theta=c.theta, z=c.z, size=c.size, tag_size=c.tag_size)
                 for c in self.forklift.crates.values()]
        return self._camera.render(self.true_pose(), views)

    def camera_matrix(self) -> np.ndarray:
        """The camera's 3x3 intrinsic matrix K [px]."""
        from .camera import CameraModel
        model = self._camera.model if self._camera is not None else CameraModel()
        return model.intrinsic_matrix()

"""Robot profiles: the geometry that turns a log's raw encoder ticks into odometry.

Figures from `shared/reference/botlab_data_formats.md` section (g):

| profile        | wheel                    | base radius (half track) | ticks/rev | raw counts forward |
|----------------|--------------------------|--------------------------|-----------|--------------------|
| `mbot_classic` | radius 0.04185 m         | 0.07786 m                | 3744      | left +, right -    |
| `maebot`       | circumference 0.100528 m | 0.04 m (track 0.08 m)    | 1200      | both +             |
| `maebot_eecs467` | diameter 0.032 m       | 0.04 m (track 0.08 m)    | 480       | both +             |
| `mbot_bbb`     | diameter 0.08 m          | 0.075 m (track 0.15 m)   | 1632      | both +             |

The 2017-2021 MBot ran on a BeagleBone Blue: 48-count encoders on 34:1 motors, 80 mm wheels,
0.15 m track (the course's `mbot_defs.h`, as in RazorInk/OmniDrive-BotLab src/mbot/mbot_defs.h);
its logs (`mbot_encoder_t`) count both wheels up when driving forward, and their ODOMETRY channel
is these ticks integrated with these figures (2017-12-08 log: 2.513 m from the ticks, 2.518 m
logged). W22-W23 robots logged the same message types from a Pico: give `--robot mbot_classic`
for those when they carry no odometry channel.

The EECS 467 Maebot (W14-W15) is the same chassis with a 16-count encoder on a 30:1 gearbox
(hymanc/botlab `src/botlab/odometry.c`: WHEEL_DIAMETER 0.032, TICKS_PER_REVOLUTION 16 x
GEAR_RATIO 30, WHEEL_BASELINE 0.080; the same figures in the students' EECS 467 code). Its lidar
sits at the robot's centre, as every course's code assumes (no offset constant exists).

    profile = get_profile("maebot")
    odo = EncoderOdometry(profile)
    vx, wz = odo.update(delta_left, delta_right, dt)     # raw tick changes, seconds

A profile that drives (the MBot Classic) also has a footprint (`hal.messages.Footprint`): the
chassis circle, 0.10 m in radius (sim2d's `MBotParams.body_radius`, the circle the simulator
collides), and the clearance margin its paths keep beyond it by default,
`MBOT_CLEARANCE_MARGIN` (below). The planning and exploration nodes' clearances default to
their sum, 0.16 m. The older robots' profiles only replay logs and have no footprint.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Iterable

from .messages import Footprint, RobotInfo
from .errors import HalError

#: The clearance a path of the MBot Classic keeps beyond its 0.10 m chassis circle by default
#: [m]: what lies between a plan on the SLAM map and the robot's true body, on the 0.025 m
#: course grid, measured in sim on generated 5 x 5 mazes (docs/planning.md, "Clearance"):
#:
#: * the map's cells: the planner measures from cell centres, and a wall's face may lie half a
#:   cell diagonal nearer than the centre of its cell: 0.025 * sqrt(2) / 2 = 0.018 m;
#: * path tracking: follow_plan's turn-drive-turn counts a corner reached within its tolerance
#:   (0.05 m) and heads for the next one from there, so it cuts corners (the inside of a turn,
#:   where a wall's end is): up to 0.03-0.04 m off the path;
#: * the pose relative to the map (SLAM): about 0.01 m.
#:
#: Summed and rounded: 0.06 m. With it, exploring 5 x 5 mazes keeps the body 0.012 m or more
#: off the walls (seeds 1-10); with 0.03 m the body came within 0.002 m of them, and with none
#: (a clearance of the body radius) it touched them 8 to 25 times a run. (The number is written
#: once, as `RobotInfo.clearance_margin`'s default: the MBot Classic's.)
MBOT_CLEARANCE_MARGIN = RobotInfo.clearance_margin


@dataclass(frozen=True)
class RobotProfile:
    """A differential-drive robot as its encoders see it.

    `encoder_polarity` (left, right) turns raw tick changes into forward-positive wheel rotation:
    (+1, -1) on the MBot Classic, whose right encoder counts down when driving forward.
    """

    name: str
    description: str
    wheel_radius: float              # [m]
    base_radius: float               # [m] robot centre to wheel midpoint (half the track)
    ticks_per_rev: float             # encoder ticks per wheel revolution
    encoder_polarity: tuple[int, int]
    encoder_channel: str
    body_radius: float | None = None        # [m] the circle that holds the chassis (None: not known)
    clearance_margin: float | None = None   # [m] default clearance of its paths beyond body_radius

    @property
    def footprint(self) -> Footprint | None:
        """The robot as an obstacle (body radius, clearance margin), or None when not known."""
        if self.body_radius is None or self.clearance_margin is None:
            return None
        return Footprint(self.body_radius, self.clearance_margin, self.name)

    @property
    def track(self) -> float:
        """Wheel separation [m]."""
        return 2.0 * self.base_radius

    @property
    def wheel_circumference(self) -> float:
        return 2.0 * math.pi * self.wheel_radius

    @property
    def metres_per_tick(self) -> float:
        return self.wheel_circumference / self.ticks_per_rev

    def body_velocity(self, delta_left: int, delta_right: int, dt: float) -> tuple[float, float]:
        """(vx [m/s], wz [rad/s]) from raw tick changes over dt [s], as the MBot firmware computes it."""
        if dt <= 0:
            return 0.0, 0.0
        per_tick = 2.0 * math.pi / self.ticks_per_rev
        omega_l = self.encoder_polarity[0] * delta_left * per_tick / dt    # forward-positive [rad/s]
        omega_r = self.encoder_polarity[1] * delta_right * per_tick / dt
        r, b = self.wheel_radius, self.base_radius
        return r * (omega_l + omega_r) / 2.0, r * (omega_r - omega_l) / (2.0 * b)


#: The MBot Classic's motor calibration, the report's Table II (concrete floor): per wheel, the
#: firmware's duty = slope * omega + intercept lines (duty per rad/s, duty) in the wheel's
#: outward-axis frame, as its FRAM holds them (the same numbers as `sim2d.mbot.TABLE_II`). The
#: mbot backend takes them as the robot's wheel limits unless its `motor_calibration` option
#: gives the robot's own (`botlab calibrate` measures them).
MBOT_CLASSIC_CALIBRATION = {
    "left": {"slope_pos": 0.050927, "intercept_pos": 0.064994, "slope_neg": 0.058345, "intercept_neg": -0.043988},
    "right": {"slope_pos": 0.062507, "intercept_pos": 0.061415, "slope_neg": 0.056040, "intercept_neg": -0.078355},
}

MBOT_CLASSIC = RobotProfile(
    name="mbot_classic",
    description=f"MBot Classic (2019-2025): wheel radius {RobotInfo.wheel_radius} m, base radius {RobotInfo.base_radius} m, "
                f"48 x 78 = {RobotInfo.ticks_per_rev:.0f} ticks/rev",
    # the one place these are written is hal.messages.RobotInfo (whose defaults are this robot's)
    wheel_radius=RobotInfo.wheel_radius,
    base_radius=RobotInfo.base_radius,
    ticks_per_rev=RobotInfo.ticks_per_rev,
    encoder_polarity=(1, -1),
    encoder_channel="MBOT_ENCODERS",
    body_radius=RobotInfo.body_radius,
    clearance_margin=MBOT_CLEARANCE_MARGIN,
)

MAEBOT = RobotProfile(
    name="maebot",
    description="Maebot (2015-2018): wheel circumference 0.100528 m, wheelbase 0.08 m, 1200 ticks/rev",
    wheel_radius=0.100528 / (2.0 * math.pi),
    base_radius=0.04,
    ticks_per_rev=1200.0,
    encoder_polarity=(1, 1),
    encoder_channel="MAEBOT_ENCODERS",
)

MAEBOT_EECS467 = RobotProfile(
    name="maebot_eecs467",
    description="EECS 467 Maebot (2014-2015): wheel diameter 0.032 m, wheelbase 0.08 m, 16 x 30 = 480 ticks/rev",
    wheel_radius=0.016,
    base_radius=0.04,
    ticks_per_rev=480.0,
    encoder_polarity=(1, 1),
    encoder_channel="MAEBOT_MOTOR_FEEDBACK",
)

MBOT_BBB = RobotProfile(
    name="mbot_bbb",
    description="MBot on the BeagleBone Blue (2017-2021): wheel diameter 0.08 m, track 0.15 m, 48 x 34 = 1632 "
                "ticks/rev",
    wheel_radius=0.04,
    base_radius=0.075,
    ticks_per_rev=1632.0,
    encoder_polarity=(1, 1),
    encoder_channel="MBOT_ENCODERS",
)

PROFILES: dict[str, RobotProfile] = {p.name: p for p in (MBOT_CLASSIC, MBOT_BBB, MAEBOT, MAEBOT_EECS467)}

#: The robot that recorded each message generation's logs (hal.lcm.GENERATIONS).
GENERATION_PROFILES = {"mbot_lcm_msgs": MBOT_CLASSIC, "botlab2019": MBOT_BBB, "maebot2018": MAEBOT,
                       "eecs467_2014": MAEBOT_EECS467}


def get_profile(name: "str | RobotProfile") -> RobotProfile:
    """A profile by name ("mbot_classic", "maebot"); HalError with a suggestion otherwise."""
    if isinstance(name, RobotProfile):
        return name
    key = str(name).lower().replace("-", "_")
    if key in PROFILES:
        return PROFILES[key]
    hint = difflib.get_close_matches(key, PROFILES, n=1)
    suggestion = f" (did you mean '{hint[0]}'?)" if hint else ""
    raise HalError(f"unknown robot profile '{name}'{suggestion}; profiles: {', '.join(sorted(PROFILES))}")


def profile_for(channels: Iterable[str], types: Iterable[str] = (), generation: str | None = None) -> RobotProfile:
    """The profile that recorded a log: the one of its message `generation` when given, else from
    its channels / (qualified) type names: the EECS 467 Maebot for its types, the 2015-2018
    Maebot for its channels or types, else the MBot Classic."""
    if generation in GENERATION_PROFILES:
        return GENERATION_PROFILES[generation]
    channels, types = set(channels), set(types)
    if any(t.startswith("eecs467_2014.") for t in types):
        return MAEBOT_EECS467
    if any(c.startswith("MAEBOT_") or c == "RPLIDAR_LASER" for c in channels) or \
            any(t.startswith("maebot2018.") for t in types):
        return MAEBOT
    return MBOT_CLASSIC


class EncoderOdometry:
    """Dead reckoning from encoder ticks with the MBot firmware's convention: forward-Euler
    integration of the encoder body velocity (heading before the update), theta wrapped to
    (-pi, pi]."""

    def __init__(self, profile: RobotProfile, x: float = 0.0, y: float = 0.0, theta: float = 0.0):
        self.profile = profile
        self.x, self.y, self.theta = float(x), float(y), float(theta)

    def update(self, delta_left: int, delta_right: int, dt: float) -> tuple[float, float]:
        """Integrate one reading; returns the body velocity (vx, wz)."""
        if dt <= 0:
            return 0.0, 0.0
        vx, wz = self.profile.body_velocity(delta_left, delta_right, dt)
        self.x += vx * math.cos(self.theta) * dt
        self.y += vx * math.sin(self.theta) * dt
        th = math.remainder(self.theta + wz * dt, 2.0 * math.pi)
        self.theta = math.pi if th == -math.pi else th
        return vx, wz

    def reset(self, x: float, y: float, theta: float) -> None:
        self.x, self.y, self.theta = float(x), float(y), float(theta)

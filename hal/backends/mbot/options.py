"""The mbot backend's options: `MbotOptions.parse(options)` checks them all before anything opens.

Options:
  port               the Pico's protocol port; None: /dev/mbot_lcm, else USB 2e8a:000b interface 2
  baudrate           115200 (irrelevant for USB CDC; 1200 is refused)
  lidar_port         the RPLidar's port; None: /dev/rplidar, else USB 10c4:ea60 (none found: no
                     lidar); False: no lidar
  lidar_options      dict of `hal.mbot.rplidar.Rplidar` options (mount_yaw, ray_times, timeout)
  camera             None (no camera), a device index or path, a GStreamer pipeline, a video file,
                     "libcamera" (the Pi camera through libcamerasrc) or "auto" (first V4L2 camera)
  camera_options     dict of `hal.mbot.camera.Camera` options (width, height, fps, rotate, K, dist,
                     fourcc, api); K and dist as arrays (load them with plugins.vision.load_intrinsics)
  servos             None (no forklift), a `hal.mbot.servos.ServoBus`, or a dict:
                     {type: dynamixel, port, ids, model, baudrate, direction_gpio, max_speed} or
                     {type: pwm, channels: [[chip, channel], ...], frequency, sysfs_root}
  forklift_config    a `hal.forklift.ForkliftConfig` or its dict (default ForkliftConfig())
  period             control period [s] (default 0.02)
  timesync_rate      MBOT_TIMESYNC per second (default 5; at least 2)
  connect_timeout    [s] for the first valid frame after the first timesync (default 1.0)
  telemetry_timeout  [s] of telemetry silence mid-run that ends the run (default 0.3)
  lidar_timeout      [s] for the first revolution, and of lidar silence mid-run (default 3.0)
  start              (x, y, theta) the odometry is reset to on connect (default (0, 0, 0))
  reset_odometry     send MBOT_ODOMETRY_RESET(start) on connect (default True; the Pico keeps
                     its pose across host sessions otherwise)
  places             named places {name: [x, y, theta]}; `home` and `start` default to `start`
  log                LCM log path, "auto" (default: logs/mbot-YYYYmmdd-HHMMSS.lcm) or None
  motor_calibration  the duty/speed lines the Pico's FRAM holds, {left: {slope_pos, intercept_pos,
                     slope_neg, intercept_neg}, right: {...}} (`botlab calibrate --json` prints
                     them); they give `info.wheel_limits`, the wheel speeds the host's safety layer
                     keeps body commands within (default: the report's Table II,
                     `hal.profiles.MBOT_CLASSIC_CALIBRATION`; None: no wheel limits)
  response_lag       [s] from a drive command to the motion it asks for showing in the odometry
                     read, as `info.response_lag` (default 0.1: the firmware acts on it at its
                     next 40 ms tick, 20 ms on average; the motors' lag, ~50 ms; the telemetry
                     read is 0-40 ms old; `botlab bench serial` measures the link's part)

Options a mission gives its simulator (world, seed, dt, substeps, camera_rate, realtime, robot,
lidar, imu, forklift) are ignored, so `botlab run mission.yaml --backend mbot` runs a mission
written for sim as it is.
"""

from __future__ import annotations

import difflib
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

from ...forklift import ForkliftConfig
from ...messages import WheelLimits, wrap_angle
from ...profiles import MBOT_CLASSIC, MBOT_CLASSIC_CALIBRATION
from ...robot import HalError

log = logging.getLogger(__package__)      # the backend's one logger, botlab.hal.backends.mbot

OPTIONS = ("port", "baudrate", "lidar_port", "lidar_options", "camera", "camera_options", "servos",
           "forklift_config", "period", "timesync_rate", "connect_timeout", "telemetry_timeout", "lidar_timeout",
           "start", "reset_odometry", "places", "log", "motor_calibration", "response_lag")
#: Options of the sim backend that a mission may carry; the mbot backend ignores them.
SIM_OPTIONS = ("world", "seed", "dt", "substeps", "camera_rate", "realtime", "robot", "lidar", "imu", "forklift")

DEFAULT_BAUDRATE = 115200
FORBIDDEN_BAUDRATE = 1200                      # reboots the Pico into BOOTSEL (§1.3)
MIN_TIMESYNC_RATE = 2.0                        # Hz: the firmware's watchdog is 1 s (§4.2)
DEFAULT_RESPONSE_LAG = 0.1                     # [s] see the response_lag option

Pose3 = tuple[float, float, float]


@dataclass(frozen=True)
class MbotOptions:
    """The options, checked and normalised (see the module docstring for each one's meaning).

    `given` holds the backend's options as they were passed, `ignored` the simulator's that a
    mission carried. `lidar_port` is False for no lidar, None to find one. `places` includes
    `home` and `start`. `wheel_limits` comes from `motor_calibration`; `log_path` from `log`.
    """

    given: dict
    ignored: dict
    port: str | None
    baudrate: int
    lidar_port: str | bool | None
    lidar_options: dict
    camera: object
    camera_options: dict
    servos: object
    forklift_config: ForkliftConfig
    period: float
    timesync_rate: float
    connect_timeout: float
    telemetry_timeout: float
    lidar_timeout: float
    start: Pose3
    reset_odometry: bool
    places: dict[str, Pose3]
    wheel_limits: WheelLimits | None
    response_lag: float
    log_path: Path | None

    @classmethod
    def parse(cls, options: dict) -> MbotOptions:
        """The options checked, in the order the backend always checked them: the first bad one
        raises a `HalError` naming it, its value and what it must be."""
        unknown = [k for k in options if k not in OPTIONS and k not in SIM_OPTIONS]
        if unknown:
            hint = difflib.get_close_matches(unknown[0], OPTIONS, n=1)
            suggestion = f" (did you mean '{hint[0]}'?)" if hint else f" (options: {', '.join(OPTIONS)})"
            raise HalError(f"mbot backend: unknown option '{unknown[0]}'{suggestion}")
        ignored = {k: options[k] for k in SIM_OPTIONS if k in options}
        if ignored:
            log.info("mbot backend: ignoring the simulator's options %s", ", ".join(ignored))
        baudrate = int(options.get("baudrate", DEFAULT_BAUDRATE))
        if baudrate == FORBIDDEN_BAUDRATE:
            raise HalError("mbot option baudrate=1200 is refused: on the MBot's Pico, 1200 baud reboots it into "
                           "its bootloader (BOOTSEL); the rate is irrelevant for USB CDC, use 115200")
        lidar_port = options.get("lidar_port")
        lidar_options = dict(options.get("lidar_options") or {})
        camera_options = dict(options.get("camera_options") or {})
        fc = options.get("forklift_config")
        try:
            forklift_config = fc if isinstance(fc, ForkliftConfig) else (
                ForkliftConfig.from_dict(fc) if fc else ForkliftConfig())
        except TypeError as e:
            raise HalError(f"mbot option forklift_config: {e}") from None
        period = float(options.get("period", 0.02))
        if not 0.001 <= period <= 1.0:
            raise HalError(f"mbot option period must be in [0.001, 1] s, got {period}")
        timesync_rate = float(options.get("timesync_rate", 5.0))
        if not timesync_rate >= MIN_TIMESYNC_RATE:
            raise HalError(f"mbot option timesync_rate must be >= {MIN_TIMESYNC_RATE:g} Hz (the firmware stops the "
                           f"motors after 1 s without timesync), got {timesync_rate}")
        timeouts = {name: float(options.get(name, default)) for name, default in
                    (("connect_timeout", 1.0), ("telemetry_timeout", 0.3), ("lidar_timeout", 3.0))}
        for name, value in timeouts.items():
            if not value > 0:
                raise HalError(f"mbot option {name} must be > 0 s, got {value}")
        start = _pose3(options.get("start", (0.0, 0.0, 0.0)), "start")
        places = {"home": start, "start": start}
        for name, pose in (options.get("places") or {}).items():
            places[str(name)] = _pose3(pose, f"places.{name}")
        cal = options.get("motor_calibration", MBOT_CLASSIC_CALIBRATION)
        try:
            wheel_limits = None if cal is None else WheelLimits.from_calibration(
                cal["left"], cal["right"], MBOT_CLASSIC.wheel_radius)
        except (KeyError, TypeError, ValueError, ZeroDivisionError) as e:
            raise HalError(f"mbot option motor_calibration: expected {{left: {{slope_pos, intercept_pos, slope_neg, "
                           f"intercept_neg}}, right: {{...}}}} with slopes > 0 and |intercepts| < 1 ({e})") from None
        response_lag = float(options.get("response_lag", DEFAULT_RESPONSE_LAG))
        if not 0.0 <= response_lag <= 1.0:
            raise HalError(f"mbot option response_lag must be in [0, 1] s, got {response_lag}")
        log_opt = options.get("log", "auto")
        if log_opt == "auto":
            log_opt = Path("logs") / time.strftime("mbot-%Y%m%d-%H%M%S.lcm")
        return cls(
            given={k: v for k, v in options.items() if k in OPTIONS}, ignored=ignored,
            port=options.get("port"), baudrate=baudrate,
            lidar_port=False if lidar_port in (False, "none", "off", "") else lidar_port,
            lidar_options=lidar_options, camera=options.get("camera"), camera_options=camera_options,
            servos=options.get("servos"), forklift_config=forklift_config,
            period=period, timesync_rate=timesync_rate, **timeouts,
            start=start, reset_odometry=bool(options.get("reset_odometry", True)), places=places,
            wheel_limits=wheel_limits, response_lag=response_lag, log_path=Path(log_opt) if log_opt else None)


def _pose3(value, what: str) -> Pose3:
    try:
        v = [float(x) for x in value]
    except (TypeError, ValueError):
        raise HalError(f"mbot option {what} must be [x, y] or [x, y, theta] (m, m, rad), got {value!r}") from None
    if len(v) == 2:
        v.append(0.0)
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise HalError(f"mbot option {what} must be [x, y] or [x, y, theta] (m, m, rad), got {value!r}")
    return v[0], v[1], wrap_angle(v[2])

"""Motion control: odometry, wheel speed control, calibration and the motion controllers.

Pure algorithms (arrays and `hal.messages` in, results out), robot-agnostic:

* `WheelOdometry`, `Gyrodometry` (odometry.py): dead reckoning from encoders (+ gyro z).
* `WheelSpeedController` (wheel_speed.py): calibrated feed-forward + per-wheel PID -> duties.
* `CalibrationProcedure`, `Calibration`, `fit_line` (motor_calibration.py): the duty <-> speed lines.
* `MotionController`, `GoToPoseController`, `GoToPoseSequence` (motion.py): waypoints / a pose
  -> (vx, wz), stopping at each waypoint.
* `PursuitController`, `PursuitParams`, `plan_path` (pursuit.py): through waypoints without
  stopping: rounded corners, a planned speed profile, pure pursuit on it.
* `WaypointController` (waypoint.py): the minimal go-to-point controller.
* `ScanGuard`, `room_ahead` (scan_guard.py): the speed the raw scan allows in the direction of
  travel, so the body stops short of a return whatever the pose estimate says.
* `turn_clear`, `room_to_turn` (turn_room.py): whether a load swung round by a turn on the spot
  keeps off the map's obstacles, and how far to back up first to where it does.
"""

from .motor_calibration import (
    Calibration, CalibrationProcedure, CalibrationSample, LineFit, MotorLine, fit_calibration, fit_line,
)
from .motion import (
    GoToPoseController, GoToPoseParams, GoToPoseSequence, MotionController, MotionLimits, MotionParams, RateLimiter,
    Reached, Waypoint,
)
from .odometry import (
    Gyrodometry, GyrodometryParams, WheelOdometry, WheelOdometryParams, integrate_pose, wheel_rotations, wheel_speeds,
)
from .pursuit import ObstacleMap, PlannedPath, PursuitController, PursuitParams, plan_path
from .scan_guard import Load, ScanGuard, ScanGuardParams, allowed_speed, room_ahead
from .turn_room import room_to_turn, turn_clear
from .waypoint import WaypointController, WaypointParams
from .wheel_speed import LowPass, PidGains, WheelSpeedController

__all__ = [
    "Calibration", "CalibrationProcedure", "CalibrationSample", "GoToPoseController", "GoToPoseParams",
    "GoToPoseSequence", "ObstacleMap", "PlannedPath", "PursuitController", "PursuitParams", "plan_path",
    "Gyrodometry", "GyrodometryParams", "LineFit", "LowPass", "MotionController", "MotionLimits", "MotionParams", "MotorLine",
    "Load", "PidGains", "RateLimiter", "Reached", "ScanGuard", "ScanGuardParams", "WaypointController", "WaypointParams", "Waypoint", "WheelOdometry",
    "WheelOdometryParams",
    "WheelSpeedController", "fit_calibration", "fit_line", "integrate_pose", "allowed_speed", "room_ahead", "room_to_turn", "turn_clear", "wheel_rotations", "wheel_speeds",
]

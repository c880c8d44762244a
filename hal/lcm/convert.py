"""Decoded LCM values to and from the `hal.messages` dataclasses (`to_hal`, `from_hal`), with
the conventions that differ by generation: before F23 a scan's `thetas` are the sensor's
clockwise angles (`CLOCKWISE_SCAN_TYPES`, mirrored into the HAL's counter-clockwise, increasing
scan); the 2017-2021 MBot's gyro is in degrees per second.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..messages import Encoders, Imu, LidarScan, MotorPwm, MotorVelocity, Pose2D, Twist2D
from .catalogue import get_type
from .types import EncodeError, StructType

# =========================================================================================
# hal.messages <-> dicts
# =========================================================================================

def _pose(v: dict) -> Pose2D:
    return Pose2D(int(v["utime"]), float(v["x"]), float(v["y"]), float(v["theta"]))


def _t(a) -> tuple:
    return tuple(float(x) for x in a)


def _to_imu_new(v: dict) -> Imu:
    return Imu(int(v["utime"]), _t(v["gyro"]), _t(v["accel"]), _t(v["mag"]), _t(v["angles_rpy"]),
               _t(v["angles_quat"]), float(v["temp"]))


_TO_HAL = {
    "mbot_lcm_msgs.pose2D_t": _pose,
    "botlab2019.pose_xyt_t": _pose,
    "botlab2019.odometry_t": _pose,
    "maebot2018.pose_xyt_t": _pose,
    "maebot2018.odometry_t": _pose,
    "mbot_lcm_msgs.twist2D_t": lambda v: Twist2D(int(v["utime"]), float(v["vx"]), float(v["vy"]), float(v["wz"])),
    "botlab2019.mbot_motor_command_t": lambda v: Twist2D(int(v["utime"]), float(v["trans_v"]), 0.0,
                                                         float(v["angular_v"])),
    "mbot_lcm_msgs.lidar_t": lambda v: LidarScan(int(v["utime"]), v["ranges"], v["thetas"], v["times"],
                                                 v["intensities"]),
    "mbot_lcm_msgs.mbot_encoders_t": lambda v: Encoders(int(v["utime"]), tuple(int(x) for x in v["ticks"]),  # type: ignore[arg-type]  # the type's fixed-length arrays
                                                        tuple(int(x) for x in v["delta_ticks"]),  # type: ignore[arg-type]  # the type's fixed-length arrays
                                                        int(v["delta_time"])),
    # 2019 encoders carry no delta_time (0 here); the Maebot's carry totals only (deltas 0 here,
    # the replay backend fills them in from consecutive messages).
    "botlab2019.mbot_encoder_t": lambda v: Encoders(int(v["utime"]), (int(v["leftticks"]), int(v["rightticks"]), 0),
                                                    (int(v["left_delta"]), int(v["right_delta"]), 0), 0),
    "maebot2018.maebot_encoders_t": lambda v: Encoders(int(v["utime"]),
                                                       (int(v["left_ticks_total"]), int(v["right_ticks_total"]), 0),
                                                       (0, 0, 0), 0),
    "mbot_lcm_msgs.mbot_imu_t": _to_imu_new,
    # The 2017-2021 MBot (BeagleBone Blue) logs its gyro in degrees/s (its mbot_state_t says so;
    # in the 2017 logs the z rate integrates to TRUE_POSE's turns in degrees: 108 vs 117, 267
    # vs 261): converted to rad/s. tb_angles are radians.
    "botlab2019.mbot_imu_t": lambda v: Imu(int(v["utime"]), tuple(math.radians(float(g)) for g in v["gyro"]),  # type: ignore[arg-type]  # the type's fixed-length arrays
                                           _t(v["accel"]), _t(v["mag"]), _t(v["tb_angles"]), temp=float(v["temp"])),
    # raw sensor units as logged
    "maebot2018.maebot_imu_t": lambda v: Imu(int(v["utime"]), _t(v["raw_angular_velocity"]),
                                             _t(v["raw_acceleration"]), angles_rpy=_t(v["raw_orientation"])),
    # 2014 EECS 467: encoder totals (deltas filled in by the replay backend); the motor command is
    # a duty per wheel; the IMU's raw counts have no documented scale and are not converted.
    "eecs467_2014.maebot_pose_t": _pose,
    "eecs467_2014.maebot_motor_feedback_t": lambda v: Encoders(
        int(v["utime"]), (int(v["encoder_left_ticks"]), int(v["encoder_right_ticks"]), 0), (0, 0, 0), 0),
    "eecs467_2014.maebot_motor_command_t": lambda v: MotorPwm(
        int(v["utime"]), (float(v["motor_left_speed"]), float(v["motor_right_speed"]), 0.0)),
    "eecs467_2014.maebot_velocity_command_t": lambda v: Twist2D(
        int(v["utime"]), float(v["linear_velocity"]), 0.0, float(v["angular_velocity"])),
    "mbot_lcm_msgs.mbot_motor_pwm_t": lambda v: MotorPwm(int(v["utime"]), _t(v["pwm"])),
    "mbot_lcm_msgs.mbot_motor_vel_t": lambda v: MotorVelocity(int(v["utime"]), _t(v["velocity"])),
}


def _clockwise_scan(v: dict) -> LidarScan:
    """A scan whose `thetas` are the sensor's clockwise angles (every generation before F23: the
    course code places a ray at pose.theta - thetas[n]) as a counter-clockwise LidarScan, rays
    in increasing theta in [0, 2 pi) as the HAL contract has them (each ray keeps its time)."""
    th = np.remainder(-np.asarray(v["thetas"], dtype=np.float64), 2.0 * np.pi)
    th[th >= 2.0 * np.pi] = 0.0                 # -tiny wraps to 2 pi in float
    order = np.argsort(th, kind="stable")
    return LidarScan(int(v["utime"]), np.asarray(v["ranges"])[order], th[order].astype(np.float32),
                     np.asarray(v["times"])[order], np.asarray(v["intensities"])[order])


#: Scan types whose thetas are clockwise: the 2017-2023 botlab lidar_t (saptadeb/botLab,
#: src/slam/moving_laser_scan.cpp: `rayPose.theta - scan.thetas[n]`), the 2015-2018 Maebot's
#: rplidar_laser_t (tsnowak/rob550-botlab, the same), the 2014-2015 EECS 467 maebot_laser_scan_t
#: (its driver publishes the RPLidar's raw clockwise angle). F23 on (mbot_lcm_msgs) the driver
#: publishes 2 pi - angle: counter-clockwise.
CLOCKWISE_SCAN_TYPES = ("botlab2019.lidar_t", "maebot2018.rplidar_laser_t", "eecs467_2014.maebot_laser_scan_t")
for _name in CLOCKWISE_SCAN_TYPES:
    _TO_HAL[_name] = _clockwise_scan


#: qualified type name -> the hal.messages class `to_hal` makes of it
HAL_CLASS_OF: dict[str, type] = {
    **dict.fromkeys(("mbot_lcm_msgs.pose2D_t", "botlab2019.pose_xyt_t", "botlab2019.odometry_t",
                     "maebot2018.pose_xyt_t", "maebot2018.odometry_t", "eecs467_2014.maebot_pose_t"), Pose2D),
    **dict.fromkeys(("mbot_lcm_msgs.twist2D_t", "botlab2019.mbot_motor_command_t",
                     "eecs467_2014.maebot_velocity_command_t"), Twist2D),
    **dict.fromkeys(("mbot_lcm_msgs.lidar_t",) + CLOCKWISE_SCAN_TYPES, LidarScan),
    **dict.fromkeys(("mbot_lcm_msgs.mbot_encoders_t", "botlab2019.mbot_encoder_t", "maebot2018.maebot_encoders_t",
                     "eecs467_2014.maebot_motor_feedback_t"), Encoders),
    **dict.fromkeys(("mbot_lcm_msgs.mbot_imu_t", "botlab2019.mbot_imu_t", "maebot2018.maebot_imu_t"), Imu),
    **dict.fromkeys(("mbot_lcm_msgs.mbot_motor_pwm_t", "eecs467_2014.maebot_motor_command_t"), MotorPwm),
    "mbot_lcm_msgs.mbot_motor_vel_t": MotorVelocity,
}
assert set(HAL_CLASS_OF) == set(_TO_HAL), "every converted type has its class"


def hal_class(type: "str | StructType") -> type | None:
    """The hal.messages class a type converts to (None when it has none)."""
    return HAL_CLASS_OF.get(get_type(type).qualified_name)


def to_hal(type: "str | StructType", value: dict):
    """The hal.messages dataclass for a decoded value, or None when there is none for the type."""
    fn = _TO_HAL.get(get_type(type).qualified_name)
    return None if fn is None else fn(value)


#: hal message class -> the LCM type it is written as by default
HAL_TYPES = {
    Pose2D: "mbot_lcm_msgs.pose2D_t",
    Twist2D: "mbot_lcm_msgs.twist2D_t",
    LidarScan: "mbot_lcm_msgs.lidar_t",
    Encoders: "mbot_lcm_msgs.mbot_encoders_t",
    Imu: "mbot_lcm_msgs.mbot_imu_t",
    MotorPwm: "mbot_lcm_msgs.mbot_motor_pwm_t",
    MotorVelocity: "mbot_lcm_msgs.mbot_motor_vel_t",
}


def from_hal(message, type: "str | StructType | None" = None) -> tuple[StructType, dict]:
    """(type, dict) for a hal.messages dataclass; `type` picks another layout-compatible type
    (e.g. "botlab2019.pose_xyt_t" for a Pose2D, "botlab2019.mbot_motor_command_t" for a Twist2D)."""
    cls = type_ = None
    for klass, default in HAL_TYPES.items():
        if isinstance(message, klass):
            cls, type_ = klass, default
    if cls is None:
        raise EncodeError(f"no LCM type for {message.__class__.__name__}")
    t = get_type(type or type_)  # type: ignore[arg-type]  # set when cls is (raised otherwise)
    if isinstance(message, LidarScan):
        v = {"utime": int(message.utime), "num_ranges": message.num_ranges,
             "ranges": np.asarray(message.ranges), "thetas": np.asarray(message.thetas),
             "times": np.asarray(message.times), "intensities": np.asarray(message.intensities)}
    elif isinstance(message, Twist2D) and t.name == "mbot_motor_command_t":
        v = {"utime": int(message.utime), "trans_v": message.vx, "angular_v": message.wz}
    elif isinstance(message, Encoders) and t.name == "mbot_encoder_t":
        v = {"utime": int(message.utime), "leftticks": message.ticks[0], "rightticks": message.ticks[1],
             "left_delta": message.delta_ticks[0], "right_delta": message.delta_ticks[1]}
    elif isinstance(message, Encoders) and t.name == "maebot_encoders_t":
        v = {"utime": int(message.utime), "left_ticks_total": message.ticks[0],
             "right_ticks_total": message.ticks[1]}
    elif isinstance(message, Imu) and t.qualified_name == "botlab2019.mbot_imu_t":
        v = {"utime": int(message.utime), "gyro": tuple(math.degrees(g) for g in message.gyro),    # deg/s
             "accel": message.accel, "mag": message.mag, "tb_angles": message.angles_rpy, "temp": message.temp}
    else:
        v = {f.name: getattr(message, f.name) for f in dataclasses.fields(message)}
        missing = [f.name for f in t.fields if f.name not in v]
        if missing:
            raise EncodeError(f"{cls.__name__} cannot be written as {t.qualified_name}: no {', '.join(missing)}")
        v = {f.name: v[f.name] for f in t.fields}
    for f in t.fields:                      # tuples -> arrays for the array fields
        if f.dims and f.is_primitive and not isinstance(v[f.name], np.ndarray):
            v[f.name] = np.asarray(v[f.name])
    return t, v



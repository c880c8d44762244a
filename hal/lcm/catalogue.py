"""The BotLab message types generation by generation (`LCM_SOURCES`: `mbot_lcm_msgs` F23-W25,
`botlab2019` 2017-2023, `maebot2018` 2015-2018, `eecs467_2014`), the channels each carries
(`CHANNELS`), and how an event's type is found from its fingerprint and channel (`resolve`,
`detect_generation`). Several types share a fingerprint (pose2D_t = pose_xyt_t = 2019
odometry_t; lidar_t = rplidar_laser_t), so the channel and the log's generation decide.
"""

from __future__ import annotations

import difflib
import struct
from typing import Iterable, Mapping

from .types import DecodeError, LcmError, StructType, parse_lcm

# =========================================================================================
# The BotLab types, generation by generation (field lists as in the course repositories)
# =========================================================================================

LCM_SOURCES = {
    # F23-W25: mbot-project/mbot_lcm_base, mbot_msgs/lcmtypes (package mbot_lcm_msgs)
    "mbot_lcm_msgs": """
        struct timestamp_t { int64_t utime; }
        struct pose2D_t { int64_t utime; float x; float y; float theta; }
        struct twist2D_t { int64_t utime; float vx; float vy; float wz; }
        struct point3D_t { int64_t utime; float x; float y; float z; }
        struct twist3D_t { int64_t utime; float vx; float vy; float vz; float wx; float wy; float wz; }
        struct pose3D_t { int64_t utime; float x; float y; float z; float angles_rpy[3]; float angles_quat[4]; }
        struct lidar_t {
            int64_t utime; int32_t num_ranges;
            float ranges[num_ranges]; float thetas[num_ranges];
            int64_t times[num_ranges]; float intensities[num_ranges];
        }
        struct mbot_encoders_t { int64_t utime; int64_t ticks[3]; int32_t delta_ticks[3]; int32_t delta_time; }
        struct mbot_imu_t {
            int64_t utime; float gyro[3]; float accel[3]; float mag[3];
            float angles_rpy[3]; float angles_quat[4]; float temp;
        }
        struct mbot_motor_pwm_t { int64_t utime; float pwm[3]; }
        struct mbot_motor_vel_t { int64_t utime; float velocity[3]; }
        struct occupancy_grid_t {
            int64_t utime; float origin_x; float origin_y; float meters_per_cell;
            int32_t width; int32_t height; int32_t num_cells; int8_t cells[num_cells];
        }
        struct particle_t { pose2D_t pose; pose2D_t parent_pose; double weight; }
        struct particles_t { int64_t utime; int32_t num_particles; particle_t particles[num_particles]; }
        struct path2D_t { int64_t utime; int32_t path_length; pose2D_t path[path_length]; }
        struct slam_status_t {
            const int32_t MAPPING_ONLY = 0; const int32_t ACTION_ONLY = 1;
            const int32_t LOCALIZATION_ONLY = 2; const int32_t FULL_SLAM = 3;
            int64_t utime; int32_t slam_mode; string map_path;
        }
        struct mbot_slam_reset_t { int64_t utime; int32_t slam_mode; string slam_map_location; boolean retain_pose; }
        struct exploration_status_t {
            const int8_t STATE_INITIALIZING = 0; const int8_t STATE_EXPLORING_MAP = 1;
            const int8_t STATE_RETURNING_HOME = 2; const int8_t STATE_COMPLETED_EXPLORATION = 3;
            const int8_t STATE_FAILED_EXPLORATION = 4;
            const int8_t STATUS_IN_PROGRESS = 0; const int8_t STATUS_COMPLETE = 1; const int8_t STATUS_FAILED = 2;
            int64_t utime; int8_t state; int8_t status;
        }
        struct planner_request_t { int64_t utime; pose2D_t goal; boolean require_plan; }
        struct mbot_analog_t { int64_t utime; int16_t raw[4]; float volts[4]; }
        struct mbot_message_received_t { int64_t utime; int64_t creation_time; string channel; }
        struct mbot_apriltag_t { int32_t tag_id; pose3D_t pose; }
        struct mbot_apriltag_array_t { int64_t utime; int32_t array_size; mbot_apriltag_t detections[array_size]; }
    """,
    # 2019-2021: saptadeb/botLab lcmtypes/ (no package)
    "botlab2019": """
        struct timestamp_t { int64_t utime; }
        struct pose_xyt_t { int64_t utime; float x; float y; float theta; }
        struct odometry_t { int64_t utime; float x; float y; float theta; }
        struct lidar_t {
            int64_t utime; int32_t num_ranges;
            float ranges[num_ranges]; float thetas[num_ranges];
            int64_t times[num_ranges]; float intensities[num_ranges];
        }
        struct mbot_encoder_t {
            int64_t utime; int64_t leftticks; int64_t rightticks; int16_t left_delta; int16_t right_delta;
        }
        struct mbot_imu_t {
            int64_t utime; float gyro[3]; float accel[3]; float mag[3]; float tb_angles[3]; float temp;
        }
        struct mbot_motor_command_t { int64_t utime; float trans_v; float angular_v; }
        struct reset_odometry_t { float x; float y; float theta; }
        struct robot_path_t { int64_t utime; int32_t path_length; pose_xyt_t path[path_length]; }
        struct occupancy_grid_t {
            int64_t utime; float origin_x; float origin_y; float meters_per_cell;
            int32_t width; int32_t height; int32_t num_cells; int8_t cells[num_cells];
        }
        struct particle_t { pose_xyt_t pose; pose_xyt_t parent_pose; double weight; }
        struct particles_t { int64_t utime; int32_t num_particles; particle_t particles[num_particles]; }
        struct exploration_status_t { int64_t utime; int32_t team_number; int8_t state; int8_t status; }
        struct message_received_t { int64_t utime; int64_t creation_time; string channel; }
    """,
    # 2018 Maebot: tsnowak/rob550-botlab lcmtypes/
    "maebot2018": """
        struct pose_xyt_t { int64_t utime; float x; float y; float theta; }
        struct rplidar_laser_t {
            int64_t utime; int32_t num_ranges;
            float ranges[num_ranges]; float thetas[num_ranges];
            int64_t times[num_ranges]; float intensities[num_ranges];
        }
        struct maebot_encoders_t { int64_t utime; int32_t left_ticks_total; int32_t right_ticks_total; }
        struct maebot_imu_t {
            int64_t utime; double raw_acceleration[3]; double raw_angular_velocity[3]; double raw_orientation[3];
        }
        struct odometry_t {
            int64_t utime; float x; float y; float theta;
            float total_left_distance; float total_right_distance; float wheelbase;
            float left_wheel_speed; float right_wheel_speed;
        }
    """,
    # 2014-2015 EECS 467 Maebot: the course tree's lcmtypes/ (daranday/eecs467proj3; the feedback
    # and sensor types as in hymanc/botlab), checked against the fingerprints of a W15 log.
    "eecs467_2014": """
        struct maebot_laser_scan_t {
            int64_t utime; int32_t num_ranges;
            float ranges[num_ranges]; float thetas[num_ranges];
            int64_t times[num_ranges]; float intensities[num_ranges];
        }
        struct maebot_pose_t { int64_t utime; float x; float y; float theta; }
        struct maebot_motor_feedback_t {
            int64_t utime; int32_t encoder_left_ticks; int32_t encoder_right_ticks;
            int32_t motor_current_left; int32_t motor_current_right;
            float motor_left_commanded_speed; float motor_right_commanded_speed;
            float motor_left_actual_speed; float motor_right_actual_speed;
        }
        struct maebot_sensor_data_t {
            int64_t utime; int16_t accel[3]; int16_t gyro[3]; int64_t gyro_int[3];
            int32_t line_sensors[3]; int32_t range; boolean user_button_pressed; boolean power_button_pressed;
        }
        struct maebot_motor_command_t { int64_t utime; float motor_left_speed; float motor_right_speed; }
        struct maebot_velocity_command_t { int64_t utime; float linear_velocity; float angular_velocity; }
    """,
}

#: Generations, newest first: the order short type names resolve in.
GENERATIONS = ("mbot_lcm_msgs", "botlab2019", "maebot2018", "eecs467_2014")

#: Types whose fingerprint the formats reference gives but whose fields it does not
#: (`joy_t`: "see lcmtypes"); the reader names them in its warnings instead of "unknown".
UNDECODABLE_FINGERPRINTS = {0x823AB9F4BE9F4706: "mbot_lcm_msgs.joy_t"}

#: qualified name ("mbot_lcm_msgs.pose2D_t") -> StructType
TYPES: dict[str, StructType] = {}
for _gen in GENERATIONS:
    for _t in parse_lcm(LCM_SOURCES[_gen], _gen).values():
        TYPES[_t.qualified_name] = _t

#: fingerprint -> every type with it (newest generation first)
TYPES_BY_FINGERPRINT: dict[int, list[StructType]] = {}
for _t in TYPES.values():
    TYPES_BY_FINGERPRINT.setdefault(_t.fingerprint, []).append(_t)


def get_type(name: "str | StructType") -> StructType:
    """A type by qualified name ("botlab2019.odometry_t") or short name ("pose2D_t", which
    resolves to the newest generation that has it)."""
    if isinstance(name, StructType):
        return name
    if name in TYPES:
        return TYPES[name]
    for gen in GENERATIONS:
        t = TYPES.get(f"{gen}.{name}")
        if t is not None:
            return t
    short = sorted({t.name for t in TYPES.values()} | set(TYPES))
    hint = difflib.get_close_matches(name, short, n=1)
    raise LcmError(f"unknown LCM type '{name}'" + (f" (did you mean '{hint[0]}'?)" if hint else ""))


def detect_generation(channel_fingerprints: Mapping[str, Iterable[int]]) -> str:
    """The message generation a log was written in, from its channels and the fingerprints each
    carried: the generation whose own types (fingerprints no other generation has) appear most,
    then whose own channel names (in `CHANNELS`, carried only by that generation's types) appear
    most; ties and logs with no such evidence (a lidar and a pose only) resolve to the newest."""
    def score(gen: str) -> tuple[int, int]:
        own_types = 0
        own_names = 0
        for channel, fps in channel_fingerprints.items():
            for fp in fps:
                owners = {t.package for t in TYPES_BY_FINGERPRINT.get(fp, ())}
                if owners == {gen}:
                    own_types += 1
            names = CHANNELS.get(channel, ())
            if names and all(n.split(".")[0] == gen for n in names):
                own_names += 1
        return own_types, own_names

    scores = {gen: score(gen) for gen in GENERATIONS}
    best = max(scores.values())
    return next(gen for gen in GENERATIONS if scores[gen] == best)


def type_names_for(fingerprint: int) -> list[str]:
    """Qualified names of every known type with this fingerprint."""
    names = [t.qualified_name for t in TYPES_BY_FINGERPRINT.get(fingerprint, [])]
    if fingerprint in UNDECODABLE_FINGERPRINTS:
        names.append(UNDECODABLE_FINGERPRINTS[fingerprint] + " (layout unknown)")
    return names


def decode(data: bytes, type: "str | StructType | None" = None, channel: str | None = None) -> dict:
    """Decode one payload: as `type`, or as the type its channel and fingerprint say."""
    if type is None:
        if len(data) < 8:
            raise DecodeError(f"payload of {len(data)} bytes has no fingerprint")
        fp = struct.unpack_from(">Q", data)[0]
        t = resolve(channel, fp)
        if t is None:
            raise DecodeError(f"no known type for fingerprint {fp:016x}"
                              + (f" on channel {channel}" if channel else ""))
    else:
        t = get_type(type)
    return t.decode(data)


def encode(value: dict, type: "str | StructType") -> bytes:
    return get_type(type).encode(value)


# =========================================================================================
# Channels (formats reference section c)
# =========================================================================================

#: channel -> the types it carries, in preference order (qualified names). The first whose
#: fingerprint matches an event is its type.
CHANNELS: dict[str, tuple[str, ...]] = {
    # F23-W25 stack (and the older generations on the same names)
    "LIDAR": ("mbot_lcm_msgs.lidar_t", "botlab2019.lidar_t"),
    "MBOT_ODOMETRY": ("mbot_lcm_msgs.pose2D_t",),
    "MBOT_ODOMETRY_RESET": ("mbot_lcm_msgs.pose2D_t",),
    "MBOT_ENCODERS": ("mbot_lcm_msgs.mbot_encoders_t", "botlab2019.mbot_encoder_t"),
    "MBOT_ENCODERS_RESET": ("mbot_lcm_msgs.mbot_encoders_t",),
    "MBOT_IMU": ("mbot_lcm_msgs.mbot_imu_t", "botlab2019.mbot_imu_t"),
    "MBOT_VEL": ("mbot_lcm_msgs.twist2D_t",),
    "MBOT_VEL_CMD": ("mbot_lcm_msgs.twist2D_t",),
    "MBOT_MOTOR_VEL": ("mbot_lcm_msgs.mbot_motor_vel_t",),
    "MBOT_MOTOR_VEL_CMD": ("mbot_lcm_msgs.mbot_motor_vel_t",),
    "MBOT_MOTOR_PWM": ("mbot_lcm_msgs.mbot_motor_pwm_t",),
    "MBOT_MOTOR_PWM_CMD": ("mbot_lcm_msgs.mbot_motor_pwm_t",),
    "MBOT_ANALOG_IN": ("mbot_lcm_msgs.mbot_analog_t",),
    "MBOT_TIMESYNC": ("mbot_lcm_msgs.timestamp_t", "botlab2019.timestamp_t"),
    "MBOT_SYSTEM_RESET": ("mbot_lcm_msgs.mbot_slam_reset_t",),
    "SLAM_POSE": ("mbot_lcm_msgs.pose2D_t", "botlab2019.pose_xyt_t", "maebot2018.pose_xyt_t"),
    "SLAM_MAP": ("mbot_lcm_msgs.occupancy_grid_t", "botlab2019.occupancy_grid_t"),
    "SLAM_PARTICLES": ("mbot_lcm_msgs.particles_t", "botlab2019.particles_t"),
    "SLAM_STATUS": ("mbot_lcm_msgs.slam_status_t",),
    "GROUND_TRUTH_POSE": ("mbot_lcm_msgs.pose2D_t",),
    "TRUE_POSE": ("mbot_lcm_msgs.pose2D_t", "botlab2019.pose_xyt_t"),
    "CONTROLLER_PATH": ("mbot_lcm_msgs.path2D_t", "botlab2019.robot_path_t"),
    "EXPLORATION_STATUS": ("mbot_lcm_msgs.exploration_status_t", "botlab2019.exploration_status_t"),
    # 2019-2021
    "ODOMETRY": ("botlab2019.odometry_t", "maebot2018.odometry_t"),
    "MBOT_MOTOR_COMMAND": ("botlab2019.mbot_motor_command_t",),
    # 2018 Maebot
    "MAEBOT_ENCODERS": ("maebot2018.maebot_encoders_t",),
    "MAEBOT_IMU": ("maebot2018.maebot_imu_t",),
    "RPLIDAR_LASER": ("maebot2018.rplidar_laser_t",),
    # 2014-2015 EECS 467 Maebot
    "MAEBOT_LASER_SCAN": ("eecs467_2014.maebot_laser_scan_t",),
    "MAEBOT_POSE": ("eecs467_2014.maebot_pose_t",),
    "MAEBOT_MOTOR_FEEDBACK": ("eecs467_2014.maebot_motor_feedback_t",),
    "MAEBOT_SENSOR_DATA": ("eecs467_2014.maebot_sensor_data_t",),
    "MAEBOT_MOTOR_COMMAND": ("eecs467_2014.maebot_motor_command_t",),
    "MAEBOT_VELOCITY_COMMAND": ("eecs467_2014.maebot_velocity_command_t",),
}


def resolve(channel: str | None, fingerprint: int, channels: dict | None = None,
            generation: str | None = None) -> StructType | None:
    """The type of an event from its channel and fingerprint (None when they do not agree).
    Without a channel (or on a channel not in the table), the newest type with the fingerprint.

    Several generations share layouts (lidar_t = rplidar_laser_t, pose2D_t = pose_xyt_t): with
    `generation` (a package name of GENERATIONS), a type of that generation with the same
    fingerprint is preferred, so a 2017 log's LIDAR is `botlab2019.lidar_t`, with that
    generation's conventions (see `to_hal`)."""
    table = CHANNELS if channels is None else channels
    names = table.get(channel, ()) if channel is not None else ()
    found = [t for t in (get_type(n) for n in names) if t.fingerprint == fingerprint]
    if not found and (channel is None or channel not in table):
        found = list(TYPES_BY_FINGERPRINT.get(fingerprint, ()))
    if not found:
        return None
    if generation is not None and found[0].package != generation:
        same = [t for t in found if t.package == generation] or \
               [t for t in TYPES_BY_FINGERPRINT.get(fingerprint, ()) if t.package == generation]
        if same:
            return same[0]
    return found[0]



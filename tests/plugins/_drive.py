"""Helpers shared by the control tests: drive the real sim with the controllers under test."""

from __future__ import annotations

import math

from botlab.plugins.control import Gyrodometry, MotionController, MotionParams, WheelOdometry

#: The course's test: a 1 m square, counter-clockwise from the origin heading +x, four times,
#: ending back at the origin facing +x.
SQUARE_4 = [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)] * 4
SQUARE_4[-1] = (0.0, 0.0, 0.0)


def pose_error(estimate, truth) -> tuple[float, float]:
    """(position error [m], |heading error| [rad]) between two Pose2D."""
    return (math.hypot(estimate.x - truth.x, estimate.y - truth.y),
            abs(math.remainder(estimate.theta - truth.theta, 2.0 * math.pi)))


def drive_waypoints(robot, waypoints, steer_on: str = "wheel", rest: float = 5.0,
                    params: MotionParams | None = None, timeout: float = 300.0) -> dict:
    """Stand still `rest` seconds (the gyro bias is learnt then), then drive `waypoints` with a
    MotionController closing the loop on `steer_on` ("wheel": WheelOdometry, "gyro": Gyrodometry,
    "firmware": robot.odometry()). Both estimators run all along. Returns the estimators, the
    controller, the commands sent [(vx, wz)], and the robot time taken [s]."""
    info = robot.info
    geometry = dict(wheel_radius=info.wheel_radius, base_radius=info.base_radius, ticks_per_rev=info.ticks_per_rev)
    wheel, gyro = WheelOdometry(**geometry), Gyrodometry(**geometry)
    dt = info.period

    def sense():
        enc, imu = robot.encoders(), robot.imu()
        wheel.update(enc)
        gyro.update(enc, imu)

    robot.stop()
    for _ in range(int(round(rest / dt))):
        robot.step()
        sense()
    ctrl = MotionController(waypoints, params)
    commands = []
    t0 = robot.clock.now()
    while not ctrl.done:
        if robot.clock.now() - t0 > timeout:
            raise AssertionError(f"timed out: {ctrl.status}")
        pose = {"wheel": wheel.pose, "gyro": gyro.pose, "firmware": robot.odometry()}[steer_on]
        vx, wz = ctrl.command(pose, dt)
        commands.append((vx, wz))
        robot.drive(vx, wz)
        robot.step()
        sense()
    for _ in range(10):          # come to rest
        robot.step()
        sense()
    return {"wheel": wheel, "gyro": gyro, "controller": ctrl, "commands": commands,
            "time": robot.clock.now() - t0}

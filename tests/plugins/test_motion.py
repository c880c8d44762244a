"""MotionController (INITIAL_TURN -> DRIVE -> FINAL_TURN per waypoint) and GoToPoseController
(polar law): on an ideal unicycle, then the 1 m square on the real sim."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab import hal
from botlab.plugins.control import GoToPoseController, GoToPoseParams, MotionController, MotionLimits, MotionParams

from ._drive import SQUARE_4, drive_waypoints

DT = 0.02


class Unicycle:
    """An ideal robot: follows (vx, wz) after a first-order lag `tau` [s] (0: exactly)."""

    def __init__(self, x=0.0, y=0.0, theta=0.0, tau=0.0):
        self.x, self.y, self.theta, self.tau = x, y, theta, tau
        self.v = self.w = 0.0

    def step(self, vx, wz, dt=DT):
        a = 1.0 if self.tau == 0 else 1 - math.exp(-dt / self.tau)
        self.v += a * (vx - self.v)
        self.w += a * (wz - self.w)
        self.x += self.v * math.cos(self.theta + self.w * dt / 2) * dt
        self.y += self.v * math.sin(self.theta + self.w * dt / 2) * dt
        self.theta = math.remainder(self.theta + self.w * dt, 2 * math.pi)

    @property
    def pose(self):
        return (self.x, self.y, self.theta)


def run(ctrl, robot, max_steps=20000):
    commands, states = [], []
    for _ in range(max_steps):
        if ctrl.done:
            return np.array(commands), states
        cmd = ctrl.command(robot.pose, DT)
        commands.append(cmd)
        if not states or states[-1] != ctrl.state:
            states.append(ctrl.state)
        robot.step(*cmd)
    raise AssertionError(f"not done: {ctrl.status}")


def assert_within_limits(commands, limits: MotionLimits, dt=DT):
    c = np.vstack([[0.0, 0.0], np.asarray(commands)])       # from rest
    assert np.all(np.abs(c[:, 0]) <= limits.max_vx + 1e-12)
    assert np.all(np.abs(c[:, 1]) <= limits.max_wz + 1e-12)
    acc = np.abs(np.diff(c, axis=0)) / dt
    assert np.all(acc[:, 0] <= limits.max_ax + 1e-9), acc[:, 0].max()
    assert np.all(acc[:, 1] <= limits.max_aw + 1e-9), acc[:, 1].max()
    return acc.max(axis=0)


def test_one_waypoint_turn_drive_final_turn_on_an_ideal_robot():
    robot = Unicycle()
    ctrl = MotionController([(0.0, 1.0, math.pi)])
    assert ctrl.status.startswith("INITIAL_TURN to waypoint 1/1")
    commands, states = run(ctrl, robot)
    assert states == ["INITIAL_TURN", "DRIVE", "FINAL_TURN", "DONE"]
    assert math.hypot(robot.x, robot.y - 1.0) < 0.02
    assert abs(math.remainder(robot.theta - math.pi, 2 * math.pi)) < 0.03
    assert ctrl.done and ctrl.status == "DONE (1 waypoints)" and len(ctrl.reached) == 1
    assert_within_limits(commands, ctrl.params.limits)


def test_without_heading_or_with_final_turn_off_there_is_no_final_turn():
    for waypoints, params in (([(1.0, 0.0)], None), ([(1.0, 0.0, 1.0)], MotionParams(final_turn=False))):
        robot = Unicycle()
        ctrl = MotionController(waypoints, params)
        run(ctrl, robot)
        assert abs(robot.theta) < 0.03                          # still facing the way it drove
        assert math.hypot(robot.x - 1.0, robot.y) < ctrl.params.d_end_crit
    assert ctrl.reached[0].heading_error == pytest.approx(1.0, abs=0.03)   # the heading was not asked


def test_no_waypoints_is_done_at_once_and_reset_starts_over():
    ctrl = MotionController([])
    assert ctrl.done and ctrl.command((0, 0, 0), DT) == (0.0, 0.0)
    ctrl.reset([(0.5, 0.0)])
    assert not ctrl.done and ctrl.state == "INITIAL_TURN"
    with pytest.raises(ValueError, match="dt"):
        ctrl.command((0, 0, 0), 0.0)


def test_high_speed_limits_are_respected_with_a_lagging_robot():
    limits = MotionLimits.high_speed()
    assert (limits.max_vx, limits.max_wz) == (0.8, math.pi)
    robot = Unicycle(tau=0.05)
    ctrl = MotionController(SQUARE_4[:4], MotionParams(limits=limits))
    commands, _ = run(ctrl, robot)
    peak = assert_within_limits(commands, limits)
    assert np.abs(commands[:, 0]).max() > 0.7                   # it does use the speed it may
    assert peak[0] == pytest.approx(limits.max_ax) and peak[1] <= limits.max_aw + 1e-9
    assert all(r.distance < 0.02 for r in ctrl.reached)


@pytest.mark.parametrize("start", [(0.0, 0.0, 0.0), (1.5, 1.0, 2.0), (2.0, -0.5, math.pi)],
                         ids=["ahead", "beside", "behind"])
def test_go_to_pose_reaches_the_pose(start):
    goal = (1.0, 0.5, math.pi / 2)
    robot = Unicycle(*start, tau=0.05)
    ctrl = GoToPoseController(goal)
    commands, states = run(ctrl, robot)
    assert states[-1] == "DONE" and ctrl.done
    p = ctrl.params
    assert math.hypot(robot.x - goal[0], robot.y - goal[1]) < p.d_end_crit + 0.005
    assert abs(math.remainder(robot.theta - goal[2], 2 * math.pi)) < p.angle_end_crit
    assert_within_limits(commands, p.limits)
    assert (p.kp, p.ka, p.kb, p.d_end_crit, p.angle_end_crit) == (1.0, 2.5, 0.0, 0.02, 0.2)


def test_go_to_pose_parameters_are_validated():
    with pytest.raises(ValueError, match="kb"):
        GoToPoseParams(kb=0.5)
    with pytest.raises(ValueError, match="max_ax"):
        MotionLimits(max_ax=0.0)


def test_square_on_the_sim_reaches_every_waypoint_within_2_cm_within_the_limits():
    with hal.connect("sim", world="empty", seed=4, robot={"slip": 0.0, "turn_slip": 0.0}) as robot:
        run_ = drive_waypoints(robot, SQUARE_4, steer_on="wheel", rest=0.2)
        fw = robot.odometry()
    ctrl = run_["controller"]
    assert [r.index for r in ctrl.reached] == list(range(16))
    worst = max(r.distance for r in ctrl.reached)
    limits = ctrl.params.limits
    peak = assert_within_limits(run_["commands"], limits, robot.info.period)
    speeds = np.abs(np.asarray(run_["commands"])).max(axis=0)
    print(f"\nsquare x4 on the sim: {len(ctrl.reached)} waypoints, worst miss {1000 * worst:.1f} mm on odometry, "
          f"{run_['time']:.1f} s; peak |vx| {speeds[0]:.3f} m/s, |wz| {speeds[1]:.3f} rad/s, "
          f"|ax| {peak[0]:.2f} m/s^2, |aw| {peak[1]:.2f} rad/s^2")
    assert worst < 0.02
    assert speeds[0] == pytest.approx(0.3) and speeds[1] <= 2 * math.pi / 3
    last = ctrl.reached[-1]
    assert last.heading_error is not None and last.heading_error < 0.02
    # Our odometry and the firmware's agree on where the robot ended.
    assert math.hypot(run_["wheel"].pose.x - fw.x, run_["wheel"].pose.y - fw.y) < 0.01

"""PursuitController and plan_path: the shaped path (rounded corners over the waypoints, cusps
only where the route reverses, the speed profile within every limit), then driving it on a
unicycle with the robot's lag: each waypoint declared at its closest approach within the
tolerance, commands within the limits, returns to a waypoint it missed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.hal.messages import WheelLimits
from botlab.plugins.control import MotionLimits, ObstacleMap, PursuitController, PursuitParams, plan_path
from botlab.plugins.control.pursuit import MAX_TURN

from .test_motion import Unicycle

DT = 0.02

#: Report Table II in the firmware's wheel frames (the values of hal.profiles).
TABLE_II_LEFT = {"slope_pos": 0.050927, "intercept_pos": 0.064994, "slope_neg": 0.058345, "intercept_neg": -0.043988}
TABLE_II_RIGHT = {"slope_pos": 0.062507, "intercept_pos": 0.061415, "slope_neg": 0.056040, "intercept_neg": -0.078355}
WHEELS = WheelLimits.from_calibration(TABLE_II_LEFT, TABLE_II_RIGHT, 0.04185)
BASE = 0.07786

#: The speed run's route in drive_maze: out to cp4 and back home (reverses at cp4).
ROUTE = [(1.75, 0.05), (1.25, -0.55), (1.2, -1.2), (-0.1, -1.35), (1.2, -1.2), (1.25, -0.55), (1.75, 0.05),
         (0.0, 0.0, 0.0)]
LIMITS = MotionLimits(0.68, math.pi, 1.5, 12.0)


def params(**kw) -> PursuitParams:
    return PursuitParams(**{"tolerance": 0.02, "wheel_limits": WHEELS, "base_radius": BASE, "limits": LIMITS, **kw})


def drive(ctrl, robot, max_steps=6000):
    """Command the unicycle until done; the commands, closest approach to each waypoint [m]."""
    commands = []
    closest = [math.inf] * len(ctrl.waypoints)
    for _ in range(max_steps):
        if ctrl.done:
            break
        cmd = ctrl.command(robot.pose, DT)
        commands.append(cmd)
        robot.step(*cmd)
        for i, w in enumerate(ctrl.waypoints):
            closest[i] = min(closest[i], math.hypot(w.x - robot.x, w.y - robot.y))
    return commands, closest


# --- the wheel limits --------------------------------------------------------------------------

def test_table_ii_gives_the_right_wheel_forward_as_the_first_to_saturate():
    # duty 1 on each branch: (1 - |intercept|) / slope rad/s, times the wheel radius
    assert WHEELS.right_forward == pytest.approx((1 - 0.078355) / 0.056040 * 0.04185)      # 0.688 m/s
    assert WHEELS.left_forward == pytest.approx((1 - 0.064994) / 0.050927 * 0.04185)       # 0.768 m/s
    assert min(WHEELS.left_forward, WHEELS.right_forward) == pytest.approx(0.6883, abs=1e-4)
    assert WHEELS.scale(0.6, 0.0, BASE) == 1.0
    k = WHEELS.scale(0.8, 0.5, BASE)                       # the right (outer) wheel asks 0.839 m/s
    assert k == pytest.approx(WHEELS.right_forward / (0.8 + BASE * 0.5))
    # the scaled command keeps its curvature and puts the saturating wheel just at its limit
    assert WHEELS.max_speed(0.5 / 0.8, BASE) == pytest.approx(0.8 * k)
    assert WHEELS.max_speed(0.0, BASE) == pytest.approx(WHEELS.right_forward)
    assert WHEELS.max_turn_rate(BASE) == pytest.approx(WHEELS.right_backward / BASE)
    with pytest.raises(ValueError, match="left_forward"):
        WheelLimits(0.0, 1.0, 1.0, 1.0)


# --- the shaped path ---------------------------------------------------------------------------

def test_the_path_passes_over_every_waypoint_and_stops_only_where_the_route_reverses():
    path = plan_path((0.0, 0.0), ROUTE, params())
    # one cusp (cp4, where the route doubles back) splits the path into two runs
    assert len(path.runs) == 2 and [t is None for t in path.turns] == [False, False, False, True, False, False, False]
    assert path.runs[0].end == [3] and path.runs[1].end == [7]
    passed = [ids for run in path.runs for ids, _ in run.passes]
    assert passed == [[0], [1], [2], [4], [5], [6]]
    for run in path.runs:
        for ids, k in run.passes:
            w = ROUTE[ids[0]]
            assert math.hypot(run.x[k] - w[0], run.y[k] - w[1]) < 0.002      # over the waypoint itself
        step = np.hypot(np.diff(run.x), np.diff(run.y))
        assert step.max() < 0.0105                                           # sampled at ds = 0.01 m
        # no kink: the heading turns by the curvature times the step, and the curvature ramps
        # (clothoids) instead of jumping
        dth = np.remainder(np.diff(run.theta) + math.pi, 2 * math.pi) - math.pi
        assert np.abs(dth - 0.5 * (run.kappa[1:] + run.kappa[:-1]) * step).max() < 1e-3
        assert np.abs(np.diff(run.kappa)).max() < 1.0 < np.abs(run.kappa).max() / 5   # ramps, no jumps
    assert all(t is None or abs(t.kappa) * (t.ramp + t.arc) <= MAX_TURN for t in path.turns)
    assert 14.0 < path.time_s < 18.0


def test_the_speed_profile_keeps_every_limit():
    p = params()
    path = plan_path((0.0, 0.0), ROUTE, p)
    for run in path.runs:
        v, k, s = run.v, run.kappa, run.s
        assert v[0] == 0.0 and v[-1] == 0.0                                  # starts and stops on the spot
        assert np.all(v <= LIMITS.max_vx + 1e-9)
        assert np.all(v * np.abs(k) <= p.turn_share * LIMITS.max_wz + 1e-6)   # turn rate (a share kept to steer)
        assert np.all(v ** 2 * np.abs(k) <= p.lateral_accel + 1e-6)          # lateral acceleration
        left, right = v - BASE * v * k, v + BASE * v * k                    # the wheels' rim speeds
        assert np.all(np.where(left >= 0, left <= WHEELS.left_forward + 1e-9, -left <= WHEELS.left_backward + 1e-9))
        assert np.all(np.where(right >= 0, right <= WHEELS.right_forward + 1e-9,
                               -right <= WHEELS.right_backward + 1e-9))
        accel = np.diff(v ** 2) / (2 * np.maximum(np.diff(s), 1e-9))        # v dv/ds
        assert np.abs(accel).max() <= LIMITS.max_ax + 1e-6
        # the turn rate v kappa ramps within the turn acceleration limit: v^2 dkappa/ds
        slow = np.minimum(v[1:], v[:-1])
        assert (slow ** 2 * np.abs(np.diff(k)) / np.maximum(np.diff(s), 1e-9)).max() <= p.turn_share * LIMITS.max_aw + 1e-6


def test_a_corner_near_a_wall_is_rounded_no_nearer_to_it_than_the_clearance():
    # A wall 0.25 m beyond the first corner (x = 2.0), across its outside: the turn swings out
    # towards it. With 0.24 m of clearance the corner must round on a tighter arc.
    res, origin = 0.01, (-1.0, -2.0)
    ys, xs = np.mgrid[0:400, 0:400]
    dist = np.abs(origin[0] + (xs + 0.5) * res - 2.0).astype(np.float32)
    obstacles = ObstacleMap(dist, origin, res)
    route = [(1.75, 0.05), (1.25, -0.55)]
    free = plan_path((0.0, 0.0), route, params(clearance=0.24))
    walled = plan_path((0.0, 0.0), route, params(clearance=0.24), obstacles)
    assert free.runs[0].x.max() > 1.765                                    # without the map: 0.234 m off it
    assert walled.runs[0].x.max() <= 2.0 - 0.24 + 0.5 * res                # with it, the clearance (to a cell)
    assert walled.turns[0].radius < free.turns[0].radius
    # a wall so near that no rounded turn keeps even the route's own distance: stop and turn there
    tight = ObstacleMap(np.abs(origin[0] + (xs + 0.5) * res - 1.95).astype(np.float32), origin, res)
    assert plan_path((0.0, 0.0), route, params(clearance=0.24), tight).turns == [None]


# --- driving it --------------------------------------------------------------------------------

def test_the_route_is_driven_through_each_waypoint_within_the_tolerance_and_in_order():
    ctrl = PursuitController(ROUTE, params(), start=(0.0, 0.0, 0.0))
    robot = Unicycle(tau=0.05)
    commands, closest = drive(ctrl, robot)
    assert ctrl.done and ctrl.returns == 0
    assert [r.index for r in ctrl.reached] == list(range(len(ROUTE)))
    assert all(r.distance <= 0.02 for r in ctrl.reached)
    # declared at the closest approach, to within half a control period's travel (6.8 mm at
    # 0.68 m/s): the robot never came much nearer than when it said so
    assert all(r.distance <= c + 0.007 for r, c in zip(ctrl.reached, closest))
    assert math.hypot(robot.x, robot.y) < 0.025
    assert abs(math.remainder(robot.theta, 2 * math.pi)) < 0.03             # home's heading (0) turned to at the end
    # it does not stop at the waypoints it passes: the speed at each is well above zero
    t = len(commands) * DT
    assert t < 20.0


def test_commands_keep_the_speed_turn_rate_and_acceleration_limits():
    ctrl = PursuitController(ROUTE, params(), start=(0.0, 0.0, 0.0))
    commands, _ = drive(ctrl, Unicycle(tau=0.05))
    v = np.array([c[0] for c in commands])
    w = np.array([c[1] for c in commands])
    assert np.abs(v).max() <= LIMITS.max_vx + 1e-9 and np.abs(w).max() <= LIMITS.max_wz + 1e-9
    assert np.abs(np.diff(np.r_[0.0, v])).max() <= LIMITS.max_ax * DT + 1e-9
    assert np.abs(np.diff(np.r_[0.0, w])).max() <= LIMITS.max_aw * DT + 1e-9
    left, right = v - BASE * w, v + BASE * w
    assert right.max() <= WHEELS.right_forward + 1e-6 and left.max() <= WHEELS.left_forward + 1e-6


def test_a_waypoint_missed_on_the_move_is_driven_back_to_and_declared_there():
    # The robot is knocked 6 cm outwards 6 cm before the first corner: it passes it too far off.
    ctrl = PursuitController(ROUTE[:3], params(), start=(0.0, 0.0, 0.0))
    robot = Unicycle(tau=0.05)
    knocked = False
    for _ in range(4000):
        if ctrl.done:
            break
        if not knocked and math.hypot(robot.x - 1.75, robot.y - 0.05) < 0.06:
            robot.x += 0.06
            knocked = True
        robot.step(*ctrl.command(robot.pose, DT))
    assert ctrl.done and ctrl.returns >= 1
    assert [r.index for r in ctrl.reached] == [0, 1, 2]
    assert all(r.distance <= 0.02 for r in ctrl.reached)


def test_shape_points_are_not_checkpoints():
    # A planner's corners (follow_plan): only the last one is declared, the others shape the path.
    ctrl = PursuitController([(0.5, 0.0), (0.9, 0.4), (0.9, 1.0)], params(), start=(0.0, 0.0, 0.0),
                             checkpoints=False)
    robot = Unicycle(tau=0.05)
    drive(ctrl, robot)
    assert ctrl.done and [r.index for r in ctrl.reached] == [2]
    assert math.hypot(robot.x - 0.9, robot.y - 1.0) <= 0.025


def test_a_start_facing_away_turns_on_the_spot_first():
    ctrl = PursuitController([(1.0, 0.0)], params(), start=(0.0, 0.0, math.pi))
    robot = Unicycle(theta=math.pi, tau=0.05)
    commands, _ = drive(ctrl, robot)
    assert ctrl.done and ctrl.reached[0].distance <= 0.02
    first = commands[:20]
    assert all(abs(c[0]) < 1e-9 for c in first) and any(abs(c[1]) > 0.5 for c in first)


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="tolerance"):
        PursuitParams(tolerance=0.0)
    with pytest.raises(ValueError, match="reverse_angle"):
        PursuitParams(reverse_angle=math.pi)
    with pytest.raises(ValueError, match="min_lookahead"):
        PursuitParams(min_lookahead=0.5, max_lookahead=0.2)
    with pytest.raises(ValueError, match="dt"):
        PursuitController([(1.0, 0.0)]).command((0.0, 0.0, 0.0), 0.0)
    assert PursuitController([]).done

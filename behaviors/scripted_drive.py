"""The scripted drive: visit a world's checkpoints in order on odometry alone.

The stand-in main job until missions exist: it shows the whole stack working — HAL, simulator,
a controller from `plugins.control` — and leaves a picture and a summary behind.

It fails when the robot collided (more than `max_collisions` times: COLLIDED) and stops at once
when the robot is stuck (sim2d's StuckRule: for 1 s its wheels turn while it does not move:
STUCK), as on odometry alone it would otherwise drive on and report the route done. Both need the
simulator's extras (`collision_events`, `stuck_periods`); on another robot they are not judged.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

from botlab.plugins.control import WaypointController, WaypointParams

from .collisions import describe_stuck, first_collision, with_leaves

#: After the drive (done or stuck), the robot steps with its wheels stopped this long [s].
REST_S = 0.3


@dataclass
class DriveResult:
    """What happened: checkpoints reached in order, sim time used [s], and why it ended.
    `collision_leaves`: the leg driven at each collision, by its index in the robot's
    `collision_events()`; `reason`: why the drive did not succeed, in words."""

    reached: int = 0
    total: int = 0
    sim_time: float = 0.0
    status: str = "RUNNING"          # SUCCESS | TIMEOUT | NO_ROUTE | STUCK | COLLIDED
    legs: list[dict] = field(default_factory=list)
    reason: str = ""
    collision_leaves: dict[int, str] = field(default_factory=dict)


def leg_label(i: int, goals: list, route: list) -> str:
    """`leg 2/6 to checkpoint 2 (1.20, 0.40)`: what the drive was doing on leg i (0-based)."""
    gx, gy = goals[i]
    return f"leg {i + 1}/{len(goals)} to checkpoint {i % len(route) + 1} ({gx:.2f}, {gy:.2f})"


def scripted_drive(robot, route: list[tuple[float, float]], timeout: float = 120.0,
                   params: WaypointParams | None = None, progress: bool | None = None,
                   laps: int = 1, on_step=None, max_collisions: int | None = 0,
                   stop_when_stuck: bool = True) -> DriveResult:
    """Drive `robot` through `route` (x, y [m]) `laps` times on its odometry, within `timeout`
    seconds of the robot's clock. Calls `on_step(robot)` after every step when given.

    On the simulator: more than `max_collisions` collisions during the drive make it COLLIDED
    (None: not judged), and a stuck robot ends it STUCK at once (unless not `stop_when_stuck`)."""
    result = DriveResult(total=len(route) * laps)
    if not route:
        result.status = "NO_ROUTE"
        return result
    controller = WaypointController(params)
    show = sys.stderr.isatty() if progress is None else progress
    extras = robot.sim_extras                                         # None but on the simulator
    collision_events = extras.collision_events if extras is not None else None
    stuck_periods = extras.stuck_periods if extras is not None else None
    seen = first = len(collision_events()) if collision_events else 0
    stuck_seen = len(stuck_periods()) if stuck_periods else 0
    t0 = robot.clock.now()
    last_print = 0.0
    leg_start = t0
    goals = [g for _ in range(laps) for g in route]

    def drive_collisions() -> dict:
        events = with_leaves(collision_events(), result.collision_leaves)[first:] if collision_events else []
        return {"collisions": len(events), "collision_events": events}

    def finish(status: str, reason: str = "") -> DriveResult:
        robot.stop()
        for _ in range(int(math.ceil(REST_S / robot.info.period))):   # let it come to rest
            robot.step()
            note(f"coming to rest after leg {len(goals)}/{len(goals)}" if status == "SUCCESS" else f"stopping ({status})")
        if show:
            print("", file=sys.stderr)
        collided = first_collision(drive_collisions())
        if status == "SUCCESS" and max_collisions is not None and collided and \
                len(result.collision_leaves) > max_collisions:
            status, reason = "COLLIDED", collided
        elif collided and status != "SUCCESS":
            reason += f"; {collided}"
        result.status, result.reason = status, reason
        result.sim_time = robot.clock.now() - t0
        return result

    def note(label: str) -> None:
        nonlocal seen
        if collision_events is not None:
            new = len(collision_events(seen))
            for k in range(seen, seen + new):
                result.collision_leaves[k] = label
            seen += new

    for i, goal in enumerate(goals):
        label = leg_label(i, goals, route)
        while True:
            o = robot.odometry()
            pose = (o.x, o.y, o.theta) if o is not None else (0.0, 0.0, 0.0)
            vx, wz, reached = controller.command(pose, goal)
            if reached and o is not None:
                break
            robot.drive(vx, wz)
            robot.step()
            note(label)
            if on_step is not None:
                on_step(robot)
            now = robot.clock.now()
            if stop_when_stuck and stuck_periods is not None:
                stuck = stuck_periods(stuck_seen)
                if stuck:
                    touching = [e for e in collision_events(first) if e["until"] is None] if collision_events else []
                    against = "".join(f", against {'a wall' if e['hit'] == 'wall' else e['hit']} since t={e['t']:.2f} s"
                                      for e in touching[-1:])
                    return finish("STUCK", f"{describe_stuck(stuck[0], now)}{against}, during {label}")
            if now - t0 > timeout:
                robot.stop()
                result.status = "TIMEOUT"
                result.reason = f"still on {label} after {timeout:g} s"
                collided = first_collision(drive_collisions())
                if collided:
                    result.reason += f"; {collided}"
                result.sim_time = now - t0
                return result
            if show and time.monotonic() - last_print > 0.25:
                last_print = time.monotonic()
                print(f"\r  checkpoint {i + 1}/{len(goals)}  sim {now - t0:6.1f} s", end="", file=sys.stderr)
        now = robot.clock.now()
        result.legs.append({"goal": [round(goal[0], 3), round(goal[1], 3)], "sim_time_s": round(now - leg_start, 3),
                            "odometry": [round(pose[0], 4), round(pose[1], 4), round(pose[2], 4)]})
        leg_start = now
        result.reached += 1
    return finish("SUCCESS")

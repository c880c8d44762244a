"""The scripted drive: visit a world's checkpoints in order on odometry alone.

The stand-in main job until missions exist: it shows the whole stack working — HAL, simulator,
a controller from `plugins.control` — and leaves a picture and a summary behind.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

from plugins.control import WaypointController, WaypointParams


@dataclass
class DriveResult:
    """What happened: checkpoints reached in order, sim time used [s], and why it ended."""

    reached: int = 0
    total: int = 0
    sim_time: float = 0.0
    status: str = "RUNNING"          # SUCCESS | TIMEOUT | NO_ROUTE
    legs: list[dict] = field(default_factory=list)


def scripted_drive(robot, route: list[tuple[float, float]], timeout: float = 120.0,
                   params: WaypointParams | None = None, progress: bool | None = None,
                   laps: int = 1, on_step=None) -> DriveResult:
    """Drive `robot` through `route` (x, y [m]) `laps` times on its odometry, within `timeout`
    seconds of the robot's clock. Calls `on_step(robot)` after every step when given."""
    result = DriveResult(total=len(route) * laps)
    if not route:
        result.status = "NO_ROUTE"
        return result
    controller = WaypointController(params)
    show = sys.stderr.isatty() if progress is None else progress
    t0 = robot.clock.now()
    last_print = 0.0
    leg_start = t0
    goals = [g for _ in range(laps) for g in route]
    for i, goal in enumerate(goals):
        while True:
            o = robot.odometry()
            pose = (o.x, o.y, o.theta) if o is not None else (0.0, 0.0, 0.0)
            vx, wz, reached = controller.command(pose, goal)
            if reached and o is not None:
                break
            robot.drive(vx, wz)
            robot.step()
            if on_step is not None:
                on_step(robot)
            now = robot.clock.now()
            if now - t0 > timeout:
                robot.stop()
                result.status = "TIMEOUT"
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
    robot.stop()
    for _ in range(int(math.ceil(0.3 / robot.info.period))):   # let it come to rest
        robot.step()
    if show:
        print("", file=sys.stderr)
    result.status = "SUCCESS"
    result.sim_time = robot.clock.now() - t0
    return result

"""Record a run as an LCM event log with the MBot channel names, so the MBot tools
(lcm-logplayer, lcm-spy, the course's SLAM with --mapping-only) and our replay backend open it.

    with hal.connect("sim", world="empty", seed=1) as robot, RunRecorder("run.log") as rec:
        robot.drive(0.2, 0.0)
        for _ in range(250):
            robot.step()
            rec.record(robot)

After each step, `record(robot)` writes every message that is new since the last call:

| reading              | channel            | LCM type          |
|----------------------|--------------------|-------------------|
| odometry()           | MBOT_ODOMETRY      | pose2D_t          |
| velocity()           | MBOT_VEL           | twist2D_t         |
| encoders()           | MBOT_ENCODERS      | mbot_encoders_t   |
| imu()                | MBOT_IMU           | mbot_imu_t        |
| scans()              | LIDAR              | lidar_t           |
| ground_truth()       | GROUND_TRUTH_POSE  | pose2D_t          |  (when the backend has it)

`record_command(vx, wz, utime)` adds MBOT_VEL_CMD (twist2D_t) for the runner's commands.
"New" means a utime not written yet on that channel. Event timestamps are `timestamp_offset`
+ the message utime (default offset 0: the file depends on the run only, so the same seed gives
the same bytes); pass e.g. the wall-clock start in microseconds to get real dates.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from .lcm import LogWriter
from .messages import Twist2D
from .robot import NotSupportedError, Robot

#: reading -> channel, in the order they are written within one step
CHANNELS = {
    "odometry": "MBOT_ODOMETRY",
    "velocity": "MBOT_VEL",
    "encoders": "MBOT_ENCODERS",
    "imu": "MBOT_IMU",
    "scans": "LIDAR",
    "ground_truth": "GROUND_TRUTH_POSE",
}


class RunRecorder:
    """Writes a robot's new sensor messages to an LCM log after each step (see the module doc).

    `readings`: which of CHANNELS' keys to record (default all); `channels`: overrides of the
    channel names, e.g. {"ground_truth": "TRUE_POSE"}.
    """

    def __init__(self, path, readings=None, channels: dict[str, str] | None = None, timestamp_offset: int = 0):
        self.path = Path(path)
        unknown = set(readings or ()) - set(CHANNELS) | set(channels or {}) - set(CHANNELS)
        if unknown:
            raise ValueError(f"RunRecorder: unknown readings {sorted(unknown)}; known: {', '.join(CHANNELS)}")
        self.readings = tuple(r for r in CHANNELS if readings is None or r in readings)
        self.channels = {**CHANNELS, **(channels or {})}
        self.writer = LogWriter(self.path, timestamp_offset=timestamp_offset)
        self._last: dict[str, int] = {}
        self._truth = "ground_truth" in self.readings
        self.counts: Counter = Counter()

    def record(self, robot: Robot) -> int:
        """Write the robot's new messages; returns how many were written."""
        out: list = []
        for reading in self.readings:
            channel = self.channels[reading]
            if reading == "scans":
                out.extend((s.utime, channel, s) for s in robot.scans())
                continue
            if reading == "ground_truth":
                if not self._truth:
                    continue
                try:
                    msg = robot.ground_truth()
                except NotSupportedError:
                    self._truth = False
                    continue
            else:
                msg = getattr(robot, reading)()
            if msg is not None:
                out.append((msg.utime, channel, msg))
        written = 0
        for utime, channel, msg in sorted(out, key=lambda e: e[0]):   # stable: step order within a utime
            last = self._last.get(channel)
            if last is not None and utime <= last:
                continue
            self._last[channel] = utime
            self.writer.write(channel, msg)
            self.counts[channel] += 1
            written += 1
        return written

    def record_command(self, vx: float, wz: float, utime: int) -> None:
        """A body-velocity command as MBOT_VEL_CMD."""
        self.writer.write("MBOT_VEL_CMD", Twist2D(int(utime), float(vx), 0.0, float(wz)))
        self.counts["MBOT_VEL_CMD"] += 1

    @property
    def events_written(self) -> int:
        return self.writer.events_written

    def close(self) -> None:
        self.writer.close()

    def __enter__(self) -> "RunRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

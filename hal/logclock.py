"""One clock for every channel of a recorded log.

Real LCM logs mix clocks. Each message carries the `utime` of the machine that made it, and
each event carries the logger's receive `timestamp`; the two differ by a clock offset plus the
delivery delay. In the logs students of the course recorded:

* a channel's clock can be another machine's, far from the rest: the 2015 Maebot log's
  `TRUE_POSE` runs 342.7 days ahead of its lidar and encoders (it was recorded during a later
  replay of the log);
* a channel's utime can be frozen: `MAEBOT_IMU` repeats one value (the IMU's own counter,
  7.36e9 us) in every message;
* a channel's utimes can be garbage: `SLAM_PARTICLES` and `SLAM_MAP` of the 2017 and 2023 logs
  hold values decades away that change from message to message;
* one message's utime can be wrong (a flipped bit adds 12.7 days).

The event timestamps are one clock for the whole file, so they are the yardstick:
`plan_clocks` looks at `utime - timestamp` channel by channel and says, for each, how to put its
messages on the clock the most channels share (the *reference clock*):

* `kept`: the channel is on the reference clock; its own utimes are used;
* `shifted`: a consistent clock of its own, `shift_us` away: every utime is moved by it (the
  channel's own timing, to the microsecond, is kept);
* `from_timestamps`: frozen or meaningless utimes: each message is re-timed as its event
  timestamp plus the reference clock's offset.

In `kept` and `shifted` channels, a message whose utime strays from its channel's clock (ahead
of it by more than `TOLERANCE_US`, or behind it by more than `MAX_DELAY_US`, which is what a late
delivery looks like) is re-timed from its event timestamp (counted as `retimed`).

When the event timestamps themselves do not advance (a log written without them), there is
nothing to compare with: every channel is `kept`, and `ClockPlan.usable` is False.

Sensor channels of one robot can sit on two machines' clocks a fraction of a second apart (the
2017 MBot's odometry came from its BeagleBone, 0.3 s behind the lidar's Raspberry Pi):
`align_sensors` shifts them onto the lidar's clock, judged at their fastest deliveries.

    plan = plan_clocks({"LIDAR": [(ts, utime), ...], "TRUE_POSE": [...]})
    for line in plan.warnings():
        print(line)
    utime = plan.retime("TRUE_POSE", timestamp, utime)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: How far [us] a utime may run ahead of its channel's clock (in utime - timestamp) and still be
#: believed: a message cannot be received before it was made, so only the clocks' jitter
#: allows it.
TOLERANCE_US = 2_000_000

#: How far [us] a utime may fall behind its channel's clock and still be believed: a late
#: delivery (delays of 0.8 s, and 2.5 s in bursts, are seen in real logs: wifi, a busy logger)
#: looks the same, so this side allows much more.
MAX_DELAY_US = 60_000_000

#: Two channels whose clocks (median utime - timestamp) differ by more than this [us] are on
#: different clocks.
SAME_CLOCK_US = 2_000_000

KEPT, SHIFTED, FROM_TIMESTAMPS = "kept", "shifted", "from_timestamps"


@dataclass(frozen=True)
class ChannelClock:
    """How one channel's messages are put on the reference clock (see the module doc).

    offset_us: the channel's median utime - timestamp [us]; shift_us: added to its utimes
    (`shifted`); retimed: messages re-timed from their event timestamps; reason: why, in words.
    """

    channel: str
    messages: int
    action: str
    offset_us: int = 0
    shift_us: int = 0
    retimed: int = 0
    reason: str = ""

    def as_dict(self) -> dict:
        return {"messages": self.messages, "action": self.action, "offset_s": round(self.offset_us / 1e6, 6),
                "shift_s": round(self.shift_us / 1e6, 6), "retimed": self.retimed, "reason": self.reason}


@dataclass
class ClockPlan:
    """The clock of every channel, and the reference clock's offset (utime - timestamp) [us]."""

    channels: dict[str, ChannelClock] = field(default_factory=dict)
    reference_offset_us: int = 0
    usable: bool = True
    _outliers: dict[str, set[int]] = field(default_factory=dict, repr=False)

    def retime(self, channel: str, timestamp: int, utime: int | None, index: int | None = None) -> int:
        """The utime [us] of a message on the reference clock. `utime` None (a type without one)
        is re-timed from the timestamp; `index` is the message's position in its channel (the
        order `plan_clocks` saw), used to find the outliers it re-times."""
        c = self.channels.get(channel)
        if utime is None or c is None:
            return int(timestamp) + self.reference_offset_us if self.usable or utime is None else int(utime)
        if c.action == FROM_TIMESTAMPS:
            return int(timestamp) + self.reference_offset_us
        if index is not None and index in self._outliers.get(channel, ()):
            return int(timestamp) + c.offset_us + c.shift_us
        return int(utime) + c.shift_us

    @property
    def changed(self) -> list[ChannelClock]:
        """Channels whose utimes are not used as they are."""
        return [c for c in self.channels.values() if c.action != KEPT or c.retimed]

    def warnings(self) -> list[str]:
        """One line per channel whose times were changed, naming it and what was done."""
        return [f"{c.channel}: {c.reason}" for c in self.changed]

    def as_dict(self) -> dict:
        return {"usable": self.usable, "reference_offset_s": round(self.reference_offset_us / 1e6, 6),
                "channels": {name: c.as_dict() for name, c in sorted(self.channels.items())}}


def plan_clocks(samples: dict[str, list[tuple[int, int]]], tolerance_us: int = TOLERANCE_US,
                same_clock_us: int = SAME_CLOCK_US, max_delay_us: int = MAX_DELAY_US) -> ClockPlan:
    """The clock plan of a log from `samples`: channel -> [(event timestamp [us], utime [us]),
    ...] in file order, for the messages that carry a utime of their own. See the module doc."""
    if not _timestamps_advance(samples):
        plan = ClockPlan(usable=False)
        for name, pairs in samples.items():
            plan.channels[name] = ChannelClock(name, len(pairs), KEPT, reason="the event timestamps do not "
                                               "advance: its utimes are used as they are")
        return plan
    stats = {name: _channel_stats(pairs, tolerance_us, max_delay_us) for name, pairs in samples.items() if pairs}
    clocked = {name: s for name, s in stats.items() if s["clock"]}
    reference = _reference_offset(clocked, same_clock_us)
    plan = ClockPlan(reference_offset_us=reference)
    for name, s in stats.items():
        n = s["n"]
        if not s["clock"]:
            plan.channels[name] = ChannelClock(name, n, FROM_TIMESTAMPS, s["offset"], retimed=n,
                                               reason=f"{s['why']}; its {n} messages re-timed from their event "
                                                      f"timestamps")
            continue
        shift = 0 if abs(s["offset"] - reference) <= same_clock_us else reference - s["offset"]
        outliers = s["outliers"]
        if outliers:
            plan._outliers[name] = outliers
        if shift:
            reason = (f"its clock runs {_span(-shift)} {'ahead of' if shift < 0 else 'behind'} the other channels'; "
                      f"its utimes shifted by {shift / 1e6:+.6f} s")
        else:
            reason = ""
        if outliers:
            reason += ("; " if reason else "") + (f"{len(outliers)} of {n} messages with a utime off its clock "
                                                  f"(more than {tolerance_us / 1e6:g} s ahead or "
                                                  f"{max_delay_us / 1e6:g} s behind), re-timed from their event "
                                                  f"timestamps")
        plan.channels[name] = ChannelClock(name, n, SHIFTED if shift else KEPT, s["offset"], shift, len(outliers),
                                           reason or "on the reference clock")
    return plan


#: Sensor channels whose clocks differ by more than this [us] at their fastest deliveries are
#: on different machines' clocks (a 2017 MBot's odometry ran 0.3 s behind its lidar); below
#: it, the difference is the delivery delay's.
FINE_US = 100_000


def align_sensors(plan: ClockPlan, latest: dict[str, list[tuple[int, int]]], anchor: str,
                  fine_us: int = FINE_US) -> ClockPlan:
    """Put the sensor channels of `latest` on the `anchor` channel's clock (the lidar's), to
    within their delivery delays. `latest`: channel -> [(event timestamp [us], the latest
    moment [us] the message describes: its utime, or a scan's last ray)] in file order.

    A message is received after the moment it describes, so the largest `moment - timestamp`
    (robustly: the 99th percentile) is a channel's clock offset plus its shortest delivery
    delay. Channels whose figure differs from the anchor's by more than `fine_us` are shifted
    by the difference. Changes `plan` in place and returns it."""
    base = plan.channels.get(anchor)
    if not plan.usable or base is None or base.action == FROM_TIMESTAMPS or anchor not in latest:
        return plan

    def fastest(name: str) -> int | None:
        c = plan.channels[name]
        pairs = [(t, m) for i, (t, m) in enumerate(latest[name]) if i not in plan._outliers.get(name, ())]
        if not pairs:
            return None
        a = np.asarray(pairs, dtype=np.float64)
        return int(np.percentile(a[:, 1] + c.shift_us - a[:, 0], 99))

    ref = fastest(anchor)
    for name in latest:
        c = plan.channels.get(name)
        if name == anchor or c is None or c.action == FROM_TIMESTAMPS or ref is None:
            continue
        own = fastest(name)
        if own is None or abs(ref - own) <= fine_us:
            continue
        shift = ref - own
        why = (f"its clock runs {abs(shift) / 1e6:.3f} s {'behind' if shift > 0 else 'ahead of'} the clock of "
               f"{anchor} (at their fastest deliveries); shifted by {shift / 1e6:+.6f} s onto it")
        reason = why if c.action == KEPT and not c.retimed else f"{c.reason}; {why}"
        plan.channels[name] = ChannelClock(name, c.messages, SHIFTED, c.offset_us, c.shift_us + shift, c.retimed,
                                           reason)
    return plan


def _timestamps_advance(samples: dict[str, list[tuple[int, int]]]) -> bool:
    ts = [t for pairs in samples.values() for t, _ in pairs]
    return len(ts) >= 2 and max(ts) > min(ts)


def _channel_stats(pairs: list[tuple[int, int]], tolerance_us: int, max_delay_us: int) -> dict:
    # float64: a damaged log's utimes may sit anywhere in int64, where a difference overflows
    # (integers stay exact up to 2^53 us, 285 years)
    a = np.asarray(pairs, dtype=np.float64)
    n = len(a)
    ts, ut = a[:, 0], a[:, 1]
    d = ut - ts
    offset = int(np.median(d))
    if n >= 3 and np.all(ut == ut[0]):
        return {"n": n, "clock": False, "offset": offset, "why": f"its utime is frozen at {pairs[0][1]}"}
    stray = (d - offset > tolerance_us) | (offset - d > max_delay_us)
    if n >= 3 and stray.sum() * 2 > n:
        return {"n": n, "clock": False, "offset": offset,
                "why": f"its utimes do not follow a clock ({int(stray.sum())} of {n} stray)"}
    return {"n": n, "clock": True, "offset": offset, "outliers": set(np.flatnonzero(stray).tolist())}


def _reference_offset(clocked: dict[str, dict], same_clock_us: int) -> int:
    """The offset of the clock the most channels share (ties: the most messages)."""
    if not clocked:
        return 0
    best = None
    for name, s in clocked.items():
        members = [m for m in clocked.values() if abs(m["offset"] - s["offset"]) <= same_clock_us]
        key = (len(members), sum(m["n"] for m in members))
        if best is None or key > best[0]:
            best = (key, members)
    members = best[1]  # type: ignore[index]  # at least one clocked channel
    # The channel with the most messages in the group speaks for it.
    return max(members, key=lambda m: m["n"])["offset"]


def _span(us: int) -> str:
    s = abs(us) / 1e6
    if s >= 2 * 86400:
        return f"{s / 86400:.1f} days"
    if s >= 2 * 3600:
        return f"{s / 3600:.1f} h"
    return f"{s:.3f} s"

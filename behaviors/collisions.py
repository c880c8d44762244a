"""Collisions and stuck periods of a run, in words (run summaries, expectations, headlines).

A summary (of `botlab run` or `botlab sim`, simulator backend) holds `collisions` (the count, as
sim2d counts them) and `collision_events`, one per counted collision:

    {"t": 11.34, "x": 1.6974, "y": 0.0918, "hit": "wall", "leaf": "Run/Task/drive_to", "until": null}

`t` robot time [s] when the contact began, `x`, `y` the robot's true position then [m], `hit`
"wall" or "crate ID", `leaf` the tree path of the leaf that was running (the tip of the tree at
the tick before; for `botlab sim`, the scripted drive's leg), `until` when the contact ended
(null: still touching at the end). `stuck` lists the periods the robot was stuck (sim2d's
StuckRule: its wheels turning, the robot not moving).
"""

from __future__ import annotations

from .summary import RunSummary

#: How many collisions a message spells out before "and N more".
SHOWN = 3


def describe_collision(event: dict) -> str:
    """One collision in words: `t=11.34 s at (1.70, 0.09): hit a wall during Run/Task/drive_to`."""
    hit = event.get("hit") or "something"
    what = "a wall" if hit == "wall" else hit
    x, y = (round(float(event[k]), 2) + 0.0 for k in ("x", "y"))       # + 0.0: no "-0.00"
    text = f"t={event['t']:.2f} s at ({x:.2f}, {y:.2f}): hit {what}"
    if event.get("leaf"):
        text += f" during {event['leaf']}"
    return text


def describe_collisions(summary: RunSummary | dict, shown: int = SHOWN) -> str | None:
    """The summary's collisions in words (None without any): `2 collisions: t=... ; t=...`; the
    first `shown` of them, those alike at the same instant as one "(xN)" (summaries written before
    sim2d counted a corner's two edges as one collision hold such pairs)."""
    summary = RunSummary.of(summary)
    n = summary.collisions or 0
    if not n:
        return None
    groups: list[list] = []          # [description, how many]
    for e in summary.collision_events or []:
        d = describe_collision(e)
        if groups and groups[-1][0] == d:
            groups[-1][1] += 1
        else:
            groups.append([d, 1])
    text = f"{n} collision{'s' if n != 1 else ''}"
    if groups:
        text += ": " + "; ".join(d + (f" (x{k})" if k > 1 else "") for d, k in groups[:shown])
        if len(groups) > shown:
            text += f"; and {sum(k for _, k in groups[shown:])} more"
    return text


def first_collision(summary: RunSummary | dict) -> str | None:
    """`N collisions, the first t=... at (x, y): hit ... during LEAF` (None without any)."""
    summary = RunSummary.of(summary)
    n = summary.collisions or 0
    if not n:
        return None
    events = summary.collision_events or []
    text = f"{n} collision{'s' if n != 1 else ''}"
    if events:
        text += (", the first " if n > 1 else ": ") + describe_collision(events[0])
    return text


def with_leaves(events: list[dict], leaves) -> list[dict]:
    """`events` (the simulator's, without a leaf) with each one's `leaf` put in, after `hit`:
    `leaves` maps an event's index to it (a list or a dict; missing ones get None)."""
    get = leaves.get if isinstance(leaves, dict) else (lambda i: leaves[i] if i < len(leaves) else None)
    out = []
    for i, e in enumerate(events):
        d = {k: v for k, v in e.items() if k not in ("leaf", "until")}
        d["leaf"] = get(i)
        d["until"] = e.get("until")
        out.append(d)
    return out


def describe_stuck(period: dict, now: float | None = None) -> str:
    """A stuck period in words: `stuck from t=11.34 s at (1.70, 0.09) for 1.00 s: the wheels
    drove 0.30 m, the robot moved 0.00 m` (`now` [s]: the length of a period that still lasts)."""
    end = period.get("until")
    end = now if end is None else end
    length = f" for {end - period['t']:.2f} s" if end is not None else ""
    x, y = (round(float(period[k]), 2) + 0.0 for k in ("x", "y"))
    return (f"stuck from t={period['t']:.2f} s at ({x:.2f}, {y:.2f}){length}: "
            f"the wheels drove {period['wheels_m']:.2f} m, the robot moved {period['moved_m']:.2f} m")

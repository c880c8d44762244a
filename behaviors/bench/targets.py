"""The targets of `botlab bench ...`: named thresholds each bench judges its figures against.

A bench declares its targets (`Target`: a name, the default threshold, which way is good, the
unit, and what is measured, wall or CPU time said truthfully), measures, then `judge`s every
figure: the missed targets come back as sentences naming the target, the figure and the
threshold, and the command exits 1 when there is one (`exit_status`). A figure that could not be
measured misses its target: a gate that cannot be evaluated does not pass.

`--target NAME=VALUE` (repeatable) replaces a default, so a script can tighten or loosen a gate,
and a test can demand the impossible and see the bench fail:

    botlab bench runner --duration 2 --target overhead=0.01      # exit 1: "overhead: ... (target < 0.01)"
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, replace
from typing import Iterable, Mapping

from ..errors import BotlabError

#: How a figure meets its threshold.
_OPS = {">=": (lambda v, t: v >= t, "at least"), ">": (lambda v, t: v > t, "above"),
        "<": (lambda v, t: v < t, "below"), "<=": (lambda v, t: v <= t, "at most")}


class TargetError(BotlabError, ValueError):
    """A `--target` override that names no target of the bench, or whose value is not a number."""


@dataclass(frozen=True)
class Target:
    """One threshold: `name` (what `--target` names), `value` (the default), `op` (">=", ">",
    "<" or "<=": the figure `op` value meets it), `unit` (may be ""), `what` (the figure, with
    whether it is wall or CPU time)."""

    name: str
    value: float
    op: str
    unit: str
    what: str

    def __post_init__(self):
        if self.op not in _OPS:
            raise ValueError(f"target {self.name}: op must be one of {', '.join(_OPS)}, got {self.op!r}")

    def met_by(self, figure) -> bool:
        return figure is not None and not (isinstance(figure, float) and math.isnan(figure)) \
            and bool(_OPS[self.op][0](figure, self.value))

    def describe(self) -> str:
        """"overhead < 2 (botlab runner wall time / bare py_trees wall time)"."""
        return f"{self.name} {self.op} {_num(self.value)}{_unit(self.unit)} ({self.what})"

    def miss(self, figure) -> str | None:
        """None when `figure` meets the target, else the sentence saying how it missed."""
        if self.met_by(figure):
            return None
        if figure is None or (isinstance(figure, float) and math.isnan(figure)):
            return f"{self.name}: not measured, target {self.op} {_num(self.value)}{_unit(self.unit)} ({self.what})"
        return (f"{self.name}: {_num(figure)}{_unit(self.unit)}, target {self.op} {_num(self.value)}{_unit(self.unit)} "
                f"({self.what})")


def _num(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return str(v)
    return f"{v:.4g}" if abs(v) < 1e5 else f"{v:,.0f}"


def _unit(unit: str) -> str:
    return unit if unit in ("", "x", "%") else f" {unit}"


def resolve(defaults: Iterable[Target], overrides: Mapping[str, float] | None = None) -> dict[str, Target]:
    """{name: Target} with the values of `overrides` in place of the defaults. Raises
    TargetError for a name that is not one of the targets (with the nearest valid names)."""
    targets = {t.name: t for t in defaults}
    for name, value in (overrides or {}).items():
        if name not in targets:
            near = difflib.get_close_matches(name, list(targets), n=1)
            raise TargetError(f"no target {name!r}" + (f" (did you mean {near[0]!r}?)" if near else "")
                              + f"; this bench's targets: {', '.join(targets) or 'none'}")
        targets[name] = replace(targets[name], value=float(value))
    return targets


def parse_overrides(items: Iterable[str] | None) -> dict[str, float]:
    """`["overhead=1.5", "rtf_lidar=50"]` -> {"overhead": 1.5, "rtf_lidar": 50.0}; TargetError
    for an item that is not NAME=NUMBER."""
    out: dict[str, float] = {}
    for item in items or ():
        name, sep, raw = item.partition("=")
        try:
            value = float(raw)
        except ValueError:
            value = None
        if not sep or not name or value is None or math.isnan(value):
            raise TargetError(f"--target {item!r}: expected NAME=NUMBER, for example --target overhead=1.5")
        out[name.strip()] = value
    return out


def judge(targets: Mapping[str, Target], figures: Mapping[str, object]) -> list[str]:
    """One sentence per target that its figure misses (a figure absent from `figures` or None
    misses: it was not measured)."""
    return [m for name, t in targets.items() if (m := t.miss(figures.get(name))) is not None]


def report(targets: Mapping[str, Target], figures: Mapping[str, object], missed: list[str]) -> dict:
    """The payload fields every bench carries: the thresholds, the figures judged, the misses."""
    return {"targets": {n: t.value for n, t in targets.items()},
            "judged": {n: figures.get(n) for n in targets},
            "missed": list(missed), "meets_targets": not missed}


def verdict(targets: Mapping[str, Target], missed: list[str]) -> str:
    """The closing lines of a bench's human text."""
    if missed:
        return "targets missed:\n" + "\n".join(f"  - {m}" for m in missed)
    return "every target met: " + "; ".join(t.describe() for t in targets.values())


def exit_status(payload: dict) -> int:
    """1 when the payload records a missed target (or none met), else 0."""
    return 1 if payload.get("missed") or not payload.get("meets_targets", False) else 0


__all__ = ["Target", "TargetError", "exit_status", "judge", "parse_overrides", "report", "resolve", "verdict"]

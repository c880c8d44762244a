"""pytest plugin: a mission with an `expect:` block is a test.

Installed with botlab (entry point `pytest11`), so `pytest missions/` collects every YAML file
that has top-level `mission:` and `expect:` keys, runs it in sim with its seed, and fails with
the expectations that broke, the last ticks of the trace and the picture's path. Run folders go
under pytest's temporary directory (`--basetemp` to keep them somewhere).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml


def _is_mission_test(path: Path) -> bool:
    try:
        with open(path) as f:
            doc = yaml.safe_load(f)
    except (OSError, yaml.YAMLError):
        return False
    return isinstance(doc, dict) and "mission" in doc and "expect" in doc


def pytest_collect_file(parent, file_path: Path):
    if file_path.suffix in (".yaml", ".yml") and _is_mission_test(file_path):
        return MissionFile.from_parent(parent, path=file_path)
    return None


class MissionFile(pytest.File):
    def collect(self):
        with open(self.path) as f:
            name = yaml.safe_load(f).get("mission", self.path.stem)
        yield MissionItem.from_parent(self, name=str(name))


class MissionFailed(Exception):
    """A mission whose expectations broke (or that did not load)."""

    def __init__(self, lines: list[str]):
        self.lines = lines
        super().__init__("\n".join(lines))


class MissionItem(pytest.Item):
    def runtest(self) -> None:
        from .mission import MissionError, load_mission
        from .runner import RunError, run_mission

        try:
            mission = load_mission(self.path)
        except MissionError as e:
            raise MissionFailed(["the mission does not validate:"] + e.problems) from None
        out = self.config._tmp_path_factory.mktemp(f"mission-{mission.name}")
        try:
            summary = run_mission(mission, out, view=False)
        except RunError as e:
            raise MissionFailed([f"the mission could not start: {e}"]) from None
        failures = summary.expectations["failures"]
        if failures:
            lines = [f"mission {mission.name} ({self.path}): {len(failures)} expectation(s) broken:"]
            lines += [f"  - {f}" for f in failures]
            lines.append(f"status {summary.status}" + (f" ({summary.reason})" if summary.reason else "")
                         + f" after {summary.sim_time_s:.2f} s sim, {summary.ticks} ticks")
            lines.append("last ticks of the trace:")
            lines += ["  " + _tick_line(t) for t in _last_lines(Path(summary.trace), 3)]
            if summary.picture:
                lines.append(f"picture: {summary.picture}")
            lines.append(f"summary: {out / 'summary.json'}")
            raise MissionFailed(lines)

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, MissionFailed):
            return "\n".join(excinfo.value.lines)
        return super().repr_failure(excinfo)

    def reportinfo(self):
        return self.path, 0, f"mission: {self.name}"


def _last_lines(path: Path, n: int) -> list[dict]:
    from .runner import read_trace
    try:
        ticks = read_trace(path)
    except (OSError, ValueError):
        return []
    return [{**t, "status": {p: s for p, s in t["status"].items() if s != "-"}} for t in ticks[-n:]]


def _tick_line(tick: dict) -> str:
    statuses = " ".join(f"{p}={s}" for p, s in tick.get("status", {}).items())
    return f"tick {tick['tick']} t={tick['t']:.2f} s: {statuses}"

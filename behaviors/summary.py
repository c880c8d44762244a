"""`RunSummary`: what a run ended with, as the runner writes it to `summary.json`.

One field per top-level key of `summary.json`, in the order the file lists them (the types of
the values, their units and meanings: `behaviors/summary_schema.py`, which `expect:` checks are
compiled against). `to_json()` writes exactly the file the runner always wrote and
`from_json(text)` reads one back (`RunSummary.from_json(text).to_json() == text`):

* the fields of every run (`ALWAYS`) are written even when null;
* the others are written only when the run has them (`None`: absent): a waypoint's figures only
  after one was reached, the simulator's only in sim, `link` only on the robot, the files only
  when written. `coverage` is the one that may be null while present: it goes with
  `map_accuracy` (null when the map's free space is not an enclosed arena);
* keys this version does not know (a newer botlab's) are kept in `extra`, written last.

Nested values stay plain JSON data (dicts and lists), as the check language reads them. Readers
use the fields (`summary.status`, `summary.events`); a summary also reads by key
(`summary["status"]`, `summary.get("coverage")`), as `expect:` checks and summary.json name
its fields.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any, Iterator

__all__ = ["ALWAYS", "RunSummary"]

#: The fields every summary.json holds (null when the run has no value).
ALWAYS = ("mission", "file", "status", "reason", "ticks", "sim_time_s", "wall_time_s", "real_time_factor", "robot",
          "overrides", "parameters", "final_pose", "true_pose", "pose_error_m", "heading_error_rad", "poses",
          "node_time_s", "log", "events", "expectations", "trace")
#: Optional fields written whenever another one is: field -> the one it goes with.
GOES_WITH = {"coverage": "map_accuracy"}


@dataclass
class RunSummary:
    """A run's summary (module docstring). Units in the names; `[x, y, theta]` poses in m, m, rad."""

    # --- every run
    mission: str | None = None                  # the mission's name
    file: str | None = None                     # the mission file
    status: str | None = None                   # SUCCESS, FAILURE, TIMEOUT, STUCK, STOPPED, ERROR, INTERRUPTED
    reason: str | None = None                   # why the run ended so ("" on success)
    ticks: int | None = None
    sim_time_s: float | None = None             # robot time
    wall_time_s: float | None = None
    real_time_factor: float | None = None       # robot time / wall time
    robot: dict = field(default_factory=dict)   # the robot options used: backend, world, seed, ...
    overrides: dict = field(default_factory=dict)   # --set and the command line's options
    parameters: dict = field(default_factory=dict)  # the mission's parameters
    final_pose: list | None = None              # the estimate (the pose key) at the end
    true_pose: list | None = None               # the truth at the end (sim)
    pose_error_m: float | None = None
    heading_error_rad: float | None = None
    poses: dict = field(default_factory=dict)   # record.poses: label -> {key, final, error, heading_error}
    node_time_s: dict = field(default_factory=dict)  # s of CPU each leaf took, by tree path
    log: Any = None                             # the log nodes' messages; the LCM log's path with --record
    events: list = field(default_factory=list)  # {t, node, kind, ...}: waypoints reached, paths started, ...
    # --- when the run has them
    waypoints_reached: int | None = None
    waypoint_true_error_max_m: float | None = None
    path_length_m: float | None = None
    time_lower_bound_s: float | None = None
    home_error_m: float | None = None
    world: str | None = None                    # the simulator's figures (sim) ...
    seed: int | None = None
    distance_m: float | None = None
    collisions: int | None = None
    collision_events: list | None = None
    stuck: list | None = None
    crates: list | None = None                  # ... and its crates, when the world has any
    dockings: int | None = None
    stack: dict | None = None
    tracked_crates: list | None = None
    keys: dict | None = None                    # record.keys: key -> value at the end
    previous_run: str | None = None             # where the folder's earlier run was moved
    failed_leaf: dict | None = None             # {path, message, t} of the leaf whose failure ended the run
    link: dict | None = None                    # the robot's link (mbot)
    ate: dict | None = None                     # trajectory error of the estimate (sim)
    trajectory_csv: str | None = None
    map: dict | None = None                     # the map on the blackboard: files and geometry
    map_accuracy: dict | None = None            # the map against the walls (sim)
    coverage: dict | None = None                # the reachable free space the map knows (sim)
    picture: str | None = None
    video: str | None = None
    trajectory_picture: str | None = None
    # --- every run, last
    expectations: dict | None = None            # the expect block judged: {failures, passed, ...}; null without one
    trace: str | None = None                    # trace.jsonl
    #: Keys of a summary.json this version does not know, as read.
    extra: dict = field(default_factory=dict)

    # --- the file
    def to_dict(self) -> dict:
        """The summary as summary.json holds it (module docstring)."""
        out = {}
        for f in _FIELDS:
            value = getattr(self, f)
            if f in ALWAYS or value is not None or (f in GOES_WITH and getattr(self, GOES_WITH[f]) is not None):
                out[f] = value
        out.update(self.extra)
        return out

    def to_json(self) -> str:
        """summary.json's text."""
        return json.dumps(self.to_dict(), indent=2) + "\n"

    @classmethod
    def from_dict(cls, data: dict) -> "RunSummary":
        """A summary from summary.json's data (or any dict of its fields; unknown keys go to `extra`)."""
        return cls(**{k: v for k, v in data.items() if k in _FIELDS},
                   extra={k: v for k, v in data.items() if k not in _FIELDS})

    @classmethod
    def from_json(cls, text: str) -> "RunSummary":
        """A summary from summary.json's text."""
        return cls.from_dict(json.loads(text))

    @classmethod
    def read(cls, path) -> "RunSummary":
        """A run folder's summary.json (or the file itself)."""
        from pathlib import Path
        path = Path(path)
        return cls.from_json((path / "summary.json" if path.is_dir() else path).read_text())

    @classmethod
    def of(cls, summary: "RunSummary | dict") -> "RunSummary":
        """`summary` as a RunSummary (a dict of summary.json's fields is read)."""
        return summary if isinstance(summary, RunSummary) else cls.from_dict(summary)

    # --- read by key, as summary.json names the fields
    def __getitem__(self, key: str):
        data = self.to_dict()
        return data[key]

    def get(self, key: str, default=None):
        return self.to_dict().get(key, default)

    def __contains__(self, key: object) -> bool:
        return key in self.to_dict()

    def __iter__(self) -> Iterator[str]:
        """The keys summary.json holds, in order (`keys` is a field: summary.json's "keys")."""
        return iter(self.to_dict())

    def __len__(self) -> int:
        return len(self.to_dict())

    def items(self):
        return self.to_dict().items()


_FIELDS = tuple(f.name for f in dataclasses.fields(RunSummary) if f.name != "extra")

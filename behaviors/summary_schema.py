"""The run summary's fields and their types: what an `expect:` check may name.

`SUMMARY` maps each top-level field of `summary.json` (as `behaviors.runner` writes it, before the
expectations are judged) to its `Type`, with the unit or meaning in `doc`. `botlab validate`
compiles every check against it (behaviors/checklang.py); the test suite holds a real run's
summary to it, so the two cannot drift apart unnoticed. A field may be absent from a given run
(`waypoints_reached` only after a waypoint was reached, `link` only on the robot, the
simulator's figures only in sim); a check naming it then fails with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Type:
    """One value's type: kind is "num" (int or float), "int", "bool", "str", "list" (of `item`),
    "record" (the named `fields`), "map" (any key, values of type `item`) or "any". `nullable`:
    may be null. `doc`: its unit or meaning, for messages and docs/missions.md."""

    kind: str
    doc: str = ""
    item: "Type | None" = None
    fields: tuple = ()
    nullable: bool = False
    open: bool = False                  # a record whose other fields are allowed (of any type)
    choices: tuple = ()                 # text: the values it can take ("" for any)

    def field(self, name: str) -> "Type | None":
        """The type of record field `name`, None if it has none."""
        return dict(self.fields).get(name)

    def describe(self) -> str:
        """'a number', 'a list of numbers', 'a mapping (fraction, reachable_cells)' ..."""
        if self.kind == "record":
            return f"a mapping ({', '.join(n for n, _ in self.fields)})"
        if self.kind == "list":
            inner = self.item.describe() if self.item else "values"
            return f"a list of {_plural(inner)}"
        if self.kind == "map":
            return "a mapping"
        return {"num": "a number", "int": "a whole number", "bool": "a boolean", "str": "text",
                "any": "a value", "null": "null"}[self.kind]


def _plural(described: str) -> str:
    for one, many in (("a number", "numbers"), ("a whole number", "whole numbers"), ("a boolean", "booleans"),
                      ("text", "texts"), ("a mapping", "mappings"), ("a value", "values")):
        if described.startswith(one):
            return many + described[len(one):]
    return described


def num(doc: str = "", nullable: bool = False) -> Type:
    return Type("num", doc, nullable=nullable)


def whole(doc: str = "", nullable: bool = False) -> Type:
    return Type("int", doc, nullable=nullable)


def text(doc: str = "", nullable: bool = False, choices: tuple = ()) -> Type:
    return Type("str", doc, nullable=nullable, choices=choices)


def boolean(doc: str = "") -> Type:
    return Type("bool", doc)


def listof(item: Type, doc: str = "", nullable: bool = False) -> Type:
    return Type("list", doc, item=item, nullable=nullable)


def record(doc: str = "", nullable: bool = False, open: bool = False, **fields: Type) -> Type:
    return Type("record", doc, fields=tuple(fields.items()), nullable=nullable, open=open)


def mapping(item: Type, doc: str = "") -> Type:
    return Type("map", doc, item=item)


ANY = Type("any")
POSE = listof(num(), "[x m, y m, theta rad]")

#: One entry of `poses` (a label of the mission's `record.poses`).
RECORDED_POSE = record("a recorded pose", key=text("its blackboard key"), final=listof(num(), "[x m, y m, theta rad]",
                       nullable=True), error=num("m, from the true pose (sim)"),
                       heading_error=num("rad, from the true heading (sim)"))

SUMMARY: dict[str, Type] = {
    "mission": text("the mission's name"),
    "file": text("the mission file"),
    "status": text("SUCCESS, FAILURE, TIMEOUT, STUCK, STOPPED, ERROR or INTERRUPTED",
                   choices=("SUCCESS", "FAILURE", "TIMEOUT", "STUCK", "STOPPED", "ERROR", "INTERRUPTED", "RUNNING")),
    "reason": text("why the run ended so (null on success)", nullable=True),
    "ticks": whole("ticks of the tree"),
    "sim_time_s": num("s of robot time"),
    "wall_time_s": num("s of wall time"),
    "real_time_factor": num("robot time / wall time", nullable=True),
    "robot": mapping(ANY, "the robot options used: backend, world, seed, ..."),
    "overrides": mapping(ANY, "the --set and command-line options given"),
    "parameters": mapping(ANY, "the mission's parameters, by name"),
    "final_pose": listof(num(), "[x m, y m, theta rad], the estimate (pose_key) at the end", nullable=True),
    "true_pose": listof(num(), "[x m, y m, theta rad], the truth at the end (sim)", nullable=True),
    "pose_error_m": num("m, the estimate's distance from the truth at the end (sim)", nullable=True),
    "heading_error_rad": num("rad, the estimate's heading error at the end (sim)", nullable=True),
    "poses": mapping(RECORDED_POSE, "by label of record.poses: key, final, error [m], heading_error [rad]"),
    "node_time_s": mapping(num(), "s of CPU each leaf took, by tree path"),
    "log": ANY,  # the log nodes' messages; the recorded LCM log's path on the robot
    "events": listof(record("one event (and its own fields)", open=True, t=num("s"), node=text("tree path"),
                            kind=text("what happened"))),
    "waypoints_reached": whole("waypoints reached (when any was)"),
    "waypoint_true_error_max_m": num("m, the largest true error at a reached waypoint (sim)"),
    "path_length_m": num("m, the planned paths' length"),
    "time_lower_bound_s": num("s, those paths at the speed limit"),
    "home_error_m": num("m, the true distance from the `home` place at the end (sim)"),
    "world": text("the world's name (sim)"),
    "seed": whole("the world's seed (sim)"),
    "distance_m": num("m driven, true (sim)"),
    "collisions": whole("contacts with walls or crates (sim)"),
    "collision_events": listof(record("one collision", t=num("s"), x=num("m"), y=num("m"), hit=text("wall or crate ID"),
                                      leaf=text("the running leaf", nullable=True),
                                      until=num("s", nullable=True))),
    "stuck": listof(record("one stuck period", t=num("s"), until=num("s", nullable=True), x=num("m"), y=num("m"),
                           wheels_m=num("m"), moved_m=num("m"))),
    "crates": listof(record("one crate", id=whole("its tag id"), pose=POSE, level=whole("0 on the floor"),
                            carried=boolean(), resting_on=whole("the crate below", nullable=True))),
    "dockings": whole("times the fork docked a crate (sim)"),
    "stack": record("the tallest stack (sim)", crates=listof(whole(), "ids, bottom first"), height=whole("crates"),
                    base=listof(num(), "[x m, y m]", nullable=True),
                    distance_to_place_m=num("m from the `stack` place", nullable=True),
                    capacity=whole("the tallest stack the fork can build")),
    "tracked_crates": listof(record("one tracked crate", id=whole(), pose=POSE, std_m=num("m"),
                                    last_seen_s=num("s"), sightings=whole())),
    "keys": mapping(ANY, "the blackboard keys of record.keys, by key"),
    "link": record("the robot's link (mbot)", port=text(), port_found_by=text(), lidar_port=ANY, lidar=ANY,
                   lidar_info=text(nullable=True), camera=text(nullable=True), forklift=boolean(),
                   telemetry_hz=num("Hz", nullable=True), frames=whole(), bytes_in=whole(),
                   first_tick_discarded=ANY, nonfinite_dropped=whole(), received=mapping(whole()),
                   decoder=mapping(whole()), sent=mapping(whole()), write_errors=whole(), last_command=ANY,
                   battery_v=num("V", nullable=True), ticks=whole(), late_ticks=whole(),
                   failure=text(nullable=True), failed_at_s=num("s", nullable=True),
                   stop_sent_at_s=num("s", nullable=True), log=text(nullable=True), log_events=mapping(whole()),
                   ignored_options=listof(text())),
    "ate": record("trajectory error of the estimate against the truth (sim)", rms=num("m"), mean=num("m"),
                  median=num("m"), std=num("m"), min=num("m"), max=num("m"), heading_rms=num("rad"),
                  n=whole("poses compared")),
    "trajectory_csv": text("path"),
    "map": record("the map on the blackboard", file=text(), picture=text(), shape=listof(whole(), "[rows, columns]"),
                  resolution=num("m per cell"), origin=listof(num(), "[x m, y m]")),
    "map_accuracy": record("the map against the walls (sim)", precision=num("share 0..1"), recall=num("share 0..1"),
                           occupied_cells=whole(), surface_cells=whole(), tolerance_cells=whole()),
    "coverage": record("the reachable free space the map knows (sim)", nullable=True,
                       fraction=num("share 0..1"), reachable_cells=whole()),
    "failed_leaf": record("the leaf whose failure ended the run", path=text(), message=text(), t=num("s")),
    "picture": text("path"),
    "video": text("path"),
    "trajectory_picture": text("path"),
    "previous_run": text("where the folder's earlier run was moved"),
}

"""The shipped event-1 mission (missions/compete_speed_run.yaml) in the real sim, as the event runs
it (seed 3's randomized start), scored by the event's rules; every command sent to the robot,
read from the safety wrapper each tick, within the laps' configured limits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from botlab.behaviors.mission import load_mission
from botlab.behaviors.runner import RunObserver, run_mission
from botlab.behaviors.compete.rules import load_event
from botlab.behaviors.compete.scoring import score_run
from botlab.hal.backends.sim import episode_world

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "compete_speed_run.yaml"


class Commands(RunObserver):
    """The body command the safety wrapper last sent, and which lap was driving, every tick."""

    def start(self, run):
        self.run, self.rows = run, []

    def after_tick(self, line):
        lap = None
        for name in ("MappingLap", "TimedLap"):
            node = self.run.by_path[f"SpeedRun/Laps/{name}"]
            if node.status.name == "RUNNING":
                lap = name
        self.rows.append((line["t"], *self.run.robot.last_command, lap))


@pytest.fixture(scope="module")
def speed_run(tmp_path_factory):
    event = load_event("speed_run")
    world = episode_world("drive_maze", 3, event.randomize)
    mission = load_mission(MISSION)
    observer = Commands()
    summary = run_mission(mission, tmp_path_factory.mktemp("speed_run"), backend="sim",
                          robot_options={"world": world, "seed": 3}, timeout=event.time_limit_s, view=False,
                          observers=[observer])
    places = {name: p.as_tuple() for name, p in world.places.items()}
    scored = score_run(event, summary, places=places, checkpoints=len(world.checkpoints))
    return mission, summary, scored, observer.rows


def test_both_laps_pass_every_checkpoint_within_5_cm_and_beat_the_report(speed_run):
    _, summary, scored, _ = speed_run
    m = scored["metrics"]
    assert scored["success"], scored["failures"]
    assert summary["status"] == "SUCCESS" and m["collisions"] == 0 and m["checkpoints_missed"] == 0
    assert m["checkpoint_error_max_m"] <= 0.05
    assert m["timed_lap_s"] <= 20.0            # the report's robot: 28 s
    assert m["mapping_lap_s"] <= 38.0          # the report's robot: over 38 s
    laps = {e["node"].rsplit("/", 1)[-1] for e in summary["events"] if e["kind"] == "waypoint_reached"}
    assert laps == {"MappingLap", "TimedLap"}


def test_commands_stay_within_each_laps_configured_limits(speed_run):
    mission, _, _, rows = speed_run
    par = mission.parameters
    limits = {"MappingLap": (par["map_speed"], par["map_turn_rate"], par["map_accel"], par["map_turn_accel"]),
              "TimedLap": (par["speed"], par["turn_rate"], par["accel"], par["turn_accel"])}
    dt = 0.02
    for lap, (vmax, wmax, amax, awmax) in limits.items():
        idx = [i for i, r in enumerate(rows) if r[3] == lap]
        assert len(idx) > 500
        v = np.array([rows[i][1] for i in idx])
        w = np.array([rows[i][2] for i in idx])
        # the change from the command before (the lap starts at rest: the one before is zero)
        before = [rows[i - 1] for i in idx]
        dv = v - np.array([b[1] for b in before])
        dw = w - np.array([b[2] for b in before])
        assert np.abs(v).max() <= vmax + 1e-9 and np.abs(w).max() <= wmax + 1e-9
        assert np.abs(dv).max() <= amax * dt + 1e-9, lap
        assert np.abs(dw).max() <= awmax * dt + 1e-9, lap
        # it drove: near the speed limit on the straights, and it did not stop at the checkpoints
        assert v.max() >= 0.95 * min(vmax, 0.688)
    # between and after the laps nothing jumps either (a stop is sent at rest)
    v_all = np.array([r[1] for r in rows])
    assert np.abs(np.diff(v_all)).max() <= max(par["accel"], par["map_accel"]) * dt + 1e-9


def test_the_robot_turns_on_the_spot_only_where_the_route_reverses(speed_run):
    _, summary, _, rows = speed_run
    # On the spot: no forward speed, a turn rate. Outside the laps' starts, the cusp at cp4 and the
    # final turn to home's heading, the robot always moves forward while it turns.
    events = [e for e in summary["events"] if e["kind"] == "waypoint_reached"]
    t_cp4 = [e["t"] for e in events if e["index"] == 3]
    t_end = [e["t"] for e in events if e["index"] == 7]
    spots = [r[0] for r in rows if r[3] and abs(r[1]) < 1e-6 and abs(r[2]) > 0.3]
    for t in spots:
        assert any(abs(t - c) < 2.0 for c in t_cp4) or any(0 <= t - c < 3.0 for c in t_end) or t < 3.0, t
    # the other checkpoints are passed at speed
    speed_at = {round(r[0], 4): r[1] for r in rows}
    passed = [e for e in events if e["index"] not in (3, 7)]
    assert len(passed) == 12 and all(speed_at[round(e["t"], 4)] > 0.25 for e in passed)

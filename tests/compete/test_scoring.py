"""Events as data (behaviors/compete/events/*.yaml, compete.rules) and their scoring of run
summaries (compete.scoring). The arenas they draw are sim2d's: tests/sim2d/test_arena.py.

The summaries here are fake dicts with the fields botlab's runner writes, so every rule is
checked without running a robot.
"""

from __future__ import annotations

import pytest

from botlab.behaviors.compete.rules import EventError, Randomize, event_names, load_event
from botlab.behaviors.compete.scoring import rank_key, score_run


def test_the_three_course_events_are_shipped_and_load():
    assert event_names() == ["maze", "speed_run", "stack"]
    for name in event_names():
        event = load_event(name)
        assert event.kind == name and event.success and event.terms and event.arenas


def test_an_unknown_event_is_refused_with_a_suggestion():
    with pytest.raises(EventError, match=r"unknown event 'speedrun' \(did you mean 'speed_run'\?\); events: maze, speed_run, stack"):
        load_event("speedrun")


def test_an_event_file_with_mistakes_lists_every_problem(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("event: bad\nkind: maze\ntitel: x\nsuccess: ['coverag >= 0.9', 'nonsense']\n"
                    "score: {better: faster, terms: {time_s: one}}\nrandomize: {start_xy: 0.1}\n")
    with pytest.raises(EventError) as info:
        load_event(path)
    text = "\n".join(info.value.problems)
    assert "titel: unknown key (did you mean 'title'?)" in text
    assert "success[0]: unknown metric 'coverag' (did you mean 'coverage'?)" in text
    assert "success[1]: expected 'metric op value'" in text
    assert "score.better: must be lower or higher, got 'faster'" in text
    assert "score.terms.time_s: weight must be a number" in text
    assert "randomize.start_xy: unknown (did you mean 'start_xy_m'?)" in text


# --------------------------------------------------------------------- speed run

def _lap(node, t0, waypoints, reached, errors):
    """Events of one follow_path lap: path_started, then one waypoint_reached per reached index."""
    events = [{"t": t0, "node": f"SpeedRun/Laps/{node}", "kind": "path_started", "waypoints": waypoints,
               "true_pose": [0.0, 0.0, 0.0]}]
    for i, (t, err) in enumerate(zip(reached, errors)):
        goal = waypoints[i]
        events.append({"t": t, "node": f"SpeedRun/Laps/{node}", "kind": "waypoint_reached", "index": i,
                       "goal": goal, "estimate": [goal[0], goal[1], 0.0], "true_pose": [goal[0] + err, goal[1], 0.0],
                       "true_error_m": err})
    return events


def _speed_summary(timed_reached, collisions=0, status="SUCCESS"):
    wps = [[1.0, 0.0], [1.0, 1.0], [0.0, 0.0]]
    events = _lap("MappingLap", 1.0, wps, [10.0, 20.0, 30.0], [0.01, 0.01, 0.01])
    events += _lap("TimedLap", 30.0, wps, timed_reached, [0.02, 0.04, 0.03][:len(timed_reached)])
    return {"status": status, "reason": "", "sim_time_s": 60.0, "collisions": collisions, "distance_m": 8.0,
            "pose_error_m": 0.01, "events": events}


def test_speed_run_times_the_timed_lap_and_measures_each_checkpoint():
    event = load_event("speed_run")
    r = score_run(event, _speed_summary([35.0, 41.0, 48.5]))
    m = r["metrics"]
    assert r["success"] and r["failures"] == []
    assert (m["laps"], m["mapping_lap_s"], m["timed_lap_s"]) == (2, 29.0, 18.5)
    assert (m["checkpoints_total"], m["checkpoints_reached"], m["checkpoints_missed"]) == (3, 3, 0)
    assert m["checkpoint_errors_m"] == [0.02, 0.04, 0.03] and m["checkpoint_error_max_m"] == 0.04
    assert m["estimate_error_max_m"] == pytest.approx(0.04)
    assert r["score"] == 18.5                                   # timed lap only, no penalty


def test_speed_run_penalizes_missed_checkpoints_and_collisions():
    event = load_event("speed_run")
    r = score_run(event, _speed_summary([35.0, 41.0], collisions=2, status="TIMEOUT"))
    m = r["metrics"]
    assert m["checkpoints_missed"] == 1
    assert m["timed_lap_s"] == 30.0                             # unfinished: until the end of the run
    assert r["score"] == 30.0 + 10.0 * 1 + 5.0 * 2
    assert not r["success"]
    assert r["failures"] == ["status TIMEOUT, needs == SUCCESS", "checkpoints_missed 1, needs == 0",
                             "collisions 2, needs == 0"]
    assert r["failure"] == "status TIMEOUT"


def test_a_speed_run_that_never_started_its_lap_missed_every_checkpoint():
    event = load_event("speed_run")
    r = score_run(event, {"status": "FAILURE", "reason": "SpeedRun/Laps/wait: no clock", "sim_time_s": 2.0,
                          "collisions": 0, "events": []}, checkpoints=8)
    assert r["metrics"]["timed_lap_s"] == event.time_limit_s and r["metrics"]["checkpoints_missed"] == 8
    assert r["failure"] == "status FAILURE at SpeedRun/Laps/wait"


# --------------------------------------------------------------------- stacking

def _crate(i, x, y, level=0, on=None, carried=False):
    return {"id": i, "pose": [x, y, 0.0], "level": level, "resting_on": on, "carried": carried}


def test_stack_counts_the_tallest_stack_at_the_target():
    event = load_event("stack")
    summary = {"status": "SUCCESS", "sim_time_s": 100.0, "collisions": 0,
               "crates": [_crate(1, 1.0, 1.0), _crate(2, 1.0, 1.0, 1, 1), _crate(3, 1.0, 1.0, 2, 2),
                          _crate(4, 0.2, 0.2), _crate(5, 0.2, 0.2, 1, 4)],
               "stack": {"capacity": 3}}                 # the fork stacks 3 high at most
    r = score_run(event, summary, places={"stack": (1.02, 1.0, 0.0)})
    m = r["metrics"]
    assert (m["stack_height"], m["crates_stacked"], m["crates_total"]) == (3, 2, 5)
    assert m["stack_offset_m"] == pytest.approx(0.02)
    assert m["stack_capacity"] == 3 and m["stack_complete"] == 1          # as tall as the fork can build
    assert r["success"] and r["score"] == pytest.approx(10 * 3 - 0.05 * 100)
    taller = score_run(event, {**summary, "stack": {"capacity": 5}}, places={"stack": (1.02, 1.0, 0.0)})
    assert taller["metrics"]["stack_complete"] == 0 and not taller["success"]     # 2 crates left beside it


def test_one_crate_at_the_place_is_a_complete_stack_of_one():
    event = load_event("stack")
    r = score_run(event, {"status": "SUCCESS", "sim_time_s": 20.0, "collisions": 0, "crates": [_crate(1, 1.0, 1.0)]},
                  places={"stack": (1.0, 1.0)})
    assert r["metrics"]["stack_height"] == 1 and r["metrics"]["stack_complete"] == 1 and r["success"]


def test_a_stack_away_from_the_target_or_a_crate_on_the_fork_does_not_count():
    event = load_event("stack")
    summary = {"status": "SUCCESS", "sim_time_s": 50.0, "collisions": 0,
               "crates": [_crate(1, 0.0, 0.0), _crate(2, 0.0, 0.0, 1, 1),            # a stack of 2, far away
                          _crate(3, 1.0, 1.0), _crate(4, 1.0, 1.0, 0, None, carried=True)]}
    r = score_run(event, summary, places={"stack": (1.0, 1.0)})
    assert r["metrics"]["stack_height"] == 1 and r["metrics"]["crates_carried"] == 1
    assert r["failures"] == ["stack_complete 0, needs == 1"]
    assert r["failure"].startswith("stack_complete")


def test_stack_reads_summaries_without_resting_on():
    event = load_event("stack")
    crates = [{"id": 1, "pose": [1.0, 1.0, 0.0], "level": 0, "carried": False},
              {"id": 2, "pose": [1.0, 1.0, 0.0], "level": 1, "carried": False}]
    r = score_run(event, {"status": "SUCCESS", "sim_time_s": 10.0, "collisions": 0, "crates": crates},
                  places={"stack": (1.0, 1.0)})
    assert r["metrics"]["stack_height"] == 2


# --------------------------------------------------------------------- maze

def test_maze_scores_time_coverage_and_return_home():
    event = load_event("maze")
    summary = {"status": "SUCCESS", "sim_time_s": 40.0, "collisions": 0, "coverage": {"fraction": 0.95},
               "home_error_m": 0.02, "ate": {"rms": 0.01}, "pose_error_m": 0.005}
    r = score_run(event, summary)
    assert r["success"]
    assert r["score"] == pytest.approx(40.0 + 300 * 0.05 + 100 * 0.02)
    low = score_run(event, {**summary, "coverage": {"fraction": 0.5}})
    assert low["failures"] == ["coverage 0.5, needs >= 0.9"] and low["score"] > r["score"]
    assert rank_key(event, r) < rank_key(event, low)
    assert score_run(event, {**summary, "coverage": None})["metrics"]["coverage"] == 0.0


def test_a_run_that_did_not_start_is_a_failure_without_score():
    r = score_run(load_event("maze"), None)
    assert (r["success"], r["score"], r["failure"]) == (False, None, "did not run")


# --------------------------------------------------------------------- randomization

def test_bad_randomization_keys_and_values_are_refused():
    with pytest.raises(EventError, match="randomize.start_xy: unknown"):
        Randomize().replace(start_xy=0.1)
    with pytest.raises(EventError, match="must be a number >= 0"):
        Randomize().replace(start_xy_m=-1)
    with pytest.raises(EventError, match="fixed or random"):
        Randomize().replace(maze_start="sometimes")

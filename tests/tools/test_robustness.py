"""tools/robustness.py's report: the figures the must-shows read (rates, worst checkpoint error,
collisions) and a document whose other sections survive a new report."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _tool():
    spec = importlib.util.spec_from_file_location("robustness_tool", ROOT / "tools" / "robustness.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _batch(folder: Path, rows: list[dict]) -> None:
    folder.mkdir(parents=True)
    (folder / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_a_cell_reports_its_rate_worst_checkpoint_and_collisions(tmp_path):
    tool = _tool()
    rows = [{"id": f"e{i}", "seed": 101 + i, "success": i != 2, "status": "SUCCESS" if i != 2 else "FAILURE",
             "failure": None if i != 2 else "checkpoint_error",
             "metrics": {"time_s": 18.0 + i, "checkpoint_error_max_m": 0.02 + 0.01 * i, "collisions": i // 2}}
            for i in range(3)]
    _batch(tmp_path / "after" / "speed_run" / "nominal", rows)
    s = tool.cell_stats(tmp_path / "after" / "speed_run" / "nominal")
    assert (s["successes"], s["n"]) == (2, 3)
    assert s["figures"] == {"time_median_s": 19.0, "time_max_s": 20.0, "checkpoint_error_max_m": 0.04,
                            "collisions": 1}
    assert tool._figures(s) == "time 19 s (max 20), worst checkpoint 4.0 cm, 1 collisions"
    assert s["groups"][0]["seeds"] == [103]


def test_a_new_report_replaces_only_its_own_section(tmp_path):
    tool = _tool()
    doc = tmp_path / "robustness.md"
    doc.write_text("# Fuzz\n\nfigures of the fuzz run\n")
    tool.write_section(doc, "# Matrix\n\nfirst")
    tool.write_section(doc, "# Matrix\n\nsecond")
    text = doc.read_text()
    assert "second" in text and "first" not in text
    assert text.count(tool.BEGIN) == 1 and "figures of the fuzz run" in text
    assert text.index(tool.END) < text.index("# Fuzz")


def test_a_collision_failure_is_explained_by_its_first_collision_not_the_last_leaf_message(tmp_path):
    tool = _tool()
    episode = tmp_path / "e1"
    episode.mkdir()
    (episode / "summary.json").write_text(json.dumps({"status": "SUCCESS", "collision_events": [
        {"t": 112.6, "x": 1.19, "y": 3.14, "hit": "wall", "leaf": "Maze/Explore/GoToFrontier/follow_plan"}]}))
    assert tool.cause_of(episode, "collisions out of bounds (== 0)") == \
        "follow_plan: hit a wall at t=112.6 s (1.19, 3.14)"
    assert tool.cause_of(episode, "coverage out of bounds (>= 0.9)") is None     # no trace: no leaf's word


def test_a_failure_names_an_estimate_that_was_off_at_the_end(tmp_path):
    # a timeout's last leaf message ("no crate seen") may only be what a drifted estimate led to
    tool = _tool()
    cell = tmp_path / "after" / "stack" / "obstacles"
    rows = [{"id": f"e{i}", "seed": 101 + i, "success": False, "status": "TIMEOUT", "failure": None,
             "reason": "still running", "metrics": {}} for i in range(3)]
    _batch(cell, rows)
    for i, (pos, head) in enumerate([(0.43, 0.29), (0.04, 0.52), (0.02, 0.01)]):
        ep = cell / "episodes" / f"e{i}"
        ep.mkdir(parents=True)
        (ep / "summary.json").write_text(json.dumps({"pose_error_m": pos, "heading_error_rad": head}))
    group = tool.cell_stats(cell)["groups"][0]
    assert sorted(group["estimate_off"]) == [(0.04, 0.52), (0.43, 0.29)]

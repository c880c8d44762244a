"""tools/same_episodes.py: two batches are the same when every results row and summary.json
agree, wall time, worker and paths aside; any other difference is named and exits 1."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _tool():
    spec = importlib.util.spec_from_file_location("same_episodes_tool", ROOT / "tools" / "same_episodes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _batch(root: Path, ticks: int, wall: float, worker: str) -> Path:
    ep = root / "maze" / "episodes" / "abc"
    ep.mkdir(parents=True)
    (ep / "summary.json").write_text(json.dumps({
        "status": "SUCCESS", "ticks": ticks, "wall_time_s": wall, "trace": str(ep / "trace.jsonl"),
        "events": [{"t": 1.5, "kind": "waypoint_reached", "pose": [0.1, 0.2]}]}))
    row = {"event": "maze", "seed": 101, "point_label": "default", "ticks": ticks, "wall_time_s": wall,
           "worker": worker, "files": {"summary.json": "episodes/abc/summary.json"}}
    (root / "maze" / "results.jsonl").write_text(json.dumps(row) + "\n")
    return root


def test_two_runs_differing_only_in_time_worker_and_paths_are_identical(tmp_path, capsys):
    tool = _tool()
    a = _batch(tmp_path / "a", 100, 1.0, "vm:1")
    b = _batch(tmp_path / "b", 100, 7.5, "vm:2")
    assert tool.compare(a, b) == 0
    assert "1 episodes compared" in capsys.readouterr().out


def test_a_different_tick_count_is_named_and_fails(tmp_path, capsys):
    tool = _tool()
    a = _batch(tmp_path / "a", 100, 1.0, "vm:1")
    b = _batch(tmp_path / "b", 101, 1.0, "vm:1")
    assert tool.compare(a, b) == 1
    out = capsys.readouterr().out
    assert "maze seed 101: results/ticks: 100 != 101" in out
    assert "maze seed 101: summary/ticks: 100 != 101" in out


def test_differences_go_into_lists_and_types():
    tool = _tool()
    assert tool.differences({"p": [1.0, 2.0]}, {"p": [1.0, 2.5]}) == ["/p[1]: 2.0 != 2.5"]
    assert tool.differences({"n": 1}, {"n": 1.0}) == ["/n: 1 != 1.0"]
    assert tool.differences({"p": [1]}, {"p": [1, 2]}) == ["/p: 1 items != 2 items"]

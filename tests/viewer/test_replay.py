"""A recorded run for the timeline: the trace's view records, any tick's state, node changes,
and runs recorded before the viewer existed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from botlab.behaviors.runner import read_trace
from botlab.behaviors.viewer import RunReplay, ViewerError
from botlab.behaviors.viewer.record import DETAIL_EVERY, POSE_EVERY


def test_every_run_records_what_the_replay_needs_and_read_trace_still_works(recorded_run):
    lines = [json.loads(t) for t in (recorded_run / "trace.jsonl").read_text().splitlines()]
    views = {line["tick"]: line["view"] for line in lines if "view" in line}
    assert all(tick % POSE_EVERY == 1 for tick, v in views.items() if set(v) - {"fb"})
    assert all("true" in views[t] and "vel" in views[t] for t in range(1, len(lines), POSE_EVERY))
    assert all("scan" in views[t] and "particles" in views[t] for t in range(DETAIL_EVERY + 1, len(lines), DETAIL_EVERY))
    maps = [v["map"] for v in views.values() if "map" in v]
    assert maps and all((recorded_run / m["file"]).is_file() for m in maps)
    world = json.loads((recorded_run / "view" / "world.json").read_text())
    assert world["world"]["edges"] and world["tree"][0]["path"] == "MazeExplore"
    rebuilt = read_trace(recorded_run / "trace.jsonl")       # the runner's reader: unchanged by "view"
    assert len(rebuilt) == len(lines) and all(len(t["status"]) == len(world["tree"]) for t in rebuilt)


def test_a_ticks_state_matches_the_trace(recorded_run):
    replay = RunReplay(recorded_run)
    rebuilt = read_trace(recorded_run / "trace.jsonl")
    info = replay.info()
    assert (info["first_tick"], info["last_tick"]) == (1, len(rebuilt))
    for tick in (1, 49, 50, 51, 151, 152, 333, len(rebuilt)):
        f = replay.frame(tick)
        assert f["tick"] == tick and f["t"] == rebuilt[tick - 1]["t"]
        assert {p: s for p, (s, _) in f["nodes"].items()} == rebuilt[tick - 1]["status"]
        assert f["est"] is not None and f["true"] is not None
    assert replay.frame(10 ** 9)["tick"] == len(rebuilt) and replay.frame(-5)["tick"] == 1      # clamped
    late = replay.frame(len(rebuilt) - 1)
    assert late["map"]["url"].startswith("/api/map?file=view/map_") and late["path"] and late["scan"]["pts"]
    assert replay.map_png(late["map"]["file"]).startswith(b"\x89PNG")
    assert replay.map_png("../summary.json") is None and replay.map_png("view/world.json") is None


def test_a_nodes_status_changes_are_listed_with_their_reasons(recorded_run):
    replay = RunReplay(recorded_run)
    path = "MazeExplore/Mission/Explore/repeat/ExploreStep/TryFrontier/GoToFrontier/follow_plan"
    changes = replay.node_changes(path)
    assert [c["to"] for c in changes[:3]] == ["R", "F", "R"]
    assert all(a["to"] == b["from"] for a, b in zip(changes, changes[1:]))
    failed = changes[1]
    assert "failed" in failed["why"] and replay.frame(failed["tick"])["nodes"][path] == ["F", failed["why"]]
    assert replay.frame(failed["tick"] - 1)["nodes"][path][0] == "R"
    assert replay.node_changes("no/such/node") == []


def test_a_damaged_map_picture_is_no_picture_not_a_crash(recorded_run, tmp_path):
    damaged = tmp_path / "damaged"
    shutil.copytree(recorded_run, damaged)
    maps = sorted((damaged / "view").glob("map_*.png"))
    maps[0].write_bytes(maps[0].read_bytes()[:20])          # cut short
    maps[1].write_bytes(b"")
    replay = RunReplay(damaged)
    assert replay.map_png(f"view/{maps[0].name}") is None and replay.map_png(f"view/{maps[1].name}") is None
    assert replay.map_png(f"view/{maps[2].name}").startswith(b"\x89PNG")


def test_a_run_recorded_before_the_viewer_still_replays(recorded_run, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(recorded_run, old)
    shutil.rmtree(old / "view")
    lines = [json.loads(t) for t in (old / "trace.jsonl").read_text().splitlines()]
    (old / "trace.jsonl").write_text("".join(json.dumps({k: v for k, v in line.items() if k != "view"}) + "\n"
                                             for line in lines))
    replay = RunReplay(old)
    info = replay.info()
    assert not info["recorded_view"] and info["tree"][-1]["path"] == "MazeExplore/Mission/stop"
    assert [n["path"] for n in info["tree"]] == [n["path"] for n in RunReplay(recorded_run).info()["tree"]]
    f = replay.frame(200)
    assert f["est"] and f["true"] and f["map"]["final"] and replay.map_png("map.map").startswith(b"\x89PNG")


def test_the_scan_is_recorded_as_world_points_and_older_robot_frame_records_still_replay(recorded_run, tmp_path):
    replay = RunReplay(recorded_run)
    tick = 3 * DETAIL_EVERY + 1
    f = replay.frame(tick + 5)                                  # the scan recorded at `tick`, as drawn
    assert f["scan_pose"] is None and len(f["scan"]["pts"]) > 30 and 0 < f["scan"]["t"] <= f["t"]
    # A run recorded before the world points kept rays in the robot frame: the page draws them
    # from the estimate traced at the tick they were recorded.
    old = tmp_path / "polar"
    shutil.copytree(recorded_run, old)
    lines = [json.loads(t) for t in (old / "trace.jsonl").read_text().splitlines()]
    for line in lines:
        if "scan" in line.get("view", {}):
            line["view"]["scan"] = {"th": [0.0, 1.57], "r": [1.0, 2.0]}
    (old / "trace.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    g = RunReplay(old).frame(tick + 5)
    assert g["scan"] == {"th": [0.0, 1.57], "r": [1.0, 2.0]}
    assert g["scan_pose"] == replay.bb[replay.pose_key].at(tick)


@pytest.mark.parametrize("make, message", [
    (lambda d: d / "missing", "no such folder"),
    (lambda d: d, "not a run folder (no trace.jsonl"),
    (lambda d: ((d / "trace.jsonl").write_text(""), d)[1], "empty trace"),
    (lambda d: ((d / "trace.jsonl").write_text('{"tick": 1, "t": 0.02, "status": {}}\nnot json\n'), d)[1],
     "trace.jsonl:2: not a trace line"),
])
def test_a_folder_that_is_not_a_run_is_named_with_what_is_wrong(tmp_path, make, message):
    with pytest.raises(ViewerError, match=message.replace("(", r"\(")):
        RunReplay(make(tmp_path))


def test_a_compete_episode_opens_in_the_viewer(tmp_path, monkeypatch, capsys):
    # One episode of the speed-run event on its test double (seconds of robot time), its trace
    # kept as compete keeps a failure's: episodes/ID/trace.jsonl.gz and view/.
    from botlab.behaviors.cli import main
    from botlab.behaviors.compete.table import read_results
    root = Path(__file__).resolve().parents[2]
    monkeypatch.chdir(root)
    out = tmp_path / "compete"
    assert main(["compete", "speed_run", "--mission", "tests/compete/laps.yaml", "--worlds", "maze:rows=1,cols=2",
                 "--seeds", "1", "--workers", "1", "--traces", "all", "--out", str(out), "--json"]) == 0, \
        capsys.readouterr().err
    (result,) = read_results(out)
    episode = out / result["files"]["trace.jsonl.gz"].rsplit("/", 1)[0]
    assert (episode / "trace.jsonl.gz").is_file() and not (episode / "trace.jsonl").exists()
    replay = RunReplay(episode)
    info = replay.info()
    assert info["mission"] == "two_laps" and info["status"] == result["status"]
    assert info["world"]["edges"] and info["tree"][0]["path"] == "Run" and info["last_tick"] == result["ticks"]
    last = replay.frame(info["last_tick"])
    assert last["est"] is not None and last["true"] is not None and last["scan"]["pts"]
    # ... served as `botlab view` serves it: the page's info, a frame and its map.
    import urllib.request
    from botlab.behaviors.viewer.server import ViewerServer
    with ViewerServer(port=0).start(replay) as server:
        with urllib.request.urlopen(server.url + "api/info", timeout=5) as r:
            assert json.loads(r.read())["mode"] == "replay"
        with urllib.request.urlopen(server.url + f"api/frame?tick={info['last_tick']}", timeout=5) as r:
            served = json.loads(r.read())
        assert served["tick"] == info["last_tick"] and served["scan"]["pts"]
    # A successful episode that kept no trace: said so, one line, exit 2.
    (episode / "trace.jsonl.gz").unlink()
    assert main(["view", str(episode), "--port", "0"]) == 2
    assert "this compete episode's trace was not kept" in capsys.readouterr().err

"""The results table: whole lines only, a torn last line dropped, one writer, one batch per folder;
and the statistics and parsing the batch and the report rest on."""

from __future__ import annotations

import json

import pytest

from botlab.behaviors.compete.batch import parse_seeds, parse_sweep
from botlab.behaviors.compete.progress import Progress, format_duration
from botlab.behaviors.compete.table import ResultsTable, TableError, read_results
from botlab.behaviors.compete.report import wilson


def _result(i):
    return {"id": f"ep{i}", "status": "SUCCESS", "success": True, "files": {"summary.json": b"{}"}}


def test_each_result_is_one_whole_line_with_its_files(tmp_path):
    with ResultsTable(tmp_path) as table:
        assert table.load() == {}
        table.append(_result(1))
        table.append(_result(2))
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    assert [json.loads(x)["id"] for x in lines] == ["ep1", "ep2"]
    assert json.loads(lines[0])["files"] == {"summary.json": "episodes/ep1/summary.json"}
    assert (tmp_path / "episodes" / "ep1" / "summary.json").read_bytes() == b"{}"


def test_a_torn_last_line_is_dropped_and_cut_so_the_next_append_is_clean(tmp_path):
    with ResultsTable(tmp_path) as table:
        table.append(_result(1))
    with open(tmp_path / "results.jsonl", "ab") as f:
        f.write(b'{"id": "ep2", "status": "SUCC')            # a SIGKILL in the middle of a write
    assert [r["id"] for r in read_results(tmp_path)] == ["ep1"]
    with ResultsTable(tmp_path) as table:
        assert list(table.load()) == ["ep1"] and table.dropped_torn == 1
        table.append(_result(2))
    assert [r["id"] for r in read_results(tmp_path)] == ["ep1", "ep2"]
    assert (tmp_path / "results.jsonl").read_text().count("\n") == 2


def test_a_garbled_line_in_the_middle_is_moved_aside_with_its_number_and_its_episode_runs_again(tmp_path):
    with ResultsTable(tmp_path) as table:
        for i in (1, 2, 3):
            table.append(_result(i))
    lines = (tmp_path / "results.jsonl").read_bytes().split(b"\n")
    lines[1] = lines[1][:20] + b"\x00garbage" + lines[1][30:]            # one damaged line, ep2's
    (tmp_path / "results.jsonl").write_bytes(b"\n".join(lines))
    with ResultsTable(tmp_path) as table:
        assert list(table.load()) == ["ep1", "ep3"] and table.skipped_bad == 1
        table.append(_result(2))                                         # ran again
    assert [r["id"] for r in read_results(tmp_path)] == ["ep1", "ep3", "ep2"]
    assert (tmp_path / "results.garbled").read_bytes().startswith(b"2: ")
    for line in (tmp_path / "results.jsonl").read_text().splitlines():
        json.loads(line)                                                 # whole results only


def test_an_id_written_twice_counts_once(tmp_path):
    with ResultsTable(tmp_path) as table:
        table.append(_result(1))
        table.append({**_result(1), "status": "FAILURE"})
        assert list(table.load()) == ["ep1"] and table.load()["ep1"]["status"] == "SUCCESS"


def test_one_batch_writes_a_folder_at_a_time(tmp_path):
    with ResultsTable(tmp_path):
        with pytest.raises(TableError, match="another botlab compete is writing this folder"):
            with ResultsTable(tmp_path):
                pass


def test_a_folder_resumes_only_its_own_batch(tmp_path):
    identity = {"event": "maze", "event_sha256": "e", "mission_sha256": "a", "overrides": {}}
    with ResultsTable(tmp_path) as table:
        assert table.check_batch(identity) is None
        table.write_batch(identity)
        assert table.check_batch(identity) == identity
        with pytest.raises(TableError, match="mission_sha256: this folder has 'a', this command 'b'"):
            table.check_batch({**identity, "mission_sha256": "b"})


def test_seed_ranges():
    assert parse_seeds("1-5") == [1, 2, 3, 4, 5]
    assert parse_seeds("7") == [7]
    assert parse_seeds("1,3,10-12,3") == [1, 3, 10, 11, 12]
    for bad, message in (("5-1", "the range 5-1 is empty (it starts after it ends); did you mean 1-5?"),
                         ("a-3", "'a-3' is not a seed"), ("", "empty"), ("-3", "not a seed")):
        with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)").replace("?", r"\?")):
            parse_seeds(bad)


def test_sweeps():
    assert parse_sweep(["speed=0.3,0.5", "robot.robot.slip=0,0.05"]) == [("speed", [0.3, 0.5]),
                                                                        ("robot.robot.slip", [0, 0.05])]
    for bad in ("speed", "speed=", "speed=0.3,,0.5", "=1,2", "speed=1,1"):
        with pytest.raises(ValueError, match="--sweep"):
            parse_sweep([bad])


def test_wilson_interval_matches_the_textbook_values():
    lo, hi = wilson(5, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.2366, 0.7634)
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and round(hi, 4) == 0.2775
    lo, hi = wilson(10, 10)
    assert round(lo, 4) == 0.7225 and hi == 1.0
    assert wilson(0, 0) == (0.0, 1.0)


class _Tty:
    def __init__(self):
        self.text = ""

    def isatty(self):
        return True

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_progress_shows_done_running_failed_and_eta_on_a_terminal_only():
    tty = _Tty()
    p = Progress("maze", total=10, skipped=2, stream=tty)
    p.started()
    p.started()
    p.finished({"status": "SUCCESS", "success": False})
    p.draw(force=True)
    assert "3/10" in tty.text and "done 1 (1 failed, 0 errors)" in tty.text and "running 1" in tty.text
    assert "skipped 2" in tty.text and "ETA" in tty.text
    quiet = _Tty()
    quiet.isatty = lambda: False
    q = Progress("maze", total=10, skipped=0, stream=quiet)
    q.draw(force=True)
    q.close()
    assert quiet.text == ""
    assert format_duration(75) == "1m15s" and format_duration(3700) == "1h01m" and format_duration(None) == "--"

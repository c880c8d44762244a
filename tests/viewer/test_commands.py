"""The viewer's commands: bad input is one line and exit 2; the bench prints both speeds."""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import pytest

from botlab.behaviors.cli import main

from .conftest import MAZE, ROOT


def botlab(capsys, *args):
    """`botlab ARGS` in this process: (exit status, stdout, stderr)."""
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def busy_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    yield s.getsockname()[1]
    s.close()


def test_view_of_a_folder_that_is_not_a_run_is_one_line_exit_2(tmp_path, capsys):
    # As a user runs it (a process of its own; `python -m` runs the CLI as __main__) ...
    result = subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", "view", str(tmp_path), "--port", "0"],
                            capture_output=True, text=True, cwd=ROOT, timeout=60, stdin=subprocess.DEVNULL)
    assert result.returncode == 2
    assert result.stderr == f"botlab view: {tmp_path}: not a run folder (no trace.jsonl; `botlab run` writes one)\n"
    # ... and in this one.
    assert botlab(capsys, "view", str(tmp_path / "nope")) == (2, "", f"botlab view: {tmp_path / 'nope'}: no such folder\n")


def test_a_port_in_use_is_one_line_exit_2_and_nothing_runs(tmp_path, busy_port, recorded_run, capsys):
    out = tmp_path / "run"
    code, _, err = botlab(capsys, "run", str(MAZE), "--view", "--view-port", str(busy_port), "--out", str(out))
    assert code == 2
    assert err == (f"botlab run: port {busy_port} on 127.0.0.1 is in use (another viewer?); "
                   "pick another port, or 0 for any free one\n")
    assert not out.exists()
    code, _, err = botlab(capsys, "view", str(recorded_run), "--port", str(busy_port))
    assert code == 2 and len(err.splitlines()) == 1 and "is in use" in err


def test_a_bad_port_or_host_is_one_line_exit_2(recorded_run, capsys):
    assert botlab(capsys, "view", str(recorded_run), "--port", "70000") == (
        2, "", "botlab view: --port: a port is 0..65535 (0: any free port), got 70000 (see botlab view --help)\n")
    code, _, err = botlab(capsys, "view", str(recorded_run), "--port", "0", "--host", "no.such.host.invalid")
    assert code == 2 and len(err.splitlines()) == 1
    assert err.startswith("botlab view: cannot serve on no.such.host.invalid:0")


def test_bench_viewer_prints_both_speeds_and_their_ratio_and_gates_on_its_overhead(tmp_path, capsys):
    # An overhead (1 - ratio) below 1 is met by any run (speeds are positive): exit 0 whatever
    # this machine's speed; the figures are the bench's.
    code, out, _ = botlab(capsys, "bench", "viewer", "--duration", "1", "--target", "overhead=1", "--json")
    assert code == 0
    r = json.loads(out)
    assert r["without_view"]["sim_speed"] > 0 and r["with_view"]["sim_speed"] > 0
    assert r["ratio"] == pytest.approx(r["with_view"]["sim_speed"] / r["without_view"]["sim_speed"], abs=0.01)
    assert r["with_view"]["frames_received"] > 0 and r["targets"] == {"overhead": 1.0} and r["missed"] == []
    # ... and one no run can meet: exit 1, naming it
    code, out, err = botlab(capsys, "bench", "viewer", "--duration", "1", "--target", "overhead=-1", "--json")
    assert code == 1 and json.loads(out)["missed"][0].startswith("overhead: ")
    assert "targets missed:\n  - overhead: " in err
    code, _, err = botlab(capsys, "bench", "viewer", "--mission", str(tmp_path / "none.yaml"))
    assert code == 2 and "no such mission file" in err

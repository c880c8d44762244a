"""`botlab compete` and `botlab report` end to end, on a mission of seconds (tests/compete/laps.yaml).

One reference batch (20 episodes: 5 seeds x a sweep of two parameters, local pool of 2) is run
once; the other scenarios are compared with it episode by episode:

* SIGKILL the parent half way, re-run the same command: every episode exactly once, and every
  outcome identical to the reference (a torn last line is dropped on the way);
* the same 20 episodes on a local Ray cluster give identical outcomes;
* the report ranks the four sweep points and its plots are real PNG files (matplotlib);
* bad input exits 2 before any episode starts.
"""

from __future__ import annotations

import importlib.util
import json
import os
import pty
import select
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest

from botlab.behaviors.cli import main
from botlab.behaviors.compete.batch import outcome, plan_batch, run_batch
from botlab.behaviors.compete.engines import WORKER_DIED
from botlab.behaviors.compete.table import read_results

ROOT = Path(__file__).resolve().parents[2]
LAPS = "tests/compete/laps.yaml"
BATCH = ["speed_run", "--mission", LAPS, "--worlds", "maze:rows=1,cols=2",
         "--sweep", "speed=0.4,0.6", "--sweep", "tolerance=0.01,0.08"]
#: Ray's local-cluster mode: every Ray service on 127.0.0.1 (see ray_head.py). Ray starts its
#: workers at niceness 15, so on a machine busy with anything else they crawl (20 episodes: 14 s
#: idle, 250 s beside two CPU-bound processes); at 0 they get their share like the pool's workers.
RAY_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_worker_niceness": "0"}


@pytest.fixture(autouse=True)
def at_root(monkeypatch):
    monkeypatch.chdir(ROOT)               # the batches name files of the repository


def botlab(*args, env=None, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, timeout=300, **kwargs)


def by_id(folder) -> dict:
    rows = read_results(folder)
    assert len({r["id"] for r in rows}) == len(rows)
    return {r["id"]: outcome(r) for r in rows}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    done = botlab("compete", *BATCH, "--seeds", "1-5", "--workers", "2", "--out", str(out), "--json")
    assert done.returncode == 0, done.stderr
    return out, done


def test_a_batch_prints_one_json_object_and_is_quiet_off_a_terminal(reference):
    out, done = reference
    payload = json.loads(done.stdout)                     # exactly one object on stdout
    assert done.stderr == ""                              # no progress line when stderr is not a terminal
    assert (payload["planned"], payload["finished"], payload["ran"], payload["errors"]) == (20, 20, 20, 0)
    assert payload["engine"] == {"engine": "local", "workers": 2}
    lines = (out / "results.jsonl").read_text().splitlines()
    assert len(lines) == 20 and len({json.loads(x)["id"] for x in lines}) == 20
    first = json.loads(lines[0])
    assert first["files"]["topdown.png"].startswith("episodes/") and (out / first["files"]["topdown.png"]).exists()
    assert first["replay"].startswith(f"botlab compete speed_run --mission {LAPS} --worlds maze:rows=1,cols=2 --seeds ")
    successes = [r["success"] for r in read_results(out)]
    assert any(successes) and not all(successes)          # tolerance 0.08 misses the 5 cm bound


def test_a_re_run_skips_every_finished_episode(reference):
    out, _ = reference
    before = (out / "results.jsonl").read_bytes()
    done = botlab("compete", *BATCH, "--seeds", "1-5", "--workers", "2", "--out", str(out), "--json")
    assert done.returncode == 0, done.stderr
    payload = json.loads(done.stdout)
    assert (payload["ran"], payload["skipped"], payload["finished"]) == (0, 20, 20)
    assert (out / "results.jsonl").read_bytes() == before


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(c) for c in text.split()]


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_a_batch_killed_half_way_resumes_to_the_same_results(reference, tmp_path):
    ref, _ = reference
    out = tmp_path / "killed"
    args = [sys.executable, "-m", "botlab.behaviors.cli", "compete", *BATCH, "--seeds", "1-2", "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 180
    table = out / "results.jsonl"
    while time.monotonic() < deadline and proc.poll() is None:
        if table.exists() and table.read_bytes().count(b"\n") >= 3:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the batch finished before it could be killed"
    # Frozen at once (SIGSTOP: it writes nothing more, however slow this test's next steps on a
    # loaded machine), then killed: the table holds what it held when the test looked.
    os.kill(proc.pid, signal.SIGSTOP)
    workers = _children(proc.pid)
    kept = table.read_bytes().count(b"\n")
    os.kill(proc.pid, signal.SIGKILL)                     # the parent only
    proc.wait()
    assert table.read_bytes().count(b"\n") == kept
    assert 3 <= kept < 8                                  # some episodes of the 8 (2 seeds x 4 points), not all
    deadline = time.monotonic() + 20                      # its workers die with it (PR_SET_PDEATHSIG)
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers)
    with open(table, "ab") as f:                          # as if the kill had torn the last write
        f.write(b'{"id":"0123456789ab","event":"speed_r')
    # Resume on a terminal: the progress line shows the skipped episodes and the ETA.
    master, slave = pty.openpty()
    resumed = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=slave, text=True)
    os.close(slave)
    shown = b""
    while True:
        ready, _, _ = select.select([master], [], [], 0.2)
        if ready:
            try:
                chunk = os.read(master, 4096)
            except OSError:
                chunk = b""
            if not chunk:
                break
            shown += chunk
        elif resumed.poll() is not None:
            break
    stdout = resumed.communicate(timeout=300)[0]
    os.close(master)
    assert resumed.returncode == 0, shown.decode(errors="replace")
    assert f"skipped {kept}" in shown.decode() and "ETA" in shown.decode()
    assert "dropped a torn last line" in stdout
    rows = read_results(out)
    assert len(rows) == 8 and table.read_bytes().count(b"\n") == 8        # every episode exactly once
    resumed_outcomes, reference_outcomes = by_id(out), by_id(ref)
    assert set(resumed_outcomes) <= set(reference_outcomes)
    assert {k: reference_outcomes[k] for k in resumed_outcomes} == resumed_outcomes


def test_no_ray_cluster_is_said_in_botlabs_terms_not_rays_address_flag(monkeypatch):
    # What Ray 2.x raises for address="auto" with no cluster running: its advice is a flag of
    # `ray start`, which botlab compete does not have.
    from botlab.behaviors.compete.engines import EngineError, RayEngine

    def no_cluster(**kwargs):
        raise ConnectionError("Could not find any running Ray instance. Please specify the one to connect to by "
                              "setting `--address` flag or `RAY_ADDRESS` environment variable.")

    monkeypatch.setitem(sys.modules, "ray", types.SimpleNamespace(is_initialized=lambda: False, init=no_cluster))
    with pytest.raises(EngineError) as e:
        RayEngine("auto").start()
    message = str(e.value)
    assert message.startswith("--cluster auto: no running Ray cluster found") and "--address" not in message
    assert "--cluster HOST:PORT" in message and "--cluster local" in message and "RAY_ADDRESS" in message


@pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                    reason="Ray is not installed (pip install 'botlab-robotics[cluster]'): the Ray engine is not tested")
def test_ray_and_the_process_pool_give_identical_episodes(reference, tmp_path):
    ref, _ = reference
    head = subprocess.Popen([sys.executable, str(ROOT / "tests" / "compete" / "ray_head.py"), "2"], cwd=ROOT,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            env={**os.environ, **RAY_ENV})
    try:
        address = head.stdout.readline().strip()
        assert address.startswith("127.0.0.1:"), address
        done = botlab("compete", *BATCH, "--seeds", "1-5", "--cluster", address, "--out", str(tmp_path / "ray"),
                      "--json", env=RAY_ENV)
        assert done.returncode == 0, done.stderr
        payload = json.loads(done.stdout)
        assert payload["engine"]["engine"] == "ray" and payload["finished"] == 20
    finally:
        head.stdin.close()                                # the head shuts its cluster down
        head.wait(timeout=60)
    assert by_id(tmp_path / "ray") == by_id(ref)


def test_the_report_ranks_the_sweep_points_with_plots(reference, tmp_path):
    ref, _ = reference
    done = botlab("report", str(ref), "--out", str(tmp_path / "mpl"), "--json")
    assert done.returncode == 0, done.stderr
    written = json.loads(done.stdout)
    board = written["events"][0]["leaderboard"]
    assert [row["rank"] for row in board] == [1, 2, 3, 4]
    rates = [row["success_rate"] for row in board]
    assert rates == sorted(rates, reverse=True)
    assert {row["point_label"] for row in board} == {f"speed={s} tolerance={t}" for s in (0.4, 0.6) for t in (0.01, 0.08)}
    for tied in zip(board, board[1:]):                    # equal success: the lower (better) mean score first
        if tied[0]["success_rate"] == tied[1]["success_rate"]:
            assert tied[0]["score_mean"] <= tied[1]["score_mean"]
    page = Path(written["html"]).read_text()
    assert "Leaderboard" in page and "Sweep grid: speed × tolerance" in page and "Wilson" in page
    assert "checkpoint_error_max_m out of bounds" in page and "replay: <code>botlab compete speed_run" in page
    assert len(written["plots"]) == 3                    # matplotlib, always: no hand-drawn fallback
    for plot in written["plots"]:
        assert Path(plot).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert os.path.relpath(plot, tmp_path / "mpl") in page
    assert "<svg" not in page
    md = Path(written["markdown"]).read_text()
    assert "| 1 | speed=" in md and "## Failures (10 of 20)" in md


# --------------------------------------------------------------------- bad input: exit 2, nothing runs

def _bad(args, tmp_path, capsys) -> str:
    out = tmp_path / "out"
    assert main(["compete", *args, "--out", str(out)]) == 2
    assert not (out / "results.jsonl").exists() and not (out / "batch.json").exists()
    return capsys.readouterr().err


def test_an_unknown_event_is_bad_input(tmp_path, capsys):
    err = _bad(["mazes", "--mission", LAPS], tmp_path, capsys)
    assert "unknown event 'mazes' (did you mean 'maze'?); events: maze, speed_run, stack" in err


def test_a_mission_that_does_not_validate_is_bad_input(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(Path(ROOT / LAPS).read_text().replace("follow_path: {name: MappingLap", "follow_pth: {name: MappingLap"))
    err = _bad(["speed_run", "--mission", str(bad)], tmp_path, capsys)
    assert "unknown node type 'follow_pth' (did you mean 'follow_path'?)" in err and "bad.yaml:" in err


def test_a_reversed_seed_range_is_bad_input(tmp_path, capsys):
    err = _bad(["speed_run", "--mission", LAPS, "--seeds", "5-1"], tmp_path, capsys)
    assert "--seeds 5-1: the range 5-1 is empty (it starts after it ends); did you mean 1-5?" in err


def test_an_unknown_parameter_world_or_robot_option_is_bad_input(tmp_path, capsys):
    err = _bad(["speed_run", "--mission", LAPS, "--sweep", "sped=0.3,0.4"], tmp_path, capsys)
    assert "--set sped: no mission parameter or robot option 'sped' (did you mean 'speed'?)" in err
    err = _bad(["speed_run", "--mission", LAPS, "--worlds", "maze:rows=1,cols=2,sed=3"], tmp_path, capsys)
    assert "unknown key 'sed' (did you mean 'seed'?)" in err
    err = _bad(["speed_run", "--mission", LAPS, "--set", "robot.seed=3", "--sweep", "arena.start_xy=0.1,0.2"],
               tmp_path, capsys)
    assert "robot.seed: compete sets it itself; use --seeds" in err
    assert "arena.start_xy: unknown (did you mean 'start_xy_m'?)" in err
    err = _bad(["speed_run", "--mission", LAPS, "--set", "robot.robot.slp=0.1"], tmp_path, capsys)
    assert "--set robot.robot.slp: the sim backend has no option 'robot.slp' (did you mean --set robot.robot.slip?)" in err


def test_a_folder_of_another_batch_is_not_overwritten(reference, capsys):
    ref, _ = reference
    before = (ref / "results.jsonl").read_bytes()
    assert main(["compete", *BATCH, "--seeds", "1-5", "--set", "map_speed=0.2", "--out", str(ref)]) == 2
    assert "holds another batch" in capsys.readouterr().err
    assert (ref / "results.jsonl").read_bytes() == before


# --------------------------------------------------------------------- the batch loop on a fake engine

class DyingEngine:
    """Runs nothing: the first `deaths` answers for each episode are WORKER_DIED, then a result."""

    capacity = 2

    def __init__(self, deaths):
        self.deaths, self.seen, self.n = deaths, {}, 0

    def start(self):
        pass

    def submit(self, ep):
        self.n += 1
        return (self.n, ep)

    def wait(self, handles, timeout):
        out = []
        for handle in handles:
            ep = handle[1]
            self.seen[ep.id] = self.seen.get(ep.id, 0) + 1
            if self.seen[ep.id] <= self.deaths:
                out.append((handle, WORKER_DIED))
            else:
                out.append((handle, {"id": ep.id, "status": "SUCCESS", "success": True, "files": {}}))
        return out

    def close(self, cancel=False):
        pass

    def describe(self):
        return {"engine": "fake", "workers": 2}


def test_an_episode_whose_worker_died_runs_again_then_counts_as_an_error(tmp_path):
    plan = plan_batch("speed_run", str(ROOT / LAPS), worlds=["maze:rows=1,cols=2"], seeds="1-3")
    once = run_batch(plan, tmp_path / "once", DyingEngine(deaths=1), progress=False)
    assert once["errors"] == 0 and [r.get("attempts") for r in once["results"]] == [2, 2, 2]
    twice = run_batch(plan, tmp_path / "twice", DyingEngine(deaths=2), progress=False)
    assert twice["errors"] == 3
    assert {r["reason"] for r in twice["results"]} == {"the process running it died 2 times"}

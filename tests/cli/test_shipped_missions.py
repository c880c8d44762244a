"""The example missions ship inside botlab (botlab.missions): listed, run by name, copied by
`botlab init`, found by the events, all from a folder that is not the repository."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from botlab.behaviors import shipped
from botlab.behaviors.compete.batch import plan_batch
from botlab.behaviors.compete.rules import event_names, load_event

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted(p.stem for p in (ROOT / "missions").glob("*.yaml"))


def botlab(*args, cwd):
    return subprocess.run([sys.executable, "-m", "botlab.behaviors.cli", *args], capture_output=True, text=True,
                          cwd=cwd)


def test_every_example_mission_is_shipped_and_listed(tmp_path):
    assert EXAMPLES and sorted(shipped.shipped()) == EXAMPLES
    done = botlab("missions", "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rows = json.loads(done.stdout)["missions"]
    assert [r["name"] for r in rows] == EXAMPLES
    assert all(r["description"] and "\n" not in r["description"] and len(r["description"]) <= 110 for r in rows)
    human = botlab("missions", cwd=tmp_path).stdout.splitlines()
    assert [line.split()[0] for line in human] == EXAMPLES


def test_a_name_means_the_shipped_mission_and_a_file_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    folder = shipped.missions_dir()
    assert shipped.resolve("speed_run") == folder / "speed_run.yaml"
    assert shipped.resolve("speed_run.yaml") == folder / "speed_run.yaml"
    assert shipped.resolve("missions/speed_run.yaml") == folder / "speed_run.yaml"
    assert shipped.resolve("nonesuch") == Path("nonesuch")            # the loader reports it missing
    (tmp_path / "speed_run.yaml").write_text("mission: mine\n")
    assert shipped.resolve("speed_run.yaml") == Path("speed_run.yaml")  # a file of that name wins ...
    assert shipped.resolve("speed_run.yaml", prefer_shipped=True) == folder / "speed_run.yaml"   # ... not for an event


def test_run_a_shipped_mission_by_name_from_an_empty_folder(tmp_path):
    done = botlab("run", "square", "--set", "loops=1", "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "SUCCESS"
    bad = botlab("run", "sqare", cwd=tmp_path)
    assert bad.returncode == 2 and "sqare: no such file" in bad.stderr


def test_init_copies_the_missions_which_validate_there(tmp_path):
    done = botlab("init", "mine", "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    copied = sorted(Path(p).name for p in json.loads(done.stdout)["copied"])
    assert copied == sorted([f"{n}.yaml" for n in EXAMPLES] + ["README.md"])
    for name in EXAMPLES:
        assert (tmp_path / "mine" / f"{name}.yaml").read_bytes() == (ROOT / "missions" / f"{name}.yaml").read_bytes()
    valid = botlab("validate", *(f"mine/{n}.yaml" for n in EXAMPLES), cwd=tmp_path)
    assert valid.returncode == 0, valid.stderr
    again = botlab("init", "mine", cwd=tmp_path)
    assert again.returncode == 2 and "would overwrite" in again.stderr and "--force" in again.stderr
    (tmp_path / "mine" / "square.yaml").write_text("edited\n")
    assert botlab("init", "mine", "--force", cwd=tmp_path).returncode == 0
    assert (tmp_path / "mine" / "square.yaml").read_bytes() == (ROOT / "missions" / "square.yaml").read_bytes()


def test_every_event_finds_its_default_mission_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    names = event_names()
    assert set(names) >= {"speed_run", "stack", "maze"}
    for name in names:
        ev = load_event(name)
        if ev.mission:
            assert shipped.shipped_name(ev.mission), f"event {name}: mission {ev.mission} is not a shipped one"
    plan = plan_batch("speed_run", None, seeds="1")
    assert plan.mission == shipped.missions_dir().resolve() / "compete_speed_run.yaml"
    assert len(plan.episodes) == 1


def test_version_is_the_installed_distributions(tmp_path):
    done = botlab("--version", cwd=tmp_path)
    assert done.returncode == 0
    assert done.stdout.strip() == f"botlab {metadata.version('botlab-robotics')}"

"""Shared fixtures: where the course data lives, and headless, clean runs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The course data beside the repository (never copied into it); tests that need it skip without it.
SHARED_DATA = Path(os.environ.get("BOTLAB_SHARED_DATA", ROOT.parent / "shared" / "data"))


def shared_file(relative: str) -> Path:
    """A file of ../shared/data, or skip the test with the reason."""
    path = SHARED_DATA / relative
    if not path.exists():
        pytest.skip(f"course data {relative} not found under {SHARED_DATA} (set BOTLAB_SHARED_DATA to its folder)")
    return path


#: A noise-free lidar (`--set robot.lidar.KEY=VALUE`): between a scan point drawn from an accurate
#: estimate and its wall is then only what the picture got wrong.
EXACT_LIDAR = {"range_noise": 0.0, "range_noise_frac": 0.0}


@pytest.fixture(scope="session")
def accurate_run(tmp_path_factory) -> Path:
    """maze_explore for 10 s of sim time with a noise-free lidar and --video: full SLAM, an
    estimate within a few mm of the truth while the robot turns at up to 1.1 rad/s. Its
    topdown.png, run.avi, trajectory.png and replay are what the picture tests look at."""
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    out = tmp_path_factory.mktemp("accurate") / "maze"
    run_mission(load_mission(ROOT / "missions" / "maze_explore.yaml"), out, timeout=10.0, view=False, video=True,
                robot_options={"lidar": dict(EXACT_LIDAR)})
    return out

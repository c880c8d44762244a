"""Missions for the robot-backend tests."""

from __future__ import annotations

from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[3]
SQUARE = ROOT / "missions" / "square.yaml"


def robot_square(folder: Path) -> Path:
    """missions/square.yaml with the expectations that need ground truth under
    `expect.ground_truth` (judged in sim, listed as not judged on the robot), as a mission for
    the robot has them; the file itself once it is written so."""
    doc = yaml.safe_load(SQUARE.read_text())
    expect = doc["expect"]
    if "ground_truth" in expect:
        return SQUARE
    expect["ground_truth"] = {k: expect.pop(k) for k in ("final_pose_error", "max_collisions", "checks") if k in expect}
    path = Path(folder) / "square.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path

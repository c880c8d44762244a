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

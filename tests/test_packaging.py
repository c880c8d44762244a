"""`pip install` of the project prints no warnings: the license is an SPDX expression with its
file (PEP 639), which needs setuptools 77, so the build requires it."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: pip's words when its isolated build environment cannot fetch setuptools (no index).
OFFLINE = ("Could not find a version that satisfies", "No matching distribution", "NewConnectionError",
           "Temporary failure in name resolution", "Network is unreachable")


def test_the_license_is_an_spdx_expression_with_its_file():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    project, build = meta["project"], meta["build-system"]
    assert project["license"] == "MIT"                     # a string: a TOML table is deprecated
    assert all((ROOT / f).is_file() for f in project["license-files"])
    (setuptools,) = [r for r in build["requires"] if r.startswith("setuptools")]
    assert tuple(map(int, re.search(r">=\s*([\d.]+)", setuptools).group(1).split("."))) >= (77,)


def test_building_the_wheel_prints_no_warning(tmp_path):
    # A copy of the source, so the build's build/ and egg-info land in tmp, not in the checkout.
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", ".venv", "runs", "build", "*.egg-info",
                                                             "__pycache__", ".pytest_cache"))
    done = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-cache-dir", "-w",
                           str(tmp_path / "wheel"), str(src)], capture_output=True, text=True, timeout=300)
    output = done.stdout + done.stderr
    if done.returncode and any(s in output for s in OFFLINE):
        pytest.skip("pip cannot fetch setuptools for the build (no package index)")
    assert done.returncode == 0, output
    assert not re.search(r"deprecat|warning", output, re.I), output
    assert len(list((tmp_path / "wheel").glob("botlab_robotics-*.whl"))) == 1

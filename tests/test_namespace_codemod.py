"""tools/namespace_codemod.py: what it rewrites, what it leaves, and that a second run changes
nothing. (This file is one the codemod skips: its samples keep the old names.)"""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("namespace_codemod", ROOT / "tools" / "namespace_codemod.py")
codemod = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(codemod)

PY_BEFORE = '''\
import hal
import hal.profiles
from plugins.slam import Slam
from . import nodes
import sim2d as s
import halo
BACKENDS = {"sim": "hal.backends.sim:SimRobot"}
ARENA = zlib.crc32(b"sim2d.scoring.arena")
cmd = [sys.executable, "-m", "behaviors.cli", "run"]
mod = __import__("behaviors.detect_cli", fromlist=["x"])
code = "import sys, hal.messages, plugins.control; print(hal.messages)"
with caplog.at_level(logging.WARNING, logger="hal.mbot.camera"):
    monkeypatch.setattr("behaviors.runner.time", fake)
x = hal.profiles.MBOT_CLASSIC
'''
PY_AFTER = '''\
from botlab import hal
import botlab.hal.profiles
from botlab.plugins.slam import Slam
from . import nodes
import botlab.sim2d as s
import halo
BACKENDS = {"sim": "botlab.hal.backends.sim:SimRobot"}
ARENA = zlib.crc32(b"sim2d.scoring.arena")
cmd = [sys.executable, "-m", "botlab.behaviors.cli", "run"]
mod = __import__("botlab.behaviors.detect_cli", fromlist=["x"])
code = "import sys, botlab.hal.messages, botlab.plugins.control; print(hal.messages)"
with caplog.at_level(logging.WARNING, logger="botlab.hal.mbot.camera"):
    monkeypatch.setattr("botlab.behaviors.runner.time", fake)
x = hal.profiles.MBOT_CLASSIC
'''

TOML_BEFORE = '''\
[project.scripts]
botlab = "behaviors.cli:main"

[project.entry-points.pytest11]
botlab = "behaviors.pytest_plugin"

[tool.importlinter]
root_packages = ["behaviors", "plugins", "hal", "sim2d"]

[[tool.importlinter.contracts]]
name = "hal never imports behaviors"
source_modules = ["hal"]
forbidden_modules = ["behaviors", "pymunk"]
ignored_imports = ["hal.backends.sim -> sim2d",
                  "hal.emulator.** -> sim2d.**"]   # hal.emulator needs physics
'''
TOML_AFTER = '''\
[project.scripts]
botlab = "botlab.behaviors.cli:main"

[project.entry-points.pytest11]
botlab = "botlab.behaviors.pytest_plugin"

[tool.importlinter]
root_packages = ["botlab"]

[[tool.importlinter.contracts]]
name = "hal never imports behaviors"
source_modules = ["botlab.hal"]
forbidden_modules = ["botlab.behaviors", "pymunk"]
ignored_imports = ["botlab.hal.backends.sim -> botlab.sim2d",
                  "botlab.hal.emulator.** -> botlab.sim2d.**"]   # hal.emulator needs physics
'''


def test_python_sources_are_rewritten_and_a_second_run_changes_nothing():
    assert codemod.rewrite_text(PY_BEFORE, ".py") == PY_AFTER
    assert codemod.rewrite_text(PY_AFTER, ".py") == PY_AFTER


def test_a_dotted_import_keeps_its_name_bound():
    before = "import hal.profiles\n\nx = hal.profiles.MBOT_CLASSIC\n"
    assert codemod.rewrite_text(before, ".py") == "from botlab import hal\nimport botlab.hal.profiles\n\nx = hal.profiles.MBOT_CLASSIC\n"
    side_effect_only = "def warm():\n    import behaviors.mission  # noqa: F401\n"
    assert codemod.rewrite_text(side_effect_only, ".py") == "def warm():\n    import botlab.behaviors.mission  # noqa: F401\n"


def test_pyproject_entry_points_and_contracts_are_rewritten():
    assert codemod.rewrite_text(TOML_BEFORE, ".toml") == TOML_AFTER
    assert codemod.rewrite_text(TOML_AFTER, ".toml") == TOML_AFTER


def test_docs_and_yaml():
    md = "```python\nimport sim2d\nfrom hal.messages import Pose2D\n```\nRun `python -m hal.emulator`; see hal/backends/sim.py.\n"
    assert codemod.rewrite_text(md, ".md") == ("```python\nfrom botlab import sim2d\nfrom botlab.hal.messages import Pose2D\n```\n"
                                               "Run `python -m botlab.hal.emulator`; see hal/backends/sim.py.\n")
    yaml_text = "plugins:\n  slam: {use: mcl_slam}\n  mine: {use: plugins.slam.slam:make_slam}\n"
    assert codemod.rewrite_text(yaml_text, ".yaml") == ("plugins:\n  slam: {use: mcl_slam}\n"
                                                        "  mine: {use: botlab.plugins.slam.slam:make_slam}\n")

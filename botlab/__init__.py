"""botlab: behaviour-tree missions for small mobile robots (distribution `botlab-robotics`).

One import namespace over the repository's top-level folders (see pyproject.toml, setup.py):

    botlab.hal        hal/        the robot contract and its backends
    botlab.behaviors  behaviors/  the mission layer and the `botlab` command line
    botlab.plugins    plugins/    the algorithms
    botlab.sim2d      sim2d/      the simulator
    botlab.missions   missions/   the example missions (package data)

This module imports none of them.
"""

from importlib import metadata as _metadata

DISTRIBUTION = "botlab-robotics"

try:
    __version__ = _metadata.version(DISTRIBUTION)
except _metadata.PackageNotFoundError:       # a checkout that is not installed
    __version__ = "unknown"

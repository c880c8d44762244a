"""The package list, which pyproject.toml cannot compute; everything else is in pyproject.toml.

The repository keeps its top-level folders; the distribution installs them under one import
namespace: `botlab/` is the package `botlab`, and each folder of ROOTS (with every subpackage
found below it, data folders included) is `botlab.<folder>`. Editable installs (`pip install -e .`) map the same names.
"""

from setuptools import find_namespace_packages, setup

ROOTS = ("hal", "behaviors", "plugins", "sim2d", "missions")

# Namespace discovery, so that data folders (sim2d/worlds, behaviors/viewer/static, ...) are listed
# packages too, as setuptools wants them.
found = find_namespace_packages(include=[*ROOTS, *(f"{r}.*" for r in ROOTS)], exclude=["*.__pycache__"])
packages = ["botlab"] + [f"botlab.{p}" for p in found]
setup(packages=packages, package_dir={"botlab": "botlab", **{f"botlab.{r}": r for r in ROOTS}})

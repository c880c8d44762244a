"""The package list, which pyproject.toml cannot compute; everything else is in pyproject.toml.

The repository keeps its top-level folders; the distribution installs them under one import
namespace: `botlab/` is the package `botlab`, and each folder of ROOTS (with every subpackage
found below it) is `botlab.<folder>`. Editable installs (`pip install -e .`) map the same names.
"""

from setuptools import find_packages, setup

ROOTS = ("hal", "behaviors", "plugins", "sim2d", "missions")

packages = ["botlab"] + [f"botlab.{p}" for p in find_packages(include=[*ROOTS, *(f"{r}.*" for r in ROOTS)])]
setup(packages=packages, package_dir={"botlab": "botlab", **{f"botlab.{r}": r for r in ROOTS}})

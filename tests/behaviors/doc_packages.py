"""Installing a user's package from the blocks of a doc page: the examples of docs/missions.md
are run as written (tests/behaviors/test_node_specs.py, test_plugin_roles.py)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def doc_blocks(page: str, heading: str) -> dict[str, str]:
    """The first python, toml and yaml blocks of the section `heading` (a `## ` title) of the doc
    page `page` (a path below docs/)."""
    text = (ROOT / "docs" / page).read_text()
    section = text.split(f"## {heading}", 1)[1].split("\n## ", 1)[0]
    return {lang: re.findall(rf"```{lang}\n(.*?)```", section, re.S)[0] for lang in ("python", "toml", "yaml")}


def install_package(site: Path, name: str, module: str, source: str, entry_points: dict[str, str]) -> Path:
    """Install, into the folder `site` (to go on sys.path / PYTHONPATH), the distribution `name`
    0.1: the module `module` (dotted; its packages made) holding `source`, and its entry points of
    the `botlab.plugins` group (entry name -> target), as pip would record them. Returns the
    module's file."""
    module_file = site.joinpath(*module.split(".")).with_suffix(".py")
    module_file.parent.mkdir(parents=True, exist_ok=True)
    for folder in module_file.relative_to(site).parents:
        if folder != Path("."):
            (site / folder / "__init__.py").touch()
    module_file.write_text(source)
    dist = site / f"{name}-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    lines = "".join(f"{entry} = {target}\n" for entry, target in entry_points.items())
    (dist / "entry_points.txt").write_text(f"[botlab.plugins]\n{lines}")
    return module_file

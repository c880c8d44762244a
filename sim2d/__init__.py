"""sim2d: a deterministic 2-D simulator of the MBot Classic (pymunk physics).

Standalone: it imports nothing of the botlab framework, so it can be used like a gym
environment. Entry points:

* `load_world(name_or_path)`: a built-in world by name (`builtin_worlds()` lists them), a YAML
  world file, a botlab `.map` occupancy grid, or a procedural maze spec such as
  `maze:seed=7,rows=5,cols=5,cell=0.6,loops=0.2` (`sim2d.mazegen`), or a crate arena such as
  `crates:seed=3,crates=3` (`sim2d.crategen`);
* `Simulator(world, SimConfig(...), seed=...)`: the robot in that world;
* `sim2d.arena.arena(world, seed, randomize)`: a world with its start pose and crates drawn from
  a seed (one competition episode's);
* `sim2d.render`: top-down pictures and videos of a world and a run.
"""

from __future__ import annotations

from pathlib import Path

from .errors import ConfigError, Sim2dError, WorldError
from .mapfile import read_map, world_from_map, write_map
from .mazegen import generate_maze, maze_from_spec
from .simulator import SimConfig, Simulator
from .world import CrateSpec, Pose, World
from .worldfile import load_world_file

WORLDS_DIR = Path(__file__).parent / "worlds"


def builtin_worlds() -> list[str]:
    """Names of the worlds shipped with sim2d."""
    return sorted(p.stem for p in WORLDS_DIR.glob("*.yaml"))


def load_world(name_or_path: str | Path) -> World:
    """A built-in world by name, a world file (`.yaml`/`.yml`, or a botlab `.map`), or a maze spec
    `maze` / `maze:key=value,...` (keys seed, rows, cols, cell, wall_thickness, loops, start_row,
    start_col; see `sim2d.mazegen`), or a crate arena `crates:seed=N,crates=3,...`
    (`sim2d.crategen`)."""
    text = str(name_or_path)
    if text.strip() == "maze" or text.strip().startswith("maze:"):
        return maze_from_spec(text)
    if text.strip() == "crates" or text.strip().startswith("crates:"):
        from .crategen import crates_from_spec
        return crates_from_spec(text)
    path = Path(text)
    if path.suffix == "" and (WORLDS_DIR / f"{text}.yaml").exists():
        return load_world_file(WORLDS_DIR / f"{text}.yaml")
    if path.suffix == ".map":
        return world_from_map(path)
    if path.suffix in (".yaml", ".yml"):
        return load_world_file(path)
    if path.suffix == "" and not path.exists():
        import difflib
        names = builtin_worlds()
        hint = difflib.get_close_matches(text, names, n=1)
        suggestion = f" (did you mean '{hint[0]}'?)" if hint else ""
        raise WorldError(f"{text}: no built-in world of that name{suggestion}; built-in worlds: {', '.join(names)}")
    raise WorldError(f"{text}: a world is a built-in name, a .yaml file or a .map file")


__all__ = [
    "ConfigError", "CrateSpec", "Pose", "SimConfig", "Sim2dError", "Simulator", "World", "WorldError",
    "builtin_worlds", "generate_maze", "load_world", "load_world_file", "read_map", "world_from_map", "write_map",
]

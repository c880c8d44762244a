"""The world of one competition episode: a world (a built-in name, a file, a maze or crate
arena spec) with its start pose, `home` and crates drawn from the episode seed.

`arena(world, seed, randomize)` builds it: the start pose (and `home` with it) and the crates
are drawn from `seed` within `randomize`'s amounts, and a maze or crate-arena spec without
`seed=` takes the episode seed (a new layout per episode; `world_for_seed`), so an episode's
world is fully named by (world, seed, randomize). Same arguments, same world.

Pure world-making: what an event is, its rules and its scoring are the framework's
(`botlab.behaviors.compete`); nothing here knows them.
"""

from __future__ import annotations

import dataclasses
import math
import re
import zlib
from dataclasses import dataclass

import numpy as np

from .world import CrateSpec, Pose, World, wrap_angle

__all__ = ["ARENA_STREAM", "SEEDED_WORLDS", "Randomize", "arena", "world_for_seed"]

#: A stream of the episode seed kept for the arena, apart from the robot's own noise streams.
#: The label is the module's name when it was `sim2d.scoring`: kept as it was, since another
#: label would draw every randomized arena anew.
ARENA_STREAM = zlib.crc32(b"sim2d.scoring.arena")
#: Draws tried for a randomized pose that keeps its clearance, before the nominal pose is kept.
MAX_DRAWS = 50
#: Procedural worlds whose spec takes a seed: a spec of these without `seed=` is a template.
SEEDED_WORLDS = ("maze", "crates")


@dataclass(frozen=True)
class Randomize:
    """What each episode draws from its seed (uniformly within +-the given amounts).

    `start_xy_m` / `start_theta_rad`: the start pose (and `home` when it is the start);
    `crate_xy_m` / `crate_theta_rad`: every crate on the floor; `maze_start`: `fixed`, or `random`
    for a start cell drawn from the seed (maze specs that name no start_row/start_col);
    `clearance_m`: the least distance from the start to a wall or crate [m] (a draw closer than
    that is drawn again).
    """

    start_xy_m: float = 0.0
    start_theta_rad: float = 0.0
    crate_xy_m: float = 0.0
    crate_theta_rad: float = 0.0
    maze_start: str = "fixed"
    clearance_m: float = 0.13

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))


def world_for_seed(spec: str, seed: int) -> str:
    """A procedural world spec (`maze:...`, `crates:...`) that names no `seed=` takes the
    episode seed (a new maze or crate layout per episode); any other world is returned as it is."""
    text = str(spec).strip()
    head, _, body = text.partition(":")
    if head.strip() not in SEEDED_WORLDS:
        return text
    keys = [item.partition("=")[0].strip() for item in body.split(",") if item.strip()]
    if "seed" in keys:
        return text
    return f"{head.strip()}:seed={int(seed)}" + (f",{body}" if body.strip() else "")


def arena(world: str, seed: int, randomize: Randomize | None = None) -> World:
    """The world of one episode: `world` (a built-in name, a file, or a maze or crate-arena spec;
    see `world_for_seed`) with the start pose, `home` and the crates drawn from `seed` within
    `randomize`'s amounts. Same arguments, same world. Raises `WorldError` for a bad world."""
    from . import load_world
    randomize = randomize or Randomize()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), ARENA_STREAM]))
    spec = world_for_seed(world, seed)
    if randomize.maze_start == "random" and spec.startswith("maze:") and "start_row" not in spec:
        name = load_world(spec).name                 # the canonical spec names rows and cols
        rows = int(re.search(r"rows=(\d+)", name).group(1))
        cols = int(re.search(r"cols=(\d+)", name).group(1))
        spec = f"{spec},start_row={int(rng.integers(rows))},start_col={int(rng.integers(cols))}"
    w = load_world(spec)
    crates = tuple(_draw_crate(c, w, rng, randomize) for c in w.crates)
    start = _draw_start(w, crates, rng, randomize)
    places = dict(w.places)
    if "home" not in places or places["home"] == w.start:
        places["home"] = start
    note = (f" Episode seed {seed}: start ({start.x:.3f}, {start.y:.3f}, {start.theta:.3f})."
            if start != w.start or crates != w.crates else "")
    return dataclasses.replace(w, start=start, places=places, crates=crates, description=w.description + note)


def _clearance(x: float, y: float, edges: np.ndarray) -> float:
    """Least distance [m] from (x, y) to the edges (N, 4)."""
    if len(edges) == 0:
        return math.inf
    a, b = edges[:, 0:2], edges[:, 2:4]
    ab = b - a
    t = np.clip(((x - a[:, 0]) * ab[:, 0] + (y - a[:, 1]) * ab[:, 1]) / np.maximum((ab ** 2).sum(1), 1e-12), 0, 1)
    d = np.hypot(a[:, 0] + t * ab[:, 0] - x, a[:, 1] + t * ab[:, 1] - y)
    return float(d.min())


def _draw_start(w: World, crates, rng, r: Randomize) -> Pose:
    if r.start_xy_m == 0 and r.start_theta_rad == 0:
        return w.start
    for _ in range(MAX_DRAWS):
        dx, dy = rng.uniform(-r.start_xy_m, r.start_xy_m, 2) if r.start_xy_m else (0.0, 0.0)
        dth = rng.uniform(-r.start_theta_rad, r.start_theta_rad) if r.start_theta_rad else 0.0
        x, y = w.start.x + float(dx), w.start.y + float(dy)
        near_crate = any(math.hypot(c.pose.x - x, c.pose.y - y) < r.clearance_m + c.size * 0.71 for c in crates)
        if _clearance(x, y, w.edges) >= r.clearance_m and not near_crate:
            return Pose(round(x, 6), round(y, 6), round(wrap_angle(w.start.theta + float(dth)), 6))
    return w.start


def _draw_crate(c: CrateSpec, w: World, rng, r: Randomize) -> CrateSpec:
    if c.level != 0 or (r.crate_xy_m == 0 and r.crate_theta_rad == 0):
        return c
    for _ in range(MAX_DRAWS):
        dx, dy = rng.uniform(-r.crate_xy_m, r.crate_xy_m, 2) if r.crate_xy_m else (0.0, 0.0)
        dth = rng.uniform(-r.crate_theta_rad, r.crate_theta_rad) if r.crate_theta_rad else 0.0
        x, y = c.pose.x + float(dx), c.pose.y + float(dy)
        if _clearance(x, y, w.edges) >= c.size * 0.71 + 0.01:
            return dataclasses.replace(c, pose=Pose(round(x, 6), round(y, 6),
                                                    round(wrap_angle(c.pose.theta + float(dth)), 6)))
    return c

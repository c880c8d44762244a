"""Crate arenas: a walled square room with crates on pallets at seeded random places.

The course's event 2 (crate stacking) generalized: `crates` crates stand anywhere in a square
arena of side `side` [m] (inner wall faces from (0, 0) to (side, side)), each at a random
position and a random heading, and the robot starts at a random pose. The place `stack` (the
arena's centre, heading +x) is where they are to be stacked; `home` is the start.

Every random choice comes from `numpy.random.default_rng(seed)`, by rejection sampling, with
these guarantees so that every crate can be reached and picked up:

* crates stand `wall_gap` [m] or more from the walls and `crate_gap` [m] or more from each
  other (centre to centre), and `stack_gap` [m] or more from the stack place;
* in front of each pallet face (the crate's +x side) a corridor `approach` [m] long and
  `approach_width` [m] wide is clear of walls, other crates and the stack place, so a robot can
  stand off and drive in;
* the robot starts `start_gap` [m] or more from every crate and from the stack place.

With `obstacles` = K > 0, K boxes that are not crates (square, 0.15-0.30 m a side, any
heading: a bin, a chair leg, a box of parts) stand in the arena too, drawn after the crates
and before the start: `OBSTACLE_WALL_GAP` [m] from the walls, clear of every crate, its
approach corridor and the stack place, and `OBSTACLE_GAP` [m] from each other, so the robot
can always pass. With `obstacles` = 0 (the default) the draws, and so the arenas, are the same
as without the key.

`sim2d.load_world("crates:seed=3,crates=3")` builds one from a spec string (`crates_from_spec`);
the world's `name` is the canonical spec, so `load_world(world.name)` rebuilds it exactly.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import WorldError
from .specs import draw_ranges, parse_spec, spec_string
from .world import DEFAULT_CRATE_SIZE, CrateSpec, Pose, World, bounds_of, polygon_edges, thick_segment

__all__ = ["CRATE_SPEC_KEYS", "crate_arena", "crates_from_spec", "crates_spec"]

#: Default arena parameters, also the keys of a `crates:` spec.
DEFAULTS = {"seed": 0, "crates": 3, "side": 2.4, "first_id": 1, "obstacles": 0}
CRATE_SPEC_KEYS = tuple(DEFAULTS)
_INT_KEYS = ("seed", "crates", "first_id", "obstacles")

WALL_THICKNESS = 0.03      # [m]
WALL_GAP = 0.30            # crate centre to wall face [m]
CRATE_GAP = 0.45           # crate centre to crate centre [m]
STACK_GAP = 0.55           # crate centre to the stack place [m]
APPROACH = 0.55            # clear corridor in front of a pallet face [m]
APPROACH_WIDTH = 0.30      # [m]
START_GAP = 0.40           # robot start to any crate or the stack place [m]
MAX_TRIES = 20000
OBSTACLE_SIZES = (0.15, 0.30)  # side of an obstacle box [m], drawn uniformly
OBSTACLE_WALL_GAP = 0.40       # obstacle centre to wall face [m]
OBSTACLE_GAP = 0.60            # obstacle centre to obstacle centre [m]
OBSTACLE_CRATE_GAP = 0.45      # obstacle centre to crate centre and to the stack place [m]
OBSTACLE_CORRIDOR_GAP = 0.30   # obstacle centre to any point of a crate's approach corridor [m]


def crate_arena(seed: int = 0, crates: int = 3, side: float = 2.4, first_id: int = 1, obstacles: int = 0) -> World:
    """A seeded crate arena (see the module docstring): `crates` crates with tag ids
    `first_id`, `first_id + 1`, ... in a square room of side `side` [m], and `obstacles` boxes
    that are not crates."""
    if obstacles < 0 or obstacles > 8:
        raise WorldError(f"crates: {obstacles} obstacles: give 0 to 8")
    if crates < 1 or crates > 12:
        raise WorldError(f"crates: {crates} crates: give 1 to 12")
    if side < 1.5 or side > 20:
        raise WorldError(f"crates: side {side:g} m: give 1.5 to 20 m")
    if first_id < 0 or first_id + crates > 587:
        raise WorldError(f"crates: tag ids {first_id}..{first_id + crates - 1} are not all in the 36h11 family (0-586)")
    rng = np.random.default_rng(seed)
    stack = np.array([side / 2, side / 2])
    placed: list[tuple[float, float, float]] = []
    tries = 0
    while len(placed) < crates:
        tries += 1
        if tries > MAX_TRIES:
            raise WorldError(f"crates: cannot place {crates} crates in a {side:g} m arena with the clearances "
                             f"they need; make the arena larger")
        x, y = rng.uniform(WALL_GAP, side - WALL_GAP, size=2)
        theta = float(rng.uniform(-math.pi, math.pi))
        if _fits(np.array([x, y]), theta, placed, stack, side):
            placed.append((float(x), float(y), theta))
    boxes = _obstacles(rng, obstacles, placed, stack, side) if obstacles else []
    for _ in range(MAX_TRIES):
        sx, sy = rng.uniform(START_GAP, side - START_GAP, size=2)
        if all(math.hypot(sx - cx, sy - cy) >= START_GAP for cx, cy, _ in placed) and \
                math.hypot(sx - stack[0], sy - stack[1]) >= START_GAP and \
                all(math.hypot(sx - bx, sy - by) >= START_GAP + size / 2 for bx, by, _, size in boxes):
            break
    start = Pose(round(float(sx), 4), round(float(sy), 4), round(float(rng.uniform(-math.pi, math.pi)), 4))
    h = WALL_THICKNESS / 2
    corners = [(-h, -h), (side + h, -h), (side + h, side + h), (-h, side + h)]
    polygons = tuple(thick_segment(corners[k], corners[(k + 1) % 4], WALL_THICKNESS) for k in range(4)) + \
        tuple(_box(bx, by, bt, size) for bx, by, bt, size in boxes)
    specs = tuple(CrateSpec(first_id + k, Pose(round(x, 4), round(y, 4), round(t, 4)))
                  for k, (x, y, t) in enumerate(placed))
    extra = f", {obstacles} obstacle{'s' if obstacles != 1 else ''}" if obstacles else ""
    return World(
        name=crates_spec(seed=int(seed), crates=crates, side=side, first_id=first_id, obstacles=obstacles),
        edges=np.vstack([polygon_edges(p) for p in polygons]), polygons=polygons, crates=specs, start=start,
        places={"home": start, "stack": Pose(float(stack[0]), float(stack[1]), 0.0)},
        bounds=bounds_of(np.array([[0.0, 0.0], [side, side]]), margin=0.15),
        description=f"Crate arena {side:g} m square, {crates} crates at random{extra} (seed {seed}), stack at the centre.",
        source="sim2d.crategen",
    )


def _fits(c: np.ndarray, theta: float, placed, stack: np.ndarray, side: float) -> bool:
    """Whether a crate at `c` facing `theta` keeps every clearance of the module docstring."""
    if np.linalg.norm(c - stack) < STACK_GAP:
        return False
    if any(math.hypot(c[0] - x, c[1] - y) < CRATE_GAP for x, y, _ in placed):
        return False
    # The approach corridor: points from the pallet face out to APPROACH, across its width.
    u = np.array([math.cos(theta), math.sin(theta)])
    n = np.array([-u[1], u[0]])
    half = DEFAULT_CRATE_SIZE / 2
    for along in np.linspace(half, half + APPROACH, 8):
        for across in (-APPROACH_WIDTH / 2, 0.0, APPROACH_WIDTH / 2):
            p = c + along * u + across * n
            if not (0.12 <= p[0] <= side - 0.12 and 0.12 <= p[1] <= side - 0.12):
                return False
            if np.linalg.norm(p - stack) < 0.25:
                return False
            # Other crates, and their own approach corridors' start, stay out of this corridor.
            for x, y, t in placed:
                if math.hypot(p[0] - x, p[1] - y) < 0.20:
                    return False
                q = np.array([x, y]) + (half + 0.25) * np.array([math.cos(t), math.sin(t)])
                if np.linalg.norm(q - c) < 0.30:
                    return False
    return True


def _obstacles(rng, count: int, placed, stack: np.ndarray, side: float) -> list[tuple[float, float, float, float]]:
    """`count` obstacle boxes (x, y, heading, side) with the clearances of the module doc."""
    half = DEFAULT_CRATE_SIZE / 2
    corridor = []
    for x, y, t in placed:
        u = np.array([math.cos(t), math.sin(t)])
        corridor += [np.array([x, y]) + along * u for along in np.linspace(half, half + APPROACH, 8)]
    boxes: list[tuple[float, float, float, float]] = []
    tries = 0
    while len(boxes) < count:
        tries += 1
        if tries > MAX_TRIES:
            raise WorldError(f"crates: cannot place {count} obstacles beside {len(placed)} crates in a {side:g} m "
                             f"arena with the clearances they need; make the arena larger")
        c = rng.uniform(OBSTACLE_WALL_GAP, side - OBSTACLE_WALL_GAP, size=2)
        size = float(rng.uniform(*OBSTACLE_SIZES))
        theta = float(rng.uniform(-math.pi, math.pi))
        reach = size / 2 * math.sqrt(2.0)
        if np.linalg.norm(c - stack) < OBSTACLE_CRATE_GAP + reach:
            continue
        if any(math.hypot(c[0] - x, c[1] - y) < OBSTACLE_CRATE_GAP + reach for x, y, _ in placed):
            continue
        if any(np.linalg.norm(c - p) < OBSTACLE_CORRIDOR_GAP + reach for p in corridor):
            continue
        if any(math.hypot(c[0] - bx, c[1] - by) < OBSTACLE_GAP + reach for bx, by, _, _ in boxes):
            continue
        boxes.append((round(float(c[0]), 4), round(float(c[1]), 4), round(theta, 4), round(size, 4)))
    return boxes


def _box(x: float, y: float, theta: float, size: float) -> np.ndarray:
    """The corners (4, 2) of a square box of side `size` [m] centred at (x, y), turned by theta."""
    c, s, h = math.cos(theta), math.sin(theta), size / 2
    return np.array([(x + c * dx - s * dy, y + s * dx + c * dy) for dx, dy in ((-h, -h), (h, -h), (h, h), (-h, h))])


def crates_spec(**params) -> str:
    """The canonical spec string of a crate arena, every key spelt out (`obstacles` only when
    there are some, so the arenas without keep their names): `crates:seed=3,...`."""
    if params.get("obstacles", 0):
        return spec_string("crates", DEFAULTS, **params)
    return spec_string("crates", {k: v for k, v in DEFAULTS.items() if k != "obstacles"},
                       **{k: v for k, v in params.items() if k != "obstacles"})


def crates_from_spec(text: str) -> World:
    """Build the arena a spec names: `crates` (all defaults) or `crates:key=value,...` with keys
    seed, crates, side [m], first_id, obstacles (a value may be a range lo..hi, drawn from the
    seed). Raises `WorldError` with a one-line message that starts
    with the spec, for example `crates:sed=3: unknown key 'sed' (did you mean 'seed'?); ...`."""
    params = parse_spec(text, "crates", DEFAULTS, _INT_KEYS, "crates:seed=3,crates=3")
    params = draw_ranges(params, params.get("seed", DEFAULTS["seed"]), _INT_KEYS)
    return crate_arena(**{**DEFAULTS, **params})


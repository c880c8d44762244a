"""Procedural mazes: a seeded generator of grid mazes as `World`s (exploration tests, benchmarks).

A maze is `rows` x `cols` square cells of side `cell` [m]; cell (row, col) covers
[col*cell, (col+1)*cell) x [row*cell, (row+1)*cell) in the world frame, so row = y and col = x as
everywhere in botlab, and the maze's lower-left outer corner is the world origin.

How a maze is made (`maze_layout`):

1. a perfect maze (exactly one path between any two cells) by randomized depth-first search from
   `start_cell`, with `numpy.random.default_rng(seed)` deciding every choice;
2. `loops` in [0, 1]: that fraction of the interior walls still standing after step 1
   (rounded to the nearest whole wall) is removed, chosen by the same generator, which opens
   loops (more than one way between cells) without ever closing a passage;
3. the outer wall stays closed.

`generate_maze` turns a layout into a `World`: walls of `wall_thickness` [m], collinear wall
pieces merged into one long segment per run, each run lengthened by half the thickness at both
ends so corners and T-junctions have no notch or gap. The start pose is the centre of the start
cell facing its first open side (tried in the order +x, +y, -x, -y); `places` holds `home` (the
start) and `far` (the centre of the cell farthest from the start along the maze's passages);
`checkpoints` is the shortest route from the start to `far` as its turning points (cell centres,
each reachable from the previous one in a straight line), ending at `far`.

`sim2d.load_world("maze:seed=7,rows=5,cols=5")` builds one from a spec string (`maze_from_spec`).
The world's `name` is the full canonical spec, so `load_world(world.name)` rebuilds it exactly.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .errors import WorldError
from .specs import draw_ranges, parse_spec, spec_string
from .world import Pose, World, bounds_of, polygon_edges, thick_segment

__all__ = ["MAZE_SPEC_KEYS", "MazeLayout", "generate_maze", "maze_from_spec", "maze_layout", "maze_spec"]

#: Largest maze side [cells]: far beyond any arena, small enough that a typo cannot eat the memory.
MAX_MAZE_CELLS = 200
#: Default maze parameters, also the keys of a `maze:` spec (`start_row`/`start_col` give `start_cell`).
DEFAULTS = {"seed": 0, "rows": 4, "cols": 4, "cell": 0.6, "wall_thickness": 0.03, "loops": 0.1,
            "start_row": 0, "start_col": 0}
MAZE_SPEC_KEYS = tuple(DEFAULTS)
_INT_KEYS = ("seed", "rows", "cols", "start_row", "start_col")
#: Directions (d_row, d_col) in the order the start heading tries them, with their headings [rad].
_HEADINGS = (((0, 1), 0.0), ((1, 0), math.pi / 2), ((0, -1), math.pi), ((-1, 0), -math.pi / 2))


@dataclass(frozen=True, eq=False)
class MazeLayout:
    """Which walls of a grid maze stand.

    `east[r, c]` ((rows, cols-1) bool): a wall between cell (r, c) and (r, c+1);
    `north[r, c]` ((rows-1, cols) bool): a wall between cell (r, c) and (r+1, c).
    The outer wall always stands and is not stored. Cells are (row, col), row = y.
    """

    rows: int
    cols: int
    east: np.ndarray
    north: np.ndarray
    start_cell: tuple[int, int]

    def is_open(self, r: int, c: int, dr: int, dc: int) -> bool:
        """Whether one can pass from cell (r, c) to its neighbour (r+dr, c+dc) (one step, 4-neighbours)."""
        r2, c2 = r + dr, c + dc
        if not (0 <= r2 < self.rows and 0 <= c2 < self.cols):
            return False
        if dr == 0:
            return not self.east[r, min(c, c2)]
        return not self.north[min(r, r2), c]

    def openings(self) -> int:
        """Number of interior passages (removed walls); a perfect maze has rows*cols - 1."""
        return int((~self.east).sum() + (~self.north).sum())

    def distances(self, origin: tuple[int, int] | None = None) -> np.ndarray:
        """Steps along the passages from `origin` (default the start) to every cell ((rows, cols)
        int, -1 for an unreachable cell, which a generated maze never has)."""
        dist, _ = self._bfs(origin or self.start_cell)
        return dist

    def route(self, goal: tuple[int, int], origin: tuple[int, int] | None = None) -> list[tuple[int, int]]:
        """The shortest sequence of cells from `origin` (default the start) to `goal`, both included."""
        dist, parent = self._bfs(origin or self.start_cell)
        if dist[goal] < 0:
            raise ValueError(f"cell {goal} cannot be reached")
        path = [tuple(goal)]
        while parent[path[-1]] is not None:
            path.append(parent[path[-1]])
        return path[::-1]  # type: ignore[return-value]  # cells are (row, col)

    def _bfs(self, origin):
        dist = np.full((self.rows, self.cols), -1, dtype=np.int64)
        parent: dict = {tuple(origin): None}
        dist[origin] = 0
        queue = deque([tuple(origin)])
        while queue:
            r, c = queue.popleft()
            for (dr, dc), _ in _HEADINGS:
                if self.is_open(r, c, dr, dc) and dist[r + dr, c + dc] < 0:
                    dist[r + dr, c + dc] = dist[r, c] + 1
                    parent[(r + dr, c + dc)] = (r, c)
                    queue.append((r + dr, c + dc))
        return dist, parent


def maze_layout(seed: int = 0, rows: int = 4, cols: int = 4, loops: float = 0.1,
                start_cell: tuple[int, int] = (0, 0)) -> MazeLayout:
    """The walls of a seeded random maze (see the module docstring); same arguments, same maze."""
    seed, rows, cols, loops, start_cell = _check(seed=seed, rows=rows, cols=cols, loops=loops,
                                                 start_cell=start_cell)
    rng = np.random.default_rng(seed)
    east = np.ones((rows, max(cols - 1, 0)), dtype=bool)
    north = np.ones((max(rows - 1, 0), cols), dtype=bool)
    visited = np.zeros((rows, cols), dtype=bool)
    visited[start_cell] = True
    stack = [start_cell]
    while stack:                                   # randomized depth-first search (recursive backtracker)
        r, c = stack[-1]
        options = [(dr, dc) for (dr, dc), _ in _HEADINGS
                   if 0 <= r + dr < rows and 0 <= c + dc < cols and not visited[r + dr, c + dc]]
        if not options:
            stack.pop()
            continue
        dr, dc = options[int(rng.integers(len(options)))]
        if dr == 0:
            east[r, min(c, c + dc)] = False
        else:
            north[min(r, r + dr), c] = False
        visited[r + dr, c + dc] = True
        stack.append((r + dr, c + dc))
    standing = [("e", i) for i in np.flatnonzero(east)] + [("n", i) for i in np.flatnonzero(north)]
    extra = int(round(loops * len(standing)))
    if extra:
        for k in rng.choice(len(standing), size=extra, replace=False):
            kind, flat = standing[int(k)]
            (east if kind == "e" else north).flat[flat] = False
    return MazeLayout(rows=rows, cols=cols, east=east, north=north, start_cell=start_cell)


def generate_maze(seed: int = 0, rows: int = 4, cols: int = 4, cell: float = 0.6,
                  wall_thickness: float = 0.03, loops: float = 0.1,
                  start_cell: tuple[int, int] = (0, 0)) -> World:
    """A seeded random maze world (see the module docstring).

    Parameters: `seed` (int >= 0), `rows` / `cols` [cells] (y / x counts, 1..200), `cell` [m]
    (side of a maze cell), `wall_thickness` [m] (less than half a cell), `loops` (fraction of
    the interior walls left by the perfect maze that are removed, 0..1), `start_cell`
    (row, col). Raises `WorldError` for a bad parameter.
    """
    cell = _positive(cell, "cell [m]")
    wall_thickness = _positive(wall_thickness, "wall_thickness [m]")
    if wall_thickness >= cell / 2:
        raise WorldError(f"maze: wall_thickness {wall_thickness:g} m must be less than half the cell "
                         f"({cell:g} m)")
    layout = maze_layout(seed=seed, rows=rows, cols=cols, loops=loops, start_cell=start_cell)
    rows, cols = layout.rows, layout.cols
    half = wall_thickness / 2

    def centre(rc) -> tuple[float, float]:
        return (round((rc[1] + 0.5) * cell, 12), round((rc[0] + 0.5) * cell, 12))

    polygons: list[np.ndarray] = []
    # Horizontal lines y = j*cell (j = 0 bottom .. rows top), vertical lines x = i*cell.
    for j in range(rows + 1):
        present = np.ones(cols, bool) if j in (0, rows) else layout.north[j - 1]
        for c0, c1 in _runs(present):
            polygons.append(thick_segment((c0 * cell - half, j * cell), (c1 * cell + half, j * cell), wall_thickness))
    for i in range(cols + 1):
        present = np.ones(rows, bool) if i in (0, cols) else layout.east[:, i - 1]
        for r0, r1 in _runs(present):
            polygons.append(thick_segment((i * cell, r0 * cell - half), (i * cell, r1 * cell + half), wall_thickness))
    edges = np.vstack([polygon_edges(p) for p in polygons])

    sr, sc = layout.start_cell
    theta = next((h for (dr, dc), h in _HEADINGS if layout.is_open(sr, sc, dr, dc)), 0.0)
    start = Pose(*centre(layout.start_cell), theta)
    dist = layout.distances()
    far_cell = tuple(int(v) for v in np.unravel_index(int(np.argmax(dist)), dist.shape))
    far = Pose(*centre(far_cell), 0.0)
    route = layout.route(far_cell)  # type: ignore[arg-type]  # cells are (row, col)
    turns = [route[k] for k in range(1, len(route) - 1)
             if (route[k][0] - route[k - 1][0], route[k][1] - route[k - 1][1])
             != (route[k + 1][0] - route[k][0], route[k + 1][1] - route[k][1])]
    checkpoints = tuple(Pose(*centre(rc), 0.0) for rc in turns) + ((far,) if len(route) > 1 else ())
    spec = maze_spec(seed=int(seed), rows=rows, cols=cols, cell=cell, wall_thickness=wall_thickness,
                     loops=float(loops), start_row=sr, start_col=sc)
    return World(
        name=spec, edges=edges, polygons=tuple(polygons), start=start,
        places={"home": start, "far": far}, checkpoints=checkpoints,
        bounds=bounds_of(np.array([[0.0, 0.0], [cols * cell, rows * cell]]), margin=0.2),
        description=(f"Procedural {rows} x {cols} maze of {cell:g} m cells (seed {seed}, loops {loops:g}), "
                     f"start cell {layout.start_cell}, far cell {far_cell}."),
        source="sim2d.mazegen",
    )


def maze_spec(**params) -> str:
    """The canonical spec string of a maze, every key spelt out: `maze:seed=7,rows=4,...`."""
    return spec_string("maze", DEFAULTS, **params)


def maze_from_spec(text: str) -> World:
    """Build the maze a spec names: `maze` (all defaults) or `maze:key=value,key=value,...` with
    keys seed, rows, cols, cell [m], wall_thickness [m], loops, start_row, start_col; a value may
    be a range lo..hi, drawn from the seed (`sim2d.specs`).

    Raises `WorldError` with a one-line message that starts with the spec, for example
    `maze:sed=3: unknown key 'sed' (did you mean 'seed'?); keys: seed, rows, ...`.
    """
    text = str(text).strip()
    params = parse_spec(text, "maze", DEFAULTS, _INT_KEYS, "maze:seed=7,rows=5,cols=5")
    params = draw_ranges(params, params.get("seed", DEFAULTS["seed"]), _INT_KEYS)
    values = {**DEFAULTS, **params}
    start_cell = (values.pop("start_row"), values.pop("start_col"))
    try:
        return generate_maze(**values, start_cell=start_cell)
    except WorldError as e:
        raise WorldError(f"{text}: {str(e).removeprefix('maze: ')}") from None


# -------------------------------------------------------------------- helpers

def _runs(present: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of True in a 1-D bool array as (first, one past last) index pairs."""
    padded = np.concatenate([[False], np.asarray(present, bool), [False]])
    change = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(change[0::2], change[1::2])]


def _integer(value, name: str, minimum: int, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise WorldError(f"maze: {name} must be an integer, got {value!r}")
    if value < minimum or (maximum is not None and value > maximum):
        upper = f"..{maximum}" if maximum is not None else " or more"
        raise WorldError(f"maze: {name} must be {minimum}{upper}, got {value}")
    return int(value)


def _positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise WorldError(f"maze: {name} must be a number, got {value!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise WorldError(f"maze: {name} must be positive and finite, got {value!r}")
    return v


def _check(seed, rows, cols, loops, start_cell):
    seed = _integer(seed, "seed", 0)
    rows = _integer(rows, "rows", 1, MAX_MAZE_CELLS)
    cols = _integer(cols, "cols", 1, MAX_MAZE_CELLS)
    try:
        loops = float(loops)
    except (TypeError, ValueError):
        raise WorldError(f"maze: loops must be a number in 0..1, got {loops!r}") from None
    if not 0.0 <= loops <= 1.0:
        raise WorldError(f"maze: loops must be a fraction in 0..1, got {loops:g}")
    try:
        sr, sc = start_cell
    except (TypeError, ValueError):
        raise WorldError(f"maze: start_cell must be (row, col), got {start_cell!r}") from None
    sr = _integer(sr, "start_row", 0, rows - 1)
    sc = _integer(sc, "start_col", 0, cols - 1)
    return seed, rows, cols, loops, (sr, sc)

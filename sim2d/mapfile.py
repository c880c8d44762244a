"""Worlds from botlab `.map` occupancy grids.

The `.map` text format (shared/reference/botlab_data_formats.md, section e):
`origin_x origin_y width height meters_per_cell`, then `height` rows of `width` int8 log-odds,
row 0 (the bottom, y = origin_y) first. Log-odds > 0 is occupied, < 0 free, 0 unknown.

A map becomes walls by its obstacle *outlines*: every boundary between an occupied cell and a
non-occupied one is a wall edge, and collinear neighbouring edges merge into one segment. The
outline is exact: a ray cast against these edges hits where a ray traversed through the grid
would first enter an occupied cell. No body per cell is ever made.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .errors import WorldError
from .textfile import read_text
from .world import Grid, Pose, World


def read_map(path: str | Path) -> Grid:
    """Read a botlab `.map` file into a `Grid` (int8 cells, row = y)."""
    path = Path(path)
    text = read_text(path, "map file")
    header, _, body = text.partition("\n")
    fields = header.split()
    if len(fields) != 5:
        raise WorldError(f"{path}:1: expected 'origin_x origin_y width height meters_per_cell', got {header!r}")
    try:
        ox, oy = float(fields[0]), float(fields[1])
        width, height = int(fields[2]), int(fields[3])
        resolution = float(fields[4])
    except ValueError:
        raise WorldError(f"{path}:1: bad header {header!r}: origin and resolution are numbers, sizes integers") from None
    if width <= 0 or height <= 0 or not (resolution > 0 and math.isfinite(resolution)) \
            or not (math.isfinite(ox) and math.isfinite(oy)):
        raise WorldError(f"{path}:1: sizes and resolution must be positive, origin and resolution finite, "
                         f"got {header!r}")
    try:
        values = np.array(body.split(), dtype=np.int64)
    except (ValueError, OverflowError):
        raise WorldError(f"{path}: cells must be integers (int8 log-odds)") from None
    if values.size != width * height:
        raise WorldError(f"{path}: header says {width}x{height} = {width * height} cells, file has {values.size}")
    if values.size and (values.min() < -128 or values.max() > 127):
        raise WorldError(f"{path}: cell values must lie in -128..127 (int8 log-odds)")
    return Grid(cells=values.astype(np.int8).reshape(height, width), origin=(ox, oy), resolution=resolution)


def write_map(grid: Grid, path: str | Path) -> None:
    """Write `grid` in the botlab `.map` text format (lossless round trip with `read_map`)."""
    h, w = grid.cells.shape
    lines = [f"{_number(grid.origin[0])} {_number(grid.origin[1])} {w} {h} {_number(grid.resolution)}"]
    for row in grid.cells:
        lines.append(" ".join(str(int(v)) for v in row) + " ")
    Path(path).write_text("\n".join(lines) + "\n")


def _number(value: float) -> str:
    """Shortest text that reads back as the same float ("-10" for -10.0, as the course writes)."""
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def outline_edges(occupied: np.ndarray, origin: tuple[float, float], resolution: float) -> np.ndarray:
    """The (N, 4) edges `x1, y1, x2, y2` [m] between occupied and free cells of a boolean grid.

    Cells outside the grid count as free, so the grid's border gets outlines too. Runs of
    neighbouring unit edges along the same grid line merge into one segment. Edges are oriented
    like `world.polygon_edges`: the occupied side lies to the left of each edge.
    """
    occ = np.pad(np.asarray(occupied, dtype=bool), 1)
    ox, oy = origin
    r = resolution
    out = []
    # Horizontal grid line y index l lies between cell rows l-1 and l (unpadded indices).
    above, below = occ[1:, 1:-1], occ[:-1, 1:-1]                # (H+1, W)
    for line, s, e in _runs(above & ~below):                    # occupied above: run toward +x
        y = oy + line * r
        out.append(np.column_stack([ox + s * r, np.full(s.shape, y), ox + e * r, np.full(s.shape, y)]))
    for line, s, e in _runs(below & ~above):                    # occupied below: run toward -x
        y = oy + line * r
        out.append(np.column_stack([ox + e * r, np.full(s.shape, y), ox + s * r, np.full(s.shape, y)]))
    # Vertical grid line x index l lies between cell columns l-1 and l.
    right, left = occ[1:-1, 1:].T, occ[1:-1, :-1].T             # (W+1, H)
    for line, s, e in _runs(right & ~left):                     # occupied to the right: run toward -y
        x = ox + line * r
        out.append(np.column_stack([np.full(s.shape, x), oy + e * r, np.full(s.shape, x), oy + s * r]))
    for line, s, e in _runs(left & ~right):                     # occupied to the left: run toward +y
        x = ox + line * r
        out.append(np.column_stack([np.full(s.shape, x), oy + s * r, np.full(s.shape, x), oy + e * r]))
    if not out:
        return np.zeros((0, 4))
    return np.vstack(out)


def _runs(change: np.ndarray):
    """Yield (line index, run starts, run ends) of True runs along each row of `change`."""
    padded = np.pad(change, ((0, 0), (1, 1)))
    d = np.diff(padded.astype(np.int8), axis=1)
    rows_s, cols_s = np.nonzero(d == 1)
    rows_e, cols_e = np.nonzero(d == -1)
    # np.nonzero is row-major, so starts and ends pair up in order.
    for line in np.unique(rows_s):
        sel_s = rows_s == line
        sel_e = rows_e == line
        yield int(line), cols_s[sel_s].astype(np.float64), cols_e[sel_e].astype(np.float64)


def world_from_map(path: str | Path, occupied_threshold: int = 0, start: Pose | None = None) -> World:
    """A world whose walls are the outlines of the cells with log-odds > `occupied_threshold`.

    The start pose defaults to the map origin's SLAM start (0, 0, 0) when that cell is free,
    else the free cell nearest the centre of the free space.
    """
    path = Path(path)
    grid = read_map(path)
    occupied = grid.cells.astype(np.int16) > occupied_threshold
    edges = outline_edges(occupied, grid.origin, grid.resolution)
    if start is None:
        start = _default_start(grid, occupied)
    known = np.argwhere(grid.cells != 0)
    if len(known):
        lo = known.min(axis=0)
        hi = known.max(axis=0) + 1
        ox, oy = grid.origin
        r = grid.resolution
        bounds = (ox + lo[1] * r, oy + lo[0] * r, ox + hi[1] * r, oy + hi[0] * r)
    else:
        h, w = grid.cells.shape
        bounds = (grid.origin[0], grid.origin[1], grid.origin[0] + w * grid.resolution, grid.origin[1] + h * grid.resolution)
    return World(name=path.stem, edges=edges, start=start, bounds=bounds, grid=grid,
                 places={"home": start}, source=str(path),
                 description=f"walls are the outlines of cells with log-odds > {occupied_threshold} in {path.name}")


def _default_start(grid: Grid, occupied: np.ndarray) -> Pose:
    ox, oy = grid.origin
    r = grid.resolution
    h, w = occupied.shape
    c, rr = int((0.0 - ox) / r), int((0.0 - oy) / r)
    if 0 <= rr < h and 0 <= c < w and grid.cells[rr, c] < 0:
        return Pose(0.0, 0.0, 0.0)
    free = np.argwhere(grid.cells < 0)
    if len(free) == 0:
        return Pose(0.0, 0.0, 0.0)
    centre = free.mean(axis=0)
    rr, c = free[np.argmin(((free - centre) ** 2).sum(axis=1))]
    return Pose(ox + (c + 0.5) * r, oy + (rr + 0.5) * r, 0.0)

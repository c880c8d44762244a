"""Measure an arena's walls from a botlab occupancy map and write a sim2d YAML world.

Developer tool, not part of the package (nothing imports it). It turns one of the course's
SLAM-built ``.map`` grids into a few tens of straight walls, so that the simulator's built-in
worlds have the course's real geometry without shipping the map. Run from the repository root::

    .venv/bin/python tools/measure_arena.py ../shared/data/botlab/arenas/drive_maze.map \
        --name drive_maze --out sim2d/worlds/drive_maze.yaml --picture /tmp/drive_maze_fit.png \
        --route "1.75,0.05 1.25,-0.55 1.2,-1.2 -0.1,-1.35 1.2,-1.2 1.25,-0.55 1.75,0.05" \
        --description "..."

    .venv/bin/python tools/measure_arena.py ../shared/data/botlab/arenas/drive_square.map \
        --name drive_square --out sim2d/worlds/drive_square.yaml \
        --picture /tmp/drive_square_fit.png --weak 25 --square 1.0 --description "..."

(the exact command that made a world file is in that file's header). Look at the picture: the
map in gray (free light, unknown mid, occupied dark), the walls in colour (the outer boundary
red, closures over-drawn yellow), strong cells the walls do not explain circled red, the route
in blue.

Map format: first line ``origin_x origin_y width height meters_per_cell``, then ``height`` rows
of ``width`` int8 log-odds, bottom row (y index 0) first; > 0 occupied, < 0 free, 0 unknown.
Cell (c, r) covers x in [origin_x + c*res, +res), y in [origin_y + r*res, +res).

Method (distances in cells unless stated):

1. Cells with log-odds >= ``--threshold`` (64) are *strong*; weaker hits are mostly speckle.
   Strong cells are grouped into 8-connected components after a 3x3 dilation, and components
   with fewer than ``--min-cells`` strong cells are dropped as speckle. With ``--weak T``, cells
   >= T that continue a strong component (more than 2 cells from any strong cell, so not the
   fringe along a wall) are fitted too: walls the lidar saw only weakly.
2. Straight pieces are extracted one at a time: the 60 strongest distinct Hough peaks (0.5 deg,
   1 cell) of the remaining cells are each refined (inliers within ``TOL`` of the line, split
   into runs at gaps over ``MAX_GAP``, total-least-squares refit); a run whose piece would run
   through the middle of a free cell (log-odds < ``FREE_FIT``) is split there and refitted.
   The best-supported run becomes a piece and its cells are removed, until no run of
   ``MIN_RUN`` cells is left; pieces then grow over cells left just beyond their ends. SLAM
   drift makes long walls slightly stepped: each step is its own piece. Pieces whose cells all
   lie within ``PRUNE_TOL`` of other pieces (a wall drawn twice side by side) are dropped.
3. Pieces are joined into a wall graph (see `build_walls`): ends meet at the intersection of
   their lines (corners), parallel steps get a short jog, junctions drawn twice are linked, a
   free end near another wall is grown onto it (T junction); all within ``--join`` [m]. Larger
   gaps between inner walls are kept: they are the maze's openings. The outer boundary is
   closed: free ends on the walls' convex hull are joined pairwise (at a corner, straight, or
   along the cheapest path round clearly free cells); the arena is walled all round, the lidar
   leaks through its gaps. The graph is made planar and its outer face, walked once round,
   is written as one closed polyline; the other walls as polylines and segments.
4. Checks printed (and summarised in the YAML header): distance from every strong cell to the
   nearest wall centreline (mean, 95th percentile, count farther than 2 cells); clearly free
   cells (log-odds < -50) that wall centrelines cross; the start's clearance; and for every
   straight leg of the route (``--route`` points, or the course's square with ``--square``,
   shifted when it does not fit) its clearance from the wall surfaces (centreline distance
   minus half the wall thickness), which must be at least ``--clearance`` [m].

The wall thickness is measured (strong cells explained per metre of wall x cell area, median
over walls of 0.3 m or more) unless ``--thickness`` is given.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

FREE_CLEAR = -50  # log-odds below which a cell is "clearly free" (the report)
FREE_FIT = -20  # a fitted piece may not run through the middle of a cell freer than this
TOL = 0.75  # inlier half-width of a wall line [cells]
MAX_GAP = 3.0  # a run of inliers breaks at a gap longer than this [cells]
MIN_RUN = 3  # fewest cells that make a wall piece
PARALLEL_DEG = 25.0  # pieces closer than this in direction are "parallel"
PRUNE_TOL = 2.0  # a piece whose cells are all this close to other pieces is dropped [cells]
NEAR_HULL = 0.2  # free wall ends this close to the walls' convex hull are on the boundary [m]


# ----------------------------------------------------------------------------- map


@dataclass
class GridMap:
    cells: np.ndarray  # (H, W) int16 log-odds, row = y
    origin: tuple[float, float]
    res: float

    def to_world(self, pts_cells: np.ndarray) -> np.ndarray:
        """Cell coordinates (col, row as floats, cell centre = +0.5) -> metres."""
        return np.asarray(pts_cells, float) * self.res + np.array(self.origin)

    def to_cells(self, pts_world: np.ndarray) -> np.ndarray:
        return (np.asarray(pts_world, float) - np.array(self.origin)) / self.res

    def value_at(self, pts_world: np.ndarray) -> np.ndarray:
        c = np.floor(self.to_cells(pts_world)).astype(int)
        h, w = self.cells.shape
        ok = (c[:, 0] >= 0) & (c[:, 0] < w) & (c[:, 1] >= 0) & (c[:, 1] < h)
        out = np.zeros(len(c), dtype=int)
        out[ok] = self.cells[c[ok, 1], c[ok, 0]]
        return out


def load_map(path: Path) -> GridMap:
    with open(path) as f:
        header = f.readline().split()
        ox, oy = float(header[0]), float(header[1])
        width, height, res = int(header[2]), int(header[3]), float(header[4])
        values = np.array(f.read().split(), dtype=np.int16)
    if values.size != width * height:
        raise SystemExit(f"{path}: expected {width * height} cells, got {values.size}")
    return GridMap(values.reshape(height, width), (ox, oy), res)


# ----------------------------------------------------------------------------- geometry


def point_segment_distance(points: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """(N, M) distances from (N, 2) points to (M, 4) segments x1, y1, x2, y2."""
    p = np.asarray(points, float)[:, None, :]
    a = segs[None, :, 0:2]
    d = segs[None, :, 2:4] - a
    dd = np.maximum((d * d).sum(-1), 1e-12)
    t = np.clip(((p - a) * d).sum(-1) / dd, 0.0, 1.0)
    q = a + t[..., None] * d
    return np.hypot(*(p - q).transpose(2, 0, 1))


def segment_segment_distance(s: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Distances from one segment s (4,) to (M, 4) segments (0 where they cross)."""
    a, b = s[0:2], s[2:4]
    d = np.minimum(point_segment_distance(np.array([a, b]), segs).min(0),
                   point_segment_distance(segs[:, 0:2], s[None]).ravel())
    d = np.minimum(d, point_segment_distance(segs[:, 2:4], s[None]).ravel())

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                       - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    c, e = segs[:, 0:2], segs[:, 2:4]
    cross = (orient(a, b, c) * orient(a, b, e) < 0) & (orient(c, e, a) * orient(c, e, b) < 0)
    d[cross] = 0.0
    return d


def line_intersection(p, u, q, v):
    """Intersection of the lines p + s u and q + t v, or None when parallel."""
    den = u[0] * v[1] - u[1] * v[0]
    if abs(den) < 1e-9:
        return None
    w = q - p
    s = (w[0] * v[1] - w[1] * v[0]) / den
    return p + s * u


def unit(v):
    v = np.asarray(v, float)
    return v / max(float(np.hypot(*v)), 1e-12)


# ----------------------------------------------------------------------------- extraction


def strong_cells(grid: GridMap, threshold: int, min_cells: int):
    """Strong cells (N, 2) as cell-centre coordinates, and the ones kept after despeckling."""
    strong = grid.cells >= threshold
    joined = cv2.dilate(strong.astype(np.uint8), np.ones((3, 3), np.uint8))
    n, labels = cv2.connectedComponents(joined, connectivity=8)
    counts = np.bincount(labels[strong], minlength=n)
    keep_label = counts >= min_cells
    keep_label[0] = False
    rows, cols = np.nonzero(strong)
    pts = np.column_stack([cols + 0.5, rows + 0.5])
    kept = keep_label[labels[rows, cols]]
    return pts, kept


def weak_cells(grid: GridMap, threshold: int, weak: int, min_cells: int) -> np.ndarray:
    """Cells (N, 2) with weak <= log-odds < threshold that continue a wall where it was seen
    only weakly: connected (after a 3x3 dilation) to a component with >= min_cells strong cells,
    and more than 2 cells from any strong cell (the fringe along strong walls is left out)."""
    strong = grid.cells >= threshold
    some = grid.cells >= weak
    joined = cv2.dilate(some.astype(np.uint8), np.ones((3, 3), np.uint8))
    n, labels = cv2.connectedComponents(joined, connectivity=8)
    counts = np.bincount(labels[strong], minlength=n)
    keep_label = counts >= min_cells
    keep_label[0] = False
    far = cv2.distanceTransform((~strong).astype(np.uint8), cv2.DIST_L2, 5) > 2.0
    sel = some & ~strong & far & keep_label[labels]
    rows, cols = np.nonzero(sel)
    return np.column_stack([cols + 0.5, rows + 0.5])


def line_candidates(pts: np.ndarray, count: int):
    """Up to `count` distinct Hough peaks over (N, 2) points, strongest first:
    [(normal angle, rho, votes)]; peaks within 3 deg and 2 cells of a stronger one are dropped."""
    cands = []
    for th in np.deg2rad(np.arange(0.0, 180.0, 0.5)):
        rho = pts[:, 0] * math.cos(th) + pts[:, 1] * math.sin(th)
        lo = math.floor(rho.min()) - 2
        hist = np.bincount(np.floor(rho - lo).astype(int))
        win = np.convolve(hist, np.ones(3, int), mode="same")
        padded = np.r_[0, win, 0]
        peak = (win >= MIN_RUN) & (win >= padded[:-2]) & (win >= padded[2:])
        for k in np.nonzero(peak)[0]:
            cands.append((int(win[k]), th, lo + k + 0.5))
    cands.sort(key=lambda c: -c[0])
    out = []
    for v, th, rho in cands:
        dup = False
        for _, th2, rho2 in out:
            dth = abs(th - th2)
            if min(dth, math.pi - dth) <= math.radians(3.0):
                r2 = rho2 if dth <= math.pi / 2 else -rho2
                if abs(rho - r2) <= 2.0:
                    dup = True
                    break
        if not dup:
            out.append((v, th, rho))
            if len(out) >= count:
                break
    return [(th, rho, v) for v, th, rho in out]


def refine_line(pts: np.ndarray, th: float, rho: float):
    """Best-supported run of inliers of a line, refitted by TLS: (centre, direction, run idx)."""
    n = np.array([math.cos(th), math.sin(th)])
    c = n * rho
    run = np.zeros(0, int)
    for _ in range(4):
        d = np.array([-n[1], n[0]])
        inl = np.nonzero(np.abs((pts - c) @ n) <= TOL)[0]
        if len(inl) < 2:
            return c, d, np.zeros(0, int)
        run = inl[longest_run((pts[inl] - c) @ d, MAX_GAP)]
        if len(run) < 2:
            return c, d, run
        p = pts[run]
        c = p.mean(0)
        _, _, vt = np.linalg.svd(p - c)
        d = vt[0]
        n = np.array([-d[1], d[0]])
    return c, d, run


def longest_run(t: np.ndarray, max_gap: float) -> np.ndarray:
    """Indices (into t) of the most populous run of sorted t without a gap > max_gap."""
    order = np.argsort(t)
    ts = t[order]
    breaks = np.nonzero(np.diff(ts) > max_gap)[0]
    starts = np.r_[0, breaks + 1]
    ends = np.r_[breaks + 1, len(ts)]
    k = int(np.argmax(ends - starts))
    return order[starts[k]:ends[k]]


def free_cells_crossed(cells: np.ndarray, a: np.ndarray, b: np.ndarray,
                       limit: int = FREE_CLEAR) -> np.ndarray:
    """Positions t (cells from a, along a->b) of the free cells (log-odds < limit) whose central half
    (within 0.25 cell of the centre, either axis) the segment a-b (cell coordinates) runs
    through. Grazing a free cell next to a wall does not count."""
    length = float(np.hypot(*(b - a)))
    n = max(2, int(length / 0.05) + 1)
    t = np.linspace(0.0, length, n)
    p = a[None] + t[:, None] * unit(b - a)[None]
    ij = np.floor(p).astype(int)
    deep = (np.abs(p - ij - 0.5) <= 0.25).all(1)
    h, w = cells.shape
    ok = deep & (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    free = np.zeros(n, bool)
    free[ok] = cells[ij[ok, 1], ij[ok, 0]] < limit
    if not free.any():
        return np.zeros(0)
    key = ij[:, 0] * 100003 + ij[:, 1]
    return np.array([float(t[free & (key == k)].mean()) for k in np.unique(key[free])])


def tls(p: np.ndarray):
    """Centre and unit direction of the total-least-squares line through (N, 2) points."""
    c = p.mean(0)
    _, _, vt = np.linalg.svd(p - c)
    return c, vt[0]


def clean_run(cells: np.ndarray, pts: np.ndarray, run: np.ndarray, depth: int = 0):
    """The best part of a run whose fitted segment crosses no clearly free cell: the run is
    split at the free cells it crosses and each part refitted. Returns (c, d, run) or None."""
    if len(run) < MIN_RUN:
        return None
    c, d = tls(pts[run])
    t = (pts[run] - c) @ d
    a, b = c + d * (t.min() - 0.5), c + d * (t.max() + 0.5)
    crossed = free_cells_crossed(cells, a, b, FREE_FIT)
    if len(crossed) == 0:
        return c, d, run
    if depth > 6:
        return None
    cut = t.min() - 0.5 + crossed[len(crossed) // 2]
    best = None
    for part in (run[t < cut], run[t > cut]):
        got = clean_run(cells, pts, part, depth + 1)
        if got is not None and (best is None or len(got[2]) > len(best[2])):
            best = got
    return best


def extract_segments(cells: np.ndarray, pts: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """Wall pieces (a, b, support) in cell coordinates from strong cell centres."""
    remaining = pts.copy()
    pieces = []
    while len(remaining) >= MIN_RUN:
        best = None
        for th, rho, _ in line_candidates(remaining, 60):
            _, _, run = refine_line(remaining, th, rho)
            got = clean_run(cells, remaining, run)
            if got is not None:
                c, d, run = got
                t = (remaining[run] - c) @ d
                key = (len(run), t.max() - t.min())
                if best is None or key > best[0]:
                    best = (key, c, d, run)
        if best is None:
            break
        _, c, d, run = best
        n = np.array([-d[1], d[0]])
        t = (remaining[run] - c) @ d
        a = c + d * (t.min() - 0.5)
        b = c + d * (t.max() + 0.5)
        pieces.append((a, b, len(run)))
        # remove the explained cells (a little wider than the inlier band)
        tt = (remaining - c) @ d
        off = (remaining - c) @ n
        gone = (np.abs(off) <= TOL + 0.6) & (tt >= t.min() - 0.3) & (tt <= t.max() + 0.3)
        gone[run] = True
        remaining = remaining[~gone]
    # grow pieces over the cells left just beyond their ends (a wall end seen weakly)
    grown = True
    while grown and len(remaining):
        grown = False
        for k, (a, b, support) in enumerate(pieces):
            d = unit(b - a)
            n = np.array([-d[1], d[0]])
            t = (remaining - a) @ d
            off = (remaining - a) @ n
            length = float(np.hypot(*(b - a)))
            near = np.abs(off) <= TOL + 0.75
            before = near & (t < 0) & (t >= -3.0)
            after = near & (t > length) & (t <= length + 3.0)
            if before.any() or after.any():
                a0 = a
                if before.any():
                    a = a0 + d * (float(t[before].min()) - 0.5)
                if after.any():
                    b = a0 + d * (float(t[after].max()) + 0.5)
                pieces[k] = (a, b, support + int(before.sum() + after.sum()))
                remaining = remaining[~(before | after)]
                grown = True
    return pieces


# ----------------------------------------------------------------------------- topology


class Walls:
    """Wall pieces as a graph: nodes are points [m], edges join two nodes."""

    def __init__(self):
        self.nodes: list[np.ndarray] = []
        self.edges: list[list[int]] = []  # [i, j]
        self.kind: list[str] = []  # "fit", "link", "close"

    def add_node(self, p) -> int:
        self.nodes.append(np.asarray(p, float))
        return len(self.nodes) - 1

    def add_edge(self, i, j, kind) -> None:
        if i != j:
            self.edges.append([i, j])
            self.kind.append(kind)

    def degree(self) -> np.ndarray:
        deg = np.zeros(len(self.nodes), int)
        for i, j in self.edges:
            deg[i] += 1
            deg[j] += 1
        return deg

    def merge(self, keep: int, drop: int) -> None:
        for e in self.edges:
            e[0] = keep if e[0] == drop else e[0]
            e[1] = keep if e[1] == drop else e[1]
        keep_edges = [k for k, e in enumerate(self.edges) if e[0] != e[1]]
        self.edges = [self.edges[k] for k in keep_edges]
        self.kind = [self.kind[k] for k in keep_edges]

    def segments(self) -> np.ndarray:
        return np.array([np.r_[self.nodes[i], self.nodes[j]] for i, j in self.edges]).reshape(-1, 4)

    def direction_at(self, node: int) -> np.ndarray:
        """Unit direction pointing out of a degree-1 node along its edge."""
        for i, j in self.edges:
            if i == node:
                return unit(self.nodes[i] - self.nodes[j])
            if j == node:
                return unit(self.nodes[j] - self.nodes[i])
        raise ValueError(node)

    def other_end(self, node: int) -> int:
        for i, j in self.edges:
            if i == node:
                return j
            if j == node:
                return i
        raise ValueError(node)

    def chains(self, subset=None, through=False) -> list[tuple[list[int], bool]]:
        """Edges (all, or the indices in `subset`) as chains of node ids: (nodes, closed).
        Chains break at nodes of degree != 2 (counted within the subset); with `through`,
        a chain goes on through a junction along its straightest unused edge."""
        subset = range(len(self.edges)) if subset is None else subset
        deg = np.zeros(len(self.nodes), int)
        adj: dict[int, list[int]] = {}
        for k in subset:
            i, j = self.edges[k]
            deg[i] += 1
            deg[j] += 1
            adj.setdefault(i, []).append(k)
            adj.setdefault(j, []).append(k)
        used = {k: False for k in subset}
        out = []

        def walk(start, k):
            seq = [start]
            node = start
            while True:
                used[k] = True
                i, j = self.edges[k]
                prev, node = node, (j if i == node else i)
                seq.append(node)
                if deg[node] != 2 and not through:
                    return seq, False
                nxt = [e for e in adj[node] if not used[e]]
                if not nxt:
                    return seq, seq[0] == seq[-1]
                here = unit(self.nodes[node] - self.nodes[prev])

                def turn(e):
                    a, b = self.edges[e]
                    other = b if a == node else a
                    return -float(here @ unit(self.nodes[other] - self.nodes[node]))

                k = min(nxt, key=turn)

        starts = sorted((n for n in adj if deg[n] != 2), key=lambda n: deg[n])
        for n in starts:
            for k in adj[n]:
                if not used[k]:
                    out.append(walk(n, k))
        for k in subset:
            if not used[k]:
                out.append(walk(self.edges[k][0], k))
        return out

    def chain_edges(self, nodes: list[int]) -> list[int]:
        out = []
        for a, b in zip(nodes[:-1], nodes[1:]):
            out.append(next(k for k, e in enumerate(self.edges) if sorted(e) == sorted([a, b])))
        return out

    def outer_ring(self) -> list[int] | None:
        """Node ids of the outer face of the (planar) wall graph, walked once around, or None
        when the walk does not come back to its start edge. Walls that hang off the ring on its
        outside are walked out and back and are left out of the ring."""
        adj: dict[int, list[int]] = {}
        for i, j in self.edges:
            adj.setdefault(i, []).append(j)
            adj.setdefault(j, []).append(i)
        if not adj:
            return None
        pts = self.nodes
        start = min(adj, key=lambda n: (pts[n][0], pts[n][1]))

        def ang(a, b):
            d = pts[b] - pts[a]
            return math.atan2(d[1], d[0])

        # arrive at the leftmost node "from the left", then always take the sharpest right turn
        # (the first neighbour counter-clockwise from the way back): the walk goes round the
        # walls counter-clockwise with the outside on its right (needs a planar graph)
        prev_dir = math.pi
        walk = [start]
        node, back = start, prev_dir
        first_edge = None
        for _ in range(4 * len(self.edges) + 4):
            best, best_turn = None, None
            for nb in adj[node]:
                turn = (ang(node, nb) - back) % (2 * math.pi)
                if turn < 1e-9:
                    turn = 2 * math.pi  # going straight back is the last resort
                if best_turn is None or turn < best_turn:
                    best, best_turn = nb, turn
            edge = (node, best)
            if first_edge is None:
                first_edge = edge
            elif edge == first_edge:
                walk.pop()
                # drop out-and-back spurs (cyclic): ... a b a ... -> ... a ...
                changed = True
                while changed and len(walk) > 2:
                    changed = False
                    m = len(walk)
                    for k in range(m):
                        if walk[(k - 1) % m] == walk[(k + 1) % m]:
                            for i in sorted({k, (k + 1) % m}, reverse=True):
                                del walk[i]
                            changed = True
                            break
                return walk + [walk[0]]
            back = ang(best, node)
            node = best
            walk.append(node)
        return None


def _angle(u, v) -> float:
    """Angle between two undirected directions [deg], 0..90."""
    return math.degrees(math.acos(min(1.0, abs(float(u @ v)))))


def _hops(w: Walls, a: int, b: int, limit: int) -> int:
    """Graph distance from node a to b in edges, or limit + 1 when farther."""
    frontier, seen = {a}, {a}
    for hop in range(1, limit + 1):
        nxt = set()
        for i, j in w.edges:
            if i in frontier and j not in seen:
                nxt.add(j)
            if j in frontier and i not in seen:
                nxt.add(i)
        if b in nxt:
            return hop
        seen |= nxt
        frontier = nxt
    return limit + 1


def build_walls(pieces_m: list[tuple[np.ndarray, np.ndarray]], join: float) -> Walls:
    """Join fitted pieces [m] into a connected wall graph.

    1. Corners and steps: two piece ends meet at the intersection of their lines when each
       needs to grow by at most 2 x `join` (or shrink by at most `join`) to get there; nearly
       parallel ends closer than `join` (a step of a SLAM-drifted wall) get a short connecting
       wall. Cheapest joins first; each end joins once.
    2. Junctions closer than `join` to each other that are not already neighbours are linked
       (a corner drawn twice by SLAM drift).
    3. T junctions: a free end is grown or cut along its own line onto a wall crossing within
       `join`, or linked to a junction within `join`.
    """
    w = Walls()
    for a, b in pieces_m:
        w.add_edge(w.add_node(a), w.add_node(b), "fit")
    n_ends = len(w.nodes)
    lengths = [float(np.hypot(*(b - a))) for a, b in pieces_m]

    def outward(i):  # direction from the piece's other end through end i
        a, b = pieces_m[i // 2]
        return unit(b - a) if i % 2 else unit(a - b)

    # 1. corners and steps
    cands = []
    for i in range(n_ends):
        for j in range(i + 1, n_ends):
            if i // 2 == j // 2:
                continue
            e, f, ue, uf = w.nodes[i], w.nodes[j], outward(i), outward(j)
            if _angle(ue, uf) >= PARALLEL_DEG:
                x = line_intersection(e, ue, f, uf)
                se, sf = float((x - e) @ ue), float((x - f) @ uf)
                if (-min(join, lengths[i // 2] / 2) <= se <= 2 * join
                        and -min(join, lengths[j // 2] / 2) <= sf <= 2 * join):
                    cands.append((abs(se) + abs(sf), i, j, x))
            else:
                dist = float(np.hypot(*(e - f)))
                if dist > join or float(ue @ uf) > 0:
                    continue  # too far, or not facing each other (both ends point the same way)
                # a step continues the wall; a parallel piece alongside (overlapping) does not
                ai, bi = pieces_m[i // 2]
                aj, bj = pieces_m[j // 2]
                ti = sorted([float(ai @ ue), float(bi @ ue)])
                tj = sorted([float(aj @ ue), float(bj @ ue)])
                overlap = min(ti[1], tj[1]) - max(ti[0], tj[0])
                if overlap <= 0.5 * min(lengths[i // 2], lengths[j // 2]):
                    # overlapping steps are cut back to the middle of the overlap, so the
                    # connecting wall is a short jog instead of a Z
                    t_mid = (min(ti[1], tj[1]) + max(ti[0], tj[0])) / 2 if overlap > 0 else None
                    cands.append((dist, i, j, t_mid))
    used: set[int] = set()
    paired: set[tuple[int, int]] = set()
    alias = list(range(n_ends))
    for _cost, i, j, x in sorted(cands, key=lambda c: c[0]):
        pair = (i // 2, j // 2)
        if i in used or j in used or pair in paired:
            continue
        used |= {i, j}
        paired.add(pair)
        if x is None or np.ndim(x) == 0:
            if x is not None:  # cut overlapping steps back to the middle of the overlap
                ue, uf = outward(i), outward(j)
                w.nodes[i] = w.nodes[i] + ue * (x - float(w.nodes[i] @ ue))
                w.nodes[j] = w.nodes[j] + uf * (x - float(w.nodes[j] @ ue)) / float(uf @ ue)
            w.add_edge(i, j, "link")
        else:
            w.nodes[i] = x
            w.merge(i, j)
            alias[j] = i

    # 2. junctions drawn twice
    deg = w.degree()
    live = sorted({n for e in w.edges for n in e})
    junctions = [n for n in live if deg[n] >= 2]
    close_pairs = sorted((float(np.hypot(*(w.nodes[a] - w.nodes[b]))), a, b)
                         for k, a in enumerate(junctions) for b in junctions[k + 1:])
    for dist, a, b in close_pairs:
        if dist <= join and _hops(w, a, b, 3) > 3:
            w.add_edge(a, b, "link")

    # 3. T junctions
    for n in live:
        if w.degree()[n] != 1:
            continue
        p, u = w.nodes[n], w.direction_at(n)
        best = None
        for k, (i, j) in enumerate(w.edges):
            if n in (i, j) or w.other_end(n) in (i, j):
                continue
            a, b = w.nodes[i], w.nodes[j]
            if np.hypot(*(b - a)) < 1e-9 or _angle(u, unit(b - a)) < PARALLEL_DEG:
                continue
            x = line_intersection(p, u, a, unit(b - a))
            if x is None:
                continue
            s_ = float((x - p) @ u)
            t = float((x - a) @ (b - a)) / max(float((b - a) @ (b - a)), 1e-12)
            if 0.0 <= t <= 1.0 and -join <= s_ <= join and (best is None or abs(s_) < best[0]):
                best = (abs(s_), k, x)
        if best is not None:
            _, k, x = best
            i, j = w.edges[k]
            kind = w.kind[k]
            del w.edges[k]
            del w.kind[k]
            w.nodes[n] = x
            w.add_edge(i, n, kind)
            w.add_edge(n, j, kind)
            continue
        deg = w.degree()
        near = [(float(np.hypot(*(w.nodes[m] - p))), m) for m in live
                if m != n and deg[m] >= 2 and _hops(w, n, m, 2) > 2]
        near = [c for c in near if c[0] <= join]
        if near:
            w.add_edge(n, min(near)[1], "link")
    return w


def route_closure(grid: GridMap, e: np.ndarray, f: np.ndarray) -> list[np.ndarray] | None:
    """A wall from e to f [m] that avoids clearly free cells: the cheapest 8-connected cell path
    (occupied cells cheapest, then unknown, then weakly free; clearly free cells barred),
    simplified to a few straight pieces that still cross no clearly free cell."""
    import heapq

    ce, cf = np.floor(grid.to_cells(e)).astype(int), np.floor(grid.to_cells(f)).astype(int)
    pad = 10
    lo = np.minimum(ce, cf) - pad
    hi = np.maximum(ce, cf) + pad + 1
    sub = grid.cells[lo[1]:hi[1], lo[0]:hi[0]]
    cost = np.where(sub > 0, 1.0, np.where(sub == 0, 2.0, 4.0))
    cost[sub < FREE_CLEAR] = np.inf
    start, goal = (ce[1] - lo[1], ce[0] - lo[0]), (cf[1] - lo[1], cf[0] - lo[0])
    cost[start] = cost[goal] = 1.0
    dist = np.full(cost.shape, np.inf)
    prev: dict[tuple[int, int], tuple[int, int]] = {}
    dist[start] = 0.0
    heap = [(0.0, start)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == goal:
            break
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr or dc) and 0 <= rr < cost.shape[0] and 0 <= cc < cost.shape[1]:
                    nd = d + cost[rr, cc] * math.hypot(dr, dc)
                    if nd < dist[rr, cc]:
                        dist[rr, cc] = nd
                        prev[(rr, cc)] = (r, c)
                        heapq.heappush(heap, (nd, (rr, cc)))
    if not math.isfinite(dist[goal]):
        return None
    path = [goal]
    while path[-1] != start:
        path.append(prev[path[-1]])
    path.reverse()
    cells_xy = np.array([[c + lo[0] + 0.5, r + lo[1] + 0.5] for r, c in path], float)
    cells_xy[0], cells_xy[-1] = grid.to_cells(e), grid.to_cells(f)
    # pull the path taut: from each vertex jump to the farthest path point in clear view
    out = [0]
    while out[-1] < len(cells_xy) - 1:
        k = out[-1]
        nxt = k + 1
        for m in range(len(cells_xy) - 1, k + 1, -1):
            if len(free_cells_crossed(grid.cells, cells_xy[k], cells_xy[m])) == 0:
                nxt = m
                break
        out.append(nxt)
    return [grid.to_world(cells_xy[k]) for k in out]


def close_outer(w: Walls, grid: GridMap, max_gap: float, near: float) -> list[str]:
    """Close the arena's outer boundary: join free wall ends that lie on the convex hull of the
    walls, nearest pairs first. A closure must bridge open space (not run alongside a wall);
    it is made at the corner where the two walls' lines meet, or straight, or - when those
    would cross clearly free cells - along the cheapest path around them."""
    notes = []
    pts = np.array(w.nodes, np.float32)
    used = sorted({n for e in w.edges for n in e})
    hull = cv2.convexHull(pts[used])

    def hull_dist(p):
        return abs(cv2.pointPolygonTest(hull, (float(p[0]), float(p[1])), True))

    def crosses_free(a, b):
        return len(free_cells_crossed(grid.cells, grid.to_cells(a), grid.to_cells(b))) > 0

    rejected: set[tuple[int, int]] = set()
    while True:
        deg = w.degree()
        free = [n for n in range(len(w.nodes)) if deg[n] == 1 and hull_dist(w.nodes[n]) <= near]
        best = None
        for e in free:
            for f in free:
                if e < f and w.other_end(e) != f and (e, f) not in rejected:
                    dist = float(np.hypot(*(w.nodes[e] - w.nodes[f])))
                    mid = (w.nodes[e] + w.nodes[f]) / 2
                    if dist <= max_gap and hull_dist(mid) <= near and (best is None or dist < best[0]):
                        best = (dist, e, f)
        if best is None:
            if free:
                notes.append(f"{len(free)} free wall ends left near the outer boundary "
                             "(pieces alongside other walls)")
            return notes
        dist, e, f = best
        pe, pf = w.nodes[e].copy(), w.nodes[f].copy()
        others = np.array([np.r_[w.nodes[i], w.nodes[j]] for i, j in w.edges
                           if not ({i, j} & {e, f})]).reshape(-1, 4)
        mid = (pe + pf) / 2
        if len(others) and point_segment_distance(mid[None], others).min() < 2 * grid.res:
            rejected.add((e, f))  # would run alongside an existing wall
            continue
        ue, uf = w.direction_at(e), w.direction_at(f)
        x = line_intersection(pe, ue, pf, uf) if _angle(ue, uf) >= PARALLEL_DEG else None
        ahead = x is not None and (x - pe) @ ue > -0.05 and (x - pf) @ uf > -0.05
        if (ahead and max(np.hypot(*(x - pe)), np.hypot(*(x - pf))) <= max_gap
                and not crosses_free(pe, x) and not crosses_free(pf, x)):
            notes.append(f"closed a {dist:.2f} m gap in the outer boundary at the corner "
                         f"({x[0]:.2f}, {x[1]:.2f})")
            w.nodes[e] = x
            w.merge(e, f)
        elif not crosses_free(pe, pf):
            notes.append(f"closed a {dist:.2f} m gap in the outer boundary between "
                         f"({pe[0]:.2f}, {pe[1]:.2f}) and ({pf[0]:.2f}, {pf[1]:.2f})")
            w.add_edge(e, f, "close")
        else:
            path = route_closure(grid, pe, pf)
            how = f"around free cells, in {len(path) - 1} pieces" if path else \
                "straight, across clearly free cells (the map shows no wall there: check it)"
            path = path or [pe, pf]
            notes.append(f"closed a {dist:.2f} m gap in the outer boundary between "
                         f"({pe[0]:.2f}, {pe[1]:.2f}) and ({pf[0]:.2f}, {pf[1]:.2f}) {how}")
            prev_node = e
            for q in path[1:-1]:
                n = w.add_node(q)
                w.add_edge(prev_node, n, "close")
                prev_node = n
            w.add_edge(prev_node, f, "close")


def prune_pieces(pts: np.ndarray, pieces: list[tuple[np.ndarray, np.ndarray]], tol: float):
    """Drop pieces (shortest first) whose cells are all within tol of other pieces: a wall
    seen twice side by side by a drifting SLAM, or a corner fragment."""
    keep = list(range(len(pieces)))
    segs = np.array([np.r_[a, b] for a, b in pieces]).reshape(-1, 4)
    dist = point_segment_distance(pts, segs)
    order = sorted(keep, key=lambda k: float(np.hypot(*(segs[k, 2:] - segs[k, :2]))))
    for k in order:
        rest = [m for m in keep if m != k]
        if not rest:
            break
        mine = dist[:, k] <= tol
        if mine.any() and (dist[mine][:, rest].min(1) <= tol).all():
            keep = rest
    return [pieces[k] for k in keep]


def simplify(w: Walls, grid: GridMap, tol: float) -> None:
    """Drop degree-2 nodes whose removal moves the wall by less than tol [m] (collinear joins)
    and does not make the wall cross more clearly free cells."""

    def crossed(p, q):
        return len(free_cells_crossed(grid.cells, grid.to_cells(p), grid.to_cells(q)))

    changed = True
    while changed:
        changed = False
        deg = w.degree()
        for n in range(len(w.nodes)):
            if deg[n] != 2:
                continue
            ks = [k for k, e in enumerate(w.edges) if n in e]
            if len(ks) != 2:
                continue
            a = [x for x in w.edges[ks[0]] if x != n][0]
            b = [x for x in w.edges[ks[1]] if x != n][0]
            if a == b:
                continue
            seg = np.r_[w.nodes[a], w.nodes[b]][None]
            if (w.kind[ks[0]] == w.kind[ks[1]]
                    and point_segment_distance(w.nodes[n][None], seg)[0, 0] < tol
                    and crossed(w.nodes[a], w.nodes[b])
                    <= crossed(w.nodes[a], w.nodes[n]) + crossed(w.nodes[n], w.nodes[b])):
                kind = w.kind[ks[0]]
                for k in sorted(ks, reverse=True):
                    del w.edges[k]
                    del w.kind[k]
                w.add_edge(a, b, kind)
                changed = True
                break


def planarize(w: Walls) -> int:
    """Split edges where they cross (overlapping pieces, step links), so that the graph is
    planar and its outer face can be walked. Returns the number of crossings split."""
    count = 0
    changed = True
    while changed:
        changed = False
        for k in range(len(w.edges)):
            i, j = w.edges[k]
            a, b = w.nodes[i], w.nodes[j]
            for m in range(k + 1, len(w.edges)):
                p, q = w.edges[m]
                if len({i, j, p, q}) < 4:
                    continue
                c, d = w.nodes[p], w.nodes[q]
                x = line_intersection(a, b - a, c, d - c)
                if x is None:
                    continue
                s_ = float((x - a) @ (b - a)) / float((b - a) @ (b - a))
                t_ = float((x - c) @ (d - c)) / float((d - c) @ (d - c))
                if 1e-6 < s_ < 1 - 1e-6 and 1e-6 < t_ < 1 - 1e-6:
                    n = w.add_node(x)
                    kinds = (w.kind[k], w.kind[m])
                    for idx in (m, k):
                        del w.edges[idx]
                        del w.kind[idx]
                    w.add_edge(i, n, kinds[0])
                    w.add_edge(n, j, kinds[0])
                    w.add_edge(p, n, kinds[1])
                    w.add_edge(n, q, kinds[1])
                    count += 1
                    changed = True
                    break
            if changed:
                break
    return count


def wall_entries(w: Walls) -> list[tuple[list[np.ndarray], bool]]:
    """The walls as YAML entries (points, closed): the outer boundary first, as one closed ring,
    then the inner walls as chains, longest first."""
    ring = w.outer_ring()
    entries = []
    rest = list(range(len(w.edges)))
    if ring is not None and len(ring) > 3:
        ring_edges = set(w.chain_edges(ring))
        entries.append(([w.nodes[n] for n in ring], True))
        rest = [k for k in rest if k not in ring_edges]
    inner = w.chains(rest, through=True)
    inner.sort(key=lambda ch: -sum(np.hypot(*(w.nodes[a] - w.nodes[b]))
                                   for a, b in zip(ch[0][:-1], ch[0][1:])))
    entries += [([w.nodes[n] for n in nodes], closed) for nodes, closed in inner]
    return entries


# ----------------------------------------------------------------------------- checks


def fit_report(grid: GridMap, pts_cells: np.ndarray, segs: np.ndarray) -> dict:
    pts = grid.to_world(pts_cells)
    dist = point_segment_distance(pts, segs).min(1)
    return {
        "n": len(pts),
        "mean": float(dist.mean()),
        "p95": float(np.percentile(dist, 95)),
        "max": float(dist.max()),
        "far": int((dist > 2 * grid.res).sum()),
        "far_pts": pts[dist > 2 * grid.res],
    }


def free_length(grid: GridMap, seg: np.ndarray) -> float:
    """Length [m] of a wall centreline that lies inside clearly free cells."""
    a, b = grid.to_cells(seg[0:2]), grid.to_cells(seg[2:4])
    length = float(np.hypot(*(b - a)))
    n = max(2, int(length / 0.05) + 1)
    p = a[None] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None]
    ij = np.floor(p).astype(int)
    return float((grid.cells[ij[:, 1], ij[:, 0]] < FREE_CLEAR).mean() * length * grid.res)


def free_crossings(grid: GridMap, segs: np.ndarray) -> list[tuple[int, int, float]]:
    """(wall index, clearly free cells whose middle its centreline crosses, length of the
    centreline inside clearly free cells [m]) for the walls with either."""
    out = []
    for k, s in enumerate(segs):
        a, b = grid.to_cells(s[0:2]), grid.to_cells(s[2:4])
        deep = len(free_cells_crossed(grid.cells, a, b))
        length = free_length(grid, s)
        if deep or length >= 0.5 * grid.res:
            out.append((k, deep, length))
    return out


def clearance(p, q, segs, half_thickness) -> float:
    """Smallest distance from the leg p->q to any wall surface [m]."""
    s = np.r_[p, q].astype(float)
    if np.allclose(s[:2], s[2:]):
        return float(point_segment_distance(s[None, :2], segs).min() - half_thickness)
    return float(segment_segment_distance(s, segs).min() - half_thickness)


def wall_thickness(grid: GridMap, pts_cells: np.ndarray, segs: np.ndarray) -> float:
    """Median over long walls of (strong cells explained x cell area) / length [m]."""
    pts = grid.to_world(pts_cells)
    dist = point_segment_distance(pts, segs)
    near = dist.argmin(1)
    ok = dist.min(1) <= 2 * grid.res
    est = []
    for k, s in enumerate(segs):
        length = float(np.hypot(s[2] - s[0], s[3] - s[1]))
        if length >= 0.3:
            est.append(((near == k) & ok).sum() * grid.res ** 2 / length)
    return float(np.median(est)) if est else 0.03


# ----------------------------------------------------------------------------- output


def fmt(v: float) -> str:
    r = round(float(v), 3)
    return repr(0.0 if r == 0 else r)


def pt(p) -> str:
    return f"[{fmt(p[0])}, {fmt(p[1])}]"


def write_yaml(path: Path, args, w: Walls, thickness: float, start, places, checkpoints,
               notes: list[str], map_name: str) -> int:
    lines = [
        f"# {args.name}: a built-in sim2d world generated by tools/measure_arena.py; regenerate it",
        "# rather than editing the walls by hand (the start pose and the route may be edited).",
        f"# The walls are straight pieces fitted to the strongly occupied cells (log-odds >= {args.threshold})",
        f"# of the course's SLAM map {map_name}, in that map's world frame (the SLAM origin is where",
        "# the robot started), metres, rounded to 1 mm. SLAM drift shows as small steps in long walls.",
    ]
    lines += [f"# {n}" for n in notes]
    lines.append("# Regenerate with (from the repository root):")
    for ln in args.command_line:
        lines.append(f"#   {ln}")
    lines += [
        f"world: {args.name}",
        f"description: {quote(args.description)}",
        f"source: {quote(args.source)}",
        f"wall_thickness: {fmt(thickness)}",
        f"start: [{fmt(start[0])}, {fmt(start[1])}, {fmt(start[2])}]",
        "walls:",
    ]
    n_walls = 0
    for p, closed in wall_entries(w):
        if len(p) == 2:
            lines.append(f"  - segment: [{pt(p[0])}, {pt(p[1])}]")
        else:
            lines.append(f"  - polyline: [{', '.join(pt(q) for q in p)}]"
                         + ("    # closed" if closed else ""))
        n_walls += len(p) - 1
    lines.append("places:")
    for name, pose in places.items():
        lines.append(f"  {name}: [{', '.join(fmt(v) for v in pose)}]")
    lines.append(f"checkpoints: [{', '.join(checkpoints)}]")
    path.write_text("\n".join(lines) + "\n")
    return n_walls


def quote(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def draw(path: Path, grid: GridMap, w: Walls, route, names, far_pts, scale: int = 8) -> None:
    segs = w.segments()
    lo = segs.reshape(-1, 2).min(0) - 0.15
    hi = segs.reshape(-1, 2).max(0) + 0.15
    c0, r0 = np.floor(grid.to_cells(lo)).astype(int)
    c1, r1 = np.ceil(grid.to_cells(hi)).astype(int)
    sub = grid.cells[r0:r1, c0:c1].astype(float)
    gray = np.where(sub < 0, 255 - (-sub / 127) * 25, 150 - (sub / 127) * 150)
    gray[sub == 0] = 185
    img = cv2.resize(np.clip(gray, 0, 255).astype(np.uint8)[::-1], None, fx=scale, fy=scale,
                     interpolation=cv2.INTER_NEAREST)
    img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    height = img.shape[0]

    def px(p):
        c = grid.to_cells(np.asarray(p, float)) - np.array([c0, r0])
        return int(round(c[0] * scale)), int(round(height - c[1] * scale))

    # 0.5 m grid
    for gx in np.arange(math.ceil(lo[0] * 2) / 2, hi[0], 0.5):
        cv2.line(img, px((gx, lo[1])), px((gx, hi[1])), (200, 220, 200), 1)
        cv2.putText(img, f"{gx:g}", px((gx + 0.01, hi[1] - 0.06)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (60, 120, 60), 1)
    for gy in np.arange(math.ceil(lo[1] * 2) / 2, hi[1], 0.5):
        cv2.line(img, px((lo[0], gy)), px((hi[0], gy)), (200, 220, 200), 1)
        cv2.putText(img, f"{gy:g}", px((lo[0] + 0.01, gy + 0.01)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (60, 120, 60), 1)
    colours = [(0, 0, 230), (0, 160, 0), (200, 0, 200), (0, 140, 255), (160, 120, 0), (0, 200, 200)]
    for ci, (nodes, _closed) in enumerate(wall_entries(w)):
        col = colours[ci % len(colours)]
        for a, b in zip(nodes[:-1], nodes[1:]):
            cv2.line(img, px(a), px(b), col, 2)
        for n in nodes:
            cv2.circle(img, px(n), 3, col, -1)
    for k, kind in enumerate(w.kind):  # closures dashed-looking: thin yellow over the colour
        if kind == "close":
            i, j = w.edges[k]
            cv2.line(img, px(w.nodes[i]), px(w.nodes[j]), (0, 255, 255), 1)
    for p in far_pts:
        cv2.circle(img, px(p), 5, (0, 0, 255), 1)
    if route is not None and len(route) > 1:
        for a, b in zip(route[:-1], route[1:]):
            cv2.arrowedLine(img, px(a), px(b), (255, 90, 0), 2, tipLength=0.04)
        for p, name in zip(route, names):
            cv2.circle(img, px(p), 5, (255, 90, 0), -1)
            q = px(p)
            cv2.putText(img, name, (q[0] + 6, q[1] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (180, 40, 0), 1)
    cv2.imwrite(str(path), img)


# ----------------------------------------------------------------------------- main


def parse_route(text: str) -> list[tuple[float, float]]:
    return [tuple(float(v) for v in item.split(",")) for item in text.split()]


def square_route(side: float, segs: np.ndarray, half: float, need: float, start):
    """The course's square (first corner, +x, then left turns) shifted to fit the arena.

    Without a shift the square starts at `start`. Otherwise the shift (0.05 m steps) with the
    most clearance (in 0.05 m bands) is chosen, the smallest such shift; the route then drives
    from the start to the first corner, round the square and back to the start. Returns
    (shift, corners, route points after the start) or None."""
    base = np.array([[0, 0], [side, 0], [side, side], [0, side]], float)
    best = None
    for dx in np.arange(-2.0, 2.0001, 0.05):
        for dy in np.arange(-2.0, 2.0001, 0.05):
            corners = base + [round(dx, 3), round(dy, 3)] + np.asarray(start, float)
            if np.allclose(corners[0], start):
                after = [*corners[1:], corners[0]]
            else:
                after = [*corners, corners[0], np.asarray(start, float)]
            legs = zip([np.asarray(start, float), *after[:-1]], after)
            gap = min(clearance(a, b, segs, half) for a, b in legs)
            if gap >= need:
                key = (-math.floor(min(gap, 0.3) / 0.05 + 1e-9), round(math.hypot(dx, dy), 3))
                if np.allclose(corners[0], start):
                    key = (-1e9, 0.0)  # the unshifted square, when it fits, wins
                if best is None or key < best[0]:
                    best = (key, (round(float(dx), 3), round(float(dy), 3)), corners, after)
    return None if best is None else best[1:]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("map", type=Path, help="botlab .map occupancy grid")
    ap.add_argument("--name", required=True, help="world name")
    ap.add_argument("--out", type=Path, required=True, help="YAML world to write")
    ap.add_argument("--picture", type=Path, help="overlay PNG to write (map gray, walls colour)")
    ap.add_argument("--threshold", type=int, default=64, help="log-odds of a strong cell (64)")
    ap.add_argument("--weak", type=int,
                    help="also fit weaker cells (>= this) that continue a strong wall (off)")
    ap.add_argument("--min-cells", type=int, default=8, help="smallest wall component kept (8)")
    ap.add_argument("--join", type=float, default=0.15,
                    help="join wall ends closer than this [m] (0.15; real openings are wider)")
    ap.add_argument("--close-gap", type=float, default=0.8,
                    help="largest gap closed in the outer boundary [m] (0.8)")
    ap.add_argument("--thickness", type=float, help="wall thickness [m] (default: measured)")
    ap.add_argument("--start", default="0,0,0", help="start pose x,y,theta (0,0,0)")
    ap.add_argument("--route", help="checkpoints after home, 'x,y x,y ...'; the route returns home")
    ap.add_argument("--square", type=float, help="route: the course's square of this side [m]")
    ap.add_argument("--clearance", type=float, default=0.12, help="required leg clearance [m]")
    ap.add_argument("--description", help="world description")
    ap.add_argument("--source", help="where the map came from")
    args = ap.parse_args(argv)
    args.command_line = [" ".join([".venv/bin/python tools/measure_arena.py", *map(_sh, sys.argv[1:] if argv is None else argv)])]
    map_name = args.map.name
    args.source = args.source or (
        f"walls fitted by tools/measure_arena.py to the course map {map_name} "
        "(yi-cheng-liu/mbot @ 33c4e5ba, mbot_example_logs/botlab/)")

    grid = load_map(args.map)
    pts, kept = strong_cells(grid, args.threshold, args.min_cells)
    print(f"{map_name}: {len(pts)} strong cells (>= {args.threshold}), "
          f"{(~kept).sum()} dropped as speckle")
    support = pts[kept]
    if args.weak is not None:
        extra = weak_cells(grid, args.threshold, args.weak, args.min_cells)
        print(f"  {len(extra)} weak cells (>= {args.weak}) continue walls beyond their strong cells")
        support = np.vstack([support, extra])
    pieces = extract_segments(grid.cells, support)
    print(f"  {len(pieces)} straight pieces fitted")
    pieces_m = [(grid.to_world(a), grid.to_world(b)) for a, b, _ in pieces]
    pieces_m = prune_pieces(grid.to_world(support), pieces_m, PRUNE_TOL * grid.res)
    print(f"  {len(pieces_m)} kept after dropping pieces that duplicate a neighbour")
    w = build_walls(pieces_m, args.join)
    closures = [n for n in close_outer(w, grid, args.close_gap, NEAR_HULL) if n.startswith("closed")]
    for note in closures:
        print("  " + note)
    simplify(w, grid, 0.25 * grid.res)
    crossings_split = planarize(w)
    if crossings_split:
        print(f"  {crossings_split} crossings of overlapping pieces split into junctions")
    segs = w.segments()

    notes = [f"Closures: {n}" for n in closures]
    rep_all = fit_report(grid, pts, segs)
    rep_kept = fit_report(grid, pts[kept], segs)
    for label, rep in (("all strong cells", rep_all), ("kept (non-speckle)", rep_kept)):
        print(f"  fit, {label} ({rep['n']}): mean {rep['mean'] * 1000:.1f} mm, "
              f"p95 {rep['p95'] * 1000:.1f} mm, max {rep['max'] * 1000:.1f} mm, "
              f"{rep['far']} farther than 2 cells")
    notes.insert(0, f"Fit: {rep_all['n']} strong cells; distance to the nearest wall centreline: mean "
                    f"{rep_all['mean'] * 1000:.1f} mm, 95th percentile {rep_all['p95'] * 1000:.1f} mm; "
                    f"{rep_all['far']} cells farther than 2 cells.")
    crossings = free_crossings(grid, segs)
    by_kind = {kind: sum(c[2] for c in crossings if w.kind[c[0]] == kind)
               for kind in ("fit", "link", "close")}
    print(f"  walls through clearly free cells (< {FREE_CLEAR}): "
          f"{sum(c[1] for c in crossings)} cells crossed through their middle; centreline inside "
          f"them: {', '.join(f'{kind} {v:.3f} m' for kind, v in by_kind.items())}")
    for k, deep, length in crossings:
        s_ = segs[k]
        print(f"    {w.kind[k]} wall ({s_[0]:.3f}, {s_[1]:.3f})-({s_[2]:.3f}, {s_[3]:.3f}): "
              f"{deep} cells, {length:.3f} m")
    notes.insert(1, f"Walls in clearly free cells (log-odds < {FREE_CLEAR}): {sum(c[1] for c in crossings)} "
                    f"crossed through the middle; centreline length inside them: fitted "
                    f"{by_kind['fit']:.3f} m, joints {by_kind['link']:.3f} m, closures {by_kind['close']:.3f} m.")
    measured = wall_thickness(grid, pts[kept], segs)
    thickness = args.thickness if args.thickness else round(measured / 0.005) * 0.005
    print(f"  wall thickness: measured {measured * 1000:.0f} mm, using {thickness:.3f} m")
    half = thickness / 2

    start = tuple(float(v) for v in args.start.split(","))
    start_clear = float(point_segment_distance(np.array([start[:2]]), segs).min() - half)
    start_value = int(grid.value_at(np.array([start[:2]]))[0])
    print(f"  start ({start[0]}, {start[1]}): map value {start_value}, clearance {start_clear:.3f} m")
    if start_value >= 0 or start_clear < args.clearance:
        print(f"  WARNING: the start is not in free space {args.clearance} m clear of the walls")
    notes.append(f"Start ({fmt(start[0])}, {fmt(start[1])}): map log-odds {start_value}, "
                 f"{start_clear:.3f} m from the nearest wall surface.")
    places = {"home": start}
    names: list[str] = []
    if args.square:
        got = square_route(args.square, segs, half, args.clearance, start[:2])
        if got is None:
            raise SystemExit("no shift of the square keeps the route clear")
        shift, _corners, after = got
        print(f"  square of {args.square} m shifted by ({shift[0]}, {shift[1]}) m")
        if shift != (0.0, 0.0):
            extra = (f" The course drives a {args.square:g} m square four times from the origin "
                     f"heading +x; its corners ({args.square:g}, 0), ({args.square:g}, "
                     f"{args.square:g}), (0, {args.square:g}) do not fit this arena "
                     f"{args.clearance} m clear of the walls, so the checkpoint square is shifted "
                     f"by ({fmt(shift[0])}, {fmt(shift[1])}) m: from home to cp1, round cp1-cp2-cp3-"
                     "cp4-cp1 (one lap; repeat it for four) and back home.")
            args.description = (args.description or "") + extra
        pts_route = [tuple(float(v) for v in p) for p in after]
    elif args.route:
        pts_route = parse_route(args.route) + [tuple(start[:2])]
    else:
        pts_route = []
    for k, p in enumerate(pts_route):
        if np.allclose(p, start[:2]):
            names.append("home")
            continue
        for name, q in places.items():  # a point visited twice keeps its name
            if np.allclose(q[:2], p):
                names.append(name)
                break
        else:
            name = f"cp{len(places)}"
            places[name] = (round(p[0], 3), round(p[1], 3))
            names.append(name)
    route_pts = [start[:2]] + [places[n][:2] for n in names]
    worst = math.inf
    for k, (a, b) in enumerate(zip(route_pts[:-1], route_pts[1:])):
        c = clearance(a, b, segs, half)
        worst = min(worst, c)
        src = "home" if k == 0 else names[k - 1]
        print(f"  leg {k + 1}: {src} -> {names[k]} ({fmt(a[0])}, {fmt(a[1])}) -> "
              f"({fmt(b[0])}, {fmt(b[1])}): clearance {c:.3f} m")
    if pts_route and worst < args.clearance:
        print(f"  WARNING: a leg is closer than {args.clearance} m to a wall")
    if pts_route:
        notes.append(f"Route: every straight leg keeps >= {worst:.3f} m from the wall surfaces "
                     f"(required {args.clearance} m; robot radius ~0.1 m).")

    if not args.description:
        args.description = f"ROB 550 BotLab {args.name} arena, walls measured from the course map"
    n_walls = write_yaml(args.out, args, w, thickness, start, places, names, notes, map_name)
    print(f"  wrote {args.out}: {n_walls} straight walls in {len(wall_entries(w))} entries")
    if args.picture:
        draw(args.picture, grid, w, route_pts if pts_route else None,
             ["home", *names], rep_all["far_pts"])
        print(f"  wrote {args.picture}")
    return 0


def _sh(s: str) -> str:
    return s if all(ch.isalnum() or ch in "-_./,=:" for ch in s) else "'" + s.replace("'", "'\\''") + "'"


if __name__ == "__main__":
    sys.exit(main())

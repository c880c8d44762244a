"""Grid A*: a compiled kernel (numba), 8-connected without corner cutting, octile heuristic.

Grids follow DESIGN.md: `(row, col)` = (y index, x index). A move to one of the 4 orthogonal
neighbours costs 1 cell, a diagonal move sqrt(2) cells, and a diagonal move is allowed only when
both orthogonal cells it passes between are free (no corner cutting). The open list is an indexed
binary heap (decrease-key) held in flat arrays; ties on f are broken towards the larger g, which
keeps the search narrow on open ground, and a new child whose f equals the f just expanded skips
the heap (it is a minimum). Work arrays are kept per grid size and reused (`workspace`), so a
search touches only the cells it visits: nothing is cleared or allocated per call.

Costs inside the kernel are 64-bit integers in units of 2**-30 cell (sqrt(2) rounded once), so
heap comparisons and tie-breaking are exact and the heuristic is exactly consistent; with
paths up to 10**4 moves the rounding cannot change which path is optimal (two paths of different
true length differ by more than 3e-5 cell, the rounding by less than 5e-6). Lengths handed back
are recomputed in floating point from the move counts.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["astar_grid", "segment_is_clear", "shortcut_indices", "collinear_indices", "warm_up"]

_SCALE = 1 << 30
_ORTH = np.int64(_SCALE)
_DIAG = np.int64(round(math.sqrt(2.0) * _SCALE))
_SQRT2 = math.sqrt(2.0)
#: Largest per-cell extra cost multiplier the kernel accepts (keeps int64 costs far from overflow).
MAX_EXTRA = 1000.0

# Neighbour offsets: 4 orthogonal first, then 4 diagonal.
_DR = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
_DC = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)


@njit(cache=True, error_model="numpy")
def _sift_up(hf, hg, hn, hpos, i):
    """Move heap entry i up. Order: smaller f first, then larger g (deeper nodes first)."""
    fn = hf[i]
    gn = hg[i]
    node = hn[i]
    while i > 0:
        p = (i - 1) >> 1
        fp = hf[p]
        if fp < fn or (fp == fn and hg[p] >= gn):
            break
        hf[i] = fp
        hg[i] = hg[p]
        q = hn[p]
        hn[i] = q
        hpos[q] = i
        i = p
    hf[i] = fn
    hg[i] = gn
    hn[i] = node
    hpos[node] = i


@njit(cache=True, error_model="numpy")
def _sift_down(hf, hg, hn, hpos, i, size):
    fn = hf[i]
    gn = hg[i]
    node = hn[i]
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        right = child + 1
        if right < size and (hf[right] < hf[child] or (hf[right] == hf[child] and hg[right] > hg[child])):
            child = right
        fc = hf[child]
        if fn < fc or (fn == fc and gn >= hg[child]):
            break
        hf[i] = fc
        hg[i] = hg[child]
        q = hn[child]
        hn[i] = q
        hpos[q] = i
        i = child
    hf[i] = fn
    hg[i] = gn
    hn[i] = node
    hpos[node] = i


@njit(cache=True, error_model="numpy")
def _search(free, extra, use_extra, h, w, start, goal, diagonal, mark, base, g, parent, hpos, hf, hg, hn):
    """A* on the flat uint8 mask `free` (h*w, nonzero = traversable) from flat index `start` to
    `goal`. A move into cell n costs step * (1 + extra[n]) when `use_extra` (step 1 or sqrt(2)).
    Work arrays (length >= h*w) come from a `_Workspace`: a cell is new when mark < base, open
    when mark == base, closed when mark == base + 1, so nothing is cleared between searches.
    The open list is an indexed binary heap (hf, hg, hn: f, g, node of each entry; hpos: entry
    of each open node) with decrease-key, so it never holds more than h*w entries.
    Returns (path as flat indices start..goal, or empty; number of orthogonal moves; number of
    diagonal moves; cost in cells as float, -1 if none; nodes expanded)."""
    opened = base
    closed = base + 1
    gr = goal // w
    gc = goal - gr * w
    orth = _ORTH
    diag = _DIAG
    nmoves = 8 if diagonal else 4

    sr = start // w
    sc = start - sr * w
    dr0 = abs(sr - gr)
    dc0 = abs(sc - gc)
    if diagonal:
        lo = min(dr0, dc0)
        h0 = orth * (max(dr0, dc0) - lo) + diag * lo
    else:
        h0 = orth * (dr0 + dc0)
    g[start] = 0
    parent[start] = -1
    mark[start] = opened
    hf[0] = h0
    hg[0] = 0
    hn[0] = start
    hpos[start] = 0
    size = 1
    expanded = 0
    found = False
    # The fast slot: a new child whose f equals the f just popped is a minimum of the open list,
    # so it is expanded next without going through the heap (keeps straight runs cheap).
    fast = -1
    fast_g = np.int64(0)
    while size > 0 or fast >= 0:
        if fast >= 0:
            cur = fast
            gcur = fast_g
            fast = -1
        else:
            cur = hn[0]
            gcur = hg[0]
            size -= 1
            if size > 0:
                hf[0] = hf[size]
                hg[0] = hg[size]
                hn[0] = hn[size]
                _sift_down(hf, hg, hn, hpos, 0, size)
        mark[cur] = closed
        expanded += 1
        if cur == goal:
            found = True
            break
        r = cur // w
        c = cur - r * w
        adr = abs(r - gr)
        adc = abs(c - gc)
        if diagonal:
            lo = min(adr, adc)
            fcur = gcur + orth * (max(adr, adc) - lo) + diag * lo
        else:
            fcur = gcur + orth * (adr + adc)
        for k in range(nmoves):
            nr = r + _DR[k]
            nc = c + _DC[k]
            if nr < 0 or nr >= h or nc < 0 or nc >= w:
                continue
            nb = nr * w + nc
            mk = mark[nb]
            if free[nb] == 0 or mk == closed:
                continue
            if k >= 4:
                if free[r * w + nc] == 0 or free[nr * w + c] == 0:
                    continue
                step = diag
            else:
                step = orth
            if use_extra:
                step += np.int64(extra[nb] * step)
            ng = gcur + step
            if mk != opened:
                adr = abs(nr - gr)
                adc = abs(nc - gc)
                if diagonal:
                    lo = min(adr, adc)
                    hh = orth * (max(adr, adc) - lo) + diag * lo
                else:
                    hh = orth * (adr + adc)
                g[nb] = ng
                parent[nb] = cur
                mark[nb] = opened
                if ng + hh == fcur and (fast < 0 or ng > fast_g):
                    if fast < 0:
                        fast = nb
                        fast_g = ng
                        continue
                    # the previous fast node goes to the heap, this one takes the slot
                    nb, fast = fast, nb
                    ng, fast_g = fast_g, ng
                    hh = fcur - ng
                hf[size] = ng + hh
                hg[size] = ng
                hn[size] = nb
                size += 1
                _sift_up(hf, hg, hn, hpos, size - 1)
            elif ng < g[nb]:
                i = hpos[nb]
                hf[i] = hf[i] - g[nb] + ng
                hg[i] = ng
                g[nb] = ng
                parent[nb] = cur
                _sift_up(hf, hg, hn, hpos, i)
    if not found:
        return np.empty(0, dtype=np.int64), 0, 0, -1.0, expanded
    count = 1
    node = goal
    while parent[node] >= 0:
        node = parent[node]
        count += 1
    path = np.empty(count, dtype=np.int64)
    node = goal
    for i in range(count - 1, -1, -1):
        path[i] = node
        node = parent[node]
    n_orth = 0
    n_diag = 0
    for i in range(count - 1):
        a = path[i]
        b = path[i + 1]
        if a // w == b // w or a - (a // w) * w == b - (b // w) * w:
            n_orth += 1
        else:
            n_diag += 1
    return path, n_orth, n_diag, g[goal] / _SCALE, expanded


@njit(cache=True, error_model="numpy")
def _segment_clear(free, w, r0, c0, r1, c1):
    """Whether every cell the straight segment between the centres of (r0, c0) and (r1, c1)
    touches is free; where the segment passes exactly through a cell corner, both cells beside
    the corner must be free as well (the no-corner-cutting rule). Exact integer traversal."""
    dr = r1 - r0
    dc = c1 - c0
    sr = 1 if dr > 0 else (-1 if dr < 0 else 0)
    sc = 1 if dc > 0 else (-1 if dc < 0 else 0)
    adr = abs(dr)
    adc = abs(dc)
    r = r0
    c = c0
    if free[r * w + c] == 0:
        return False
    i = 0
    j = 0
    while i < adc or j < adr:
        if j >= adr:
            move = 1
        elif i >= adc:
            move = 2
        else:
            lhs = (2 * i + 1) * adr          # next column boundary at t = (2i+1) / (2 adc)
            rhs = (2 * j + 1) * adc          # next row boundary at t = (2j+1) / (2 adr)
            move = 1 if lhs < rhs else (2 if lhs > rhs else 3)
        if move == 1:
            c += sc
            i += 1
        elif move == 2:
            r += sr
            j += 1
        else:
            if free[r * w + c + sc] == 0 or free[(r + sr) * w + c] == 0:
                return False
            c += sc
            r += sr
            i += 1
            j += 1
        if free[r * w + c] == 0:
            return False
    return True


@njit(cache=True, error_model="numpy")
def _shortcut(free, w, rows, cols):
    n = rows.shape[0]
    out = np.empty(n, dtype=np.int64)
    m = 0
    out[m] = 0
    m += 1
    a = 0
    while a < n - 1:
        b = a + 1
        while b + 1 < n and _segment_clear(free, w, rows[a], cols[a], rows[b + 1], cols[b + 1]):
            b += 1
        out[m] = b
        m += 1
        a = b
    return out[:m]


class _Workspace:
    """Reusable A* work arrays for grids of up to `n` cells. Reusing them keeps their pages
    resident: fresh arrays per call cost a page fault per touched page, which dominated the
    time of short searches on large grids. Not thread-safe (the kernel holds the GIL)."""

    def __init__(self, n: int):
        self.n = n
        self.mark = np.zeros(n, dtype=np.int32)
        self.base = 2
        self.g = np.empty(n, dtype=np.int64)
        self.parent = np.empty(n, dtype=np.int32)
        self.hpos = np.empty(n, dtype=np.int32)
        self.hf = np.empty(n, dtype=np.int64)
        self.hg = np.empty(n, dtype=np.int64)
        self.hn = np.empty(n, dtype=np.int32)
        for a in (self.mark, self.g, self.parent, self.hpos, self.hf, self.hg, self.hn):
            a.fill(0)                                   # fault the pages in now, not in the first search

    def search(self, free, extra, use_extra, h, w, start, goal, diagonal):
        """`_search` with these arrays; see there for the result."""
        if self.base >= 2**31 - 4:
            self.mark[:] = 0
            self.base = 2
        base = self.base
        self.base += 2
        return _search(free, extra, use_extra, h, w, start, goal, diagonal, self.mark, base, self.g,
                       self.parent, self.hpos, self.hf, self.hg, self.hn)


_WORKSPACES: dict[int, _Workspace] = {}


def workspace(n: int) -> _Workspace:
    """The shared workspace for grids of `n` cells (the two most recently used sizes are kept)."""
    ws = _WORKSPACES.pop(n, None) or _Workspace(n)
    _WORKSPACES[n] = ws
    while len(_WORKSPACES) > 2:
        _WORKSPACES.pop(next(iter(_WORKSPACES)))
    return ws


def _flat_mask(free) -> np.ndarray:
    arr = np.asarray(free)
    if arr.ndim != 2:
        raise ValueError(f"free must be a 2D (rows, cols) mask, got shape {arr.shape}")
    if arr.dtype == np.bool_ or arr.dtype == np.uint8:
        return np.ascontiguousarray(arr).view(np.uint8).ravel()
    return np.ascontiguousarray(arr != 0, dtype=np.uint8).ravel()


def _cell(value, shape, name) -> tuple[int, int]:
    r, c = (int(v) for v in value)
    if not (0 <= r < shape[0] and 0 <= c < shape[1]):
        raise ValueError(f"{name} {value!r} lies outside the grid of shape {shape} (row, col)")
    return r, c


def astar_grid(free, start, goal, connectivity: int = 8):
    """Shortest path on a grid mask.

    `free`: (H, W) bool (nonzero = traversable), row = y. `start`, `goal`: (row, col) cells.
    `connectivity` 8 (default: diagonal moves allowed without corner cutting, octile heuristic)
    or 4 (orthogonal moves only, Manhattan heuristic). Moves cost 1 and sqrt(2) [cells].

    Returns `(cells, length)`: the optimal path as a list of (row, col) from start to goal
    inclusive and its length [cells] (multiply by the resolution for metres), or `None` when no
    path exists (including a blocked start or goal). A start or goal outside the grid is a bad
    argument (`ValueError`).
    """
    mask = _flat_mask(free)
    shape = np.shape(free)
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")
    sr, sc = _cell(start, shape, "start")
    gr, gc = _cell(goal, shape, "goal")
    w = shape[1]
    s, t = sr * w + sc, gr * w + gc
    if not mask[s] or not mask[t]:
        return None
    path, n_orth, n_diag, _, _ = workspace(mask.size).search(mask, _NO_EXTRA, False, shape[0], w, s, t,
                                                             connectivity == 8)
    if path.size == 0:
        return None
    rc = path_rows_cols(path, w)
    return list(zip(rc[:, 0].tolist(), rc[:, 1].tolist())), n_orth + n_diag * _SQRT2


_NO_EXTRA = np.zeros(1, dtype=np.float32)


def segment_is_clear(free, a, b) -> bool:
    """Whether the segment between the centres of cells `a` and `b` ((row, col)) touches only
    free cells of `free` (corners passed exactly need both side cells free)."""
    mask = _flat_mask(free)
    shape = np.shape(free)
    r0, c0 = _cell(a, shape, "a")
    r1, c1 = _cell(b, shape, "b")
    return bool(_segment_clear(mask, shape[1], r0, c0, r1, c1))


def shortcut_indices(free, rows, cols) -> np.ndarray:
    """Indices of the path cells (rows[i], cols[i]) kept by greedy line-of-sight shortcutting:
    from each kept cell, jump to the furthest following cell whose segment `segment_is_clear`.
    The first and last cells are always kept."""
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    cols = np.ascontiguousarray(cols, dtype=np.int64)
    if rows.size <= 2:
        return np.arange(rows.size, dtype=np.int64)
    return _shortcut(_flat_mask(free), np.shape(free)[1], rows, cols)


def collinear_indices(rows, cols) -> np.ndarray:
    """Indices of the path cells kept after dropping the points where the direction of travel
    does not change (first and last always kept)."""
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    cols = np.ascontiguousarray(cols, dtype=np.int64)
    return _collinear(rows, cols)


@njit(cache=True, error_model="numpy")
def _collinear(rows, cols):
    n = rows.shape[0]
    out = np.empty(n, dtype=np.int64)
    if n <= 2:
        for i in range(n):
            out[i] = i
        return out
    m = 1
    out[0] = 0
    for i in range(1, n - 1):
        if rows[i] - rows[i - 1] != rows[i + 1] - rows[i] or cols[i] - cols[i - 1] != cols[i + 1] - cols[i]:
            out[m] = i
            m += 1
    out[m] = n - 1
    return out[:m + 1]


@njit(cache=True, error_model="numpy")
def path_rows_cols(path, w):
    """(n, 2) int64 (row, col) of flat cell indices `path` on a grid `w` columns wide."""
    n = path.shape[0]
    out = np.empty((n, 2), dtype=np.int64)
    for i in range(n):
        r = path[i] // w
        out[i, 0] = r
        out[i, 1] = path[i] - r * w
    return out


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels, so that the first timed call is not
    the compilation."""
    free = np.ones((3, 3), dtype=bool)
    astar_grid(free, (0, 0), (2, 2))
    _Workspace(9).search(free.view(np.uint8).ravel(), np.zeros(9, dtype=np.float32), True, 3, 3, 0, 8, True)
    shortcut_indices(free, [0, 1, 2], [0, 1, 2])
    collinear_indices([0, 1, 2], [0, 1, 1])
    path_rows_cols(np.arange(3, dtype=np.int64), 3)

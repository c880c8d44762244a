"""Grid A*: a compiled kernel (numba), 8-connected without corner cutting, octile heuristic.

Grids follow DESIGN.md: `(row, col)` = (y index, x index). A move to one of the 4 orthogonal
neighbours costs 1 cell, a diagonal move sqrt(2) cells, and a diagonal move is allowed only when
both orthogonal cells it passes between are free (no corner cutting). The open list is an indexed
4-ary heap on f (decrease-key) held in flat arrays, and a new child whose f equals the f just
expanded skips the heap: it goes on a LIFO stack that is expanded first (it is a minimum), which
keeps the search narrow and deep on open ground (the effect of breaking ties towards larger g,
without comparing g in the heap). 4-connected searches without extra costs use two stacks
instead of the heap (`_search4`). Neighbours are flat index offsets, bounds-checked only for cells
on the grid border. Work arrays are kept per grid size and reused (`workspace`), so a search
touches only the cells it visits: nothing is cleared or allocated per call.

Costs inside the kernel are 64-bit integers in units of 2**-30 cell (sqrt(2) rounded once), so
heap comparisons are exact and the heuristic is exactly consistent; with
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
def _sift_up(hf, hn, hpos, i, fn, node):
    """Place (f, node) at heap entry i or above (4-ary min-heap on f)."""
    while i > 0:
        p = (i - 1) >> 2
        fp = hf[p]
        if fp <= fn:
            break
        hf[i] = fp
        q = hn[p]
        hn[i] = q
        hpos[q] = i
        i = p
    hf[i] = fn
    hn[i] = node
    hpos[node] = i


@njit(cache=True, error_model="numpy")
def _sift_down(hf, hn, hpos, size, fn, node):
    """Place (f, node) at the root or below (4-ary min-heap of `size` entries)."""
    i = 0
    while True:
        child = 4 * i + 1
        if child >= size:
            break
        best = child
        fb = hf[child]
        last = min(child + 4, size)
        for j in range(child + 1, last):
            fj = hf[j]
            if fj < fb:
                best = j
                fb = fj
        if fn <= fb:
            break
        hf[i] = fb
        q = hn[best]
        hn[i] = q
        hpos[q] = i
        i = best
    hf[i] = fn
    hn[i] = node
    hpos[node] = i


@njit(cache=True, error_model="numpy")
def _search(free, extra, use_extra, h, w, start, goal, diagonal, mark, base, g, parent, hpos, hf, hn, fs):
    """A* on the flat uint8 mask `free` (h*w, nonzero = traversable) from flat index `start` to
    `goal`. A move into cell n costs step * (1 + extra[n]) when `use_extra` (step 1 or sqrt(2)).
    Work arrays (length >= h*w) come from a `_Workspace`: a cell is new when mark < base, open
    when mark == base, closed when mark == base + 1, so nothing is cleared between searches.
    The open list is an indexed 4-ary heap (hf, hn: f and node of each entry; hpos: entry of
    each open node) with decrease-key, so it never holds more than h*w entries, plus the stack
    `fs` of open nodes whose f is the current minimum. Neighbours are flat index offsets; cells on the grid border take
    a bounds-checked path.
    Returns (path as flat indices start..goal, or empty; number of orthogonal moves; number of
    diagonal moves; cost in cells as float, -1 if none; nodes expanded)."""
    opened = base
    closed = base + 1
    gr = goal // w
    gc = goal - gr * w
    orth = _ORTH
    diag = _DIAG
    nmoves = 8 if diagonal else 4
    offs = np.empty(8, dtype=np.int64)
    for k in range(8):
        offs[k] = _DR[k] * w + _DC[k]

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
    hn[0] = start
    hpos[start] = 0
    size = 1
    expanded = 0
    found = False
    # The fast stack `fs`: a new child whose f equals the f just popped is a minimum of the open
    # list (f never decreases along the expansions, the heuristic being consistent), so it is
    # expanded before the heap's entries without going through the heap (keeps straight runs
    # cheap); such a child cannot be improved later, so it needs no heap position.
    nfs = 0
    while size > 0 or nfs > 0:
        if nfs > 0:
            nfs -= 1
            cur = np.int64(fs[nfs])
            gcur = g[cur]
        else:
            cur = np.int64(hn[0])
            gcur = g[cur]
            size -= 1
            if size > 0:
                _sift_down(hf, hn, hpos, size, hf[size], hn[size])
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
        inner = r > 0 and r < h - 1 and c > 0 and c < w - 1
        for k in range(nmoves):
            dr = _DR[k]
            dc = _DC[k]
            nr = r + dr
            nc = c + dc
            if not inner:
                if nr < 0 or nr >= h or nc < 0 or nc >= w:
                    continue
            nb = cur + offs[k]
            if free[nb] == 0:
                continue
            mk = mark[nb]
            if mk == closed:
                continue
            if k >= 4:
                if free[cur + dc] == 0 or free[cur + offs[k] - dc] == 0:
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
                if ng + hh == fcur:
                    fs[nfs] = nb
                    nfs += 1
                    continue
                size += 1
                _sift_up(hf, hn, hpos, size - 1, ng + hh, nb)
            elif ng < g[nb]:
                i = hpos[nb]
                fn = hf[i] - g[nb] + ng
                g[nb] = ng
                parent[nb] = cur
                _sift_up(hf, hn, hpos, i, fn, nb)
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
def _search4(free, h, w, start, goal, mark, base, g, parent, hpos, s0, s1):
    """`_search` for 4-connected unit moves (no extra cost). With unit moves and the Manhattan
    heuristic every f has the parity of the start's, a child's f is the parent's or 2 more, so
    the open list holds only two f values: it is two stacks (`s0`, `s1`: f = fmin and fmin + 2,
    LIFO, which favours the deepest nodes among equal f), and a node improved while open moves
    from the second to the first (hpos: its place in its stack). g is in cells here."""
    opened = base
    closed = base + 1
    gr = goal // w
    gc = goal - gr * w
    offs = np.empty(4, dtype=np.int64)
    for k in range(4):
        offs[k] = _DR[k] * w + _DC[k]
    g[start] = 0
    parent[start] = -1
    mark[start] = opened
    a = s0                      # f == fmin
    b = s1                      # f == fmin + 2
    a[0] = start
    hpos[start] = 0
    na = 1
    nbn = 0
    sr = start // w
    fmin = abs(sr - gr) + abs(start - sr * w - gc)
    expanded = 0
    found = False
    while True:
        if na == 0:
            if nbn == 0:
                break
            a, b = b, a
            na = nbn
            nbn = 0
            fmin += 2
        na -= 1
        cur = np.int64(a[na])
        gcur = g[cur]
        mark[cur] = closed
        expanded += 1
        if cur == goal:
            found = True
            break
        r = cur // w
        c = cur - r * w
        inner = r > 0 and r < h - 1 and c > 0 and c < w - 1
        ng = gcur + 1
        for k in range(4):
            nr = r + _DR[k]
            nc = c + _DC[k]
            if not inner:
                if nr < 0 or nr >= h or nc < 0 or nc >= w:
                    continue
            nb = cur + offs[k]
            if free[nb] == 0:
                continue
            mk = mark[nb]
            if mk == closed:
                continue
            if mk != opened:
                mark[nb] = opened
            elif ng < g[nb]:
                # it was in b (f = fmin + 2) and now has f = fmin: take it out of b
                i = hpos[nb]
                nbn -= 1
                q = b[nbn]
                b[i] = q
                hpos[q] = i
            else:
                continue
            g[nb] = ng
            parent[nb] = cur
            if ng + abs(nr - gr) + abs(nc - gc) == fmin:
                a[na] = nb
                hpos[nb] = na
                na += 1
            else:
                b[nbn] = nb
                hpos[nb] = nbn
                nbn += 1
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
    return path, count - 1, 0, float(g[goal]), expanded


@njit(cache=True, error_model="numpy")
def segment_free(free, w, r0, c0, r1, c1, ends):
    """Whether the straight segment between the centres of cells (r0, c0) and (r1, c1) of the
    flat (., w) mask `free` touches only free cells (with `ends` False the two end cells are not
    looked at: a line of sight); where it passes exactly through a cell corner, both cells beside
    the corner must be free as well (the no-corner-cutting rule). Exact integer traversal."""
    dr = r1 - r0
    dc = c1 - c0
    sr = 1 if dr > 0 else (-1 if dr < 0 else 0)
    sc = 1 if dc > 0 else (-1 if dc < 0 else 0)
    adr = abs(dr)
    adc = abs(dc)
    r = r0
    c = c0
    if ends and free[r * w + c] == 0:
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
        if not ends and r == r1 and c == c1:
            return True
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
        while b + 1 < n and segment_free(free, w, rows[a], cols[a], rows[b + 1], cols[b + 1], True):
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
        self.hn = np.empty(n, dtype=np.int32)
        self.hb = np.empty(n, dtype=np.int32)            # stack of equal-f nodes / `_search4`'s second stack
        for a in (self.mark, self.g, self.parent, self.hpos, self.hf, self.hn, self.hb):
            a.fill(0)                                   # fault the pages in now, not in the first search

    def search(self, free, extra, use_extra, h, w, start, goal, diagonal):
        """`_search` with these arrays (`_search4` for 4-connected moves without extra costs:
        same result, its cost in cells); see there for the result."""
        if self.base >= 2**31 - 4:
            self.mark[:] = 0
            self.base = 2
        base = self.base
        self.base += 2
        if not diagonal and not use_extra:
            return _search4(free, h, w, start, goal, self.mark, base, self.g, self.parent, self.hpos, self.hn,
                            self.hb)
        return _search(free, extra, use_extra, h, w, start, goal, diagonal, self.mark, base, self.g,
                       self.parent, self.hpos, self.hf, self.hn, self.hb)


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
    return bool(segment_free(mask, shape[1], r0, c0, r1, c1, True))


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
    astar_grid(free, (0, 0), (2, 2), connectivity=4)
    _Workspace(9).search(free.view(np.uint8).ravel(), np.zeros(9, dtype=np.float32), True, 3, 3, 0, 8, True)
    shortcut_indices(free, [0, 1, 2], [0, 1, 2])
    collinear_indices([0, 1, 2], [0, 1, 1])
    path_rows_cols(np.arange(3, dtype=np.int64), 3)

"""Exact 2-D ray casting against oriented line segments.

A pure kernel (numpy arrays in, ranges out) used by the lidar model and the camera's occlusion
test; no physics, no world. Two implementations of the same contract:

* `first_hits` (the one everything uses): a compiled kernel (numba) that buckets the edges by
  the angle under which they are seen from the rays' common centre, so each ray tests only the
  edges in its angular bucket. A revolution of ~300 rays costs tens of microseconds whatever
  the number of edges, which matters for worlds made from occupancy maps (thousands of edges).
* `first_hits_numpy`: the straightforward (M, N) vectorized version, kept as the reference the
  tests and the benchmark compare against.

Edges follow the World convention: the solid lies to the left of `(x1, y1) -> (x2, y2)`. A ray
that starts outside every solid first enters one through an edge that faces the ray's origin,
so edges facing away are skipped — exactly, not as an approximation. Pass `oriented=False` for
segments without that convention.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Rays per chunk of the numpy reference: bounds its (chunk, N) temporaries.
RAY_CHUNK = 512
#: Hits closer than this to the ray origin are ignored (an origin exactly on an edge) [m].
ORIGIN_EPS = 1e-6
#: Angular buckets of the compiled kernel (about 1.4 degrees each).
ANGLE_BINS = 256
TWO_PI = 2.0 * math.pi


def cast_rays(origins: np.ndarray, angles: np.ndarray, edges: np.ndarray,
              max_range: float = np.inf, oriented: bool = True) -> np.ndarray:
    """Distance [m] from each origin along its angle to the first segment hit.

    origins: (M, 2) ray start points [m]; angles: (M,) world-frame directions [rad];
    edges: (N, 4) segments `x1, y1, x2, y2` [m]. Returns (M,) float64 ranges, `inf` where
    nothing lies within `max_range`.
    """
    return first_hits(origins, angles, edges, max_range, oriented)[0]


def first_hits(origins: np.ndarray, angles: np.ndarray, edges: np.ndarray,
               max_range: float = np.inf, oriented: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Like `cast_rays`, also giving the index into `edges` of each ray's first hit (-1: none)."""
    origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 2)
    angles = np.ascontiguousarray(angles, dtype=np.float64).reshape(-1)
    edges = np.ascontiguousarray(edges, dtype=np.float64).reshape(-1, 4)
    out = np.full(len(angles), np.inf)
    which = np.full(len(angles), -1, dtype=np.int64)
    if len(edges) == 0 or len(angles) == 0:
        return out, which
    limit = float(max_range) if np.isfinite(max_range) else np.inf
    _cast_binned(origins, angles, edges, limit, bool(oriented), ANGLE_BINS, out, which)
    return out, which


@numba.njit(cache=True, nogil=True)
def _cast_binned(origins, angles, edges, max_range, oriented, nbins, out, which):  # pragma: no cover
    m = origins.shape[0]
    n = edges.shape[0]
    cx = 0.0
    cy = 0.0
    for i in range(m):
        cx += origins[i, 0]
        cy += origins[i, 1]
    cx /= m
    cy /= m
    spread = 0.0
    for i in range(m):
        spread = max(spread, math.hypot(origins[i, 0] - cx, origins[i, 1] - cy))
    spread += 1e-9
    binw = TWO_PI / nbins
    # Per edge: is it relevant, and which angular buckets (as seen from the centre) it covers.
    first_bin = np.empty(n, np.int64)
    bin_count = np.zeros(n, np.int64)         # 0: skipped; -1: "near", tested by every ray
    counts = np.zeros(nbins + 1, np.int64)
    n_near = 0
    for j in range(n):
        ax, ay, bx, by = edges[j, 0], edges[j, 1], edges[j, 2], edges[j, 3]
        ex, ey = bx - ax, by - ay
        length = math.hypot(ex, ey)
        if length == 0.0:
            continue
        if oriented and (cx - ax) * ey - (cy - ay) * ex <= -spread * length:
            continue                            # faces away from every origin
        # Distance from the centre to the segment.
        s = ((cx - ax) * ex + (cy - ay) * ey) / (length * length)
        s = min(1.0, max(0.0, s))
        d = math.hypot(ax + s * ex - cx, ay + s * ey - cy)
        if d - spread > max_range:
            continue
        if d <= 2.0 * spread + 1e-6:
            bin_count[j] = -1
            n_near += 1
            continue
        fa = math.atan2(ay - cy, ax - cx)
        fb = math.atan2(by - cy, bx - cx)
        span = (fb - fa + math.pi) % TWO_PI - math.pi      # in [-pi, pi)
        lo = fa if span >= 0 else fb
        width = abs(span)
        pad = math.asin(min(1.0, spread / d)) + 1e-9
        start = (lo - pad) % TWO_PI
        b0 = int(start / binw) % nbins
        b1 = int((start + width + 2.0 * pad) / binw)
        cnt = min(b1 - int(start / binw) + 1, nbins)
        first_bin[j] = b0
        bin_count[j] = cnt
        for k in range(cnt):
            counts[(b0 + k) % nbins + 1] += 1
    # CSR layout of the buckets.
    for k in range(nbins):
        counts[k + 1] += counts[k]
    members = np.empty(counts[nbins], np.int64)
    fill = counts[:nbins].copy()
    near = np.empty(n_near, np.int64)
    q = 0
    for j in range(n):
        c = bin_count[j]
        if c == -1:
            near[q] = j
            q += 1
        elif c > 0:
            for k in range(c):
                b = (first_bin[j] + k) % nbins
                members[fill[b]] = j
                fill[b] += 1
    for i in range(m):
        px, py = origins[i, 0], origins[i, 1]
        a = angles[i]
        dx, dy = math.cos(a), math.sin(a)
        b = int((a % TWO_PI) / binw) % nbins
        best = max_range
        best_j = -1
        for pass_ in range(2):
            lo_k = counts[b] if pass_ == 0 else 0
            hi_k = counts[b + 1] if pass_ == 0 else n_near
            for kk in range(lo_k, hi_k):
                j = members[kk] if pass_ == 0 else near[kk]
                ax, ay = edges[j, 0], edges[j, 1]
                ex, ey = edges[j, 2] - ax, edges[j, 3] - ay
                wx, wy = ax - px, ay - py
                den = dx * ey - dy * ex
                if den == 0.0:
                    continue
                t = (wx * ey - wy * ex) / den
                if t <= 1e-6 or t >= best:
                    continue
                u = (wx * dy - wy * dx) / den
                if u < 0.0 or u > 1.0:
                    continue
                best = t
                best_j = j
        if best_j >= 0:
            out[i] = best
            which[i] = best_j


def first_hits_numpy(origins: np.ndarray, angles: np.ndarray, edges: np.ndarray,
                     max_range: float = np.inf, oriented: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The (M, N) vectorized reference implementation of `first_hits` (float32, in place)."""
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    angles = np.asarray(angles, dtype=np.float64).reshape(-1)
    out = np.full(len(angles), np.inf)
    which = np.full(len(angles), -1, dtype=np.int64)
    edges = np.asarray(edges, dtype=np.float64).reshape(-1, 4)
    if len(edges) == 0 or len(angles) == 0:
        return out, which
    kept = _facing_edges(edges, origins) if oriented else np.arange(len(edges))
    edges = edges[kept]
    if len(edges) == 0:
        return out, which
    # Relative to the first origin in float32: ranges of metres in an arena need ~0.1 mm.
    ref = origins[0]
    f32 = np.float32
    ax, ay = (edges[:, 0] - ref[0]).astype(f32), (edges[:, 1] - ref[1]).astype(f32)
    ex, ey = (edges[:, 2] - edges[:, 0]).astype(f32), (edges[:, 3] - edges[:, 1]).astype(f32)
    a_cross_e = ax * ey - ay * ex
    rel = (origins - ref).astype(f32)
    angles32 = angles.astype(f32)
    dx_all, dy_all = np.cos(angles32)[:, None], np.sin(angles32)[:, None]
    for s in range(0, len(angles), RAY_CHUNK):
        px, py = rel[s:s + RAY_CHUNK, 0:1], rel[s:s + RAY_CHUNK, 1:2]
        dx, dy = dx_all[s:s + RAY_CHUNK], dy_all[s:s + RAY_CHUNK]
        # p + t d = a + u e  ->  t = cross(a - p, e) / cross(d, e), u = cross(a - p, d) / cross(d, e)
        tmp = np.empty((len(px), len(ax)), f32)
        denom = np.multiply(dx, ey)
        np.multiply(dy, ex, out=tmp)
        denom -= tmp
        t = np.multiply(py, ex)
        np.multiply(px, ey, out=tmp)
        t -= tmp
        t += a_cross_e
        u = np.multiply(dy, ax)
        np.multiply(dx, ay, out=tmp)
        u -= tmp
        u -= px * dy - py * dx
        with np.errstate(divide="ignore", invalid="ignore"):
            t /= denom
            u /= denom
        hit = t > ORIGIN_EPS          # NaN (parallel) compares False: no hit
        hit &= u >= 0.0
        hit &= u <= 1.0
        np.putmask(t, ~hit, np.inf)
        nearest = t.argmin(axis=1)
        out[s:s + RAY_CHUNK] = t[np.arange(len(nearest)), nearest]
        which[s:s + RAY_CHUNK] = kept[nearest]
    miss = ~(out <= max_range)
    out[miss] = np.inf
    which[miss] = -1
    return out, which


def _facing_edges(edges: np.ndarray, origins: np.ndarray) -> np.ndarray:
    """Indices of the edges that face at least one origin (the others are never hit first)."""
    centre = origins.mean(axis=0)
    spread = float(np.abs(origins - centre).max()) * 1.4143 + 1e-9     # >= the largest distance
    ex, ey = edges[:, 2] - edges[:, 0], edges[:, 3] - edges[:, 1]
    # Signed distance of the centre from each edge's line, positive on the outside (right).
    side = (centre[0] - edges[:, 0]) * ey - (centre[1] - edges[:, 1]) * ex
    return np.flatnonzero(side > -(spread + 1e-9) * np.hypot(ex, ey))

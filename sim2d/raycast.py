"""Exact 2-D ray casting against oriented line segments, vectorized over rays and segments.

A pure kernel (numpy arrays in, ranges out) used by the lidar model; no physics, no world.
For M rays and N segments the cost is a couple of dozen (M, N) float32 array operations, done in
place and in chunks of rays so memory stays bounded on worlds made from occupancy maps.

Edges follow the World convention: the solid lies to the left of `(x1, y1) -> (x2, y2)`. A ray
that starts outside every solid first enters one through an edge that faces the ray's origin,
so edges facing away from every origin are dropped before the (M, N) work — exactly, not as an
approximation. Pass `oriented=False` for segments without that convention.
"""

from __future__ import annotations

import numpy as np

#: Rays per chunk: bounds the (chunk, N) temporaries to a few MB for N in the thousands.
RAY_CHUNK = 512
#: Hits closer than this to the ray origin are ignored (an origin exactly on an edge) [m].
ORIGIN_EPS = 1e-6


def cast_rays(origins: np.ndarray, angles: np.ndarray, edges: np.ndarray,
              max_range: float = np.inf, oriented: bool = True) -> np.ndarray:
    """Distance [m] from each origin along its angle to the first segment hit.

    origins: (M, 2) ray start points [m]; angles: (M,) world-frame directions [rad];
    edges: (N, 4) segments `x1, y1, x2, y2` [m]. Returns (M,) float64 ranges, `inf` where
    nothing lies within `max_range`.
    """
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    angles = np.asarray(angles, dtype=np.float64).reshape(-1)
    out = np.full(len(angles), np.inf)
    edges = np.asarray(edges, dtype=np.float64).reshape(-1, 4)
    if len(edges) == 0 or len(angles) == 0:
        return out
    edges = _relevant_edges(edges, origins, max_range, oriented)
    if len(edges) == 0:
        return out
    # Work relative to the first origin in float32: ranges of metres in an arena need ~0.1 mm,
    # well inside float32's precision there, and float32 halves the memory traffic.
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
        out[s:s + RAY_CHUNK] = t.min(axis=1)
    if np.isfinite(max_range):
        out[out > max_range] = np.inf
    return out


def _relevant_edges(edges: np.ndarray, origins: np.ndarray, max_range: float, oriented: bool) -> np.ndarray:
    """Drop the edges that face away from every origin (they can never be hit first)."""
    if not oriented:
        return edges
    centre = origins.mean(axis=0)
    spread = float(np.abs(origins - centre).max()) * 1.4143 + 1e-9     # >= the largest distance
    ex, ey = edges[:, 2] - edges[:, 0], edges[:, 3] - edges[:, 1]
    # Signed distance of the centre from each edge's line, positive on the outside (right).
    side = (centre[0] - edges[:, 0]) * ey - (centre[1] - edges[:, 1]) * ex
    return edges[side > -(spread + 1e-9) * np.hypot(ex, ey)]

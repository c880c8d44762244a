"""Exact 2-D ray casting against line segments, vectorized over rays and segments.

A pure kernel (numpy arrays in, ranges out) used by the lidar model; no physics, no world.
For M rays and N segments the cost is a handful of (M, N) array operations, done in chunks of
rays so memory stays bounded on worlds made from occupancy maps (thousands of edges).
"""

from __future__ import annotations

import numpy as np

#: Rays per chunk: bounds the (chunk, N) temporaries to a few MB for N in the thousands.
RAY_CHUNK = 512
#: Hits closer than this to the ray origin are ignored (an origin exactly on an edge) [m].
ORIGIN_EPS = 1e-6


def cast_rays(origins: np.ndarray, angles: np.ndarray, edges: np.ndarray,
              max_range: float = np.inf) -> np.ndarray:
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
    if np.isfinite(max_range):
        edges = _edges_near(edges, origins, max_range)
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
    dx_all, dy_all = np.cos(angles32), np.sin(angles32)
    for s in range(0, len(angles), RAY_CHUNK):
        px = rel[s:s + RAY_CHUNK, 0:1]
        py = rel[s:s + RAY_CHUNK, 1:2]
        dx = dx_all[s:s + RAY_CHUNK, None]
        dy = dy_all[s:s + RAY_CHUNK, None]
        denom = dx * ey - dy * ex                     # cross(d, e)
        with np.errstate(divide="ignore", invalid="ignore"):
            # p + t d = a + u e  ->  t = cross(a - p, e) / cross(d, e), u = cross(a - p, d) / cross(d, e)
            t = (a_cross_e - (px * ey - py * ex)) / denom
            u = ((ax * dy - ay * dx) - (px * dy - py * dx)) / denom
        miss = (t <= ORIGIN_EPS) | (u < 0.0) | (u > 1.0) | np.isnan(t)
        t[miss] = np.inf
        out[s:s + RAY_CHUNK] = t.min(axis=1)
    if np.isfinite(max_range):
        out[out > max_range] = np.inf
    return out


def _edges_near(edges: np.ndarray, origins: np.ndarray, radius: float) -> np.ndarray:
    """Edges that come within `radius` of the box around all origins (a cheap cull)."""
    lo = origins.min(axis=0) - radius
    hi = origins.max(axis=0) + radius
    xmin = np.minimum(edges[:, 0], edges[:, 2])
    xmax = np.maximum(edges[:, 0], edges[:, 2])
    ymin = np.minimum(edges[:, 1], edges[:, 3])
    ymax = np.maximum(edges[:, 1], edges[:, 3])
    keep = (xmax >= lo[0]) & (xmin <= hi[0]) & (ymax >= lo[1]) & (ymin <= hi[1])
    return edges[keep]

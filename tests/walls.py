"""Geometry for the tests of pictures: how far drawn points lie from the true walls."""

from __future__ import annotations

import math

import numpy as np


def square_edges(x: float, y: float, theta: float, size: float) -> np.ndarray:
    """(4, 4) edges x1, y1, x2, y2 [m] of a square footprint (a crate) centred at x, y."""
    c, s, h = math.cos(theta), math.sin(theta), size / 2.0
    corners = np.array([[h, h], [-h, h], [-h, -h], [h, -h]]) @ np.array([[c, s], [-s, c]]) + (x, y)
    return np.hstack([corners, np.roll(corners, -1, axis=0)])


def distance_to_edges(points, edges) -> np.ndarray:
    """(N,) distance [m] of each point (N, 2) to the nearest of the segments (M, 4)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    e = np.asarray(edges, dtype=np.float64).reshape(-1, 4)
    if not len(p):
        return np.zeros(0)
    a, ab = e[:, :2], e[:, 2:] - e[:, :2]
    ab2 = np.maximum((ab * ab).sum(-1), 1e-12)
    out = np.empty(len(p))
    chunk = max(1, 2_000_000 // max(len(e), 1))              # (points x edges) arrays of ~16 MB
    for i in range(0, len(p), chunk):
        q = p[i:i + chunk, None, :]
        t = np.clip(((q - a) * ab).sum(-1) / ab2, 0.0, 1.0)
        out[i:i + chunk] = np.linalg.norm(q - (a + t[..., None] * ab), axis=-1).min(axis=1)
    return out


def world_obstacles(world, crates=None) -> np.ndarray:
    """(M, 4) edges of what a lidar sees in `world`: its walls and its crates, at their world-file
    poses, or at `crates` [{"pose": [x, y, theta], "id"}] (a summary's) when given."""
    size = {c.tag_id: c.size for c in world.crates}
    if crates is None:
        squares = [square_edges(c.pose.x, c.pose.y, c.pose.theta, c.size) for c in world.crates]
    else:
        squares = [square_edges(*c["pose"][:3], size.get(c["id"], 0.15)) for c in crates]
    return np.vstack([np.asarray(world.edges, dtype=np.float64).reshape(-1, 4), *squares])


def dot_centres(mask: np.ndarray) -> np.ndarray:
    """(N, 2) pixel coordinates u, v of the cores of the dots in a boolean mask: the mask eroded
    by a 3 x 3 square, which leaves the pixels within about one of each dot's centre."""
    import cv2
    core = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8))
    v, u = np.nonzero(core)
    return np.column_stack([u, v]).astype(np.float64)

"""The static description of a world: walls, crates, start pose and named places.

A `World` is pure data (no physics): the simulator builds its pymunk space from it, the lidar
casts rays against `World.edges`, the renderers draw `World.polygons` (or `World.grid` for a
world made from an occupancy map). Worlds come from YAML files (`sim2d.worldfile`) or from
botlab `.map` grids (`sim2d.mapfile`); `sim2d.load_world(name_or_path)` picks the right one.

Frames and units: world frame, x forward/east, y left/north, metres and radians (REP-103).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Standard crate of the course's forklift event: a 0.15 m cube on a pallet [m].
DEFAULT_CRATE_SIZE = 0.15
#: Side of the black square of the AprilTag on a crate face [m].
DEFAULT_TAG_SIZE = 0.08
#: Height of the arena walls, used only by the camera renderer [m].
DEFAULT_WALL_HEIGHT = 0.3


@dataclass(frozen=True)
class Pose:
    """A planar pose in the world frame: x, y [m], theta [rad] wrapped to (-pi, pi]."""

    x: float
    y: float
    theta: float = 0.0

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.theta)


@dataclass(frozen=True)
class CrateSpec:
    """A crate as placed in the world file.

    `tag_id` is the AprilTag 36h11 id printed on the crate's faces; `pose` is the crate's
    centre and heading (the pallet opening faces +x of the crate frame, so a robot picks it up
    driving along the crate's -x direction); `size` is the side of the (square) crate [m];
    `tag_size` the black square of its tags [m]; `level` the stack level (0 on the floor).
    """

    tag_id: int
    pose: Pose
    size: float = DEFAULT_CRATE_SIZE
    tag_size: float = DEFAULT_TAG_SIZE
    level: int = 0


@dataclass(frozen=True)
class Grid:
    """An occupancy grid a world was made from: int8 log-odds, row = y, column = x.

    `cells[r, c]` covers [origin_x + c*resolution, +resolution) x [origin_y + r*resolution, ...).
    """

    cells: np.ndarray
    origin: tuple[float, float]
    resolution: float


@dataclass(frozen=True)
class World:
    """Everything static about a world.

    `polygons` are closed outlines of obstacles ((K, 2) arrays, metres); `edges` is the (N, 4)
    float64 array of every obstacle edge `x1, y1, x2, y2` that the lidar and physics use, each
    oriented with the obstacle's inside on its left (see `polygon_edges`);
    `bounds` is (xmin, ymin, xmax, ymax) of the interesting area, used for pictures.
    `places` maps names such as `home` to poses; `checkpoints` is the ordered route of a
    scripted drive or speed run, as poses.
    """

    name: str
    edges: np.ndarray
    polygons: tuple[np.ndarray, ...] = ()
    crates: tuple[CrateSpec, ...] = ()
    start: Pose = Pose(0.0, 0.0, 0.0)
    places: dict[str, Pose] = field(default_factory=dict)
    checkpoints: tuple[Pose, ...] = ()
    bounds: tuple[float, float, float, float] = (-1.0, -1.0, 1.0, 1.0)
    wall_height: float = DEFAULT_WALL_HEIGHT
    grid: Grid | None = None
    description: str = ""
    source: str = ""

    def place(self, name: str) -> Pose:
        """The named place `name` (`home` defaults to the start pose)."""
        if name in self.places:
            return self.places[name]
        if name == "home":
            return self.start
        raise KeyError(f"world {self.name!r} has no place {name!r}; it has {sorted(self.places)}")


def wrap_angle(theta: float) -> float:
    """Wrap an angle to (-pi, pi] [rad]."""
    wrapped = math.remainder(theta, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def polygon_edges(polygon: np.ndarray) -> np.ndarray:
    """The (K, 4) edges `x1, y1, x2, y2` of a closed polygon given as (K, 2) vertices,
    oriented counter-clockwise: the polygon's inside lies to the left of each edge.

    Every obstacle edge of a World follows this convention, which lets the lidar skip the
    edges that face away from it (a ray from outside enters a solid through a facing edge).
    """
    p = np.asarray(polygon, dtype=np.float64)
    q = np.roll(p, -1, axis=0)
    if np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]) < 0:      # clockwise: reverse
        p = p[::-1]
        q = np.roll(p, -1, axis=0)
    return np.hstack([p, q])


def thick_segment(a, b, thickness: float) -> np.ndarray:
    """The rectangle (4, 2) around the segment a->b, `thickness` wide [m]."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    d = b - a
    length = float(np.hypot(*d))
    if length == 0.0:
        raise ValueError("a wall segment needs two distinct end points")
    n = np.array([-d[1], d[0]]) / length * (thickness / 2.0)
    return np.array([a + n, b + n, b - n, a - n])


def box_polygon(center, size, angle: float = 0.0) -> np.ndarray:
    """The rectangle (4, 2) of a box with `center` (x, y), `size` (w, h) [m], `angle` [rad]."""
    cx, cy = center
    w, h = size
    local = np.array([[-w, -h], [w, -h], [w, h], [-w, h]], dtype=np.float64) / 2.0
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([cx, cy])


def bounds_of(points: np.ndarray, margin: float = 0.2) -> tuple[float, float, float, float]:
    """The axis-aligned bounds of (N, 2) points, grown by `margin` [m]."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return (-1.0, -1.0, 1.0, 1.0)
    lo = pts.min(axis=0) - margin
    hi = pts.max(axis=0) + margin
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def rasterize(world: World, shape: tuple[int, int], origin: tuple[float, float], resolution: float) -> np.ndarray:
    """A boolean (rows = y, cols = x) grid of the cells the world's obstacles cover: a cell is
    occupied when its centre lies inside an obstacle polygon (or, for a world made from a grid,
    inside an occupied cell of that grid)."""
    import cv2
    h, w = shape
    ox, oy = origin
    img = np.zeros((h, w), np.uint8)
    if world.polygons:
        scale = 1.0 / resolution
        for poly in world.polygons:
            pts = (np.asarray(poly) - (ox, oy)) * scale - 0.5      # cell centres sit at integers
            cv2.fillPoly(img, [np.round(pts * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    elif world.grid is not None:
        g = world.grid
        ys, xs = np.mgrid[0:h, 0:w]
        cx = ((ox + (xs + 0.5) * resolution) - g.origin[0]) / g.resolution
        cy = ((oy + (ys + 0.5) * resolution) - g.origin[1]) / g.resolution
        ix, iy = np.floor(cx).astype(int), np.floor(cy).astype(int)
        gh, gw = g.cells.shape
        ok = (ix >= 0) & (iy >= 0) & (ix < gw) & (iy < gh)
        img[ok] = (g.cells[iy[ok], ix[ok]] > 0).astype(np.uint8)
    return img.astype(bool)

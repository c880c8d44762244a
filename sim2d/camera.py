"""A pinhole camera for sim2d that renders the world well enough for a real AprilTag detector.

`CameraRenderer.render` draws what the robot's forward camera sees: a grey floor and a lighter
grey background, the walls of `World.edges` as vertical quads `World.wall_height` tall (light
beige, shaded by orientation so corners show), crates as cardboard boxes, and on their tag faces
the AprilTag 36h11 marker of the crate (black square `tag_size` wide on white paper). The images
are meant to be fed to `pupil_apriltags` or `cv2.aruco`, so perception code runs unchanged in sim.
`project_points` and `tag_corners_world` give the ground truth to compare detections with.

Frames and units (metres, radians, pixels):

- world: x forward, y left, z up (REP-103); the robot pose is (x, y, theta) on the floor (z = 0).
- camera mount: `CameraModel.mount_x/y/z` in the robot frame, `pitch` positive = tilted down.
- camera (optical) frame, OpenCV convention: x right, y down, z forward (depth).
- pixels: OpenCV convention, the centre of pixel (col, row) is at (col, row); with the default
  `cx = 319.5` the optical axis goes through the middle of a 640 px wide image.
  `pupil_apriltags` puts pixel centres at +0.5 (its corners are ~0.5 px right/down of ours:
  subtract `APRILTAG_PIXEL_OFFSET` before comparing); OpenCV's `CORNER_REFINE_APRILTAG` does
  the same; the other OpenCV refinements use our convention.

Tag layout: a 36h11 marker is 10 x 10 modules: 6 x 6 data bits, a one-module black ring (the
"black square", 8 modules = `tag_size` wide) and the white quiet zone outside it. Here the white
paper is two modules wide around the black square (one if two do not fit on the crate face),
centred on the face. The marker image is the official AprilTag image (`apriltag-imgs`): OpenCV
5.1's `generateImageMarker` draws 36h11 markers rotated 180 degrees from it, which is detected
at run time and undone, so the tags and corner orders here match a tag printed from the official
images. A tag is upright on its face: the top of the marker points up (+z).

Rendering: painter's algorithm with an exact back-to-front order (walls and crate footprints are
disjoint convex shapes in the plane, so their occlusion order from the eye is acyclic), polygons
clipped at the near plane (Sutherland-Hodgman, z_cam >= near), tags textured by
`cv2.warpPerspective` through the exact plane homography from a per-id mip pyramid (texel about
one pixel, so bilinear sampling approximates area coverage and edges stay sub-pixel accurate).
Assumes |pitch| well below 60 degrees (the renderer culls what is behind the camera in the plane).
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

from .raycast import first_hits
from .world import DEFAULT_CRATE_SIZE, DEFAULT_TAG_SIZE, World

#: pupil_apriltags (and OpenCV's CORNER_REFINE_APRILTAG) report pixel coordinates this much larger
#: than the OpenCV convention used by `project_points` (pixel centres at +0.5) [px].
APRILTAG_PIXEL_OFFSET = 0.5

#: Colours (BGR).
FLOOR_BGR = (118, 118, 118)
BACKGROUND_BGR = (188, 188, 188)
WALL_BGR = (170, 208, 226)  # light beige
CRATE_BGR = (88, 138, 184)  # cardboard
TAG_WHITE = 242  # printed paper
TAG_BLACK = 22  # printed ink

#: White border around the tag's black square, in modules (falls back to 1 if 2 do not fit).
TAG_BORDER_MODULES = 2
#: Modules across the black square of a 36h11 tag (6 data + 2 border).
TAG_BLACK_MODULES = 8

_SHADE_PHASE = 0.4  # [rad] orientation of the brightest wall direction (shading by orientation)
_EPS_FORWARD = 1e-3  # [m] plane culling: what is closer than this ahead of the eye is dropped
_MIP_MAX = 64  # texels per module of the finest texture level
_SHIFT = 4  # sub-pixel bits for cv2.fillConvexPoly
_NOISE_PAD = 32

# --- official tag36h11 layout, used only to find OpenCV's rotation of the marker images -------
_TAG36H11_ID0 = 0x0000000D7E00984B
_TAG36H11_BIT_X = (1, 2, 3, 4, 5, 2, 3, 4, 3, 6, 6, 6, 6, 6, 5, 5, 5, 4,
                   6, 5, 4, 3, 2, 5, 4, 3, 4, 1, 1, 1, 1, 1, 2, 2, 2, 3)
_TAG36H11_BIT_Y = (1, 1, 1, 1, 1, 2, 2, 2, 3, 1, 2, 3, 4, 5, 2, 3, 4, 3,
                   6, 6, 6, 6, 6, 5, 5, 5, 4, 6, 5, 4, 3, 2, 5, 4, 3, 4)


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics and mounting of the robot's pinhole camera (no lens distortion).

    Intrinsics: `width`, `height` [px]; `fx`, `fy` focal lengths [px]; `cx`, `cy` principal point
    [px, OpenCV pixel-centre convention]. Mounting in the robot frame: `mount_x` forward of the
    robot centre [m], `mount_y` to the left [m], `mount_z` above the floor [m], `pitch` [rad]
    (positive = tilted down). `near` is the clip plane [m, along the optical axis]: nearer than
    anything the robot carries (a crate on the tines stands 1 cm before the lens and fills the
    image, as on the robot; a 2 cm plane once clipped it away, and the camera saw through it);
    `max_distance` the range beyond which walls and crates are not drawn [m, in the floor plane].
    `noise_sigma` is the standard deviation of the per-pixel sensor noise added when the renderer
    has a seed [grey levels].
    """

    width: int = 640
    height: int = 480
    fx: float = 500.0
    fy: float = 500.0
    cx: float = 319.5
    cy: float = 239.5
    mount_x: float = 0.08
    mount_y: float = 0.0
    mount_z: float = 0.10
    pitch: float = 0.0
    near: float = 0.005
    max_distance: float = 6.0
    noise_sigma: float = 2.0

    def intrinsic_matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K [px]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def camera_params(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) for `pupil_apriltags.Detector.detect(camera_params=...)` [px]
        (add `APRILTAG_PIXEL_OFFSET` to cx, cy for pupil's own pixel convention)."""
        return (self.fx, self.fy, self.cx, self.cy)

    def camera_pose(self, robot_pose) -> tuple[np.ndarray, np.ndarray]:
        """The camera centre C (3,) in the world [m] and the rotation R (3, 3) taking world
        vectors to the optical frame: `x_cam = R @ (p_world - C)`."""
        x, y, theta = (float(v) for v in robot_pose)
        c, s = math.cos(theta), math.sin(theta)
        centre = np.array([x + c * self.mount_x - s * self.mount_y,
                           y + s * self.mount_x + c * self.mount_y,
                           self.mount_z])
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        forward = (cp * c, cp * s, -sp)
        left = (-s, c, 0.0)
        up = (sp * c, sp * s, cp)
        rot = np.array([[-left[0], -left[1], -left[2]],
                        [-up[0], -up[1], -up[2]],
                        list(forward)])
        return centre, rot


@dataclass(frozen=True)
class CrateView:
    """What the renderer needs of one crate right now.

    `tag_id`: AprilTag 36h11 id. `x`, `y`: crate centre in the world [m]; `theta`: heading [rad]
    (the crate's +x face is the pallet front). `z`: height of the crate's bottom above the floor
    [m] (0 on the floor, > 0 lifted or stacked). `size`: side of the cube [m]. `tag_size`: side of
    the tag's black square [m]. `tag_faces`: the faces carrying the tag, as angles in the crate
    frame [rad] (0 = +x face, pi/2 = +y face, ...; snapped to the nearest quarter turn).
    """

    tag_id: int
    x: float
    y: float
    theta: float = 0.0
    z: float = 0.0
    size: float = DEFAULT_CRATE_SIZE
    tag_size: float = DEFAULT_TAG_SIZE
    tag_faces: tuple[float, ...] = (0.0,)


def _face_index(face: float) -> int:
    """The side face (0..3 = +x, +y, -x, -y of the crate frame) nearest to angle `face`."""
    return int(round(float(face) / (math.pi / 2.0))) % 4


def _border_modules(crate: CrateView) -> int:
    module = crate.tag_size / TAG_BLACK_MODULES
    if (TAG_BLACK_MODULES + 2 * TAG_BORDER_MODULES) * module <= 0.95 * crate.size:
        return TAG_BORDER_MODULES
    return 1


def _face_frame(crate: CrateView, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre (3,), outward normal (3,) and 'right' (3,) (as seen from outside) of side face k."""
    ang = crate.theta + k * math.pi / 2.0
    n = np.array([math.cos(ang), math.sin(ang), 0.0])
    right = np.array([-n[1], n[0], 0.0])  # z x n: viewer's right when facing the face
    centre = np.array([crate.x, crate.y, crate.z + crate.size / 2.0]) + n * (crate.size / 2.0)
    return centre, n, right


def _split_crossing_edges(edges: np.ndarray) -> np.ndarray:
    """`edges` (N, 4) with every edge cut where another edge crosses or touches its interior,
    so that the pieces meet only at end points (then the painter's order is exact)."""
    n = len(edges)
    if n < 2:
        return edges
    p, d = edges[:, :2], edges[:, 2:] - edges[:, :2]
    rx = p[None, :, 0] - p[:, None, 0]  # [i, j]: p_j - p_i
    ry = p[None, :, 1] - p[:, None, 1]
    den = d[:, None, 0] * d[None, :, 1] - d[:, None, 1] * d[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        si = (rx * d[None, :, 1] - ry * d[None, :, 0]) / den  # along edge i
        sj = (rx * d[:, None, 1] - ry * d[:, None, 0]) / den  # along edge j
    tol = 1e-9
    hit = (np.abs(den) > 1e-12) & (si > tol) & (si < 1 - tol) & (sj >= -tol) & (sj <= 1 + tol)
    pieces = []
    for i in range(n):
        cuts = np.sort(si[i, hit[i]])
        ts = np.concatenate([[0.0], cuts, [1.0]])
        for t0, t1 in zip(ts[:-1], ts[1:]):
            if t1 - t0 > 1e-9:
                pieces.append(np.concatenate([p[i] + t0 * d[i], p[i] + t1 * d[i]]))
    return np.array(pieces).reshape(-1, 4)


def _clip_near(pts: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a convex polygon (K, 3) in camera coordinates to z >= near."""
    out = []
    k = len(pts)
    for i in range(k):
        p, q = pts[i], pts[(i + 1) % k]
        p_in, q_in = p[2] >= near, q[2] >= near
        if p_in:
            out.append(p)
        if p_in != q_in:
            t = (near - p[2]) / (q[2] - p[2])
            out.append(p + t * (q - p))
    return np.array(out) if out else np.zeros((0, 3))


def _official_rotation() -> int:
    """k such that np.rot90(OpenCV's 36h11 marker image, k) is the official AprilTag image."""
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    cv_bits = cv2.aruco.generateImageMarker(dictionary, 0, TAG_BLACK_MODULES, borderBits=1) > 127
    official = np.zeros((8, 8), dtype=bool)
    for i, (bx, by) in enumerate(zip(_TAG36H11_BIT_X, _TAG36H11_BIT_Y)):
        if (_TAG36H11_ID0 >> (35 - i)) & 1:
            official[by, bx] = True
    for k in range(4):
        if np.array_equal(np.rot90(cv_bits, k), official):
            return k
    raise RuntimeError("OpenCV's DICT_APRILTAG_36h11 marker 0 does not match the official tag")


_ROTATION: int | None = None


def opencv_rotation() -> int:
    """Quarter turns (np.rot90) from OpenCV's generated 36h11 images to the official ones
    (2 with OpenCV 5.1; 0 once OpenCV draws them like apriltag-imgs)."""
    global _ROTATION
    if _ROTATION is None:
        _ROTATION = _official_rotation()
    return _ROTATION


class _TagTextures:
    """Per (tag id, border) mip pyramid of BGR tag images (paper included), built once."""

    def __init__(self) -> None:
        self._dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
        self._cache: dict[tuple[int, int], dict[int, np.ndarray]] = {}

    def levels(self, tag_id: int, border: int) -> dict[int, np.ndarray]:
        key = (int(tag_id), int(border))
        levels = self._cache.get(key)
        if levels is None:
            side = TAG_BLACK_MODULES * _MIP_MAX
            marker = cv2.aruco.generateImageMarker(self._dictionary, key[0], side, borderBits=1)
            marker = np.ascontiguousarray(np.rot90(marker, opencv_rotation()))
            grey: np.ndarray = np.where(marker > 127, TAG_WHITE, TAG_BLACK).astype(np.uint8)
            pad = border * _MIP_MAX
            grey = cv2.copyMakeBorder(grey, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=TAG_WHITE)
            levels = {}
            ppm = _MIP_MAX
            img = grey
            while ppm >= 1:
                levels[ppm] = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
                ppm //= 2
                if ppm >= 1:  # exact 2x2 box filter: module edges stay on texel edges
                    img = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2),
                                     interpolation=cv2.INTER_AREA)
            self._cache[key] = levels
        return levels


_TEXTURES: _TagTextures | None = None


def _textures() -> _TagTextures:
    global _TEXTURES
    if _TEXTURES is None:
        _TEXTURES = _TagTextures()
    return _TEXTURES


def tag_corners_world(crate: CrateView, face: float = 0.0, order: str = "apriltag") -> np.ndarray:
    """The 4 corners (4, 3) of the black square of the tag on `face` of `crate`, world [m].

    `order="apriltag"` (default): the order `pupil_apriltags` reports them for an upright tag,
    as seen by a viewer facing the tag: bottom-left, bottom-right, top-right, top-left
    (counter-clockwise on screen). `order="opencv"`: the order `cv2.aruco.ArucoDetector` reports
    for the same tag (clockwise on screen, starting at the corner OpenCV's marker image has at
    its top-left: with OpenCV 5.1 that is bottom-right, bottom-left, top-left, top-right).
    """
    centre, _n, right = _face_frame(crate, _face_index(face))
    h = crate.tag_size / 2.0
    up = np.array([0.0, 0.0, 1.0])
    # (right, up) coordinates of the corners, clockwise on screen from top-left
    cw = [(-h, h), (h, h), (h, -h), (-h, -h)]
    if order == "apriltag":
        ru = [cw[3], cw[2], cw[1], cw[0]]
    elif order == "opencv":
        k = opencv_rotation()
        ru = [cw[(j - k) % 4] for j in range(4)]
    else:
        raise ValueError(f"order must be 'apriltag' or 'opencv', not {order!r}")
    return np.array([centre + a * right + b * up for a, b in ru])


#: Horizontal rays per image column used to find the walls that show (see _visible_walls).
OCCLUSION_RAYS_PER_COLUMN = 1.25


class CameraRenderer:
    """Renders camera images of `world` plus moving crates; see the module docstring.

    `seed`: None (default) renders noise-free images; an int adds mild per-pixel Gaussian noise
    (`model.noise_sigma`) drawn from `np.random.default_rng(seed)` (a fixed noise field, randomly
    shifted each frame), so the same seed and inputs give byte-identical image sequences.
    """

    def __init__(self, world: World, model: CameraModel = CameraModel(), seed: int | None = None):
        self.world = world
        self.model = model
        edges = np.asarray(world.edges, dtype=np.float64).reshape(-1, 4)
        keep = np.hypot(edges[:, 2] - edges[:, 0], edges[:, 3] - edges[:, 1]) > 1e-9
        self._edges = _split_crossing_edges(edges[keep])
        self._wall_height = float(world.wall_height)
        self._K = model.intrinsic_matrix()
        self._tan_range = self._horizontal_tangent_range()
        self._rng = None if seed is None else np.random.default_rng(seed)
        self._noise_pos = self._noise_neg = None
        if self._rng is not None and model.noise_sigma > 0:
            shape = (model.height + _NOISE_PAD, model.width + _NOISE_PAD, 3)
            field = np.rint(self._rng.normal(0.0, model.noise_sigma, shape))
            self._noise_pos = np.clip(field, 0, 255).astype(np.uint8)
            self._noise_neg = np.clip(-field, 0, 255).astype(np.uint8)
        self._background = self._make_background()

    # --- geometry helpers --------------------------------------------------------------------
    def _horizontal_tangent_range(self) -> tuple[float, float]:
        """Range of lateral/forward tangents (in the camera's yaw frame) the image can see."""
        m = self.model
        _c, rot = m.camera_pose((0.0, 0.0, 0.0))
        lo, hi = math.inf, -math.inf
        for u in (-0.5, m.width - 0.5):
            for v in (-0.5, m.height - 0.5):
                d = rot.T @ np.array([(u - m.cx) / m.fx, (v - m.cy) / m.fy, 1.0])
                if d[0] <= 1e-6:
                    return (-math.inf, math.inf)
                t = d[1] / d[0]
                lo, hi = min(lo, t), max(hi, t)
        return (lo - 0.02, hi + 0.02)

    def _make_background(self) -> np.ndarray:
        m = self.model
        img = np.empty((m.height, m.width, 3), dtype=np.uint8)
        horizon = m.cy - m.fy * math.tan(m.pitch)  # row of the horizon [px]
        split = int(min(max(math.floor(horizon + 0.5), 0), m.height))
        img[:split] = BACKGROUND_BGR
        img[split:] = FLOOR_BGR
        return img

    def project_points(self, robot_pose, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) (col, row; NaN behind the camera) and depths z_cam (N,) [m] of world
        points (N, 3) [m] seen from the camera of a robot at `robot_pose` (x, y, theta)."""
        centre, rot = self.model.camera_pose(robot_pose)
        pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        cam = (pts - centre) @ rot.T
        depth = cam[:, 2].copy()
        with np.errstate(divide="ignore", invalid="ignore"):
            pix = np.stack([self.model.fx * cam[:, 0] / depth + self.model.cx,
                            self.model.fy * cam[:, 1] / depth + self.model.cy], axis=1)
        pix[depth <= 1e-9] = np.nan
        return pix, depth

    @staticmethod
    def tag_corners_world(crate: CrateView, face: float = 0.0, order: str = "apriltag") -> np.ndarray:
        """See the module function `tag_corners_world`."""
        return tag_corners_world(crate, face, order)

    # --- rendering ---------------------------------------------------------------------------
    def render(self, robot_pose, crates: Sequence[CrateView] = ()) -> np.ndarray:
        """The (H, W, 3) uint8 BGR image seen from a robot at `robot_pose` (x, y, theta)."""
        m = self.model
        centre, rot = m.camera_pose(robot_pose)
        img = self._background.copy()
        theta = float(robot_pose[2])
        c, s = math.cos(theta), math.sin(theta)

        # --- plane (2D) description of candidate objects in the camera's yaw frame ----------
        # segments (a = forward, b = left) relative to the eye; walls: one segment; crates: 4.
        visible_walls = self._visible_walls(centre, theta)
        e = self._edges[visible_walls]
        if len(e):
            dx1, dy1 = e[:, 0] - centre[0], e[:, 1] - centre[1]
            dx2, dy2 = e[:, 2] - centre[0], e[:, 3] - centre[1]
            wall_segs = np.stack([c * dx1 + s * dy1, -s * dx1 + c * dy1,
                                  c * dx2 + s * dy2, -s * dx2 + c * dy2], axis=1)
        else:
            wall_segs = np.zeros((0, 4))
        crate_list = list(crates)
        crate_segs = []
        for crate in crate_list:
            cc, ss = math.cos(crate.theta), math.sin(crate.theta)
            h = crate.size / 2.0
            corners = np.array([[h, h], [-h, h], [-h, -h], [h, -h]]) @ np.array([[cc, ss], [-ss, cc]])
            corners += (crate.x - centre[0], crate.y - centre[1])
            rel = np.stack([c * corners[:, 0] + s * corners[:, 1],
                            -s * corners[:, 0] + c * corners[:, 1]], axis=1)
            crate_segs.append(np.hstack([rel, np.roll(rel, -1, axis=0)]))
        n_walls = len(wall_segs)
        all_segs = np.vstack([wall_segs, *crate_segs])
        owner = np.concatenate([np.arange(n_walls), np.repeat(n_walls + np.arange(len(crate_list)), 4)])
        order = []
        if len(all_segs):
            order = self._visible_order(all_segs, owner.astype(int), n_walls + len(crate_list),
                                        crate_list, n_walls, centre[2])
        if order:
            wall_cam = self._wall_quads_cam(centre, rot) if n_walls else None
            for obj in order:
                if obj < n_walls:
                    self._draw_wall(img, int(visible_walls[obj]), wall_cam)
                else:
                    self._draw_crate(img, crate_list[obj - n_walls], centre, rot)

        if self._noise_pos is not None:
            dy, dx = (int(v) for v in self._rng.integers(0, _NOISE_PAD + 1, size=2))  # type: ignore[union-attr]  # set with _noise_pos
            win = (slice(dy, dy + m.height), slice(dx, dx + m.width))
            cv2.add(img, self._noise_pos[win], dst=img)
            cv2.subtract(img, self._noise_neg[win], dst=img)  # type: ignore[index]  # set with _noise_pos
        return img

    def _visible_walls(self, centre, theta: float) -> np.ndarray:
        """Indices of the wall edges that can show in this frame.

        Walls are equal-height prisms standing on the floor, so with the eye below their top a
        wall shows exactly where it is the first wall along some horizontal ray from the eye:
        cast `OCCLUSION_RAYS_PER_COLUMN` rays per image column across the field of view and keep
        the edges they hit first (a sliver narrower than a column may be dropped). With the eye
        above the walls every edge is kept.
        """
        n = len(self._edges)
        if n == 0 or centre[2] >= self._wall_height:
            return np.arange(n)
        tmin, tmax = self._tan_range
        count = int(self.model.width * OCCLUSION_RAYS_PER_COLUMN)
        candidates = np.arange(n)
        if math.isfinite(tmin) and math.isfinite(tmax):
            angles = theta + np.arctan(np.linspace(tmin, tmax, count))
            # Only edges that may cross the field-of-view wedge (a conservative test).
            e = self._edges
            c, s = math.cos(theta), math.sin(theta)
            ends = []
            for x, y in ((e[:, 0], e[:, 1]), (e[:, 2], e[:, 3])):
                dx, dy = x - centre[0], y - centre[1]
                ends.append((c * dx + s * dy, -s * dx + c * dy))      # (forward, left) [m]
            (a1, b1), (a2, b2) = ends
            outside = (a1 <= 0) & (a2 <= 0)
            outside |= (b1 - tmax * a1 > 0) & (b2 - tmax * a2 > 0)
            outside |= (b1 - tmin * a1 < 0) & (b2 - tmin * a2 < 0)
            candidates = np.flatnonzero(~outside)
            if len(candidates) == 0:
                return candidates
        else:
            angles = theta + np.linspace(-math.pi, math.pi, 4 * count, endpoint=False)
        origins = np.broadcast_to(np.asarray(centre[:2], dtype=np.float64), (len(angles), 2))
        _, hit = first_hits(origins, angles, self._edges[candidates], max_range=self.model.max_distance)
        return candidates[np.unique(hit[hit >= 0])]

    def _visible_order(self, segs, owner, n_obj, crate_list, n_walls, eye_z) -> list[int]:
        """Indices of visible objects, back to front."""
        a1, b1, a2, b2 = segs[:, 0].copy(), segs[:, 1].copy(), segs[:, 2].copy(), segs[:, 3].copy()
        eps = _EPS_FORWARD
        in1, in2 = a1 >= eps, a2 >= eps
        alive = in1 | in2
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (eps - a1) / (a2 - a1)
        fix1 = alive & ~in1
        b1[fix1] = b1[fix1] + t[fix1] * (b2[fix1] - b1[fix1])
        a1[fix1] = eps
        fix2 = alive & ~in2
        b2[fix2] = b1[fix2] + (eps - a1[fix2]) / (a2[fix2] - a1[fix2]) * (b2[fix2] - b1[fix2])
        a2[fix2] = eps
        # distance from the eye to each (whole) segment, for range culling
        da, db = segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]
        ll = da * da + db * db
        w = np.clip(-(segs[:, 0] * da + segs[:, 1] * db) / np.where(ll > 0, ll, 1.0), 0.0, 1.0)
        dist = np.hypot(segs[:, 0] + w * da, segs[:, 1] + w * db)
        t1, t2 = b1 / np.where(alive, a1, 1.0), b2 / np.where(alive, a2, 1.0)
        lo_s, hi_s = np.minimum(t1, t2), np.maximum(t1, t2)
        lo_s[~alive], hi_s[~alive] = np.inf, -np.inf
        lo = np.full(n_obj, np.inf)
        hi = np.full(n_obj, -np.inf)
        near = np.full(n_obj, np.inf)
        np.minimum.at(lo, owner, lo_s)
        np.maximum.at(hi, owner, hi_s)
        np.minimum.at(near, owner, dist)
        tmin, tmax = self._tan_range
        visible = (hi >= lo) & (hi >= tmin) & (lo <= tmax) & (near <= self.model.max_distance)
        idx = np.flatnonzero(visible)
        if len(idx) <= 1:
            return idx.tolist()
        # segments of the visible objects (clipped), grouped by object
        seg_mask = alive & visible[owner]
        sidx = np.flatnonzero(seg_mask)
        sidx = sidx[np.argsort(owner[sidx], kind="stable")]
        s_owner = owner[sidx]
        pa, pb = a1[sidx], b1[sidx]
        qa, qb = a2[sidx] - pa, b2[sidx] - pb
        # pairs of visible objects with overlapping angular intervals
        li, lj = lo[idx], hi[idx]
        ov_lo = np.maximum(li[:, None], li[None, :])
        ov_hi = np.minimum(lj[:, None], lj[None, :])
        ov_lo = np.maximum(ov_lo, tmin)
        ov_hi = np.minimum(ov_hi, tmax)
        iu, ju = np.triu_indices(len(idx), 1)
        overlap = ov_hi[iu, ju] - ov_lo[iu, ju] > 1e-9
        iu, ju = iu[overlap], ju[overlap]
        k = len(idx)
        front = np.zeros((k, k), dtype=bool)  # front[i, j]: i occludes j (draw j first)
        if len(iu):
            tm = 0.5 * (ov_lo[iu, ju] + ov_hi[iu, ju])[:, None]  # (P, 1) ray tangents
            det = tm * qa[None, :] - qb[None, :]
            with np.errstate(divide="ignore", invalid="ignore"):
                sd = (qa[None, :] * pb[None, :] - pa[None, :] * qb[None, :]) / det
                wd = (pb[None, :] - tm * pa[None, :]) / det
            hit = np.where((wd >= -1e-9) & (wd <= 1 + 1e-9) & (sd > 0) & np.isfinite(sd), sd, np.inf)
            # nearest hit per object: reduce over each object's segment block
            local = np.searchsorted(idx, s_owner)  # visible-object index of each segment
            starts = np.flatnonzero(np.r_[True, local[1:] != local[:-1]])
            dobj = np.minimum.reduceat(hit, starts, axis=1)  # (P, k) (every visible obj has segs)
            rows = np.arange(len(iu))
            di, dj = dobj[rows, iu], dobj[rows, ju]
            bad = ~np.isfinite(di) | ~np.isfinite(dj)
            di = np.where(bad, near[idx][iu], di)
            dj = np.where(bad, near[idx][ju], dj)
            front[iu, ju] = di < dj
            front[ju, iu] = dj < di
            # stacked crates share a footprint: order them by vertical distance from the eye
            for p in np.flatnonzero((idx[iu] >= n_walls) & (idx[ju] >= n_walls)):
                ci, cj = crate_list[idx[iu[p]] - n_walls], crate_list[idx[ju[p]] - n_walls]
                if math.hypot(ci.x - cj.x, ci.y - cj.y) < 0.5 * (ci.size + cj.size):
                    gi = max(ci.z - eye_z, eye_z - (ci.z + ci.size), 0.0)
                    gj = max(cj.z - eye_z, eye_z - (cj.z + cj.size), 0.0)
                    front[iu[p], ju[p]] = gi < gj
                    front[ju[p], iu[p]] = gj < gi
        # Kahn: draw an object once everything it occludes is drawn
        nd = near[idx]
        remaining = np.ones(k, dtype=bool)
        out: list[int] = []
        while remaining.any():
            blocked = (front & remaining[None, :]).any(axis=1)
            ready = np.flatnonzero(remaining & ~blocked)
            if len(ready) == 0:  # numerical cycle: break it with the farthest object
                rem = np.flatnonzero(remaining)
                ready = rem[[int(np.argmax(nd[rem]))]]
            ready = ready[np.argsort(-nd[ready], kind="stable")]
            out.extend(int(idx[r]) for r in ready)
            remaining[ready] = False
        return out

    def _wall_quads_cam(self, centre, rot) -> np.ndarray:
        e = self._edges
        n = len(e)
        h = self._wall_height
        quads = np.empty((n, 4, 3))
        quads[:, 0, :2] = e[:, 0:2]
        quads[:, 1, :2] = e[:, 2:4]
        quads[:, 2, :2] = e[:, 2:4]
        quads[:, 3, :2] = e[:, 0:2]
        quads[:, 0:2, 2] = 0.0
        quads[:, 2:4, 2] = h
        return (quads - centre) @ rot.T

    def _fill(self, img, pts_cam: np.ndarray, color) -> np.ndarray | None:
        """Clip, project and fill a convex polygon; returns its pixel outline or None."""
        near = self.model.near
        if np.any(pts_cam[:, 2] < near):
            pts_cam = _clip_near(pts_cam, near)
            if len(pts_cam) < 3:
                return None
        pix = (pts_cam[:, :2] / pts_cam[:, 2:3]) * (self.model.fx, self.model.fy) + (self.model.cx, self.model.cy)
        lim = 1e6
        if np.any(np.abs(pix) > lim):
            pix = np.clip(pix, -lim, lim)
        cv2.fillConvexPoly(img, np.rint(pix * (1 << _SHIFT)).astype(np.int32), color,
                           lineType=cv2.LINE_AA, shift=_SHIFT)
        return pix

    @staticmethod
    def _shade(color, normal_xy, top: bool = False) -> tuple[int, int, int]:
        if top:
            f = 1.06
        else:
            # by orientation (opposite faces alike): adjacent walls differ, so corners show
            ang = math.atan2(normal_xy[1], normal_xy[0])
            f = 0.88 + 0.12 * math.cos(2.0 * (ang - _SHADE_PHASE))
        return tuple(int(min(255, round(ch * f))) for ch in color)  # type: ignore[return-value]  # three channels

    def _draw_wall(self, img, i, wall_cam) -> None:
        x1, y1, x2, y2 = self._edges[i]
        self._fill(img, wall_cam[i], self._shade(WALL_BGR, (y1 - y2, x2 - x1)))

    def _draw_crate(self, img, crate: CrateView, centre, rot) -> None:
        h = crate.size / 2.0
        z0, z1 = crate.z, crate.z + crate.size
        tag_faces = {_face_index(f) for f in crate.tag_faces}
        for k in range(4):
            fc, n, right = _face_frame(crate, k)
            if float(np.dot(n, centre - fc)) <= 0.0:
                continue
            pts = np.array([fc - right * h + (0, 0, -h), fc + right * h + (0, 0, -h),
                            fc + right * h + (0, 0, h), fc - right * h + (0, 0, h)])
            if self._fill(img, (pts - centre) @ rot.T, self._shade(CRATE_BGR, n[:2])) is not None \
                    and k in tag_faces:
                self._draw_tag(img, crate, fc, right, centre, rot)
        if centre[2] > z1 or centre[2] < z0:
            zc = z1 if centre[2] > z1 else z0
            cc, ss = math.cos(crate.theta), math.sin(crate.theta)
            local = np.array([[h, h], [-h, h], [-h, -h], [h, -h]])
            xy = local @ np.array([[cc, ss], [-ss, cc]]) + (crate.x, crate.y)
            pts = np.column_stack([xy, np.full(4, zc)])
            color = self._shade(CRATE_BGR, (0, 0), top=True) if zc == z1 else \
                tuple(int(ch * 0.6) for ch in CRATE_BGR)
            self._fill(img, (pts - centre) @ rot.T, color)

    def _draw_tag(self, img, crate: CrateView, fc, right, centre, rot) -> None:
        m = self.model
        border = _border_modules(crate)
        n_mod = TAG_BLACK_MODULES + 2 * border
        paper = crate.tag_size * n_mod / TAG_BLACK_MODULES
        up = np.array([0.0, 0.0, 1.0])
        hp = paper / 2.0
        quad = np.array([fc - right * hp + up * hp, fc + right * hp + up * hp,
                         fc + right * hp - up * hp, fc - right * hp - up * hp])
        cam = (quad - centre) @ rot.T
        clipped = bool(np.any(cam[:, 2] < m.near))
        if clipped:
            cam = _clip_near(cam, m.near)
            if len(cam) < 3:
                return
        pix = (cam[:, :2] / cam[:, 2:3]) * (m.fx, m.fy) + (m.cx, m.cy)
        x0 = max(int(math.floor(pix[:, 0].min())), 0)
        y0 = max(int(math.floor(pix[:, 1].min())), 0)
        x1 = min(int(math.ceil(pix[:, 0].max())) + 1, m.width)
        y1 = min(int(math.ceil(pix[:, 1].max())) + 1, m.height)
        if x1 <= x0 or y1 <= y0:
            return
        # texture level: texels per module <= projected pixels per module (<= 2x magnification)
        if clipped:
            ppm_img = float(_MIP_MAX)
        else:
            sides = np.hypot(*(np.roll(pix, -1, axis=0) - pix).T)
            ppm_img = float(sides.max()) / n_mod
        ppm = 1
        while ppm * 2 <= min(ppm_img, _MIP_MAX):
            ppm *= 2
        tex = _textures().levels(crate.tag_id, border)[ppm]
        n_tex = tex.shape[0]
        # homography texture (col, row) -> image: u = a*col + c0 (right), v = a*row + c0 (down)
        scale = paper / n_tex
        c0 = 0.5 * scale - hp
        r_right, r_up = rot @ right, rot @ up
        cols = np.column_stack([scale * r_right, -scale * r_up,
                                rot @ (fc - centre) + c0 * r_right - c0 * r_up])
        hom = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]]) @ (self._K @ cols)
        roi = img[y0:y1, x0:x1]
        out = roi.copy()
        cv2.warpPerspective(tex, hom, (x1 - x0, y1 - y0), dst=out, flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_TRANSPARENT)
        if clipped:
            mask = np.zeros(out.shape[:2], dtype=np.uint8)
            poly = np.rint((pix - (x0, y0)) * (1 << _SHIFT)).astype(np.int32)
            cv2.fillConvexPoly(mask, poly, 255, shift=_SHIFT)
            np.copyto(roi, out, where=(mask > 0)[:, :, None])
        else:
            roi[...] = out


# --- benchmark -------------------------------------------------------------------------------
def _bench_world() -> World:
    """A 4 m x 3 m arena with a few thick interior walls (~30 edges)."""
    from botlab.sim2d.world import polygon_edges, thick_segment

    outline = np.array([[-2.0, -1.5], [2.0, -1.5], [2.0, 1.5], [-2.0, 1.5]])
    polys = [outline]
    for a, b in [((-1.0, -1.5), (-1.0, 0.3)), ((0.0, 1.5), (0.0, 0.6)), ((1.0, -1.5), (1.0, -0.5)),
                 ((-2.0, 0.8), (-1.4, 0.8)), ((1.2, 0.7), (2.0, 0.7)), ((-0.5, -0.6), (0.4, -0.6))]:
        polys.append(thick_segment(a, b, 0.05))
    edges = np.vstack([polygon_edges(p) for p in polys])
    return World(name="bench", edges=edges, polygons=tuple(polys), bounds=(-2.0, -1.5, 2.0, 1.5))


def benchmark_render(n_frames: int = 200, seed: int | None = None) -> dict:
    """Time `render` on a typical scene (~30 wall edges, two crates in view, moving robot).

    Returns {"mean_ms", "median_ms", "p95_ms", "n_frames", "edges", "width", "height"}.
    """
    world = _bench_world()
    renderer = CameraRenderer(world, seed=seed)
    crates = [CrateView(tag_id=3, x=1.35, y=0.15, theta=math.pi),
              CrateView(tag_id=7, x=1.6, y=-0.35, theta=math.pi - 0.4, tag_faces=(0.0, math.pi))]
    renderer.render((0.5, 0.0, 0.0), crates)  # warm the texture cache
    times = []
    for i in range(n_frames):
        pose = (0.4 + 0.3 * i / n_frames, 0.05 * math.sin(i * 0.1), 0.2 * math.sin(i * 0.05))
        t0 = time.perf_counter()
        renderer.render(pose, crates)
        times.append((time.perf_counter() - t0) * 1e3)
    times.sort()
    return {"mean_ms": statistics.fmean(times), "median_ms": statistics.median(times),
            "p95_ms": times[min(len(times) - 1, int(0.95 * len(times)))], "n_frames": n_frames,
            "edges": int(len(world.edges)), "width": renderer.model.width,
            "height": renderer.model.height}


if __name__ == "__main__":  # python -m botlab.sim2d.camera
    import json

    print(json.dumps(benchmark_render()))

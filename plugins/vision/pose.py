"""Tag poses from detections: `TagPoseEstimator`, `TagSizes`, `CameraExtrinsics`, `load_intrinsics`.

Frames (metres, radians):

- tag frame: origin at the centre of the black square, x to the right and y down as the upright
  tag is seen from the front, z into the tag (away from the viewer) — pupil_apriltags' frame; a
  tag squarely facing the camera has R = identity.
- camera (optical) frame, OpenCV: x right, y down, z forward. `TagPose.R`, `TagPose.t` map tag
  points to it: x_cam = R @ x_tag + t (t is the tag centre [m]).
- robot frame, REP-103: x forward, y left, z up; the camera is mounted by `CameraExtrinsics`
  (position [m], pitch positive = tilted down, yaw positive = turned left), looking along the
  robot's +x when pitch = yaw = 0, as sim2d's `CameraModel.camera_pose`:
  x_cam = R_cam @ (p_robot - C)  <=>  p_robot = R_cam.T @ x_cam + C.

Poses come from `cv2.solvePnPGeneric(..., SOLVEPNP_IPPE_SQUARE)`, which returns both solutions
of the planar flip ambiguity; the one with the lower reprojection error is chosen and the pose is
flagged `ambiguous` when the other reprojects almost as well (then `choose_consistent` resolves
it against an earlier pose of the same tag).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterable, Mapping

import cv2
import numpy as np


class TagSizeError(KeyError):
    """A tag id with no size in the table and no default."""

    def __str__(self) -> str:  # KeyError quotes its message otherwise
        return str(self.args[0]) if self.args else ""


class IntrinsicsError(ValueError):
    """A calibration file that cannot be read or has a malformed field."""


@dataclass(frozen=True)
class TagSizes:
    """Side of each tag's black square [m]: `sizes` {id: m}, else `default` (None: no default)."""

    default: float | None = None
    sizes: Mapping[int, float] = field(default_factory=dict)

    def __post_init__(self):
        for k, v in list(self.sizes.items()) + ([("default", self.default)] if self.default is not None else []):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"tag size for {k} must be a positive number of metres, got {v!r}")

    def size(self, tag_id: int) -> float:
        """The black-square side of tag `tag_id` [m]; TagSizeError if unknown."""
        tag_id = int(tag_id)
        if tag_id in self.sizes:
            return float(self.sizes[tag_id])
        if self.default is None:
            known = ", ".join(str(k) for k in sorted(self.sizes)) or "none"
            raise TagSizeError(f"no size for tag id {tag_id}: it is not in the tag size table "
                               f"(ids {known}) and there is no default size")
        return float(self.default)

    __getitem__ = size


@dataclass(frozen=True)
class CameraExtrinsics:
    """Camera mounting in the robot frame: `x` forward, `y` left, `z` up [m]; `pitch` [rad,
    positive = tilted down]; `yaw` [rad, positive = turned left]."""

    x: float = 0.08
    y: float = 0.0
    z: float = 0.10
    pitch: float = 0.0
    yaw: float = 0.0

    def rotation(self) -> np.ndarray:
        """R_cam (3, 3): x_cam = R_cam @ (p_robot - C)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        forward = (cp * c, cp * s, -sp)
        left = (-s, c, 0.0)
        up = (sp * c, sp * s, cp)
        return np.array([[-v for v in left], [-v for v in up], list(forward)])

    def centre(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z], dtype=np.float64)

    def to_robot(self, R_cam_tag: np.ndarray, t_cam_tag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) of the tag in the robot frame from its pose in the camera frame."""
        Rc = self.rotation()
        return Rc.T @ R_cam_tag, Rc.T @ np.asarray(t_cam_tag).reshape(3) + self.centre()


@dataclass(frozen=True)
class CameraIntrinsics:
    """`K` (3, 3) [px], `dist` (k1, k2, p1, p2[, k3...]) OpenCV distortion, image `width`,
    `height` [px] (0 when unknown)."""

    K: np.ndarray
    dist: np.ndarray
    width: int = 0
    height: int = 0


def _rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle of the rotation between Ra and Rb [rad]."""
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(math.acos(min(1.0, max(-1.0, c))))


@dataclass(frozen=True)
class TagPose:
    """The pose of one tag.

    `R` (3, 3), `t` (3,) [m]: tag frame to camera frame (chosen solution). `error`: its RMS
    reprojection error [px]. `alt_R`, `alt_t`, `alt_error`: the other IPPE solution (None when
    there is none). `ambiguous`: both solutions reproject about equally well. `R_robot`,
    `t_robot`: the tag in the robot frame (None without extrinsics). `size` [m].
    """

    tag_id: int
    R: np.ndarray
    t: np.ndarray
    error: float
    alt_R: np.ndarray | None = None
    alt_t: np.ndarray | None = None
    alt_error: float = float("inf")
    ambiguous: bool = False
    size: float = 0.0
    R_robot: np.ndarray | None = None
    t_robot: np.ndarray | None = None
    extrinsics: CameraExtrinsics | None = field(default=None, repr=False, compare=False)

    @property
    def distance(self) -> float:
        """Distance from the camera to the tag centre [m]."""
        return float(np.linalg.norm(self.t))

    @property
    def normal_camera(self) -> np.ndarray:
        """The tag's outward normal (toward a viewer in front of it) in the camera frame."""
        return -self.R[:, 2]

    @property
    def yaw_robot(self) -> float | None:
        """Heading of the tag's outward normal in the robot's floor plane [rad] (pi = facing the
        robot squarely); None without extrinsics."""
        if self.R_robot is None:
            return None
        n = -self.R_robot[:, 2]
        return math.atan2(n[1], n[0])

    def swapped(self) -> "TagPose":
        """The same detection with the other IPPE solution chosen."""
        if self.alt_R is None:
            return self
        robot = (None, None) if self.extrinsics is None else self.extrinsics.to_robot(self.alt_R, self.alt_t)  # type: ignore[arg-type]  # set with alt_R
        return replace(self, R=self.alt_R, t=self.alt_t, error=self.alt_error, alt_R=self.R, alt_t=self.t,  # type: ignore[arg-type]  # set with alt_R
                       alt_error=self.error, R_robot=robot[0], t_robot=robot[1])

    def choose_consistent(self, previous: "TagPose | None") -> "TagPose":
        """The solution closer in rotation to `previous` (an earlier pose of this tag, in the
        same camera frame) when this pose is ambiguous; else self."""
        if previous is None or not self.ambiguous or self.alt_R is None:
            return self
        if _rot_angle(self.alt_R, previous.R) < _rot_angle(self.R, previous.R):
            return self.swapped()
        return self

    def to_dict(self) -> dict:
        d = {"id": int(self.tag_id), "size": self.size, "t_camera": np.round(self.t, 5).tolist(),
             "R_camera": np.round(self.R, 6).tolist(), "distance": round(self.distance, 5),
             "reprojection_error_px": round(float(self.error), 4),
             "alt_reprojection_error_px": None if not math.isfinite(self.alt_error) else round(float(self.alt_error), 4),
             "ambiguous": bool(self.ambiguous)}
        if self.t_robot is not None:
            d["t_robot"] = np.round(self.t_robot, 5).tolist()
            d["yaw_robot"] = round(float(self.yaw_robot), 5)  # type: ignore[arg-type]  # set with t_robot
        return d


def tag_object_points(size: float) -> np.ndarray:
    """The black square's corners (4, 3) in the tag frame [m], in detection order
    (bottom-left, bottom-right, top-right, top-left) — also IPPE_SQUARE's required order."""
    h = size / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


class TagPoseEstimator:
    """Poses of detected tags from intrinsics `K` (3, 3) [px], distortion `dist` (OpenCV order;
    None = none), `sizes` (a `TagSizes` or one size [m] for all), optional `extrinsics` for robot
    frame poses. A pose is `ambiguous` when the other solution's reprojection error [px] is below
    max(ratio * best, best + margin_px) (`ambiguity_ratio`, `ambiguity_margin_px`)."""

    def __init__(self, K, dist=None, sizes: "TagSizes | float" = 0.08, extrinsics: CameraExtrinsics | None = None,
                 ambiguity_ratio: float = 1.5, ambiguity_margin_px: float = 0.25):
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3):
            raise ValueError(f"K must be 3x3, got shape {K.shape}")
        self.K = K
        self.dist = np.zeros(5) if dist is None else np.asarray(dist, dtype=np.float64).reshape(-1)
        self.sizes = sizes if isinstance(sizes, TagSizes) else TagSizes(default=float(sizes))
        self.extrinsics = extrinsics
        self.ambiguity_ratio = float(ambiguity_ratio)
        self.ambiguity_margin_px = float(ambiguity_margin_px)

    @classmethod
    def from_intrinsics(cls, intrinsics: CameraIntrinsics, **kw) -> "TagPoseEstimator":
        return cls(intrinsics.K, intrinsics.dist, **kw)

    def _rms(self, obj, img, rvec, tvec) -> float:
        proj, _ = cv2.projectPoints(obj, rvec, tvec, self.K, self.dist)
        return float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))

    def estimate_corners(self, tag_id: int, corners) -> TagPose:
        """The pose of tag `tag_id` from its corners (4, 2) [px, detection convention and order]."""
        size = self.sizes.size(tag_id)
        obj = tag_object_points(size)
        img = np.asarray(corners, dtype=np.float64).reshape(4, 2)
        n, rvecs, tvecs, _errs = cv2.solvePnPGeneric(obj, img, self.K, self.dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if n < 1:
            raise RuntimeError(f"solvePnPGeneric found no pose for tag {tag_id}")
        sols = []
        for rvec, tvec in zip(rvecs[:n], tvecs[:n]):
            R, _ = cv2.Rodrigues(rvec)
            sols.append((self._rms(obj, img, rvec, tvec), R, np.asarray(tvec, dtype=np.float64).reshape(3)))
        sols.sort(key=lambda s: s[0])
        err, R, t = sols[0]
        alt = sols[1] if len(sols) > 1 else (float("inf"), None, None)
        ambiguous = alt[1] is not None and alt[0] < max(self.ambiguity_ratio * err, err + self.ambiguity_margin_px)
        R_robot = t_robot = None
        if self.extrinsics is not None:
            R_robot, t_robot = self.extrinsics.to_robot(R, t)
        return TagPose(int(tag_id), R, t, err, alt[1], alt[2], alt[0], bool(ambiguous), size,
                       R_robot, t_robot, self.extrinsics)

    def estimate(self, detection) -> TagPose:
        """The pose of a `TagDetection`."""
        return self.estimate_corners(detection.tag_id, detection.corners)

    def estimate_all(self, detections: Iterable) -> list[TagPose]:
        return [self.estimate(d) for d in detections]


# --- calibration files ---------------------------------------------------------------------------

def _read_mapping(path: Path) -> dict:
    try:
        text = path.read_text()
    except OSError as e:
        raise IntrinsicsError(f"{path}: cannot read calibration file: {e.strerror or e}") from None
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml
            data = yaml.safe_load(text)
    except Exception as e:  # noqa: BLE001 - any parse error becomes one clear message
        raise IntrinsicsError(f"{path}: not valid {'JSON' if path.suffix.lower() == '.json' else 'YAML'}: {e}") from None
    if not isinstance(data, dict):
        raise IntrinsicsError(f"{path}: expected a mapping with fields K, dist, width, height")
    return data


def load_intrinsics(path) -> CameraIntrinsics:
    """Read a calibration file (YAML, or JSON by its .json suffix) {K: 3x3 [px], dist: [k1, k2,
    p1, p2, k3] (4, 5, 8, 12 or 14 numbers; optional, default none), width, height [px]}.
    Malformed fields raise IntrinsicsError naming the file and the field."""
    path = Path(path)
    data = _read_mapping(path)
    aliases = {"K": ("K", "camera_matrix", "k"), "dist": ("dist", "distortion", "D")}

    def get(name):
        for key in aliases.get(name, (name,)):
            if key in data:
                return data[key]
        return None

    raw_k = get("K")
    if raw_k is None:
        raise IntrinsicsError(f"{path}: field 'K' is missing (a 3x3 camera matrix [px])")
    if isinstance(raw_k, dict) and "data" in raw_k:   # OpenCV/ROS style {rows, cols, data}
        raw_k = raw_k["data"]
    try:
        K = np.asarray(raw_k, dtype=np.float64)
    except (TypeError, ValueError):
        raise IntrinsicsError(f"{path}: field 'K' must be a 3x3 matrix of numbers, got {raw_k!r}") from None
    if K.shape == (9,):
        K = K.reshape(3, 3)
    if K.shape != (3, 3):
        raise IntrinsicsError(f"{path}: field 'K' must be a 3x3 matrix, got shape {K.shape}")
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]):
        raise IntrinsicsError(f"{path}: field 'K' is not a camera matrix (fx, fy > 0, last row 0 0 1): {K.tolist()}")
    raw_d = get("dist")
    if isinstance(raw_d, dict) and "data" in raw_d:
        raw_d = raw_d["data"]
    try:
        dist = np.zeros(5) if raw_d is None else np.asarray(raw_d, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise IntrinsicsError(f"{path}: field 'dist' must be a list of numbers, got {raw_d!r}") from None
    if dist.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
        raise IntrinsicsError(f"{path}: field 'dist' must hold 4, 5, 8, 12 or 14 numbers "
                              f"([k1, k2, p1, p2, k3, ...]), got {dist.size}")
    size = {}
    for name in ("width", "height"):
        v = data.get(name, 0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0 or int(v) != v:
            raise IntrinsicsError(f"{path}: field '{name}' must be a non-negative integer [px], got {v!r}")
        size[name] = int(v)
    return CameraIntrinsics(K, dist, size["width"], size["height"])

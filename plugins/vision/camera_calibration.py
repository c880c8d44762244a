"""Camera calibration from checkerboard images: `calibrate_camera`, `save_intrinsics`.

`board` is (cols, rows) of INNER corners, `square` the side of one square [m]. Pixels in the
OpenCV convention (pixel centres at integers), K in pixels, distortion in OpenCV's order
(k1, k2, p1, p2, k3).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from .detect import to_gray
from .pose import CameraIntrinsics


@dataclass(frozen=True)
class CameraCalibration:
    """`K` (3, 3) [px], `dist` (5,) (k1, k2, p1, p2, k3), `rms` reprojection error [px],
    `image_size` (width, height) [px], `used`: indices of the images whose board was found."""

    K: np.ndarray
    dist: np.ndarray
    rms: float
    image_size: tuple[int, int]
    used: tuple[int, ...]

    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(self.K, self.dist, self.image_size[0], self.image_size[1])

    def to_dict(self) -> dict:
        return {"K": np.asarray(self.K).tolist(), "dist": np.asarray(self.dist).reshape(-1).tolist(),
                "width": int(self.image_size[0]), "height": int(self.image_size[1]),
                "rms": float(self.rms), "used": [int(i) for i in self.used]}


def board_points(board: tuple[int, int], square: float) -> np.ndarray:
    """Inner corners (cols * rows, 3) of the board in its own plane [m], row by row."""
    cols, rows = int(board[0]), int(board[1])
    grid = np.zeros((rows * cols, 3), np.float32)
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * float(square)
    return grid


def find_board(image: np.ndarray, board: tuple[int, int]) -> np.ndarray | None:
    """Sub-pixel inner corners (N, 2) [px] of the checkerboard in `image`, or None."""
    gray = to_gray(image)
    pattern = (int(board[0]), int(board[1]))
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(gray, pattern, flags=flags)
    if not ok:
        return None
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), crit)
    return corners.reshape(-1, 2)


def calibrate_camera(images: Sequence[np.ndarray], board: tuple[int, int], square: float,
                     flags: int = 0, min_images: int = 3) -> CameraCalibration:
    """Calibrate from `images` (grey or BGR, all the same size) of a checkerboard with `board`
    = (cols, rows) inner corners of `square` [m]: cv2.findChessboardCorners + cornerSubPix +
    cv2.calibrateCamera. Raises ValueError when fewer than `min_images` boards are found."""
    if square <= 0:
        raise ValueError(f"square must be a positive size [m], got {square}")
    obj = board_points(board, square)
    obj_pts, img_pts, used = [], [], []
    size = None
    for i, image in enumerate(images):
        h, w = np.asarray(image).shape[:2]
        if size is None:
            size = (w, h)
        elif (w, h) != size:
            raise ValueError(f"image {i} is {w}x{h} px, the first was {size[0]}x{size[1]} px")
        corners = find_board(image, board)
        if corners is not None:
            obj_pts.append(obj)
            img_pts.append(corners.astype(np.float32).reshape(-1, 1, 2))
            used.append(i)
    if len(used) < min_images:
        raise ValueError(f"found the {board[0]}x{board[1]} checkerboard in {len(used)} of {len(images)} "
                         f"images; need at least {min_images}")
    rms, K, dist, _r, _t = cv2.calibrateCamera(obj_pts, img_pts, size, None, None, flags=flags)  # type: ignore[arg-type]  # set by the first image used
    return CameraCalibration(np.asarray(K, dtype=np.float64), np.asarray(dist, dtype=np.float64).reshape(-1)[:5],
                             float(rms), size, tuple(used))  # type: ignore[arg-type]  # set by the first image used


def save_intrinsics(path, calibration) -> Path:
    """Write a calibration (CameraCalibration or CameraIntrinsics) as YAML (JSON for a .json
    path) in the format `load_intrinsics` reads: {K, dist, width, height[, rms]}."""
    path = Path(path)
    if isinstance(calibration, CameraCalibration):
        data = calibration.to_dict()
        data.pop("used", None)
    else:
        data = {"K": np.asarray(calibration.K).tolist(), "dist": np.asarray(calibration.dist).reshape(-1).tolist(),
                "width": int(calibration.width), "height": int(calibration.height)}
    if path.suffix.lower() == ".json":
        path.write_text(json.dumps(data, indent=2) + "\n")
    else:
        import yaml
        path.write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
    return path

"""AprilTags: the families, the detection record and its conventions.

Whatever the detector's backend, a `TagDetection`'s corners follow ONE convention:

- pixels: OpenCV convention, the centre of pixel (col, row) is at (col, row) [px]
  (pupil_apriltags' and OpenCV's CORNER_REFINE_APRILTAG's +0.5 px offset is undone);
- order: AprilTag order for a tag printed upright and seen from the front: bottom-left,
  bottom-right, top-right, top-left (counter-clockwise on screen). OpenCV's ArUco order is
  re-indexed to it (OpenCV 5.1 draws the AprilTag dictionaries rotated from the official
  images; the rotation is found at run time, `opencv_rotation`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

#: Families both backends support, with their OpenCV dictionary names.
FAMILIES = {"tag36h11": "DICT_APRILTAG_36h11", "tag25h9": "DICT_APRILTAG_25h9",
            "tag16h5": "DICT_APRILTAG_16h5"}
BACKENDS = ("apriltag", "opencv")
DEFAULT_BACKEND = "apriltag"

# official tag36h11 id 0 bit layout: used to find OpenCV's rotation of its AprilTag images
_TAG36H11_ID0 = 0x0000000D7E00984B
_BIT_X = (1, 2, 3, 4, 5, 2, 3, 4, 3, 6, 6, 6, 6, 6, 5, 5, 5, 4,
          6, 5, 4, 3, 2, 5, 4, 3, 4, 1, 1, 1, 1, 1, 2, 2, 2, 3)
_BIT_Y = (1, 1, 1, 1, 1, 2, 2, 2, 3, 1, 2, 3, 4, 5, 2, 3, 4, 3,
          6, 6, 6, 6, 6, 5, 5, 5, 4, 6, 5, 4, 3, 2, 5, 4, 3, 4)
_ROTATION: int | None = None


def opencv_rotation() -> int:
    """k such that np.rot90(OpenCV's DICT_APRILTAG_36h11 image, k) is the official tag (2 on 5.1)."""
    global _ROTATION
    if _ROTATION is None:
        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
        cv_bits = cv2.aruco.generateImageMarker(dictionary, 0, 8, borderBits=1) > 127
        official = np.zeros((8, 8), dtype=bool)
        for i, (bx, by) in enumerate(zip(_BIT_X, _BIT_Y)):
            if (_TAG36H11_ID0 >> (35 - i)) & 1:
                official[by, bx] = True
        for k in range(4):
            if np.array_equal(np.rot90(cv_bits, k), official):
                _ROTATION = k
                break
        else:
            raise RuntimeError("OpenCV's DICT_APRILTAG_36h11 marker 0 does not match the official tag")
    return _ROTATION


def opencv_to_apriltag_order() -> list[int]:
    """Indices into OpenCV's corner list giving the AprilTag order (BL, BR, TR, TL)."""
    k = opencv_rotation()
    return [(3 - i + k) % 4 for i in range(4)]


@dataclass(frozen=True)
class TagDetection:
    """One detected tag.

    `tag_id`: id in `family`. `corners` (4, 2) [px, OpenCV pixel-centre convention], order
    bottom-left, bottom-right, top-right, top-left of the upright tag. `center` (2,) [px]: the
    image of the tag centre (intersection of the diagonals). `decision_margin`: pupil's decode
    margin, or for OpenCV its `detectMarkersWithConfidence` confidence (NaN if unknown); higher is better.
    `hamming`: bits corrected (pupil), -1 when the backend does not report it (OpenCV).
    """

    tag_id: int
    corners: np.ndarray
    center: np.ndarray
    decision_margin: float = float("nan")
    hamming: int = -1
    family: str = "tag36h11"
    backend: str = DEFAULT_BACKEND
    extras: dict = field(default_factory=dict, compare=False, repr=False)

    def to_dict(self) -> dict:
        return {"id": int(self.tag_id), "family": self.family, "backend": self.backend,
                "corners": np.round(self.corners, 3).tolist(), "center": np.round(self.center, 3).tolist(),
                "decision_margin": None if np.isnan(self.decision_margin) else float(self.decision_margin),
                "hamming": int(self.hamming)}


def diagonal_center(corners: np.ndarray) -> np.ndarray:
    """Intersection of the diagonals of quad `corners` (4, 2) [px]."""
    p0, p1, p2, p3 = (np.asarray(c, dtype=np.float64) for c in corners)
    d1, d2 = p2 - p0, p3 - p1
    den = d1[0] * d2[1] - d1[1] * d2[0]
    if abs(den) < 1e-12:
        return np.mean(corners, axis=0)
    r = p1 - p0
    s = (r[0] * d2[1] - r[1] * d2[0]) / den
    return p0 + s * d1

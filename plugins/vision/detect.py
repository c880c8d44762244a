"""AprilTag detection behind one interface, with two backends.

`TagDetector(family="tag36h11", backend="apriltag"|"opencv", **tuning).detect(image)` returns a
list of `TagDetection`. Whatever the backend, the corners follow ONE convention:

- pixels: OpenCV convention, the centre of pixel (col, row) is at (col, row) [px]
  (pupil_apriltags' and OpenCV's CORNER_REFINE_APRILTAG's +0.5 px offset is undone);
- order: AprilTag order for a tag printed upright and seen from the front: bottom-left,
  bottom-right, top-right, top-left (counter-clockwise on screen). OpenCV's ArUco order is
  re-indexed to it (OpenCV 5.1 draws the AprilTag dictionaries rotated from the official
  images; the rotation is found at run time).

Backends:
- "apriltag": `pupil_apriltags.Detector` (AprilTag 3). Tuning: quad_decimate (default 1.0),
  quad_sigma, refine_edges, decode_sharpening, nthreads; max_hamming (default 1) drops weaker
  decodes.
- "opencv": `cv2.aruco.ArucoDetector` with DICT_APRILTAG_*; any `cv2.aruco.DetectorParameters`
  field can be passed by name. Defaults are tuned (sub-pixel corner refinement, finer adaptive
  threshold windows, smaller minimum perimeter for small tags, smaller minimum marker distance
  for large close tags).

Measured on sim2d renders (`behaviors/bench_vision.py`), "apriltag" detects more and is the
default.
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

#: pupil_apriltags and CORNER_REFINE_APRILTAG put pixel centres at +0.5 [px].
APRILTAG_PIXEL_OFFSET = 0.5
#: Unsharp-mask amount applied before either backend (tuning option `sharpen`; 0 = off): recovers
#: small blurred tags (sigma 2 px blur at 1-1.5 m) without moving the corners.
DEFAULT_SHARPEN = 2.0

#: Tuned defaults of the OpenCV backend (DetectorParameters fields).
OPENCV_DEFAULTS = {
    "cornerRefinementMethod": int(cv2.aruco.CORNER_REFINE_SUBPIX),
    "cornerRefinementWinSize": 4,
    "cornerRefinementMinAccuracy": 0.01,
    "cornerRefinementMaxIterations": 50,
    "relativeCornerRefinmentWinSize": 1.0,  # default 0.3 shrinks the window to < 1 module: 1 px errors on small tags
    "adaptiveThreshWinSizeMin": 3,
    "adaptiveThreshWinSizeMax": 43,
    "adaptiveThreshWinSizeStep": 4,
    "minMarkerPerimeterRate": 0.01,
    "minMarkerDistanceRate": 0.01,
    "polygonalApproxAccuracyRate": 0.05,
    "minDistanceToBorder": 1,
}
#: Tuned defaults of the pupil_apriltags backend.
APRILTAG_DEFAULTS = {"quad_decimate": 1.0, "quad_sigma": 0.0, "refine_edges": 1,
                     "decode_sharpening": 0.25, "nthreads": 1}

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


#: pupil_apriltags detectors by (family, options), kept for the life of the process. Its
#: `Detector.__del__` frees the tag families before the detector, whose destroy then walks the
#: freed families: a use-after-free that aborted the interpreter now and then when a detector was
#: garbage-collected. Pooled detectors are never destroyed; at exit their pointer is detached so
#: pupil's finalizer does nothing (the OS reclaims the memory).
_PUPIL_POOL: dict = {}


def _pupil_detector(family: str, opts: dict):
    import atexit
    import pupil_apriltags
    key = (family, tuple(sorted(opts.items())))
    det = _PUPIL_POOL.get(key)
    if det is None:
        det = pupil_apriltags.Detector(families=family, **opts)
        # pupil_apriltags 1.0.4 stores int(decode_sharpening), i.e. 0: set the real value
        det.tag_detector_ptr.contents.decode_sharpening = float(opts["decode_sharpening"])
        if not _PUPIL_POOL:
            atexit.register(_detach_pool)
        _PUPIL_POOL[key] = det
    return det


def _detach_pool() -> None:
    for det in _PUPIL_POOL.values():
        det.tag_detector_ptr = None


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


def _normalize_family(family: str) -> str:
    f = str(family).lower().replace("_", "")
    if not f.startswith("tag"):
        f = "tag" + f
    if f not in FAMILIES:
        raise ValueError(f"unknown tag family {family!r}; expected one of {', '.join(FAMILIES)}")
    return f


def to_gray(image: np.ndarray) -> np.ndarray:
    """A contiguous uint8 grey image from a grey (H, W), BGR (H, W, 3) or BGRA image."""
    img = np.asarray(image)
    if img.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        img = img[:, :, 0] if img.shape[2] == 1 else cv2.cvtColor(img, code)
    elif img.ndim != 2:
        raise ValueError(f"image must be (H, W) grey or (H, W, 3) BGR, got shape {img.shape}")
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(img)


def unsharp(gray: np.ndarray, amount: float, sigma: float = 2.0) -> np.ndarray:
    """Unsharp mask: gray + amount * (gray - GaussianBlur(gray, sigma [px])), saturated to uint8."""
    blurred = cv2.GaussianBlur(gray, (0, 0), sigma)
    return cv2.addWeighted(gray, 1.0 + amount, blurred, -amount, 0.0)


class TagDetector:
    """Detects AprilTags of `family` with `backend` ("apriltag" = pupil_apriltags, default;
    "opencv" = cv2.aruco.ArucoDetector); `tuning` overrides the backend's tuned defaults
    (`APRILTAG_DEFAULTS` plus `max_hamming`, or `OPENCV_DEFAULTS` / any DetectorParameters field);
    `sharpen` (both backends) is the unsharp-mask amount applied first (`DEFAULT_SHARPEN`).
    """

    def __init__(self, family: str = "tag36h11", backend: str = DEFAULT_BACKEND, **tuning):
        self.family = _normalize_family(family)
        if backend not in BACKENDS:
            raise ValueError(f"unknown detector backend {backend!r}; expected one of {', '.join(BACKENDS)}")
        self.backend = backend
        self.sharpen = float(tuning.pop("sharpen", DEFAULT_SHARPEN))
        if backend == "apriltag":
            import pupil_apriltags
            self.max_hamming = int(tuning.pop("max_hamming", 1))
            opts = dict(APRILTAG_DEFAULTS)
            unknown = set(tuning) - set(opts)
            if unknown:
                raise ValueError(f"unknown apriltag tuning option(s) {sorted(unknown)}; "
                                 f"expected {sorted(opts) + ['max_hamming']}")
            opts.update(tuning)
            self.tuning = opts
            self._det = _pupil_detector(self.family, opts)
        else:
            params = cv2.aruco.DetectorParameters()
            opts = dict(OPENCV_DEFAULTS)
            opts.update(tuning)
            for name, value in opts.items():
                if not hasattr(params, name) or name.startswith("_") or callable(getattr(params, name)):
                    raise ValueError(f"unknown opencv tuning option {name!r} (not a cv2.aruco.DetectorParameters field)")
                setattr(params, name, type(getattr(params, name))(value))
            self.tuning = opts
            dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, FAMILIES[self.family]))
            self._det = cv2.aruco.ArucoDetector(dictionary, params)
            self._order = opencv_to_apriltag_order()
            self._apriltag_refine = opts["cornerRefinementMethod"] == int(cv2.aruco.CORNER_REFINE_APRILTAG)

    def detect(self, image: np.ndarray) -> list[TagDetection]:
        """Tags in `image` (grey (H, W) or BGR (H, W, 3) uint8), sorted by id."""
        gray = to_gray(image)
        if self.sharpen > 0:
            gray = unsharp(gray, self.sharpen)
        out: list[TagDetection] = []
        if self.backend == "apriltag":
            for d in self._det.detect(gray):
                if d.hamming > self.max_hamming:
                    continue
                corners = np.asarray(d.corners, dtype=np.float64) - APRILTAG_PIXEL_OFFSET
                out.append(TagDetection(int(d.tag_id), corners, diagonal_center(corners),
                                        float(d.decision_margin), int(d.hamming), self.family, self.backend))
        else:
            conf = None
            if hasattr(self._det, "detectMarkersWithConfidence"):
                res = self._det.detectMarkersWithConfidence(gray)
                corners_list, ids = res[0], res[1]
                conf = np.asarray(res[-1]).reshape(-1) if len(res) >= 4 else None
            else:
                corners_list, ids, _rej = self._det.detectMarkers(gray)
            ids = np.zeros((0,), dtype=int) if ids is None else np.asarray(ids).reshape(-1)
            for i, tag_id in enumerate(ids):
                c = np.asarray(corners_list[i], dtype=np.float64).reshape(4, 2)[self._order]
                if self._apriltag_refine:
                    c = c - APRILTAG_PIXEL_OFFSET
                q = float(conf[i]) if conf is not None and i < len(conf) else float("nan")
                out.append(TagDetection(int(tag_id), c, diagonal_center(c), q, -1, self.family, self.backend))
        out.sort(key=lambda d: d.tag_id)
        return out

    def close(self) -> None:
        """Let go of the backend detector (pupil_apriltags detectors stay in the process pool)."""
        self.__dict__.pop("_det", None)

    def __repr__(self) -> str:
        return f"TagDetector(family={self.family!r}, backend={self.backend!r})"

"""AprilTag detection behind one interface, with two backends.

`TagDetector(family="tag36h11", backend="apriltag"|"opencv", **tuning).detect(image)` returns a
list of `TagDetection`. Whatever the backend, the corners follow ONE convention (`tags`): pixel
centres at integers (OpenCV), and the AprilTag order bottom-left, bottom-right, top-right,
top-left of the upright tag.

Backends (the first pass):
- "apriltag": `pupil_apriltags.Detector` (AprilTag 3). Tuning: quad_decimate (default 1.5),
  quad_sigma, refine_edges, decode_sharpening, nthreads; max_hamming (default 1: the library
  accepts 2, which produced a wrong id on the bench's degraded scenes) drops weaker decodes.
- "opencv": `cv2.aruco.ArucoDetector` with DICT_APRILTAG_*; any `cv2.aruco.DetectorParameters`
  field can be passed by name. Defaults are tuned (`OPENCV_DEFAULTS`).
- both: `sharpen`, an unsharp mask before the first pass (default 0: off).

Then both backends run a *rescue pass* (`rescue`; tuning `rescue`, default on for 36h11 and
25h9) over what the first pass left, for the tags it cannot read: small, blurred, tilted: it
rectifies each candidate to a fronto-parallel patch, deblurs it and decodes it again with the
same backend, or reads its bits. Every decode, first pass or rescue, accepts at most 1 corrected
bit (tag36h11 codes are at least 11 bits apart).

Measured with `botlab bench vision` (docs/vision.md): both backends find >= 98 % of the sweep's
tags within 1.5 m (93-94 % before the rescue pass) and about 1.3x the reference library's recall
on the degraded scenes, with no wrong id; "apriltag" (the default) detects a little more and has
the smaller median pose error at 0.5 m (0.26 vs 0.48 mm); the tuned "opencv" is faster (66 vs
46 frames/s on one core).
"""

from __future__ import annotations

import cv2
import numpy as np

from .rescue import (
    RESCUE_DEFAULTS, RESCUE_FAMILIES, RESCUE_MARGIN_MODULES, RESCUE_PIXELS_PER_MODULE, _order_ccw, rectify,
    refine_in_patch, rescue_pass,
)
from .tags import BACKENDS, DEFAULT_BACKEND, FAMILIES, TagDetection, diagonal_center, opencv_to_apriltag_order

#: pupil_apriltags and CORNER_REFINE_APRILTAG put pixel centres at +0.5 [px].
APRILTAG_PIXEL_OFFSET = 0.5
#: Unsharp-mask amount applied before either backend's first pass (tuning option `sharpen`;
#: 0 = off, the default). It used to recover small blurred tags (sigma 2 px blur at 1-1.5 m); the
#: rescue pass does that better, and without it the corners are more accurate (0.22 vs 0.27 px
#: median on the bench), big tags with a thin white border are not lost to its halo (OpenCV),
#: and noise and JPEG blocks of real photos are not amplified.
DEFAULT_SHARPEN = 0.0

#: Tuned defaults of the OpenCV backend (DetectorParameters fields). Measured with
#: `botlab bench vision` (sweep, degraded multi-tag scenes, clutter): 4 threshold windows
#: (5..35 px) instead of 11 and a minimum perimeter of 4 % of the image side (a 6 px square)
#: instead of 1 % make it 5-10x faster on noisy or JPEG frames (thousands of tiny candidates
#: otherwise) for the same recall; 8 px a cell when reading the bits (default 4) finds more small
#: and blurred tags; a minimum marker distance of 5 % of the perimeter removes the inner
#: duplicate contours of big tags (with 1 % one was reported with corners half a module inside);
#: an error correction rate of 0.2 accepts 1 corrected bit of tag36h11 like the apriltag backend
#: (the default 0.6 accepts 3: a random pattern then passes 25x more often; with the rescue pass
#: it cost 1 % of the scene recall).
OPENCV_DEFAULTS = {
    "cornerRefinementMethod": int(cv2.aruco.CORNER_REFINE_SUBPIX),
    "cornerRefinementWinSize": 4,
    "cornerRefinementMinAccuracy": 0.01,
    "cornerRefinementMaxIterations": 50,
    "relativeCornerRefinmentWinSize": 1.0,  # default 0.3 shrinks the window to < 1 module: 1 px errors on small tags
    "adaptiveThreshWinSizeMin": 5,
    "adaptiveThreshWinSizeMax": 35,
    "adaptiveThreshWinSizeStep": 10,
    "minMarkerPerimeterRate": 0.04,
    "minMarkerDistanceRate": 0.05,        # default 0.125 drops large close tags; 0.01 keeps inner duplicates
    "polygonalApproxAccuracyRate": 0.05,
    "perspectiveRemovePixelPerCell": 8,
    "errorCorrectionRate": 0.2,           # 1 corrected bit for 36h11 (default 0.6: 3), as pupil's max_hamming
    "minDistanceToBorder": 1,
}
#: Tuned defaults of the pupil_apriltags backend: quad detection on a 1.5x decimated image
#: (2-3x faster than 1.0; the rescue pass, which looks at full resolution, gets back the small
#: tags it loses), the library's defaults otherwise; decoding and edge refinement always use the
#: full-resolution image.
APRILTAG_DEFAULTS = {"quad_decimate": 1.5, "quad_sigma": 0.0, "refine_edges": 1,
                     "decode_sharpening": 0.25, "nthreads": 1}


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


def _drop_duplicates(dets: list[TagDetection]) -> list[TagDetection]:
    """`dets` without the smaller of two detections of one id whose centres lie inside each other
    (the same tag found twice); two tags with the same id side by side are both kept."""
    if len(dets) < 2:
        return dets
    areas = [abs(cv2.contourArea(d.corners.astype(np.float32))) for d in dets]
    keep: list = []
    for i in sorted(range(len(dets)), key=lambda k: -areas[k]):
        d = dets[i]
        if any(k.tag_id == d.tag_id and cv2.pointPolygonTest(k.corners.astype(np.float32).reshape(-1, 1, 2),
                                                             (float(d.center[0]), float(d.center[1])), False) >= 0
               for k in keep):
            continue
        keep.append(d)
    return keep


class TagDetector:
    """Detects AprilTags of `family` with `backend` ("apriltag" = pupil_apriltags, default;
    "opencv" = cv2.aruco.ArucoDetector); `tuning` overrides the backend's tuned defaults
    (`APRILTAG_DEFAULTS` plus `max_hamming`, or `OPENCV_DEFAULTS` / any DetectorParameters field);
    `sharpen` (both backends) is the unsharp-mask amount applied first (`DEFAULT_SHARPEN`);
    `rescue`, `rescue_blur`, `rescue_max`, `rescue_bits`, `rescue_max_hamming` (both backends)
    control the rescue pass (`RESCUE_DEFAULTS`; on for the families in `RESCUE_FAMILIES`);
    `edge_refine` fits the first pass's corners to the tag's edges (default: OpenCV only).
    Detections of one tag found twice are merged (the larger kept).
    """

    def __init__(self, family: str = "tag36h11", backend: str = DEFAULT_BACKEND, **tuning):
        self.family = _normalize_family(family)
        if backend not in BACKENDS:
            raise ValueError(f"unknown detector backend {backend!r}; expected one of {', '.join(BACKENDS)}")
        self.backend = backend
        self.sharpen = float(tuning.pop("sharpen", DEFAULT_SHARPEN))
        self.rescue = bool(tuning.pop("rescue", RESCUE_DEFAULTS["rescue"] and self.family in RESCUE_FAMILIES))
        blur = tuning.pop("rescue_blur", RESCUE_DEFAULTS["rescue_blur"])
        self.rescue_blur = tuple(float(s) for s in (blur if isinstance(blur, (tuple, list)) else (blur,)))
        self.rescue_max = int(tuning.pop("rescue_max", RESCUE_DEFAULTS["rescue_max"]))
        self.rescue_bits = bool(tuning.pop("rescue_bits", RESCUE_DEFAULTS["rescue_bits"]))
        self.rescue_max_hamming = int(tuning.pop("rescue_max_hamming", RESCUE_DEFAULTS["rescue_max_hamming"]))
        #: fit the first pass's corners to the tag's edges (`_refine_corners`): on for OpenCV,
        #: whose sub-pixel corners are biased (pose error at 0.5 m 2.4 -> 0.5 mm median); off for
        #: pupil, whose own edge refinement measured as good (0.26 mm) and steadier
        self.edge_refine = bool(tuning.pop("edge_refine", backend == "opencv"))
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, FAMILIES[self.family]))
        self._modules = int(dictionary.markerSize) + 2        # black square side [modules]
        if backend == "apriltag":
            import pupil_apriltags  # noqa: F401  (fail here, not at the first frame)
            self.max_hamming = int(tuning.pop("max_hamming", 1))
            opts = dict(APRILTAG_DEFAULTS)
            unknown = set(tuning) - set(opts)
            if unknown:
                known = sorted(opts) + ["edge_refine", "max_hamming", "sharpen"] + sorted(RESCUE_DEFAULTS)
                raise ValueError(f"unknown apriltag tuning option(s) {sorted(unknown)}; expected {known}")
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
            self._det = cv2.aruco.ArucoDetector(dictionary, params)
            # rescue patches hold one tag of known size: look only for that (much faster)
            side = (self._modules + 2 * RESCUE_MARGIN_MODULES) * RESCUE_PIXELS_PER_MODULE
            for name, value in (("minMarkerPerimeterRate", 2.0 * self._modules / (side / RESCUE_PIXELS_PER_MODULE)),
                                ("maxMarkerPerimeterRate", 4.0),
                                ("adaptiveThreshWinSizeMin", 2 * RESCUE_PIXELS_PER_MODULE + 1),
                                ("adaptiveThreshWinSizeMax", 4 * RESCUE_PIXELS_PER_MODULE + 1),
                                ("adaptiveThreshWinSizeStep", 2 * RESCUE_PIXELS_PER_MODULE)):
                setattr(params, name, type(getattr(params, name))(value))
            self._patch_det = cv2.aruco.ArucoDetector(dictionary, params)
            self._order = opencv_to_apriltag_order()
            self._apriltag_refine = opts["cornerRefinementMethod"] == int(cv2.aruco.CORNER_REFINE_APRILTAG)

    def detect(self, image: np.ndarray) -> list[TagDetection]:
        """Tags in `image` (grey (H, W) or BGR (H, W, 3) uint8), sorted by id."""
        gray = to_gray(image)
        out = self._decode(unsharp(gray, self.sharpen) if self.sharpen > 0 else gray)
        if self.edge_refine and out:
            out = [self._refine_corners(gray, d) for d in out]
        if self.rescue:
            out.extend(self._rescue(gray, out))
        out = _drop_duplicates(out)
        out.sort(key=lambda d: d.tag_id)
        return out

    def _decode(self, gray: np.ndarray, patch: bool = False) -> list[TagDetection]:
        """One run of the backend on `gray` (uint8, contiguous); `patch`: a rescue patch (OpenCV
        then uses parameters for one tag filling the patch)."""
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
            det = self._patch_det if patch else self._det
            if hasattr(det, "detectMarkersWithConfidence"):
                res = det.detectMarkersWithConfidence(gray)
                corners_list, ids = res[0], res[1]
                conf = np.asarray(res[-1]).reshape(-1) if len(res) >= 4 else None
            else:
                corners_list, ids, _rej = det.detectMarkers(gray)
            ids = np.zeros((0,), dtype=int) if ids is None else np.asarray(ids).reshape(-1)
            for i, tag_id in enumerate(ids):
                c = np.asarray(corners_list[i], dtype=np.float64).reshape(4, 2)[self._order]
                if self._apriltag_refine:
                    c = c - APRILTAG_PIXEL_OFFSET
                q = float(conf[i]) if conf is not None and i < len(conf) else float("nan")
                out.append(TagDetection(int(tag_id), c, diagonal_center(c), q, -1, self.family, self.backend))
        return out

    def _refine_corners(self, gray: np.ndarray, det: TagDetection) -> TagDetection:
        """`det` with its corners fitted to the black square's edges in a rectified patch
        (`refine_in_patch`), kept when each moved less than a third of a module (or 1 px)."""
        n = self._modules
        quad = _order_ccw(det.corners)
        patch, H, _J = rectify(gray.astype(np.float32), quad, n)
        better = refine_in_patch(patch, H, n)
        if better is None:
            return det
        better = _order_ccw(better)
        turns = min(range(4), key=lambda r: float(np.abs(np.roll(better, -r, axis=0) - det.corners).sum()))  # type: ignore[type-var]  # not None (returned above)
        better = np.roll(better, -turns, axis=0)
        module = float(np.mean(np.linalg.norm(det.corners - np.roll(det.corners, 1, axis=0), axis=1))) / n
        if np.max(np.linalg.norm(better - det.corners, axis=1)) > max(1.0, module / 3):
            return det
        return TagDetection(det.tag_id, better, diagonal_center(better), det.decision_margin, det.hamming,
                            det.family, det.backend, extras=dict(det.extras, edge_refined=True))

    def _rescue(self, gray: np.ndarray, found: list[TagDetection]) -> list[TagDetection]:
        """The rescue pass (`rescue`): detections of tags the first pass missed."""
        return rescue_pass(gray, found, n=self._modules, family=self.family, backend=self.backend,
                           decode=lambda patch: self._decode(patch, patch=True), blur=self.rescue_blur,
                           max_tries=self.rescue_max, bits=self.rescue_bits, max_hamming=self.rescue_max_hamming)

    def close(self) -> None:
        """Let go of the backend detector (pupil_apriltags detectors stay in the process pool)."""
        self.__dict__.pop("_det", None)
        self.__dict__.pop("_patch_det", None)

    def __repr__(self) -> str:
        return f"TagDetector(family={self.family!r}, backend={self.backend!r})"

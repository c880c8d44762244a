"""The detector's rescue pass: rectify, deblur and decode again what the first pass left.

After the first pass, both backends of `detect.TagDetector` run this *rescue pass* (tuning
`rescue`, default on for 36h11 and 25h9) over what the first pass left, for the tags it cannot
read: small, blurred, tilted. `rescue_pass`:

1. propose: dark blobs of an adaptive threshold (11 px window), connected components filtered
   by size and fill, convex hull -> 4 corners, good to a pixel or two (`propose_quads`);
2. screen: skip blobs inside a tag already found; keep those with a tag's border, a uniform
   dark ring inside and a uniform bright quiet zone outside on all four sides (`looks_like_tag`;
   a tag cut by the frame edge fails);
3. rectify: warp tag plus 3 modules to a fronto-parallel patch, 6 px a module (an upsampling
   for small tags), and square the quad up from the edges found in the patch
   (`refine_in_patch`), then rectify again;
4. deblur: Wiener deconvolution for a Gaussian blur of each sigma in `rescue_blur` (0, 1, 2 px
   in the image, tried in turn). The image blur seen in the patch is anisotropic for a tilted
   tag (a 60 degree tag is squeezed 2x across), which an isotropic sharpen cannot undo;
5. decode the patch with the *same backend* and its hamming limit; if it finds nothing, read the
   6x6 bits at the module centres directly (`decode_patch`, accepted at hamming <= 1,
   `rescue_max_hamming`); map the corners back to the image.

At most `rescue_max` candidates are tried a frame (largest first) and `RESCUE_MAX_BLOBS` blobs
examined, so noise and clutter cost a bounded time. Rescued detections carry
`extras["rescued"] = True` and the `blur_sigma` that worked. Every decode, first pass or rescue,
accepts at most 1 corrected bit (tag36h11 codes are at least 11 bits apart).

The patch kernels (`rectify`, `refine_in_patch`) also fit the first pass's corners to the tag's
edges (the detector's `edge_refine`).
"""

from __future__ import annotations

import itertools
from functools import lru_cache
from typing import Any

import cv2
import numpy as np

from .tags import FAMILIES, TagDetection, diagonal_center, opencv_rotation

#: Rescue-pass defaults (tuning options of both backends).
RESCUE_DEFAULTS: dict[str, Any] = {
    "rescue": True,                   # run the rescue pass
    "rescue_blur": (0.0, 1.0, 2.0),   # Gaussian blur sigmas [px, in the image] to undo, tried in turn
    "rescue_max": 12,                 # at most this many candidates tried a frame (largest first)
    "rescue_bits": True,              # read the bits directly when the backend finds nothing
    "rescue_max_hamming": 1,          # ... accepting at most this many wrong bits
}
#: Families the rescue pass may decode (16h5 has too small a Hamming distance to risk it).
RESCUE_FAMILIES = ("tag36h11", "tag25h9")
#: Rectified patch scale [px a module] and margin around the black square [modules].
RESCUE_PIXELS_PER_MODULE = 6
RESCUE_MARGIN_MODULES = 3
#: Wiener regularisation (noise-to-signal power ratio) of the deconvolution.
RESCUE_WIENER_K = 1e-3
#: Proposal: adaptive-threshold window [px] and offset [grey levels]; candidate size [px].
RESCUE_THRESH_WINDOW = 11
RESCUE_THRESH_C = 4
RESCUE_MIN_AREA = 30
RESCUE_MAX_SIDE = 250
#: A candidate's black ring must be this much darker than the quiet zone outside [grey levels],
#: and ring and quiet zone each uniform: standard deviation under this fraction of the contrast.
RESCUE_MIN_CONTRAST = 10.0
RESCUE_MAX_SPREAD = 0.5
RESCUE_OUTSIDE_MODULES = 0.8
#: The rescue pass examines at most this many blobs a frame (bounds its cost on noise/clutter).
RESCUE_MAX_BLOBS = 150


def _order_ccw(q: np.ndarray) -> np.ndarray:
    """The 4 points of `q` counter-clockwise on screen (image y down), any start."""
    q = np.asarray(q, dtype=np.float64).reshape(4, 2)
    c = q.mean(axis=0)
    return q[np.argsort(np.arctan2(c[1] - q[:, 1], q[:, 0] - c[0]))]


def propose_quads(gray: np.ndarray, window: int = RESCUE_THRESH_WINDOW, c: float = RESCUE_THRESH_C,
                  min_area: int = RESCUE_MIN_AREA, max_side: int = RESCUE_MAX_SIDE, exclude=()):
    """Rough quadrilaterals (4, 2) [px] around dark blobs of `gray`, largest first (a generator;
    it yields None for a blob that is not a quad, so callers can bound the work): adaptive mean
    threshold, connected components (filtered by size and fill in C, so noise costs little),
    convex hull simplified to 4 corners. Blobs centred inside a quad of `exclude` (tags already
    found) are skipped. The corners are only good to a pixel or two; the rescue pass needs them
    only to rectify."""
    th = cv2.adaptiveThreshold(gray, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, window, c)
    _n, lab, st, cen = cv2.connectedComponentsWithStats(th, connectivity=4)
    x, y, w, h, a = (st[:, i] for i in range(5))
    keep = (a >= min_area) & (w >= 4) & (h >= 4) & (w <= max_side) & (h <= max_side) & (a >= 0.3 * w * h)
    keep[0] = False
    if len(exclude) and keep.any():
        mask = np.zeros(gray.shape, np.uint8)
        for q in exclude:
            cv2.fillConvexPoly(mask, np.rint(np.asarray(q) * 16).astype(np.int32), 1, shift=4)
        cx = np.clip(np.rint(cen[:, 0]).astype(int), 0, gray.shape[1] - 1)
        cy = np.clip(np.rint(cen[:, 1]).astype(int), 0, gray.shape[0] - 1)
        keep &= mask[cy, cx] == 0
    idx = np.flatnonzero(keep)
    for i in idx[np.argsort(-a[idx], kind="stable")]:
        x0, y0 = max(int(x[i]) - 1, 0), max(int(y[i]) - 1, 0)
        sub = (lab[y0:y[i] + h[i] + 1, x0:x[i] + w[i] + 1] == i).astype(np.uint8)
        contours, _ = cv2.findContours(sub, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            continue
        hull = cv2.convexHull(max(contours, key=len))
        per = cv2.arcLength(hull, True)
        for f in (0.06, 0.1, 0.15, 0.2):          # blurred corners are chamfered: loosen until 4
            approx = cv2.approxPolyDP(hull, f * per / 4, True)
            if len(approx) <= 4:
                break
        if len(approx) != 4 or cv2.contourArea(approx) < 0.7 * cv2.contourArea(hull):
            yield None                              # examined, not a quad (lets callers bound the work)
            continue
        yield _order_ccw(approx.reshape(4, 2) + (x0, y0))


def _square_homography(quad: np.ndarray, n: float, scale: float = 1.0, offset: float = 0.0) -> np.ndarray:
    """Homography from square coordinates (x right, y down; the quad is [0, n]^2, times `scale`
    plus `offset`) to the image, for `quad` counter-clockwise on screen (BL, BR, TR, TL order)."""
    src = (np.array([[0, n], [n, n], [n, 0], [0, 0]], dtype=np.float64) * scale + offset).astype(np.float32)
    return cv2.getPerspectiveTransform(src, np.asarray(quad, dtype=np.float32))


@lru_cache(maxsize=8)
def _border_samples(n: int) -> np.ndarray:
    """(1, 48, 2) float32 square coordinates: 6 points a side, half a module inside the black
    square (first 24: top, bottom, left, right) and 0.8 modules outside it (last 24)."""
    s = (np.arange(6) + 0.5) / 6 * (n - 2) + 1
    z = np.zeros_like(s)
    inner = [np.c_[s, z + 0.5], np.c_[s, z + n - 0.5], np.c_[z + 0.5, s], np.c_[z + n - 0.5, s]]
    o = RESCUE_OUTSIDE_MODULES
    outer = [np.c_[s, z - o], np.c_[s, z + n + o], np.c_[z - o, s], np.c_[z + n + o, s]]
    out = np.concatenate(inner + outer)[None].astype(np.float32)
    out.setflags(write=False)
    return out


def looks_like_tag(gray_f: np.ndarray, quads, n: int, min_contrast: float = RESCUE_MIN_CONTRAST) -> np.ndarray | bool:
    """For each quad of `quads` (N, 4, 2) (or one (4, 2)), black square of n modules: True when
    it has a tag's border. On each of the 4 sides the image half a module inside is darker than
    0.8 modules outside by `min_contrast` [grey levels] (median) and on at least 2/3 of the
    samples, and the dark ring and the bright quiet zone are each uniform (spread under
    `RESCUE_MAX_SPREAD` of their contrast). Points outside the image count as black, so a cut-off
    tag fails. Returns a bool array (N,) (a bool for one quad)."""
    q = np.asarray(quads, dtype=np.float64)
    single = q.ndim == 2
    q = q.reshape(-1, 4, 2)
    if len(q) == 0:
        return np.zeros(0, dtype=bool)
    Hs = np.stack([_square_homography(x, n) for x in q])                # (N, 3, 3)
    src = _border_samples(n)[0].astype(np.float64)
    ph = np.einsum("nij,kj->nki", Hs, np.c_[src, np.ones(len(src))])   # (N, 48, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = (ph[..., :2] / ph[..., 2:3]).astype(np.float32)
    p = np.nan_to_num(p, nan=-1e4, posinf=-1e4, neginf=-1e4)
    v = cv2.remap(gray_f, p[..., 0].reshape(-1, 1), p[..., 1].reshape(-1, 1), cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_CONSTANT, borderValue=0).reshape(len(q), 2, 4, -1)
    d = v[:, 1] - v[:, 0]                                               # (N, side, sample)
    med = np.median(d, axis=2)
    ok = np.all(med >= min_contrast, axis=1) & np.all(np.mean(d > 0.3 * med[..., None], axis=2) >= 2 / 3, axis=1)
    inside, outside = v[:, 0].reshape(len(q), -1), v[:, 1].reshape(len(q), -1)
    contrast = np.median(outside, axis=1) - np.median(inside, axis=1)
    ok &= (inside.std(axis=1) <= RESCUE_MAX_SPREAD * contrast) & (outside.std(axis=1) <= RESCUE_MAX_SPREAD * contrast)
    return bool(ok[0]) if single else ok


_FREQ_CACHE: dict = {}


def wiener_deblur(patch: np.ndarray, cov: np.ndarray, k: float = RESCUE_WIENER_K) -> np.ndarray:
    """Wiener deconvolution of `patch` (float32) for a Gaussian blur of covariance `cov` (2, 2)
    [px^2, (x, y)], noise-to-signal ratio `k`; reflected borders."""
    h, w = patch.shape
    pad = max(h, w) // 4
    p = cv2.copyMakeBorder(patch, pad, pad, pad, pad, cv2.BORDER_REFLECT)
    key = p.shape
    if key not in _FREQ_CACHE:
        _FREQ_CACHE[key] = (np.fft.fftfreq(key[0])[:, None], np.fft.rfftfreq(key[1])[None, :])
    fy, fx = _FREQ_CACHE[key]
    g = np.exp(-2 * np.pi ** 2 * (cov[0, 0] * fx * fx + 2 * cov[0, 1] * fx * fy + cov[1, 1] * fy * fy))
    out = np.fft.irfft2(np.fft.rfft2(p) * (g / (g * g + k)), s=key)
    return out[pad:pad + h, pad:pad + w]


class _Deblur:
    """Wiener deconvolution of one rectified patch for several blur sigmas (one forward FFT).
    The image blur is Gaussian of sigma [px] in the image; `Jinv` (image -> patch Jacobian) maps
    it into the patch (covariance sigma^2 Jinv Jinv^T)."""

    def __init__(self, patch: np.ndarray, Jinv: np.ndarray):
        h, w = patch.shape
        self._pad = pad = max(h, w) // 4
        p = cv2.copyMakeBorder(patch, pad, pad, pad, pad, cv2.BORDER_REFLECT)
        self._shape, self._hw = p.shape, (h, w)
        if p.shape not in _FREQ_CACHE:
            _FREQ_CACHE[p.shape] = (np.fft.fftfreq(p.shape[0])[:, None], np.fft.rfftfreq(p.shape[1])[None, :])
        fy, fx = _FREQ_CACHE[p.shape]
        a = Jinv @ Jinv.T
        self._q = -2 * np.pi ** 2 * (a[0, 0] * fx * fx + 2 * a[0, 1] * fx * fy + a[1, 1] * fy * fy)
        self._F = np.fft.rfft2(p)
        self._patch = patch

    def __call__(self, sigma: float, k: float | None = None) -> np.ndarray:
        if sigma <= 0:
            return self._patch
        k = RESCUE_WIENER_K if k is None else k
        g = np.exp(sigma * sigma * self._q)
        out = np.fft.irfft2(self._F * (g / (g * g + k)), s=self._shape)
        pad, (h, w) = self._pad, self._hw
        return out[pad:pad + h, pad:pad + w].astype(np.float32)


def rectify(gray_f: np.ndarray, quad: np.ndarray, n: int, ppm: int = RESCUE_PIXELS_PER_MODULE,
            margin: int = RESCUE_MARGIN_MODULES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(patch float32, H patch -> image, J (2, 2) image -> patch Jacobian at the tag centre): the
    black square `quad` (n modules) plus `margin` modules, `ppm` px a module, fronto-parallel."""
    H = _square_homography(quad, n, ppm, margin * ppm - 0.5)
    size = (n + 2 * margin) * ppm
    patch = cv2.warpPerspective(gray_f, H, (size, size), flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP,
                                borderMode=cv2.BORDER_REPLICATE)
    c = (size - 1) / 2
    v = H @ np.array([c, c, 1.0])
    J = (H[:2, :2] * v[2] - np.outer(v[:2], H[2, :2])) / v[2] ** 2       # d(image)/d(patch)
    return patch, H, np.linalg.inv(J)


def _ring_levels(patch: np.ndarray, lo: float, hi: float, m: int) -> tuple[float, float]:
    """Median of the black ring and of the quiet zone just outside it in a rectified patch
    (black square from `lo` to `hi` [px], `m` px a module)."""
    a, b = int(round(lo)), int(round(hi))
    i0, i1, o0, o1 = int(0.2 * m), int(0.8 * m), int(0.3 * m), int(0.9 * m)
    ring = np.concatenate([patch[a + i0:a + i1, a:b].ravel(), patch[b - i1:b - i0, a:b].ravel(),
                           patch[a:b, a + i0:a + i1].ravel(), patch[a:b, b - i1:b - i0].ravel()])
    quiet = np.concatenate([patch[a - o1:a - o0, a:b].ravel(), patch[b + o0:b + o1, a:b].ravel(),
                            patch[a:b, a - o1:a - o0].ravel(), patch[a:b, b + o0:b + o1].ravel()])
    return float(np.median(ring)), float(np.median(quiet))


def refine_in_patch(patch: np.ndarray, H: np.ndarray, n: int, ppm: int = RESCUE_PIXELS_PER_MODULE,
                    margin: int = RESCUE_MARGIN_MODULES, reach: float = 1.5) -> np.ndarray | None:
    """The black square's corners (4, 2) [image px, BL BR TR TL] refined in a rectified `patch`
    (`H`: patch -> image): on each side, where the profile from the quiet zone inward first
    crosses halfway between the quiet-zone and ring levels, every half module, within `reach`
    modules of the rough edge; a line through those points (outliers dropped); the corners are
    the lines' intersections. None when the edges are not found."""
    m = ppm
    lo, hi = margin * m - 0.5, (margin + n) * m - 0.5
    black, white = _ring_levels(patch, lo, hi, m)
    if white - black < 5.0:
        return None
    mid = 0.5 * (white + black)
    ts = np.arange(lo + 1.5 * m, hi - 1.5 * m + 1e-9, m / 2)
    offs = np.arange(-reach * m, reach * m + 1e-9, 0.5)          # along the outward normal
    base = np.array([[0, lo], [hi, 0], [0, hi], [lo, 0]], float)   # top right bottom left
    along = np.array([[1, 0], [0, 1], [1, 0], [0, 1]], float)
    normal = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]], float)
    P = (base[:, None, None] + ts[None, :, None, None] * along[:, None, None]
         + offs[None, None, :, None] * normal[:, None, None])          # (4, nt, no, 2)
    prof = cv2.remap(patch, P[..., 0].reshape(-1, len(offs)).astype(np.float32),
                     P[..., 1].reshape(-1, len(offs)).astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).reshape(4, len(ts), len(offs))
    above = prof > mid
    # the outermost run of "above" must reach the outer end; its inner end is the edge
    inner = len(offs) - np.argmin(above[..., ::-1], axis=2)
    inner[above.all(axis=2)] = 0
    ok = above[..., -1] & (inner > 0)
    k = np.clip(inner, 1, len(offs) - 1)
    v0 = np.take_along_axis(prof, (k - 1)[..., None], axis=2)[..., 0]
    v1 = np.take_along_axis(prof, k[..., None], axis=2)[..., 0]
    o = offs[k - 1] + (mid - v0) / np.maximum(v1 - v0, 1e-6) * 0.5
    lines = []
    for side in range(4):
        good = ok[side]
        if good.sum() < 4:
            return None
        r = o[side, good]                                   # signed offset of the edge from the rough side
        t = ts[good]
        for _ in range(2):                                  # line r = a + b t; drop outliers, refit
            b, a = np.polyfit(t, r, 1)
            dev = np.abs(r - (a + b * t))
            keep = dev <= max(1.0, 2.5 * np.median(dev))
            if keep.all() or keep.sum() < 4:
                break
            t, r = t[keep], r[keep]
        b, a = np.polyfit(t, r, 1)
        p0 = base[side] + a * normal[side]                  # a point (t = 0) and the direction
        lines.append((p0, along[side] + b * normal[side]))
    top, right, bottom, left = lines
    corners: Any = []                   # the four corners, then as an array
    for (p1, d1), (p2, d2) in ((bottom, left), (bottom, right), (top, right), (top, left)):
        A = np.array([d1, -d2]).T
        if abs(np.linalg.det(A)) < 1e-3:
            return None
        corners.append(p1 + np.linalg.solve(A, p2 - p1)[0] * d1)
    corners = np.array(corners)
    if np.abs(corners - [[lo, hi], [hi, hi], [hi, lo], [lo, lo]]).max() > reach * m:
        return None
    return cv2.perspectiveTransform(corners[None], H)[0]


_CODEBOOKS: dict = {}


def codebook(family: str) -> tuple[int, np.ndarray]:
    """(data side k in modules, codes (4, ncodes) uint64): every id's k x k data bits (row-major,
    1 = white, the tag upright as printed from the official images) packed into an integer, for
    the tag seen turned by r quarter turns counter-clockwise (np.rot90 of the bit grid) in row r."""
    if family not in _CODEBOOKS:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, FAMILIES[family]))
        k = int(dictionary.markerSize)
        ncodes = int(dictionary.bytesList.shape[0])
        rot = opencv_rotation()
        weights = (np.uint64(1) << np.arange(k * k, dtype=np.uint64))
        codes = np.zeros((4, ncodes), np.uint64)
        for i in range(ncodes):
            bits = cv2.aruco.generateImageMarker(dictionary, i, k + 2, borderBits=1)[1:-1, 1:-1] > 127
            bits = np.rot90(bits, rot)
            for r in range(4):
                codes[r, i] = np.sum(weights[np.rot90(bits, r).ravel()])
        _CODEBOOKS[family] = (k, codes)
    return _CODEBOOKS[family]


def decode_patch(patch: np.ndarray, family: str, ppm: int = RESCUE_PIXELS_PER_MODULE,
                 margin: int = RESCUE_MARGIN_MODULES) -> tuple[int, int, int, float] | None:
    """Read the bits of the tag squarely centred in a rectified `patch` (black square at
    `margin` modules, `ppm` px a module): each data module's centre against the halfway level
    between the black ring and the quiet zone, then the nearest code in any rotation. Returns
    (id, quarter turns, hamming, margin [grey levels]) or None when the border is not a tag's."""
    k, codes = codebook(family)
    n = k + 2
    lo, hi = margin * ppm - 0.5, (margin + n) * ppm - 0.5
    black, white = _ring_levels(patch, lo, hi, ppm)
    if white - black < RESCUE_MIN_CONTRAST:
        return None
    c = (margin + 1 + np.arange(k) + 0.5) * ppm - 0.5
    xs, ys = np.meshgrid(c, c)
    v = cv2.remap(patch, xs.astype(np.float32), ys.astype(np.float32), cv2.INTER_LINEAR)
    mid = 0.5 * (white + black)
    word = np.uint64(np.sum((np.uint64(1) << np.arange(k * k, dtype=np.uint64))[(v > mid).ravel()]))
    ham = np.bitwise_count(codes ^ word)
    r, i = np.unravel_index(int(np.argmin(ham)), ham.shape)
    return int(i), int(r), int(ham[r, i]), float(np.min(np.abs(v - mid)))


def rescue_pass(gray: np.ndarray, found: list[TagDetection], *, n: int, family: str, backend: str, decode,
                blur: tuple[float, ...] = RESCUE_DEFAULTS["rescue_blur"], max_tries: int = RESCUE_DEFAULTS["rescue_max"],
                bits: bool = RESCUE_DEFAULTS["rescue_bits"],
                max_hamming: int = RESCUE_DEFAULTS["rescue_max_hamming"]) -> list[TagDetection]:
    """The rescue pass (module docstring): detections of tags the first pass missed in `gray`
    (uint8), where it `found` those. `n`: the black square's side [modules] of `family`;
    `decode(patch)` runs the detector's backend (`backend`) on a uint8 patch holding one tag;
    `blur` [px], `max_tries`, `bits`, `max_hamming`: the tuning options `rescue_blur`,
    `rescue_max`, `rescue_bits` and `rescue_max_hamming`."""
    covered = [d.corners.astype(np.float32).reshape(-1, 1, 2) for d in found]
    out: list[TagDetection] = []
    tried = 0
    quads = [q for q in itertools.islice(propose_quads(gray, exclude=[d.corners for d in found]), RESCUE_MAX_BLOBS)
             if q is not None]
    if not quads:
        return out
    gray_f = gray.astype(np.float32)
    for quad in np.asarray(quads)[looks_like_tag(gray_f, np.asarray(quads), n)]:
        if tried >= max_tries:
            break
        centre = quad.mean(axis=0)
        if any(cv2.pointPolygonTest(c, (float(centre[0]), float(centre[1])), False) >= 0 for c in covered):
            continue
        tried += 1
        patch, H, Jinv = rectify(gray_f, quad, n)
        # square the rough quad up: edges found in the patch, deblurred a little
        better = refine_in_patch(_Deblur(patch, Jinv)(1.0, 1e-2), H, n)
        if better is not None:
            better = _order_ccw(better)
            patch, H, Jinv = rectify(gray_f, better, n)
        deblur = _Deblur(patch, Jinv)
        lo = RESCUE_MARGIN_MODULES * RESCUE_PIXELS_PER_MODULE
        hi = patch.shape[0] - lo
        for sigma in blur:
            deblurred = deblur(sigma)
            hits = [d for d in decode(np.clip(deblurred + 0.5, 0, 255).astype(np.uint8))
                    if lo <= d.center[0] <= hi and lo <= d.center[1] <= hi]
            read = decode_patch(deblurred, family) if not hits and better is not None and bits else None
            if hits:
                d = max(hits, key=lambda t: (-t.hamming, np.nan_to_num(t.decision_margin)))
                corners = cv2.perspectiveTransform(d.corners[None].astype(np.float64), H)[0]
                if backend == "opencv" and better is not None:
                    # OpenCV's sub-pixel refinement in the patch is worse than the squared-up
                    # quad (0.8-1.2 px vs 0.2-0.5 px): keep its id and order, take our corners
                    turns = min(range(4), key=lambda r: float(np.abs(np.roll(better, -r, axis=0) - corners).sum()))
                    corners = np.roll(np.asarray(better), -turns, axis=0)
                det = TagDetection(d.tag_id, corners, diagonal_center(corners), d.decision_margin, d.hamming,
                                   family, backend, extras={"rescued": True, "blur_sigma": sigma})
            elif read is not None and read[2] <= max_hamming:
                tag_id, turns, ham, dm = read
                corners = np.roll(np.asarray(better), -turns, axis=0)
                det = TagDetection(tag_id, corners, diagonal_center(corners), dm, ham, family, backend,
                                   extras={"rescued": True, "blur_sigma": sigma, "bits": True})
            else:
                continue
            out.append(det)
            covered.append(corners.astype(np.float32).reshape(-1, 1, 2))
            break
    return out

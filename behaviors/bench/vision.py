"""`botlab bench vision`: AprilTag detection and pose accuracy of both backends on sim2d frames.

Frames come through the HAL sim backend (behaviors never import sim2d). Three sets:

1. The sweep (the issue's targets are on it). A world with one crate (tag 36h11, `tag_size`
   black square) at the origin, its tag face toward +x, written as a sim2d YAML world to a
   temporary file; the robot is teleported to look at the tag from each test pose of a sweep over
   distance (camera to tag centre in the floor plane [m]), viewing angle (from the tag's normal
   [deg]), Gaussian blur (sigma [px]) and extra Gaussian noise (sigma [grey levels], on top of the
   renderer's own 2 grey levels). Each detection's pose (IPPE, lower reprojection error) in the
   robot frame is compared with the truth.
2. Scenes ("realistic" set): several worlds of 9 crates with random tag ids and sizes (4-14 cm),
   seen from random poses, each frame degraded like a real photo (`degrade`): lighting gain,
   gamma and a brightness gradient, camera roll, Gaussian or motion blur, noise, JPEG. Tags are
   classed from the truth as *visible* (whole black square in the frame, facing the camera, not
   hidden by another crate, every side at least `MIN_SIDE_PX` px), *cut* (partly outside the
   frame), *hidden* (behind another crate), *small* (a side shorter, e.g. seen edge-on) or
   *occluded* (a third of the frames get a random blob drawn over the border of one tag);
   recall is over visible tags, and a detection is *wrong* unless its id is a tag in view and its
   centre lies on that tag.
3. Clutter: images with no tag36h11 at all (sim frames of bare walls, Gaussian and uniform
   noise, random rectangles, warped checkerboards, text, smooth random texture, fake tags (black
   squares with random bits) and markers of other dictionaries (ArUco 4x4/5x5/6x6, tag25h9,
   tag16h5)). Every detection there is a false positive.

Every image is given to every backend: "apriltag" and "opencv" as tuned (`plugins.vision.detect`)
and the peer "reference", pupil_apriltags with the library's own defaults (quad_decimate 2, no
sharpening, no rescue, hamming <= 2 accepted), the detector to match on real photos; scene
recall and fps are also given as ratios to it. Detection speed is measured on the sweep frames,
one thread (OpenCV set to 1 thread, pupil nthreads 1), as frames per second of CPU time of this
process (steadier than wall time when the machine is shared; both are reported, and the median
and 95th percentile of the per-frame CPU time).

Reported per backend: detection rate (all; within `near_limit` = 1.5 m, by blur, by distance x
blur, and the misses), position error [m] and heading error [deg] (median, 95th percentile; at
0.5 m and overall), corner error [px], fps; scene recall (by tag size, and the detections of
cut, hidden, small and occluded tags), wrong ids; clutter false positives. Targets (default
backend): >= 98 % detected within 1.5 m on the sweep, median position error < 1 cm at 0.5 m, no
wrong id in any set (`TARGETS`; `--target NAME=VALUE` replaces a threshold). The command exits
1 when the default backend misses one, naming it. `--quick` (`QUICK`) is a smoke test on a subset.
"""

from __future__ import annotations

import itertools
import math
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from botlab import hal
from botlab.plugins.vision import CameraExtrinsics, TagDetector, TagPoseEstimator, TagSizes

from .targets import Target, judge, resolve, verdict

DISTANCES = (0.2, 0.35, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0)   # [m]
ANGLES = (0.0, 20.0, 40.0, 60.0)                        # [deg]
BLURS = (0.0, 1.0, 2.0)                                 # [px]
NOISES = (0.0, 4.0, 8.0)                                # [grey levels]
BACKENDS = ("apriltag", "opencv")
#: pupil_apriltags with the library's own defaults: the peer on the scenes and the clutter.
REFERENCE = "reference"
REFERENCE_TUNING = {"quad_decimate": 2.0, "sharpen": 0.0, "rescue": False, "max_hamming": 2}
#: Sizes of the scene and clutter sets (full run).
SCENE_FRAMES = 96
CLUTTER_IMAGES = 54
#: `--quick`: a subset of the sweep's grid (6 of the 8 distances, every angle and blur, the middle
#: noise: 72 frames) and smaller scene/clutter sets; 10-20 s on one core (the full run ~35 s).
QUICK = {"distances": (0.2, 0.5, 1.0, 1.25, 1.5, 2.0), "angles": ANGLES, "blurs": BLURS,
         "noises": (4.0,), "scenes": 24, "clutter": 18}
TARGET_DETECTION = 0.98
TARGET_MEDIAN_POS_AT_05 = 0.01   # [m]
TARGETS = (
    Target("detection_rate_near", TARGET_DETECTION, ">=", "", "tags detected within 1.5 m on the sweep"),
    Target("position_error_at_0.5m", TARGET_MEDIAN_POS_AT_05, "<", "m", "median position error at 0.5 m"),
    Target("wrong_ids", 0, "<=", "", "wrong ids on the sweep, the scenes and clutter false positives"),
)
#: Scene tags whose black square has a side shorter than this [px] are classed "small".
MIN_SIDE_PX = 10.0

_WORLD = """\
world: bench_vision
description: "One tagged crate at the origin, its tag face toward +x, in a 10 m box."
wall_thickness: 0.03
start: [1.0, 0.0, 3.14159265]
walls:
  - polyline: [[-5, -5], [5, -5], [5, 5], [-5, 5], [-5, -5]]
crates:
  - {{id: {tag_id}, pose: [0.0, 0.0, 0.0], size: {size}, tag_size: {tag_size}}}
"""


def _wrap_deg(a: float) -> float:
    return math.degrees(math.remainder(a, 2 * math.pi))


def _stats(values) -> dict:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return {"n": 0, "median": None, "p95": None}
    return {"n": int(v.size), "median": float(np.median(v)), "p95": float(np.percentile(v, 95))}


def _tag_pixels(sim, crate) -> np.ndarray:
    """The true corners (4, 2) [px] of `crate`'s tag (BL, BR, TR, TL), NaN behind the camera."""
    cam = sim._camera
    pix, depth = cam.project_points(sim.true_pose(), cam.tag_corners_world(crate, 0.0, order="apriltag"))
    pix = np.asarray(pix, dtype=np.float64)
    pix[np.asarray(depth) <= 1e-6] = np.nan
    return pix


def _camera_setup(sim):
    sim.render_camera()                       # builds the renderer: read its mount
    model = getattr(getattr(sim, "_camera", None), "model", None)
    ext = (CameraExtrinsics(model.mount_x, model.mount_y, model.mount_z, model.pitch) if model is not None
           else CameraExtrinsics())
    return ext, np.asarray(sim.camera_matrix(), dtype=np.float64)


def _robot_for_camera(ext, cam_xy, heading):
    """Robot pose (x, y) that puts the camera at `cam_xy` with the robot at `heading`."""
    rx = cam_xy[0] - ext.x * math.cos(heading) + ext.y * math.sin(heading)
    ry = cam_xy[1] - ext.x * math.sin(heading) - ext.y * math.cos(heading)
    return rx, ry


def render_frames(distances=DISTANCES, angles=ANGLES, blurs=BLURS, noises=NOISES, seed: int = 0,
                  tag_id: int = 5, crate_size: float = 0.15, tag_size: float = 0.08):
    """Yield (condition dict, BGR image, K, extrinsics, truth dict) for the whole sweep; truth has
    tag_id, t_robot (3,) [m], yaw_robot [rad] and corners (4, 2) [px, before blur and noise]."""
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench_vision.yaml"
        path.write_text(_WORLD.format(tag_id=tag_id, size=crate_size, tag_size=tag_size))
        with hal.connect("sim", world=str(path), seed=seed, camera_rate=0.0) as robot:
            sim = robot.inner.sim  # type: ignore[attr-defined]  # the sim backend's SimRobot
            crate = sim.crates()[0]
            face = np.array([crate.x + math.cos(crate.theta) * crate.size / 2,
                             crate.y + math.sin(crate.theta) * crate.size / 2, crate.z + crate.size / 2])
            ext, K = _camera_setup(sim)
            for d, a, blur, noise in itertools.product(distances, angles, blurs, noises):
                side = 1.0 if rng.random() < 0.5 else -1.0
                view = crate.theta + side * math.radians(a)           # tag normal -> camera direction
                cam = face[:2] + d * np.array([math.cos(view), math.sin(view)])
                heading = view + math.pi + math.radians(rng.uniform(-12.0, 12.0))   # tag off-centre
                rx, ry = _robot_for_camera(ext, cam, heading)
                sim.teleport(rx, ry, heading)
                img = sim.render_camera()
                if blur > 0:
                    img = cv2.GaussianBlur(img, (0, 0), blur)
                if noise > 0:
                    img = np.clip(img + rng.normal(0.0, noise, img.shape), 0, 255).astype(np.uint8)
                c, s = math.cos(heading), math.sin(heading)
                dx, dy = face[0] - rx, face[1] - ry
                truth = {"tag_id": tag_id, "t_robot": np.array([c * dx + s * dy, -s * dx + c * dy, face[2]]),
                         "yaw_robot": crate.theta - heading, "corners": _tag_pixels(sim, crate)}
                cond = {"distance": d, "angle": a, "blur": blur, "noise": noise}
                yield cond, img, K, ext, truth


# --- realistic degradations -------------------------------------------------------------------

def degrade(gray: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, dict]:
    """A grey frame as a cheap real camera might have taken it. Returns (image, A (2, 3) affine
    taking the input's pixels to the output's, parameters). In order: camera roll (up to 25 deg,
    half the frames; the uncovered corners are mid grey), a lighting gradient (x0.6..x1.4 across
    the frame) and gain (0.45..1.15), Gaussian blur (sigma 0..1.6 px) or, in a quarter of the
    frames, motion blur (a 1.5..5 px line), sensor noise (sigma 1..6 grey levels), gamma
    (0.6..1.7) and, in 60 % of the frames, JPEG (quality 40..95)."""
    h, w = gray.shape
    p: dict = {}
    A = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    img: np.ndarray = gray.astype(np.float32)
    if rng.random() < 0.5:
        p["roll_deg"] = float(rng.uniform(-25.0, 25.0))
        A = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), p["roll_deg"], 1.0)
        img = cv2.warpAffine(img, A, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                             borderValue=128.0)
    phi = rng.uniform(0, 2 * math.pi)
    g = float(rng.uniform(-0.4, 0.4))
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    ramp = 1.0 + g * (((xx - w / 2) * math.cos(phi) + (yy - h / 2) * math.sin(phi)) / (w / 2))
    p["gain"] = float(rng.uniform(0.45, 1.15))
    p["gradient"] = g
    img = img * ramp * p["gain"]
    if rng.random() < 0.25:
        length = float(rng.uniform(1.5, 5.0))
        ang = rng.uniform(0, math.pi)
        c = int(math.ceil(length / 2)) + 1
        kernel = np.zeros((2 * c + 1, 2 * c + 1), np.float32)
        d = np.array([math.cos(ang), math.sin(ang)]) * length / 2
        a_pt = tuple(int(round(16 * v)) for v in (c - d[0], c - d[1]))       # 4 sub-pixel bits
        b_pt = tuple(int(round(16 * v)) for v in (c + d[0], c + d[1]))
        cv2.line(kernel, a_pt, b_pt, 1.0, 1, cv2.LINE_AA, shift=4)
        kernel /= kernel.sum()
        img = cv2.filter2D(img, -1, kernel, borderType=cv2.BORDER_REPLICATE)
        p["motion_px"] = length
    else:
        p["blur"] = float(rng.uniform(0.0, 1.6))
        if p["blur"] > 0.3:
            img = cv2.GaussianBlur(img, (0, 0), p["blur"])
    p["noise"] = float(rng.uniform(1.0, 6.0))
    img = img + rng.normal(0.0, p["noise"], img.shape).astype(np.float32)
    p["gamma"] = float(rng.uniform(0.6, 1.7))
    img = 255.0 * (np.clip(img, 0, 255) / 255.0) ** p["gamma"]
    out = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    if rng.random() < 0.6:
        p["jpeg"] = int(rng.integers(40, 96))
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, p["jpeg"]])
        out = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)  # type: ignore[assignment]  # decodes the JPEG just encoded
    return out, A, p


def _scene_world(rng: np.random.Generator, n_crates: int = 9) -> tuple[str, list[dict]]:
    ids = rng.choice(587, size=n_crates, replace=False)
    crates: list[dict] = []
    tries = 0
    while len(crates) < n_crates and tries < 2000:
        tries += 1
        x, y = rng.uniform(0.3, 2.6), rng.uniform(-1.4, 1.4)
        if any(math.hypot(x - c["x"], y - c["y"]) < 0.45 for c in crates):
            continue
        tag = float(rng.choice([0.04, 0.06, 0.08, 0.10, 0.14]))
        crates.append({"id": int(ids[len(crates)]), "x": x, "y": y,
                       "theta": math.pi + rng.uniform(-0.8, 0.8), "tag_size": tag,
                       "size": round(max(0.12, 1.6 * tag), 3)})
    lines = ["world: bench_vision_scene", 'description: "Crates with random tags for the vision bench."',
             "wall_thickness: 0.03", "start: [-1.0, 0.0, 0.0]", "walls:",
             "  - polyline: [[-3, -3], [5, -3], [5, 3], [-3, 3], [-3, -3]]", "crates:"]
    for c in crates:
        lines.append(f"  - {{id: {c['id']}, pose: [{c['x']:.4f}, {c['y']:.4f}, {c['theta']:.4f}], "
                     f"size: {c['size']}, tag_size: {c['tag_size']}}}")
    return "\n".join(lines) + "\n", crates


def _segment_hits_box(p, q, crate) -> bool:
    """Does the floor-plane segment p-q cross the footprint of `crate`?"""
    c, s = math.cos(crate.theta), math.sin(crate.theta)
    h = crate.size / 2
    # to the crate frame, then a slab test against the axis-aligned square
    a = np.array([(p[0] - crate.x) * c + (p[1] - crate.y) * s, -(p[0] - crate.x) * s + (p[1] - crate.y) * c])
    b = np.array([(q[0] - crate.x) * c + (q[1] - crate.y) * s, -(q[0] - crate.x) * s + (q[1] - crate.y) * c])
    d = b - a
    t0, t1 = 0.0, 1.0
    for k in range(2):
        if abs(d[k]) < 1e-12:
            if abs(a[k]) > h:
                return False
            continue
        u0, u1 = (-h - a[k]) / d[k], (h - a[k]) / d[k]
        t0, t1 = max(t0, min(u0, u1)), min(t1, max(u0, u1))
        if t0 > t1:
            return False
    return True


def render_scenes(n_frames: int = SCENE_FRAMES, seed: int = 0, frames_per_world: int = 12):
    """Yield (grey image, tags, params) for `n_frames` degraded multi-tag frames; tags: list of
    {"id", "corners" (4, 2) [px, in the degraded image], "side_px", "class"} for every tag that
    is at least partly in front of the camera and facing it."""
    rng = np.random.default_rng(10_000 + seed)
    done = 0
    world_index = 0
    while done < n_frames:
        text, _spec = _scene_world(rng)
        world_index += 1
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "scene.yaml"
            path.write_text(text)
            with hal.connect("sim", world=str(path), seed=seed + world_index, camera_rate=0.0) as robot:
                sim = robot.inner.sim  # type: ignore[attr-defined]  # the sim backend's SimRobot
                ext, _K = _camera_setup(sim)
                crates = sim.crates()
                for _ in range(min(frames_per_world, n_frames - done)):
                    cam = np.array([rng.uniform(-0.7, 0.2), rng.uniform(-0.8, 0.8)])
                    heading = rng.uniform(-0.5, 0.5)
                    sim.teleport(*_robot_for_camera(ext, cam, heading), heading)
                    bgr = sim.render_camera()
                    H, W = bgr.shape[:2]
                    img, A, params = degrade(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), rng)
                    eye = np.array([cam[0], cam[1]])
                    tags = []
                    for cr in crates:
                        pix = _tag_pixels(sim, cr)
                        if np.isnan(pix).any():
                            continue
                        normal = np.array([math.cos(cr.theta), math.sin(cr.theta)])
                        fc = np.array([cr.x, cr.y]) + normal * cr.size / 2
                        if float(np.dot(normal, eye - fc)) <= 0.05 * np.linalg.norm(eye - fc):
                            continue                                  # edge-on or from behind
                        pix = pix @ A[:, :2].T + A[:, 2]
                        side = float(np.min(np.linalg.norm(pix - np.roll(pix, 1, axis=0), axis=1)))
                        inside = bool(np.all((pix >= 1.0) & (pix <= [W - 2.0, H - 2.0])))
                        partly = bool(np.any((pix >= 0) & (pix <= [W - 1.0, H - 1.0])))
                        if not partly:
                            continue
                        along = np.array([-normal[1], normal[0]])
                        hidden = any(_segment_hits_box(eye, fc + normal * 0.01 + t * along, o)
                                     for o in crates if o is not cr for t in (-cr.tag_size / 2, 0.0, cr.tag_size / 2))
                        cls = ("hidden" if hidden else "cut" if not inside else
                               "small" if side < MIN_SIDE_PX else "visible")
                        tags.append({"id": int(cr.tag_id), "corners": pix, "side_px": side, "class": cls})
                    visible = [t for t in tags if t["class"] == "visible"]
                    if visible and rng.random() < 0.35:
                        img = _occlude(img, visible[int(rng.integers(len(visible)))], tags, rng)
                        params["occluded"] = True
                    done += 1
                    yield img, tags, params


def _occlude(img: np.ndarray, target: dict, tags: list, rng: np.random.Generator) -> np.ndarray:
    """Draw an occluder (a random convex blob, flat grey with noise, 0.3..0.6 of the tag side in
    radius) over the border of `target`; every visible tag it touches is reclassed "occluded"."""
    c = target["corners"]
    side = float(np.mean(np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1)))
    k = int(rng.integers(4))
    centre = c[k] + rng.uniform(0.2, 0.8) * (c[(k + 1) % 4] - c[k])        # on a side of the black square
    ang = np.sort(rng.uniform(0, 2 * math.pi, int(rng.integers(5, 9))))
    rad = side * rng.uniform(0.3, 0.6) * rng.uniform(0.7, 1.0, len(ang))
    poly = np.stack([centre[0] + rad * np.cos(ang), centre[1] + rad * np.sin(ang)], axis=1)
    poly = cv2.convexHull(poly.astype(np.float32)).reshape(-1, 2)
    layer = np.clip(rng.uniform(20, 230) + rng.normal(0, 4, img.shape), 0, 255).astype(np.uint8)
    mask = np.zeros(img.shape, np.uint8)
    cv2.fillConvexPoly(mask, np.rint(poly * 16).astype(np.int32), 255, cv2.LINE_AA, shift=4)
    m = cv2.GaussianBlur(mask, (0, 0), 0.7).astype(np.float32) / 255.0
    out = (img * (1 - m) + layer * m + 0.5).astype(np.uint8)
    for t in tags:
        if t["class"] == "visible":
            area, _ = cv2.intersectConvexConvex(t["corners"].astype(np.float32), poly.astype(np.float32))
            if area > 0:
                t["class"] = "occluded"
    return out


# --- clutter: no tags at all --------------------------------------------------------------------

def clutter_images(n: int = CLUTTER_IMAGES, seed: int = 0, size=(480, 640)):
    """Yield (kind, grey image) for `n` tag-free images (fixed seed), kinds in turn: noise,
    uniform, rectangles, checkerboard, text, texture, fake_tags (black squares with random bits),
    other_markers (ArUco and other AprilTag families), walls (a sim frame of bare walls)."""
    rng = np.random.default_rng(20_000 + seed)
    h, w = size
    kinds = ("noise", "uniform", "rectangles", "checkerboard", "text", "texture", "fake_tags", "other_markers",
             "walls")
    walls = None
    for i in range(n):
        kind = kinds[i % len(kinds)]
        if kind == "noise":
            img = np.clip(rng.normal(128, rng.uniform(20, 70), size), 0, 255)
        elif kind == "uniform":
            img = rng.uniform(0, 255, size)
        elif kind == "rectangles":
            img = np.full(size, rng.uniform(150, 230))
            for _ in range(int(rng.integers(40, 120))):
                x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
                rw, rh = int(rng.integers(6, 80)), int(rng.integers(6, 80))
                cv2.rectangle(img, (x, y), (x + rw, y + rh), float(rng.uniform(0, 255)), -1)
        elif kind == "checkerboard":
            cell = int(rng.integers(4, 30))
            yy, xx = np.mgrid[0:2 * h, 0:2 * w]
            board = (((yy // cell) + (xx // cell)) % 2 * 200 + 25).astype(np.float32)
            src = np.array([[0, 0], [2 * w, 0], [2 * w, 2 * h], [0, 2 * h]], dtype=np.float32)
            dst = np.array([[rng.uniform(-w / 2, w / 4), rng.uniform(-h / 2, h / 4)],
                            [rng.uniform(3 * w / 4, 1.5 * w), rng.uniform(-h / 2, h / 4)],
                            [rng.uniform(3 * w / 4, 1.5 * w), rng.uniform(3 * h / 4, 1.5 * h)],
                            [rng.uniform(-w / 2, w / 4), rng.uniform(3 * h / 4, 1.5 * h)]], dtype=np.float32)
            img = cv2.warpPerspective(board, cv2.getPerspectiveTransform(src, dst), (w, h), flags=cv2.INTER_AREA)
        elif kind == "text":
            img = np.full(size, int(rng.integers(180, 250)), np.uint8)
            for _ in range(int(rng.integers(15, 40))):
                s = "".join(chr(int(c)) for c in rng.integers(33, 127, int(rng.integers(3, 12))))
                cv2.putText(img, s, (int(rng.integers(0, w - 50)), int(rng.integers(15, h))),
                            int(rng.integers(0, 8)), float(rng.uniform(0.4, 2.0)), int(rng.integers(0, 80)),
                            int(rng.integers(1, 4)))
            img = img.astype(np.float64)
        elif kind == "texture":                      # smooth random texture, 1/f-like
            img = np.zeros(size, np.float32)
            for scale in (4, 8, 16, 32, 64):
                small = rng.normal(0, 1, (h // scale + 2, w // scale + 2)).astype(np.float32)
                img += scale * cv2.resize(small, (w + 2 * scale, h + 2 * scale),
                                          interpolation=cv2.INTER_CUBIC)[scale:scale + h, scale:scale + w]
            img = 128 + 60 * img / (img.std() + 1e-6)
            if rng.random() < 0.5:
                img = np.where(img > 128, 220, 30).astype(np.float32)   # blotches with hard edges
        elif kind == "fake_tags":                    # tag-like squares with random bits
            img = np.full(size, rng.uniform(90, 200))
            for _ in range(int(rng.integers(6, 16))):
                bits = rng.integers(0, 2, (6, 6))
                tag = np.zeros((10, 10))
                tag[0, :] = tag[-1, :] = tag[:, 0] = tag[:, -1] = 1      # white quiet zone
                tag[2:8, 2:8] = bits
                side = int(rng.integers(20, 120))
                t = cv2.resize(tag * 220 + 20, (side, side), interpolation=cv2.INTER_NEAREST)
                x, y = int(rng.integers(0, w - side)), int(rng.integers(0, h - side))
                img[y:y + side, x:x + side] = t
            img = cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.3, 1.5)))
        elif kind == "other_markers":               # ArUco 6x6 (same grid as 36h11), 4x4, tag25h9, tag16h5
            img = np.full(size, rng.uniform(90, 200))
            names = ("DICT_6X6_1000", "DICT_4X4_1000", "DICT_5X5_1000", "DICT_APRILTAG_25h9", "DICT_APRILTAG_16h5")
            for _ in range(int(rng.integers(6, 14))):
                dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, names[int(rng.integers(len(names)))]))
                marker = cv2.aruco.generateImageMarker(dictionary, int(rng.integers(dictionary.bytesList.shape[0])),
                                                       dictionary.markerSize + 2, borderBits=1)
                side = int(rng.integers(24, 110))
                t = cv2.resize(cv2.copyMakeBorder(marker, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=255).astype(np.float64)
                               * (220 / 255) + 20, (side, side), interpolation=cv2.INTER_NEAREST)
                x, y = int(rng.integers(0, w - side)), int(rng.integers(0, h - side))
                img[y:y + side, x:x + side] = t
            img = cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.3, 1.5)))
        else:
            if walls is None:
                walls = _wall_frames(seed)
            img = walls[(i // len(kinds)) % len(walls)].astype(np.float64)
        img = np.clip(img + rng.normal(0, 2.0, size), 0, 255).astype(np.uint8)
        yield kind, img


def _wall_frames(seed: int, n: int = 6) -> list[np.ndarray]:
    """Sim frames with walls and crate sides but no tag in view."""
    world = _WORLD.format(tag_id=1, size=0.15, tag_size=0.08)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "walls.yaml"
        path.write_text(world)
        with hal.connect("sim", world=str(path), seed=seed, camera_rate=0.0) as robot:
            sim = robot.inner.sim  # type: ignore[attr-defined]  # the sim backend's SimRobot
            for k in range(n):
                ang = math.pi + 2 * math.pi * k / n + 0.4
                sim.teleport(0.6 * math.cos(ang), 0.6 * math.sin(ang), ang + math.pi / 2 + 0.3 * k)
                out.append(cv2.cvtColor(sim.render_camera(), cv2.COLOR_BGR2GRAY))
    return out


# --- the benchmark ------------------------------------------------------------------------------

def _detectors(backends, with_reference: bool = True) -> dict:
    dets = {b: TagDetector("tag36h11", backend=b) for b in backends}
    if with_reference:
        dets[REFERENCE] = TagDetector("tag36h11", backend="apriltag", **REFERENCE_TUNING)
    return dets


def _match(dets, tags) -> tuple[set, int]:
    """(indices of `tags` found, number of wrong detections) for detections `dets`."""
    found, wrong = set(), 0
    for d in dets:
        ok = False
        for i, t in enumerate(tags):
            if t["id"] != d.tag_id:
                continue
            c = t["corners"]
            tol = max(3.0, 0.3 * float(np.max(np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1))))
            if np.linalg.norm(d.center - c.mean(axis=0)) <= tol:
                found.add(i)
                ok = True
        wrong += not ok
    return found, wrong


def benchmark_vision(distances=DISTANCES, angles=ANGLES, blurs=BLURS, noises=NOISES, backends=BACKENDS,
                     seed: int = 0, near_limit: float = 1.5, tag_size: float = 0.08, scenes: int = SCENE_FRAMES,
                     clutter: int = CLUTTER_IMAGES, reference: bool = True, progress=None,
                     targets: dict | None = None) -> dict:
    """Run the sweep, the scenes and the clutter set; returns {"conditions", "targets",
    "backends": {name: figures}, "default"}; `reference` adds pupil_apriltags with its library
    defaults as a peer ("reference"). Figures: detection_rate, detection_rate_near (distance <=
    near_limit [m]), misses_near, by blur, by distance x blur, position_error_m and
    heading_error_deg ({median, p95}, overall and at_0.5m), corner_error_px, fps (CPU time, and
    wall time), frame_ms (CPU, median and p95), wrong_ids; scenes {recall, recall_by_size_px,
    tags_by_class, wrong_ids, recall_vs_reference}; clutter {false_positives, by_kind};
    wrong_ids_total; missed (the targets it misses) and meets_targets; and at the top level the
    default backend's "missed" and "meets_targets". `targets`: overrides of `TARGETS` by name."""
    wanted = resolve(TARGETS, targets)
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        return _benchmark(distances, angles, blurs, noises, tuple(backends), seed, near_limit, tag_size, scenes,
                          clutter, reference, progress, wanted)
    finally:
        cv2.setNumThreads(threads)


def _benchmark(distances, angles, blurs, noises, backends, seed, near_limit, tag_size, scenes, clutter, reference,
               progress, wanted):
    detectors = _detectors(backends, with_reference=reference)
    records = {b: [] for b in detectors}
    cpu = {b: [] for b in detectors}
    wall = {b: 0.0 for b in detectors}
    est = None
    n = 0
    # Render everything first (grey, 0.3 MB a frame), then detect: detection inside the live sim
    # session crashed the interpreter now and then (a native-library interaction, not reproduced
    # with the sim closed).
    frames = [(cond, cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), K, ext, truth)
              for cond, img, K, ext, truth in render_frames(distances, angles, blurs, noises, seed, tag_size=tag_size)]
    for cond, img, K, ext, truth in frames:
        if est is None:
            est = TagPoseEstimator(K, None, TagSizes(default=tag_size), extrinsics=ext)
        n += 1
        for b, det in detectors.items():
            t0, c0 = time.perf_counter(), time.process_time()
            dets = det.detect(img)
            cpu[b].append(time.process_time() - c0)
            wall[b] += time.perf_counter() - t0
            found = [x for x in dets if x.tag_id == truth["tag_id"]]
            pose = est.estimate(found[0]) if found else None
            rec = dict(cond, detected=pose is not None, pos=None, yaw=None, corner=None,
                       wrong=len(dets) - len(found), rescued=bool(found and found[0].extras.get("rescued")))
            if pose is not None:
                rec["pos"] = float(np.linalg.norm(pose.t_robot - truth["t_robot"]))
                rec["yaw"] = abs(_wrap_deg(pose.yaw_robot - truth["yaw_robot"]))
                rec["corner"] = float(np.max(np.linalg.norm(found[0].corners - truth["corners"], axis=1)))
            records[b].append(rec)
        if progress is not None:
            progress(n)
    del frames
    out = {}
    default = "apriltag" if "apriltag" in backends else backends[0]
    for b, recs in records.items():
        out[b] = _sweep_figures(recs, distances, blurs, near_limit)
        total = sum(cpu[b])
        out[b]["fps"] = len(recs) / total if total > 0 else None
        out[b]["fps_wall"] = len(recs) / wall[b] if wall[b] > 0 else None
        out[b]["frame_ms"] = {"median": 1000 * float(np.median(cpu[b])), "p95": 1000 * float(np.percentile(cpu[b], 95))}
    scene = _scene_figures(detectors, scenes, seed, progress, n) if scenes > 0 else {}
    clut = _clutter_figures(detectors, clutter, seed) if clutter > 0 else {}
    for b in detectors:
        f = out[b]
        if scene:
            f["scenes"] = scene[b]
            ref = scene.get(REFERENCE, {}).get("recall")
            f["scenes"]["recall_vs_reference"] = (f["scenes"]["recall"] / ref) if ref else None
        if clut:
            f["clutter"] = clut[b]
        wrong = (f["wrong_ids"] + f.get("scenes", {}).get("wrong_ids", 0)
                 + f.get("clutter", {}).get("false_positives", 0))
        f["wrong_ids_total"] = int(wrong)
        med05 = f["position_error_m"]["at_0.5m"]["median"]
        f["missed"] = judge(wanted, {"detection_rate_near": f["detection_rate_near"], "position_error_at_0.5m": med05,
                                     "wrong_ids": int(wrong)})
        f["meets_targets"] = not f["missed"]
        if REFERENCE in out and b != REFERENCE and out[REFERENCE]["fps"]:
            f["fps_vs_reference"] = f["fps"] / out[REFERENCE]["fps"]
    return {"conditions": {"distances_m": list(distances), "angles_deg": list(angles), "blur_sigma_px": list(blurs),
                           "noise_sigma_grey": list(noises), "seed": seed, "near_limit_m": near_limit,
                           "tag_size_m": tag_size, "frames": n, "scene_frames": scenes, "clutter_images": clutter,
                           "threads": 1, "reference_tuning": dict(REFERENCE_TUNING) if reference else None},
            "targets": {n: t.value for n, t in wanted.items()},
            "backends": out, "default": default,
            "missed": [f"{default}: {m}" for m in out[default]["missed"]], "meets_targets": out[default]["meets_targets"]}


def _rate(recs) -> float | None:
    return sum(r["detected"] for r in recs) / len(recs) if recs else None


def _sweep_figures(recs, distances, blurs, near_limit) -> dict:
    near = [r for r in recs if r["distance"] <= near_limit + 1e-9]
    at05 = [r for r in recs if abs(r["distance"] - 0.5) < 1e-9]
    per_d = {}
    for d in distances:
        rd = [r for r in recs if abs(r["distance"] - d) < 1e-9]
        per_d[f"{d:g}"] = {"detection_rate": _rate(rd),
                           "by_blur": {f"{bl:g}": _rate([r for r in rd if r["blur"] == bl]) for bl in blurs},
                           "median_position_error_m": _stats(r["pos"] for r in rd)["median"]}
    return {
        "frames": len(recs),
        "detection_rate": _rate(recs),
        "detection_rate_near": _rate(near),
        "misses_near": [{k: r[k] for k in ("distance", "angle", "blur", "noise")} for r in near if not r["detected"]],
        "rescued": int(sum(r["rescued"] for r in recs)),
        "wrong_ids": int(sum(r["wrong"] for r in recs)),
        "position_error_m": {"overall": _stats(r["pos"] for r in recs), "at_0.5m": _stats(r["pos"] for r in at05)},
        "heading_error_deg": {"overall": _stats(r["yaw"] for r in recs), "at_0.5m": _stats(r["yaw"] for r in at05)},
        "corner_error_px": {"overall": _stats(r["corner"] for r in recs), "near": _stats(r["corner"] for r in near)},
        "detection_rate_near_by_blur": {f"{bl:g}": _rate([r for r in near if r["blur"] == bl]) for bl in blurs},
        "per_distance": per_d,
    }


SIZE_BINS = ((10.0, 15.0), (15.0, 25.0), (25.0, 50.0), (50.0, 1e9))   # [px, black square side]


def _scene_figures(detectors, n_frames, seed, progress, n0) -> dict:
    recs: dict[str, dict] = {b: {"visible": 0, "found": 0, "wrong": 0, "classes": {}, "bins": [[0, 0] for _ in SIZE_BINS]}
            for b in detectors}
    frames = list(render_scenes(n_frames, seed))
    for k, (img, tags, _p) in enumerate(frames):
        for b, det in detectors.items():
            found, wrong = _match(det.detect(img), tags)
            r = recs[b]
            r["wrong"] += wrong
            for i, t in enumerate(tags):
                cls = r["classes"].setdefault(t["class"], [0, 0])
                cls[0] += 1
                cls[1] += i in found
                if t["class"] == "visible":
                    r["visible"] += 1
                    r["found"] += i in found
                    for j, (lo, hi) in enumerate(SIZE_BINS):
                        if lo <= t["side_px"] < hi:
                            r["bins"][j][0] += 1
                            r["bins"][j][1] += i in found
        if progress is not None:
            progress(n0 + k + 1)
    out = {}
    for b, r in recs.items():
        out[b] = {"frames": len(frames), "visible_tags": r["visible"],
                  "recall": r["found"] / r["visible"] if r["visible"] else None,
                  "recall_by_size_px": {f"{lo:g}-{hi:g}" if hi < 1e8 else f">={lo:g}":
                                        (f / t if t else None) for (lo, hi), (t, f) in zip(SIZE_BINS, r["bins"])},
                  "tags_by_class": {c: {"tags": v[0], "detected": v[1]} for c, v in sorted(r["classes"].items())},
                  "wrong_ids": int(r["wrong"])}
    return out


def _clutter_figures(detectors, n, seed) -> dict:
    out: dict[str, dict] = {b: {"images": 0, "false_positives": 0, "by_kind": {}} for b in detectors}
    for kind, img in clutter_images(n, seed):
        for b, det in detectors.items():
            fp = len(det.detect(img))
            o = out[b]
            o["images"] += 1
            o["false_positives"] += fp
            o["by_kind"][kind] = o["by_kind"].get(kind, 0) + fp
    return out


def format_table(result: dict) -> str:
    """A human-readable table of `benchmark_vision`'s result."""
    cond = result["conditions"]
    default = result.get("default", "apriltag")
    lines = [f"sweep: {cond['frames']} frames (distance {cond['distances_m']} m, angle {cond['angles_deg']} deg, "
             f"blur {cond['blur_sigma_px']} px, noise {cond['noise_sigma_grey']} grey); detection on one thread",
             f"{'backend':9} {'det<=1.5m':>9} {'det all':>8} {'pos@0.5 med/p95 [mm]':>21} "
             f"{'yaw@0.5 med/p95 [deg]':>22} {'corner med/p95 [px]':>20} {'fps cpu/wall':>13}  targets"]

    def pair(s, scale=1.0, fmt="{:.1f}"):
        return "-" if s["median"] is None else f"{fmt.format(scale * s['median'])}/{fmt.format(scale * s['p95'])}"

    for b, f in result["backends"].items():
        tgt = ("met" if f["meets_targets"] else "MISSED") if b != REFERENCE else "(peer)"
        fps = f"{f['fps'] or 0:.1f}/{f['fps_wall'] or 0:.1f}"
        lines.append(f"{b:9} {100 * f['detection_rate_near']:8.1f}% {100 * f['detection_rate']:7.1f}% "
                     f"{pair(f['position_error_m']['at_0.5m'], 1000):>21} "
                     f"{pair(f['heading_error_deg']['at_0.5m'], 1.0, '{:.2f}'):>22} "
                     f"{pair(f['corner_error_px']['overall'], 1.0, '{:.2f}'):>20} {fps:>13}  {tgt}")
    blurs = [f"{b:g}" for b in cond["blur_sigma_px"]]
    lines.append("detected [%] by distance [m], for blur sigma " + "/".join(blurs) + " px:")
    for b, f in result["backends"].items():
        cells = [f"{d}: " + "/".join("-" if v["by_blur"][bl] is None else f"{100 * v['by_blur'][bl]:.0f}"
                                     for bl in blurs)
                 for d, v in f["per_distance"].items()]
        lines.append(f"  {b:9} " + "  ".join(cells))
    misses = result["backends"].get(default, {}).get("misses_near", [])
    if misses:
        lines.append(f"  {default} misses within {cond['near_limit_m']:g} m: " + ", ".join(
            f"{m['distance']:g} m/{m['angle']:g} deg/blur {m['blur']:g}/noise {m['noise']:g}" for m in misses))
    if any("scenes" in f for f in result["backends"].values()):
        lines.append(f"scenes: {cond['scene_frames']} degraded multi-tag frames; clutter: {cond['clutter_images']} "
                     "tag-free images")
        lines.append(f"{'backend':9} {'recall':>7} {'vs ref':>6}   by side [px] 10-15 15-25 25-50 >=50 "
                     f"{'wrong ids':>9} {'clutter FP':>10} {'wrong total':>11}")
        for b, f in result["backends"].items():
            sc, c = f.get("scenes"), f.get("clutter") or {}
            if sc is None:
                continue
            bins = " ".join("    -" if v is None else f"{100 * v:5.0f}" for v in sc["recall_by_size_px"].values())
            ratio = "-" if sc.get("recall_vs_reference") is None else f"{sc['recall_vs_reference']:.2f}"
            lines.append(f"{b:9} {100 * (sc['recall'] or 0):6.1f}% {ratio:>6}   {'':12} {bins} {sc['wrong_ids']:>9} "
                         f"{c.get('false_positives', 0):>10} {f['wrong_ids_total']:>11}")
        lines.append("  tags not counted in the recall, detected/all: " + "; ".join(
            f"{b} " + ", ".join(f"{cls} {v['detected']}/{v['tags']}" for cls, v in f["scenes"]["tags_by_class"].items()
                                if cls != "visible")
            for b, f in result["backends"].items() if "scenes" in f))
    return "\n".join(lines)


def bench_vision(quick: bool = False, backends=None, seed: int = 0, targets: dict | None = None,
                 show_progress: bool = False) -> tuple[dict, str]:
    """`botlab bench vision [--quick] [--backend B ...] [--seed N] [--json]`: (result, text); it
    meets its targets when the default backend ("apriltag", else the first one asked for) does.
    `quick` runs `QUICK` (a smaller sweep and sets: a smoke test; the targets are defined on the
    full sweep). `show_progress`: a frame counter on stderr."""
    kw: dict = dict(QUICK) if quick else {}
    backends = tuple(backends or BACKENDS)
    total = (len(kw.get("distances", DISTANCES)) * len(kw.get("angles", ANGLES)) * len(kw.get("blurs", BLURS))
             * len(kw.get("noises", NOISES))) + kw.get("scenes", SCENE_FRAMES)

    def progress(i):
        if show_progress:
            print(f"\rbench vision: frame {i}/{total}", end="", file=sys.stderr, flush=True)

    result = benchmark_vision(backends=backends, seed=int(seed or 0), progress=progress, targets=targets, **kw)
    if show_progress:
        print(file=sys.stderr)
    return result, format_table(result) + "\n" + verdict(resolve(TARGETS, result["targets"]), result["missed"])

"""`botlab bench vision`: AprilTag detection and pose accuracy of both backends on sim2d frames.

Frames come through the HAL sim backend (behaviors never import sim2d): a world with one crate
(tag 36h11, `tag_size` black square) at the origin, its tag face toward +x, written as a sim2d
YAML world to a temporary file; the robot is teleported to look at the tag from each test pose
of a sweep over distance (camera to tag centre in the floor plane [m]), viewing angle (from the
tag's normal [deg]), Gaussian blur (sigma [px]) and extra Gaussian noise (sigma [grey levels],
on top of the renderer's own 2 grey levels). Every frame is rendered once and given to both
detector backends; each detection's pose (IPPE, lower reprojection error) in the robot frame is
compared with the truth.

Reported per backend: detection rate (all, within `near_limit` = 1.5 m), position error [m] and
heading error [deg] (median, 95th percentile; at 0.5 m and overall), and detection + pose
frames per second. Targets: >= 98 % detected within 1.5 m, median position error < 1 cm at 0.5 m.
"""

from __future__ import annotations

import itertools
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

import hal
from plugins.vision import CameraExtrinsics, TagDetector, TagPoseEstimator, TagSizes

DISTANCES = (0.2, 0.35, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0)   # [m]
ANGLES = (0.0, 20.0, 40.0, 60.0)                        # [deg]
BLURS = (0.0, 1.0, 2.0)                                 # [px]
NOISES = (0.0, 4.0, 8.0)                                # [grey levels]
BACKENDS = ("apriltag", "opencv")
TARGET_DETECTION = 0.98
TARGET_MEDIAN_POS_AT_05 = 0.01   # [m]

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


def render_frames(distances=DISTANCES, angles=ANGLES, blurs=BLURS, noises=NOISES, seed: int = 0,
                  tag_id: int = 5, crate_size: float = 0.15, tag_size: float = 0.08):
    """Yield (condition dict, BGR image, K, extrinsics, truth dict) for the whole sweep."""
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench_vision.yaml"
        path.write_text(_WORLD.format(tag_id=tag_id, size=crate_size, tag_size=tag_size))
        with hal.connect("sim", world=str(path), seed=seed, camera_rate=0.0) as robot:
            sim = robot.inner.sim
            crate = sim.crates()[0]
            face = np.array([crate.x + math.cos(crate.theta) * crate.size / 2,
                             crate.y + math.sin(crate.theta) * crate.size / 2, crate.z + crate.size / 2])
            sim.render_camera()                       # builds the renderer: read its mount
            model = getattr(getattr(sim, "_camera", None), "model", None)
            ext = (CameraExtrinsics(model.mount_x, model.mount_y, model.mount_z, model.pitch) if model is not None
                   else CameraExtrinsics())
            K = np.asarray(sim.camera_matrix(), dtype=np.float64)
            for d, a, blur, noise in itertools.product(distances, angles, blurs, noises):
                side = 1.0 if rng.random() < 0.5 else -1.0
                view = crate.theta + side * math.radians(a)           # tag normal -> camera direction
                cam = face[:2] + d * np.array([math.cos(view), math.sin(view)])
                heading = view + math.pi + math.radians(rng.uniform(-12.0, 12.0))   # tag off-centre
                rx = cam[0] - ext.x * math.cos(heading) + ext.y * math.sin(heading)
                ry = cam[1] - ext.x * math.sin(heading) - ext.y * math.cos(heading)
                sim.teleport(rx, ry, heading)
                img = sim.render_camera()
                if blur > 0:
                    img = cv2.GaussianBlur(img, (0, 0), blur)
                if noise > 0:
                    img = np.clip(img + rng.normal(0.0, noise, img.shape), 0, 255).astype(np.uint8)
                c, s = math.cos(heading), math.sin(heading)
                dx, dy = face[0] - rx, face[1] - ry
                truth = {"tag_id": tag_id, "t_robot": np.array([c * dx + s * dy, -s * dx + c * dy, face[2]]),
                         "yaw_robot": crate.theta - heading}
                cond = {"distance": d, "angle": a, "blur": blur, "noise": noise}
                yield cond, img, K, ext, truth


def benchmark_vision(distances=DISTANCES, angles=ANGLES, blurs=BLURS, noises=NOISES, backends=BACKENDS,
                     seed: int = 0, near_limit: float = 1.5, tag_size: float = 0.08, progress=None) -> dict:
    """Run the sweep; returns {"conditions": {...}, "backends": {name: figures}, "targets": {...},
    "default": name}. Figures: detection_rate, detection_rate_near (distance <= near_limit [m]),
    position_error_m and heading_error_deg ({median, p95}, overall and at_0.5m), fps,
    per_distance detection rates and median position errors."""
    detectors = {b: TagDetector("tag36h11", backend=b) for b in backends}
    records = {b: [] for b in backends}
    seconds = {b: 0.0 for b in backends}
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
            t0 = time.perf_counter()
            found = [x for x in det.detect(img) if x.tag_id == truth["tag_id"]]
            pose = est.estimate(found[0]) if found else None
            seconds[b] += time.perf_counter() - t0
            rec = dict(cond, detected=pose is not None, pos=None, yaw=None)
            if pose is not None:
                rec["pos"] = float(np.linalg.norm(pose.t_robot - truth["t_robot"]))
                rec["yaw"] = abs(_wrap_deg(pose.yaw_robot - truth["yaw_robot"]))
            records[b].append(rec)
        if progress is not None:
            progress(n)
    out = {}
    for b, recs in records.items():
        near = [r for r in recs if r["distance"] <= near_limit + 1e-9]
        at05 = [r for r in recs if abs(r["distance"] - 0.5) < 1e-9]
        per_d = {}
        for d in distances:
            rd = [r for r in recs if abs(r["distance"] - d) < 1e-9]
            per_d[f"{d:g}"] = {"detection_rate": sum(r["detected"] for r in rd) / max(1, len(rd)),
                               "median_position_error_m": _stats(r["pos"] for r in rd)["median"]}
        out[b] = {
            "frames": len(recs),
            "detection_rate": sum(r["detected"] for r in recs) / max(1, len(recs)),
            "detection_rate_near": sum(r["detected"] for r in near) / max(1, len(near)),
            "position_error_m": {"overall": _stats(r["pos"] for r in recs),
                                 "at_0.5m": _stats(r["pos"] for r in at05)},
            "heading_error_deg": {"overall": _stats(r["yaw"] for r in recs),
                                  "at_0.5m": _stats(r["yaw"] for r in at05)},
            "detection_rate_near_by_blur": {
                f"{bl:g}": sum(r["detected"] for r in near if r["blur"] == bl) / max(1, sum(r["blur"] == bl for r in near))
                for bl in blurs},
            "fps": len(recs) / seconds[b] if seconds[b] > 0 else None,
            "per_distance": per_d,
        }
        med05 = out[b]["position_error_m"]["at_0.5m"]["median"]
        out[b]["meets_targets"] = bool(out[b]["detection_rate_near"] >= TARGET_DETECTION
                                       and med05 is not None and med05 < TARGET_MEDIAN_POS_AT_05)
    return {"conditions": {"distances_m": list(distances), "angles_deg": list(angles), "blur_sigma_px": list(blurs),
                           "noise_sigma_grey": list(noises), "seed": seed, "near_limit_m": near_limit,
                           "tag_size_m": tag_size, "frames": n},
            "targets": {"detection_rate_near": TARGET_DETECTION, "median_position_error_at_0.5m": TARGET_MEDIAN_POS_AT_05},
            "backends": out}


def format_table(result: dict) -> str:
    """A human-readable table of `benchmark_vision`'s result."""
    lines = [f"{'backend':9} {'det<=1.5m':>9} {'det all':>8} {'pos@0.5 med/p95 [mm]':>21} "
             f"{'pos all med/p95 [mm]':>21} {'yaw all med/p95 [deg]':>22} {'fps':>6}  targets"]
    for b, f in result["backends"].items():
        def mm(s):
            return "-" if s["median"] is None else f"{1000 * s['median']:.1f}/{1000 * s['p95']:.1f}"
        yaw = f["heading_error_deg"]["overall"]
        yaws = "-" if yaw["median"] is None else f"{yaw['median']:.2f}/{yaw['p95']:.2f}"
        lines.append(f"{b:9} {100 * f['detection_rate_near']:8.1f}% {100 * f['detection_rate']:7.1f}% "
                     f"{mm(f['position_error_m']['at_0.5m']):>21} {mm(f['position_error_m']['overall']):>21} "
                     f"{yaws:>22} {f['fps'] or 0:6.1f}  {'met' if f['meets_targets'] else 'MISSED'}")
    return "\n".join(lines)


def cmd_bench_vision(args) -> int:
    """`botlab bench vision [--quick] [--backend B ...] [--seed N] [--json]`: 0 when the default
    backend ("apriltag") meets the targets, 1 otherwise."""
    quick = bool(getattr(args, "quick", False))
    kw = {}
    if quick:
        kw = {"distances": (0.2, 0.5, 1.0, 1.5), "angles": (0.0, 45.0), "blurs": (0.0, 1.5), "noises": (0.0, 6.0)}
    backends = tuple(getattr(args, "backend", None) or BACKENDS)
    tty = sys.stderr.isatty()
    total = (len(kw.get("distances", DISTANCES)) * len(kw.get("angles", ANGLES)) * len(kw.get("blurs", BLURS))
             * len(kw.get("noises", NOISES)))

    def progress(i):
        if tty:
            print(f"\rbench vision: frame {i}/{total}", end="", file=sys.stderr, flush=True)

    result = benchmark_vision(backends=backends, seed=int(getattr(args, "seed", 0) or 0), progress=progress, **kw)
    if tty:
        print(file=sys.stderr)
    if getattr(args, "json", False):
        print(json.dumps(result))
        print(format_table(result), file=sys.stderr)
    else:
        print(format_table(result))
    default = "apriltag" if "apriltag" in result["backends"] else backends[0]
    return 0 if result["backends"][default]["meets_targets"] else 1

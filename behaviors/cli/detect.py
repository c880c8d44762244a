"""`botlab detect IMAGE... [--family 36h11] [--backend apriltag|opencv] [--intrinsics FILE --size M]
[--draw OUT.png] [--json]`: find AprilTags in images, print ids, corners and (with intrinsics and
a tag size) poses, optionally draw them. `botlab calibrate-camera IMAGE... --board 9x6 --square M`:
camera intrinsics and distortion from checkerboard photos.

Corners are in pixels (OpenCV convention: pixel centres at integers), order bottom-left,
bottom-right, top-right, top-left of the upright tag; poses in the camera frame (x right, y down,
z forward) [m]. Exit status: 0 when every image was read (tags found or not), 2 on bad input.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from .common import positive_float

# OpenCV and the detectors load when a command of this module runs: `botlab` builds every
# command's parser, and the others do not need them.


def draw_detections(image: np.ndarray, detections, poses=None, K=None, dist=None) -> np.ndarray:
    """A BGR copy of `image` with each tag's outline (first corner marked), id and, given poses
    and K, its axes (x red, y green, z blue; half the tag size long)."""
    import cv2
    out = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    poses = {p.tag_id: p for p in (poses or [])}
    for d in detections:
        pts = np.rint(d.corners * 16).astype(np.int32)
        cv2.polylines(out, [pts], True, (0, 255, 0), 2, cv2.LINE_AA, shift=4)
        cv2.circle(out, tuple(int(v) for v in np.rint(d.corners[0])), 4, (0, 0, 255), -1)
        cv2.putText(out, str(d.tag_id), tuple(int(v) for v in np.rint(d.center)), cv2.FONT_HERSHEY_SIMPLEX,
                    0.6, (255, 0, 255), 2, cv2.LINE_AA)
        p = poses.get(d.tag_id)
        if p is not None and K is not None:
            rvec = cv2.Rodrigues(p.R)[0]
            cv2.drawFrameAxes(out, K, np.zeros(5) if dist is None else dist, rvec, p.t, p.size / 2, 2)
    return out


def _draw_path(base: str, index: int, count: int) -> Path:
    path = Path(base)
    if count == 1:
        return path
    return path.with_name(f"{path.stem}_{index}{path.suffix or '.png'}")


def cmd_detect(args) -> int:
    """Run `botlab detect` on parsed `args` (images, family, backend, intrinsics, size, draw, json)."""
    import cv2
    from botlab.plugins.vision import IntrinsicsError, TagDetector, TagPoseEstimator, TagSizes, load_intrinsics

    def err(msg):
        print(f"botlab detect: {msg}", file=sys.stderr)
        return 2

    try:
        detector = TagDetector(getattr(args, "family", "tag36h11") or "tag36h11",
                               backend=getattr(args, "backend", None) or "apriltag")
    except (ValueError, ImportError) as e:
        return err(str(e))
    estimator = None
    intr = None
    if getattr(args, "intrinsics", None):
        if not getattr(args, "size", None):
            return err("--intrinsics needs --size M (the side of the tag's black square [m])")
        try:
            intr = load_intrinsics(args.intrinsics)
            estimator = TagPoseEstimator(intr.K, intr.dist, TagSizes(default=float(args.size)))
        except (IntrinsicsError, ValueError) as e:
            return err(str(e))
    elif getattr(args, "size", None):
        return err("--size needs --intrinsics FILE (a calibration file with K and dist)")
    results = []
    images = list(args.images)
    for i, name in enumerate(images):
        if not Path(name).is_file():
            return err(f"{name}: no such image file")
        img = cv2.imread(str(name), cv2.IMREAD_COLOR)
        if img is None:
            return err(f"{name}: cannot read the image")
        dets = detector.detect(img)
        poses = [estimator.estimate(d) for d in dets] if estimator is not None else []
        entry: dict = {"image": str(name), "width": int(img.shape[1]), "height": int(img.shape[0]),
                 "tags": [d.to_dict() for d in dets]}
        for t, p in zip(entry["tags"], poses):
            t["pose"] = p.to_dict()
        if getattr(args, "draw", None):
            out = _draw_path(args.draw, i, len(images))
            cv2.imwrite(str(out), draw_detections(img, dets, poses, None if intr is None else intr.K,
                                                  None if intr is None else intr.dist))
            entry["drawn"] = str(out)
        results.append(entry)
        stream = sys.stderr if getattr(args, "json", False) else sys.stdout
        print(f"{name}: {len(dets)} tag(s) [{detector.family}, {detector.backend}]", file=stream)
        for t in entry["tags"]:
            corners = " ".join(f"({x:.2f},{y:.2f})" for x, y in t["corners"])
            line = f"  id {t['id']:3d}  corners {corners}"
            if "pose" in t:
                px, py, pz = t["pose"]["t_camera"]
                line += (f"  t=({px:.3f}, {py:.3f}, {pz:.3f}) m  d={t['pose']['distance']:.3f} m  "
                         f"reproj {t['pose']['reprojection_error_px']:.2f} px"
                         + ("  AMBIGUOUS" if t["pose"]["ambiguous"] else ""))
            print(line, file=stream)
    if getattr(args, "json", False):
        print(json.dumps({"family": detector.family, "backend": detector.backend, "images": results}))
    return 0


def cmd_calibrate_camera(args) -> int:
    """`botlab calibrate-camera IMAGE... --board COLSxROWS --square M --out FILE [--json]`:
    camera intrinsics and distortion from checkerboard photos (inner corners COLS x ROWS, squares
    M metres), written as the calibration file `--intrinsics` and the mbot backend read."""
    import cv2
    from botlab.plugins.vision.camera_calibration import calibrate_camera, save_intrinsics

    def err(msg):
        print(f"botlab calibrate-camera: {msg}", file=sys.stderr)
        return 2

    try:
        cols, rows = (int(v) for v in str(args.board).lower().split("x"))
        if cols < 2 or rows < 2:
            raise ValueError
    except ValueError:
        return err(f"--board {args.board!r}: give the inner corners as COLSxROWS, e.g. 9x6")
    images = []
    for name in args.images:
        img = cv2.imread(str(name), cv2.IMREAD_COLOR) if Path(name).is_file() else None
        if img is None:
            return err(f"{name}: " + ("cannot read the image" if Path(name).is_file() else "no such image file"))
        images.append(img)
    try:
        cal = calibrate_camera(images, board=(cols, rows), square=float(args.square))
    except ValueError as e:
        return err(str(e))
    out = save_intrinsics(args.out, cal)
    skipped = [str(args.images[i]) for i in range(len(images)) if i not in cal.used]
    result = {"file": str(out), "rms_px": round(cal.rms, 4), "K": cal.K.round(3).tolist(),
              "dist": cal.dist.round(5).tolist(), "width": cal.image_size[0], "height": cal.image_size[1],
              "images_used": len(cal.used), "images_skipped": skipped}
    stream = sys.stderr if getattr(args, "json", False) else sys.stdout
    print(f"calibrated from {len(cal.used)} of {len(images)} images: fx {cal.K[0, 0]:.1f} fy {cal.K[1, 1]:.1f} "
          f"cx {cal.K[0, 2]:.1f} cy {cal.K[1, 2]:.1f} px, reprojection RMS {cal.rms:.3f} px -> {out}", file=stream)
    for name in skipped:
        print(f"  no board found in {name}", file=stream)
    if getattr(args, "json", False):
        print(json.dumps(result))
    return 0


def run(args) -> int:
    return cmd_calibrate_camera(args) if args.command == "calibrate-camera" else cmd_detect(args)


def add_parser(sub) -> None:
    p = sub.add_parser("detect", help="find AprilTags in images: ids, corners, poses; draw them")
    p.add_argument("images", nargs="+", metavar="IMAGE")
    p.add_argument("--family", default="36h11", choices=["36h11", "25h9", "16h5"])
    p.add_argument("--backend", default="apriltag", choices=["apriltag", "opencv"])
    p.add_argument("--intrinsics", metavar="FILE", help="camera calibration (YAML/JSON: K, dist)")
    p.add_argument("--size", type=positive_float, metavar="M", help="tag black square side [m] (needs --intrinsics)")
    p.add_argument("--draw", metavar="OUT.png", help="write the image with the tags drawn")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)
    p = sub.add_parser("calibrate-camera", help="camera intrinsics and distortion from checkerboard photos")
    p.add_argument("images", nargs="+", metavar="IMAGE")
    p.add_argument("--board", required=True, metavar="COLSxROWS", help="inner corners of the board, e.g. 9x6")
    p.add_argument("--square", required=True, type=positive_float, metavar="M", help="side of one square [m]")
    p.add_argument("--out", default="camera.yaml", help="calibration file to write (.yaml or .json)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)

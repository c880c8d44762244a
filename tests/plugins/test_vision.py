"""plugins.vision: real detectors on sim2d renders, tag poses, calibration files, calibration."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from botlab.plugins.vision import (CameraExtrinsics, IntrinsicsError, TagDetector, TagPoseEstimator, TagSizeError,
                            TagSizes, calibrate_camera, load_intrinsics, save_intrinsics)
from botlab.plugins.vision.tags import diagonal_center
from botlab.plugins.vision.pose import tag_object_points
from botlab.sim2d.camera import CameraModel, CameraRenderer, CrateView, tag_corners_world
from botlab.sim2d.world import World, polygon_edges

pytest.importorskip("pupil_apriltags")

MODEL = CameraModel()
ROBOT = (0.0, 0.0, 0.0)
K = MODEL.intrinsic_matrix()
EXTRINSICS = CameraExtrinsics(MODEL.mount_x, MODEL.mount_y, MODEL.mount_z, MODEL.pitch)


def box_world() -> World:
    outline = np.array([[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]])
    return World(name="box", edges=polygon_edges(outline), polygons=(outline,), bounds=(-3, -3, 3, 3))


def crate_at(tag_id: int, distance: float, bearing: float = 0.0, turn: float = 0.0) -> CrateView:
    """A crate whose tag face centre is `distance` from the camera at `bearing`, turned by `turn`."""
    size = 0.15
    fx = MODEL.mount_x + distance * math.cos(bearing)
    fy = distance * math.sin(bearing)
    heading = bearing + math.pi + turn
    return CrateView(tag_id=tag_id, x=fx - math.cos(heading) * size / 2,
                     y=fy - math.sin(heading) * size / 2, theta=heading, size=size)


def truth(renderer, crate):
    """(pixels (4, 2), R (3, 3), t (3,)) of the tag in detection order and the camera frame."""
    world = tag_corners_world(crate, 0.0, order="apriltag")
    pix, _ = renderer.project_points(ROBOT, world)
    centre, rot = MODEL.camera_pose(ROBOT)
    cam = (world - centre) @ rot.T                      # BL, BR, TR, TL
    x = cam[1] - cam[0]
    y = cam[0] - cam[3]                                 # down
    x, y = x / np.linalg.norm(x), y / np.linalg.norm(y)
    R = np.stack([x, y, np.cross(x, y)], axis=1)
    return pix, R, cam.mean(axis=0)


CASES = [(0.3, 0.0, 0.0), (0.5, 0.2, 0.4), (0.8, -0.3, -0.7), (1.2, 0.1, 0.9), (1.5, 0.0, 0.2)]


@pytest.fixture(scope="module")
def frames():
    renderer = CameraRenderer(box_world(), seed=3)
    out = []
    for i, (d, b, turn) in enumerate(CASES):
        crate = crate_at(i + 1, d, b, turn)
        out.append((renderer.render(ROBOT, [crate]), crate, truth(renderer, crate)))
    return out


@pytest.mark.parametrize("backend", ["apriltag", "opencv"])
def test_backends_find_tags_with_subpixel_corners(frames, backend):
    detector = TagDetector("tag36h11", backend=backend)
    for img, crate, (pix, _R, _t) in frames:
        found = detector.detect(img)
        assert [d.tag_id for d in found] == [crate.tag_id]
        err = np.abs(found[0].corners - pix).max()
        assert err < 1.0, (backend, crate, err)
        assert np.abs(found[0].center - diagonal_center(pix)).max() < 1.0  # image of the tag centre
    assert detector.detect(np.full((120, 160), 128, np.uint8)) == []   # nothing: empty list


@pytest.mark.parametrize("backend", ["apriltag", "opencv"])
def test_pose_matches_truth_in_camera_and_robot_frames(frames, backend):
    detector = TagDetector(backend=backend)
    est = TagPoseEstimator(K, None, TagSizes(default=0.08), extrinsics=EXTRINSICS)
    for img, crate, (_pix, R, t) in frames:
        pose = est.estimate(detector.detect(img)[0])
        d = np.linalg.norm(t)
        assert np.linalg.norm(pose.t - t) < 0.01 + 0.01 * d, (crate, pose.t, t)
        angle = math.degrees(math.acos(min(1.0, (np.trace(pose.R.T @ R) - 1) / 2)))
        assert angle < 5.0 or pose.ambiguous
        centre = tag_corners_world(crate, 0.0).mean(axis=0)   # robot at the origin: robot = world
        assert np.linalg.norm(pose.t_robot - centre) < 0.01 + 0.01 * d
        face_yaw = crate.theta                                 # +x face normal (outward)
        assert abs(math.remainder(pose.yaw_robot - face_yaw, 2 * math.pi)) < math.radians(6)


def _project(R, t, size, noise=0.0, rng=None):
    pts, _ = cv2.projectPoints(tag_object_points(size), cv2.Rodrigues(R)[0], t, K, np.zeros(5))
    pts = pts.reshape(4, 2)
    if noise:
        pts = pts + rng.normal(0, noise, pts.shape)
    return pts


def _rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_ambiguity_lower_error_and_consistency():
    rng = np.random.default_rng(5)
    est = TagPoseEstimator(K, None, 0.08)
    # a large, strongly tilted near tag: unambiguous, the right solution wins
    R = _rot_y(math.radians(40))
    pose = est.estimate_corners(1, _project(R, np.array([0.05, 0.0, 0.4]), 0.08, 0.05, rng))
    assert not pose.ambiguous and pose.alt_error > pose.error
    assert np.linalg.norm(pose.t - [0.05, 0.0, 0.4]) < 0.005
    assert math.degrees(math.acos(min(1, (np.trace(pose.R.T @ R) - 1) / 2))) < 3
    # a small, far, slightly tilted tag with pixel noise: flagged; consistency resolves it
    R = _rot_y(math.radians(10))
    t = np.array([0.0, 0.0, 2.5])
    previous = est.estimate_corners(2, _project(R, t, 0.08))
    swaps = ambiguous = 0
    for _ in range(20):
        pose = est.estimate_corners(2, _project(R, t, 0.08, 0.3, rng))
        if not pose.ambiguous:
            continue
        ambiguous += 1
        assert pose.alt_R is not None and pose.alt_error >= pose.error
        chosen = pose.choose_consistent(previous)
        ang = lambda Ra: math.degrees(math.acos(min(1, (np.trace(Ra.T @ R) - 1) / 2)))  # noqa: E731
        assert ang(chosen.R) <= ang(chosen.alt_R)
        swaps += chosen is not pose
    assert ambiguous >= 10 and swaps >= 1   # the lower error alone picks the wrong flip at times
    assert pose.swapped().swapped().error == pose.error


def test_size_table():
    sizes = TagSizes(default=None, sizes={3: 0.05, 4: 0.1})
    assert sizes.size(4) == 0.1
    est = TagPoseEstimator(K, None, sizes)
    with pytest.raises(TagSizeError, match=r"tag id 7.*ids 3, 4"):
        est.estimate_corners(7, np.array([[300, 260], [340, 260], [340, 220], [300, 220]], float))
    assert TagSizes(default=0.08, sizes={3: 0.05}).size(7) == 0.08
    with pytest.raises(ValueError):
        TagSizes(sizes={1: -0.1})


def test_intrinsics_files(tmp_path):
    good = tmp_path / "cam.yaml"
    good.write_text("K: [[500, 0, 319.5], [0, 500, 239.5], [0, 0, 1]]\ndist: [0.1, -0.2, 0, 0, 0.01]\n"
                    "width: 640\nheight: 480\n")
    intr = load_intrinsics(good)
    assert intr.K.shape == (3, 3) and intr.dist.shape == (5,) and (intr.width, intr.height) == (640, 480)
    js = tmp_path / "cam.json"
    js.write_text(json.dumps({"K": [[1, 0, 0], [0, 1, 0]], "dist": [0] * 5, "width": 1, "height": 1}))
    with pytest.raises(IntrinsicsError, match=r"cam\.json.*'K'.*3x3.*\(2, 3\)"):
        load_intrinsics(js)
    bad = tmp_path / "bad.yaml"
    bad.write_text("K: [[500, 0, 319.5], [0, 500, 239.5], [0, 0, 1]]\ndist: [1, 2, 3]\n")
    with pytest.raises(IntrinsicsError, match=r"bad\.yaml.*'dist'"):
        load_intrinsics(bad)
    with pytest.raises(IntrinsicsError, match=r"missing\.yaml"):
        load_intrinsics(tmp_path / "missing.yaml")
    nok = tmp_path / "nok.yaml"
    nok.write_text("dist: [0, 0, 0, 0, 0]\n")
    with pytest.raises(IntrinsicsError, match=r"nok\.yaml.*'K' is missing"):
        load_intrinsics(nok)


# --- calibration on rendered checkerboards ---------------------------------------------------

def render_board(K_true, R, t, board=(9, 6), square=0.03, size=(640, 480)):
    """A checkerboard (board = inner corners) centred on its origin, seen from pose (R, t)."""
    cols, rows = board
    ppm = 4000.0                                        # texture pixels per metre
    margin = square
    w_m, h_m = (cols + 1) * square + 2 * margin, (rows + 1) * square + 2 * margin
    tex = np.full((int(round(h_m * ppm)), int(round(w_m * ppm))), 235, np.uint8)
    sq = int(round(square * ppm))
    m = int(round(margin * ppm))
    for r in range(rows + 1):
        for c in range(cols + 1):
            if (r + c) % 2 == 0:
                tex[m + r * sq:m + (r + 1) * sq, m + c * sq:m + (c + 1) * sq] = 20
    # board coordinates [m] with the first inner corner at (0, 0), centred on the board
    off = np.array([(cols - 1) * square / 2, (rows - 1) * square / 2])
    # texture px = ppm * (X + off + margin + square) - 0.5 for board X centred at 0
    S = np.array([[ppm, 0, ppm * (off[0] + margin + square) - 0.5],
                  [0, ppm, ppm * (off[1] + margin + square) - 0.5], [0, 0, 1]])
    H = K_true @ np.column_stack([R[:, 0], R[:, 1], t])   # board plane (centred) -> image
    M = S @ np.linalg.inv(H)                               # image -> texture
    img = cv2.warpPerspective(tex, M, size, flags=cv2.INTER_AREA | cv2.WARP_INVERSE_MAP,
                              borderValue=150)
    return cv2.GaussianBlur(img, (0, 0), 0.6)


def test_calibration_recovers_intrinsics(tmp_path):
    K_true = np.array([[610.0, 0, 322.0], [0, 605.0, 236.0], [0, 0, 1]])
    rng = np.random.default_rng(11)
    images = []
    for _ in range(12):
        rvec = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3)])
        R = cv2.Rodrigues(rvec)[0]
        t = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), rng.uniform(0.45, 0.65)])
        images.append(render_board(K_true, R, t))
    images.append(np.full((480, 640), 128, np.uint8))      # no board: skipped
    cal = calibrate_camera(images, board=(9, 6), square=0.03)
    assert len(cal.used) >= 10 and 12 not in cal.used
    assert cal.image_size == (640, 480) and cal.rms < 0.5
    for got, want in [(cal.K[0, 0], 610.0), (cal.K[1, 1], 605.0), (cal.K[0, 2], 322.0), (cal.K[1, 2], 236.0)]:
        assert abs(got - want) / want < 0.01, (cal.K, cal.rms)
    path = save_intrinsics(tmp_path / "cal.yaml", cal)
    back = load_intrinsics(path)
    np.testing.assert_allclose(back.K, cal.K)
    assert (back.width, back.height) == (640, 480)
    with pytest.raises(ValueError, match="need at least"):
        calibrate_camera(images[-1:], board=(9, 6), square=0.03)


# --- behaviors: the detect command and the benchmark -------------------------------------------

def test_detect_cli(tmp_path, frames, capsys):
    import argparse

    from botlab.behaviors.cli.detect import cmd_detect
    img_path = tmp_path / "frame.png"
    cv2.imwrite(str(img_path), frames[1][0])
    cal = tmp_path / "cam.json"
    cal.write_text(json.dumps({"K": K.tolist(), "dist": [0] * 5, "width": 640, "height": 480}))
    args = argparse.Namespace(images=[str(img_path)], family="36h11", backend="apriltag", intrinsics=str(cal),
                              size=0.08, draw=str(tmp_path / "out.png"), json=True)
    assert cmd_detect(args) == 0
    out = json.loads(capsys.readouterr().out)
    tag = out["images"][0]["tags"][0]
    assert tag["id"] == frames[1][1].tag_id and abs(tag["pose"]["distance"] - np.linalg.norm(frames[1][2][2])) < 0.01
    assert (tmp_path / "out.png").exists()
    args.size = None
    assert cmd_detect(args) == 2


def test_bench_vision_smoke():
    from botlab.behaviors.bench.vision import benchmark_vision, format_table
    r = benchmark_vision(distances=(0.5, 1.0), angles=(0.0, 40.0), blurs=(0.0,), noises=(4.0,), scenes=2, clutter=3)
    for b in ("apriltag", "opencv", "reference"):
        f = r["backends"][b]
        assert f["frames"] == 4 and f["detection_rate"] == 1.0 and f["wrong_ids_total"] == 0
        assert f["position_error_m"]["at_0.5m"]["median"] < 0.01
        assert f["scenes"]["frames"] == 2 and f["clutter"]["images"] == 3
    assert r["backends"]["apriltag"]["meets_targets"] and r["meets_targets"] and r["missed"] == []
    table = format_table(r)
    assert "apriltag" in table and "scenes" in table


def test_bench_vision_names_the_target_its_default_backend_misses():
    from botlab.behaviors.bench.vision import benchmark_vision
    r = benchmark_vision(distances=(0.5,), angles=(0.0,), blurs=(0.0,), noises=(4.0,), scenes=0, clutter=0,
                         backends=("apriltag",), reference=False, targets={"detection_rate_near": 1.01})
    assert not r["meets_targets"] and r["targets"]["detection_rate_near"] == 1.01
    assert r["missed"] == ["apriltag: detection_rate_near: 1, target >= 1.01 (tags detected within 1.5 m on the sweep)"]


# --- the rescue pass: small blurred tilted tags, and nothing on clutter ------------------------

def _blurred_tilted(tag_id: int, distance: float = 1.4, turn: float = 0.7, blur: float = 2.0):
    renderer = CameraRenderer(box_world(), seed=3)
    crate = crate_at(tag_id, distance, 0.05, turn)
    image = cv2.GaussianBlur(renderer.render(ROBOT, [crate]), (0, 0), blur)
    return image, crate, truth(renderer, crate)


@pytest.mark.parametrize("tag_id", [1, 33, 150])
def test_finds_blurred_tag_at_1_4_m_missed_before(tag_id):
    """A tag 1.4 m away, turned 40 degrees, blurred by a sigma 2 px Gaussian: the first pass as
    tuned before the rescue pass existed (sharpen 2, no decimation) misses it; the default
    detector finds it, with sub-pixel corners and a pose good to 3 cm."""
    image, crate, (pix, _R, t) = _blurred_tilted(tag_id)
    before = TagDetector("tag36h11", sharpen=2.0, quad_decimate=1.0, rescue=False)
    assert tag_id not in [d.tag_id for d in before.detect(image)]
    est = TagPoseEstimator(K, None, TagSizes(default=0.08), extrinsics=EXTRINSICS)
    for backend in ("apriltag", "opencv"):
        found = TagDetector("tag36h11", backend=backend).detect(image)
        assert [d.tag_id for d in found] == [tag_id], backend
        assert found[0].extras.get("rescued"), backend
        assert np.abs(found[0].corners - pix).max() < 1.0, (backend, found[0].corners - pix)
        assert np.linalg.norm(est.estimate(found[0]).t - t) < 0.03, backend


def test_rescue_can_be_turned_off():
    image, _crate, _truth = _blurred_tilted(33)
    assert TagDetector("tag36h11", rescue=False).detect(image) == []
    with pytest.raises(ValueError, match="unknown apriltag tuning"):
        TagDetector("tag36h11", rescue_blurr=(1.0,))


@pytest.mark.parametrize("backend", ["apriltag", "opencv"])
def test_no_tag_on_noise_texture_and_fake_tags(backend):
    """Fixed-seed clutter: Gaussian and uniform noise, random rectangles, a warped checkerboard,
    text, smooth texture, black squares with random bits, other marker dictionaries."""
    from botlab.behaviors.bench.vision import clutter_images
    detector = TagDetector("tag36h11", backend=backend)
    kinds = set()
    for kind, image in clutter_images(16, seed=3):
        if kind == "walls":
            continue
        kinds.add(kind)
        assert detector.detect(image) == [], (backend, kind)
    assert {"noise", "uniform", "checkerboard", "texture", "fake_tags", "other_markers"} <= kinds


def test_decode_patch_reads_every_rotation(frames):
    """The rescue pass's own bit reader: the right id and corner order whichever corner the quad
    starts from."""
    from botlab.plugins.vision.rescue import _order_ccw, decode_patch, rectify
    for img, crate, (pix, _R, _t) in frames:
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float32)
        for r in range(4):
            quad = _order_ccw(np.roll(pix, r, axis=0))
            patch, _H, _J = rectify(gray, quad, 8)
            tag_id, turns, hamming, _margin = decode_patch(patch, "tag36h11")
            assert (tag_id, hamming) == (crate.tag_id, 0)
            np.testing.assert_allclose(np.roll(quad, -turns, axis=0), pix, atol=1e-9)

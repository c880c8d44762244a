"""sim2d.camera: the rendered images are good enough for real AprilTag detectors."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from botlab.sim2d.camera import (
    APRILTAG_PIXEL_OFFSET,
    CameraModel,
    CameraRenderer,
    CrateView,
    tag_corners_world,
)
from botlab.sim2d.world import World, polygon_edges, thick_segment

pupil_apriltags = pytest.importorskip("pupil_apriltags")

MODEL = CameraModel()
ROBOT = (0.0, 0.0, 0.0)
CAM_X = MODEL.mount_x  # the camera is at (0.08, 0, 0.10) for the robot at the origin


def box_world(extra_walls=()) -> World:
    """A 3 m x 3 m box of walls around the origin, plus optional thick interior walls."""
    outline = np.array([[-1.5, -1.5], [1.5, -1.5], [1.5, 1.5], [-1.5, 1.5]])
    polys = [outline] + [thick_segment(a, b, 0.04) for a, b in extra_walls]
    edges = np.vstack([polygon_edges(p) for p in polys])
    return World(name="box", edges=edges, polygons=tuple(polys), bounds=(-1.5, -1.5, 1.5, 1.5))


def crate_facing_camera(tag_id: int, distance: float, bearing: float = 0.0, turn: float = 0.0,
                        z: float = 0.0) -> CrateView:
    """A crate whose tag face (+x) centre is `distance` from the camera at `bearing` (left +),
    turned so the tag faces the camera, then by `turn` more [m, rad]."""
    size = 0.15
    fx = CAM_X + distance * math.cos(bearing)
    fy = distance * math.sin(bearing)
    heading = bearing + math.pi + turn  # the +x face normal points back toward the camera
    return CrateView(tag_id=tag_id, x=fx - math.cos(heading) * size / 2,
                     y=fy - math.sin(heading) * size / 2, theta=heading, z=z, size=size)


@pytest.fixture(scope="module")
def pupil():
    det = pupil_apriltags.Detector(families="tag36h11", quad_decimate=1.0)
    yield det
    # pupil_apriltags' finalizer frees its tag families before the detector (a use-after-free
    # that can abort the interpreter when the object is collected): detach it, leak it.
    _KEEP.append(det)
    det.tag_detector_ptr = None


_KEEP: list = []


def gray(img: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


def pupil_detect(detector, img, **kw):
    return {d.tag_id: d for d in detector.detect(gray(img), **kw)}


def truth_pixels(renderer, crate, order="apriltag"):
    pix, depth = renderer.project_points(ROBOT, tag_corners_world(crate, 0.0, order=order))
    assert np.all(depth > 0)
    return pix


def test_pupil_corners_match_projection(pupil):
    renderer = CameraRenderer(box_world())
    crate = crate_facing_camera(5, 0.6)
    found = pupil_detect(pupil, renderer.render(ROBOT, [crate]))
    assert set(found) == {5}
    truth = truth_pixels(renderer, crate)
    raw = np.abs(found[5].corners - truth).max()
    corrected = np.abs(found[5].corners - APRILTAG_PIXEL_OFFSET - truth).max()
    print(f"pupil max corner error: raw {raw:.3f} px, with -0.5 px convention {corrected:.3f} px")
    assert raw < 1.0
    assert corrected < 0.35  # same corner order (bottom-left, bottom-right, top-right, top-left)


def test_opencv_aruco_corners_match_projection():
    renderer = CameraRenderer(box_world())
    crate = crate_facing_camera(5, 0.6)
    img = gray(renderer.render(ROBOT, [crate]))
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), params)
    corners, ids, _rejected = detector.detectMarkers(img)
    assert ids is not None and ids.reshape(-1).tolist() == [5]
    err = np.abs(corners[0].reshape(4, 2) - truth_pixels(renderer, crate, order="opencv")).max()
    print(f"OpenCV (CORNER_REFINE_SUBPIX) max corner error: {err:.3f} px")
    assert err < 1.5
    # nothing in view: OpenCV 5 returns an empty array, not None
    _c, ids, _r = detector.detectMarkers(gray(renderer.render((0.0, 0.0, math.pi), [crate])))
    assert ids is not None and ids.size == 0


def test_off_axis_rotated_tag_distance(pupil):
    renderer = CameraRenderer(box_world())
    crate = crate_facing_camera(11, 1.0, bearing=math.radians(30), turn=math.radians(25))
    fx, fy, cx, cy = MODEL.camera_params()
    found = pupil_detect(pupil, renderer.render(ROBOT, [crate]), estimate_tag_pose=True,
                         camera_params=(fx, fy, cx + APRILTAG_PIXEL_OFFSET,
                                        cy + APRILTAG_PIXEL_OFFSET),
                         tag_size=crate.tag_size)
    assert set(found) == {11}
    centre = tag_corners_world(crate).mean(axis=0)
    cam_centre, rot = MODEL.camera_pose(ROBOT)
    true_t = rot @ (centre - cam_centre)
    est = np.linalg.norm(found[11].pose_t)
    rel = abs(est - np.linalg.norm(true_t)) / np.linalg.norm(true_t)
    print(f"off-axis distance: estimated {est:.4f} m, true {np.linalg.norm(true_t):.4f} m "
          f"({100 * rel:.2f} %)")
    assert rel < 0.03
    err = np.abs(found[11].corners - APRILTAG_PIXEL_OFFSET - truth_pixels(renderer, crate)).max()
    assert err < 1.0


def test_hidden_crates_are_not_detected_and_stacked_renders_higher(pupil):
    open_world = CameraRenderer(box_world())
    behind = crate_facing_camera(2, 0.6, bearing=math.pi)
    assert pupil_detect(pupil, open_world.render(ROBOT, [behind])) == {}
    # a wall between camera and crate hides it; without the wall the crate is seen
    far = crate_facing_camera(4, 0.9)
    walled = CameraRenderer(box_world(extra_walls=[((0.5, -0.4), (0.5, 0.4))]))
    assert pupil_detect(pupil, walled.render(ROBOT, [far])) == {}
    assert set(pupil_detect(pupil, open_world.render(ROBOT, [far]))) == {4}
    # stacked (z = one crate) renders higher: smaller rows
    floor = crate_facing_camera(6, 0.8)
    stacked = crate_facing_camera(6, 0.8, z=0.15)
    rows_floor = pupil_detect(pupil, open_world.render(ROBOT, [floor]))[6].corners[:, 1]
    rows_stacked = pupil_detect(pupil, open_world.render(ROBOT, [stacked]))[6].corners[:, 1]
    assert np.all(rows_stacked < rows_floor - 20)
    # both crates of a stack are found, each where it should be
    both = pupil_detect(pupil, open_world.render(ROBOT, [floor, crate_facing_camera(9, 0.8, z=0.15)]))
    assert set(both) == {6, 9}
    assert both[9].center[1] < both[6].center[1]


def test_two_crates_and_determinism(pupil):
    world = box_world()
    crates = [crate_facing_camera(3, 0.9, bearing=0.2), crate_facing_camera(7, 1.1, bearing=-0.25,
                                                                          turn=0.3)]
    renderer = CameraRenderer(world)
    img = renderer.render(ROBOT, crates)
    assert set(pupil_detect(pupil, img)) == {3, 7}
    assert np.array_equal(img, renderer.render(ROBOT, crates))
    assert img.shape == (MODEL.height, MODEL.width, 3) and img.dtype == np.uint8
    noisy_a = CameraRenderer(world, seed=42)
    noisy_b = CameraRenderer(world, seed=42)
    frames_a = [noisy_a.render(ROBOT, crates) for _ in range(2)]
    frames_b = [noisy_b.render(ROBOT, crates) for _ in range(2)]
    assert all(np.array_equal(a, b) for a, b in zip(frames_a, frames_b))
    assert not np.array_equal(frames_a[0], img)  # noise is there...
    assert np.abs(frames_a[0].astype(int) - img).mean() < 4.0  # ...and mild
    assert not np.array_equal(CameraRenderer(world, seed=43).render(ROBOT, crates), frames_a[0])
    assert set(pupil_detect(pupil, frames_a[0])) == {3, 7}


def test_projection_and_near_clipping():
    renderer = CameraRenderer(box_world())
    pix, depth = renderer.project_points(ROBOT, np.array([[1.08, 0.0, 0.10], [1.08, 0.1, 0.0],
                                                          [-1.0, 0.0, 0.1]]))
    assert np.allclose(pix[0], (MODEL.cx, MODEL.cy)) and depth[0] == pytest.approx(1.0)
    assert pix[1, 0] < MODEL.cx and pix[1, 1] > MODEL.cy  # left (+y) is image left, floor is down
    assert np.all(np.isnan(pix[2])) and depth[2] < 0
    # standing right against a wall, facing along it: the wall fills one side, nothing breaks
    img = renderer.render((1.4, 0.0, math.pi / 2 - 0.05), [])
    assert img.shape == (MODEL.height, MODEL.width, 3)
    # a tag face just beyond the near plane fills the view with tag (black or white paper)
    img = renderer.render(ROBOT, [CrateView(1, x=CAM_X + 0.03 + 0.075, y=0.0, theta=math.pi)])
    centre = img[140:340, 220:420].astype(int)
    assert np.all(centre[..., 0] == centre[..., 2])  # grey: tag only, no cardboard or wall
    assert centre.min() < 40 and centre.max() > 230
    # a tag face beside the camera, partly behind the near plane (clipped texture path)
    img = renderer.render(ROBOT, [CrateView(1, x=CAM_X + 0.05, y=0.12, theta=-math.pi / 2)])
    assert img.dtype == np.uint8 and (gray(img)[:, :60] < 40).any()


def test_a_crate_on_the_tines_fills_the_image(pupil):
    # carried 0.165 m ahead of the robot's centre, lifted 5 cm: its pallet face stands 1 cm
    # before the lens, so the camera sees the tag's paper and nothing of the arena beyond
    renderer = CameraRenderer(box_world())
    ahead = crate_facing_camera(4, 0.9)
    assert set(pupil_detect(pupil, renderer.render(ROBOT, [ahead]))) == {4}
    carried = CrateView(2, x=0.165, y=0.0, theta=math.pi, z=0.05)
    img = renderer.render(ROBOT, [ahead, carried])
    assert pupil_detect(pupil, img) == {}
    assert gray(img).min() > 200                      # white paper edge to edge


def test_pitched_camera_corners(pupil):
    model = CameraModel(pitch=0.3, mount_z=0.25)
    renderer = CameraRenderer(box_world(), model)
    crate = crate_facing_camera(8, 0.6, bearing=0.2, turn=-0.3)
    found = pupil_detect(pupil, renderer.render(ROBOT, [crate]))
    assert set(found) == {8}
    err = np.abs(found[8].corners - APRILTAG_PIXEL_OFFSET - truth_pixels(renderer, crate)).max()
    assert err < 0.5


def test_wall_order_matches_ray_casting(monkeypatch):
    """White-box: every wall piece drawn in a unique colour; along the horizon row each column
    must show the nearest wall a ray cast finds (crossing thick walls included)."""
    rng = np.random.default_rng(1)
    for _trial in range(8):
        polys = [np.array([[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]])]
        for _ in range(10):
            a = rng.uniform(-2.8, 2.8, 2)
            ang = rng.uniform(0.0, math.pi)
            b = a + rng.uniform(0.2, 2.0) * np.array([math.cos(ang), math.sin(ang)])
            polys.append(thick_segment(a, b, rng.uniform(0.02, 0.2)))
        # The outer square is a room (free inside): its edges run clockwise, solid on their left.
        room = polygon_edges(polys[0])[:, [2, 3, 0, 1]]
        world = World(name="random", edges=np.vstack([room] + [polygon_edges(p) for p in polys[1:]]),
                      polygons=tuple(polys))
        while True:  # a pose in free space
            pose = (rng.uniform(-2.5, 2.5), rng.uniform(-2.5, 2.5), rng.uniform(-math.pi, math.pi))
            cam, rot = MODEL.camera_pose(pose)
            point = (float(cam[0]), float(cam[1]))
            if all(cv2.pointPolygonTest(p.astype(np.float32), point, False) < 0 for p in polys[1:]):
                break
        renderer = CameraRenderer(world)
        edges = renderer._edges

        def flat_wall(img, i, wall_cam, renderer=renderer):
            renderer._fill(img, wall_cam[i], (i % 250 + 1, i // 250 + 1, 7))

        monkeypatch.setattr(renderer, "_draw_wall", flat_wall)
        img = renderer.render(pose, [])
        cols = np.arange(MODEL.width, dtype=float)
        dirs = (np.column_stack([(cols - MODEL.cx) / MODEL.fx, np.zeros_like(cols),
                                 np.ones_like(cols)]) @ rot)[:, :2]
        best, best_t = np.full(len(cols), -1), np.full(len(cols), np.inf)
        for i, (x1, y1, x2, y2) in enumerate(edges):
            dx, dy, rx, ry = x2 - x1, y2 - y1, x1 - cam[0], y1 - cam[1]
            det = -dirs[:, 0] * dy + dirs[:, 1] * dx
            with np.errstate(all="ignore"):
                t = (-rx * dy + ry * dx) / det
                s = (dirs[:, 0] * ry - dirs[:, 1] * rx) / det
            ok = (s >= 0) & (s <= 1) & (t > 0) & (t < best_t)
            best[ok], best_t[ok] = i, t[ok]
        row = img[int(MODEL.cy)].astype(int)
        got = np.where(row[:, 2] == 7, row[:, 0] - 1 + 250 * (row[:, 1] - 1), -1)
        near_change = np.zeros(len(cols), dtype=bool)  # anti-aliased boundaries between walls
        for c in np.flatnonzero(np.diff(best) != 0):
            near_change[max(c - 1, 0):c + 3] = True
        wrong = (got != best) & (best >= 0) & ~near_change
        assert not wrong.any(), f"pose {pose}: {wrong.sum()} columns show the wrong wall"

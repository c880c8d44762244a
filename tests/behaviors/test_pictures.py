"""What the pictures of a run show is true (issue 18): topdown.png and run.avi draw the mission's
own estimate (its pose key, as the summary judges it), the last scan from that estimate (on the
walls when the estimate is accurate), the mission's waypoints in visiting order (a spot visited
again labelled once), and a legend of what they draw; trajectory.png is a matplotlib chart.

Pictures are read back as a user sees them: pixels of a layer's colour, projected back to the
world through the picture's scale (sim2d.render.TopDown)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from botlab import sim2d
from botlab.behaviors.mission import load_mission
from botlab.behaviors.pictures import mission_waypoints
from botlab.behaviors.runner import run_mission
from botlab.sim2d.render import CHECKPOINT, EST, SCAN, TopDown
from tests.walls import distance_to_edges, dot_centres, world_obstacles

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]
#: How far [m] a scan point drawn from an accurate estimate may lie from its wall (issue 18).
ON_THE_WALL_M = 0.03
#: The video's frames are MJPG: colours are matched within a band, not exactly.
VIDEO_PIXELS = 640


def to_world(view: TopDown, uv: np.ndarray) -> np.ndarray:
    """Picture pixels (u, v) back to world points [m] (TopDown.px inverted)."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    return np.column_stack([(uv[:, 0] - view.margin) / view.scale + view.xmin,
                            view.ymax - (uv[:, 1] - view.margin) / view.scale])


def colour_mask(img: np.ndarray, bgr, tolerance: int = 0) -> np.ndarray:
    """Pixels of colour `bgr` (within `tolerance` per channel), the footer (legend) excluded."""
    mask = np.all(np.abs(img.astype(int) - np.array(bgr)) <= tolerance, axis=2)
    return mask


def above_footer(mask: np.ndarray, view: TopDown) -> np.ndarray:
    out = mask.copy()
    out[view.height - view.footer:] = False
    return out


def video_frames(path, every: int = 1):
    """(index, BGR frame) of every `every`-th frame of a video, one at a time."""
    cap = cv2.VideoCapture(str(path))
    i = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        if i % every == 0:
            yield i, frame
        i += 1
    cap.release()


def last_frame(path) -> np.ndarray:
    frame = None
    for _, frame in video_frames(path):
        pass
    return frame


# --- the scan from an accurate estimate lands on the walls --------------------------------------
def test_topdown_draws_the_last_scan_from_the_estimate_on_the_walls(accurate_run):
    summary = json.loads((accurate_run / "summary.json").read_text())
    assert summary["pose_error_m"] < 0.01                          # an accurate estimate
    world = sim2d.load_world("maze_small")
    view = TopDown(world)
    img = cv2.imread(str(accurate_run / "topdown.png"))
    assert img.shape[:2] == (view.height, view.width)
    dots = dot_centres(above_footer(colour_mask(img, SCAN), view))
    assert len(dots) > 150
    d = distance_to_edges(to_world(view, dots), world_obstacles(world, summary.get("crates")))
    assert d.max() < ON_THE_WALL_M + 1.5 / view.scale, f"a scan point {d.max():.3f} m off the walls"


def test_every_video_frame_draws_the_scan_from_the_estimate_on_the_walls(accurate_run):
    world = sim2d.load_world("maze_small")
    view = TopDown(world, max_pixels=VIDEO_PIXELS)
    edges = world_obstacles(world)
    frames = 0
    for i, frame in video_frames(accurate_run / "run.avi"):
        assert frame.shape[:2] == (view.height + view.height % 2, view.width + view.width % 2)
        b, g, r = (frame[..., k].astype(int) for k in range(3))
        red = above_footer((r > 150) & (g < 120) & (b < 120) & (r - g > 80), view)
        dots = dot_centres(red)
        if i < 3:                                                  # the first revolution is not in yet
            continue
        assert len(dots) > 100, f"frame {i}: no scan drawn"
        d = distance_to_edges(to_world(view, dots), edges)
        assert d.max() < ON_THE_WALL_M + 1.5 / view.scale, f"frame {i}: a scan point {d.max():.3f} m off the walls"
        frames += 1
    assert frames > 90                                             # 10 s at 10 frames per second


# --- the mission's estimate, its waypoints, a legend of what is drawn ---------------------------
@pytest.fixture(scope="module")
def square_run(tmp_path_factory):
    """square.yaml twice round a 0.5 m square (the corners visited twice) with --video: the
    mission's estimate (/pose, gyrodometry) stays on the square, the firmware's /odometry (traced:
    the mission records it) turns away from it, the "rotating squares" the video used to show as
    the estimate."""
    out = tmp_path_factory.mktemp("square") / "run"
    mission = load_mission(ROOT / "missions" / "square.yaml", overrides={"loops": 2, "side": 0.5})
    summary = run_mission(mission, out, video=True, view=False)
    assert summary["status"] == "SUCCESS"
    lines = [json.loads(t) for t in (out / "trace.jsonl").read_text().splitlines()]
    firmware = np.array([line["bb"]["/odometry"][:2] for line in lines if "/odometry" in line.get("bb", {})])
    return out, summary, firmware


def estimate_pixels_lie_on_the_estimate(img, view, trajectory, firmware, tolerance: int) -> None:
    est = np.loadtxt(trajectory, delimiter=",", skiprows=1)[:, 1:3]
    path = np.hstack([est[:-1], est[1:]])
    # The run tells the two apart: the firmware's odometry goes where the estimate never is.
    away = firmware[distance_to_edges(firmware, path) > 0.04]
    assert len(away) > 100
    blue = above_footer(colour_mask(img, EST, tolerance), view)
    pts = to_world(view, np.column_stack(np.nonzero(blue)[::-1]))
    assert len(pts) > 200
    d = distance_to_edges(pts, path)
    assert d.max() < 0.01 + 2.5 / view.scale, f"an estimate pixel {d.max():.3f} m off the mission's estimate"
    # And where the firmware's odometry went alone is not drawn as the estimate.
    dots = np.hstack([pts, pts])                                  # the pixels as segments of no length
    assert distance_to_edges(away, dots).min() > 0.015


def test_topdown_and_video_draw_the_missions_estimate_not_the_firmware_odometry(square_run):
    out, _, firmware = square_run
    world = sim2d.load_world("empty")
    estimate_pixels_lie_on_the_estimate(cv2.imread(str(out / "topdown.png")), TopDown(world),
                                        out / "trajectory.csv", firmware, tolerance=0)
    last = last_frame(out / "run.avi")
    estimate_pixels_lie_on_the_estimate(last, TopDown(world, max_pixels=VIDEO_PIXELS), out / "trajectory.csv",
                                        firmware, tolerance=40)


def test_the_video_legend_lists_what_its_frames_draw(square_run):
    out, _, _ = square_run
    view = TopDown(sim2d.load_world("empty"), max_pixels=VIDEO_PIXELS)
    frame = last_frame(out / "run.avi")
    footer = frame[view.height - view.footer:].astype(int)
    body = frame[:view.height - view.footer].astype(int)

    def has(img, bgr, tol=40, least=8):
        return int(np.all(np.abs(img - np.array(bgr)) <= tol, axis=2).sum()) >= least

    for colour in (SCAN, EST, CHECKPOINT):                      # each drawn, and each in the legend
        assert has(body, colour) and has(footer, colour), colour


def test_topdown_numbers_the_missions_waypoints_in_visiting_order_not_the_worlds_checkpoints(square_run):
    out, summary, _ = square_run
    world = sim2d.load_world("empty")
    view = TopDown(world)
    waypoints = mission_waypoints(summary["events"])
    assert len(waypoints) == 8                                     # four corners, twice round
    labels = view.waypoint_labels(waypoints)
    assert sorted(label.text for label in labels) == ["1,5", "2,6", "3,7", "4,8"]
    boxes = [label.box for label in labels]
    assert not any(a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]
                   for i, a in enumerate(boxes) for b in boxes[i + 1:])
    img = cv2.imread(str(out / "topdown.png"))
    orange = colour_mask(img, CHECKPOINT)

    def circle_at(x, y) -> bool:
        u, v = view.px([[x, y]])[0]
        return bool(orange[v - 8:v + 9, u - 8:u + 9].any())

    for x, y in [(0.5, 0.0), (0.5, 0.5), (0.0, 0.5), (0.0, 0.0)]:     # the mission's corners
        assert circle_at(x, y)
    for cp in world.checkpoints[:3]:                              # the world's route, not driven
        assert not circle_at(cp.x, cp.y), (cp.x, cp.y)


def test_a_runs_trajectory_png_is_a_chart_of_the_estimate_and_its_error(accurate_run):
    summary = json.loads((accurate_run / "summary.json").read_text())
    assert summary["trajectory_picture"] == str(accurate_run / "trajectory.png")
    img = cv2.imread(summary["trajectory_picture"])
    assert img is not None and img.shape[0] > 600 and img.shape[1] > 600

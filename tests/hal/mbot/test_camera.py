"""The camera reader against real video bytes: short MJPG .avi files written with cv2.VideoWriter.

Frame i is black with its top-left quadrant at gray level 20 * (i + 1), so a frame's counter and
its orientation survive JPEG compression.
"""

from __future__ import annotations

import itertools
import logging

import cv2
import numpy as np
import pytest

from botlab.hal import HalError
from botlab.hal.messages import CameraFrame
from botlab.hal.mbot.camera import Camera, CameraError, EndOfVideo, libcamera_pipeline

W, H, N = 320, 240, 12
K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])
DIST = [0.1, -0.05, 0.0, 0.0, 0.01]


def write_video(path, frames: int, fps: float):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (W, H))
    assert writer.isOpened()
    for i in range(frames):
        image = np.zeros((H, W, 3), np.uint8)
        image[: H // 2, : W // 2] = 20 * (i + 1)
        writer.write(image)
    writer.release()
    return path


def counter(frame: CameraFrame, rotated: bool = False) -> int:
    quadrant = frame.image[H // 2:, W // 2:] if rotated else frame.image[: H // 2, : W // 2]
    return round(float(quadrant.mean()) / 20.0) - 1


@pytest.fixture
def video(tmp_path):
    return write_video(tmp_path / "count.avi", N, fps=50.0)


def fake_clock():
    ticks = itertools.count(1_000_000, 1000)      # utime [us], one ms per call
    return lambda: next(ticks)


def test_frames_come_in_order_stamped_by_the_injected_clock_with_the_callers_intrinsics(video):
    with Camera(video, clock=fake_clock(), width=W, height=H, fps=50, K=K, dist=DIST) as cam:
        assert cam.size == (W, H) and cam.fps == pytest.approx(50)
        frames = []
        with pytest.raises(EndOfVideo, match=f"after {N} frames"):
            while True:
                frames.append(cam.read(timeout=1.0))
    counters = [counter(f) for f in frames]
    assert counters[-1] == N - 1 and counters == sorted(set(counters))     # in order, none twice
    stamps = [f.utime for f in frames]
    assert stamps == sorted(set(stamps)) and all(s % 1000 == 0 and s >= 1_000_000 for s in stamps)
    assert all(isinstance(f, CameraFrame) and f.image.shape == (H, W, 3) for f in frames)
    assert frames[0].K is not None and np.array_equal(frames[0].K, K) and np.array_equal(cam.dist, DIST)


def test_the_reader_keeps_only_the_latest_frame(video):
    with Camera(video, clock=fake_clock(), width=W, height=H, fps=50, pace=False) as cam:
        for _ in range(200):                      # unpaced, the whole file goes by at once
            if cam.frames_grabbed == N:
                break
            cam._stop.wait(0.005)
        assert cam.frames_grabbed == N
        assert counter(cam.latest()) == N - 1
        assert counter(cam.read()) == N - 1       # the frames in between are gone
        with pytest.raises(EndOfVideo):
            cam.read(timeout=0.5)
    with pytest.raises(CameraError, match="is closed"):
        cam.read(timeout=0.01)


def test_rotation_180_turns_the_image_upside_down(video):
    with Camera(video, clock=fake_clock(), width=W, height=H, fps=50, rotate=180, pace=False) as cam:
        frame = cam.read()
    assert counter(frame, rotated=True) >= 0 and frame.image[: H // 2, : W // 2].mean() < 5


def test_what_the_device_gives_is_read_back_and_a_difference_warned(video, caplog):
    with caplog.at_level(logging.WARNING, logger="botlab.hal.mbot.camera"):
        with Camera(video, clock=fake_clock(), width=640, height=480, fps=10) as cam:
            assert cam.size == (W, H) and cam.fps == pytest.approx(50)
    assert "gives 320x240, configured 640x480" in caplog.text
    assert "gives 50 fps, configured 10" in caplog.text


def test_no_frame_within_the_timeout_is_a_clear_error(tmp_path):
    slow = write_video(tmp_path / "slow.avi", 3, fps=2.0)
    with Camera(slow, clock=fake_clock(), width=W, height=H, fps=2) as cam:
        cam.read()
        with pytest.raises(CameraError, match=r"no frame within 0.05 s"):
            cam.read(timeout=0.05)                # the next one is due 0.5 s after the first
    empty = write_video(tmp_path / "empty.avi", 0, fps=20.0)
    with pytest.raises(CameraError, match="opened but has no frames"):
        Camera(empty, clock=fake_clock(), first_frame_timeout=0.5).connect()


@pytest.mark.parametrize("source, message", [
    (99, "camera 99 cannot be opened"),
    ("/dev/video99", "cannot be opened"),
    ("/nonexistent/replay.avi", "no such video file"),
])
def test_a_missing_device_or_file_is_a_clear_hal_error(source, message):
    with pytest.raises(HalError, match=message):
        Camera(source, clock=fake_clock()).connect()


def test_a_pipeline_needs_gstreamer_and_bad_settings_are_refused():
    pipeline = libcamera_pipeline(640, 480, 10)
    assert pipeline.startswith("libcamerasrc ! video/x-raw,width=640,height=480,framerate=10/1 ")
    if not cv2.videoio_registry.hasBackend(cv2.CAP_GSTREAMER):
        with pytest.raises(CameraError, match="no GStreamer support"):
            Camera(pipeline, clock=fake_clock()).connect()
    with pytest.raises(CameraError, match="rotate must be 0 or 180"):
        Camera(0, clock=fake_clock(), rotate=90)
    with pytest.raises(CameraError, match="3x3 camera matrix"):
        Camera(0, clock=fake_clock(), K=np.eye(2))
    with pytest.raises(CameraError, match="distortion must have"):
        Camera(0, clock=fake_clock(), dist=[0.1, 0.2, 0.3])

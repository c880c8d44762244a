"""The robot's camera through OpenCV capture, as `hal.messages.CameraFrame`s.

A reader thread grabs frames as the device delivers them and keeps only the latest, so a slow
tick never works on a stale queued image. Each frame is stamped with the injected clock (a
callable returning utime [us]) the moment it was grabbed, rotated as configured (the MBot's camera
is mounted upside down: 180), and carries the intrinsics K (3x3 [px]) the caller passed. K and the
distortion coefficients must describe the delivered image (after rotation, at the resolution the
device actually gives); load them with `plugins.vision.load_intrinsics` in the behaviours layer.

Sources:

* an int: a device index (`/dev/videoN`, V4L2);
* "/dev/...": a device path;
* a string with "!": a GStreamer pipeline (the Pi camera through libcamera, see
  `libcamera_pipeline`); needs an OpenCV built with GStreamer;
* anything else: a video file, replayed at its own frame rate (tests, replay).

    cam = Camera(0, clock=robot.clock.utime, width=640, height=480, fps=10, rotate=180, K=K, dist=d)
    cam.connect()              # opens, configures, reads back, waits for the first frame
    frame = cam.latest()       # newest CameraFrame (or None), never blocks
    frame = cam.read(1.0)      # the next frame not yet returned, waiting up to 1 s
    cam.close()
"""

from __future__ import annotations

import logging
import os
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..messages import CameraFrame
from ..robot import HalError

log = logging.getLogger(__name__)

#: Distortion vector lengths OpenCV's camera models use (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1..s4 [tx ty]]]]).
DIST_LENGTHS = (4, 5, 8, 12, 14)


class CameraError(HalError):
    """The camera cannot be opened, or gives no frame in time."""


class EndOfVideo(CameraError):
    """A video file has no more frames."""


def libcamera_pipeline(width: int = 640, height: int = 480, fps: float = 10.0) -> str:
    """A GStreamer pipeline for a Raspberry Pi CSI camera through libcamera, ending in an appsink
    that drops old buffers (the reader thread wants the newest frame, not a queue)."""
    return (f"libcamerasrc ! video/x-raw,width={int(width)},height={int(height)},framerate={round(fps)}/1 "
            "! videoconvert ! video/x-raw,format=BGR ! appsink drop=true max-buffers=1 sync=false")


def _check_intrinsics(K, dist) -> tuple[np.ndarray | None, np.ndarray | None]:
    if K is not None:
        K = np.array(K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise CameraError(f"camera K must be a 3x3 camera matrix with fx, fy > 0 [px], got {K.tolist()}")
    if dist is not None:
        dist = np.array(dist, dtype=np.float64).ravel()
        if len(dist) not in DIST_LENGTHS or not np.all(np.isfinite(dist)):
            raise CameraError(f"camera distortion must have {', '.join(map(str, DIST_LENGTHS))} numbers, "
                              f"got {dist.tolist()}")
    return K, dist


class Camera:
    """A camera (or a video file) read by a background thread.

    `width`, `height` [px] and `fps` [1/s] are asked of the device and read back; a device that
    gives something else is used as it is, with a warning (see `size`, `fps`). `rotate` 0 or 180
    [deg]. `api` overrides OpenCV's backend choice (a `cv2.CAP_*`). `fourcc` e.g. "MJPG" asks a
    USB camera for compressed frames (needed for 1280x720 at 20 fps on many). `first_frame_timeout`
    [s] bounds `connect()`. `pace` replays a file at its frame rate (default: yes for files).
    """

    def __init__(self, source, *, clock: Callable[[], int], width: int = 640, height: int = 480, fps: float = 10.0,
                 rotate: int = 0, K=None, dist=None, api: int | None = None, fourcc: str | None = None,
                 first_frame_timeout: float = 3.0, pace: bool | None = None):
        if rotate not in (0, 180):
            raise CameraError(f"camera rotate must be 0 or 180 degrees, got {rotate!r}")
        if not (width > 0 and height > 0 and fps > 0):
            raise CameraError(f"camera needs width, height [px] and fps > 0, got {width}x{height} at {fps}")
        if fourcc is not None and len(fourcc) != 4:
            raise CameraError(f"camera fourcc must be 4 characters, got {fourcc!r}")
        self.source = source
        self.kind = self._kind(source)
        self.requested = (int(width), int(height), float(fps))
        self.rotate, self.api, self.fourcc = rotate, api, fourcc
        self.K, self.dist = _check_intrinsics(K, dist)
        self.first_frame_timeout = float(first_frame_timeout)
        self.pace = (self.kind == "file") if pace is None else bool(pace)
        self._clock = clock
        self._cap: Any = None                   # the cv2.VideoCapture, while open
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self._latest: CameraFrame | None = None
        self._count = 0          # frames grabbed so far
        self._returned = 0       # the count of the last frame read() returned
        self._ended = False      # a file ran out, or the device failed for good
        self._failure: str | None = None
        self.size: tuple[int, int] | None = None     # (width, height) [px] the device gives
        self.fps: float | None = None                # [1/s] the device reports

    @staticmethod
    def _kind(source) -> str:
        if isinstance(source, (int, np.integer)) and not isinstance(source, bool):
            return "device"
        if not isinstance(source, (str, os.PathLike)):
            raise CameraError(f"camera source must be a device index, a path or a GStreamer pipeline, got {source!r}")
        text = os.fspath(source)
        if "!" in text:
            return "gstreamer"
        return "device" if text.startswith("/dev/") else "file"

    @property
    def name(self) -> str:
        return f"camera {self.source!r}"

    @property
    def connected(self) -> bool:
        return self._cap is not None

    @property
    def frames_grabbed(self) -> int:
        return self._count

    # --- lifecycle --------------------------------------------------------------------------
    def connect(self) -> None:
        """Open and configure the source, start the reader, and wait for the first frame."""
        import cv2

        if self._cap is not None:
            return
        if self.kind == "file" and not Path(self.source).is_file():
            raise CameraError(f"{self.name}: no such video file")
        api = self.api
        if api is None:
            api = {"gstreamer": cv2.CAP_GSTREAMER, "device": cv2.CAP_V4L2}.get(self.kind, cv2.CAP_ANY)
        if api == cv2.CAP_GSTREAMER and not cv2.videoio_registry.hasBackend(cv2.CAP_GSTREAMER):
            raise CameraError(f"{self.name}: this OpenCV build has no GStreamer support "
                              "(see cv2.getBuildInformation()); use a device index or install an OpenCV built with it")
        target = int(self.source) if isinstance(self.source, (int, np.integer)) else os.fspath(self.source)
        cap = cv2.VideoCapture(target, api)
        if not cap.isOpened():
            cap.release()
            raise CameraError(f"{self.name} cannot be opened (is it connected, and not used by another process?)")
        self._configure(cap)
        self._cap = cap
        self._stop.clear()
        with self._cond:      # a camera may be connected again after close()
            self._latest, self._count, self._returned, self._ended, self._failure = None, 0, 0, False, None
        self._thread = threading.Thread(target=self._run, name=f"camera-{self.source}", daemon=True)
        self._thread.start()
        try:
            first = self.read(self.first_frame_timeout)
        except EndOfVideo:
            self.close()
            raise CameraError(f"{self.name} opened but has no frames") from None
        except CameraError as e:
            self.close()
            raise CameraError(f"{self.name} opened but gave no frame within {self.first_frame_timeout:g} s "
                              f"({e})") from None
        self._returned = 0    # the first frame is still news for the caller's first read()
        h, w = first.image.shape[:2]
        if self.size != (w, h):
            log.warning("%s delivers %dx%d frames, though it reported %dx%d", self.name, w, h, *self.size)  # type: ignore[misc]  # set by connect()
            self.size = (w, h)

    def _configure(self, cap) -> None:
        import cv2

        width, height, fps = self.requested
        if self.kind != "file":
            if self.fourcc:
                cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*self.fourcc))  # type: ignore[attr-defined]  # in cv2, not in its stubs
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
            cap.set(cv2.CAP_PROP_FPS, fps)
            cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)   # the driver's queue adds latency; we keep only the latest
        got_w, got_h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        got_fps = float(cap.get(cv2.CAP_PROP_FPS))
        self.size, self.fps = (got_w, got_h), (got_fps if got_fps > 0 else None)
        if (got_w, got_h) != (width, height):
            log.warning("%s gives %dx%d, configured %dx%d", self.name, got_w, got_h, width, height)
        if self.fps is not None and abs(self.fps - fps) > 0.5:
            log.warning("%s gives %.3g fps, configured %.3g", self.name, self.fps, fps)

    def close(self) -> None:
        """Stop the reader and release the device. Idempotent."""
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=2.0)
        cap, self._cap = self._cap, None
        if cap is not None:
            cap.release()
        with self._cond:
            self._ended = True
            self._cond.notify_all()

    def __enter__(self) -> "Camera":
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- frames -----------------------------------------------------------------------------
    def latest(self) -> CameraFrame | None:
        """The newest frame, or None before the first. Never blocks."""
        return self._latest

    def read(self, timeout: float = 1.0) -> CameraFrame:
        """The newest frame not returned by `read` before, waiting up to `timeout` [s] for one.
        CameraError when none comes, EndOfVideo when a file has run out."""
        with self._cond:
            self._cond.wait_for(lambda: self._count > self._returned or self._ended, timeout)
            if self._count > self._returned:
                self._returned = self._count
                return self._latest  # type: ignore[return-value]  # a frame came (the count grew)
            if self._failure:
                raise CameraError(f"{self.name}: {self._failure}")
            if self._ended and self.kind == "file" and self._cap is not None:
                raise EndOfVideo(f"{self.name}: end of the video after {self._count} frames")
            if self._ended:
                raise CameraError(f"{self.name} is closed")
            raise CameraError(f"{self.name}: no frame within {timeout:g} s")

    # --- the reader thread ------------------------------------------------------------------
    def _run(self) -> None:
        import cv2

        cap, period = self._cap, 1.0 / (self.fps or self.requested[2])
        rotation = cv2.ROTATE_180 if self.rotate == 180 else None
        failing_since, due = None, time.monotonic()
        while not self._stop.is_set():
            if self.pace:
                # A file has no shutter: release frames at its rate, as a camera would.
                if self._stop.wait(max(0.0, due - time.monotonic())):
                    break
                due += period
            ok = cap.grab()
            utime = int(self._clock())     # stamped at grab, before the decode in retrieve()
            if ok:
                ok, image = cap.retrieve()
            if not ok or image is None:
                if self.kind == "file":
                    break
                now = time.monotonic()
                failing_since = now if failing_since is None else failing_since
                if now - failing_since > self.first_frame_timeout:
                    self._end(f"the device has delivered no frame for {now - failing_since:.1f} s")
                    return
                self._stop.wait(0.01)
                continue
            failing_since = None
            if image.ndim == 2:
                image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
            if rotation is not None:
                image = cv2.rotate(image, rotation)
            frame = CameraFrame(utime=utime, image=image, K=self.K)
            with self._cond:
                self._latest = frame
                self._count += 1
                self._cond.notify_all()
        self._end(None)

    def _end(self, failure: str | None) -> None:
        with self._cond:
            self._ended, self._failure = True, failure
            self._cond.notify_all()

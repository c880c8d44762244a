"""Vision services: camera frames -> AprilTag detections -> crate estimates on the blackboard.

`track_crates` runs for ever beside the task: for each new camera frame it detects the tags,
estimates each tag's pose relative to the robot (camera intrinsics from the frame, the camera
mounting from its parameters), moves it to the crate's centre (the tag sits on the crate's +x
face, the pallet side), and fuses it into a `CrateTracker` with the pose estimate at that moment.
The estimates (id -> CrateEstimate: map pose, covariance, last seen) go on role `crates`
(/crates); a crate out of sight is kept, with its covariance growing.
"""

from __future__ import annotations

import math

import numpy as np
from py_trees.common import Status

from plugins.vision import CameraExtrinsics, TagDetector, TagPoseEstimator, TagSizes
from plugins.vision.tracking import CrateTracker

from .base import Leaf


class TrackCrates(Leaf):
    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        p = self.params
        self.detector = TagDetector(p["family"], backend=p["backend"])
        self.extrinsics = CameraExtrinsics(x=p["camera_x"], y=0.0, z=p["camera_z"], pitch=p["camera_pitch"])
        self.tracker = CrateTracker()
        self.estimator = None
        self._last = None

    def update(self) -> Status:
        frame, pose = self.read("camera"), self.read("pose")
        if frame is None or pose is None or frame is self._last:
            return Status.RUNNING
        self._last = frame
        if self.estimator is None:
            if frame.K is None:
                return self.fail("camera frames carry no intrinsics (K)")
            self.estimator = TagPoseEstimator(frame.K, None, TagSizes(default=self.params["tag_size"]),
                                              extrinsics=self.extrinsics)
        t = self.ctx.now()
        half = self.params["crate_size"] / 2.0
        seen = []
        for det in self.detector.detect(frame.image):
            tag = self.estimator.estimate(det)
            if tag is None or tag.t_robot is None:
                continue
            yaw = tag.yaw_robot                          # the pallet face's outward normal
            cx = float(tag.t_robot[0]) - half * math.cos(yaw)
            cy = float(tag.t_robot[1]) - half * math.sin(yaw)
            self.tracker.observe(int(det.tag_id), (cx, cy, yaw), pose, t)
            seen.append(int(det.tag_id))
        self.write("crates", dict(self.tracker.crates))
        self.feedback_message = f"{len(self.tracker.crates)} crates known, seen now: {sorted(seen)}"
        return Status.RUNNING

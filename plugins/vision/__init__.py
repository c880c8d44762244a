"""AprilTag vision: the tag record (`tags`), detection (`detect`, and its rescue pass `rescue`),
tag poses (`pose`), camera calibration (`camera_calibration`).

Pure: images and arrays in, typed results out. Pixels follow the OpenCV convention (the centre
of pixel (col, row) is at (col, row)); metres and radians elsewhere.
"""

from .camera_calibration import CameraCalibration, calibrate_camera, save_intrinsics
from .detect import FAMILIES, TagDetection, TagDetector
from .pose import (CameraExtrinsics, CameraIntrinsics, IntrinsicsError, TagPose, TagPoseEstimator,
                   TagSizeError, TagSizes, load_intrinsics)

__all__ = ["FAMILIES", "CameraCalibration", "CameraExtrinsics", "CameraIntrinsics", "IntrinsicsError",
           "TagDetection", "TagDetector", "TagPose", "TagPoseEstimator", "TagSizeError", "TagSizes",
           "calibrate_camera", "load_intrinsics", "save_intrinsics"]

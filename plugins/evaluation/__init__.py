"""Evaluation: trajectory error against a reference (report Table V)."""

from .maps import map_accuracy
from .trajectory import TrajectoryError, absolute_trajectory_error, associate, align_se2

__all__ = ["map_accuracy", "TrajectoryError", "absolute_trajectory_error", "associate", "align_se2"]

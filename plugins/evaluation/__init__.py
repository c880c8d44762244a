"""Evaluation: trajectory error against a reference (report Table V)."""

from .trajectory import TrajectoryError, absolute_trajectory_error, associate, align_se2

__all__ = ["TrajectoryError", "absolute_trajectory_error", "associate", "align_se2"]

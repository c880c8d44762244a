"""SLAM: particle-filter localization and occupancy-grid mapping together (report Fig. 1)."""

from .carried import forget_box, without_box
from .slam import MODES, OdometryHistory, Slam, SlamParams, compose, relative, scan_end

__all__ = ["MODES", "OdometryHistory", "Slam", "SlamParams", "compose", "relative", "scan_end", "forget_box", "without_box"]

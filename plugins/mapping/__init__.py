"""Mapping: the log-odds occupancy grid and the lidar mapper (course section II-B-1).

Pure algorithms (arrays and `hal.messages` in, results out), robot-agnostic:

* `OccupancyGrid` (grid.py): int8 log-odds cells (row = y), origin [m], resolution [m/cell];
  world <-> cell conversions, masks, a picture, the botlab `.map` file format (`load`, `save`),
  and a `version` counter for consumers that cache something derived from the map.
* `Mapper` (mapper.py): integrates `LidarScan`s with per-ray pose interpolation (moving laser
  scan), Bresenham free-space tracing and saturating hit / miss odds.
* `benchmark_mapper` (bench.py): scans per second on the course grid (`botlab bench slam`).
"""

from .bench import benchmark_mapper, box_room_scans
from .grid import MapFileError, OccupancyGrid
from .mapper import MapperParams, MapUpdate, Mapper, interpolate_poses

__all__ = ["MapFileError", "MapUpdate", "Mapper", "MapperParams", "OccupancyGrid", "benchmark_mapper",
           "box_room_scans", "interpolate_poses"]

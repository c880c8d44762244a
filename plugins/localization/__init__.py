"""Localization: Monte Carlo Localization (particle filter) on an occupancy grid.

Pure algorithms (arrays and `hal.messages` in, results out), robot-agnostic; the map comes as
plain arrays (int8 log-odds cells (H, W), origin (x, y) [m], resolution [m], optional version).

* `ActionModel`, `OdometryAction` (action_model.py): the report's odometry motion model
  (eq. 1-3, k1, k2, min_dist, min_theta).
* `SensorModel`, `LikelihoodField`, `Beams` (sensor_model.py): likelihood field on the
  map's distance transform, compiled (numba) particles x beams kernel.
* `ParticleFilter` (particle_filter.py): MCL with low-variance resampling on low ESS and
  augmented MCL (w_slow / w_fast) random injection; `low_variance_resample`,
  `effective_sample_size`, `normalize_log_weights`, `weighted_pose`.
* `benchmark_filter`, `format_benchmark` (benchmark.py): update times beside Table IV.
"""

from .action_model import ActionModel, ActionModelParams, OdometryAction, wrap_angles
from .benchmark import REPORT_TABLE_IV, benchmark_filter, cast_scan, format_benchmark, synthetic_arena
from .particle_filter import (
    ParticleFilter, effective_sample_size, low_variance_resample, normalize_log_weights, weighted_pose,
)
from .sensor_model import Beams, LikelihoodField, SensorModel, SensorModelParams

__all__ = [
    "ActionModel", "ActionModelParams", "Beams", "LikelihoodField", "OdometryAction", "ParticleFilter",
    "REPORT_TABLE_IV", "SensorModel", "SensorModelParams", "benchmark_filter", "cast_scan", "effective_sample_size",
    "format_benchmark", "low_variance_resample", "normalize_log_weights", "synthetic_arena", "weighted_pose",
    "wrap_angles",
]

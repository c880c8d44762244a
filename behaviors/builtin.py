"""botlab's own node types and plugins, registered through the `botlab.plugins` entry point
exactly as a user's package would register its own (see behaviors/registry.py).

The node types are declared on their classes in `behaviors/nodes/*.py` (`specs.node`) and
collected from that package: adding one means adding its class, nothing here. The plugins'
specs are below.
"""

from __future__ import annotations

from botlab.plugins.control import Gyrodometry, GyrodometryParams, WheelOdometry, WheelOdometryParams
from botlab.plugins.mapping import OccupancyGrid
from botlab.plugins.slam import MODES, Slam, SlamParams

from . import nodes
from .nodes.params import SLAM_PARAMS, mapper_params
from .specs import Param, PluginSpec


def make_slam(map: str | None = None, *, rng, **params):
    """The `mcl_slam` plugin: a plugins.slam.Slam with `params` (`SlamParams`' fields, by the
    names a mission gives them), on the map file when one is given."""
    grid = OccupancyGrid.load(map) if map else None
    return Slam.from_params(SlamParams(**params), rng=rng, grid=grid)


def register(registry) -> None:
    """Add botlab's node types (every `@node` class of behaviors/nodes) and plugins to `registry`."""
    registry.add_nodes_from(nodes, source="")

    # --- plugins --------------------------------------------------------------------------------
    wheel, gyro = WheelOdometryParams, GyrodometryParams
    registry.add_plugin(PluginSpec("wheel_odometry", "odometry", WheelOdometry, (
        Param("wheel_radius", "float", wheel.wheel_radius, "m", minimum=0.001),
        Param("base_radius", "float", wheel.base_radius, "m", "centre to wheel mid-plane", minimum=0.001),
        Param("ticks_per_rev", "float", wheel.ticks_per_rev, "ticks", "encoder ticks per wheel turn", minimum=1.0)),
        doc="Dead reckoning from the wheel encoders alone."))
    registry.add_plugin(PluginSpec("gyrodometry", "odometry", Gyrodometry, (
        Param("wheel_radius", "float", gyro.wheel_radius, "m", minimum=0.001),
        Param("base_radius", "float", gyro.base_radius, "m", minimum=0.001),
        Param("ticks_per_rev", "float", gyro.ticks_per_rev, "ticks", minimum=1.0),
        Param("still_time", "float", gyro.still_time, "s", "wheels still this long before the gyro bias is learnt",
              minimum=0.0),
        Param("bias_window", "float", gyro.bias_window, "s", "averaging window of the bias estimate", minimum=0.01),
        Param("threshold", "float", gyro.threshold, "rad/s", "Borenstein-Feng rule: use the gyro only when it "
                                                             "disagrees with the encoders by more than this (null: "
                                                             "always)")),
        doc="Encoder translation with the gyro's heading (bias learnt at rest)."))
    registry.add_plugin(PluginSpec("mcl_slam", "slam", make_slam, (
        Param("mode", "str", SlamParams.mode, "", "what to estimate", choices=MODES),
        Param("map", "path", None, "", "a .map file (required for localization; a start map otherwise)"),
        *SLAM_PARAMS,
        *mapper_params("mapper: "),
        Param("global_start", "bool", SlamParams.global_start, "", "unknown start (localization)"),
        Param("sigma_hit", "float", SlamParams.sigma_hit, "m", "sensor model: std of a ray end's distance to the "
              f"nearest obstacle (the course's {SlamParams.sigma_hit:g})", minimum=0.005, maximum=1.0)),
        doc="Particle-filter SLAM on an int8 log-odds grid (report II-B)."))

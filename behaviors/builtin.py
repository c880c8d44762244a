"""botlab's own node types and plugins, registered through the `botlab.plugins` entry point
exactly as a user's package would register its own (see behaviors/registry.py).

The node types are declared on their classes in `behaviors/nodes/*.py` (`specs.node`) and
collected from that package: adding one means adding its class, nothing here. The plugins'
specs are below.
"""

from __future__ import annotations

from botlab.plugins.control import Gyrodometry, GyrodometryParams, WheelOdometry, WheelOdometryParams
from botlab.plugins.exploration import GridFrontiers
from botlab.plugins.mapping import OccupancyGrid
from botlab.plugins.planning import COST_FORMS, AstarPlanner, PlannerParams
from botlab.plugins.protocols import FRONTIER_FINDER, PLANNER, TAG_DETECTOR
from botlab.plugins.slam import MODES, Slam, SlamParams
from botlab.plugins.vision import FAMILIES, TagDetector
from botlab.plugins.vision.tags import BACKENDS, DEFAULT_BACKEND

from . import nodes
from .nodes.params import SLAM_PARAMS, mapper_params
from .specs import Param, PluginSpec


def make_slam(map: str | None = None, *, rng, **params):
    """The `mcl_slam` plugin: a plugins.slam.Slam with `params` (`SlamParams`' fields, by the
    names a mission gives them), on the map file when one is given."""
    grid = OccupancyGrid.load(map) if map else None
    return Slam.from_params(SlamParams(**params), rng=rng, grid=grid)


def make_planner(**params) -> AstarPlanner:
    """The `astar` plugin: a plugins.planning.AstarPlanner with `params` (`PlannerParams`' fields)."""
    return AstarPlanner(PlannerParams(**params))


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

    # The roles of plugins.protocols: what plan_path / follow_plan, find_frontier and track_crates
    # use when the mission declares no plugin of the kind (behaviors/nodes/params.py).
    planner = PlannerParams
    registry.add_plugin(PluginSpec("astar", PLANNER, make_planner, (
        Param("cost_form", "str", planner.cost_form, "", "clearance cost: the course's, the report's 1/d, or "
              "none (shortest path)", choices=COST_FORMS),
        Param("cost_exponent", "float", planner.cost_exponent, "", "exponent of the course's cost", minimum=0.01),
        Param("cost_weight", "float", planner.cost_weight, "", "weight of the clearance cost", minimum=0.0),
        Param("max_distance_with_cost", "float", planner.max_distance_with_cost, "m", "obstacles farther than "
              "this cost nothing (null: 10 x the node's robot_radius)", minimum=0.0),
        Param("occupied_threshold", "int", planner.occupied_threshold, "", "log-odds above this is an obstacle"),
        Param("simplify", "bool", planner.simplify, "", "drop collinear cells of the path"),
        Param("shortcut", "bool", planner.shortcut, "", "line-of-sight shortcuts (implies simplify)")),
        doc="A* on the occupancy grid with the course's clearance and cost (report II-C-1); each node's "
            "robot_radius and unknown rule."))
    registry.add_plugin(PluginSpec("frontiers", FRONTIER_FINDER, GridFrontiers, (
        Param("free_threshold", "int", GridFrontiers.free_threshold, "", "a cell is free when its log-odds is "
                                                                          "below this"),
        Param("occupied_threshold", "int", GridFrontiers.occupied_threshold, "", "a cell is occupied when its "
                                                                                  "log-odds is above this")),
        doc="Unknown cells next to free ones, 8-connected, short ones dropped (report II-C-2)."))
    registry.add_plugin(PluginSpec("apriltag", TAG_DETECTOR, TagDetector, (
        Param("family", "str", "tag36h11", "", "AprilTag family", choices=tuple(FAMILIES)),
        Param("backend", "str", DEFAULT_BACKEND, "", "pupil_apriltags or OpenCV's aruco", choices=BACKENDS)),
        doc="AprilTags in camera images, with a rescue pass for small and blurred tags."))

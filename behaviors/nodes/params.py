"""Parameter groups and blackboard roles that several node types share, declared once here and
imported by the node modules (each node's own parameters are declared on its class).

What is shared: the driving limits (`MOTION_LIMITS`), the `controller:` choice and the pursuit
controller's parameters, the scan guard's switch and margin, the SLAM services' roles and
parameters, the pose role most leaves read, the plugin choices of the roles of
`plugins.protocols` (the planner, the frontier finder, the tag detector).
"""

from __future__ import annotations

import math

from botlab.plugins.control import MotionLimits, MotionParams, PursuitParams, ScanGuardParams
from botlab.plugins.mapping import MapperParams
from botlab.plugins.protocols import FRONTIER_FINDER, PLANNER, TAG_DETECTOR
from botlab.plugins.slam import SlamParams

from ..specs import ROBOT_CLEARANCE, Param, PluginChoice, plugin_param

#: The side of the course's crates [m]: the default of every node that needs it, and of the carried
#: crate SLAM leaves out of the scans when its record gives no size.
CRATE_SIZE = 0.15

#: The plugin choices (`node(..., plugins=...)`) and their parameters: the planner of plan_path and
#: follow_plan, the frontier finder of find_frontier, the tag detector of track_crates (whose
#: `family` and `backend` configure the built-in detector).
PLANNER_CHOICE = {"planner": PluginChoice(PLANNER, "astar")}
PLANNER_PARAM = plugin_param("planner", PLANNER, "the path planner")
FRONTIER_CHOICE = {"frontier_finder": PluginChoice(FRONTIER_FINDER, "frontiers")}
FRONTIER_PARAM = plugin_param("frontier_finder", FRONTIER_FINDER, "the frontier finder")
DETECTOR_CHOICE = {"detector": PluginChoice(TAG_DETECTOR, "apriltag", configure=("family", "backend"))}
DETECTOR_PARAM = plugin_param("detector", TAG_DETECTOR, "the tag detector")

#: The pose estimate, read by most leaves.
POSE_IN = {"pose": "/pose"}

#: The mapper's max_range must exceed the lidar's minimum range (plugins.slam.MIN_RANGE, 0.15 m on
#: the RPLidar A1), or no return would ever score: the mapper refuses it at start (a traceback
#: in a run that `validate` had passed).
MAP_RANGE_MIN = 0.2


def scan_guard_params(default: bool) -> tuple:
    """The scan guard's switch and margin (plugins.control.scan_guard): the forward speed cut so
    the body stops short of a lidar return in the direction of travel, whatever the estimate."""
    return (Param("scan_guard", "bool", default, "", "limit the speed so the body stops short of lidar returns "
                  "in the direction of travel (off for nodes that dock into what is in front)"),
            Param("guard_margin", "float", ScanGuardParams.margin, "m", "what the scan guard keeps between body and "
                  "returns",
                  minimum=0.0, maximum=0.2))


#: The driving nodes' limits and approach (defaults: plugins.control's MotionLimits and
#: MotionParams, but the waypoint tolerance, the nodes' own).
MOTION_LIMITS = (
    Param("max_speed", "float", MotionLimits.max_vx, "m/s", "forward speed limit", minimum=0.01, maximum=0.8),
    Param("max_turn_rate", "float", MotionLimits.max_wz, "rad/s", "turn rate limit", minimum=0.05, maximum=math.pi),
    Param("max_accel", "float", MotionLimits.max_ax, "m/s^2", "forward acceleration limit", minimum=0.01,
          maximum=5.0),
    Param("max_turn_accel", "float", MotionLimits.max_aw, "rad/s^2", "angular acceleration limit", minimum=0.05,
          maximum=30.0),
    Param("tolerance", "float", 0.02, "m", "a waypoint counts as reached within this distance", minimum=0.001,
          maximum=1.0),
    Param("approach_gain", "float", MotionParams.fwd_kp, "1/s", "forward speed per metre still to go (course "
          "fwd_pid kp)", minimum=0.1, maximum=20.0),
    Param("min_speed", "float", MotionParams.min_vx, "m/s", "forward speed floor while driving (0: pure P law)",
          minimum=0.0, maximum=0.3),
)

CONTROLLERS = ("turn_drive", "smooth", "pursuit")


def controller_param(default: str = "turn_drive") -> Param:
    return Param("controller", "str", default, "", "turn_drive: turn, drive straight, final turn, stopping at "
                 "each waypoint; smooth: the polar go-to-pose law to each in turn; pursuit: through the waypoints "
                 "without stopping (rounded corners, a planned speed profile, turns on the spot only where the path "
                 "reverses)", choices=CONTROLLERS)


#: The `pursuit` controller's own parameters (the limits above apply to it too).
PURSUIT_PARAMS = (
    Param("lateral_accel", "float", PursuitParams.lateral_accel, "m/s^2", "pursuit: speed^2 x curvature limit on "
          "its curves", minimum=0.05, maximum=10.0),
)
PURSUIT_CLEARANCE = Param("clearance", "float", ROBOT_CLEARANCE, "m", "pursuit: least distance its rounded corners "
                          "keep from the obstacles of the map on role map (where the waypoints' own straight legs "
                          "keep less, theirs)", minimum=0.0)


SLAM_OUT = {"pose": "/pose", "map": "/map", "particles": "/particles"}
SLAM_IN = {"scan": "/scan", "odometry": "/odometry"}
SLAM_PARAMS = (
    Param("particles", "int", SlamParams.particles, "", "particle count", minimum=1, maximum=1_000_000),
    Param("k1", "float", SlamParams.k1, "rad^2/rad", "action model rotational noise (report)", minimum=0.0),
    Param("k2", "float", SlamParams.k2, "m^2/m", "action model translational noise (report)", minimum=0.0),
    Param("beam_stride", "int", SlamParams.beam_stride, "", "use every n-th lidar ray in the sensor model "
          "(course: 7)", minimum=1),
)


def mapper_params(prefix: str = "") -> tuple:
    """The mapper's parameters (plugins.mapping.MapperParams' defaults), each doc after `prefix`."""
    return (Param("hit_odds", "int", MapperParams.hit_odds, "", f"{prefix}log-odds added at a ray's end", minimum=1,
                  maximum=127),
            Param("miss_odds", "int", MapperParams.miss_odds, "", f"{prefix}log-odds taken along a ray", minimum=1,
                  maximum=127),
            Param("max_range", "float", MapperParams.max_range, "m", f"{prefix}longest ray that scores its end",
                  minimum=MAP_RANGE_MIN))

"""botlab's own node types and plugins, registered through the `botlab.plugins` entry point
exactly as a user's package would register its own (see behaviors/registry.py)."""

from __future__ import annotations

import math

from botlab.hal.messages import RobotInfo
from botlab.plugins.control import Gyrodometry, WheelOdometry

from .nodes import basic, control_flow, explore, forklift, motion, slam, vision
from .registry import REQUIRED, ROBOT_CLEARANCE, NodeSpec, Param, PluginSpec, Registry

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
            Param("guard_margin", "float", 0.02, "m", "what the scan guard keeps between body and returns",
                  minimum=0.0, maximum=0.2))


MOTION_LIMITS = (
    Param("max_speed", "float", 0.3, "m/s", "forward speed limit", minimum=0.01, maximum=0.8),
    Param("max_turn_rate", "float", 2.0 * math.pi / 3.0, "rad/s", "turn rate limit", minimum=0.05, maximum=math.pi),
    Param("max_accel", "float", 0.5, "m/s^2", "forward acceleration limit", minimum=0.01, maximum=5.0),
    Param("max_turn_accel", "float", 3.0, "rad/s^2", "angular acceleration limit", minimum=0.05, maximum=30.0),
    Param("tolerance", "float", 0.02, "m", "a waypoint counts as reached within this distance", minimum=0.001,
          maximum=1.0),
    Param("approach_gain", "float", 1.0, "1/s", "forward speed per metre still to go (course fwd_pid kp)",
          minimum=0.1, maximum=20.0),
    Param("min_speed", "float", 0.0, "m/s", "forward speed floor while driving (0: pure P law)", minimum=0.0,
          maximum=0.3),
)

CONTROLLERS = ("turn_drive", "smooth", "pursuit")


def controller_param(default: str = "turn_drive") -> Param:
    return Param("controller", "str", default, "", "turn_drive: turn, drive straight, final turn, stopping at "
                 "each waypoint; smooth: the polar go-to-pose law to each in turn; pursuit: through the waypoints "
                 "without stopping (rounded corners, a planned speed profile, turns on the spot only where the path "
                 "reverses)", choices=CONTROLLERS)


#: The `pursuit` controller's own parameters (the limits above apply to it too).
PURSUIT_PARAMS = (
    Param("lateral_accel", "float", 1.5, "m/s^2", "pursuit: speed^2 x curvature limit on its curves", minimum=0.05,
          maximum=10.0),
)
PURSUIT_CLEARANCE = Param("clearance", "float", ROBOT_CLEARANCE, "m", "pursuit: least distance its rounded corners "
                          "keep from the obstacles of the map on role map (where the waypoints' own straight legs "
                          "keep less, theirs)", minimum=0.0)

MEMORY = Param("memory", "bool", REQUIRED, "",
               "true: resume at the running child; false: start from the first child every tick")


SLAM_OUT = {"pose": "/pose", "map": "/map", "particles": "/particles"}
SLAM_IN = {"scan": "/scan", "odometry": "/odometry"}
SLAM_PARAMS = (
    Param("particles", "int", 1000, "", "particle count", minimum=1, maximum=1_000_000),
    Param("k1", "float", 0.005, "rad^2/rad", "action model rotational noise (report)", minimum=0.0),
    Param("k2", "float", 0.025, "m^2/m", "action model translational noise (report)", minimum=0.0),
    Param("beam_stride", "int", 1, "", "use every n-th lidar ray in the sensor model (course: 7)", minimum=1),
)


#: How plan_path / follow_plan treat map cells the lidar has not seen.
UNKNOWN_PARAM = Param("unknown", "str", "obstacle", "", "unknown map cells: an obstacle, or free (plan through "
                                                        "them; the path is re-planned as they are mapped)",
                      choices=("obstacle", "free"))


def make_slam(mode: str = "full", map: str | None = None, particles: int = 1000, k1: float = 0.005,
              k2: float = 0.025, beam_stride: int = 1, hit_odds: int = 3, miss_odds: int = 2,
              max_range: float = 5.0, global_start: bool = False, sigma_hit: float = 0.075, *, rng):
    """The `mcl_slam` plugin: a plugins.slam.Slam, on the map file when one is given."""
    from botlab.plugins.mapping import OccupancyGrid
    from botlab.plugins.slam import Slam
    grid = OccupancyGrid.load(map) if map else None
    return Slam(mode, grid=grid, particles=particles, rng=rng, k1=k1, k2=k2, beam_stride=beam_stride,
                sigma_hit=sigma_hit, hit_odds=hit_odds, miss_odds=miss_odds, map_range=max_range,
                global_start=global_start)


def register(registry: Registry) -> None:
    add = registry.add_node

    # --- composites -----------------------------------------------------------------------
    add(NodeSpec("sequence", "composite", control_flow.sequence, (MEMORY,),
                 doc="Tick children in order; fail at the first failure, succeed when all succeed."))
    add(NodeSpec("selector", "composite", control_flow.selector, (MEMORY,),
                 doc="Tick children in order; succeed at the first success, fail when all fail."))
    add(NodeSpec("parallel", "composite", control_flow.parallel, (
        Param("policy", "str", REQUIRED, "", "when the parallel succeeds", choices=control_flow.PARALLEL_POLICIES),
        Param("synchronise", "bool", False, "", "do not re-tick children that already succeeded"),
        Param("selected", "list", [], "", "names of the children that must succeed (success_on_selected)"),
    ), doc="Tick every child each tick; any failure fails it; success by its policy."))

    # --- decorators ------------------------------------------------------------------------
    add(NodeSpec("retry", "decorator", control_flow.retry, (
        Param("attempts", "int", REQUIRED, "", "failures allowed before failing", minimum=1),),
        doc="Re-run the child after a failure, up to `attempts` failures."))
    add(NodeSpec("repeat", "decorator", control_flow.repeat, (
        Param("times", "int", REQUIRED, "", "successes needed; -1 repeats for ever", minimum=-1),),
        doc="Re-run the child after each success until it has succeeded `times` times."))
    add(NodeSpec("timeout", "decorator", control_flow.timeout, (
        Param("duration", "float", REQUIRED, "s", "robot time the child may run", minimum=0.0),),
        doc="FAILURE when the child runs longer than `duration` seconds of robot time (sim time in sim)."))
    add(NodeSpec("rate_limit", "decorator", control_flow.rate_limit, (
        Param("period", "float", REQUIRED, "s", "least robot time between two ticks of the child", minimum=0.0),),
        doc="Tick a running child at most once per `period` seconds of robot time."))
    add(NodeSpec("inverter", "decorator", control_flow.inverter, doc="Swap SUCCESS and FAILURE."))
    add(NodeSpec("force_success", "decorator", control_flow.force_success, doc="SUCCESS whatever the child ends with."))
    add(NodeSpec("force_failure", "decorator", control_flow.force_failure, doc="FAILURE whatever the child ends with."))
    add(NodeSpec("one_shot", "decorator", control_flow.one_shot, (
        Param("on", "str", "success", "", "latch after the child's first success, or first completion",
              choices=("success", "completion")),),
        doc="Run the child to completion once, then return that result for ever."))
    add(NodeSpec("wait_for", "decorator", control_flow.wait_for, (
        Param("status", "str", "success", "", "the child result to wait for", choices=("success", "failure")),),
        doc="RUNNING until the child returns `status` (a condition that blocks)."))
    add(NodeSpec("guard", "composite", control_flow.guard, child_count=(2, 2),
                 doc="Eternal guard: children [condition, task]; the condition is checked every tick and the "
                     "task is stopped (FAILURE) as soon as it fails."))

    # --- leaves ------------------------------------------------------------------------------
    add(NodeSpec("wait", "leaf", basic.Wait, (Param("duration", "float", REQUIRED, "s", "robot time to wait",
                                                     minimum=0.0),),
                 doc="RUNNING for `duration` seconds of robot time, then SUCCESS."))
    add(NodeSpec("stop", "leaf", basic.Stop, (Param("wait_still", "bool", True, "", "wait until the robot is still"),),
                 doc="Command zero velocity (and wait until the wheels are still)."))
    add(NodeSpec("log", "leaf", basic.Log, (Param("message", "str", REQUIRED, "", "text for the run's log"),),
                 doc="Record a message in the run's log."))
    add(NodeSpec("set_blackboard", "leaf", basic.SetBlackboard, (
        Param("key", "key", REQUIRED, "", "blackboard key"), Param("value", "any", REQUIRED, "", "value to write")),
        doc="Write a value to the blackboard."))
    add(NodeSpec("check_blackboard", "leaf", basic.CheckBlackboard, (
        Param("key", "key", REQUIRED, "", "blackboard key"),
        Param("op", "str", "==", "", "comparison", choices=tuple(basic.CheckBlackboard.OPS)),
        Param("value", "any", None, "", "value to compare with")),
        doc="Condition on a blackboard value: SUCCESS when `key op value` holds."))
    add(NodeSpec("result", "leaf", basic.Result, (
        Param("status", "str", REQUIRED, "", "the status to return", choices=("success", "failure", "running")),),
        doc="Always return `status` (tests, placeholders)."))
    add(NodeSpec("at_pose", "leaf", basic.AtPose, (
        Param("goal", "pose", REQUIRED, "m, rad", "the pose to be at"),
        Param("tolerance", "float", 0.05, "m", "distance tolerance", minimum=0.0),
        Param("angle_tolerance", "float", 0.1, "rad", "heading tolerance (when the goal has a heading)", minimum=0.0)),
        reads=POSE_IN, doc="Condition: SUCCESS when the pose estimate is within tolerance of `goal`."))
    add(NodeSpec("odometry", "leaf", motion.Odometry, (),
                 reads={"encoders": "/encoders", "imu": "/imu", "odometry": "/odometry"}, writes={"pose": "/pose"},
                 plugin_kind="odometry",
                 doc="Service: integrate the encoders (and gyro) with an odometry plugin, publish the pose. "
                     "RUNNING for ever; run it in a parallel beside the task."))
    add(NodeSpec("drive_to", "leaf", motion.DriveTo, (
        Param("goal", "pose", REQUIRED, "m, rad", "[x, y] or [x, y, theta], or a place name"),
        controller_param(), *MOTION_LIMITS, *PURSUIT_PARAMS, PURSUIT_CLEARANCE, *scan_guard_params(False)),
        reads=POSE_IN, optional_reads={"map": "/map"}, doc="Drive to a pose on the pose estimate."))
    add(NodeSpec("follow_path", "leaf", motion.FollowPath, (
        Param("waypoints", "poses", REQUIRED, "m, rad", "points in order: [x, y], [x, y, theta] or place names"),
        controller_param(), *MOTION_LIMITS, *PURSUIT_PARAMS, PURSUIT_CLEARANCE, *scan_guard_params(False)),
        reads=POSE_IN, optional_reads={"map": "/map"},
        doc="Drive through waypoints in order (controller turn_drive: turn, drive, final turn at each; pursuit: "
            "through them without stopping)."))
    add(NodeSpec("turn", "leaf", motion.Turn, (
        Param("angle", "float", REQUIRED, "rad", "turn by this much, counter-clockwise positive",
              minimum=-4 * math.pi, maximum=4 * math.pi),
        *MOTION_LIMITS), reads=POSE_IN, doc="Turn on the spot by an angle."))
    add(NodeSpec("drive_square", "leaf", motion.DriveSquare, (
        Param("side", "float", 1.0, "m", "side of the square", minimum=0.05, maximum=20.0),
        Param("loops", "int", 1, "", "times round", minimum=1, maximum=1000),
        Param("direction", "str", "ccw", "", "turn left (ccw) or right (cw) at the corners", choices=("ccw", "cw")),
        controller_param(), *MOTION_LIMITS, *PURSUIT_PARAMS, PURSUIT_CLEARANCE), reads=POSE_IN,
        optional_reads={"map": "/map"}, doc="Drive a square from the current pose (report Fig. 4-5)."))

    add(NodeSpec("slam", "leaf", slam.SlamNode, (), reads={**SLAM_IN, "given_pose": "/true_pose"}, writes=SLAM_OUT,
                 plugin_kind="slam",
                 doc="Service: SLAM with a mission plugin (full, localization or mapping mode); publishes the "
                     "pose, the map and the particles. RUNNING for ever."))
    add(NodeSpec("freeze_map", "leaf", slam.FreezeMap, (), plugin_kind="slam",
                 doc="Stop a SLAM plugin's mapping: from now on its slam service localizes on the map built so "
                     "far. SUCCESS at once."))
    add(NodeSpec("localize", "leaf", slam.Localize, (
        Param("map", "path", REQUIRED, "", "the .map file to localize in"), *SLAM_PARAMS,
        Param("global_start", "bool", False, "", "unknown start: particles over all free space")),
        reads=SLAM_IN, writes=SLAM_OUT,
        doc="Service: Monte Carlo localization on a fixed map; publishes the pose. RUNNING for ever."))
    add(NodeSpec("map", "leaf", slam.Map, (
        Param("hit_odds", "int", 3, "", "log-odds added at a ray's end", minimum=1, maximum=127),
        Param("miss_odds", "int", 2, "", "log-odds taken along a ray", minimum=1, maximum=127),
        Param("max_range", "float", 5.0, "m", "longest ray that scores its end", minimum=MAP_RANGE_MIN)),
        reads={**SLAM_IN, "given_pose": "/true_pose"}, writes={"map": "/map"},
        doc="Service: occupancy-grid mapping from given poses (the sim's truth by default)."))

    add(NodeSpec("find_frontier", "leaf", explore.FindFrontier, (
        Param("min_length", "float", 0.35, "m", "shortest frontier worth visiting (course 0.35)", minimum=0.0),
        Param("clearance", "float", ROBOT_CLEARANCE, "m", "least obstacle distance of a frontier's goal point "
              "(keep it the planner's robot_radius)", minimum=0.0),
        Param("max_goal_distance", "float", 1.5, "m", "farthest a goal may be from its frontier", minimum=0.0),
        Param("size_weight", "float", 0.25, "m/m", "metres of travel one metre of frontier is worth", minimum=0.0),
        Param("blacklist_radius", "float", 0.25, "m", "a goal this close to a place already tried is skipped",
              minimum=0.0),
        Param("views", "int", 2, "", "a frontier is given up once at least half of its cells were in view from "
              "this many places the robot stood at", minimum=1),
        Param("pocket_area", "float", 0.25, "m^2", "no second view of a frontier in front of an enclosed unknown "
              "pocket smaller than this", minimum=0.0)),
        reads={"map": "/map", "pose": "/pose"}, writes={"goal": "/frontier_goal"},
        doc="Pick the best reachable frontier (distance and size) and write its goal point; FAILURE when "
            "no reachable frontier is left."))
    add(NodeSpec("blacklist_frontier", "leaf", explore.BlacklistFrontier, (
        Param("reached_radius", "float", 0.12, "m", "the goal counts as reached this close", minimum=0.0),
        Param("attempts", "int", 3, "", "tries at a goal not reached before it is given up", minimum=1)),
        reads={"goal": "/frontier_goal", "pose": "/pose"},
        doc="Mark the current frontier goal as tried (reached, or given up after some tries); SUCCESS."))
    add(NodeSpec("plan_path", "leaf", explore.PlanPath, (
        Param("goal", "pose", None, "m", "a place or [x, y]; without it the pose on role goal"),
        Param("robot_radius", "float", ROBOT_CLEARANCE, "m", "clearance the path keeps from obstacles",
              minimum=0.0),
        UNKNOWN_PARAM),
        reads={"map": "/map", "pose": "/pose"}, optional_reads={"goal": "/frontier_goal"}, writes={"path": "/path"},
        doc="A* on the current map from the pose to a goal; writes the path, or FAILURE with the reason."))
    add(NodeSpec("follow_plan", "leaf", explore.FollowPlan, (
        Param("replan_period", "float", 2.0, "s", "re-plan to the path's end this often (the map grows)",
              minimum=0.1),
        Param("robot_radius", "float", ROBOT_CLEARANCE, "m", "clearance of the re-planned path", minimum=0.0),
        UNKNOWN_PARAM,
        controller_param(),
        *[p if p.name != "tolerance" else Param("tolerance", "float", 0.05, "m", "waypoint reached within",
                                                minimum=0.001) for p in MOTION_LIMITS], *PURSUIT_PARAMS,
        *scan_guard_params(True)),
        reads={"map": "/map", "pose": "/pose", "path": "/path"}, writes={"path": "/path"},
        doc="Drive the planned path, re-planning as the map grows; FAILURE when no way is left."))

    fork_params = (Param("tolerance", "float", 0.005, "m", "the fork counts as there within this", minimum=0.0),
                   Param("timeout", "float", 10.0, "s", "fail when the fork is not there by then", minimum=0.0))
    add(NodeSpec("set_fork", "leaf", forklift.SetFork, (
        Param("height", "any", REQUIRED, "m", "a height [m] or a name: down, carry, up, stack_K"), *fork_params),
        doc="Move the fork to a height and wait until it is there."))
    add(NodeSpec("raise_fork", "leaf", forklift.RaiseFork, (
        Param("height", "any", "carry", "m", "a height [m] or a name"), *fork_params),
        doc="Raise the fork (default: the carry height) and wait until it is there."))
    add(NodeSpec("lower_fork", "leaf", forklift.LowerFork, (
        Param("height", "any", "down", "m", "a height [m] or a name"), *fork_params),
        doc="Lower the fork (default: all the way down) and wait until it is there."))
    straight = (Param("distance", "float", REQUIRED, "m", "how far", minimum=0.0, maximum=2.0),
                Param("speed", "float", 0.08, "m/s", "driving speed", minimum=0.01, maximum=0.3),
                Param("tolerance", "float", 0.005, "m", "done within", minimum=0.0),
                Param("timeout", "float", 15.0, "s", "fail when not done by then (blocked)", minimum=0.0))
    add(NodeSpec("insert_fork", "leaf", forklift.InsertFork, straight, reads=POSE_IN,
                 doc="Drive straight forward slowly (the fork slides into the pallet)."))
    add(NodeSpec("back_off", "leaf", forklift.BackOff, straight, reads=POSE_IN,
                 doc="Drive straight backwards by a distance."))
    add(NodeSpec("lift_crate", "leaf", forklift.LiftCrate, (
        Param("height", "any", "carry", "m", "a height [m] or a name"), *fork_params),
        reads={"crates": "/crates", "pose": "/pose", "target": "/target_crate"}, writes={"carried": "/carried"},
        doc="Raise the fork and check it bears the target crate; FAILURE 'lift missed' when it comes up "
            "empty."))
    add(NodeSpec("place_on", "leaf", forklift.PlaceOn, (
        Param("place", "pose", "stack", "m, rad", "where the stack starts when it is empty (a place or [x, y])"),
        Param("standoff", "float", 0.15, "m", "straight final approach length", minimum=0.0, maximum=1.0),
        Param("tolerance", "float", 0.008, "m", "position tolerance over the stack", minimum=0.001),
        Param("angle_tolerance", "float", 0.03, "rad", "heading tolerance", minimum=0.001),
        Param("max_speed", "float", 0.12, "m/s", "approach speed", minimum=0.01, maximum=0.5),
        Param("timeout", "float", 40.0, "s", "fail when not placed by then", minimum=0.0)),
        reads={"crates": "/crates", "pose": "/pose", "carried": "/carried", "stack": "/stack"},
        writes={"stack": "/stack", "carried": "/carried"},
        doc="Carry the crate over the stack (or the floor place) and lower it until it rests; appends it "
            "to the stack."))

    add(NodeSpec("stack_complete", "leaf", forklift.StackComplete, (
        Param("count", "int", None, "", "crates the arena holds, when known (null: until the search is over)",
              minimum=1),
        Param("place", "pose", "stack", "m, rad", "the stack's place: crates standing there are in the stack")),
        reads={"crates": "/crates"}, optional_reads={"stack": "/stack", "carried": "/carried",
                                                     "exhausted": "/search_exhausted"},
        doc="Condition: SUCCESS when every crate known is in the stack and all `count` of them are (or the "
            "search for more is over)."))

    add(NodeSpec("track_crates", "leaf", vision.TrackCrates, (
        Param("family", "str", "tag36h11", "", "AprilTag family", choices=("tag36h11", "tag25h9", "tag16h5")),
        Param("backend", "str", "apriltag", "", "detector", choices=("apriltag", "opencv")),
        Param("tag_size", "float", 0.08, "m", "side of the tags' black square", minimum=0.005),
        Param("crate_size", "float", 0.15, "m", "side of the crates", minimum=0.01),
        Param("camera_x", "float", 0.08, "m", "camera ahead of the robot centre"),
        Param("camera_z", "float", 0.10, "m", "camera height"),
        Param("camera_pitch", "float", 0.0, "rad", "camera tilt, positive down")),
        reads={"camera": "/camera", "pose": "/pose"}, writes={"crates": "/crates"},
        doc="Service: AprilTags in the camera frames -> crate estimates (map pose, covariance, last seen) "
            "on /crates. RUNNING for ever."))

    add(NodeSpec("find_crate", "leaf", vision.FindCrate, (
        Param("tag_id", "int", -1, "", "the crate's tag id; -1: the nearest crate seen", minimum=-1),
        Param("turn_rate", "float", 0.5, "rad/s", "search turn rate", minimum=0.05, maximum=3.0),
        Param("place", "pose", "stack", "m, rad", "the stack's place: crates standing there are in the stack")),
        reads={"crates": "/crates", "pose": "/pose"}, optional_reads={"skip": "/stack", "face": "/face"},
        writes={"target": "/target_crate"},
        doc="Turn on the spot until a crate (not on the stack) is known; write its id. FAILURE after a "
            "full turn without. With role `face` remapped to a pose (a lookout's), the turn goes the short "
            "way to that pose's heading first."))
    add(NodeSpec("crate_lookout", "leaf", vision.CrateLookout, (
        Param("distance", "float", 0.55, "m", "how far from the obstacle to look from", minimum=0.2, maximum=2.0),
        Param("max_extent", "float", 0.35, "m", "largest obstacle that may be a crate", minimum=0.05),
        Param("explained_radius", "float", 0.25, "m", "an obstacle this close to a known crate is that crate",
              minimum=0.0)),
        reads={"map": "/map", "pose": "/pose", "crates": "/crates"},
        writes={"goal": "/lookout", "exhausted": "/search_exhausted"},
        doc="Pick a lidar-mapped obstacle no crate estimate explains and a side of it not looked at yet; "
            "write the pose to look from. FAILURE when nothing is left to look at."))
    add(NodeSpec("crate_approach", "leaf", vision.CrateApproach, (
        Param("of", "str", "target", "", "the target crate's pallet, or the stack with the carried crate",
              choices=("target", "stack")),
        Param("distance", "float", 0.40, "m", "how far in front of the pallet face / short of the place pose",
              minimum=0.0, maximum=2.0),
        Param("place", "pose", "stack", "m, rad", "where the stack starts (a place or [x, y])"),
        Param("crate_size", "float", 0.15, "m", "side of the crates", minimum=0.01),
        Param("robot_radius", "float", ROBOT_CLEARANCE, "m", "clearance the pose must keep from obstacles on the "
                                                             "map (the path planner's)", minimum=0.0),
        Param("min_distance", "float", 0.25, "m", "nearest the pose may move towards the crate or stack",
              minimum=0.0)),
        reads={"crates": "/crates", "pose": "/pose", "target": "/target_crate", "stack": "/stack",
               "carried": "/carried"},
        optional_reads={"map": "/map"},
        writes={"goal": "/approach"},
        doc="Write the pose in front of the target crate (or the stack) to plan a path to."))
    add(NodeSpec("align_to_tag", "leaf", vision.AlignToTag, (
        Param("standoff", "float", 0.20, "m", "distance in front of the pallet face", minimum=0.05, maximum=1.0),
        Param("crate_size", "float", 0.15, "m", "side of the crates", minimum=0.01),
        Param("tolerance", "float", 0.01, "m", "position tolerance", minimum=0.001),
        Param("angle_tolerance", "float", 0.03, "rad", "heading tolerance", minimum=0.001),
        Param("max_speed", "float", 0.15, "m/s", "approach speed", minimum=0.01, maximum=0.5),
        Param("timeout", "float", 30.0, "s", "fail when not aligned by then", minimum=0.0)),
        reads={"crates": "/crates", "pose": "/pose", "target": "/target_crate"},
        doc="Drive to the standoff pose in front of the target crate's pallet, facing it."))

    # --- plugins --------------------------------------------------------------------------------
    registry.add_plugin(PluginSpec("wheel_odometry", "odometry", WheelOdometry, (
        Param("wheel_radius", "float", RobotInfo.wheel_radius, "m", minimum=0.001),
        Param("base_radius", "float", RobotInfo.base_radius, "m", "centre to wheel mid-plane", minimum=0.001),
        Param("ticks_per_rev", "float", 3744.0, "ticks", "encoder ticks per wheel turn", minimum=1.0)),
        doc="Dead reckoning from the wheel encoders alone."))
    registry.add_plugin(PluginSpec("gyrodometry", "odometry", Gyrodometry, (
        Param("wheel_radius", "float", RobotInfo.wheel_radius, "m", minimum=0.001),
        Param("base_radius", "float", RobotInfo.base_radius, "m", minimum=0.001),
        Param("ticks_per_rev", "float", 3744.0, "ticks", minimum=1.0),
        Param("still_time", "float", 0.25, "s", "wheels still this long before the gyro bias is learnt", minimum=0.0),
        Param("bias_window", "float", 10.0, "s", "averaging window of the bias estimate", minimum=0.01),
        Param("threshold", "float", None, "rad/s", "Borenstein-Feng rule: use the gyro only when it disagrees "
                                                   "with the encoders by more than this (null: always)")),
        doc="Encoder translation with the gyro's heading (bias learnt at rest)."))
    registry.add_plugin(PluginSpec("mcl_slam", "slam", make_slam, (
        Param("mode", "str", "full", "", "what to estimate", choices=("full", "localization", "mapping")),
        Param("map", "path", None, "", "a .map file (required for localization; a start map otherwise)"),
        *SLAM_PARAMS,
        Param("hit_odds", "int", 3, "", "mapper: log-odds added at a ray's end", minimum=1, maximum=127),
        Param("miss_odds", "int", 2, "", "mapper: log-odds taken along a ray", minimum=1, maximum=127),
        Param("max_range", "float", 5.0, "m", "mapper: longest ray that scores its end", minimum=MAP_RANGE_MIN),
        Param("global_start", "bool", False, "", "unknown start (localization)"),
        Param("sigma_hit", "float", 0.075, "m", "sensor model: std of a ray end's distance to the nearest obstacle "
              "(the course's 0.075)", minimum=0.005, maximum=1.0)),
        doc="Particle-filter SLAM on an int8 log-odds grid (report II-B)."))

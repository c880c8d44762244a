"""State snapshots: what the viewer shows, taken from a run's blackboard, robot and tree.

Pure functions from run objects to small JSON-able values (lists of rounded numbers, short
strings), shared by the live viewer (`live.py`), the replay recorder (`record.py`) and the
replay (`replay.py`), so a live frame and a replayed one have the same shape:

    tick, t            tick number, robot time [s]
    true, est          the true pose (sim) and the estimate, [x m, y m, theta rad] or None
    cov                the estimate's spread from the particles: [sx m, sy m, rho, stheta rad]
    vel                measured body velocity [vx m/s, wz rad/s]
    particles          up to MAX_PARTICLES [[x, y, theta], ...]
    scan               the last lidar revolution's returns in the world, each ray drawn from the
                       estimate at its own time (hal.messages.scan_to_world, as topdown.png and
                       the video): {"pts": [[x m, y m], ...], "t": the scan's time [s]}
    path               the planned path [[x, y], ...]
    marks              pose-like blackboard values (goals, frontier goal, approach) {key: [x, y, theta]}
    blacklist          frontier places already tried [[x, y], ...]
    crates             tracked crate estimates [{id, x, y, th, std, seen}], `seen` = a tag detection now
    true_crates        the sim's crates [{id, x, y, th, level, carried}]
    nodes              {path: [status letter, feedback]}
    bb                 {key: short description} of every blackboard key

The map and the camera image travel separately (PNG / JPEG, fetched by URL when their version
changes): `crop_map` cuts the known part of a grid, `map_png` renders it (frontier cells in
magenta), `camera_jpeg` shrinks and encodes a frame.

Nothing here blocks or keeps state; all copies are made so the caller may hand the result to
another thread while the run goes on.
"""

from __future__ import annotations

import math

import numpy as np
from py_trees.common import Status

from botlab.hal.messages import scan_to_world

LETTER = {Status.SUCCESS: "S", Status.FAILURE: "F", Status.RUNNING: "R", Status.INVALID: "-"}
#: Particles sent per frame: enough to see the cloud's shape, few enough to draw at 15 Hz.
MAX_PARTICLES = 300
#: Lidar rays kept per scan (every k-th): the scan's shape at a tenth of the bytes.
MAX_RAYS = 120
#: Path points kept (evenly spaced); a planned path has hundreds of poses a cell apart.
MAX_PATH_POINTS = 150
#: A crate seen within this long [s] counts as a tag detection now.
SEEN_WINDOW_S = 0.3
#: Margin around the known part of the map [cells].
MAP_MARGIN = 8
#: Frontiers shorter than this many cells are not drawn (exploration's 0.35 m at 0.025 m cells).
MIN_FRONTIER_CELLS = 14
#: Longest feedback message kept [characters].
MAX_FEEDBACK = 160
#: Blackboard keys shown elsewhere (drawn on the canvas), not as marks.
DRAWN_KEYS = {"/pose", "/true_pose", "/odometry"}


def r3(v) -> float:
    return round(float(v), 3)


def pose_of(value) -> list | None:
    """[x, y, theta] of anything pose-like (Pose2D, CrateEstimate), else None."""
    if value is None or not all(hasattr(value, a) for a in ("x", "y", "theta")):
        return None
    return [round(float(value.x), 4), round(float(value.y), 4), round(float(value.theta), 4)]


# --- the tree ------------------------------------------------------------------------------
def tree_structure(root) -> list[dict]:
    """The tree as a list in depth-first order: {path, name, type, depth, parent}."""
    out: list[dict] = []

    def walk(node, depth: int, parent):
        path = getattr(node, "botlab_path", node.name)
        out.append({"path": path, "name": node.name, "type": getattr(node, "botlab_type", type(node).__name__),
                    "depth": depth, "parent": parent})
        for child in node.children:
            walk(child, depth + 1, path)

    walk(root, 0, None)
    return out


def node_states(behaviours: list, paths: list[str]) -> dict:
    """{path: [status letter, feedback]} of every node now."""
    return {p: [LETTER[b.status], (b.feedback_message or "")[:MAX_FEEDBACK]] for p, b in zip(paths, behaviours)}


# --- estimate, particles, scan, path -----------------------------------------------------------
def particle_summary(particles, limit: int = MAX_PARTICLES, digits: int = 3) -> tuple[list | None, list]:
    """(cov, sample): the cloud's spread [sx, sy, rho, stheta] and up to `limit` particles."""
    if particles is None:
        return None, []
    p = np.asarray(particles, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] == 0 or p.shape[1] < 3:
        return None, []
    c = np.cov(p[:, 0], p[:, 1]) if len(p) > 1 else np.zeros((2, 2))
    sx, sy = math.sqrt(max(c[0, 0], 0.0)), math.sqrt(max(c[1, 1], 0.0))
    rho = float(c[0, 1] / (sx * sy)) if sx > 1e-12 and sy > 1e-12 else 0.0
    th = p[:, 2]
    resultant = math.hypot(float(np.mean(np.cos(th))), float(np.mean(np.sin(th))))
    sth = math.sqrt(max(-2.0 * math.log(max(resultant, 1e-12)), 0.0))    # circular std
    step = max(1, int(math.ceil(len(p) / limit)))
    sample = np.round(p[::step, :3], digits).tolist()
    return [round(sx, 4), round(sy, 4), round(rho, 3), round(sth, 4)], sample


def scan_world(scan, trail, lidar_offset=(0.0, 0.0), limit: int = MAX_RAYS, digits: int = 3) -> dict | None:
    """The returns of `scan`, every k-th ray, as world points drawn from the estimate `trail`
    (Pose2D in utime order, RunState.estimates) at each ray's time: {"pts": [[x, y], ...], "t"}.
    None without a scan or an estimate."""
    if scan is None or not trail:
        return None
    step = max(1, int(math.ceil(len(scan.ranges) / limit)))
    pts = scan_to_world(scan, trail, lidar_offset, every=step)
    return {"pts": np.round(pts, digits).tolist(), "t": round(scan.utime * 1e-6, 3)}


def lidar_offset(robot) -> tuple[float, float]:
    """Where the robot's lidar rays start in its frame [m] (RobotInfo.lidar_offset)."""
    info = getattr(robot, "info", None)
    return tuple(getattr(info, "lidar_offset", (0.0, 0.0)))


def path_points(path, limit: int = MAX_PATH_POINTS) -> list:
    """[[x, y], ...] of a list of poses, thinned to `limit` points (the last one kept)."""
    if not path:
        return []
    pts = [(p.x, p.y) if hasattr(p, "x") else (p[0], p[1]) for p in path]
    step = max(1, int(math.ceil(len(pts) / limit)))
    kept = pts[::step]
    if kept[-1] != pts[-1]:
        kept.append(pts[-1])
    return [[r3(x), r3(y)] for x, y in kept]


def marks(bb) -> dict:
    """Pose-like blackboard values that are not the robot itself: goals, the frontier goal, ..."""
    out = {}
    for key in list(bb.keys()):
        if key in DRAWN_KEYS:
            continue
        p = pose_of(bb.get(key))
        if p is not None:
            out[key] = p
    return out


def blacklist(bb) -> list:
    banned = bb.get("/frontier_blacklist") or []
    return [[r3(b[0]), r3(b[1])] for b in banned if len(b) >= 2][:200]


def tracked_crates(crates, t: float) -> list:
    """The tracker's estimates [{id, x, y, th, std, seen}] (`seen`: detected within SEEN_WINDOW_S)."""
    if not isinstance(crates, dict):
        return []
    out = []
    for k, c in sorted(crates.items()):
        if not hasattr(c, "pose"):
            continue
        cov = np.asarray(c.covariance)
        out.append({"id": int(k), "x": r3(c.pose[0]), "y": r3(c.pose[1]), "th": r3(c.pose[2]),
                    "std": round(float(math.sqrt(max(cov[0, 0], cov[1, 1], 0.0))), 4),
                    "seen": bool(t - float(c.last_seen) <= SEEN_WINDOW_S)})
    return out


def true_crates(robot) -> list:
    """The simulator's crates (sim only; [] elsewhere)."""
    extras = robot.sim_extras if robot is not None else None
    if extras is None:
        return []
    return [{"id": int(c["id"]), "x": r3(c["x"]), "y": r3(c["y"]), "th": r3(c["theta"]), "size": r3(c["size"]),
             "level": int(c["level"]), "carried": bool(c["carried"])} for c in extras.true_crates()]


def describe(value) -> str:
    """A short human description of a blackboard value."""
    p = pose_of(value)
    if p is not None:
        return f"({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f})"
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, (int, float)):
        return f"{value:.4g}" if isinstance(value, float) else str(value)
    if isinstance(value, str):
        return value[:60]
    if isinstance(value, np.ndarray):
        return f"array {value.shape} {value.dtype}"
    if isinstance(value, (list, tuple, dict)):
        return f"{type(value).__name__} of {len(value)}"
    if hasattr(value, "cells") and hasattr(value, "resolution"):
        h, w = value.cells.shape
        return f"map {w}x{h} @ {value.resolution} m"
    if hasattr(value, "ranges"):
        return f"scan of {len(value.ranges)} rays"
    if hasattr(value, "image"):
        return f"image {value.image.shape[1]}x{value.image.shape[0]}"
    return type(value).__name__


def blackboard_summary(bb) -> dict:
    return {key: describe(bb.get(key)) for key in sorted(bb.keys())}


def frame(run, tick: int, t: float, behaviours: list, paths: list[str]) -> dict:
    """Everything drawn of one moment of a live run (`run`: the runner's RunState)."""
    bb, robot = run.blackboard, run.robot
    cov, sample = particle_summary(bb.get("/particles"))
    vel = bb.get("/velocity")
    return {
        "tick": tick, "t": round(t, 3),
        "true": pose_of(bb.get("/true_pose")) if run.has_truth else None,
        "est": pose_of(bb.get(run.pose_key)),
        "cov": cov, "particles": sample,
        "vel": None if vel is None else [round(float(vel.vx), 4), round(float(vel.wz), 4)],
        "scan": scan_world(bb.get("/scan"), run.estimates, lidar_offset(robot)),
        "path": path_points(bb.get("/path")),
        "marks": marks(bb), "blacklist": blacklist(bb),
        "crates": tracked_crates(bb.get("/crates"), t),
        "true_crates": true_crates(robot) if run.has_truth else [],
        "nodes": node_states(behaviours, paths),
        "bb": blackboard_summary(bb),
    }


# --- the world (static) -----------------------------------------------------------------------
def world_info(robot, places: dict) -> dict:
    """The world's walls, bounds and places (walls and bounds: sim only)."""
    extras = robot.sim_extras if robot is not None else None
    info: dict = {"name": None, "edges": [], "bounds": None,
            "places": {k: [r3(v) for v in p[:3]] for k, p in (places or {}).items()}}
    if extras is not None:
        world = extras.world_geometry()
        info["name"] = world["name"]
        info["edges"] = np.round(np.asarray(world["edges"], dtype=np.float64), 3).tolist()
        info["bounds"] = [r3(v) for v in world["bounds"]]
        info["robot_radius"] = r3(robot.info.body_radius)
    return info


# --- the map ------------------------------------------------------------------------------------
def crop_map(grid) -> dict | None:
    """The known part of an occupancy grid (plus a margin), copied: {cells (h, w) int8 with row 0
    at the bottom, origin [x, y] of the crop's lower-left corner, res}; None when nothing is known."""
    if grid is None or not hasattr(grid, "cells"):
        return None
    cells = grid.cells
    rows = np.flatnonzero(cells.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(cells[rows[0]:rows[-1] + 1].any(axis=0))
    h, w = cells.shape
    r0, r1 = max(rows[0] - MAP_MARGIN, 0), min(rows[-1] + MAP_MARGIN + 1, h)
    c0, c1 = max(cols[0] - MAP_MARGIN, 0), min(cols[-1] + MAP_MARGIN + 1, w)
    res = float(grid.resolution)
    return {"cells": np.array(cells[r0:r1, c0:c1], dtype=np.int8, copy=True),
            "origin": [round(float(grid.origin[0]) + c0 * res, 5), round(float(grid.origin[1]) + r0 * res, 5)],
            "res": res}


def map_meta(crop: dict) -> dict:
    h, w = crop["cells"].shape
    return {"origin": crop["origin"], "res": crop["res"], "w": int(w), "h": int(h)}


def map_image(cells: np.ndarray) -> np.ndarray:
    """BGRA picture of log-odds cells (row 0 at the bottom in, at the top out): free white,
    occupied black (shades between), unknown a faint grey veil, and the frontiers that
    exploration considers (plugins.exploration.find_frontiers, default minimum length) magenta."""
    from botlab.plugins.exploration import find_frontiers
    v = cells.astype(np.int16)
    grey = np.where(v < 0, 215 + np.minimum(-v, 40), np.where(v > 0, np.maximum(170 - 2 * v, 0), 150)).astype(np.uint8)
    alpha = np.where(v == 0, 60, 255).astype(np.uint8)
    img = np.dstack([grey, grey, grey, alpha])
    for frontier in find_frontiers(cells, (0.0, 0.0), 1.0, min_length=MIN_FRONTIER_CELLS):
        img[frontier.cells[:, 1], frontier.cells[:, 0]] = (200, 40, 200, 255)
    return np.ascontiguousarray(img[::-1])


def map_png(cells: np.ndarray) -> bytes:
    import cv2
    ok, data = cv2.imencode(".png", map_image(cells), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    return data.tobytes()


def raw_map_png(cells: np.ndarray) -> bytes:
    """Lossless log-odds as a grey PNG (value + 128), row 0 at the bottom: the replay's record."""
    import cv2
    ok, data = cv2.imencode(".png", (cells.astype(np.int16) + 128).astype(np.uint8))
    return data.tobytes()


def read_raw_map_png(data: bytes) -> np.ndarray | None:
    """The log-odds cells of a `raw_map_png` picture; None for bytes that are not one (a damaged
    or truncated recording)."""
    import cv2
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED) if data else None
    if img is None or img.ndim != 2:
        return None
    return (img.astype(np.int16) - 128).astype(np.int8)


# --- the camera ---------------------------------------------------------------------------------
#: Width [px] the camera image is shrunk to for the page.
CAMERA_WIDTH = 320


def camera_thumbnail(frame) -> np.ndarray | None:
    """A shrunk copy of a camera frame's image (BGR), or None."""
    if frame is None or getattr(frame, "image", None) is None:
        return None
    import cv2
    img = frame.image
    h, w = img.shape[:2]
    if w <= CAMERA_WIDTH:
        return np.array(img, copy=True)
    return cv2.resize(img, (CAMERA_WIDTH, int(round(h * CAMERA_WIDTH / w))), interpolation=cv2.INTER_AREA)


def camera_jpeg(image: np.ndarray) -> bytes:
    import cv2
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 75])
    return data.tobytes()

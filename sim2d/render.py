"""Top-down pictures and videos of a world and a run (OpenCV; optional, never on a hot path).

    from botlab.sim2d.render import render_run
    render_run(world, "run.png", true_path=truth, estimated_path=estimate, scan_points=pts,
               waypoints=[(1.0, 0.0), (1.0, 1.0), (1.0, 0.0)])

The renderer draws what it is given, in world coordinates: it knows no estimator, no mission.
Colours (BGR): walls dark grey, crates cardboard with their tag id, the true path green, the
estimated path blue, scan points red, waypoints orange circles numbered in visiting order (a
spot visited twice is labelled once, "1,3"), the robot a circle with a heading line, collisions
bright red discs (outlined white) labelled with their time in seconds. The title sits at the top,
a 0.5 m scale bar and the legend (only what is drawn) at the bottom.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .world import World

WALL = (60, 60, 60)
FLOOR = (250, 250, 250)
TRUE = (40, 160, 40)
EST = (200, 90, 20)
SCAN = (40, 40, 220)
CRATE = (90, 150, 200)
CHECKPOINT = (0, 140, 255)
ROBOT = (30, 30, 30)
COLLISION = (0, 0, 255)
#: Radius of a collision mark [px].
COLLISION_RADIUS_PX = 6
#: Radius of a waypoint's circle [px].
WAYPOINT_RADIUS_PX = 6
#: Waypoints closer than this [m] are one spot, labelled once ("1,5"): a place visited again.
SAME_SPOT_M = 0.03
FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class Label:
    """A label placed in a picture: its text, the pixel it names (u, v) and its text box
    (left, top, right, bottom) [px]; boxes of one picture do not overlap."""

    text: str
    u: int
    v: int
    box: tuple[int, int, int, int]


def _overlaps(box, placed) -> bool:
    return any(box[0] < b[2] and b[0] < box[2] and box[1] < b[3] and b[1] < box[3] for b in placed)


class TopDown:
    """Maps world metres to picture pixels for a world's bounds (y up in the picture)."""

    def __init__(self, world: World, max_pixels: int = 900, margin_px: int = 30, footer_px: int = 52):
        xmin, ymin, xmax, ymax = world.bounds
        span = max(xmax - xmin, ymax - ymin, 1e-6)
        self.scale = (max_pixels - 2 * margin_px) / span          # pixels per metre
        self.xmin, self.ymax = xmin, ymax
        self.margin = margin_px
        self.width = int(round((xmax - xmin) * self.scale)) + 2 * margin_px
        self.height = int(round((ymax - ymin) * self.scale)) + 2 * margin_px + footer_px
        self.footer = footer_px
        self.world = world

    def px(self, points) -> np.ndarray:
        """(N, 2) world points [m] -> (N, 2) int32 pixel coordinates."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        u = (p[:, 0] - self.xmin) * self.scale + self.margin
        v = (self.ymax - p[:, 1]) * self.scale + self.margin
        return np.round(np.column_stack([u, v])).astype(np.int32)

    def background(self) -> np.ndarray:
        img = np.full((self.height, self.width, 3), FLOOR, np.uint8)
        w = self.world
        if w.grid is not None:
            self._draw_grid(img)
        if w.polygons:
            for poly in w.polygons:   # one at a time: fillPoly of a list would XOR the overlaps
                cv2.fillPoly(img, [self.px(poly)], WALL, lineType=cv2.LINE_AA)
        elif len(w.edges) and w.grid is None:
            for x1, y1, x2, y2 in w.edges:
                a, b = self.px([[x1, y1], [x2, y2]])
                cv2.line(img, tuple(map(int, a)), tuple(map(int, b)), WALL, 2, cv2.LINE_AA)
        return img

    def _draw_grid(self, img: np.ndarray) -> None:
        g = self.world.grid
        cells = g.cells.astype(np.int16)  # type: ignore[union-attr]  # drawn only when the world has a grid
        shade = np.full(cells.shape, 200, np.uint8)               # unknown: light grey
        shade[cells < 0] = FLOOR[0]
        shade[cells > 0] = WALL[0]
        h, w = cells.shape
        # Warp the grid image (row 0 = bottom) into picture pixels.
        ox, oy = g.origin  # type: ignore[union-attr]  # as above
        r = g.resolution  # type: ignore[union-attr]  # as above
        src = np.array([[0, 0], [w, 0], [0, h]], dtype=np.float32)
        dst = np.array([self.px([[ox, oy]])[0], self.px([[ox + w * r, oy]])[0], self.px([[ox, oy + h * r]])[0]],
                       dtype=np.float32)
        m = cv2.getAffineTransform(src, dst)
        layer = cv2.warpAffine(shade, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_NEAREST,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=200)
        img[:] = layer[:, :, None]

    def draw_path(self, img, path, colour, thickness=2) -> None:
        if path is None or len(path) < 2:
            return
        cv2.polylines(img, [self.px(np.asarray(path)[:, :2])], False, colour, thickness, cv2.LINE_AA)

    def draw_robot(self, img, pose, radius: float, colour=ROBOT) -> None:
        x, y, th = pose
        c = self.px([[x, y]])[0]
        tip = self.px([[x + radius * np.cos(th), y + radius * np.sin(th)]])[0]
        cv2.circle(img, tuple(map(int, c)), max(2, int(radius * self.scale)), colour, 2, cv2.LINE_AA)
        cv2.line(img, tuple(map(int, c)), tuple(map(int, tip)), colour, 2, cv2.LINE_AA)

    def draw_crates(self, img, crates) -> None:
        """Crates bottom up; a stacked crate is drawn shifted up-left by a few pixels per level
        (so a stack shows its layers) and the top of a stack gets its height, e.g. "x3"."""
        crates = sorted(crates or (), key=lambda c: (c.carried, c.level))
        tops = {c.tag_id for c in crates if not c.carried and not any(
            o.resting_on == c.tag_id and not o.carried for o in crates)}
        for crate in crates:
            shift = np.array([-4, -4]) * crate.level
            poly = self.px(crate.footprint()) + shift
            shade = tuple(int(v * (1.0 - 0.12 * crate.level)) for v in CRATE)
            cv2.fillPoly(img, [poly], shade, lineType=cv2.LINE_AA)
            cv2.polylines(img, [poly], True, (40, 80, 120), 1, cv2.LINE_AA)
            # The pallet side (+x of the crate) gets a thicker edge.
            cv2.line(img, tuple(map(int, poly[3])), tuple(map(int, poly[0])), (20, 40, 60), 3, cv2.LINE_AA)
            centre = self.px([[crate.x, crate.y]])[0] + shift
            cv2.putText(img, str(crate.tag_id), (int(centre[0]) - 6, int(centre[1]) + 5), cv2.FONT_HERSHEY_SIMPLEX,
                        0.4, (0, 0, 0), 1, cv2.LINE_AA)
            if crate.level and crate.tag_id in tops:
                corner = poly.max(axis=0)
                cv2.putText(img, f"x{crate.level + 1}", (int(corner[0]) + 3, int(corner[1]) + 2),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 200), 2, cv2.LINE_AA)

    def waypoint_labels(self, waypoints, scale: float = 0.45) -> list[Label]:
        """Where each spot of `waypoints` ((x, y) [m] in visiting order) is labelled: the visits
        (1-based) at one spot (within SAME_SPOT_M) joined, "1,5"; a label that would overlap one
        already placed moves down a line."""
        spots: list[list] = []                    # [x, y, [visit numbers]]
        for i, wp in enumerate(waypoints or ()):
            x, y = float(wp[0]), float(wp[1])
            for spot in spots:
                if np.hypot(spot[0] - x, spot[1] - y) <= SAME_SPOT_M:
                    spot[2].append(i + 1)
                    break
            else:
                spots.append([x, y, [i + 1]])
        labels: list = []
        placed: list = []
        for x, y, visits in spots:
            u, v = (int(c) for c in self.px([[x, y]])[0])
            text = ",".join(str(n) for n in visits)
            (w, h), _ = cv2.getTextSize(text, FONT, scale, 1)
            lx, ly = u + WAYPOINT_RADIUS_PX + 1, v - WAYPOINT_RADIUS_PX
            box = (lx, ly - h, lx + w, ly + 3)
            for _ in range(12):
                if not _overlaps(box, placed):
                    break
                ly += h + 4
                box = (lx, ly - h, lx + w, ly + 3)
            placed.append(box)
            labels.append(Label(text, u, v, box))
        return labels

    def draw_waypoints(self, img, waypoints) -> None:
        """An orange circle at each waypoint, labelled with its visits (`waypoint_labels`)."""
        for label in self.waypoint_labels(waypoints):
            cv2.circle(img, (label.u, label.v), WAYPOINT_RADIUS_PX, CHECKPOINT, 2, cv2.LINE_AA)
            origin = (label.box[0], label.box[3] - 3)
            cv2.putText(img, label.text, origin, FONT, 0.45, (255, 255, 255), 3, cv2.LINE_AA)
            cv2.putText(img, label.text, origin, FONT, 0.45, CHECKPOINT, 1, cv2.LINE_AA)

    def draw_scan(self, img, points) -> None:
        """A red dot at each scan point (world [m]) given."""
        for u, v in self.px(points):
            cv2.circle(img, (int(u), int(v)), 2, SCAN, -1)

    def draw_collisions(self, img, collisions) -> None:
        """A red disc at each collision's place (x, y [m]) and its time t [s] beside it, e.g.
        "3.7s"; labels that would overlap one already drawn move down a line (the same label at
        the same place is drawn once)."""
        placed: list[tuple[int, int, int, int]] = []
        drawn: set[tuple[int, int, str]] = set()
        font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.4
        for x, y, t in collisions:
            u, v = (int(c) for c in self.px([[x, y]])[0])
            cv2.circle(img, (u, v), COLLISION_RADIUS_PX + 1, (255, 255, 255), -1, cv2.LINE_AA)
            cv2.circle(img, (u, v), COLLISION_RADIUS_PX, COLLISION, -1, cv2.LINE_AA)
            text = f"{t:.1f}s"
            if (u, v, text) in drawn:
                continue
            drawn.add((u, v, text))
            (w, h), _ = cv2.getTextSize(text, font, scale, 1)
            lx, ly = u + COLLISION_RADIUS_PX + 2, v - COLLISION_RADIUS_PX
            for _ in range(8):
                box = (lx, ly - h, lx + w, ly + 2)
                if not any(box[0] < b[2] and b[0] < box[2] and box[1] < b[3] and b[1] < box[3] for b in placed):
                    break
                ly += h + 4
            placed.append(box)
            cv2.putText(img, text, (lx, ly), font, scale, (255, 255, 255), 3, cv2.LINE_AA)
            cv2.putText(img, text, (lx, ly), font, scale, COLLISION, 1, cv2.LINE_AA)

    def draw_footer(self, img, title: str, legend=()) -> None:
        """The title at the top; at the bottom the scale bar and the legend, `legend` being
        (name, colour, kind) of each layer drawn (kind "line", "dot", "circle" or "disc"), on as
        many lines as it takes (two fit the footer)."""
        if title:
            cv2.putText(img, title, (self.margin, 20), FONT, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        y = self.height - self.footer + 16
        bar = int(round(0.5 * self.scale))
        cv2.line(img, (self.margin, y), (self.margin + bar, y), (0, 0, 0), 3)
        cv2.putText(img, "0.5 m", (self.margin, y - 6), FONT, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        x = self.margin + bar + 16
        for name, colour, kind in legend:
            width = 22 + cv2.getTextSize(name, FONT, 0.4, 1)[0][0]
            if x + width > self.width - 4 and x > self.margin:
                x, y = self.margin, y + 20                       # the next line
            if kind == "line":
                cv2.line(img, (x, y), (x + 18, y), colour, 3)
            elif kind == "dot":
                for dx in (3, 9, 15):
                    cv2.circle(img, (x + dx, y), 2, colour, -1)
            elif kind == "circle":
                cv2.circle(img, (x + 9, y), WAYPOINT_RADIUS_PX, colour, 2, cv2.LINE_AA)
            else:
                cv2.circle(img, (x + 9, y), COLLISION_RADIUS_PX, colour, -1, cv2.LINE_AA)
            cv2.putText(img, name, (x + 22, y + 4), FONT, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
            x += width + 14


def _has(layer, least: int = 1) -> bool:
    return layer is not None and len(layer) >= least


def draw_run(view: TopDown, true_path=None, estimated_path=None, crates=None, scan_points=None,
             robot_pose=None, robot_radius: float = 0.1, title: str = "", collisions=None, waypoints=None,
             estimate_label: str = "estimate", scan_label: str = "scan") -> np.ndarray:
    """The picture of a run as a BGR array (see `render_run`); the legend lists the layers drawn."""
    img = view.background()
    view.draw_crates(img, crates)
    if _has(waypoints):
        view.draw_waypoints(img, waypoints)
    if _has(scan_points):
        view.draw_scan(img, scan_points)
    if _has(true_path, 2):                        # the truth wide, the estimate on top of it
        view.draw_path(img, true_path, TRUE, 4)
    if _has(estimated_path, 2):
        view.draw_path(img, estimated_path, EST, 2)
    if robot_pose is not None:
        view.draw_robot(img, robot_pose, robot_radius)
    if collisions:
        view.draw_collisions(img, collisions)
    legend = [(name, colour, kind) for name, colour, kind, drawn in (
        ("true", TRUE, "line", _has(true_path, 2)),
        (estimate_label, EST, "line", _has(estimated_path, 2)),
        (scan_label, SCAN, "dot", _has(scan_points)),
        ("waypoint (visit order)", CHECKPOINT, "circle", _has(waypoints)),
        ("collision (time [s])", COLLISION, "disc", bool(collisions))) if drawn]
    view.draw_footer(img, title, legend)
    return img


def render_run(world: World, path: str | Path, true_path=None, estimated_path=None, crates=None,
               scan_points=None, robot_pose=None, robot_radius: float = 0.1, title: str = "",
               collisions=None, waypoints=None, estimate_label: str = "estimate", scan_label: str = "scan") -> Path:
    """Write a top-down PNG of `world` with the run drawn on it; returns the path.

    true_path / estimated_path: (N, 2+) arrays of x, y [m] (the estimate named `estimate_label`
    in the legend); scan_points: (M, 2) world points [m] (named `scan_label`); waypoints: (x, y)
    [m] in visiting order, numbered; collisions: (x [m], y [m], t [s]) of each collision, marked
    red and labelled with t. What is not given is neither drawn nor in the legend.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img = draw_run(TopDown(world), true_path, estimated_path, crates, scan_points, robot_pose, robot_radius, title,
                   collisions, waypoints, estimate_label, scan_label)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write picture {path}")
    return path


def render_world(world: World, path: str | Path) -> Path:
    """Write a top-down PNG of the world alone: the start pose, and its checkpoints numbered in
    the order of its route (the one `botlab sim` drives)."""
    s = world.start
    return render_run(world, path, robot_pose=(s.x, s.y, s.theta), crates=None, title=world.name,
                      waypoints=[(c.x, c.y) for c in world.checkpoints])


class RunVideo:
    """An MJPG/AVI video of a run, one frame per `add()` (OpenCV's VideoWriter); its frames are
    `draw_run` pictures (TopDown of 640 pixels), padded to even sides."""

    def __init__(self, world: World, path: str | Path, fps: float = 10.0):
        self.view = TopDown(world, max_pixels=640)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fourcc = cv2.VideoWriter_fourcc(*"MJPG")  # type: ignore[attr-defined]  # in cv2, not in its stubs
        # MJPG frames have even sides (an odd one loses its last row): pad the picture by one.
        self.size = (self.view.width + self.view.width % 2, self.view.height + self.view.height % 2)
        self._writer = cv2.VideoWriter(str(self.path), fourcc, fps, self.size)
        if not self._writer.isOpened():
            raise OSError(f"could not open video {self.path} for writing")
        self.frames = 0

    def add(self, **layers) -> None:
        img = draw_run(self.view, **layers)
        pad = (self.size[1] - img.shape[0], self.size[0] - img.shape[1])
        if any(pad):
            img = cv2.copyMakeBorder(img, 0, pad[0], 0, pad[1], cv2.BORDER_CONSTANT, value=FLOOR)
        self._writer.write(img)
        self.frames += 1

    def close(self) -> None:
        self._writer.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

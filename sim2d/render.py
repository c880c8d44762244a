"""Top-down pictures and videos of a world and a run (OpenCV; optional, never on a hot path).

    from sim2d.render import render_run
    render_run(world, "run.png", true_path=truth, estimated_path=odometry, scan_points=pts)

Colours (BGR): walls dark grey, crates cardboard with their tag id, the true path green, the
estimated path blue, scan points red, checkpoints orange, the robot a circle with a heading line,
collisions bright red discs (outlined white) labelled with their time in seconds. A 0.5 m scale
bar, the legend and the title sit at the bottom.
"""

from __future__ import annotations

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


class TopDown:
    """Maps world metres to picture pixels for a world's bounds (y up in the picture)."""

    def __init__(self, world: World, max_pixels: int = 900, margin_px: int = 30, footer_px: int = 40):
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
        cells = g.cells.astype(np.int16)
        shade = np.full(cells.shape, 200, np.uint8)               # unknown: light grey
        shade[cells < 0] = FLOOR[0]
        shade[cells > 0] = WALL[0]
        h, w = cells.shape
        # Warp the grid image (row 0 = bottom) into picture pixels.
        ox, oy = g.origin
        r = g.resolution
        src = np.float32([[0, 0], [w, 0], [0, h]])
        dst = np.float32([self.px([[ox, oy]])[0], self.px([[ox + w * r, oy]])[0], self.px([[ox, oy + h * r]])[0]])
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

    def draw_checkpoints(self, img) -> None:
        for i, cp in enumerate(self.world.checkpoints):
            c = self.px([[cp.x, cp.y]])[0]
            cv2.circle(img, tuple(map(int, c)), 6, CHECKPOINT, 2, cv2.LINE_AA)
            cv2.putText(img, str(i + 1), (int(c[0]) + 7, int(c[1]) - 7), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                        CHECKPOINT, 1, cv2.LINE_AA)

    def draw_collisions(self, img, collisions) -> None:
        """A red disc at each collision's place (x, y [m]) and its time t [s] beside it, e.g.
        "3.7s"; labels that would overlap one already drawn move down a line (the same label at
        the same place, as at a corner that counts two collisions, is drawn once)."""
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

    def draw_footer(self, img, title: str, collisions: bool = False) -> None:
        """The scale bar, the legend (with "collision (t s)" when collisions are marked), the title."""
        y = self.height - self.footer // 2
        bar = int(round(0.5 * self.scale))
        cv2.line(img, (self.margin, y), (self.margin + bar, y), (0, 0, 0), 3)
        cv2.putText(img, "0.5 m", (self.margin, y - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        legend = [("true", TRUE), ("estimate", EST), ("scan", SCAN)]
        x = self.margin + bar + 20
        for name, colour in legend:
            cv2.line(img, (x, y), (x + 18, y), colour, 3)
            cv2.putText(img, name, (x + 22, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
            x += 90
        if collisions:
            cv2.circle(img, (x + 9, y), COLLISION_RADIUS_PX, COLLISION, -1, cv2.LINE_AA)
            cv2.putText(img, "collision (time [s])", (x + 22, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1,
                        cv2.LINE_AA)
            x += 160
        if title:
            cv2.putText(img, title, (x + 10, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)


def draw_run(view: TopDown, true_path=None, estimated_path=None, crates=None, scan_points=None,
             robot_pose=None, robot_radius: float = 0.1, title: str = "", collisions=None) -> np.ndarray:
    """The picture of a run as a BGR array (see `render_run`)."""
    img = view.background()
    view.draw_checkpoints(img)
    view.draw_crates(img, crates)
    if scan_points is not None and len(scan_points):
        for u, v in view.px(scan_points):
            cv2.circle(img, (int(u), int(v)), 2, SCAN, -1)
    view.draw_path(img, estimated_path, EST)
    view.draw_path(img, true_path, TRUE)
    if robot_pose is not None:
        view.draw_robot(img, robot_pose, robot_radius)
    if collisions:
        view.draw_collisions(img, collisions)
    view.draw_footer(img, title, collisions=bool(collisions))
    return img


def render_run(world: World, path: str | Path, true_path=None, estimated_path=None, crates=None,
               scan_points=None, robot_pose=None, robot_radius: float = 0.1, title: str = "",
               collisions=None) -> Path:
    """Write a top-down PNG of `world` with the run drawn on it; returns the path.

    true_path / estimated_path: (N, 2+) arrays of x, y [m]; scan_points: (M, 2) world points [m];
    collisions: (x [m], y [m], t [s]) of each collision, marked red and labelled with t.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img = draw_run(TopDown(world), true_path, estimated_path, crates, scan_points, robot_pose, robot_radius, title,
                   collisions)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write picture {path}")
    return path


def render_world(world: World, path: str | Path) -> Path:
    """Write a top-down PNG of the world alone (start pose and checkpoints marked)."""
    s = world.start
    return render_run(world, path, robot_pose=(s.x, s.y, s.theta), crates=None, title=world.name)


class RunVideo:
    """An MJPG/AVI video of a run, one frame per `add()` (OpenCV's VideoWriter)."""

    def __init__(self, world: World, path: str | Path, fps: float = 10.0):
        self.view = TopDown(world, max_pixels=640)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fourcc = cv2.VideoWriter_fourcc(*"MJPG")
        self._writer = cv2.VideoWriter(str(self.path), fourcc, fps, (self.view.width, self.view.height))
        if not self._writer.isOpened():
            raise OSError(f"could not open video {self.path} for writing")
        self.frames = 0

    def add(self, **layers) -> None:
        self._writer.write(draw_run(self.view, **layers))
        self.frames += 1

    def close(self) -> None:
        self._writer.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

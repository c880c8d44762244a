"""Where the camera has looked from, and which faces of an obstacle it has shown.

A crate carries its tag on one face, and the detector finds a tag seen up to `view_angle` off
the face's normal. So a camera view from bearing b of an obstacle (the direction from the
obstacle to the camera) shows every face whose outward normal lies within `view_angle` of b —
when the obstacle is in the image, near enough, and no mapped obstacle stands between. The
search for a hidden crate keeps, per obstacle, the normals no view has shown yet, and looks from
the middle of the widest such arc: every view counts, on the way as well as at a lookout.

`ViewLog` gathers the camera's poses (one per camera frame, thinned); `normals_shown` turns them
into the normals shown of one obstacle, on `NORMAL_BINS` bins of the full turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: The full turn of a face's outward normal, in bins of 10 degrees.
NORMAL_BINS = 36
#: A view is kept when the camera has moved this far [m] or turned this much [rad] since the last kept.
_THIN_M = 0.04
_THIN_RAD = 0.08


class ViewLog:
    """The camera's poses (x, y, heading) in the map frame [m, rad], one per camera frame at
    most, thinned to one per 4 cm or 0.08 rad; with the camera's half field of view [rad].
    Appended to as frames come (track_crates); read as an (N, 3) array."""

    def __init__(self, half_fov: float):
        self.half_fov = float(half_fov)
        self._rows: list[tuple[float, float, float]] = []
        self._array: np.ndarray | None = None

    def add(self, x: float, y: float, theta: float) -> None:
        if self._rows:
            lx, ly, lt = self._rows[-1]
            if math.hypot(x - lx, y - ly) < _THIN_M and abs(math.remainder(theta - lt, 2 * math.pi)) < _THIN_RAD:
                return
        self._rows.append((float(x), float(y), float(theta)))
        self._array = None

    def __len__(self) -> int:
        return len(self._rows)

    @property
    def poses(self) -> np.ndarray:
        if self._array is None:
            self._array = np.array(self._rows, dtype=np.float64).reshape(-1, 3)
        return self._array


@dataclass(frozen=True)
class ViewLimits:
    """What a view must satisfy to show a face: the obstacle within `near`..`far` [m] of the
    camera and inside its field of view less `fov_margin` [rad] on each side (a crate half out
    of the image shows no tag); a face counts as shown within `view_angle` [rad] of its normal."""

    near: float = 0.25
    far: float = 1.0
    view_angle: float = math.radians(60.0)
    fov_margin: float = 0.1


def bin_centres(bins: int = NORMAL_BINS) -> np.ndarray:
    """The centre angle [rad] of each normal bin: bin k covers [k, k + 1) * 2 pi / bins."""
    return (np.arange(bins) + 0.5) * (2 * math.pi / bins)


def normals_shown(x: float, y: float, views: np.ndarray, half_fov: float, blocked, limits: ViewLimits = ViewLimits(),
                  *, omnidirectional: bool = False, bins: int = NORMAL_BINS) -> np.ndarray:
    """Which normals of the obstacle at (x, y) [m] the camera poses `views` ((N, 3): x, y,
    heading [m, rad]) have shown: a (bins,) bool array. `blocked(x0, y0, x1, y1)` is True when
    the map has an obstacle on the segment between the camera and the obstacle's near side.
    `omnidirectional`: the views are places the robot turned a full circle at (every heading)."""
    shown = np.zeros(bins, dtype=bool)
    if len(views) == 0:
        return shown
    dx, dy = x - views[:, 0], y - views[:, 1]
    dist = np.hypot(dx, dy)
    ok = (dist >= limits.near) & (dist <= limits.far)
    if not omnidirectional:
        off = np.abs(np.remainder(np.arctan2(dy, dx) - views[:, 2] + math.pi, 2 * math.pi) - math.pi)
        ok &= off <= half_fov - limits.fov_margin
    centres = bin_centres(bins)
    for i in np.flatnonzero(ok):
        bearing = math.atan2(-dy[i], -dx[i])             # from the obstacle to the camera
        near_bins = np.abs(np.remainder(centres - bearing + math.pi, 2 * math.pi) - math.pi) <= limits.view_angle
        if (near_bins & ~shown).any() and not blocked(float(views[i, 0]), float(views[i, 1]), x, y):
            shown |= near_bins
            if shown.all():
                break
    return shown


def drop_slivers(open_bins: np.ndarray, min_bins: int) -> np.ndarray:
    """`open_bins` without its runs of fewer than `min_bins` True bins (circular): a sliver
    between two views is inside the detector's margin, and an obstacle's centre moving by a
    few cm on a growing map opens and closes such slivers."""
    out = open_bins.copy()
    n = len(out)
    if out.all() or not out.any():
        return out
    start = int(np.flatnonzero(~out)[0]) + 1
    run: list[int] = []
    for k in range(n + 1):
        b = (start + k) % n
        if k < n and out[b]:
            run.append(b)
            continue
        if 0 < len(run) < min_bins:
            out[run] = False
        run = []
    return out


def widest_gap(open_bins: np.ndarray, span: float, first: float = 0.0) -> float | None:
    """The bearing [rad] to look from at the widest run of True bins (circular): the run's middle,
    or, for a run wider than `span` [rad] (what one look shows), the middle of its first `span`;
    `first` [rad] when every bin is open (nothing shown yet: the side facing the robot, say).
    None when no bin is open."""
    n = len(open_bins)
    if not open_bins.any():
        return None
    width = 2 * math.pi / n
    if open_bins.all():
        return first
    start = int(np.flatnonzero(~open_bins)[0]) + 1       # a run never wraps past a closed bin
    best = (0, 0)                                       # (length, first bin)
    run, run_first = 0, 0
    for k in range(n):
        b = (start + k) % n
        if open_bins[b]:
            if run == 0:
                run_first = b
            run += 1
            if run > best[0]:
                best = (run, run_first)
        else:
            run = 0
    length, lo = best
    covered = min(length * width, span)
    return math.remainder(lo * width + covered / 2.0, 2 * math.pi)


def segment_blocked(grid, threshold: int = 20, spare: float = 0.12):
    """`blocked(x0, y0, x1, y1)` for `normals_shown`, on an occupancy grid (`cells` log-odds,
    `origin`, `resolution`, `world_to_cell`): True when a cell above `threshold` lies on the
    segment, not counting its last `spare` [m] (the obstacle's own cells)."""
    cells, res = grid.cells, grid.resolution
    h, w = cells.shape

    def blocked(x0: float, y0: float, x1: float, y1: float) -> bool:
        length = math.hypot(x1 - x0, y1 - y0) - spare
        if length <= 0:
            return False
        n = max(2, int(length / (res / 2)))
        t = np.linspace(0.0, length / (length + spare), n)
        ix, iy = grid.world_to_cell(x0 + t * (x1 - x0), y0 + t * (y1 - y0))
        ix, iy = np.asarray(ix), np.asarray(iy)
        inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        return bool((cells[iy[inside], ix[inside]] > threshold).any())

    return blocked

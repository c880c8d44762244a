"""The occupancy grid: int8 log-odds cells and the botlab `.map` text format.

Conventions (DESIGN.md): row = y index, column = x index; cell (0, 0) has its lower-left corner
at `origin` (x, y) [m]; a point p [m] lies in cell `floor((p - origin) / resolution)`, so cell
(ix, iy) covers [origin_x + ix*res, origin_x + (ix+1)*res) x [origin_y + iy*res, ...).
Log-odds > 0 is occupied, < 0 free, 0 unknown. The mapper keeps cells in -127..127; -128 may occur
in legacy course maps and is loaded and saved unchanged.

The `.map` format (shared/reference/botlab_data_formats.md, section e):
`origin_x origin_y width height meters_per_cell\n`, then `height` rows (row 0, the bottom,
y = origin_y, first) of `width` decimal integers, each followed by a space, each row ending in
`\n`. Numbers in the header are written in their shortest exact form ("-10" for -10.0), so a
load / save round trip is byte for byte.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = ["MapFileError", "OccupancyGrid"]

#: Grey level of unknown cells in `to_image` (occupied are 0, free 255).
UNKNOWN_GREY = 128


#: The largest `.map` file read [bytes] (the course's 800 x 800 maps are ~2.6 MB).
MAX_MAP_BYTES = 20_000_000


class MapFileError(ValueError):
    """A `.map` file that cannot be read: missing, bad header, bad cells, wrong cell count."""


class OccupancyGrid:
    """A 2D grid of int8 log-odds.

    `OccupancyGrid()` is the course SLAM grid: 800 x 800 cells of 0.025 m, origin (-10, -10) m,
    all unknown (0).

    Parameters: `width`, `height` [cells] (x and y sizes), `resolution` [m per cell], `origin`
    (x, y) [m] of cell (0, 0)'s lower-left corner.

    Attributes: `cells` (height, width) int8, C-contiguous, row = y; `version`, a counter that
    increases whenever cells change through this class or the `Mapper` (after writing `cells`
    directly, call `mark_changed()`); `change_count`, the total number of cell value changes
    made by the mapper; `flip_count`, how many of those changes moved a cell across the
    occupied boundary (`> 0` became true or false). Consumers that rebuild something derived
    from the map (a distance field) can keep the counter values they last built from and
    rebuild when the difference is large enough.
    """

    __slots__ = ("_cells", "origin", "resolution", "version", "change_count", "flip_count")

    def __init__(self, width: int = 800, height: int = 800, resolution: float = 0.025,
                 origin: tuple[float, float] = (-10.0, -10.0)):
        width, height = _positive_int(width, "width"), _positive_int(height, "height")
        self.resolution = _positive_float(resolution, "resolution [m]")
        self.origin = _origin(origin)
        self._cells = np.zeros((height, width), dtype=np.int8)
        self.version = 0
        self.change_count = 0
        self.flip_count = 0

    # ---------------------------------------------------------------- construction

    @classmethod
    def from_cells(cls, cells: np.ndarray, resolution: float = 0.025,
                   origin: tuple[float, float] = (-10.0, -10.0)) -> OccupancyGrid:
        """A grid holding a copy of `cells` ((height, width) integers in -128..127, row = y)."""
        arr = np.asarray(cells)
        if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
            raise ValueError(f"cells must be a non-empty 2D array (height, width), got shape {arr.shape}")
        if arr.dtype != np.int8:
            if not np.issubdtype(arr.dtype, np.integer):
                raise ValueError(f"cells must be integers (int8 log-odds), got dtype {arr.dtype}")
            if arr.min() < -128 or arr.max() > 127:
                raise ValueError("cells must lie in -128..127 (int8 log-odds)")
        grid = cls(arr.shape[1], arr.shape[0], resolution, origin)
        grid._cells[...] = arr
        return grid

    @classmethod
    def load(cls, path: str | Path) -> OccupancyGrid:
        """Read a botlab `.map` file. Raises `MapFileError` naming the file on any problem."""
        path = Path(path)
        try:
            if not path.is_file():
                raise MapFileError(f"{path}: {'no such map file' if not path.exists() else 'not a regular file'}")
            if path.stat().st_size > MAX_MAP_BYTES:
                raise MapFileError(f"{path}: {path.stat().st_size} bytes, more than a map file may have "
                                   f"({MAX_MAP_BYTES})")
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as e:
            raise MapFileError(f"{path}: cannot read: {e}") from None
        header, _, body = text.partition("\n")
        fields = header.split()
        if len(fields) != 5:
            raise MapFileError(f"{path}:1: expected 'origin_x origin_y width height meters_per_cell', got {header!r}")
        try:
            ox, oy = float(fields[0]), float(fields[1])
            width, height = int(fields[2]), int(fields[3])
            resolution = float(fields[4])
        except ValueError:
            raise MapFileError(f"{path}:1: bad header {header!r}: origin and resolution are numbers, "
                               "sizes integers") from None
        if width <= 0 or height <= 0 or not (resolution > 0 and math.isfinite(resolution)) \
                or not (math.isfinite(ox) and math.isfinite(oy)):
            raise MapFileError(f"{path}:1: sizes and resolution must be positive, origin finite, got {header!r}")
        tokens = body.split()
        if len(tokens) != width * height:
            raise MapFileError(f"{path}: header says {width}x{height} = {width * height} cells, "
                               f"file has {len(tokens)}")
        try:
            values = np.array(tokens, dtype=np.int64)
        except (ValueError, OverflowError):
            bad = next((t for t in tokens if not _is_int(t)), "?")
            raise MapFileError(f"{path}: cells must be integers (int8 log-odds), found {bad!r}") from None
        if values.size and (values.min() < -128 or values.max() > 127):
            raise MapFileError(f"{path}: cell values must lie in -128..127 (int8 log-odds), "
                               f"found {int(values.min())}..{int(values.max())}")
        grid = cls(width, height, resolution, (ox, oy))
        grid._cells[...] = values.reshape(height, width)
        return grid

    def save(self, path: str | Path) -> None:
        """Write the grid in the botlab `.map` text format (lossless with `load`)."""
        h, w = self._cells.shape
        header = (f"{_number(self.origin[0])} {_number(self.origin[1])} {w} {h} "
                  f"{_number(self.resolution)}\n").encode()
        # Vectorised text: each value's token ("-10 ") from a table of padded byte strings.
        tokens = _TOKENS[self._cells.astype(np.int16) + 128]                       # (h, w, 5) uint8
        keep = _TOKEN_MASK[self._cells.astype(np.int16) + 128]                     # (h, w, 5) bool
        rows = np.concatenate([tokens.reshape(h, w * 5), np.full((h, 1), ord("\n"), np.uint8)], axis=1)
        mask = np.concatenate([keep.reshape(h, w * 5), np.ones((h, 1), bool)], axis=1)
        Path(path).write_bytes(header + rows[mask].tobytes())

    def copy(self) -> OccupancyGrid:
        """An independent copy (cells, geometry and counters)."""
        grid = OccupancyGrid(self.width, self.height, self.resolution, self.origin)
        grid._cells[...] = self._cells
        grid.version, grid.change_count, grid.flip_count = self.version, self.change_count, self.flip_count
        return grid

    # ---------------------------------------------------------------- cells

    @property
    def cells(self) -> np.ndarray:
        """(height, width) int8 log-odds, row = y. Writing into it in place is allowed; call
        `mark_changed()` afterwards so that `version` moves."""
        return self._cells

    @cells.setter
    def cells(self, value: np.ndarray) -> None:
        arr = np.asarray(value)
        if arr.shape != self._cells.shape:
            raise ValueError(f"cells must have shape {self._cells.shape}, got {arr.shape}")
        if arr.dtype != np.int8:
            if not np.issubdtype(arr.dtype, np.integer):
                raise ValueError(f"cells must be integers (int8 log-odds), got dtype {arr.dtype}")
            if arr.size and (arr.min() < -128 or arr.max() > 127):
                raise ValueError("cells must lie in -128..127 (int8 log-odds)")
        self._cells[...] = arr
        self.mark_changed()

    def mark_changed(self) -> None:
        """Record that cells were changed from outside (bumps `version`)."""
        self.version += 1

    def clear(self) -> None:
        """All cells unknown (0)."""
        self._cells[...] = 0
        self.mark_changed()

    @property
    def width(self) -> int:
        """Number of columns (x cells)."""
        return int(self._cells.shape[1])

    @property
    def height(self) -> int:
        """Number of rows (y cells)."""
        return int(self._cells.shape[0])

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) [cells]."""
        return (self.height, self.width)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) [m] of the area the grid covers."""
        ox, oy = self.origin
        return (ox, oy, ox + self.width * self.resolution, oy + self.height * self.resolution)

    # ---------------------------------------------------------------- conversions

    def world_to_cell(self, x, y):
        """Cell indices (ix, iy) = (column, row) of the point(s) x, y [m]: `floor((p - origin) /
        resolution)`. Scalars give ints, arrays give int64 arrays. No bounds check (see `contains`)."""
        ix = np.floor((np.asarray(x, dtype=np.float64) - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((np.asarray(y, dtype=np.float64) - self.origin[1]) / self.resolution).astype(np.int64)
        if ix.ndim == 0 and iy.ndim == 0:
            return int(ix), int(iy)
        return ix, iy

    def cell_to_world(self, ix, iy):
        """World coordinates (x, y) [m] of the centre(s) of cell(s) (ix, iy) = (column, row)."""
        x = self.origin[0] + (np.asarray(ix, dtype=np.float64) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(iy, dtype=np.float64) + 0.5) * self.resolution
        if x.ndim == 0 and y.ndim == 0:
            return float(x), float(y)
        return x, y

    def contains(self, ix, iy):
        """Whether cell(s) (ix, iy) = (column, row) lie inside the grid (bool or bool array)."""
        ix, iy = np.asarray(ix), np.asarray(iy)
        inside = (ix >= 0) & (ix < self.width) & (iy >= 0) & (iy < self.height)
        return bool(inside) if inside.ndim == 0 else inside

    def value_at(self, x, y, default: int = 0):
        """Log-odds of the cell(s) under point(s) x, y [m]; `default` outside the grid."""
        ix, iy = np.broadcast_arrays(*(np.asarray(v) for v in self.world_to_cell(x, y)))
        inside = np.asarray(self.contains(ix, iy))
        out = np.full(ix.shape, default, dtype=np.int16)
        out[inside] = self._cells[iy[inside], ix[inside]]
        return int(out) if out.ndim == 0 else out

    # ---------------------------------------------------------------- masks and pictures

    def occupied(self, threshold: int = 0) -> np.ndarray:
        """Boolean (height, width): log-odds > `threshold`."""
        return self._cells > threshold

    def free(self, threshold: int = 0) -> np.ndarray:
        """Boolean (height, width): log-odds < `threshold` (0: every cell seen free at least net once)."""
        return self._cells < threshold

    def unknown(self) -> np.ndarray:
        """Boolean (height, width): log-odds == 0."""
        return self._cells == 0

    def to_image(self, threshold: int = 0, shaded: bool = False) -> np.ndarray:
        """A (height, width) uint8 picture for PNG, row 0 of the grid at the bottom of the picture.

        Default: occupied (> `threshold`) 0 (black), free (< 0) 255 (white), others 128 (grey).
        `shaded=True`: grey level 128 - log-odds instead (clipped to 0..255), showing confidence.
        """
        if shaded:
            img = np.clip(128 - self._cells.astype(np.int16), 0, 255).astype(np.uint8)
        else:
            img = np.full(self._cells.shape, UNKNOWN_GREY, dtype=np.uint8)
            img[self._cells < 0] = 255
            img[self._cells > threshold] = 0
        return np.ascontiguousarray(img[::-1])

    def __repr__(self) -> str:
        return (f"OccupancyGrid({self.width}x{self.height} cells of {self.resolution} m, origin {self.origin}, "
                f"version {self.version})")


# -------------------------------------------------------------------- helpers

def _token_table() -> tuple[np.ndarray, np.ndarray]:
    """Byte tokens "v " for v in -128..127, padded to 5 bytes, and which bytes are real."""
    table = np.zeros((256, 5), dtype=np.uint8)
    mask = np.zeros((256, 5), dtype=bool)
    for i, v in enumerate(range(-128, 128)):
        b = f"{v} ".encode()
        table[i, :len(b)] = np.frombuffer(b, dtype=np.uint8)
        mask[i, :len(b)] = True
    return table, mask


_TOKENS, _TOKEN_MASK = _token_table()


def _number(value: float) -> str:
    """Shortest text that reads back as the same float ("-10" for -10.0, as the course writes)."""
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def _is_int(token: str) -> bool:
    try:
        int(token)
    except ValueError:
        return False
    return True


def _positive_int(value, name: str) -> int:
    if isinstance(value, bool) or int(value) != value or int(value) <= 0:
        raise ValueError(f"{name} must be a positive integer number of cells, got {value!r}")
    return int(value)


def _positive_float(value, name: str) -> float:
    v = float(value)
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return v


def _origin(origin) -> tuple[float, float]:
    ox, oy = (float(v) for v in origin)
    if not (math.isfinite(ox) and math.isfinite(oy)):
        raise ValueError(f"origin [m] must be finite, got {origin!r}")
    return (ox, oy)

"""Worlds from YAML files, validated with file:line:col errors.

The format (see docs/worlds.md for a full example)::

    world: drive_maze                 # name, required
    description: "..."                # optional
    source: "..."                     # where the walls came from, optional
    wall_thickness: 0.03              # default thickness of segment/polyline walls [m]
    wall_height: 0.3                  # for the camera renderer [m]
    start: [x, y, theta]              # required [m, m, rad]
    walls:
      - segment: [[x1, y1], [x2, y2]] # optional thickness: [m]
      - polyline: [[x, y], ...]       # optional thickness: [m]
      - box: {center: [x, y], size: [w, h], angle: 0.0}
      - polygon: [[x, y], ...]        # a closed solid outline
    crates:
      - {id: 3, pose: [x, y, theta], size: 0.15, tag_size: 0.08, level: 0}
    places: {home: [x, y, theta], cp1: [x, y]}
    checkpoints: [cp1, [x, y], home]  # ordered route: place names or points
    bounds: [xmin, ymin, xmax, ymax]  # optional picture bounds [m]

Every problem is reported, each on its own line, as `file:line:col: where: what`, with a
"did you mean" for misspelt keys. Nothing is built from a file that has a problem.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path

import numpy as np
import yaml

from .errors import WorldError
from .textfile import read_text
from .world import (
    DEFAULT_CRATE_SIZE,
    DEFAULT_TAG_SIZE,
    DEFAULT_WALL_HEIGHT,
    CrateSpec,
    Pose,
    World,
    bounds_of,
    box_polygon,
    polygon_edges,
    thick_segment,
    wrap_angle,
)

TOP_KEYS = ("world", "description", "source", "wall_thickness", "wall_height", "start", "walls",
            "crates", "places", "checkpoints", "bounds")
WALL_KINDS = ("segment", "polyline", "box", "polygon")
WALL_KEYS = {"segment": ("segment", "thickness"), "polyline": ("polyline", "thickness"),
             "box": ("box",), "polygon": ("polygon",)}
BOX_KEYS = ("center", "size", "angle")
CRATE_KEYS = ("id", "pose", "size", "tag_size", "level")
DEFAULT_WALL_THICKNESS = 0.03


class _Checker:
    """Walks the composed YAML nodes, collecting every problem with its position."""

    def __init__(self, path: Path):
        self.path = path
        self.problems: list[str] = []

    def fail(self, node: yaml.Node | None, where: str, message: str) -> None:
        if node is not None:
            mark = node.start_mark
            pos = f"{self.path}:{mark.line + 1}:{mark.column + 1}"
        else:
            pos = f"{self.path}"
        self.problems.append(f"{pos}: {where}: {message}" if where else f"{pos}: {message}")

    # --- primitive readers: return None (and record a problem) when the node is wrong ---

    def mapping(self, node, where, allowed) -> dict[str, tuple[yaml.Node, yaml.Node]] | None:
        if not isinstance(node, yaml.MappingNode):
            self.fail(node, where, f"expected a mapping with keys {', '.join(allowed)}, got {_kind(node)}")
            return None
        out: dict = {}
        for key_node, value_node in node.value:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
            if key not in allowed:
                hint = difflib.get_close_matches(str(key), allowed, n=1)
                suggestion = f" (did you mean '{hint[0]}'?)" if hint else f" (allowed: {', '.join(allowed)})"
                self.fail(key_node, where, f"unknown key '{key}'{suggestion}")
                continue
            if key in out:
                self.fail(key_node, where, f"key '{key}' given twice")
            out[key] = (key_node, value_node)
        return out

    def number(self, node, where, positive=False, minimum=None) -> float | None:
        if not isinstance(node, yaml.ScalarNode) or node.tag not in (
                "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"):
            self.fail(node, where, f"expected a number, got {_kind(node)}")
            return None
        value = self._scalar(node, where, float)
        if value is None:
            return None
        if not math.isfinite(value):
            self.fail(node, where, f"expected a finite number, got {node.value}")
            return None
        if positive and value <= 0:
            self.fail(node, where, f"must be > 0, got {node.value}")
            return None
        if minimum is not None and value < minimum:
            self.fail(node, where, f"must be >= {minimum}, got {node.value}")
            return None
        return value

    def _scalar(self, node, where, kind):
        """The number a scalar tagged int or float holds, None (and a located failure) when its
        text is no such number (`!!float abc`, a tag forced onto text)."""
        try:
            return kind(yaml.safe_load(node.value))
        except (ValueError, TypeError, OverflowError, yaml.YAMLError):
            self.fail(node, where, f"expected a number, got {node.value[:40]!r}")
            return None

    def integer(self, node, where, minimum=None) -> int | None:
        if not isinstance(node, yaml.ScalarNode) or node.tag != "tag:yaml.org,2002:int":
            self.fail(node, where, f"expected an integer, got {_kind(node)}")
            return None
        value = self._scalar(node, where, int)
        if value is None:
            return None
        if minimum is not None and value < minimum:
            self.fail(node, where, f"must be >= {minimum}, got {value}")
            return None
        return value

    def text(self, node, where) -> str | None:
        if not isinstance(node, yaml.ScalarNode) or node.tag != "tag:yaml.org,2002:str":
            self.fail(node, where, f"expected text, got {_kind(node)}")
            return None
        return node.value

    def numbers(self, node, where, count: int | tuple[int, ...], what: str) -> list[float] | None:
        counts = (count,) if isinstance(count, int) else count
        if not isinstance(node, yaml.SequenceNode):
            self.fail(node, where, f"expected {what}, got {_kind(node)}")
            return None
        if len(node.value) not in counts:
            self.fail(node, where, f"expected {what}, got {len(node.value)} numbers")
            return None
        values = [self.number(v, where) for v in node.value]
        return None if any(v is None for v in values) else values  # type: ignore[return-value]  # no None left

    def points(self, node, where, at_least: int, exactly: int | None = None) -> np.ndarray | None:
        if not isinstance(node, yaml.SequenceNode):
            self.fail(node, where, f"expected a list of [x, y] points, got {_kind(node)}")
            return None
        n = len(node.value)
        if exactly is not None and n != exactly:
            self.fail(node, where, f"expected {exactly} points [x, y], got {n}")
            return None
        if n < at_least:
            self.fail(node, where, f"expected at least {at_least} points [x, y], got {n}")
            return None
        pts = [self.numbers(p, f"{where}[{i}]", 2, "a point [x, y]") for i, p in enumerate(node.value)]
        if any(p is None for p in pts):
            return None
        return np.array(pts, dtype=np.float64)


def _kind(node) -> str:
    if isinstance(node, yaml.MappingNode):
        return "a mapping"
    if isinstance(node, yaml.SequenceNode):
        return f"a list of {len(node.value)}"
    if node is None:
        return "nothing"
    if node.tag.endswith(":null"):
        return "nothing"
    return repr(node.value)


def load_world_file(path: str | Path) -> World:
    """Load and validate a YAML world file; raise `WorldError` listing every problem."""
    path = Path(path)
    text = read_text(path, "world file")
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else f"{path}:1:1"
        raise WorldError(f"{where}: not valid YAML: {getattr(e, 'problem', None) or e}") from None
    except RecursionError:
        raise WorldError(f"{path}:1:1: nested too deeply") from None
    try:
        return _build(root, _Checker(path))
    except RecursionError:
        raise WorldError(f"{path}:1:1: nested too deeply, or an alias that contains itself") from None


def _build(root, ck: _Checker) -> World:
    top = ck.mapping(root, "", TOP_KEYS) if root is not None else None
    if root is None:
        ck.fail(None, "", "the file is empty; a world needs at least 'world:' and 'start:'")
    if top is None:
        raise WorldError(ck.problems[0], ck.problems)
    for required in ("world", "start"):
        if required not in top:
            ck.fail(root, "", f"missing required key '{required}'")

    name = ck.text(top["world"][1], "world") if "world" in top else None
    description = ck.text(top["description"][1], "description") if "description" in top else ""
    source = ck.text(top["source"][1], "source") if "source" in top else ""
    thickness = DEFAULT_WALL_THICKNESS
    if "wall_thickness" in top:
        thickness = ck.number(top["wall_thickness"][1], "wall_thickness", positive=True) or thickness
    wall_height = DEFAULT_WALL_HEIGHT
    if "wall_height" in top:
        wall_height = ck.number(top["wall_height"][1], "wall_height", positive=True) or wall_height
    start = _pose(ck, top["start"][1], "start") if "start" in top else None

    polygons: list[np.ndarray] = []
    edges: list[np.ndarray] = []
    if "walls" in top:
        node = top["walls"][1]
        if not isinstance(node, yaml.SequenceNode):
            ck.fail(node, "walls", f"expected a list of walls, got {_kind(node)}")
        else:
            for i, item in enumerate(node.value):
                _wall(ck, item, f"walls[{i}]", thickness, polygons, edges)

    crates = []
    if "crates" in top:
        node = top["crates"][1]
        if not isinstance(node, yaml.SequenceNode):
            ck.fail(node, "crates", f"expected a list of crates, got {_kind(node)}")
        else:
            seen: dict[int, int] = {}
            for i, item in enumerate(node.value):
                crate = _crate(ck, item, f"crates[{i}]")
                if crate is not None:
                    if crate.tag_id in seen:
                        ck.fail(item, f"crates[{i}]", f"tag id {crate.tag_id} already used by crates[{seen[crate.tag_id]}]")
                    seen[crate.tag_id] = i
                    crates.append(crate)

    places: dict[str, Pose] = {}
    if "places" in top:
        node = top["places"][1]
        if not isinstance(node, yaml.MappingNode):
            ck.fail(node, "places", f"expected a mapping of name: [x, y] or [x, y, theta], got {_kind(node)}")
        else:
            for key_node, value_node in node.value:
                pose = _pose(ck, value_node, f"places.{key_node.value}", theta_optional=True)
                if pose is not None:
                    places[str(key_node.value)] = pose
    if start is not None:
        places.setdefault("home", start)

    checkpoints = []
    if "checkpoints" in top:
        node = top["checkpoints"][1]
        if not isinstance(node, yaml.SequenceNode):
            ck.fail(node, "checkpoints", f"expected a list of place names or [x, y] points, got {_kind(node)}")
        else:
            for i, item in enumerate(node.value):
                where = f"checkpoints[{i}]"
                if isinstance(item, yaml.ScalarNode) and item.tag.endswith(":str"):
                    if item.value in places:
                        checkpoints.append(places[item.value])
                    else:
                        hint = difflib.get_close_matches(item.value, list(places), n=1)
                        suggestion = f" (did you mean '{hint[0]}'?)" if hint else f" (places: {', '.join(places) or 'none'})"
                        ck.fail(item, where, f"unknown place '{item.value}'{suggestion}")
                else:
                    pose = _pose(ck, item, where, theta_optional=True)
                    if pose is not None:
                        checkpoints.append(pose)

    bounds = None
    if "bounds" in top:
        b = ck.numbers(top["bounds"][1], "bounds", 4, "[xmin, ymin, xmax, ymax]")
        if b is not None:
            if b[0] >= b[2] or b[1] >= b[3]:
                ck.fail(top["bounds"][1], "bounds", "need xmin < xmax and ymin < ymax")
            else:
                bounds = tuple(b)

    if ck.problems:
        raise WorldError(ck.problems[0], ck.problems)

    all_edges = np.vstack(edges) if edges else np.zeros((0, 4))
    if bounds is None:
        pts = [p for p in polygons] + [np.array([[start.x, start.y]])]  # type: ignore[union-attr]  # no problems: set
        bounds = bounds_of(np.vstack(pts), margin=0.2)
    # No problems were recorded, so every required field was read (none is None).
    return World(name=name, edges=all_edges, polygons=tuple(polygons), crates=tuple(crates),  # type: ignore[arg-type]
                 start=start, places=places, checkpoints=tuple(checkpoints), bounds=bounds,  # type: ignore[arg-type]
                 wall_height=wall_height, description=description, source=source)  # type: ignore[arg-type]


def _pose(ck: _Checker, node, where: str, theta_optional: bool = False) -> Pose | None:
    counts = (2, 3) if theta_optional else (3,)
    what = "[x, y] or [x, y, theta]" if theta_optional else "[x, y, theta]"
    values = ck.numbers(node, where, counts, what)
    if values is None:
        return None
    theta = values[2] if len(values) == 3 else 0.0
    return Pose(values[0], values[1], wrap_angle(theta))


def _wall(ck: _Checker, node, where: str, default_thickness: float, polygons: list, edges: list) -> None:
    if not isinstance(node, yaml.MappingNode):
        ck.fail(node, where, f"expected one of {', '.join(k + ':' for k in WALL_KINDS)}, got {_kind(node)}")
        return
    keys = [k.value for k, _ in node.value]
    kinds = [k for k in keys if k in WALL_KINDS]
    if len(kinds) != 1:
        if not kinds:
            guess: list = [difflib.get_close_matches(str(k), WALL_KINDS, n=1) for k in keys]
            guess = [g[0] for g in guess if g]
            hint = f" (did you mean '{guess[0]}'?)" if guess else ""
            ck.fail(node, where, f"a wall is exactly one of {', '.join(WALL_KINDS)}{hint}")
        else:
            ck.fail(node, where, f"a wall is exactly one of {', '.join(WALL_KINDS)}, got {', '.join(kinds)}")
        return
    kind = kinds[0]
    fields = ck.mapping(node, where, WALL_KEYS[kind])
    if fields is None:
        return
    thickness = default_thickness
    if "thickness" in fields:
        thickness = ck.number(fields["thickness"][1], f"{where}.thickness", positive=True) or default_thickness
    value = fields[kind][1]
    here = f"{where}.{kind}"
    if kind == "segment":
        pts = ck.points(value, here, at_least=2, exactly=2)
        if pts is not None:
            if np.allclose(pts[0], pts[1]):
                ck.fail(value, here, "the two end points are the same")
                return
            poly = thick_segment(pts[0], pts[1], thickness)
            polygons.append(poly)
            edges.append(polygon_edges(poly))
    elif kind == "polyline":
        pts = ck.points(value, here, at_least=2)
        if pts is not None:
            for a, b in zip(pts[:-1], pts[1:]):
                if np.allclose(a, b):
                    ck.fail(value, here, f"two consecutive points are the same ({a[0]:g}, {a[1]:g})")
                    return
            # Each piece is a rectangle, lengthened by half the thickness at every joint so
            # that neighbouring pieces overlap and no gap opens at a corner.
            closed = np.allclose(pts[0], pts[-1])
            last = len(pts) - 2
            for i, (a, b) in enumerate(zip(pts[:-1], pts[1:])):
                d = (b - a) / np.hypot(*(b - a)) * (thickness / 2.0)
                a2 = a - d if (i > 0 or closed) else a
                b2 = b + d if (i < last or closed) else b
                poly = thick_segment(a2, b2, thickness)
                polygons.append(poly)
                edges.append(polygon_edges(poly))
    elif kind == "polygon":
        pts = ck.points(value, here, at_least=3)
        if pts is not None:
            polygons.append(pts)
            edges.append(polygon_edges(pts))
    elif kind == "box":
        box = ck.mapping(value, here, BOX_KEYS)
        if box is None:
            return
        for required in ("center", "size"):
            if required not in box:
                ck.fail(value, here, f"missing required key '{required}'")
        if "center" not in box or "size" not in box:
            return
        center = ck.numbers(box["center"][1], f"{here}.center", 2, "[x, y]")
        size = ck.numbers(box["size"][1], f"{here}.size", 2, "[width, height]")
        angle = ck.number(box["angle"][1], f"{here}.angle") if "angle" in box else 0.0
        if center is None or size is None or angle is None:
            return
        if size[0] <= 0 or size[1] <= 0:
            ck.fail(box["size"][1], f"{here}.size", "width and height must be > 0")
            return
        poly = box_polygon(center, size, angle)
        polygons.append(poly)
        edges.append(polygon_edges(poly))


def _crate(ck: _Checker, node, where: str) -> CrateSpec | None:
    fields = ck.mapping(node, where, CRATE_KEYS)
    if fields is None:
        return None
    ok = True
    for required in ("id", "pose"):
        if required not in fields:
            ck.fail(node, where, f"missing required key '{required}'")
            ok = False
    if not ok:
        return None
    tag_id = ck.integer(fields["id"][1], f"{where}.id", minimum=0)
    pose = _pose(ck, fields["pose"][1], f"{where}.pose")
    size = ck.number(fields["size"][1], f"{where}.size", positive=True) if "size" in fields else DEFAULT_CRATE_SIZE
    tag_size = (ck.number(fields["tag_size"][1], f"{where}.tag_size", positive=True)
                if "tag_size" in fields else DEFAULT_TAG_SIZE)
    level = ck.integer(fields["level"][1], f"{where}.level", minimum=0) if "level" in fields else 0
    if None in (tag_id, pose, size, tag_size, level):
        return None
    if tag_size >= size:  # type: ignore[operator]  # none is None (checked above)
        ck.fail(fields["tag_size"][1] if "tag_size" in fields else node, where,
                f"tag_size {tag_size:g} m must be smaller than the crate size {size:g} m")
        return None
    return CrateSpec(tag_id=tag_id, pose=pose, size=size, tag_size=tag_size, level=level)  # type: ignore[arg-type]  # as above

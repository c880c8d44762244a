"""Exploration and planning nodes: explicit failures with reasons, and mazes nobody tuned for."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import numpy as np
import pytest
from py_trees.common import Status

from botlab.behaviors.mission import load_mission
from botlab.behaviors.runner import run_mission


def run(tmp_path, tree: str, world="empty", timeout=None):
    text = ("mission: t\nrobot: {world: " + world + ", seed: 1}\n"
            "plugins:\n  slam: {use: mcl_slam, mode: full, particles: 300, k1: 0.0005, k2: 0.001}\n"
            "tree:\n  parallel:\n    policy: success_on_one\n    children:\n      - slam: {plugin: slam}\n"
            + textwrap.indent(textwrap.dedent(tree), "      "))
    (tmp_path / "t.yaml").write_text(text)
    return run_mission(load_mission(tmp_path / "t.yaml"), tmp_path / "run", view=False, timeout=timeout)


def why(summary):
    from botlab.behaviors.runner import read_trace
    out = {}
    for tick in read_trace(summary["trace"]):
        out.update(tick.get("why", {}))
    return out


@pytest.mark.parametrize("goal, reason", [
    ([25.0, 0.0], "goal off the map"),              # the 20 m grid spans -10..10 m
    ([0.9, 0.0], "goal in an obstacle"),            # beyond the empty arena's wall: unknown space
])
def test_plan_path_fails_with_the_planners_reason(tmp_path, goal, reason):
    s = run(tmp_path, f"""\
        - sequence:
            memory: true
            children:
              - wait: {{duration: 0.5}}
              - plan_path: {{goal: {goal}}}
        """, world="maze_small")
    assert s["status"] == "FAILURE"
    assert any(reason in text for text in why(s).values()), why(s)


def test_an_empty_map_has_no_reachable_frontier(tmp_path):
    s = run(tmp_path, """\
        - find_frontier: {}
        """)
    assert s["status"] == "FAILURE"
    assert any("no" in text for text in why(s).values())


@pytest.mark.parametrize("seed", [1, 2])
def test_maze_explore_maps_a_generated_maze_and_comes_home(tmp_path, seed):
    m = load_mission("missions/maze_explore.yaml", overrides={"robot.world": f"maze:seed={seed}"})
    s = run_mission(m, tmp_path, view=False)
    print(f"\nmaze:seed={seed}: {s['status']} in {s['sim_time_s']:.0f} s, coverage {s['coverage']['fraction']:.3f}, "
          f"home error {s['home_error_m']:.3f} m")
    assert s["expectations"]["passed"], s["expectations"]["failures"]


def test_a_room_hidden_behind_a_wall_end_is_explored_from_a_second_view_point():
    # Maze event, 2 x 2 maze, seed 1: the first view point of the big frontier is beside the
    # inner wall's end, from where the room behind it stays hidden; the frontier is still there
    # when the robot arrives. It must go to a second view point, not declare the maze explored.
    from botlab.behaviors.compete.episode import Episode, file_sha256, run_episode
    mission = "missions/maze_explore.yaml"
    r = run_episode(Episode(event="maze", mission=str(Path(mission).resolve()),
                            mission_sha256=file_sha256(mission), world="maze:rows=2,cols=2", seed=1, traces="none"))
    assert r["status"] == "SUCCESS", r["reason"]
    assert r["metrics"]["coverage"] >= 0.95 and r["success"], r["failures"]


# --- the default clearance: the robot's, safe in every shipped arena ------------------------------------
SHIPPED_ARENAS = [p.stem for p in sorted(Path("sim2d/worlds").glob("*.yaml"))] + [
    "maze", "maze:seed=1,rows=5,cols=5", "maze:seed=10,rows=5,cols=5", "crates:seed=1", "crates:seed=2,crates=5"]


def _true_grid(world, res):
    """Log-odds cells of the world's true walls and crates (occupied 100, free -100) and the origin."""
    import cv2
    from botlab.sim2d.world import box_polygon, rasterize
    x0, y0, x1, y1 = world.bounds
    origin = (x0 - 0.3, y0 - 0.3)
    shape = (int((y1 - y0 + 0.6) / res) + 1, int((x1 - x0 + 0.6) / res) + 1)
    occ = rasterize(world, shape, origin, res).astype(np.uint8)
    for c in world.crates:
        pts = (box_polygon((c.pose.x, c.pose.y), (c.size, c.size), c.pose.theta) - origin) / res - 0.5
        cv2.fillPoly(occ, [np.round(pts * 16).astype(np.int32)], 1, shift=4)
    return np.where(occ > 0, 100, -100).astype(np.int8), origin


def _wall_distance(world, points):
    """Each point's distance [m] to the nearest wall edge of the world."""
    e = np.asarray(world.edges)
    a, ab = e[:, :2], e[:, 2:] - e[:, :2]
    p = np.asarray(points)[:, None, :]
    t = np.clip(((p - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    return np.sqrt(((p - (a + t[..., None] * ab)) ** 2).sum(-1)).min(axis=1)


@pytest.mark.parametrize("arena", SHIPPED_ARENAS)
def test_the_default_clearance_reaches_every_place_of_every_shipped_arena_off_the_walls(arena):
    # plan_path's default, for the robot the sim drives, on the arena's true walls at the SLAM
    # grid's resolution: every place and checkpoint is reachable from the start (the default
    # closes no passage), and every path keeps its clearance from the true walls, less the half
    # cell diagonal the grid cannot see.
    from botlab import hal
    from botlab import sim2d
    from botlab.behaviors.registry import Registry
    from botlab.plugins.planning import Planner
    res = 0.025
    footprint = hal.footprint("sim")
    clearance = Registry.default().nodes["plan_path"].param("robot_radius").default.resolve(footprint)
    assert clearance == pytest.approx(footprint.body_radius + footprint.clearance_margin)
    world = sim2d.load_world(arena)
    cells, origin = _true_grid(world, res)
    planner = Planner(robot_radius=clearance)
    targets = {**world.places, **{f"checkpoint {i + 1}": c for i, c in enumerate(world.checkpoints)}}
    for name, goal in targets.items():
        plan = planner.plan(cells, origin, res, (world.start.x, world.start.y, world.start.theta), (goal.x, goal.y))
        assert plan.ok, f"{arena}: no path to {name} with the default clearance {clearance:g} m: {plan.reason}"
        xy = np.array([(p.x, p.y) for p in plan.poses])
        dense = np.concatenate([np.linspace(a, b, 20) for a, b in zip(xy, xy[1:])])
        nearest = _wall_distance(world, dense).min()
        assert nearest > clearance - res * np.sqrt(2) / 2 > footprint.body_radius, (arena, name, nearest)


def test_the_docs_mission_shown_is_the_one_the_maze_test_runs():
    shown = re.findall(r"```yaml\n(.*?)```", Path("docs/planning.md").read_text(), re.S)[0]
    assert shown == Path("docs/examples/explore_and_return.yaml").read_text()


@pytest.mark.parametrize("seed", [1, 10])
def test_a_mission_with_default_clearances_explores_a_5x5_maze_without_a_collision(tmp_path, seed):
    # The docs' example leaves every clearance out. With the old default (0.1 m, the body radius)
    # the robot touched the walls 8 to 25 times per 5 x 5 maze (seeds 1-5); with the radius + margin
    # (0.16 m) it keeps 0.01 m or more off them (seed 10 is the closest of seeds 1-10).
    m = load_mission("docs/examples/explore_and_return.yaml",
                     overrides={"robot.world": f"maze:seed={seed},rows=5,cols=5"})
    nodes = [n for n in m.nodes() if n.type in ("find_frontier", "plan_path", "follow_plan")]
    assert len(nodes) == 5 and all(n.robot_defaults for n in nodes) and not m.warnings
    s = run_mission(m, tmp_path, view=False)
    print(f"\nmaze:seed={seed},rows=5,cols=5: {s['status']} in {s['sim_time_s']:.0f} s, {s['collisions']} collisions, "
          f"coverage {s['coverage']['fraction']:.3f}")
    assert s["collisions"] == 0
    assert s["expectations"]["passed"], s["expectations"]["failures"]


# --- which frontiers are still worth a view: find_frontier and blacklist_frontier on hand-made maps -----
FREE, WALL, RES, ORIGIN = -60, 90, 0.05, (-1.0, -2.0)


def _exploration_nodes():
    """find_frontier and blacklist_frontier of missions/maze_explore.yaml (its parameters), set up
    on a blackboard of their own with no robot."""
    from botlab.behaviors.mission import build_tree
    from botlab.behaviors.nodes.base import RunContext
    _, by_path = build_tree(load_mission("missions/maze_explore.yaml"))
    ctx = RunContext()
    find, mark = (next(b for p, b in by_path.items() if p.endswith(name)) for name in ("/find_frontier", "/MarkTried"))
    for node in (find, mark):
        node.setup(context=ctx)
    return find, mark, ctx.blackboard


def _put(bb, cells, cell_xy):
    """The map `cells` and the robot standing at cell (ix, iy) on the blackboard."""
    from botlab.hal.messages import Pose2D
    from botlab.plugins.mapping import OccupancyGrid
    bb.set("/map", OccupancyGrid.from_cells(cells.astype(np.int8), resolution=RES, origin=ORIGIN))
    x, y = (ORIGIN[i] + (cell_xy[i] + 0.5) * RES for i in (0, 1))
    bb.set("/pose", Pose2D(0, x, y, 0.0))


def _cell(pose):
    return int((pose.x - ORIGIN[0]) / RES), int((pose.y - ORIGIN[1]) / RES)


def _wall_end_map():
    """A right corridor (cols 40..55) and a room left of it (cols 20..38, rows 5..39) under a
    corridor going left at the top (rows 41..59, unknown); the inner wall between them (col 39)
    is mapped in rows 21..29, free below (a way through), not mapped in rows 30..39 (W: unknown
    with free on both sides), and at the top the corridor's opening (rows 40..59, C). The one
    frontier is col 39, rows 30..59: W and C."""
    g = np.zeros((70, 65), np.int8)
    g[5:60, 40:56] = FREE
    g[4:61, 56] = WALL
    g[4, 19:57] = WALL
    g[60, 36:57] = WALL
    g[5:40, 20:39] = FREE
    g[4:41, 19] = WALL
    g[40, 19:39] = WALL                     # the top corridor's bottom wall, ending at the inner wall
    g[5:21, 39] = FREE
    g[21:30, 39] = WALL
    return g


W_CELLS = {(39, r) for r in range(30, 40)}
C_CELLS = {(39, r) for r in range(40, 60)}


def test_a_frontier_part_no_view_point_showed_is_looked_at_though_its_frontier_was_viewed_twice():
    # Maze event, 5 x 5 maze, seed 5 (coverage 0.77): a first view from the corridor's bottom
    # end left its part round the wall's end in place (C: a shadow). The frontier's next view
    # point was left of the inner wall, from where only the wall's part (W) is in view; it used
    # to count as a view of all of it, so C had been "viewed twice" and the robot gave it up.
    find, mark, bb = _exploration_nodes()
    g = _wall_end_map()
    bb.set("/frontier_views", [frozenset(C_CELLS)])
    _put(bb, g, (47, 10))
    assert find.update() == Status.SUCCESS, find.feedback_message
    goal = bb.get("/frontier_goal")
    assert _cell(goal)[0] < 39                       # left of the inner wall: W in view, C not
    _put(bb, g, _cell(goal))                         # the robot stands there ...
    assert mark.update() == Status.SUCCESS
    g[30:40, 39] = WALL                              # ... and maps the wall; C is left
    _put(bb, g, _cell(goal))
    assert find.update() == Status.SUCCESS, find.feedback_message
    assert _cell(bb.get("/frontier_goal"))[0] > 39   # C's view point, in the right corridor


@pytest.mark.parametrize("views, worth", [
    ([W_CELLS, W_CELLS], True),                      # a third of it viewed twice: mostly new
    ([W_CELLS | C_CELLS] * 2, False),                # all of it viewed twice: given up
])
def test_a_frontier_is_given_up_once_most_of_it_was_in_view_from_two_places(views, worth):
    # Maze event, 6 x 6 maze, seed 3 (coverage 0.39): a short frontier behind a wall was viewed
    # twice, then grew into a long one through an opening; sharing a cell with the short one,
    # the long one was given up with it.
    find, _, bb = _exploration_nodes()
    bb.set("/frontier_views", [frozenset(v) for v in views])
    _put(bb, _wall_end_map(), (47, 10))
    assert (find.update() == Status.SUCCESS) == worth, find.feedback_message
    if not worth:
        assert find.feedback_message.startswith("no reachable frontier left")

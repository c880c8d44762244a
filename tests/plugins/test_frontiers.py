"""Frontiers: unknown cells next to free ones, grouped 8-connected, short ones dropped, each with a
free goal cell that keeps its clearance and can be reached; scoring; explored fraction; speed."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy import ndimage

from botlab.plugins.exploration import (
    MIN_FRONTIER_LENGTH,
    FrontierWeights,
    best_frontier,
    explored_fraction,
    find_frontiers,
    frontier_score,
    hidden_area,
    reachable_goals,
)

FREE, WALL = -60, 90
RES = 0.05                     # [m] coarse hand-built grids: 7 cells make the 0.35 m minimum
ORIGIN = (-1.0, -2.0)          # [m] not zero, so that a mix-up of origin and index shows


def room(h=40, w=60, box=(5, 5, 35, 30)):
    """A (h, w) unknown grid holding a free room, rows r0..r1-1, cols c0..c1-1, walled all round."""
    g = np.zeros((h, w), np.int8)
    r0, c0, r1, c1 = box
    g[r0 - 1:r1 + 1, c0 - 1:c1 + 1] = WALL
    g[r0:r1, c0:c1] = FREE
    return g


def xy(ix, iy):
    return ORIGIN[0] + (ix + 0.5) * RES, ORIGIN[1] + (iy + 0.5) * RES


def naive_frontier_mask(g):
    h, w = g.shape
    out = np.zeros_like(g, dtype=bool)
    for r in range(h):
        for c in range(w):
            if g[r, c] == 0 and (g[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2] < 0).any():
                out[r, c] = True
    return out


# ------------------------------------------------------------------ detection

def test_one_opening_is_one_frontier_with_its_cells_length_and_centroid():
    g = room()
    g[10:20, 30] = FREE                                   # a 10-cell door in the right wall (x col 30)
    (f,) = find_frontiers(g, ORIGIN, RES)
    # Unknown cells touching the door: column 31, rows 9..20 (diagonal neighbours included).
    assert sorted(map(tuple, f.cells)) == [(31, r) for r in range(9, 21)]
    assert f.size_cells == 12 and f.size_m == pytest.approx(12 * RES)
    assert f.centroid == pytest.approx(xy(31, 14.5))


def test_two_openings_are_two_frontiers():
    g = room()
    g[10:20, 30] = FREE                                   # right wall
    g[35, 10:22] = FREE                                   # top wall
    fs = find_frontiers(g, ORIGIN, RES)
    assert len(fs) == 2
    centroids = sorted(f.centroid for f in fs)
    assert centroids[0] == pytest.approx(xy(15.5, 36))     # the top door, row 36
    assert centroids[1] == pytest.approx(xy(31, 14.5))


def test_frontier_shorter_than_min_length_is_dropped():
    g = room()
    g[10:13, 30] = FREE                                   # 3-cell door: 5 frontier cells = 0.25 m
    assert MIN_FRONTIER_LENGTH == 0.35
    assert find_frontiers(g, ORIGIN, RES) == []
    (f,) = find_frontiers(g, ORIGIN, RES, min_length=0.0)
    assert f.size_cells == 5
    assert len(find_frontiers(g, ORIGIN, RES, min_length=0.25)) == 1      # exactly the length: kept


def test_fully_explored_closed_room_and_empty_map_have_no_frontiers():
    assert find_frontiers(room(), ORIGIN, RES) == []
    assert find_frontiers(np.zeros((50, 50), np.int8), ORIGIN, RES) == []
    assert find_frontiers(np.full((50, 50), FREE, np.int8), ORIGIN, RES) == []   # all free: nothing unknown


def test_frontier_cells_match_the_definition_and_components_are_8_connected():
    rng = np.random.default_rng(3)
    g = rng.choice(np.array([FREE, 0, 0, WALL], np.int8), size=(60, 70))
    fs = find_frontiers(g, ORIGIN, RES, min_length=0.0)
    mask = naive_frontier_mask(g)
    got = np.zeros_like(mask)
    for f in fs:
        got[f.cells[:, 1], f.cells[:, 0]] = True
    assert np.array_equal(got, mask)
    _, n = ndimage.label(mask, structure=np.ones((3, 3)))
    assert len(fs) == n
    assert sum(f.size_cells for f in fs) == mask.sum()


def test_thresholds_decide_free_and_unknown():
    g = room()
    g[10:20, 30] = -2                                     # a faintly free door
    (f,) = find_frontiers(g, ORIGIN, RES)
    assert set(f.cells[:, 0]) == {31}
    (f,) = find_frontiers(g, ORIGIN, RES, free_threshold=-5)             # the door is unknown now:
    assert set(f.cells[:, 0]) == {30}                                    # it is the frontier
    g[10:20, 31] = 3                                      # faintly occupied beyond the door
    assert find_frontiers(g, ORIGIN, RES) == []
    assert len(find_frontiers(g, ORIGIN, RES, occupied_threshold=5)) == 1  # ... counts as unknown


# ------------------------------------------------------------------ goal points

def clearance_of(g, ix, iy):
    """Brute force: distance [m] from cell (ix, iy)'s centre to the nearest non-free cell centre."""
    rr, cc = np.nonzero(g >= 0)
    return float(np.min(np.hypot(rr - iy, cc - ix))) * RES


@pytest.mark.parametrize("clearance", [None, 0.1, 0.2])
def test_goal_is_free_keeps_clearance_and_is_near_the_frontier(clearance):
    g = room()
    g[10:20, 30] = FREE
    (f,) = find_frontiers(g, ORIGIN, RES, clearance=clearance)
    ix, iy = f.goal_cell
    assert g[iy, ix] < 0
    assert f.goal == pytest.approx(xy(ix, iy))
    c = clearance or 0.0
    assert clearance_of(g, ix, iy) >= c - 1e-9
    assert f.goal_clearance == pytest.approx(clearance_of(g, ix, iy))
    d_front = np.min(np.hypot(f.cells[:, 0] - ix, f.cells[:, 1] - iy)) * RES
    assert d_front <= c + max(c, 1.5 * RES) + 1e-9
    # and it is the nearest such cell to the centroid: the door's middle row, set back from it.
    assert iy in (14, 15)


def test_goal_is_none_when_no_free_cell_keeps_the_clearance():
    g = room(box=(5, 5, 10, 30))                          # a 5-cell (0.25 m) high corridor
    g[5:10, 30] = FREE                                    # open at its right end
    (f,) = find_frontiers(g, ORIGIN, RES, clearance=0.2)
    assert f.goal is None and f.goal_cell is None and f.goal_clearance is None
    (f,) = find_frontiers(g, ORIGIN, RES, clearance=0.15)  # the middle row keeps 3 cells
    assert f.goal_cell is not None and f.goal_cell[1] == 7


def test_goal_must_be_reachable_from_the_robot():
    # Room A (robot) and room B side by side; B has a door to the unknown; A and B share a wall
    # with a 2-cell gap: too narrow for a robot that needs 0.1 m (2 cells) clearance.
    g = np.zeros((40, 80), np.int8)
    g[4:36, 4:76] = WALL
    g[5:35, 5:35] = FREE                                  # A
    g[5:35, 36:75] = FREE                                 # B
    g[19:21, 35] = FREE                                   # the 2-cell gap in the wall between
    g[10:25, 75] = FREE                                   # B's door to the unknown
    robot = xy(20, 20)
    (f,) = find_frontiers(g, ORIGIN, RES, clearance=0.1)
    assert f.goal is not None                             # without a robot: B has a goal
    (f,) = find_frontiers(g, ORIGIN, RES, clearance=0.1, robot_xy=robot)
    assert f.goal is None                                 # ... that the robot in A cannot reach
    g[15:25, 35] = FREE                                   # widen the gap to 10 cells
    (f,) = find_frontiers(g, ORIGIN, RES, clearance=0.1, robot_xy=robot)
    assert f.goal is not None and f.goal_cell[0] > 35


def test_goal_is_not_taken_from_the_far_side_of_a_wall():
    # Room A below, a corridor B two cells high above it (too low for the clearance), a wall
    # between them; B's ceiling has a long opening to the unknown.
    g = np.zeros((40, 40), np.int8)
    g[4:34, 4:36] = WALL
    g[5:30, 5:35] = FREE                                  # A: rows 5..29
    g[31:33, 5:35] = FREE                                 # B: rows 31..32 (wall row 30 between)
    g[33, 10:26] = 0                                      # the opening: unknown above B
    (f,) = find_frontiers(g, ORIGIN, RES, clearance=0.1, goal_radius=0.4)
    assert f.goal is None                                 # A's cells are near, but behind the wall
    g[30, 12:23] = FREE                                   # a door from A into B
    (f,) = find_frontiers(g, ORIGIN, RES, clearance=0.1, goal_radius=0.4)
    ix, iy = f.goal_cell                                  # (the door also gives B's cells above it room)
    assert g[iy, ix] < 0 and clearance_of(g, ix, iy) >= 0.1 - 1e-9


def test_goals_never_cross_into_unknown_or_walls_in_a_random_map():
    rng = np.random.default_rng(0)
    g = np.zeros((120, 120), np.int8)
    g[10:110, 10:110] = FREE
    blobs = rng.integers(10, 110, size=(40, 2))
    for r, c in blobs:
        g[r:r + 6, c:c + 6] = rng.choice([0, WALL])
    for f in find_frontiers(g, ORIGIN, RES, min_length=0.0, clearance=0.1):
        if f.goal_cell is not None:
            ix, iy = f.goal_cell
            assert g[iy, ix] < 0 and clearance_of(g, ix, iy) >= 0.1 - 1e-9


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="2D integer"):
        find_frontiers(np.zeros(5, np.int8), ORIGIN, RES)
    with pytest.raises(ValueError, match="2D integer"):
        find_frontiers(np.zeros((5, 5)), ORIGIN, RES)
    with pytest.raises(ValueError, match="resolution"):
        find_frontiers(np.zeros((5, 5), np.int8), ORIGIN, 0.0)
    with pytest.raises(ValueError, match="overlap"):
        find_frontiers(np.zeros((5, 5), np.int8), ORIGIN, RES, free_threshold=5)
    with pytest.raises(ValueError, match="clearance"):
        find_frontiers(np.zeros((5, 5), np.int8), ORIGIN, RES, clearance=-1)


# ------------------------------------------------------------------ scoring

def test_score_prefers_near_then_long_frontiers_and_rejects_unreachable_ones():
    g = room()
    g[10:20, 30] = FREE                                   # right door (near the robot)
    g[35, 6:28] = FREE                                    # long top door
    fs = find_frontiers(g, ORIGIN, RES, clearance=0.1)
    right = next(f for f in fs if f.cells[0, 0] == 31)
    top = next(f for f in fs if f is not right)
    robot = xy(27, 14)
    assert best_frontier(fs, robot) is right
    assert best_frontier(fs, robot, FrontierWeights(distance=1.0, size=10.0)) is top
    d = math.hypot(right.goal[0] - robot[0], right.goal[1] - robot[1])
    assert frontier_score(right, robot) == pytest.approx(d - 0.25 * right.size_m)       # lower is better
    assert frontier_score(right, robot) < frontier_score(top, robot)
    assert frontier_score(right, robot, path_length=2.0) == pytest.approx(2.0 - 0.25 * right.size_m)
    assert frontier_score(right, robot, path_length=math.inf) == math.inf
    assert best_frontier([], robot) is None


def test_a_frontier_gets_another_view_point_once_the_nearest_was_tried():
    g = room()
    g[10:20, 30] = FREE                                   # a door in the right wall
    frontiers = find_frontiers(g, ORIGIN, RES)
    robot = xy(10, 15)
    (view,) = reachable_goals(g, ORIGIN, RES, frontiers, robot, clearance=0.1)
    (other,) = reachable_goals(g, ORIGIN, RES, frontiers, robot, clearance=0.1,
                               avoid=[view.goal], avoid_radius=0.25)
    first, second = view.goal, other.goal
    # The next place, no nearer than the first.
    assert math.dist(second, first) > 0.25 and other.distance_m >= view.distance_m
    assert g[int((second[1] - ORIGIN[1]) / RES), int((second[0] - ORIGIN[0]) / RES)] == FREE
    # Nothing left within max_distance of the frontier: no goal for it.
    assert reachable_goals(g, ORIGIN, RES, frontiers, robot, clearance=0.1, max_distance=0.5,
                           avoid=[first], avoid_radius=1.0) == []


def _cell_of(p):
    return int((p[0] - ORIGIN[0]) / RES), int((p[1] - ORIGIN[1]) / RES)


def test_a_frontier_behind_a_wall_gets_no_view_point_on_the_robots_side():
    # Maze event, 6 x 6 maze, seed 3: free cells seen beyond a thin wall (through an opening
    # further along, at a grazing angle) make a frontier on the wall's far side. The reachable
    # cell nearest to it is on the robot's side, against the wall, from where nothing of it can
    # be seen; two such useless views gave it up. A view point must have a cell of it in view.
    g = room()
    g[10:20, 31] = FREE                                   # seen beyond the right wall (col 30)
    g[20:28, 4] = FREE                                    # a door in the left wall
    frontiers = find_frontiers(g, ORIGIN, RES)
    behind, door = sorted(frontiers, key=lambda f: -f.centroid[0])
    assert behind.cells[:, 0].min() >= 31 and door.cells[:, 0].max() <= 4
    views = reachable_goals(g, ORIGIN, RES, frontiers, xy(15, 15), clearance=0.1)
    assert [v.frontier for v in views] == [door]          # none for the frontier behind the wall
    (view,) = views
    ix, iy = _cell_of(view.goal)
    assert g[iy, ix] == FREE and ix < 10                  # in the room, before the door
    # Its cells in view: cells of the door's frontier, each with free cells all the way.
    assert len(view.seen) and {tuple(c) for c in view.seen} <= {tuple(c) for c in door.cells}
    for cx, cy in view.seen:
        for t in np.linspace(0.0, 1.0, 200)[:-1]:
            px, py = ix + 0.5 + t * (cx - ix), iy + 0.5 + t * (cy - iy)
            assert g[int(py), int(px)] == FREE or (int(px), int(py)) == (cx, cy)


def test_the_cells_in_view_from_a_view_point_leave_out_the_part_of_its_frontier_round_a_wall():
    # Maze event, 5 x 5 maze, seed 5: a frontier runs along an inner wall not yet mapped (its
    # cells unknown, free on both sides) and on, round the wall's end, into a corridor. Its
    # nearest view point is on the wall's left, from where the corridor's part is hidden by the
    # corridor's own wall; only the part in view counts as shown by standing there.
    g = np.zeros((45, 50), np.int8)
    g[4, 14:41] = WALL                                    # bottom
    g[5:35, 30:40] = FREE                                 # the right corridor, cols 30..39
    g[5:35, 40] = WALL
    g[35, 28:41] = WALL                                   # top
    g[5:25, 15:29] = FREE                                 # the room left of the inner wall
    g[5:25, 14] = WALL
    g[25, 14:29] = WALL                                   # the room's top: the corridor's bottom wall
    g[5:15, 29] = WALL                                    # the inner wall's mapped part ...
    g[5:11, 29] = FREE                                    # ... with a way through at the bottom
    # col 29 rows 15..24: the wall not yet mapped; rows 25..34: the corridor seen from the right.
    (f,) = find_frontiers(g, ORIGIN, RES)
    assert sorted(map(tuple, f.cells)) == [(29, r) for r in range(15, 35)]
    (view,) = reachable_goals(g, ORIGIN, RES, [f], xy(35, 10), clearance=0.1)
    ix, iy = _cell_of(view.goal)
    assert ix < 29 and view.distance_m == pytest.approx(3 * RES)   # left of the wall, 3 cells off
    rows = sorted(int(r) for _, r in view.seen)
    assert rows[0] == 15 and rows[-1] <= 25               # the wall's part, not the corridor's
    # From the right corridor beside the wall's end, the corridor's part is in view.
    (right,) = reachable_goals(g, ORIGIN, RES, [f], xy(35, 10), clearance=0.1,
                               avoid=[xy(c, r) for c in range(15, 40) for r in range(5, 25)], avoid_radius=0.01)
    assert _cell_of(right.goal)[0] > 29 and max(int(r) for _, r in right.seen) > 25


def test_hidden_area_tells_a_box_seen_through_its_opening_from_an_open_door():
    g = room()
    g[10:20, 30] = FREE                                   # a door: the unknown world beyond
    g[24:30, 10:18] = WALL                                # a box, 8 x 6 cells, open on its top side
    g[25:29, 11:17] = 0                                   # its inside never seen ...
    g[24, 11:17] = FREE                                   # ... but for its opening (row 24)
    g[23, 11:17] = FREE
    frontiers = find_frontiers(g, ORIGIN, RES, min_length=0.2)
    areas = {tuple(np.round(f.centroid, 2)): a for f, a in zip(frontiers, hidden_area(g, RES, frontiers))}
    door, box = sorted(areas, key=lambda c: -c[0])       # the door is the right-most
    assert areas[door] == math.inf
    assert areas[box] == pytest.approx(4 * 6 * RES ** 2)


def test_explored_fraction():
    truth = np.zeros((10, 10), bool)
    truth[2:8, 2:8] = True                                # 36 free cells
    cells = np.zeros((10, 10), np.int8)
    assert explored_fraction(cells, truth) == 0.0
    cells[2:5, 2:8] = FREE                                # 18 known
    cells[0, 0] = WALL                                    # known but not in the truth: no effect
    assert explored_fraction(cells, truth) == pytest.approx(0.5)
    cells[2:8, 2:8] = WALL                                # seen as anything counts
    assert explored_fraction(cells, truth) == 1.0
    with pytest.raises(ValueError):
        explored_fraction(cells, truth[:5])


# ------------------------------------------------------------------ speed (printed, not asserted)

def _median_ms(fn, repeats=15):
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def test_speed_on_the_course_grid(capsys):
    # Course grid: 800 x 800 cells of 0.025 m. (1) a maze-sized known area (3 x 3 m) with 4 doors;
    # (2) worst case: free space over the whole grid, half of it known, with scattered walls.
    maze = np.zeros((800, 800), np.int8)
    maze[400:520, 400:520] = WALL
    maze[401:519, 401:519] = FREE
    for i, r in enumerate(range(424, 520, 24)):          # a serpentine of 0.6 m corridors
        if i % 2 == 0:
            maze[r, 401:490] = WALL
        else:
            maze[r, 430:519] = WALL
    maze[440:470, 519] = FREE
    maze[519, 420:450] = FREE
    rng = np.random.default_rng(1)
    full = np.full((800, 800), FREE, np.int8)
    full[:, 400:] = 0
    for r, c in rng.integers(0, 790, size=(300, 2)):
        full[r:r + 8, c:c + 2] = WALL
    fs_maze = find_frontiers(maze, (-10.0, -10.0), 0.025, clearance=0.1, robot_xy=(1.5, 1.5))
    fs_full = find_frontiers(full, (-10.0, -10.0), 0.025, clearance=0.1, robot_xy=(-5.0, 0.0))
    assert len(fs_maze) == 2 and all(f.goal is not None for f in fs_maze)
    assert fs_full
    t_maze = _median_ms(lambda: find_frontiers(maze, (-10.0, -10.0), 0.025, clearance=0.1, robot_xy=(1.5, 1.5)))
    t_full = _median_ms(lambda: find_frontiers(full, (-10.0, -10.0), 0.025, clearance=0.1, robot_xy=(-5.0, 0.0)))
    t_bare = _median_ms(lambda: find_frontiers(full, (-10.0, -10.0), 0.025))
    with capsys.disabled():
        print(f"\nfind_frontiers on 800x800: maze-sized known area {t_maze:.2f} ms; "
              f"whole grid free/half known {t_full:.2f} ms with clearance + reachability, "
              f"{t_bare:.2f} ms without ({len(fs_full)} frontiers)")


def test_goals_and_hidden_areas_of_a_map_inside_much_unknown_are_those_of_the_map_alone():
    # reachable_goals and hidden_area work on the known part of the map only.
    g = room()
    g[10:20, 30] = FREE
    g[24:30, 10:18] = WALL
    g[25:29, 11:17] = 0
    g[23:25, 11:17] = FREE
    big = np.zeros((300, 260), np.int8)
    big[100:140, 120:180] = g
    big_origin = (ORIGIN[0] - 120 * RES, ORIGIN[1] - 100 * RES)
    robot = xy(10, 15)
    small_f = find_frontiers(g, ORIGIN, RES, min_length=0.2)
    big_f = find_frontiers(big, big_origin, RES, min_length=0.2)
    small = reachable_goals(g, ORIGIN, RES, small_f, robot, clearance=0.1, avoid=[robot], avoid_radius=0.2)
    large = reachable_goals(big, big_origin, RES, big_f, robot, clearance=0.1, avoid=[robot], avoid_radius=0.2)
    assert [(np.round(v.goal, 9).tolist(), v.distance_m, v.seen.tolist()) for v in large] == \
        [(np.round(v.goal, 9).tolist(), v.distance_m, (v.seen + (120, 100)).tolist()) for v in small]
    assert hidden_area(big, RES, big_f) == hidden_area(g, RES, small_f)

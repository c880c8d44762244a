"""End to end in a real browser: a live sim mission with --view, and a recorded run's timeline;
what the page draws of the lidar scan lies on the true walls when the estimate is accurate.

Headless Chromium driven by Playwright; skipped, with the reason, where no Chromium is found.
Screenshots go to $BOTLAB_SCREENSHOTS (else a temporary folder)."""

from __future__ import annotations

import json
import time

import cv2
import numpy as np

from tests.conftest import EXACT_LIDAR
from tests.walls import distance_to_edges, square_edges

from .conftest import MAZE

#: How far [m] a scan point drawn from an accurate estimate may lie from its wall (issue 18).
ON_THE_WALL_M = 0.03
#: Only these layers are on while the scan is read back from the page (crates are in the geometry).
SCAN_CHECK_LAYERS = {"walls", "scan"}


def botlab_state(page, expr: str):
    return page.evaluate(f"(() => {{ const B = window.botlab; return {expr}; }})()")


def drawn_scan(page) -> tuple[np.ndarray, float]:
    """The scan as the page drew it, read from a screenshot of its canvas (the other layers and
    the overlays hidden): the world points [m] of its pixels, projected back through the page's
    view (B.view: the world point at the canvas centre, pixels per metre, y up), and the scale."""
    boxes = page.locator("#layers input")
    for i in range(boxes.count()):
        boxes.nth(i).set_checked(boxes.nth(i).get_attribute("data-layer") in SCAN_CHECK_LAYERS)
    page.evaluate("document.getElementById('layers').style.visibility = 'hidden';"
                  "document.getElementById('legend').style.visibility = 'hidden';")
    page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")     # drawn
    shot = cv2.imdecode(np.frombuffer(page.screenshot(), np.uint8), cv2.IMREAD_COLOR)       # the viewport
    view = botlab_state(page, "(() => { const c = document.getElementById('canvas'), r = c.getBoundingClientRect();"
                              " return {...B.view, w: c.clientWidth, h: c.clientHeight, left: r.left, top: r.top,"
                              " dpr: window.devicePixelRatio}; })()")
    page.evaluate("document.getElementById('layers').style.visibility = '';"
                  "document.getElementById('legend').style.visibility = '';")
    for i in range(boxes.count()):
        boxes.nth(i).set_checked(True)
    assert view["dpr"] == 1
    top, left = int(np.floor(view["top"])), int(np.floor(view["left"]))
    shot = shot[top:int(np.ceil(view["top"] + view["h"])), left:int(np.ceil(view["left"] + view["w"]))]
    b, g, r = (shot[..., k].astype(int) for k in range(3))
    scan = (r >= 240) & (g >= 95) & (g <= 130) & (b >= 45) & (b <= 90)      # rgba(255,87,34,.85), fully covered
    v, u = np.nonzero(scan)
    # Pixel centres in the canvas's own coordinates (its box may start at a fraction of a pixel).
    cu, cv = u + left + 0.5 - view["left"], v + top + 0.5 - view["top"]
    x = view["cx"] + (cu - view["w"] / 2) / view["scale"]
    y = view["cy"] - (cv - view["h"] / 2) / view["scale"]
    return np.column_stack([x, y]), view["scale"]


def assert_scan_on_the_walls(page, frame: dict, info: dict, where: str) -> None:
    """The page's scan of `frame` lies within ON_THE_WALL_M of the true walls and crates."""
    edges = np.vstack([np.asarray(info["world"]["edges"], dtype=np.float64).reshape(-1, 4)]
                      + [square_edges(c["x"], c["y"], c["th"], c["size"]) for c in frame["true_crates"]])
    points, scale = drawn_scan(page)
    assert len(points) > 40, f"{where}: too little scan drawn ({len(points)} pixels)"
    d = distance_to_edges(points, edges)
    # A drawn point is a 3 px square: its covered pixels lie within 1.5 px of the point.
    assert d.max() < ON_THE_WALL_M + 1.5 / scale, f"{where}: a scan pixel {d.max():.3f} m off the walls"


def test_live_view_shows_the_run_pauses_it_and_its_emergency_stop_stops_the_robot(page, background, tmp_path, shots):
    out = tmp_path / "live"
    exact = [arg for key, value in EXACT_LIDAR.items() for arg in ("--set", f"robot.lidar.{key}={value}")]
    run = background("run", str(MAZE), "--view", "--view-port", "0", "--view-paused", "--timeout", "200",
                     "--out", str(out), *exact)
    page.goto(run.url())
    page.wait_for_function("window.botlab.info && window.botlab.info.tree.length > 5 && window.botlab.frame")
    assert page.inner_text("#status") == "PAUSED"
    assert page.locator("#tree .node").count() == len(botlab_state(page, "B.info.tree"))
    first = botlab_state(page, "B.frame.tick")
    time.sleep(0.3)
    assert botlab_state(page, "B.frame.tick") == first          # started paused: nothing ticks

    page.click("#btn-resume")
    # The map arrives and grows, and the tree moves on: FirstScans (a 1 s wait) succeeds.
    page.wait_for_function("window.botlab.mapLoaded && window.botlab.frame.tick > 150")
    page.wait_for_selector("#tree .node[data-path='MazeExplore/Mission/FirstScans'][data-status='S']")
    maps = botlab_state(page, "B.mapVersion")
    page.wait_for_function(f"window.botlab.mapVersion > {maps}")
    assert botlab_state(page, "B.frame.est !== null && B.frame.true !== null && B.frame.scan.pts.length > 20")
    assert botlab_state(page, "B.frame.particles.length") > 50 and botlab_state(page, "B.frame.cov") is not None

    page.click("#btn-pause")
    page.wait_for_function("document.getElementById('status').textContent === 'PAUSED'")
    page.wait_for_function("window.botlab.frame.run.paused")       # the loop itself is holding
    paused_t, paused_tick = page.inner_text("#time"), botlab_state(page, "B.frame.tick")
    time.sleep(0.6)
    assert page.inner_text("#time") == paused_t and botlab_state(page, "B.frame.tick") == paused_tick
    page.click("#btn-step")
    page.wait_for_function(f"window.botlab.frame.tick === {paused_tick + 1}")
    page.screenshot(path=str(shots / "viewer_live_paused.png"))
    # The scan the page draws sits on the walls: the estimate is accurate, and so is the picture.
    frame = botlab_state(page, "B.frame")
    assert np.hypot(frame["est"][0] - frame["true"][0], frame["est"][1] - frame["true"][1]) < 0.01
    assert_scan_on_the_walls(page, frame, botlab_state(page, "B.info"), f"live tick {frame['tick']}")

    page.click("#btn-resume")
    page.wait_for_function("window.botlab.frame.tick > %d && window.botlab.frame.vel && "
                           "Math.max(Math.abs(window.botlab.frame.vel[0]), Math.abs(window.botlab.frame.vel[1])) > 0.05"
                           % (paused_tick + 10))
    page.click("#btn-estop")
    page.wait_for_function("window.botlab.frame.run && window.botlab.frame.run.ended")
    final = botlab_state(page, "B.frame")
    assert final["run"]["status"] == "STOPPED" and final["run"]["estop"]
    assert abs(final["vel"][0]) < 0.005 and abs(final["vel"][1]) < 0.01        # at rest
    assert page.inner_text("#status") == "STOPPED"
    page.screenshot(path=str(shots / "viewer_live_estop.png"))
    assert run.wait(timeout=30) == 1                                           # the mission did not succeed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "STOPPED" and summary["reason"] == "emergency stop (viewer)"
    assert summary["sim_time_s"] < 100
    assert page.errors == []


def test_replay_scrubs_the_timeline_and_jumps_to_a_nodes_status_changes(page, background, recorded_run, shots):
    view = background("view", str(recorded_run), "--port", "0")
    page.goto(view.url())
    page.wait_for_function("window.botlab.info && window.botlab.frame")
    info = botlab_state(page, "B.info")
    assert info["mode"] == "replay" and info["last_tick"] > 500
    assert not page.locator("#live-controls").is_visible() and page.locator("#scrub").is_visible()

    # Scrub: the world, the tree and the blackboard follow the slider.
    target = info["last_tick"] * 2 // 3
    page.eval_on_selector("#scrub", f"el => {{ el.value = {target}; el.dispatchEvent(new Event('input')); }}")
    page.wait_for_function(f"window.botlab.frame.tick === {target} && window.botlab.mapLoaded")
    assert page.inner_text("#tick") == str(target)
    late = botlab_state(page, "B.frame")
    assert late["est"] and late["true"] and late["path"] and late["map"]
    page.eval_on_selector("#scrub", "el => { el.value = 30; el.dispatchEvent(new Event('input')); }")
    page.wait_for_function("window.botlab.frame.tick === 30")
    early = botlab_state(page, "B.frame")
    assert early["t"] < late["t"] and early["true"] != late["true"]
    assert early["nodes"]["MazeExplore/Mission/FirstScans"][0] == "R"
    assert late["nodes"]["MazeExplore/Mission/FirstScans"][0] == "S"

    # A node's status changes: listed, and a click jumps there.
    path = "MazeExplore/Mission/Explore/repeat/ExploreStep/TryFrontier/GoToFrontier/follow_plan"
    page.click(f"#tree .node[data-path='{path}']")
    page.wait_for_function("document.querySelectorAll('#node-changes li').length >= 2")
    change = page.locator("#node-changes li").nth(1)
    tick = int(change.get_attribute("data-tick"))
    change.click()
    page.wait_for_function(f"window.botlab.frame.tick === {tick}")
    page.click("#btn-next-change")
    page.wait_for_function(f"window.botlab.frame.tick > {tick}")
    page.click("#btn-prev-change")
    page.wait_for_function(f"window.botlab.frame.tick === {tick}")
    assert page.locator("#bb tr").count() > 5
    page.screenshot(path=str(shots / "viewer_replay.png"))
    assert page.errors == []


def test_the_replayed_scan_lies_on_the_walls_while_the_robot_turns(page, background, accurate_run, shots):
    """Every recorded scan of a run with an accurate estimate, as `botlab view` draws it, within
    3 cm of the true walls, also while the robot turns at 1 rad/s (the scan used to be drawn
    from one pose, smeared by as much as it turned in a revolution: up to 0.2 m off)."""
    view = background("view", str(accurate_run), "--port", "0")
    page.goto(view.url())
    page.wait_for_function("window.botlab.info && window.botlab.frame")
    info = botlab_state(page, "B.info")
    turns = []
    for tick in range(51, info["last_tick"] + 1, 50):             # the ticks a scan is recorded at
        page.eval_on_selector("#scrub", f"el => {{ el.value = {tick}; el.dispatchEvent(new Event('input')); }}")
        page.wait_for_function(f"window.botlab.frame.tick === {tick}")
        frame = botlab_state(page, "B.frame")
        assert frame["scan"]["pts"], f"tick {tick}: no scan recorded"
        assert np.hypot(frame["est"][0] - frame["true"][0], frame["est"][1] - frame["true"][1]) < 0.01
        assert_scan_on_the_walls(page, frame, info, f"replay tick {tick}")
        turns.append(abs(frame["vel"][1]))
        if tick == 451:
            page.screenshot(path=str(shots / "viewer_replay_scan.png"))
    assert len(turns) >= 9 and max(turns) > 0.8                    # turning as fast as the mission does
    assert page.errors == []

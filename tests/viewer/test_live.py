"""The live viewer without a browser: frames, pause/step/resume, emergency stop, and pages that
misbehave (disconnect mid-run, never read) without disturbing the mission."""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time

import pytest

aiohttp = pytest.importorskip("aiohttp")

from botlab.behaviors.mission import load_mission
from botlab.behaviors.runner import run_mission
from botlab.behaviors.viewer.live import LiveViewer

from .conftest import MAZE

SIM_S = 6.0          # seconds of sim time per run: the map, a plan, the first drive


@pytest.fixture(scope="module")
def mission():
    return load_mission(MAZE)


def run_driven(mission, out, viewer, drive):
    """Run the mission here (py_trees' setup wants the main thread) with `viewer` attached,
    while `drive(viewer)` plays the page on a thread; the drive's failure fails the test (and
    resumes the run, which would otherwise wait for ever)."""
    failed = []

    def target():
        try:
            wait_for(lambda: viewer.run is not None, what="the run to start")
            drive(viewer)
        except BaseException as e:      # noqa: BLE001 - re-raised below, on the test's thread
            failed.append(e)
            viewer.control.resume()

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    summary = run_mission(mission, out, timeout=SIM_S, view=False, observers=[viewer])
    thread.join(timeout=30)
    if failed:
        raise failed[0]
    assert not thread.is_alive(), "the page stand-in did not finish"
    return summary


def post(viewer, cmd):
    import urllib.request
    req = urllib.request.Request(viewer.url + f"api/control/{cmd}", method="POST", data=b"")
    with urllib.request.urlopen(req, timeout=5) as r:
        return json.loads(r.read())


def frame(viewer):
    import urllib.request
    with urllib.request.urlopen(viewer.url + "api/frame", timeout=5) as r:
        return json.loads(r.read())


def wait_for(predicate, timeout=15.0, what="condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


async def read_frames(url: str, n: int, abort: bool, on_hello=None):
    """Connect, read `n` frames, then leave: abruptly (transport torn down) or politely.
    `on_hello()` is called once the server has greeted the page."""
    frames, hello = [], None
    session = aiohttp.ClientSession()
    ws = await session.ws_connect(url.replace("http", "ws", 1) + "ws")
    try:
        while len(frames) < n:
            msg = json.loads((await ws.receive(timeout=10)).data)
            if msg["type"] == "hello":
                hello = msg
                if on_hello is not None:
                    on_hello()
            elif msg["type"] == "frame":
                frames.append(msg)
    finally:
        if abort:
            ws._response.connection.transport.abort()      # the browser tab killed
        else:
            await ws.close()
        await session.close()
    return hello, frames


def test_a_page_that_comes_and_goes_leaves_the_mission_exactly_as_without_one(mission, tmp_path):
    plain = run_mission(mission, tmp_path / "plain", timeout=SIM_S, view=False)
    seen = {}

    def drive(viewer):
        asyncio.run(read_frames(viewer.url, 1, abort=True))                 # one page, torn down at once
        # Another, there when the run resumes (so the run cannot end before it connects) and
        # torn down mid-run.
        seen["hello"], seen["frames"] = asyncio.run(read_frames(viewer.url, 5, abort=True,
                                                                on_hello=lambda: post(viewer, "resume")))

    # Frames at up to 200 a second: the 6 s of sim run in well under a second of wall time, and
    # the page must have its 5 frames before the run ends.
    with LiveViewer(port=0, paused=True, rate_hz=200.0) as viewer:
        viewed = run_driven(mission, tmp_path / "viewed", viewer, drive)
    hello, frames = seen["hello"], seen["frames"]
    assert hello["mode"] == "live" and len(hello["tree"]) == len(frames[-1]["nodes"])
    assert frames[-1]["tick"] > frames[0]["tick"]
    for key in ("ticks", "sim_time_s", "final_pose", "true_pose", "status"):
        assert viewed[key] == plain[key], key
    assert trace_without_feedback(tmp_path / "viewed") == trace_without_feedback(tmp_path / "plain")


def trace_without_feedback(run_dir):
    """The trace's lines less the node feedback (the planner's reports its wall time)."""
    lines = [json.loads(t) for t in (run_dir / "trace.jsonl").read_text().splitlines()]
    for line in lines:
        line.get("view", {}).pop("fb", None)
    return lines


def test_a_page_that_never_reads_is_skipped_not_waited_for(mission, tmp_path):
    sockets = []

    def drive(viewer):
        host, port = viewer.url.split("//")[1].rstrip("/").split(":")
        stuck = socket.create_connection((host, int(port)))
        stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stuck.sendall(f"GET /ws HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                      "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n".encode())
        sockets.append(stuck)
        wait_for(lambda: viewer.server.watchers == 1, what="the stuck page to connect")
        post(viewer, "resume")

    with LiveViewer(port=0, paused=True) as viewer:
        summary = run_driven(mission, tmp_path / "run", viewer, drive)
        assert viewer.server.frames_published >= 3
        assert viewer.server.watchers == 1                   # still connected, never read
    sockets[0].close()
    assert summary["sim_time_s"] >= SIM_S


def test_a_slow_page_gets_the_newest_frame_and_skips_the_rest():
    """The tick loop never waits for a page: the page here holds its first acknowledgement until
    all 200 frames are published; then it is sent the newest and never the ones in between
    (at most ACK_WINDOW unacknowledged frames, then the newest)."""
    from botlab.behaviors.viewer.server import ACK_WINDOW, ViewerServer

    class Source:
        def info(self):
            return {"mode": "live", "tree": []}

    release, acked = threading.Event(), []

    async def slow_page(url, got):
        async with aiohttp.ClientSession() as session:
            async with session.ws_connect(url.replace("http", "ws", 1) + "ws?ack=1") as ws:
                while True:
                    msg = json.loads((await ws.receive(timeout=30)).data)
                    if msg["type"] == "frame":
                        got.append(msg["tick"])
                        if msg["tick"] == 199:
                            return
                        while not release.is_set():          # a page that draws very slowly ...
                            await asyncio.sleep(0.01)
                        await ws.send_str(json.dumps({"ack": msg["tick"]}))     # ... then says so
                        acked.append(msg["tick"])

    with ViewerServer(port=0).start(Source()) as server:
        got = []
        page = threading.Thread(target=lambda: asyncio.run(slow_page(server.url, got)), daemon=True)
        page.start()
        wait_for(lambda: server.watchers == 1, what="the page")
        for tick in range(200):                             # the tick loop: never waits
            server.publish({"tick": tick, "t": tick * 0.02, "big": "x" * 20000})
            time.sleep(0.002)
        assert server.frames_published == 200 and acked == []   # all handed over, none acknowledged
        release.set()
        page.join(timeout=30)
    assert not page.is_alive() and got[-1] == 199 and got == sorted(got)
    assert len(got) <= ACK_WINDOW + 1


def test_pause_holds_sim_time_step_moves_one_tick_resume_runs_on(mission, tmp_path):
    def drive(viewer):
        wait_for(lambda: viewer.server.latest, what="the first frame")
        held = frame(viewer)
        time.sleep(0.3)
        assert frame(viewer)["tick"] == held["tick"] == 0 and held["run"]["paused"]
        assert post(viewer, "step") == {"paused": True, "estop": False}
        wait_for(lambda: frame(viewer)["tick"] == 1, what="one tick")
        time.sleep(0.2)
        assert frame(viewer)["tick"] == 1
        post(viewer, "resume")
        wait_for(lambda: frame(viewer)["tick"] > 50, what="the run to go on")
        post(viewer, "pause")
        wait_for(lambda: frame(viewer)["run"]["paused"], what="the pause")
        t = frame(viewer)["t"]
        time.sleep(0.4)
        assert frame(viewer)["t"] == t
        post(viewer, "resume")

    with LiveViewer(port=0, paused=True) as viewer:
        summary = run_driven(mission, tmp_path / "run", viewer, drive)
    assert summary["status"] == "TIMEOUT" and summary["sim_time_s"] >= SIM_S       # ran to its time limit


def test_emergency_stop_stops_the_robot_at_once_and_ends_the_run_stopped(mission, tmp_path):
    def drive(viewer):
        wait_for(lambda: viewer.tick > 120, what="the robot to drive")
        post(viewer, "estop")

    with LiveViewer(port=0) as viewer:
        summary = run_driven(mission, tmp_path / "run", viewer, drive)
        ended = wait_for(lambda: (lambda f: f["run"]["ended"] and f)(json.loads(viewer.server.latest)),
                         what="the last frame")          # handed to the server's thread, taken there
        robot = viewer.run.robot
    assert summary["status"] == "STOPPED" and summary["reason"] == "emergency stop (viewer)"
    assert summary["sim_time_s"] < SIM_S
    assert ended["run"]["ended"] and ended["run"]["status"] == "STOPPED"
    assert abs(ended["vel"][0]) < 0.005 and abs(ended["vel"][1]) < 0.01
    assert not robot.connected


def test_commands_from_another_origin_are_refused(tmp_path):
    import urllib.error
    import urllib.request
    with LiveViewer(port=0) as viewer:
        req = urllib.request.Request(viewer.url + "api/control/estop", method="POST", data=b"",
                                     headers={"Origin": "http://evil.example"})
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(req, timeout=5)
        assert e.value.code == 403
        port = viewer.url.rstrip("/").rsplit(":", 1)[1]            # a DNS-rebinding page: its own host name
        req = urllib.request.Request(viewer.url + "api/control/estop", method="POST", data=b"",
                                     headers={"Host": f"evil.example:{port}", "Origin": f"http://evil.example:{port}"})
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(req, timeout=5)
        assert e.value.code == 421                                  # not this machine's name: misdirected
        here = viewer.url.removeprefix("http://").rstrip("/")
        req = urllib.request.Request(viewer.url + "api/control/estop", method="POST", data=b"",
                                     headers={"Origin": f"https://{here}"})     # another scheme: another origin
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(req, timeout=5)
        assert e.value.code == 403
        assert not viewer.control.estopped
        assert post(viewer, "pause") == {"paused": True, "estop": False}        # the page's own: accepted


def test_reads_addressed_to_another_host_name_are_refused(tmp_path):
    # A DNS-rebinding page may read what it can reach: nothing of the run goes to another host name.
    import urllib.error
    import urllib.request
    with LiveViewer(port=0) as viewer:
        port = viewer.url.rstrip("/").rsplit(":", 1)[1]
        for path in ("", "api/info", "api/frame", "static/viewer.js"):
            req = urllib.request.Request(viewer.url + path, headers={"Host": f"evil.example:{port}"})
            with pytest.raises(urllib.error.HTTPError) as e:
                urllib.request.urlopen(req, timeout=5)
            assert e.value.code == 421, path
        for host in (f"localhost:{port}", f"127.0.0.1:{port}"):
            req = urllib.request.Request(viewer.url + "api/info", headers={"Host": host})
            with urllib.request.urlopen(req, timeout=5) as r:
                assert r.status == 200


def test_the_page_and_its_files_are_served(tmp_path):
    import urllib.request
    with LiveViewer(port=0) as viewer:
        for path, kind in (("", "text/html"), ("static/viewer.js", "javascript"), ("static/viewer.css", "text/css")):
            with urllib.request.urlopen(viewer.url + path, timeout=5) as r:
                assert kind in r.headers["Content-Type"] and len(r.read()) > 500

"""`botlab bench viewer`: what the live viewer costs a mission's sim speed.

The same mission (default missions/maze_explore.yaml: SLAM map, particles, plans, frontiers),
for `--duration` seconds of sim time, without a viewer and with `--view` and a client connected
that takes every frame it is sent and fetches each new map and camera picture, as the page does.
The runs alternate (`repeats` each, the fastest of each kind counts) so that a machine
getting busier does not favour one side. Sim speed = sim seconds / wall seconds; the ratio is
with / without; the target (`overhead`) is an overhead (1 - ratio) under 10 %. The command exits
1 when it is missed (`--target overhead=0.2` replaces the threshold).
"""

from __future__ import annotations

import asyncio
import json
import tempfile
import threading
import time
from pathlib import Path

from ..bench.targets import Target, judge, report, resolve, verdict

TARGET_OVERHEAD = 0.10
TARGETS = (
    Target("overhead", TARGET_OVERHEAD, "<", "",
           "1 - sim speed with --view and a client / without, sim seconds per wall second, fastest run of each"),
)
DEFAULT_MISSION = Path(__file__).resolve().parents[2] / "missions" / "maze_explore.yaml"


class BenchClient:
    """A page stand-in on its own thread: reads every frame, fetches new maps and pictures."""

    def __init__(self, url: str):
        self.url = url.rstrip("/")
        self.frames = self.maps = self.pictures = self.bytes = 0
        self.hello = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()), name="bench-client", daemon=True)

    def __enter__(self):
        self._thread.start()
        if not self.hello.wait(10.0):
            raise RuntimeError(f"bench client: no hello from {self.url}")
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=10.0)

    async def _main(self) -> None:
        import aiohttp
        async with aiohttp.ClientSession() as session:
            async with session.ws_connect(self.url.replace("http", "ws", 1) + "/ws?ack=1") as ws:
                seen_map = seen_cam = None
                while not self._stop.is_set():
                    try:
                        msg = await ws.receive(timeout=0.2)
                    except asyncio.TimeoutError:
                        continue
                    if msg.type != aiohttp.WSMsgType.TEXT:
                        break
                    self.bytes += len(msg.data)
                    data = json.loads(msg.data)
                    if data.get("type") == "hello":
                        self.hello.set()
                    if data.get("type") != "frame":
                        continue
                    self.frames += 1
                    await ws.send_str(json.dumps({"ack": data["tick"]}))      # as the page does, once drawn
                    m, c = data.get("map"), data.get("camera")
                    if m and m["url"] != seen_map:
                        seen_map = m["url"]
                        async with session.get(self.url + m["url"]) as r:
                            self.bytes += len(await r.read())
                        self.maps += 1
                    if c and c["url"] != seen_cam:
                        seen_cam = c["url"]
                        async with session.get(self.url + c["url"]) as r:
                            self.bytes += len(await r.read())
                        self.pictures += 1


def bench_viewer(mission_path: str | Path | None = None, duration: float = 60.0, repeats: int = 2,
                 targets: dict | None = None) -> dict:
    """Sim speed of the mission without and with the viewer; the figures and the judged target."""
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    from .live import LiveViewer
    wanted = resolve(TARGETS, targets)

    path = Path(mission_path) if mission_path else DEFAULT_MISSION
    mission = load_mission(path)
    plain, viewed, client_stats = [], [], {}
    with tempfile.TemporaryDirectory() as tmp:
        run_mission(mission, Path(tmp) / "warm", timeout=1.0, view=False)          # imports, compiled kernels
        for i in range(repeats):
            t0 = time.perf_counter()
            s = run_mission(mission, Path(tmp) / f"plain{i}", timeout=duration, view=False)
            plain.append((time.perf_counter() - t0, s["sim_time_s"]))
            with LiveViewer(port=0) as viewer, BenchClient(viewer.url) as client:
                t0 = time.perf_counter()
                s = run_mission(mission, Path(tmp) / f"viewed{i}", timeout=duration, view=False, observers=[viewer])
                viewed.append((time.perf_counter() - t0, s["sim_time_s"]))
                time.sleep(0.2)
                client_stats = {"frames_received": client.frames, "maps_fetched": client.maps,
                                "pictures_fetched": client.pictures, "bytes_received": client.bytes,
                                "frames_published": viewer.server.frames_published}
    wall_plain, sim_plain = min(plain)
    wall_view, sim_view = min(viewed)
    speed_plain, speed_view = sim_plain / wall_plain, sim_view / wall_view
    ratio = speed_view / speed_plain
    figures = {"overhead": 1.0 - ratio}
    missed = judge(wanted, figures)
    return {"mission": mission.name, "file": str(path), "sim_time_s": sim_plain, "repeats": repeats,
            "without_view": {"wall_s": round(wall_plain, 3), "sim_speed": round(speed_plain, 2),
                             "walls_s": [round(w, 3) for w, _ in plain]},
            "with_view": {"wall_s": round(wall_view, 3), "sim_speed": round(speed_view, 2),
                          "walls_s": [round(w, 3) for w, _ in viewed], **client_stats,
                          "frames_per_s": round(client_stats.get("frames_received", 0) / wall_view, 1)},
            "ratio": round(ratio, 3), "overhead": round(1.0 - ratio, 3), **report(wanted, figures, missed)}


def format_bench_viewer(r: dict) -> str:
    a, b = r["without_view"], r["with_view"]
    return (f"bench viewer: {r['mission']}, {r['sim_time_s']:.1f} s of sim time, fastest of {r['repeats']}\n"
            f"  without --view: {a['wall_s']:.2f} s wall, sim speed {a['sim_speed']:.2f}x real time\n"
            f"  with --view and a client: {b['wall_s']:.2f} s wall, sim speed {b['sim_speed']:.2f}x real time "
            f"({b.get('frames_received', 0)} frames, {b['frames_per_s']}/s; {b.get('maps_fetched', 0)} maps, "
            f"{b.get('pictures_fetched', 0)} camera pictures; {b.get('bytes_received', 0) / 1e6:.2f} MB)\n"
            f"  ratio {r['ratio']:.3f}, overhead {100 * r['overhead']:.1f} % "
            f"(target < {100 * r['targets']['overhead']:g} %: {'met' if r['meets_targets'] else 'NOT met'})\n"
            + verdict(resolve(TARGETS, r["targets"]), r["missed"]))

"""The viewer's web server: aiohttp on a background thread with its own event loop.

It serves the static page (`static/`) and a small API over one *source*, either a live run
(`live.LiveSource`, frames pushed over a WebSocket) or a recorded one (`replay.RunReplay`,
frames fetched by tick):

    GET  /                  the page
    GET  /api/info          mode (live | replay), mission, world (walls, places), tree, ...
    GET  /ws[?ack=1]        live: {"type": "hello"}, then {"type": "frame"} messages, newest
                            only; the page sends {"cmd": "pause" | "resume" | "step" | "estop"};
                            {"type": "ended"} when the run ends. With ack=1 (the page) the client
                            sends {"ack": tick} when it has drawn a frame and is sent at most
                            ACK_WINDOW frames ahead of its acks, so a slow page skips frames
                            instead of queueing them; without, TCP's back-pressure alone.
    POST /api/control/CMD   the same commands without a WebSocket (scripts, curl)
    GET  /api/frame?tick=N  replay: the run at tick N (live: the newest frame)
    GET  /api/node?path=P   replay: node P's status changes
    GET  /api/map?file=F    the map picture (live: the newest; replay: a recorded one)
    GET  /api/camera        live: the newest camera picture (JPEG)

The tick loop never waits for the server: `publish()` hands a frame over (replacing one not yet
taken) and returns; encoding (JSON, PNG, JPEG) and sending happen on the server's thread. A
browser that goes away only ends its own connection. Commands that come from a page of another
origin are refused (a web page elsewhere must not be able to stop or pause the robot): the
Origin's scheme, host and port must be this server's. No request is answered whose `Host` is
not this machine's (a loopback name, the address it serves on, an IP address, this machine's
own name): a page of evil.example whose name was re-bound to this machine (DNS rebinding)
names its own host, and gets 421 Misdirected Request instead of the run.
"""

from __future__ import annotations

import asyncio
import errno
import ipaddress
import json
import logging
import socket
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

from aiohttp import WSMsgType, web

from .errors import ViewerError

STATIC = Path(__file__).parent / "static"
#: The files the page loads from /static/ (nothing else there is served).
STATIC_FILES = frozenset(p.name for p in STATIC.iterdir() if p.is_file())
#: Bytes a WebSocket may have queued before the server waits for the client (and so skips frames).
WS_WRITER_LIMIT = 64 * 1024
COMMANDS = ("pause", "resume", "step", "estop")
#: Frames a page that acknowledges (/ws?ack=1) may have unacknowledged.
ACK_WINDOW = 2
#: A client that polls /api/frame counts as watching for this long after each poll [s].
POLL_GRACE_S = 2.0


class _ClientErrorsQuiet(logging.Filter):
    """Drop aiohttp's report of a request it could not parse (a scanner, a page's junk): the
    client was answered 400 and the operator can do nothing about it, so no traceback on the
    terminal; the server's own errors (a 500) are still logged, with theirs."""

    def filter(self, record: logging.LogRecord) -> bool:
        from aiohttp.http_exceptions import HttpProcessingError
        exc = record.exc_info[1] if record.exc_info else None
        return not (isinstance(exc, HttpProcessingError) and 400 <= (exc.code or 400) < 500)


#: The logger of the viewer's HTTP server (aiohttp's `logger`), client errors filtered out.
SERVER_LOG = logging.getLogger("botlab.behaviors.viewer.http")
SERVER_LOG.addFilter(_ClientErrorsQuiet())


def is_loopback(host: str) -> bool:
    """Whether `host` is this machine only (127.0.0.0/8, ::1, localhost)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _cancel_pending(loop: asyncio.AbstractEventLoop) -> None:
    """Cancel and await what still runs on `loop` (a request handler whose client never finished
    its request): destroyed pending, each would print "Task was destroyed but it is pending!"."""
    pending = [t for t in asyncio.all_tasks(loop) if not t.done()]
    for task in pending:
        task.cancel()
    if pending:
        loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))


def _said(text: str, limit: int = 80) -> str:
    """What a client sent, fit to be echoed in an answer: at most `limit` characters, bytes that
    were not UTF-8 (decoded as surrogates) as backslash escapes (encoding them raised, a 500)."""
    return text[:limit].encode("utf-8", "backslashreplace").decode("utf-8")


def _hostname(host_header: str) -> str:
    """The name in a Host header ("localhost" of "localhost:8765"); "" for one that does not
    parse ("[::1" with no closing bracket)."""
    try:
        return urlparse(f"//{host_header}").hostname or ""
    except ValueError:
        return ""


class ViewerServer:
    """One web server for one source (module docstring). `start()` binds (ViewerError when it
    cannot), `close()` stops it; `url` is where it serves (with the real port when 0 was asked)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765):
        self.host, self.port = host, int(port)
        self.source = None
        self.loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._stopped: asyncio.Event | None = None
        self._clients: set = set()
        self._lock = threading.Lock()
        self._pending: tuple | None = None    # (frame dict, map crop, camera image) not yet taken
        self._scheduled = False
        self.latest: str | None = None       # the newest frame, JSON
        self.map_png: bytes | None = None
        self.map_meta: dict | None = None
        self.map_version = 0
        self.camera_jpeg: bytes | None = None
        self.camera_version = 0
        self.frames_published = 0
        self.frames_sent = 0
        self._polled = -POLL_GRACE_S             # when /api/frame was last asked for (monotonic)

    # --- lifecycle (any thread) ---------------------------------------------------------------
    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    @property
    def watchers(self) -> int:
        """Pages connected now (live), counting one that polled /api/frame in the last seconds."""
        polling = time.monotonic() - self._polled < POLL_GRACE_S
        return len(self._clients) + int(polling)

    def start(self, source=None) -> "ViewerServer":
        self.source = source
        ready = threading.Event()
        failure: list = []
        self._thread = threading.Thread(target=self._serve, args=(ready, failure), name="botlab-viewer", daemon=True)
        self._thread.start()
        if not ready.wait(15.0):
            raise ViewerError(f"viewer: the web server did not start on {self.host}:{self.port}")
        if failure:
            self._thread.join(timeout=5.0)
            e = failure[0]
            if isinstance(e, OSError) and e.errno == errno.EADDRINUSE:
                raise ViewerError(f"port {self.port} on {self.host} is in use (another viewer?); "
                                  "pick another port, or 0 for any free one")
            if isinstance(e, (OSError, socket.gaierror)):
                raise ViewerError(f"cannot serve on {self.host}:{self.port}: {e.strerror or e}")
            raise ViewerError(f"cannot serve on {self.host}:{self.port}: {e}")
        return self

    def close(self, drain_s: float = 0.5) -> None:
        """Stop serving (safe to call twice); first give pages up to `drain_s` to get the
        newest frame."""
        if self.loop is None or self._thread is None:
            return
        loop, self.loop = self.loop, None
        try:
            fut = asyncio.run_coroutine_threadsafe(self._shutdown(drain_s), loop)
            fut.result(timeout=drain_s + 5.0)
        except Exception:      # the loop is already gone: nothing left to stop
            pass
        self._thread.join(timeout=5.0)
        self._thread = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def set_source(self, source, ended: dict | None = None) -> None:
        """Serve another source from now on. Connected pages get its {"type": "hello"} or, with
        `ended` (a live run that ended -> its replay), {"type": "ended", **ended} and reload."""
        self.source = source
        message = {"type": "ended", **ended} if ended is not None else {"type": "hello", **source.info()}
        self._broadcast(json.dumps(message))

    def _broadcast(self, message: str) -> None:
        loop = self.loop
        if loop is not None:
            try:
                loop.call_soon_threadsafe(self._broadcast_now, message)
            except RuntimeError:     # the loop closed meanwhile
                pass

    # --- the tick thread's side ---------------------------------------------------------------
    def publish(self, frame: dict, map_crop=None, camera_image=None) -> None:
        """Hand over a frame (and maybe a new map crop / camera image); never blocks. A frame not
        yet taken is replaced (its map or picture is kept unless a newer one comes)."""
        loop = self.loop
        if loop is None:
            return
        with self._lock:
            if self._pending is not None:
                _, old_map, old_cam = self._pending
                map_crop = map_crop if map_crop is not None else old_map
                camera_image = camera_image if camera_image is not None else old_cam
            self._pending = (frame, map_crop, camera_image)
            self.frames_published += 1
            if self._scheduled:
                return
            self._scheduled = True
        try:
            loop.call_soon_threadsafe(self._take)
        except RuntimeError:         # the loop closed meanwhile
            pass

    # --- the server thread --------------------------------------------------------------------
    def _serve(self, ready: threading.Event, failure: list) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        runner = web.AppRunner(self._app(), access_log=None, handle_signals=False, shutdown_timeout=1.0,
                               logger=SERVER_LOG)
        try:
            loop.run_until_complete(runner.setup())
            site = web.TCPSite(runner, self.host, self.port)
            loop.run_until_complete(site.start())
        except Exception as e:      # noqa: BLE001 - handed to start(), which explains it
            failure.append(e)
            loop.run_until_complete(runner.cleanup())
            loop.close()
            ready.set()
            return
        sockets = getattr(site._server, "sockets", None) or []
        if sockets:
            self.port = sockets[0].getsockname()[1]
        self._stopped = asyncio.Event()
        self.loop = loop
        ready.set()
        try:
            loop.run_until_complete(self._stopped.wait())
            loop.run_until_complete(runner.cleanup())
        finally:
            _cancel_pending(loop)
            loop.close()

    async def _shutdown(self, drain_s: float) -> None:
        if self._scheduled:
            self._take()
        deadline = asyncio.get_running_loop().time() + drain_s
        while any(c.sent is not self.latest for c in self._clients) and asyncio.get_running_loop().time() < deadline:
            await asyncio.sleep(0.02)
        for c in list(self._clients):
            c.task.cancel()
            await c.ws.close()
        self._stopped.set()  # type: ignore[union-attr]  # made when the server started

    def _take(self) -> None:
        """Encode the pending frame and wake every page's sender."""
        with self._lock:
            pending, self._pending, self._scheduled = self._pending, None, False
        if pending is None:
            return
        from . import snapshot
        frame, crop, camera = pending
        if crop is not None:
            self.map_png = snapshot.map_png(crop["cells"])
            self.map_version += 1
            self.map_meta = {**snapshot.map_meta(crop), "v": self.map_version, "url": f"/api/map?v={self.map_version}"}
        if camera is not None:
            self.camera_jpeg = snapshot.camera_jpeg(camera)
            self.camera_version += 1
        if self.map_version:
            frame["map"] = self.map_meta
        if self.camera_version:
            frame["camera"] = {"v": self.camera_version, "url": f"/api/camera?v={self.camera_version}"}
        frame["type"] = "frame"
        self.latest = json.dumps(frame, separators=(",", ":"))
        for c in self._clients:
            c.wake.set()

    def _broadcast_now(self, message: str) -> None:
        for c in self._clients:
            c.notes.append(message)
            c.wake.set()

    def host_allowed(self, host_header: str) -> bool:
        """Whether a request's Host names this server (see the module docstring)."""
        name = _hostname(host_header).rstrip(".").lower()
        if not name:
            return False
        if is_loopback(name) or name == self.host.lower():
            return True
        try:
            ipaddress.ip_address(name)
            return True                 # an IP literal cannot be re-bound by a page's DNS
        except ValueError:
            pass
        own = socket.gethostname().lower()
        return name in (own, f"{own}.local")

    def _app(self) -> web.Application:
        @web.middleware
        async def this_host_only(request, handler):
            if not self.host_allowed(request.host):
                raise web.HTTPMisdirectedRequest(text=f"this viewer serves {self.url}, not {_said(request.host)}")
            return await handler(request)

        app = web.Application(middlewares=[this_host_only])
        app.add_routes([
            web.get("/", self._index),
            web.get("/api/info", self._info),
            web.get("/ws", self._ws),
            web.post("/api/control/{cmd}", self._control_post),
            web.get("/api/frame", self._frame),
            web.get("/api/node", self._node),
            web.get("/api/map", self._map),
            web.get("/api/camera", self._camera),
            web.get("/static/{name}", self._static),
        ])
        return app

    def _trusted(self, request: web.Request) -> bool:
        """A request from the viewer's own page: no other origin, and, when serving on loopback,
        addressed to a loopback name (a DNS-rebinding page elsewhere names its own host)."""
        origin = request.headers.get("Origin")
        if origin is not None:
            try:
                o = urlparse(origin)
            except ValueError:                    # "http://[::1" : no origin of ours
                return False
            if o.scheme != "http" or o.netloc.lower() != request.host.lower():
                return False
        if is_loopback(self.host):
            return is_loopback(_hostname(request.host))
        return True

    async def _index(self, request):
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    async def _static(self, request):
        """One of the page's own files, by name; 404 for any other (aiohttp's static route
        answered 500 to a name longer than the file system takes)."""
        name = request.match_info["name"]
        if name not in STATIC_FILES:
            raise web.HTTPNotFound(text=f"no /static/{_said(name)}")
        return web.FileResponse(STATIC / name, headers={"Cache-Control": "no-cache"})

    async def _info(self, request):
        if self.source is None:
            return web.json_response({"mode": "waiting"})
        return web.json_response(self.source.info())

    async def _frame(self, request):
        src = self.source
        if src is not None and hasattr(src, "frame"):
            try:
                tick = int(request.query.get("tick", "1"))
            except ValueError:
                raise web.HTTPBadRequest(text="tick must be an integer") from None
            return web.json_response(src.frame(tick))
        self._polled = time.monotonic()
        if self.latest is None:
            raise web.HTTPNotFound(text="no frame yet")
        return web.Response(text=self.latest, content_type="application/json")

    async def _node(self, request):
        src = self.source
        path = request.query.get("path", "")
        changes = src.node_changes(path) if src is not None and hasattr(src, "node_changes") else []
        return web.json_response({"path": path, "changes": changes})

    async def _map(self, request):
        src = self.source
        file = request.query.get("file")
        if file is not None and src is not None and hasattr(src, "map_png"):
            data = src.map_png(file)
            if data is None:
                raise web.HTTPNotFound(text=f"no map {_said(file)}")
            return web.Response(body=data, content_type="image/png", headers={"Cache-Control": "max-age=3600"})
        if self.map_png is None:
            raise web.HTTPNotFound(text="no map yet")
        return web.Response(body=self.map_png, content_type="image/png")

    async def _camera(self, request):
        if self.camera_jpeg is None:
            raise web.HTTPNotFound(text="no camera image yet")
        return web.Response(body=self.camera_jpeg, content_type="image/jpeg")

    async def _command(self, cmd: str) -> dict:
        control = getattr(self.source, "control", None)
        if cmd not in COMMANDS:
            raise web.HTTPBadRequest(text=f"unknown command {_said(cmd)!r}; commands: {', '.join(COMMANDS)}")
        if control is None:
            raise web.HTTPConflict(text="no live run to control (this is a replay)")
        # e-stop calls robot.stop(), which may wait for a tick in progress: not on the loop.
        await asyncio.get_running_loop().run_in_executor(None, getattr(control, cmd))
        return control.state()

    async def _control_post(self, request):
        if not self._trusted(request):
            raise web.HTTPForbidden(text="commands from another origin are refused")
        return web.json_response(await self._command(request.match_info["cmd"]))

    async def _ws(self, request):
        if not self._trusted(request):
            raise web.HTTPForbidden(text="connections from another origin are refused")
        ws = web.WebSocketResponse(heartbeat=20.0, compress=False, writer_limit=WS_WRITER_LIMIT)
        try:
            await ws.prepare(request)
        except ValueError:                  # aiohttp's handshake b64decode()s a key that is not ASCII
            raise web.HTTPBadRequest(text="not a WebSocket handshake (Sec-WebSocket-Key)") from None
        client = _Client(ws, window=ACK_WINDOW if request.query.get("ack") == "1" else None)
        src = self.source
        if src is not None:
            await ws.send_str(json.dumps({"type": "hello", **src.info()}))
        client.task = asyncio.create_task(self._sender(client))
        client.wake.set()
        self._clients.add(client)
        try:
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue
                try:
                    data = json.loads(msg.data)
                    if "ack" in data:
                        client.inflight = max(0, client.inflight - 1)
                        client.wake.set()
                        continue
                    state = await self._command(str(data.get("cmd")))
                    await ws.send_str(json.dumps({"type": "control", **state}))
                except (ValueError, AttributeError, web.HTTPException) as e:
                    await ws.send_str(json.dumps({"type": "error", "message": getattr(e, "text", str(e))}))
        except (ConnectionResetError, asyncio.CancelledError):
            pass
        finally:
            self._clients.discard(client)
            client.task.cancel()
        return ws

    async def _sender(self, client: "_Client") -> None:
        """Send the newest frame whenever there is one this page has not had; frames that
        came meanwhile are skipped."""
        ws = client.ws
        try:
            while not ws.closed:
                await client.wake.wait()
                client.wake.clear()
                while client.notes:                  # a new hello before the frames it explains
                    await ws.send_str(client.notes.pop(0))
                data = self.latest
                if client.window is not None and client.inflight >= client.window:
                    continue                                # until the page acknowledges one
                if data is not None and data is not client.sent:
                    await ws.send_str(data)
                    client.sent = data
                    client.inflight += 1
                    self.frames_sent += 1
        except (ConnectionResetError, RuntimeError, asyncio.CancelledError):
            pass


class _Client:
    """One connected page: its socket, its sender task, what it was last sent."""

    __slots__ = ("ws", "wake", "sent", "notes", "task", "window", "inflight")

    def __init__(self, ws, window: int | None = None):
        self.ws = ws
        self.window = window          # frames it may have unacknowledged (None: no acks)
        self.inflight = 0
        self.wake = asyncio.Event()
        self.sent: str | None = None          # the frame (JSON) last sent
        self.notes: list[str] = []  # messages to send before the next frame (hello, ended)
        self.task = None

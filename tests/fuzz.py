"""Hostile and broken input, by the thousand: seeded mutations of the shipped mission, world and
`.map` files, of an LCM log and of `expect.checks` expressions, fed to the loaders, the replay and
the expect judge; and mutated HTTP requests sent to the real web viewer. The property: a located
error (`file:line:col: ...`, or the file's name for a log) or a result; never a traceback, a
run over `TIME_LIMIT_S`, or memory beyond `MEMORY_LIMIT_MB`. For the viewer: an answer below 500
(or the connection closed on a request that is not HTTP), never a traceback in its log, never
silence; never a 2xx to a foreign `Host`, nor a command obeyed from a foreign `Origin`.

    python -m tests.fuzz                                  # the figures of docs/robustness.md
    python -m tests.fuzz --missions 5000 --worlds 1000 --logs 500 --json
    python -m tests.fuzz --missions 50 --worlds 20 --logs 5 --checks 50 --requests 100   # small

Each case runs in its own forked child (so a hang is killed and memory is measured per case):
the child resets its peak-RSS mark and reports its own growth, not the pages it inherited from
the process that forked it (a test session that has grown large must not fail every case).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import resource
import signal
import sys
import tempfile
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TIME_LIMIT_S = 10.0
MEMORY_LIMIT_MB = 500

#: What a mutation may insert: YAML's sharp edges and numbers no mission means.
TOKENS = [b"&a ", b"*a", b"&b [*a, *a, *a]", b"!!int abc", b"!!float x", b"!!binary", b"!!python/object:os.system",
          b"[", b"]", b"{", b"}", b": ", b"- ", b"\t", b".nan", b".inf", b"-.inf", b"1e999", b"9" * 5000,
          b"\xff\xfe", b"\xe9", b"\x00", b"null", b"~", b"'", b'"', b"#", b"\n", b"  ", b"? ", b"|", b">",
          b"-1", b"0", b"1e23", b"99999999999999999999", b"true", b"[" * 300, b"$speed", b"../../etc/passwd",
          b"/dev/zero", b"<<: *a", b"%YAML 1.1\n"]


def mutate(data: bytes, rng: random.Random, rounds: int | None = None) -> bytes:
    """One seeded mutation of `data`: a few byte flips, deletions, token insertions, line swaps."""
    b = bytearray(data)
    for _ in range(rounds or rng.randint(1, 4)):
        op = rng.random()
        if not b:
            b += rng.choice(TOKENS)
            continue
        i = rng.randrange(len(b))
        if op < 0.25:
            b[i] = rng.randrange(256)
        elif op < 0.45:
            del b[i:i + rng.randint(1, 20)]
        elif op < 0.8:
            b[i:i] = rng.choice(TOKENS)
        else:
            lines = bytes(b).split(b"\n")
            if len(lines) > 2:
                j, k = rng.randrange(len(lines)), rng.randrange(len(lines))
                lines[j], lines[k] = lines[k], lines[j]
                b = bytearray(b"\n".join(lines))
    return bytes(b)


def _seeds(kind: str) -> list[Path]:
    if kind == "mission":
        return sorted((ROOT / "missions").glob("*.yaml")) + sorted((ROOT / "docs" / "examples").glob("*.yaml"))
    if kind == "world":
        return sorted((ROOT / "sim2d" / "worlds").glob("*.yaml")) + sorted((ROOT / "sim2d" / "events" / "arenas").glob("*.yaml"))
    raise ValueError(kind)


def _map_seed(folder: Path) -> Path:
    import numpy as np

    from botlab.plugins.mapping import OccupancyGrid
    grid = OccupancyGrid(width=24, height=16, resolution=0.05, origin=(-0.6, -0.4))
    grid.cells[:] = np.arange(24 * 16).reshape(16, 24) % 200 - 100
    path = folder / "seed.map"
    grid.save(path)
    return path


def _log_seed(folder: Path) -> Path:
    import math

    import numpy as np

    from botlab.hal.lcm import LogWriter
    from botlab.hal.messages import LidarScan, Pose2D
    path = folder / "seed.log"
    t0 = 1_678_117_365_000_000
    with LogWriter(path) as w:
        for i in range(150):
            t = t0 + 20_000 * i
            w.write("MBOT_ODOMETRY", Pose2D(t, 0.005 * i, 0.0, 0.01 * i), timestamp=t)
            w.write("GROUND_TRUTH_POSE", Pose2D(t, 0.005 * i, 0.0, 0.01 * i), timestamp=t)
            if i % 8 == 0:
                th = np.arange(90) * (2 * math.pi / 90)
                w.write("LIDAR", LidarScan(t, np.full(90, 1.0, np.float32), th.astype(np.float32),
                                           np.full(90, t, np.int64), np.ones(90, np.float32)), timestamp=t)
    return path


LOCATED = re.compile(r"^\S+:\d+(:\d+)?: ")


def _check_mission(path: Path) -> str:
    from botlab.behaviors.mission import MissionError, load_mission
    try:
        load_mission(path)
        return "accepted"
    except MissionError as e:
        bad = [p for p in e.problems if not LOCATED.match(p)]
        if bad:
            return "unlocated: " + bad[0][:200]
        return "rejected"


def _check_world(path: Path) -> str:
    from botlab import sim2d
    from botlab.sim2d.errors import Sim2dError
    try:
        sim2d.load_world(str(path))
        return "accepted"
    except Sim2dError as e:
        text = str(e)
        return "rejected" if text.startswith(str(path)) else "unlocated: " + text[:200]


def _check_map(path: Path) -> str:
    from botlab.plugins.mapping import OccupancyGrid
    from botlab.plugins.mapping.grid import MapFileError
    try:
        OccupancyGrid.load(path)
        return "accepted"
    except MapFileError as e:
        return "rejected" if str(e).startswith(str(path)) else "unlocated: " + str(e)[:200]


def _check_log(path: Path) -> str:
    from botlab.behaviors.replay import replay
    out = path.parent / (path.stem + "_out")
    s = replay(path, out, slam="full", particles=100, progress=False)
    return "rejected" if s.get("problems") else "accepted"


#: The summary a mutated check is judged on (a real run's, set by `fuzz` before the children fork).
_SAMPLE_SUMMARY: dict = {}


def _check_expect(path: Path) -> str:
    """A mission whose check was mutated: refused with file:line:col at load, or judged on a
    real summary (a pass or failure sentences, never an exception)."""
    from botlab.behaviors.expect import evaluate
    from botlab.behaviors.mission import MissionError, load_mission
    try:
        mission = load_mission(path)
    except MissionError as e:
        bad = [p for p in e.problems if not LOCATED.match(p)]
        return "unlocated: " + bad[0][:200] if bad else "rejected"
    failures = evaluate(mission.expect, _SAMPLE_SUMMARY)
    if not all(isinstance(f, str) for f in failures):
        return f"judged to {failures!r:.200}"
    return "accepted"


CHECKS = {"mission": _check_mission, "world": _check_world, "map": _check_map, "log": _check_log,
          "expect": _check_expect}

#: Seed checks (the shipped missions' and more) and what a mutation may put into one.
CHECK_SEEDS = ["ticks > 5", "poses.fused.error < 0.5 * poses.fused.heading_error", "collisions == 0",
               "ate.rms < 0.03 and map_accuracy.recall >= 0.95", "stack.height == min(len(crates), stack.capacity)",
               "coverage.fraction >= 0.95", "abs(final_pose[0] - 0.3) < 0.05", "len(events) >= 0",
               "sim_time_s <= 60 or status == 'SUCCESS'", "not stuck", "max(node_time_s['drive_to'], 0) < 1"]
CHECK_TOKENS = ["__class__", "__self__", ".__globals__", "['__builtins__']", "abs.__self__.", "**", "9**9**9**9",
                "10.0**400", "'a' * 10**10", "* 10**6", "(", ")", "[", "]", ".", ",", "'", '"', "\\", "\x00",
                "lambda: ", "[x for x in events]", "open(", "__import__('os')", "1e999", "-", "not ", " and ",
                " or ", " if 1 else ", "==", "<", ">=", "%s", "% 9", "//0", "/0", "len(", "min(", "sqrt(-", "coverage",
                "poses", "tickz", "_x", "True", "None", "{}", "0x", "1_0", "é", "\n", " " * 40, "((((((((((", "*a"]


def mutate_check(check: str, rng: random.Random) -> str:
    """One seeded mutation of a check's text: a name swapped for another field of the summary
    (well-formed, often ill-typed), tokens inserted, characters cut or swapped."""
    from botlab.behaviors.summary_schema import SUMMARY
    out = check
    if rng.random() < 0.3:
        names = re.findall(r"[a-z_]+", out)
        return out.replace(rng.choice(names), rng.choice(sorted(SUMMARY)), 1) if names else out
    for _ in range(rng.randint(1, 4)):
        i = rng.randrange(len(out) + 1)
        op = rng.random()
        if op < 0.6:
            out = out[:i] + rng.choice(CHECK_TOKENS) + out[i:]
        elif op < 0.8:
            out = out[:i] + out[i + rng.randint(1, 5):]
        else:
            out = out[:i] + chr(rng.randrange(32, 127)) + out[i + 1:]
    return out


def _expect_case(check: str) -> bytes:
    """A one-leaf mission whose expect.checks is `check` (JSON-quoted: YAML reads it back as is)."""
    return ("mission: fuzz_check\nrobot: {backend: sim, world: empty, seed: 1}\nrecord: {poses: {fused: /pose}}\n"
            "tree:\n  drive_to: {goal: [0.3, 0.0], max_speed: 0.2}\nexpect:\n  checks:\n"
            f"    - {json.dumps(check)}\n").encode()


def _tiny_run(folder: Path) -> Path:
    """A real run folder (0.3 m in the empty world, a second of robot time): the summary mutated
    checks are judged on, and the recording the fuzzed viewer replays."""
    from botlab.behaviors.mission import load_mission
    from botlab.behaviors.runner import run_mission
    path = folder / "tiny.yaml"
    path.write_bytes(_expect_case("ticks > 1"))
    out = folder / "tiny_run"
    run_mission(load_mission(path), out, view=False)
    return out


# --- the viewer: mutated HTTP requests against the real server ----------------------------------

#: What a mutated request may be made of (the port is filled in).
METHODS = ["GET", "GET", "GET", "POST", "HEAD", "PUT", "DELETE", "OPTIONS", "PATCH", "TRACE", "CONNECT", "G\x00T",
           "get", "", "X" * 300, "BREW"]
PATHS = ["/", "/api/info", "/api/frame?tick=3", "/api/node?path=Run", "/api/map?file=map.map", "/api/camera",
         "/static/index.html", "/api/control/pause", "/api/control/estop", "/api/control/resume", "/ws", "/ws?ack=1"]
PATH_TOKENS = ["?tick=nan", "?tick=1e999", "?tick=-99999999999999999999999", "?tick=", "?file=../../etc/passwd",
               "?file=/etc/passwd", "?file=view/map_0000001.png", "?path=%00", "%2e%2e/%2e%2e/etc/passwd", "/../..",
               "//", "%", "%zz", "\x00", " ", "?" + "a=1&" * 200, "/" + "x" * 5000, "#frag", "\xff", "\u00e9",
               "?tick=1&tick=2", ";", "~"]
HOSTS = ["127.0.0.1:{port}", "localhost:{port}", "127.0.0.1:{port}", "[::1]:{port}", "evil.example:{port}",
         "evil.example", "127.0.0.1.evil.example:{port}", "", "localhost:99999", "localhost:x", "localhost\x00",
         "LOCALHOST.:{port}", "[::1", "a" * 300, "127.0.0.1:{port}:{port}", "@evil.example", "evil.example@127.0.0.1"]
ORIGINS = [None, "http://127.0.0.1:{port}", "http://localhost:{port}", "https://127.0.0.1:{port}",
           "http://evil.example:{port}", "null", "", "http://127.0.0.1:1", "file://", "http://127.0.0.1:{port}/x",
           "\xff"]
BODIES = [b"", b"{}", b'{"cmd": "estop"}', b"\x00" * 64, b"x" * 70000, b"[" * 5000, b'{"a": ' * 300]


def _viewer_request(rng: random.Random, port: int) -> tuple[bytes, dict]:
    """One mutated request, and what it claims: {"host": Host or None, "origin", "path", "raw"
    (True when byte-mutated: its claims are not to be trusted)}."""
    clean = rng.random() < 0.3                     # a third as the page sends them: the answers that serve
    method = "GET" if clean else rng.choice(METHODS)
    path = rng.choice(PATHS)
    if rng.random() < 0.4 and not clean:
        path += rng.choice(PATH_TOKENS)
    host = rng.choice(HOSTS[:2] if clean else HOSTS).format(port=port) if rng.random() < 0.95 else None
    origin = rng.choice(ORIGINS)
    origin = origin.format(port=port) if origin is not None else None
    body = rng.choice(BODIES)
    headers = [] if host is None else [f"Host: {host}"]
    if rng.random() < 0.8:
        headers.append("Connection: close")
    if origin is not None:
        headers.append(f"Origin: {origin}")
    if path.startswith("/ws") and rng.random() < 0.7:
        headers += ["Upgrade: websocket", "Connection: Upgrade", "Sec-WebSocket-Version: 13",
                    "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ=="]
    length = rng.random()
    if length < 0.6:
        headers.append(f"Content-Length: {len(body)}")
    elif length < 0.7:
        headers.append(f"Content-Length: {rng.choice(['-1', 'abc', '99999999999999999999', str(len(body) + 10)])}")
    elif length < 0.8:
        headers += ["Transfer-Encoding: chunked"]
        body = rng.choice([b"5\r\nhello\r\n0\r\n\r\n", b"zz\r\n", b"ffffffffffffffff\r\nx", body])
    elif length < 0.85:
        headers += [f"Content-Length: {len(body)}", f"Content-Length: {len(body) + 1}"]
    head = f"{method} {path} HTTP/1.1\r\n" + "".join(h + "\r\n" for h in headers) + "\r\n"
    data = head.encode("utf-8", "surrogateescape") + body
    raw = rng.random() < 0.25 and not clean
    if raw:
        data = mutate(data, rng)
    return data, {"host": host, "origin": origin, "path": path, "method": method, "raw": raw}


#: How long a request is given to be answered before we close our side [s]: the server may
#: rightly wait for the rest of a request that promised more (a Content-Length past its body).
ANSWER_WAIT_S = 0.5


def _send_request(port: int, data: bytes, timeout: float) -> tuple[str, int | None]:
    """Send `data` and read the status line: ("answered", status); if none comes within
    ANSWER_WAIT_S, close our side (the request can get no longer) and wait up to `timeout`
    seconds more: ("closed", None) when the server then hangs up without an answer, or its
    answer, or ("hang", None) when it does neither."""
    import socket
    got = b""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as sock:
        try:
            sock.sendall(data)
        except OSError:
            pass                                    # the server hung up first: its answer may be read
        got, done = _read_status(sock, ANSWER_WAIT_S)
        if not done:
            try:
                sock.shutdown(socket.SHUT_WR)
            except OSError:
                pass
            more, done = _read_status(sock, timeout)
            got += more
            if not done:
                return "hang", None
    m = re.match(rb"HTTP/1\.[01] (\d{3})", got)
    return ("answered", int(m.group(1))) if m else ("closed", None)


def _read_status(sock, wait_s: float) -> tuple[bytes, bool]:
    """What the server sent within `wait_s` seconds, up to its first line; done: a whole first
    line came, or the server closed."""
    import socket
    got, deadline = b"", time.monotonic() + wait_s
    while b"\r\n" not in got:
        left = deadline - time.monotonic()
        if left <= 0:
            return got, False
        sock.settimeout(left)
        try:
            chunk = sock.recv(65536)
        except socket.timeout:
            return got, False
        except OSError:
            return got, True
        if not chunk:
            return got, True
        got += chunk
    return got, True


class _LogErrors:
    """Records the viewer's logged errors (aiohttp logs a handler's traceback, then answers 500)."""

    def __init__(self):
        import logging
        self.records: list = []
        self.handler = logging.Handler(level=logging.ERROR)
        self.handler.emit = self.records.append
        self.loggers = [logging.getLogger(n) for n in ("behaviors.viewer.http", "aiohttp.server", "aiohttp.web",
                                                       "aiohttp.access", "asyncio", "aiohttp.websocket")]

    def __enter__(self):
        for lg in self.loggers:
            lg.addHandler(self.handler)
        return self

    def __exit__(self, *exc):
        for lg in self.loggers:
            lg.removeHandler(self.handler)

    def take(self) -> str | None:
        if not self.records:
            return None
        r = self.records[0]
        self.records.clear()
        text = r.getMessage()
        if r.exc_info:
            text += "\n" + "".join(traceback.format_exception(*r.exc_info))[-1200:]
        return text


def _viewer_verdict(server, outcome: str, status, claims: dict) -> str | None:
    """None if the answer keeps the viewer's promises, else what it broke: silence, a 5xx, a
    2xx (or a WebSocket opened) for a foreign Host, a command taken from a foreign Origin."""
    from urllib.parse import urlparse
    if outcome == "hang":
        return "hang"
    if status is not None and status >= 500:
        return f"answered {status}"
    served = status is not None and (200 <= status < 300 or status == 101)
    if claims["raw"] or not served:
        return None
    if claims["host"] is None or not server.host_allowed(claims["host"]):
        return f"answered {status} to Host {claims['host']!r}"
    origin = claims["origin"]
    if claims["path"].startswith(("/api/control", "/ws")) and origin is not None:
        o = urlparse(origin)
        if o.scheme != "http" or o.netloc.lower() != claims["host"].lower():
            return f"answered {status} to a command from Origin {origin!r}"
    return None


def _viewer_servers(run_dir: Path):
    """A replay server over `run_dir` and a live one (a frame published, commands obeyed)."""
    from botlab.behaviors.viewer.live import LiveSource, RunControl
    from botlab.behaviors.viewer.replay import RunReplay
    from botlab.behaviors.viewer.server import ViewerServer
    replay = ViewerServer(port=0).start(RunReplay(run_dir))
    live = ViewerServer(port=0).start(LiveSource({"mode": "live", "mission": "fuzz"}, RunControl()))
    live.publish({"tick": 1, "t": 0.02})
    return [replay, live]


def fuzz_viewer(n: int, rng: random.Random, run_dir: Path, report: dict) -> dict:
    """`n` mutated requests, spread over a replay and a live viewer; the figures, failures added
    to `report`."""
    stats = {"cases": 0, "accepted": 0, "rejected": 0, "max_seconds": 0.0, "peak_mb": 0.0}
    servers = _viewer_servers(run_dir)
    try:
        with _LogErrors() as errors:
            for i in range(n):
                server = servers[i % len(servers)]
                data, claims = _viewer_request(rng, server.port)
                t0 = time.monotonic()
                outcome, status = _send_request(server.port, data, TIME_LIMIT_S / 2)
                seconds = time.monotonic() - t0
                time.sleep(0.002)                   # the server's log of this request, before the next
                logged = errors.take()
                broken = _viewer_verdict(server, outcome, status, claims) or (f"logged: {logged}" if logged else None)
                stats["cases"] += 1
                stats["max_seconds"] = max(stats["max_seconds"], round(seconds, 3))
                if broken:
                    report["failures"].append({"kind": "viewer", "outcome": broken.split(":")[0], "error": broken,
                                               "case": repr(data[:300]), "seconds": round(seconds, 3)})
                else:
                    stats["accepted" if status is not None and status < 400 else "rejected"] += 1
    finally:
        for server in servers:
            server.close(drain_s=0.0)
    return stats


def _run_case(kind: str, path: Path) -> dict:
    """Run one case in a forked child: {outcome, seconds, peak_mb, error?}."""
    read, write = os.pipe()
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:                                   # the child: one case, its outcome on the pipe
        os.close(read)
        start_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss      # the parent's pages, resident
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))     # a runaway cannot take the machine
        start_kb = _reset_peak_rss_kb()
        try:
            outcome = {"outcome": CHECKS[kind](path)}
        except BaseException as e:                 # noqa: BLE001 - a traceback is what we look for
            outcome = {"outcome": "traceback", "error": "".join(traceback.format_exception_only(type(e), e))[-400:],
                       "where": traceback.format_exc()[-1500:]}
        # The case's own growth: a forked child inherits the parent's resident pages and peak.
        outcome["peak_mb"] = round(max(0, _peak_rss_kb() - start_kb) / 1024, 1)
        os.write(write, json.dumps(outcome).encode())
        os._exit(0)
    os.close(write)
    deadline = t0 + TIME_LIMIT_S
    status = None
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        time.sleep(0.005)
    else:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        os.close(read)
        return {"outcome": "hang", "seconds": TIME_LIMIT_S, "peak_mb": None}
    data = b""
    while chunk := os.read(read, 65536):
        data += chunk
    os.close(read)
    seconds = time.monotonic() - t0
    result = json.loads(data) if data else {"outcome": "crashed", "error": f"exit status {status}", "peak_mb": None}
    result.update(seconds=round(seconds, 3))
    return result


def _status_kb(field: str) -> int | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def _reset_peak_rss_kb() -> int:
    """Reset this process's peak-RSS mark where Linux allows it (/proc/self/clear_refs, 5);
    the resident size now, in kB, the baseline a case's growth is measured from."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass
    now = _status_kb("VmRSS")
    return now if now is not None else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def _peak_rss_kb() -> int:
    """This process's peak resident size since the reset, in kB (ru_maxrss where /proc is absent)."""
    peak = _status_kb("VmHWM")
    return peak if peak is not None else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def _mutated(kind: str, src: Path | None, rng: random.Random) -> bytes:
    """One mutated case of `kind` from seed file `src` (a check: from CHECK_SEEDS)."""
    if kind == "expect":
        return _expect_case(mutate_check(rng.choice(CHECK_SEEDS), rng))
    data = src.read_bytes()
    if kind == "log":                              # a log: flip bytes, cut it, or splice in garbage
        b = bytearray(data)
        for _ in range(rng.randint(1, 6)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        if rng.random() < 0.3:
            b = b[:rng.randrange(len(b))]
        return bytes(b)
    return mutate(data, rng)


def fuzz(missions: int = 50, worlds: int = 20, maps: int | None = None, logs: int = 5, seed: int = 0,
         progress: bool = False, checks: int = 50, requests: int = 100) -> dict:
    """Run the mutated cases; the figures of each kind and every failure (traceback, hang,
    unlocated rejection, memory over the limit; for the viewer, see `_viewer_verdict`)."""
    import botlab.behaviors.mission  # noqa: F401 - loaded before forking, so each child starts warm
    import botlab.behaviors.replay  # noqa: F401
    from botlab import sim2d  # noqa: F401
    global _SAMPLE_SUMMARY
    rng = random.Random(seed)
    counts = {"mission": missions, "world": worlds, "map": worlds if maps is None else maps, "log": logs,
              "expect": checks}
    report: dict = {"seed": seed, "kinds": {}, "failures": []}
    with tempfile.TemporaryDirectory(prefix="botlab-fuzz-") as tmp:
        folder = Path(tmp)
        run_dir = _tiny_run(folder) if checks or requests else None
        _SAMPLE_SUMMARY = json.loads((run_dir / "summary.json").read_text()) if run_dir else {}
        sources = {"mission": _seeds("mission"), "world": _seeds("world"), "map": [_map_seed(folder)],
                   "log": [_log_seed(folder)], "expect": [Path("check.yaml")]}
        for kind, n in counts.items():
            stats = {"cases": 0, "accepted": 0, "rejected": 0, "max_seconds": 0.0, "peak_mb": 0.0}
            for i in range(n):
                src = rng.choice(sources[kind])
                mutated = _mutated(kind, src, rng)
                case = folder / kind / f"{i}{src.suffix}"
                case.parent.mkdir(exist_ok=True)
                case.write_bytes(mutated)
                r = _run_case(kind, case)
                stats["cases"] += 1
                stats["max_seconds"] = max(stats["max_seconds"], r["seconds"])
                stats["peak_mb"] = max(stats["peak_mb"], r["peak_mb"] or 0.0)
                bad = r["outcome"] not in ("accepted", "rejected") or r["seconds"] > TIME_LIMIT_S or \
                    (r["peak_mb"] or 0) > MEMORY_LIMIT_MB
                if bad:
                    keep = ROOT / "runs" / "fuzz" / kind
                    keep.mkdir(parents=True, exist_ok=True)
                    kept = keep / case.name
                    kept.write_bytes(mutated)
                    report["failures"].append({"kind": kind, "case": str(kept), **r})
                else:
                    stats[r["outcome"]] += 1
                if progress and sys.stderr.isatty():
                    print(f"\r  {kind}: {i + 1}/{n}, {len(report['failures'])} failures", end="", file=sys.stderr)
            if progress and sys.stderr.isatty():
                print("", file=sys.stderr)
            report["kinds"][kind] = stats
        if requests:
            report["kinds"]["viewer"] = fuzz_viewer(requests, rng, run_dir, report)
    report["ok"] = not report["failures"]
    return report


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--missions", type=int, default=5000)
    p.add_argument("--worlds", type=int, default=500, help="world files (and as many .map files)")
    p.add_argument("--maps", type=int, default=None, help=".map files (default: as many as --worlds)")
    p.add_argument("--logs", type=int, default=500)
    p.add_argument("--checks", type=int, default=1000, help="missions with a mutated expect check")
    p.add_argument("--requests", type=int, default=2000, help="mutated HTTP requests to the viewer")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    t0 = time.monotonic()
    report = fuzz(args.missions, args.worlds, args.maps, args.logs, args.seed, progress=True, checks=args.checks,
                  requests=args.requests)
    report["wall_s"] = round(time.monotonic() - t0, 1)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        for kind, s in report["kinds"].items():
            print(f"{kind:8s} {s['cases']:5d} cases: {s['accepted']} accepted, {s['rejected']} rejected (located), "
                  f"slowest {s['max_seconds']:.2f} s, peak {s['peak_mb']:.0f} MB")
        for f in report["failures"][:20]:
            print(f"FAIL {f['kind']} {f['outcome']} {f['case']}: {f.get('error', '')}".strip())
        print(f"{len(report['failures'])} failures in {report['wall_s']} s")
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())

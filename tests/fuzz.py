"""Hostile and broken input, by the thousand: seeded mutations of the shipped mission, world and
`.map` files and of an LCM log, fed to the loaders and the replay. The property: a located
error (`file:line:col: ...`, or the file's name for a log) or a result; never a traceback, a
run over `TIME_LIMIT_S`, or memory beyond `MEMORY_LIMIT_MB`.

    python -m tests.fuzz                                  # the figures of docs/robustness.md
    python -m tests.fuzz --missions 5000 --worlds 1000 --logs 500 --json
    python -m tests.fuzz --missions 50 --worlds 20 --logs 5     # what the test suite runs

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

    from plugins.mapping import OccupancyGrid
    grid = OccupancyGrid(width=24, height=16, resolution=0.05, origin=(-0.6, -0.4))
    grid.cells[:] = np.arange(24 * 16).reshape(16, 24) % 200 - 100
    path = folder / "seed.map"
    grid.save(path)
    return path


def _log_seed(folder: Path) -> Path:
    import math

    import numpy as np

    from hal.lcm import LogWriter
    from hal.messages import LidarScan, Pose2D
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
    from behaviors.mission import MissionError, load_mission
    try:
        load_mission(path)
        return "accepted"
    except MissionError as e:
        bad = [p for p in e.problems if not LOCATED.match(p)]
        if bad:
            return "unlocated: " + bad[0][:200]
        return "rejected"


def _check_world(path: Path) -> str:
    import sim2d
    from sim2d.errors import Sim2dError
    try:
        sim2d.load_world(str(path))
        return "accepted"
    except Sim2dError as e:
        text = str(e)
        return "rejected" if text.startswith(str(path)) else "unlocated: " + text[:200]


def _check_map(path: Path) -> str:
    from plugins.mapping import OccupancyGrid
    from plugins.mapping.grid import MapFileError
    try:
        OccupancyGrid.load(path)
        return "accepted"
    except MapFileError as e:
        return "rejected" if str(e).startswith(str(path)) else "unlocated: " + str(e)[:200]


def _check_log(path: Path) -> str:
    from behaviors.replay import replay
    out = path.parent / (path.stem + "_out")
    s = replay(path, out, slam="full", particles=100, progress=False)
    return "rejected" if s.get("problems") else "accepted"


CHECKS = {"mission": _check_mission, "world": _check_world, "map": _check_map, "log": _check_log}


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


def fuzz(missions: int = 50, worlds: int = 20, maps: int | None = None, logs: int = 5, seed: int = 0,
         progress: bool = False) -> dict:
    """Run the mutated cases; the figures of each kind and every failure (traceback, hang,
    unlocated rejection, memory over the limit)."""
    import behaviors.mission  # noqa: F401 - loaded before forking, so each child starts warm
    import behaviors.replay  # noqa: F401
    import sim2d  # noqa: F401
    rng = random.Random(seed)
    counts = {"mission": missions, "world": worlds, "map": worlds if maps is None else maps, "log": logs}
    report: dict = {"seed": seed, "kinds": {}, "failures": []}
    with tempfile.TemporaryDirectory(prefix="botlab-fuzz-") as tmp:
        folder = Path(tmp)
        sources = {"mission": _seeds("mission"), "world": _seeds("world"), "map": [_map_seed(folder)],
                   "log": [_log_seed(folder)]}
        for kind, n in counts.items():
            stats = {"cases": 0, "accepted": 0, "rejected": 0, "max_seconds": 0.0, "peak_mb": 0.0}
            for i in range(n):
                src = rng.choice(sources[kind])
                data = src.read_bytes()
                if kind == "log":                  # a log: flip bytes, cut it, or splice in garbage
                    b = bytearray(data)
                    for _ in range(rng.randint(1, 6)):
                        b[rng.randrange(len(b))] = rng.randrange(256)
                    if rng.random() < 0.3:
                        b = b[:rng.randrange(len(b))]
                    mutated = bytes(b)
                else:
                    mutated = mutate(data, rng)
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
    report["ok"] = not report["failures"]
    return report


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--missions", type=int, default=5000)
    p.add_argument("--worlds", type=int, default=500, help="world files (and as many .map files)")
    p.add_argument("--logs", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    t0 = time.monotonic()
    report = fuzz(args.missions, args.worlds, None, args.logs, args.seed, progress=True)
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

"""`botlab bench replay`: full SLAM on every real log of a folder, against each log's own dead
reckoning and its reference pose; the table of docs/slam.md.

    botlab bench replay                          # ../shared/data/lcm/real (or $BOTLAB_SHARED_DATA/lcm/real)
    botlab bench replay --data my_logs/ --json

Targets, per log that has a reference pose and a robot that moved: trajectory error (RMS, after
the rigid alignment, as report Table V) below `TARGET_ATE_M` and below the log's dead reckoning;
and per log, full SLAM in less than `TARGET_WALL_S_PER_70S` s of wall time per 70 s of log (on
one core: the kernels are single-threaded). The command exits 1 when a target is missed and
names it; `--target ate_m=0.03` (or `targets=`) replaces a threshold.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .targets import Target, resolve

TARGET_ATE_M = 0.05
TARGET_WALL_S_PER_70S = 10.0
TARGETS = (
    Target("ate_m", TARGET_ATE_M, "<", "m", "SLAM trajectory error per log, RMS after the rigid alignment"),
    Target("wall_s_per_70s", TARGET_WALL_S_PER_70S, "<", "s", "wall time of full SLAM per 70 s of log, one core"),
)
#: A log whose dead reckoning moves less than this [m] has no motion to measure SLAM on.
MIN_TRAVEL_M = 0.05


def default_folder() -> Path:
    root = os.environ.get("BOTLAB_SHARED_DATA")
    base = Path(root) if root else Path(__file__).resolve().parents[3] / "shared" / "data"   # beside the checkout
    return base / "lcm" / "real"


def bench_replay(folder: str | Path | None = None, targets: dict | None = None) -> tuple[dict, str]:
    """Replay every `*.log` of `folder` with full SLAM; (payload, table text). `targets`:
    overrides of `TARGETS` by name."""
    from ..replay import REAL_K1, REAL_K2, replay
    wanted = {name: t.value for name, t in resolve(TARGETS, targets).items()}
    folder = Path(folder) if folder else default_folder()
    logs = sorted(folder.glob("*.log")) if folder.is_dir() else []
    rows, misses = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for log in logs:
            s = replay(log, Path(tmp) / log.stem, slam="full", progress=False)
            ls = s["log_summary"]
            scan_channel = s["roles"]["scan"]
            duration = float(ls.get("duration_s") or 0.0)
            span = _span_s(ls, s["roles"])
            row = {"log": log.name, "generation": s["generation"], "robot": s["profile"], "scans": s["scans"],
                   "rays_per_scan": _rays(log, scan_channel), "reference": (s.get("reference") or {}).get("channel"),
                   "ate_slam_m": (s.get("ate") or {}).get("rms"),
                   "ate_dead_reckoning_m": (s.get("ate_dead_reckoning") or {}).get("rms"),
                   "ate_slam_unaligned_m": (s.get("ate_unaligned") or {}).get("rms"),
                   "ate_dead_reckoning_unaligned_m": (s.get("ate_dead_reckoning_unaligned") or {}).get("rms"),
                   "log_s": round(span or duration, 1), "wall_s": s["wall_time_s"], "cpu_s": s["cpu_time_s"],
                   "clock_fixes": len(s["clock_warnings"]), "problems": s.get("problems", [])}
            row["travel_m"] = _travel(Path(tmp) / log.stem / "trajectory.csv")
            rows.append(row)
            misses.extend(_misses(row, wanted["ate_m"], wanted["wall_s_per_70s"]))
    payload = {"bench": "replay", "folder": str(folder), "logs": rows, "k1": REAL_K1, "k2": REAL_K2,
               "targets": {"ate_m": wanted["ate_m"], "below_dead_reckoning": True,
                           "wall_s_per_70s": wanted["wall_s_per_70s"]},
               "missed": misses, "meets_targets": bool(rows) and not misses}
    if not rows:
        payload["missed"] = [f"no *.log files in {folder}"]
    return payload, format_table(payload)


def _rays(log: Path, channel: str | None) -> int | None:
    if channel is None:
        return None
    from botlab.hal.lcm import LogReader
    counts = [len(m.value.get("ranges", ())) for m in LogReader(log).messages([channel])]
    return int(sorted(counts)[len(counts) // 2]) if counts else None


def _span_s(log_summary: dict, roles: dict) -> float | None:
    """Seconds of the lidar channel (the log's own span can be stretched by a stray channel)."""
    ch = log_summary.get("channels", {}).get(roles.get("scan") or "")
    return ch.get("span_s") if ch else None


def _travel(csv: Path) -> float:
    import numpy as np
    if not csv.exists():
        return 0.0
    a = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    return round(float(np.hypot(*np.diff(a[:, 1:3], axis=0).T).sum()), 3) if len(a) > 1 else 0.0


def _misses(row: dict, ate_m: float = TARGET_ATE_M, wall_s_per_70s: float = TARGET_WALL_S_PER_70S) -> list[str]:
    out = [f"{row['log']}: {p}" for p in row["problems"]]
    allowed = wall_s_per_70s * max(1.0, (row["log_s"] or 0.0) / 70.0)   # a log of up to 70 s: 10 s
    if row["wall_s"] > allowed:
        out.append(f"{row['log']}: wall_s_per_70s: {row['wall_s']:.1f} s wall for {row['log_s'] or 0:.0f} s of log "
                   f"(target < {allowed:.0f} s: {wall_s_per_70s:g} s per 70 s of log)")
    slam, dead = row["ate_slam_m"], row["ate_dead_reckoning_m"]
    if slam is None or row["travel_m"] < MIN_TRAVEL_M:
        return out
    if slam >= ate_m:
        out.append(f"{row['log']}: ate_m: SLAM trajectory error {slam:.4f} m (target < {ate_m:g} m)")
    if dead is not None and slam >= dead:
        out.append(f"{row['log']}: SLAM {slam:.4f} m is not below the dead reckoning's {dead:.4f} m")
    return out


def format_table(payload: dict) -> str:
    def m(v):
        return "-" if v is None else f"{v:.4f}"

    lines = [f"bench replay: full SLAM on the logs of {payload['folder']} (k1 {payload['k1']}, k2 {payload['k2']}; "
             "errors are RMS after the rigid alignment, as report Table V)", "",
             "| log | generation | robot | scans | rays/scan | reference | ATE dead reckoning [m] | ATE SLAM [m] "
             "| log [s] | wall [s] | clock fixes |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in payload["logs"]:
        lines.append(f"| {r['log']} | {r['generation']} | {r['robot']} | {r['scans']} | {r['rays_per_scan'] or '-'} "
                     f"| {r['reference'] or '-'} | {m(r['ate_dead_reckoning_m'])} | {m(r['ate_slam_m'])} "
                     f"| {r['log_s']:.0f} | {r['wall_s']:.2f} | {r['clock_fixes']} |")
    lines.append("")
    if payload["missed"]:
        lines += ["targets missed:"] + [f"  - {x}" for x in payload["missed"]]
    else:
        t = payload["targets"]
        lines.append(f"every target met: ATE < {t['ate_m']:g} m and below dead reckoning where the robot moved; "
                     f"< {t['wall_s_per_70s']:g} s wall per 70 s of log")
    return "\n".join(lines)

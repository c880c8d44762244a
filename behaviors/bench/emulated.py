"""`botlab bench emulated`: the event-1 mission on the emulated robot, in real time, scored
against the emulator's true poses (issue 16's "the same mission over the emulated robot").

What a user does by hand (docs/deploy.md): `botlab emulate --world drive_maze --truth T.csv` in
one process, `botlab run missions/compete_speed_run.yaml --backend mbot ...` in another, then
`tools/emulated_checkpoints.py`. A real-time run depends on how loaded this machine is (the rays
and the telemetry reach a busy host late), so its accuracy is a benchmark figure, printed with
the load average it was measured at, not a unit test.

Targets: every checkpoint of the scored lap declared (`checkpoints_declared`, of 8) and each one
within 5 cm of its goal by the true pose at the estimate's time (`checkpoint_error_m`, the
event's rule in sim).
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from ..emulated import load_truth, true_errors
from .targets import Target, judge, report, resolve, verdict

ROOT = Path(__file__).resolve().parents[2]          # the checkout (its missions/)
SPEED_RUN = ROOT / "missions" / "compete_speed_run.yaml"
#: drive_maze's checkpoints: the emulated robot knows the world's places only through options.
CHECKPOINTS = {"cp1": [1.75, 0.05], "cp2": [1.25, -0.55], "cp3": [1.2, -1.2], "cp4": [-0.1, -1.35]}
LAPS = ("MappingLap", "TimedLap")

TARGETS = (
    Target("checkpoint_error_m", 0.05, "<=", "m", "worst true checkpoint error of the scored lap (the event's 5 cm)"),
    Target("checkpoints_declared", 8, ">=", "", "checkpoints of the scored lap declared (of 8)"),
)


def _botlab() -> list[str]:
    script = Path(sys.executable).with_name("botlab")
    return [str(script)] if script.exists() else [sys.executable, "-m", "botlab.behaviors.cli"]


def run_emulated(folder: Path, seed: int = 1, timeout_s: float = 90.0) -> tuple[dict, list[dict]]:
    """Run the speed run on `botlab emulate` over its pseudo-terminals: (the run's summary, one
    row per declared checkpoint from `behaviors.emulated.true_errors`)."""
    truth = folder / "truth.csv"
    emu = subprocess.Popen([*_botlab(), "emulate", "--world", "drive_maze", "--seed", str(seed), "--truth",
                            str(truth)], cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        ready, _, _ = select.select([emu.stdout], [], [], 30.0)
        if not ready:
            raise RuntimeError("botlab emulate printed no ports within 30 s")
        ports = dict(item.split("=", 1) for item in emu.stdout.readline().split())  # type: ignore[misc, union-attr]  # stdout=PIPE; key=value words
        places = [a for name, xy in CHECKPOINTS.items() for a in ("--set", f"robot.places.{name}={xy}")]
        run = subprocess.run([*_botlab(), "run", str(SPEED_RUN), "--backend", "mbot", "--port", ports["pico"],
                              "--lidar-port", ports["lidar"], *places, "--timeout", str(timeout_s),
                              "--set", "robot.telemetry_timeout=1.0", "--out", str(folder / "run"), "--json"],
                             cwd=folder, capture_output=True, text=True, timeout=timeout_s + 60)
    finally:
        if emu.poll() is None:
            emu.send_signal(signal.SIGTERM)          # the emulator writes --truth on exit
            try:
                emu.wait(timeout=15)
            except subprocess.TimeoutExpired:
                emu.kill()
    if not run.stdout.strip():
        raise RuntimeError(f"botlab run printed no summary: {run.stderr[-500:]}")
    summary = json.loads(run.stdout)
    return summary, true_errors(summary, load_truth(truth))


def bench_emulated(seed: int = 1, lap: str = "MappingLap", targets: dict | None = None) -> tuple[dict, str]:
    """The bench: one emulated run, the checkpoints of each lap with their true errors [m], the
    scored lap (`lap`) judged, and the load average before and after (1-minute)."""
    wanted = resolve(TARGETS, targets)
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="botlab-bench-emulated-") as tmp:
        summary, rows = run_emulated(Path(tmp), seed=seed)
    load_after = os.getloadavg()[0]
    laps = {name: [r for r in rows if r["node"].endswith(name)] for name in LAPS}
    scored = laps.get(lap, [])
    figures = {"checkpoint_error_m": max((r["true_error_m"] for r in scored), default=None),
               "checkpoints_declared": len(scored)}
    missed = judge(wanted, figures)
    payload = {"bench": "emulated", "seed": seed, "scored_lap": lap, "status": summary.get("status"),
               "reason": summary.get("reason"), "load_average": [round(load_before, 2), round(load_after, 2)],
               "laps": {name: {"checkpoints": len(rs),
                               "worst_true_error_m": max((r["true_error_m"] for r in rs), default=None),
                               "worst_estimate_error_m": max((r["estimate_error_m"] for r in rs), default=None)}
                        for name, rs in laps.items()},
               "checkpoints": rows, **report(wanted, figures, missed)}
    lines = [f"bench emulated: the speed run on `botlab emulate` (drive_maze, seed {seed}) in real time; "
             f"load average {load_before:.1f} -> {load_after:.1f}; run {summary.get('status')}", "",
             "| lap | checkpoints | worst true error [m] | worst estimate error [m] |", "|---|---|---|---|"]
    for name, s in payload["laps"].items():
        worst = "-" if s["worst_true_error_m"] is None else f"{s['worst_true_error_m']:.4f}"
        est = "-" if s["worst_estimate_error_m"] is None else f"{s['worst_estimate_error_m']:.4f}"
        lines.append(f"| {name} | {s['checkpoints']} | {worst} | {est} |")
    lines += ["", f"scored: {lap}; " + verdict(wanted, missed)]
    return payload, "\n".join(lines)

"""The true error at each checkpoint of a run on the emulated robot, which has no ground truth.

`botlab emulate --truth TRUTH.csv` records the simulated robot's true pose at every tick it
publishes, stamped with the telemetry's utime; a run's `waypoint_reached` events carry the utime
of the pose estimate they were declared on (`estimate_utime`). This joins the two: for each
checkpoint, the true pose when the robot was where it declared it was, its distance to the goal
(what the speed run's event scores in sim), and the estimate's own error then.

    botlab emulate --world drive_maze --seed 1 --truth /tmp/truth.csv --report /tmp/emu.json &
    botlab run missions/compete_speed_run.yaml --backend mbot --port PICO --lidar-port LIDAR --out /tmp/run
    kill %1; python tools/emulated_checkpoints.py /tmp/run/summary.json /tmp/truth.csv [--json]

Exit status 0, or 2 when an event has no utime or falls outside the truth's time span.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))      # run from a checkout

from botlab.behaviors.emulated import load_truth, true_errors  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("summary", help="the run's summary.json")
    parser.add_argument("truth", help="the emulator's --truth CSV")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    summary = json.load(open(args.summary))
    truth = load_truth(args.truth)
    try:
        rows = true_errors(summary, truth)
    except ValueError as e:
        print(f"emulated_checkpoints: {e}", file=sys.stderr)
        return 2
    worst = max((r["true_error_m"] for r in rows), default=None)
    if args.json:
        print(json.dumps({"status": summary.get("status"), "checkpoints": rows, "true_error_max_m": worst}))
        return 0
    print(f"{'node':<28} {'#':>2} {'t [s]':>7} {'true error [m]':>15} {'estimate error [m]':>19}")
    for r in rows:
        print(f"{r['node'].rsplit('/', 1)[-1]:<28} {r['index']:>2} {r['t']:>7.2f} {r['true_error_m']:>15.4f} "
              f"{r['estimate_error_m']:>19.4f}")
    print(f"status {summary.get('status')}; worst true checkpoint error {worst} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())

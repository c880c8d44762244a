"""`botlab calibrate`: wheel speed calibration on a connected robot, by
`plugins.control.CalibrationProcedure` (report Table II).

The robot spins on the spot (both motors get the same raw duty, so in each wheel's outward-axis
frame both wheels turn the same way) through duty steps 0 -> 1 and 0 -> -1, as the MBot's
`mbot_calibrate_classic` does; leave it room (about 0.25 m around it).

    with hal.connect("sim", world="empty", seed=1) as robot:
        result = run_calibration(robot)
        print(result["left"], result["right"])
        print(compare_with_sim(result, robot)["max_rel_error"])

    botlab calibrate [--backend sim] [--steps 21] [--hold 0.5] [--out calibration.json] [--json]

Exit 1 when the calibration failed (a wheel did not move, a fit is off).
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path

from botlab import hal
from botlab.plugins.control import CalibrationProcedure

from .common import EXIT_FAILED, EXIT_OK, emit, int_at_least, non_negative_int, parse_sets, positive_float

#: The calibration's eight numbers, in table order.
PARAMS = ("slope_pos", "intercept_pos", "slope_neg", "intercept_neg")


def run_calibration(robot, *, steps: int = 21, hold_time: float = 0.5, settle_time: float = 0.25,
                    rest_time: float = 0.5, max_duty: float = 1.0, min_speed: float = 0.3,
                    encoder_polarity: tuple[int, int] = (1, 1), on_step=None) -> dict:
    """Drive `robot` (connected `hal.Robot`) through the calibration and fit the lines.

    steps: duty steps per direction from 0 to max_duty (21, the MBot program's); hold_time [s]
    per step (0.5); settle_time [s] discarded at the start of each step (0.25); rest_time [s] at
    zero duty before each direction (0.5); min_speed [rad/s] a wheel must reach for a step to
    count; encoder_polarity: raw tick sign per wheel-frame turn. `on_step(robot, procedure)` is
    called after every control period (progress display, video frames).

    Returns {"left": {slope_pos, intercept_pos, slope_neg, intercept_neg}, "right": {...},
    "residuals": rms duty residual per branch, "points": steps used per branch, "warnings": [...],
    "ok": bool, "samples": [{"duty", "omega_left", "omega_right", "duration"}, ...] (rad/s, s),
    "duration_s": robot time taken [s]}. The robot is stopped at the end, also on error.
    """
    proc = CalibrationProcedure(steps=steps, hold_time=hold_time, settle_time=settle_time,
                                rest_time=rest_time, max_duty=max_duty, min_speed=min_speed,
                                ticks_per_rev=robot.info.ticks_per_rev, encoder_polarity=encoder_polarity)
    t0 = robot.clock.now()
    # A generous bound on the periods needed, so a robot without encoder readings cannot hang us.
    max_periods = int(2 * proc.total_time / robot.info.period) + 100
    try:
        robot.stop()
        robot.step()                       # a first reading, so every later delta is ours
        for _ in range(max_periods):
            if proc.done:
                break
            robot.set_motor_pwm(*proc.duties)
            robot.step()
            proc.update(robot.encoders())
            if on_step is not None:
                on_step(robot, proc)
    finally:
        robot.stop()
    cal = proc.result()
    out = cal.to_dict()
    if not proc.done:
        out["warnings"].append(f"procedure unfinished after {max_periods} periods (no encoder readings?)")
    out["ok"] = cal.ok and proc.done
    out["samples"] = [asdict(s) for s in proc.samples]
    out["duration_s"] = robot.clock.now() - t0
    return out


def compare_with_sim(result: dict, robot) -> dict:
    """Fitted vs the simulator's true motor calibration (sim backend only).

    Returns {"rows": [{"wheel", "param", "true", "fitted", "rel_error"}, ...] (8 rows),
    "max_rel_error": the largest |fitted - true| / |true|}. Raises hal.NotSupportedError on any
    other backend.
    """
    if robot.sim_extras is None:
        raise hal.NotSupportedError(f"compare_with_sim needs the sim backend, not '{robot.backend}'")
    truth = robot.sim_extras.true_motor_calibration()
    rows = []
    for wheel in ("left", "right"):
        for name in PARAMS:
            t = float(truth[wheel][name])
            f = float(result[wheel][name])
            rows.append({"wheel": wheel, "param": name, "true": t, "fitted": f,
                         "rel_error": abs(f - t) / abs(t) if t != 0 else abs(f - t)})
    return {"rows": rows, "max_rel_error": max(r["rel_error"] for r in rows)}


def format_table(comparison: dict) -> str:
    """The comparison as a text table (for the CLI and test logs)."""
    lines = [f"{'wheel':<6}{'param':<15}{'true':>11}{'fitted':>11}{'error':>8}"]
    for r in comparison["rows"]:
        lines.append(f"{r['wheel']:<6}{r['param']:<15}{r['true']:>11.6f}{r['fitted']:>11.6f}"
                     f"{100 * r['rel_error']:>7.2f}%")
    return "\n".join(lines)


# --------------------------------------------------------------------------- the command
def add_parser(sub) -> None:
    p = sub.add_parser("calibrate", help="measure the wheel duty/speed lines by driving (report Table II)")
    p.add_argument("--backend", default="sim", choices=hal.backend_names())
    p.add_argument("--world", default="empty")
    p.add_argument("--seed", type=non_negative_int, default=1)
    p.add_argument("--steps", type=int_at_least(3), default=21, help="duty steps per direction (default 21)")
    p.add_argument("--hold", type=positive_float, default=0.5, help="seconds per step (default 0.5)")
    p.add_argument("--out", default=None, help="write the calibration as JSON here")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    options = parse_sets(args.set)
    if args.backend == "sim":
        options.setdefault("world", args.world)
        options.setdefault("seed", args.seed)
    with hal.connect(args.backend, **options) as robot:
        show = sys.stderr.isatty() and not args.json

        def progress(r, proc):
            if show:
                print(f"\r  {proc.status:40s} {100 * proc.progress:5.1f} %", end="", file=sys.stderr)

        result = run_calibration(robot, steps=args.steps, hold_time=args.hold, on_step=progress)
        if show:
            print("", file=sys.stderr)
        comparison = compare_with_sim(result, robot) if robot.backend == "sim" else None
    payload = {k: result[k] for k in ("left", "right", "residuals", "points", "warnings", "ok", "duration_s")}
    if comparison is not None:
        payload["comparison"] = comparison
    if args.out:
        Path(args.out).write_text(json.dumps(payload, indent=2) + "\n")
    human = [f"calibration {'ok' if result['ok'] else 'FAILED'} in {result['duration_s']:.1f} s of robot time"]
    for wheel in ("left", "right"):
        line = result[wheel]
        human.append(f"  {wheel:5s}: slope_pos {line['slope_pos']:.6f}  intercept_pos {line['intercept_pos']:.6f}  "
                     f"slope_neg {line['slope_neg']:.6f}  intercept_neg {line['intercept_neg']:.6f}")
    human += [f"  warning: {w}" for w in result["warnings"]]
    if comparison is not None:
        human.append("against the simulator's true motors:\n" + format_table(comparison))
        human.append(f"  largest error {100 * comparison['max_rel_error']:.2f} %")
    if args.out:
        human.append(f"  wrote {args.out}")
    emit(args, payload, "\n".join(human))
    return EXIT_OK if result["ok"] else EXIT_FAILED

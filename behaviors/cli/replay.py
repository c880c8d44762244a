"""`botlab replay LOG`: run SLAM on an LCM log (behaviors.replay); the map, the trajectory and its
error against the log's reference pose. Exit 1 when the log cannot be replayed.
"""

from __future__ import annotations

from pathlib import Path

from botlab.hal import profiles as hal_profiles

from .common import EXIT_FAILED, EXIT_OK, UsageError, emit, non_negative_float, non_negative_int, positive_int


def add_parser(sub) -> None:
    p = sub.add_parser("replay", help="run SLAM on an LCM log; map, trajectory and its error")
    p.add_argument("log", help="LCM event log")
    p.add_argument("--slam", default="full", choices=["full", "mapping", "localization", "none"])
    p.add_argument("--map", default=None, help=".map file (localization)")
    p.add_argument("--particles", type=positive_int, default=1000)
    p.add_argument("--robot", default=None, help=f"robot profile: {', '.join(sorted(hal_profiles.PROFILES))} "
                                                 "(default: the one of the log's message generation)")
    p.add_argument("--truth-channel", default=None,
                   help="reference pose channel (default: GROUND_TRUTH_POSE, TRUE_POSE, MAEBOT_POSE, a "
                        "motion-capture channel, then SLAM_POSE: the first the log has)")
    p.add_argument("--channels", action="append", default=None, metavar="A,B",
                   help="read only these channels (repeatable)")
    p.add_argument("--ignore", action="append", default=None, metavar="CHANNEL",
                   help="leave this channel out, as if the log did not have it (repeatable)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the particle filter (default 0)")
    p.add_argument("--k1", type=non_negative_float, default=None,
                   help="action model rotational noise [rad^2/rad] (default 0.05, set for real robots' odometry)")
    p.add_argument("--k2", type=non_negative_float, default=None, help="action model translational noise [m^2/m] (default 0.025)")
    p.add_argument("--out", default="runs/replay")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def _channel_list(values: list[str] | None) -> list[str] | None:
    names = [n for v in values or () for n in v.split(",") if n]
    return names or None


def run(args) -> int:
    from ..replay import replay
    if not Path(args.log).is_file():
        raise UsageError(f"{args.log}: no such log file")
    summary = replay(args.log, args.out, slam=args.slam, map_path=args.map, particles=args.particles,   # ReplayError: main's
                     robot=args.robot, truth_channel=args.truth_channel, seed=args.seed, k1=args.k1, k2=args.k2,
                     progress=False if args.json else None, channels=_channel_list(args.channels),
                     ignore=_channel_list(args.ignore))
    ls = summary["log_summary"]
    warnings = ls.get("warnings", {})

    def count(v):
        return v.get("decoded", v.get("events")) if isinstance(v, dict) else v

    lines = [f"{args.log}: " + ", ".join(f"{ch} {count(v)}" for ch, v in ls.get("channels", {}).items())]
    roles = {k: v for k, v in summary["roles"].items() if v}
    lines.append(f"  {summary['generation']} messages, robot {summary['profile']}; read "
                 + ", ".join(f"{k} from {v}" for k, v in roles.items()))
    for w in summary["clock_warnings"]:
        lines.append(f"  clock: {w}")
    if any(warnings.values()) if isinstance(warnings, dict) else warnings:
        lines.append(f"  skipped: {warnings}")
    for p in summary.get("problems", ()):
        lines.append(f"  cannot replay: {p}")
    if "reference" in summary:
        r = summary["reference"]
        lines.append(f"  reference: {r['channel']} ({r['kind']})")
    if "ate" in summary:
        a = summary["ate"]
        lines.append(f"  {summary['slam']}: trajectory error RMS {a['rms']:.4f} m, mean {a['mean']:.4f}, "
                     f"median {a['median']:.4f}, std {a['std']:.4f}, min {a['min']:.4f}, max {a['max']:.4f}")
    if "ate_dead_reckoning" in summary:
        lines.append(f"  dead reckoning: trajectory error RMS {summary['ate_dead_reckoning']['rms']:.4f} m")
    if "ate" in summary:
        lines.append("  (errors after the rigid alignment that best fits the reference, as report Table V; "
                     "ate_unaligned in the JSON)")
    lines.append(f"  {summary['scans']} scans in {summary['wall_time_s']:.2f} s wall "
                 f"({summary['cpu_time_s']:.2f} s CPU); wrote {Path(args.out) / 'summary.json'}")
    emit(args, summary, "\n".join(lines))
    return EXIT_FAILED if summary.get("problems") else EXIT_OK

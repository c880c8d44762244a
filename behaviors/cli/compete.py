"""`botlab compete` and `botlab report`: batches of episodes of a competition event, and their
report (behaviors.compete). `botlab bench compete` is compete's bench (behaviors.compete.bench),
wired by behaviors.cli.bench.

    botlab compete EVENT --mission M [--worlds W ...] [--seeds 1-100] [--workers N]
                   [--cluster ADDRESS] [--sweep key=v1,v2,...] [--set key=value] [--out DIR]
                   [--traces failed|all|none] [--min-success RATE] [--json]
    botlab report DIR [DIR ...] [--out DIR] [--json]
    botlab bench compete [--episodes 100] [--workers 1,2] [--world maze:rows=2,cols=2] [--target speedup=1.8] [--json]

Exit status of compete: 0 when every episode has a result (robots may have failed the event:
that is a result), 1 when an episode could not run (ERROR) or the success rate is below
`--min-success`, 2 on bad input (found before any episode starts), 130 when interrupted (every
finished episode is kept; the same command resumes).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .common import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, UsageError, fraction, positive_float, positive_int

DEFAULT_SEEDS = "1-10"


def add_parser(sub) -> None:
    """Add `compete` and `report` to the `botlab` subcommands."""
    p = sub.add_parser("compete", help="run a competition event over worlds x seeds x sweep points; resumable results table")
    p.add_argument("event", help="speed_run, stack, maze, or an event YAML file")
    p.add_argument("--mission", default=None, help="mission YAML file (default: the event's)")
    p.add_argument("--worlds", nargs="+", action="extend", default=None, metavar="WORLD",
                   help="worlds (built-in names, files, maze specs; a maze spec without seed= is a new maze per "
                        "seed); default: the event's arenas")
    p.add_argument("--seeds", default=DEFAULT_SEEDS, help=f"episode seeds: 1-100, 7, 1,3,10-12 (default {DEFAULT_SEEDS})")
    p.add_argument("--workers", type=positive_int, default=None, help="parallel episodes (default: every core; on Ray: its CPUs)")
    p.add_argument("--cluster", default=None, metavar="ADDRESS",
                   help="run on Ray: auto, an address such as 127.0.0.1:6379, or local (needs botlab[cluster])")
    p.add_argument("--sweep", action="append", default=None, metavar="KEY=V1,V2",
                   help="sweep a mission parameter, robot.* option or arena.* randomization (repeatable: every combination)")
    p.add_argument("--set", action="append", default=None, metavar="KEY=VALUE", help="fixed override for every episode")
    p.add_argument("--out", default=None, help="output folder (default runs/compete/EVENT)")
    p.add_argument("--traces", default="failed", choices=["failed", "all", "none"],
                   help="keep each episode's trace.jsonl.gz for: failed episodes (default), all, none")
    p.add_argument("--time-limit", type=positive_float, default=None, metavar="S",
                   help="stop an episode after this many seconds of robot time (default: the event's)")
    p.add_argument("--min-success", type=fraction, default=0.0, metavar="RATE",
                   help="exit 1 when the success rate is below this fraction (default 0)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)

    p = sub.add_parser("report", help="HTML and Markdown report of compete folders: leaderboard, plots, failures")
    p.add_argument("folders", nargs="+", metavar="DIR")
    p.add_argument("--out", default=None, help="where to write report.html and report.md (default: the first DIR)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    return cmd_report(args) if args.command == "report" else cmd_compete(args)


def cmd_compete(args) -> int:
    """A PlanError (bad input, found before any episode starts), TableError or EngineError is
    main's to report (exit 2)."""
    from ..compete.batch import plan_batch, run_batch
    from ..compete.engines import make_engine
    if args.cluster:
        import importlib.util
        if importlib.util.find_spec("ray") is None:
            raise UsageError("--cluster needs Ray, which is not installed: pip install 'botlab-robotics[cluster]'")
    plan = plan_batch(args.event, args.mission, worlds=args.worlds, seeds=args.seeds, sweep=args.sweep,
                      sets=args.set, traces=args.traces, time_limit_s=args.time_limit)
    out = Path(args.out or f"runs/compete/{plan.event.name}")
    engine = make_engine(args.workers, args.cluster)
    done = run_batch(plan, out, engine, progress=False if args.json else None)
    payload = _payload(plan, out, done)
    emit_human = _human(plan, out, done, payload)
    if args.json:
        print(json.dumps(payload, sort_keys=True, default=str))
    else:
        print(emit_human)
    if done["interrupted"]:
        print(f"botlab compete: interrupted; {done['ran']} episodes of this run are in {out / 'results.jsonl'}; "
              "the same command resumes", file=sys.stderr)
        return EXIT_INTERRUPTED
    if done["errors"] or payload["success_rate"] < args.min_success:
        return EXIT_FAILED
    return EXIT_OK


def _payload(plan, out: Path, done: dict) -> dict:
    from ..compete.report import leaderboard, wilson
    results = done["results"]
    k = sum(1 for r in results if r.get("success"))
    n = len(results)
    rows = leaderboard(results, plan.event)
    wall = done["wall_time_s"]
    return {"event": plan.event.name, "mission": plan.mission_shown, "out": str(out),
            "results": str(out / "results.jsonl"), "planned": done["planned"], "finished": n, "ran": done["ran"],
            "skipped": done["skipped"], "errors": done["errors"], "interrupted": done["interrupted"],
            "successes": k, "success_rate": k / n if n else 0.0, "ci95": list(wilson(k, n)),
            "wall_time_s": wall, "episodes_per_min": round(60 * done["ran"] / wall, 2) if wall > 0 and done["ran"] else None,
            "engine": done["engine"], "torn_lines_dropped": done["torn_lines_dropped"],
            "garbled_lines_moved": done.get("garbled_lines_moved", 0),
            "leaderboard": [{key: row[key] for key in ("rank", "point_label", "point", "n", "successes", "success_rate",
                                                        "ci95", "score_mean", "score_std", "time_median",
                                                        "pose_error_median", "columns")} for row in rows]}


def _human(plan, out: Path, done: dict, payload: dict) -> str:
    from ..compete.progress import format_duration
    lo, hi = payload["ci95"]
    eng = done["engine"]
    where = f"{eng['engine']} x{eng['workers']}" + (f" at {eng['address']}" if eng.get("address") else "")
    rate = f", {payload['episodes_per_min']}/min" if payload["episodes_per_min"] else ""
    lines = [f"compete {plan.event.name}: {payload['finished']}/{payload['planned']} episodes "
             f"({done['ran']} ran, {done['skipped']} already in the table) in {format_duration(done['wall_time_s'])} "
             f"on {where}{rate}",
             f"  success {payload['successes']}/{payload['finished']} = {100 * payload['success_rate']:.1f} % "
             f"(95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)" + (f", {done['errors']} errors" if done["errors"] else "")]
    if done["torn_lines_dropped"]:
        lines.append("  dropped a torn last line of results.jsonl (a killed run); that episode ran again")
    if done.get("garbled_lines_moved"):
        n = done["garbled_lines_moved"]
        lines.append(f"  moved {n} garbled line{'s' if n > 1 else ''} of results.jsonl to results.garbled; "
                     f"{'their episodes' if n > 1 else 'its episode'} ran again")
    if len(payload["leaderboard"]) > 1 or plan.sweep:
        lines.append(f"  {'rank':4s}  {'sweep point':32s} {'success':>16s}  score ({plan.event.better} is better)")
        for row in payload["leaderboard"][:20]:
            score = "-" if row["score_mean"] is None else f"{row['score_mean']:.3f}"
            lines.append(f"  {row['rank']:4d}  {row['point_label'][:32]:32s} {row['successes']:>6d}/{row['n']:<4d} "
                         f"{100 * row['success_rate']:5.1f} %  {score}")
    from ..compete.report import failure_groups
    groups = failure_groups(done["results"])
    if groups:
        lines.append("  failures: " + ", ".join(f"{len(items)} {name}" for name, items in groups[:6]))
    lines.append(f"  wrote {out / 'results.jsonl'}; the report: botlab report {out}")
    return "\n".join(lines)


def cmd_report(args) -> int:
    from ..compete.report import build_report
    written = build_report(args.folders, out=args.out)      # a ReportError: main's to report (exit 2)
    if args.json:
        print(json.dumps(written, sort_keys=True, default=str))
    else:
        lines = []
        for ev in written["events"]:
            top = ev["leaderboard"][0] if ev["leaderboard"] else None
            lines.append(f"{ev['event']}: {ev['episodes']} episodes in {ev['folder']}"
                         + (f"; best {top['point_label']} ({top['successes']}/{top['n']} succeeded)" if top else ""))
        lines.append(f"  wrote {written['html']} and {written['markdown']} "
                     f"and {len(written['plots'])} plots")
        print("\n".join(lines))
    return EXIT_OK

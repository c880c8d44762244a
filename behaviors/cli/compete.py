"""`botlab compete`, `botlab report` and `botlab bench compete` (registered by behaviors.cli).

    botlab compete EVENT --mission M [--worlds W ...] [--seeds 1-100] [--workers N]
                   [--cluster ADDRESS] [--sweep key=v1,v2,...] [--set key=value] [--out DIR]
                   [--traces failed|all|none] [--min-success RATE] [--json]
    botlab report DIR [DIR ...] [--out DIR] [--json]
    botlab bench compete [--episodes 100] [--workers 1,2] [--world maze:rows=2,cols=2] [--target speedup=1.8] [--json]

Exit status of compete: 0 when every episode has a result (robots may have failed the event:
that is a result), 1 when an episode could not run (ERROR) or the success rate is below
`--min-success`, 2 on bad input (found before any episode starts), 130 when interrupted (every
finished episode is kept; the same command resumes). `bench compete` exits 1 when a target is
missed: the speedup of the most workers over the fewest, and every episode's outcome the same
under every worker count.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
DEFAULT_SEEDS = "1-10"
BENCH_WORLD = "maze:rows=2,cols=2"
BENCH_TARGET_SPEEDUP = 1.8


def _bench_targets():
    from ..targets import Target
    return (Target("speedup", BENCH_TARGET_SPEEDUP, ">=", "x",
                   "episodes per wall minute with the most workers / with the first count, worker start-up included"),
            Target("outcome_differences", 0, "<=", "episodes",
                   "episodes whose outcome differs between worker counts"))

#: `bench compete` runs its episodes in this many rounds, the worker counts taking turns (1, 2
#: then 2, 1: a steady drift of the host's speed falls on both alike). Each round ends with a
#: tail in which a worker idles, so more rounds would cost the pool more than they balance.
BENCH_ROUNDS = 2


def add_parsers(sub) -> None:
    """Add `compete` and `report` to the `botlab` subcommands."""
    from ..argtypes import fraction, positive_float, positive_int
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
    p.set_defaults(func=cmd_compete)

    p = sub.add_parser("report", help="HTML and Markdown report of compete folders: leaderboard, plots, failures")
    p.add_argument("folders", nargs="+", metavar="DIR")
    p.add_argument("--out", default=None, help="where to write report.html and report.md (default: the first DIR)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_report)


def _fail(args, message: str) -> int:
    print(f"botlab {args.command}:" + ("\n" if "\n" in message else " ") + message, file=sys.stderr)
    return EXIT_USAGE


def cmd_compete(args) -> int:
    from .batch import PlanError, plan_batch, run_batch
    from .engines import EngineError, make_engine
    from .table import TableError
    if args.cluster:
        import importlib.util
        if importlib.util.find_spec("ray") is None:
            return _fail(args, "--cluster needs Ray, which is not installed: pip install 'botlab-robotics[cluster]'")
    try:
        plan = plan_batch(args.event, args.mission, worlds=args.worlds, seeds=args.seeds, sweep=args.sweep,
                          sets=args.set, traces=args.traces, time_limit_s=args.time_limit)
    except PlanError as e:
        return _fail(args, "\n".join(e.problems))
    out = Path(args.out or f"runs/compete/{plan.event.name}")
    engine = make_engine(args.workers, args.cluster)
    try:
        done = run_batch(plan, out, engine, progress=False if args.json else None)
    except (TableError, EngineError) as e:
        return _fail(args, str(e))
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
    from ..report import leaderboard, wilson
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
    from .progress import format_duration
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
    from ..report import failure_groups
    groups = failure_groups(done["results"])
    if groups:
        lines.append("  failures: " + ", ".join(f"{len(items)} {name}" for name, items in groups[:6]))
    lines.append(f"  wrote {out / 'results.jsonl'}; the report: botlab report {out}")
    return "\n".join(lines)


def cmd_report(args) -> int:
    from ..report import ReportError, build_report
    try:
        written = build_report(args.folders, out=args.out)
    except ReportError as e:
        return _fail(args, str(e))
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


# --------------------------------------------------------------------------- bench compete

#: The peer of `bench compete`: a fixed pure-Python loop (the interpreter work an episode is
#: mostly made of, with no memory traffic and no I/O), in one process, then in N at once. Its
#: speedup is what this machine's cores give any CPU-bound Python work: on a virtual machine
#: whose cores are hyperthreads of one physical core, well under N.
_REFERENCE_LOOP = "x = 0\nfor i in range(12_000_000):\n    x += i * i % 7\n"


class _KeptOpen:
    """An engine whose pool outlives one `run_batch` (the bench's rounds): started once, closed
    by `shut()` (or at once on Ctrl-C)."""

    def __init__(self, engine):
        self.engine, self.started = engine, False

    def __getattr__(self, name):
        return getattr(self.engine, name)

    def start(self) -> None:
        if not self.started:
            self.engine.start()
            self.started = True

    def close(self, cancel: bool = False) -> None:
        if cancel:
            self.shut(cancel=True)

    def shut(self, cancel: bool = False) -> None:
        if self.started:
            self.engine.close(cancel=cancel)
            self.started = False


def reference_scaling(n: int) -> dict:
    """Wall time [s] of the reference loop in 1 process and in `n` processes at once, and the
    throughput ratio n * t1 / tn."""
    import subprocess
    import time

    def timed(k: int) -> float:
        t0 = time.monotonic()
        procs = [subprocess.Popen([sys.executable, "-c", _REFERENCE_LOOP]) for _ in range(k)]
        for proc in procs:
            proc.wait()
        return time.monotonic() - t0

    t1, tn = timed(1), timed(n)
    return {"processes": n, "one_s": round(t1, 3), "all_s": round(tn, 3), "speedup": round(n * t1 / tn, 3)}


def cmd_bench_compete(args) -> int:
    """Throughput of the maze event with 1 worker, then 2 (or `--workers`), in the same run;
    their ratio, and whether every episode's outcome is the same under both."""
    from ..targets import judge, report, resolve, verdict
    from .batch import PlanError, outcome, plan_batch, run_batch
    from .engines import LocalPool
    wanted = resolve(_bench_targets(), getattr(args, "target_values", None))
    episodes = int(getattr(args, "episodes", None) or 100)
    counts = list(getattr(args, "workers", None) or [1, 2])     # parsed by argtypes.positive_int_list
    world = args.world if getattr(args, "world", "drive_maze") not in (None, "drive_maze") else BENCH_WORLD
    mission = Path("missions/maze_explore.yaml")
    if not mission.exists():                 # run from elsewhere: the checkout's own
        mission = Path(__file__).resolve().parents[2] / "missions" / "maze_explore.yaml"
    # The episodes in rounds, the worker counts taking turns (first in one round, last in the
    # next), each count's pool kept open from round to round: the cores' speed drifts with the
    # host's other load, and turns spread that drift over every count alike.
    rounds = max(1, min(BENCH_ROUNDS, episodes))
    bounds = [round(episodes * k / rounds) for k in range(rounds + 1)]
    try:
        plans = [plan_batch("maze", str(mission), worlds=[world], seeds=f"{a + 1}-{b}", traces="none")
                 for a, b in zip(bounds, bounds[1:]) if b > a]
    except PlanError as e:
        return _fail(args, "\n".join(e.problems))
    show = sys.stderr.isatty() and not args.json
    load0 = os.getloadavg()
    # The peer before and after the runs.
    peers = [reference_scaling(max(counts))] if len(counts) > 1 else []
    pools = {n: _KeptOpen(LocalPool(n)) for n in counts}
    walls = {n: 0.0 for n in counts}
    results = {n: [] for n in counts}
    with tempfile.TemporaryDirectory(prefix="botlab-bench-compete-") as tmp:
        try:
            for k, plan in enumerate(plans):
                for n in (counts if k % 2 == 0 else counts[::-1]):
                    done = run_batch(plan, Path(tmp) / f"w{n}" / f"r{k}", pools[n], progress=show)
                    walls[n] += done["wall_time_s"]
                    results[n] += done["results"]
                    if done["interrupted"]:
                        return EXIT_INTERRUPTED
        finally:
            for pool in pools.values():
                pool.shut()
    runs, outcomes = [], []
    for n in counts:
        rs, wall = results[n], walls[n]
        k = max(len(rs), 1)
        runs.append({"workers": n, "episodes": len(rs), "wall_time_s": round(wall, 3),
                     "episodes_per_min": round(60 * len(rs) / wall, 2) if wall else None,
                     "episode_wall_mean_s": round(sum(r.get("wall_time_s") or 0 for r in rs) / k, 3),
                     "episode_cpu_mean_s": round(sum(r.get("cpu_time_s") or 0 for r in rs) / k, 3),
                     "successes": sum(1 for r in rs if r.get("success")),
                     "errors": sum(1 for r in rs if r.get("status") == "ERROR")})
        outcomes.append({r["id"]: outcome(r) for r in rs})
    if peers:
        peers.append(reference_scaling(max(counts)))
    peer = ({"processes": peers[0]["processes"], "runs": peers,
             "speedup": round(sum(p["speedup"] for p in peers) / len(peers), 3)} if peers else None)
    load1 = os.getloadavg()
    base = runs[0]["episodes_per_min"]
    for r in runs:
        r["speedup"] = round(r["episodes_per_min"] / base, 3) if base else None
        # The speedup a quiet machine would give if only CPU time counted: N workers, each
        # episode costing what it cost here (contention shows as CPU per episode going up).
        r["cpu_bound_speedup"] = (round(r["workers"] * runs[0]["episode_cpu_mean_s"] / r["episode_cpu_mean_s"], 3)
                                  if r["episode_cpu_mean_s"] else None)
    same = all(o == outcomes[0] for o in outcomes[1:])
    differences = []                         # the first few episodes whose outcome changed, and how
    n_different = 0
    for n, other in zip(counts[1:], outcomes[1:]):
        for key, first in outcomes[0].items():
            n_different += other.get(key) != first
            if other.get(key) != first and len(differences) < 5:
                second = other.get(key) or {}
                differences.append({"id": key, "seed": first.get("seed"), "workers": [counts[0], n],
                                    "fields": {f: [first.get(f), second.get(f)] for f in sorted(set(first) | set(second))
                                               if first.get(f) != second.get(f)}})
    speedup = runs[-1]["speedup"] if len(runs) > 1 else None
    figures = {"speedup": speedup, "outcome_differences": n_different}
    missed = judge(wanted, figures)
    payload = {"bench": "compete", "event": "maze", "mission": "missions/maze_explore.yaml", "world": world,
               "episodes": episodes, "cores": os.cpu_count(), "runs": runs, "outcomes_identical": same,
               "differences": differences, **report(wanted, figures, missed),
               "speedup": speedup,
               "reference": peer,
               "load_average_before": [round(v, 2) for v in load0], "load_average_after": [round(v, 2) for v in load1],
               "rounds": len(plans),
               "note": "throughput counts worker start-up; the worker counts take turns over the rounds; "
                       "other load on the machine lowers the speedup (see the reference)"}
    human = [f"bench compete: maze on {world}, {episodes} episodes, {os.cpu_count()} cores "
             f"(load average {load0[0]:.2f} before, {load1[0]:.2f} after)"]
    for r in runs:
        human.append(f"  {r['workers']} worker(s): {r['wall_time_s']:.1f} s, {r['episodes_per_min']:.1f} episodes/min, "
                     f"speedup {r['speedup']:.2f}x; {r['episode_cpu_mean_s']:.2f} s CPU per episode "
                     f"(CPU-bound speedup {r['cpu_bound_speedup']:.2f}x); {r['successes']}/{r['episodes']} succeeded")
    if peer:
        human.append(f"  peer, a pure-Python loop: {peer['processes']} processes at once give "
                     f"{peer['speedup']:.2f}x the throughput of one (before the runs "
                     f"{peers[0]['speedup']:.2f}x, after {peers[-1]['speedup']:.2f}x): what these cores give "
                     "any CPU-bound Python")
    human.append(f"  per-episode outcomes identical across worker counts: {'yes' if same else 'NO'}; "
                 f"target speedup >= {wanted['speedup'].value:g}x")
    human.append(verdict(wanted, missed))
    if args.json:
        print(json.dumps(payload, sort_keys=True))
        if missed:
            print("botlab bench compete: targets missed:\n" + "\n".join(f"  - {m}" for m in missed), file=sys.stderr)
    else:
        print("\n".join(human))
    return EXIT_FAILED if missed else EXIT_OK

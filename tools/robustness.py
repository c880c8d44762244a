"""The robustness matrix: the three events over the space they define, run with `botlab compete`
and written up in docs/robustness.md (`make robustness`; long, not part of CI).

    python tools/robustness.py run --tag after                     # every cell of tools/robustness_matrix.yaml
    python tools/robustness.py run --tag before --seeds-per-cell 10 --only stack
    python tools/robustness.py report --tag after --beside before --doc docs/robustness.md

`run` puts each cell's batch in runs/robustness/TAG/EVENT/CELL (resumable: a cell that is done is
skipped by `botlab compete` itself). `report` reads the batches: per cell the success rate with its
95 % Wilson interval, and the failure groups, each with its first cause (the last reason a leaf
of the tree gave before the run ended, from the episode's trace) and the episodes' seeds.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import re
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from botlab.behaviors.compete.table import read_results  # noqa: E402
from botlab.behaviors.compete.report import wilson  # noqa: E402

MATRIX = ROOT / "tools" / "robustness_matrix.yaml"
RUNS = ROOT / "runs" / "robustness"


def load_matrix(path: Path = MATRIX) -> dict[str, list[dict]]:
    return yaml.safe_load(path.read_text())


def slug(label: str) -> str:
    """A folder name for a cell's label ('calibration +10 %' -> 'calibration-plus10')."""
    text = re.sub(r"\+(?=\d)", " plus", label.lower())
    text = re.sub(r"(?<![a-z0-9])-(?=\d)", " minus", text)
    return re.sub(r"[^a-z0-9]+", "-", text).strip("-")


def first_seeds(seeds: str, n: int | None, start: int | None = None) -> str:
    """The cell's seed range, cut to its first `n` (and moved to begin at `start`, for a pilot
    on other seeds than the matrix's)."""
    lo, _, hi = seeds.partition("-")
    lo, hi = int(lo), int(hi or lo)
    if start is not None:
        lo, hi = start, start + (hi - lo)
    return f"{lo}-{min(hi, lo + n - 1) if n else hi}"


def command(event: str, cell: dict, out: Path, seeds_per_cell: int | None, workers: int,
            first_seed: int | None = None) -> list[str]:
    cmd = [sys.executable, "-m", "botlab.behaviors.cli", "compete", event, "--worlds", cell["worlds"],
           "--seeds", first_seeds(str(cell["seeds"]), seeds_per_cell, first_seed), "--out", str(out),
           "--workers", str(workers),
           "--json"]
    for s in cell.get("set", []):
        cmd += ["--set", s]
    return cmd


def shown(cmd: list[str]) -> str:
    """The command as a user types it (without this machine's --out, --workers and --json)."""
    args, skip = [], False
    for a in cmd[3:]:
        if skip:
            skip = False
        elif a in ("--out", "--workers"):
            skip = True
        elif a != "--json":
            args.append(a)
    return "botlab " + " ".join(f'"{a}"' if any(c in a for c in " ,*") else a for a in args)


def run(tag: str, only: list[str] | None, seeds_per_cell: int | None, workers: int, runs: Path = RUNS,
        first_seed: int | None = None) -> None:
    matrix = load_matrix()
    for event, cells in matrix.items():
        if only and event not in only:
            continue
        for cell in cells:
            out = runs / tag / event / slug(cell["label"])
            cmd = command(event, cell, out, seeds_per_cell, workers, first_seed)
            t0 = time.monotonic()
            print(f"[{tag}] {event} / {cell['label']}: {shown(cmd)}", file=sys.stderr, flush=True)
            done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
            if done.returncode == 2:
                print(done.stderr, file=sys.stderr)
                raise SystemExit(2)
            (out / "command.txt").write_text(shown(cmd) + "\n")
            print(f"    {time.monotonic() - t0:.0f} s", file=sys.stderr, flush=True)


#: What decorators and composites say when a child fails: not a cause.
NOT_A_CAUSE = re.compile(r"forced to|final failure|failed, aborting|\[status: |succeeded \[")


def first_cause(episode_dir: Path) -> str | None:
    """The last reason a leaf gave (trace `why`) before the run ended, as 'leaf: message'."""
    trace = episode_dir / "trace.jsonl.gz"
    if not trace.exists():
        return None
    last = None
    with gzip.open(trace, "rt") as fh:
        for line in fh:
            why = {p: m for p, m in (json.loads(line).get("why") or {}).items() if not NOT_A_CAUSE.search(str(m))}
            if why:
                last = why
    if not last:
        return None
    path, message = max(last.items(), key=lambda kv: kv[0].count("/"))
    return f"{path.rsplit('/', 1)[-1]}: {message}"


def cause_of(episode_dir: Path, failure: str) -> str | None:
    """What made an episode fail: for a collision rule, the first collision (when, what it hit,
    the leaf that was driving: the run itself may have succeeded); otherwise `first_cause`."""
    if failure.startswith("collisions"):
        summary = episode_dir / "summary.json"
        events = json.loads(summary.read_text()).get("collision_events") if summary.exists() else None
        if events:
            e = events[0]
            leaf = str(e.get("leaf") or "?").rsplit("/", 1)[-1]
            return f"{leaf}: hit a {e.get('hit', '?')} at t={e.get('t')} s ({e.get('x')}, {e.get('y')})"
    return first_cause(episode_dir)


#: An estimate this far off the truth at the end of a failed run is named beside its first cause:
#: a leaf's last message ("no crate seen in a full turn") may only be what the drift led to.
ESTIMATE_OFF_M = 0.1
ESTIMATE_OFF_RAD = 0.1


def estimate_off(episode_dir: Path) -> tuple[float, float] | None:
    """(position [m], heading [rad]) error of the pose estimate at the end of the run, when
    either is beyond ESTIMATE_OFF_M / ESTIMATE_OFF_RAD; None otherwise (or without a summary)."""
    summary = episode_dir / "summary.json"
    if not summary.exists():
        return None
    s = json.loads(summary.read_text())
    pos, head = s.get("pose_error_m"), s.get("heading_error_rad")
    if pos is None or head is None:
        return None
    return (pos, head) if pos > ESTIMATE_OFF_M or abs(head) > ESTIMATE_OFF_RAD else None


def rescored(folder: Path, results: list[dict]) -> list[dict]:
    """`results` scored again by the event's rules of today, from each episode's summary.json
    (a batch run under older rules, e.g. the matrix before the fixes, is then compared on the
    same terms). A summary without the fork's stack capacity gets the default fork's."""
    from botlab.hal.forklift import ForkliftConfig
    from botlab.behaviors.compete.rules import load_event
    from botlab.behaviors.compete.scoring import score_run
    from botlab.sim2d.arena import arena
    batch = json.loads((folder / "batch.json").read_text())
    event = load_event(batch["event"])
    out = []
    for r in results:
        path = folder / "episodes" / r["id"] / "summary.json"
        if not path.exists() or r.get("status") == "ERROR":
            out.append(r)
            continue
        summary = json.loads(path.read_text())
        if "stack" in summary and "capacity" not in summary["stack"]:
            summary["stack"]["capacity"] = ForkliftConfig().stack_capacity
        world = arena(r["world"], r["seed"], event.randomize)
        places = {name: p.as_tuple() for name, p in world.places.items()}
        out.append({**r, **score_run(event, summary, places=places, checkpoints=len(world.checkpoints))})
    return out


def cell_stats(folder: Path, rescore: bool = False) -> dict | None:
    results = read_results(folder)
    if not results:
        return None
    if rescore:
        results = rescored(folder, results)
    n = len(results)
    ok = sum(1 for r in results if r.get("success"))
    lo, hi = wilson(ok, n)
    groups: dict[str, list[dict]] = {}
    for r in results:
        if not r.get("success"):
            groups.setdefault(r.get("failure") or r.get("status") or "failed", []).append(r)
    out = []
    for failure, rs in sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0])):
        causes = Counter((cause_of(folder / "episodes" / r["id"], failure) or r.get("reason") or "?") for r in rs)
        off = [e for e in (estimate_off(folder / "episodes" / r["id"]) for r in rs) if e is not None]
        out.append({"failure": failure, "count": len(rs), "seeds": sorted(r["seed"] for r in rs),
                    "causes": causes.most_common(3), "estimate_off": off})
    command_txt = folder / "command.txt"
    return {"n": n, "successes": ok, "rate": ok / n, "wilson": (lo, hi), "groups": out,
            "command": command_txt.read_text().strip() if command_txt.exists() else None,
            "figures": cell_figures(results)}


def cell_figures(results: list[dict]) -> dict:
    """What the must-shows read besides the rate: the event's time [s] (median, max), the worst
    checkpoint error of the cell [m] (speed run: the true distance at each declared checkpoint)
    and the collisions of all its episodes."""
    metrics = [r.get("metrics") or {} for r in results]
    times = sorted(m["time_s"] for m in metrics if isinstance(m.get("time_s"), (int, float)))
    worst = [m["checkpoint_error_max_m"] for m in metrics if isinstance(m.get("checkpoint_error_max_m"), (int, float))]
    return {"time_median_s": times[len(times) // 2] if times else None, "time_max_s": times[-1] if times else None,
            "checkpoint_error_max_m": max(worst) if worst else None,
            "collisions": sum(int(m.get("collisions") or 0) for m in metrics)}


def _figures(s: dict | None) -> str:
    if s is None:
        return "-"
    f = s["figures"]
    parts = []
    if f["time_median_s"] is not None:
        parts.append(f"time {f['time_median_s']:.0f} s (max {f['time_max_s']:.0f})")
    if f["checkpoint_error_max_m"] is not None:
        parts.append(f"worst checkpoint {100 * f['checkpoint_error_max_m']:.1f} cm")
    parts.append(f"{f['collisions']} collisions")
    return ", ".join(parts)


def _rate(s: dict | None) -> str:
    if s is None:
        return "-"
    lo, hi = s["wilson"]
    return f"{s['successes']}/{s['n']} = {100 * s['rate']:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


def report(tag: str, beside: str | None, doc: Path | None, runs: Path = RUNS, beside_runs: Path | None = None,
           tuned: str | None = None) -> str:
    matrix = load_matrix()
    lines = ["# Robustness: the three events across their whole space", "",
             "Generated by `make robustness` (`python tools/robustness.py run --tag after && python "
             "tools/robustness.py report ...`) from `tools/robustness_matrix.yaml`; not part of CI (it "
             "runs for hours on two cores). Success rate per cell with its 95 % Wilson interval; each "
             "failure group with its first cause (the last reason a leaf of the tree gave before the run "
             "ended) and the seeds, so any episode replays with the cell's command and `--seeds N`." +
             (f" The `{beside}` column is scored again by today's event rules from its episodes' summaries." if beside
              else ""), ""]
    for event, cells in matrix.items():
        lines += [f"## {event}", ""]
        head = f"| cell | {tag} | {tag}: figures |" + (f" {tuned} |" if tuned else "") + (f" {beside} |" if beside else "")
        lines += [head, "|---|---|---|" + ("---|" if tuned else "") + ("---|" if beside else "")]
        stats = {}
        for cell in cells:
            s = cell_stats(runs / tag / event / slug(cell["label"]))
            t = cell_stats(runs / tuned / event / slug(cell["label"])) if tuned else None
            b = cell_stats((beside_runs or runs) / beside / event / slug(cell["label"]), rescore=True) if beside else None
            stats[cell["label"]] = (s, b)
            lines.append(f"| {cell['label']} | {_rate(s)} | {_figures(s)} |" + (f" {_rate(t)} |" if tuned else "")
                         + (f" {_rate(b)} |" if beside else ""))
        lines.append("")
        for cell in cells:
            s, b = stats[cell["label"]]
            if s is None and b is None:
                continue
            command = s["command"] if s is not None and s["command"] else None
            lines.append(f"- **{cell['label']}**" + (f": `{command}`" if command else ": not run yet"))
            for name, st in ((tag, s), (beside, b)):
                if st is None:
                    continue
                for g in st["groups"]:
                    causes = "; ".join(f"{c} (x{k})" for c, k in g["causes"])
                    seeds = ", ".join(map(str, g["seeds"][:12])) + (" ..." if len(g["seeds"]) > 12 else "")
                    off = g.get("estimate_off") or []
                    drift = (f"; the estimate was off at the end in {len(off)} of them (up to "
                             f"{max(o[0] for o in off):.2f} m, {max(abs(o[1]) for o in off):.2f} rad)" if off else "")
                    lines.append(f"  - {name}: {g['count']} x `{g['failure']}`; first cause: {causes}{drift}; "
                                 f"seeds {seeds}")
        lines.append("")
    text = "\n".join(lines)
    if doc:
        write_section(doc, text)
    return text


BEGIN = "<!-- the matrix: generated by tools/robustness.py report; edits inside are overwritten -->"
END = "<!-- end of the generated matrix -->"


def write_section(doc: Path, text: str) -> None:
    """Put `text` between the BEGIN and END markers of `doc`, keeping what the document says
    around them (the fuzz figures, notes); a document without them gets the section first."""
    block = f"{BEGIN}\n{text}\n{END}\n"
    old = doc.read_text() if doc.exists() else ""
    if BEGIN in old and END in old:
        head, rest = old.split(BEGIN, 1)
        tail = rest.split(END, 1)[1].lstrip("\n")
        new = head + block + ("\n" + tail if tail else "")
    else:
        new = block + ("\n" + old if old else "")
    doc.write_text(new)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--tag", default="after")
    r.add_argument("--only", action="append", choices=["stack", "maze", "speed_run"])
    r.add_argument("--seeds-per-cell", type=int, default=None)
    r.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    r.add_argument("--runs", default=str(RUNS), help="where the batches go (default runs/robustness)")
    r.add_argument("--first-seed", type=int, default=None, help="start every cell's seeds here (a pilot on "
                                                                  "seeds the matrix does not use)")
    q = sub.add_parser("report")
    q.add_argument("--tag", default="after")
    q.add_argument("--beside", default=None, help="a second tag shown beside (the matrix before the fixes)")
    q.add_argument("--doc", default=None)
    q.add_argument("--runs", default=str(RUNS))
    q.add_argument("--beside-runs", default=None, help="where the --beside batches are (default --runs)")
    q.add_argument("--tuned", default=None, help="a tag run on the seeds the fixes were tuned on, shown beside")
    args = p.parse_args(argv)
    if args.cmd == "run":
        run(args.tag, args.only, args.seeds_per_cell, args.workers, Path(args.runs), args.first_seed)
    else:
        print(report(args.tag, args.beside, Path(args.doc) if args.doc else None, Path(args.runs),
                     Path(args.beside_runs) if args.beside_runs else None, args.tuned))
    return 0


if __name__ == "__main__":
    sys.exit(main())

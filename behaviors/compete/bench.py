"""`botlab bench compete`: the throughput of the maze event with 1 worker, then 2 (or
`--workers`), in the same run; their ratio, and whether every episode's outcome is the same under
both (behaviors.cli.bench wires it).

    botlab bench compete [--episodes 100] [--workers 1,2] [--world maze:rows=2,cols=2] [--target speedup=1.8] [--json]

It exits 1 when a target is missed: the speedup of the most workers over the fewest, and every
episode's outcome the same under every worker count.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

BENCH_WORLD = "maze:rows=2,cols=2"
BENCH_TARGET_SPEEDUP = 1.8


def _bench_targets():
    from ..bench.targets import Target
    return (Target("speedup", BENCH_TARGET_SPEEDUP, ">=", "x",
                   "episodes per wall minute with the most workers / with the first count, worker start-up included"),
            Target("outcome_differences", 0, "<=", "episodes",
                   "episodes whose outcome differs between worker counts"))

#: `bench compete` runs its episodes in this many rounds, the worker counts taking turns (1, 2
#: then 2, 1: a steady drift of the host's speed falls on both alike). Each round ends with a
#: tail in which a worker idles, so more rounds would cost the pool more than they balance.
BENCH_ROUNDS = 2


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


def bench_compete(episodes: int = 100, workers=(1, 2), world: str | None = None, targets: dict | None = None,
                  progress: bool = False) -> tuple[dict, str] | None:
    """Throughput of the maze event with 1 worker, then 2 (or `workers`), in the same run;
    their ratio, and whether every episode's outcome is the same under both. (payload, human
    text), or None when interrupted (Ctrl-C: the pools are shut). `world` None or drive_maze
    (`botlab bench`'s old shared default): BENCH_WORLD. A PlanError for a bad world."""
    from ..bench.targets import judge, report, resolve, verdict
    from .batch import outcome, plan_batch, run_batch
    from .engines import LocalPool
    wanted = resolve(_bench_targets(), targets)
    episodes = int(episodes or 100)
    counts = list(workers or [1, 2])            # parsed by cli.common.positive_int_list
    world = world if world not in (None, "drive_maze") else BENCH_WORLD
    mission = Path("missions/maze_explore.yaml")
    if not mission.exists():                 # run from elsewhere: the checkout's own
        mission = Path(__file__).resolve().parents[2] / "missions" / "maze_explore.yaml"
    # The episodes in rounds, the worker counts taking turns (first in one round, last in the
    # next), each count's pool kept open from round to round: the cores' speed drifts with the
    # host's other load, and turns spread that drift over every count alike.
    rounds = max(1, min(BENCH_ROUNDS, episodes))
    bounds = [round(episodes * k / rounds) for k in range(rounds + 1)]
    plans = [plan_batch("maze", str(mission), worlds=[world], seeds=f"{a + 1}-{b}", traces="none")
             for a, b in zip(bounds, bounds[1:]) if b > a]
    show = progress
    load0 = os.getloadavg()
    # The peer before and after the runs.
    peers = [reference_scaling(max(counts))] if len(counts) > 1 else []
    pools = {n: _KeptOpen(LocalPool(n)) for n in counts}
    walls = {n: 0.0 for n in counts}
    results: dict = {n: [] for n in counts}
    with tempfile.TemporaryDirectory(prefix="botlab-bench-compete-") as tmp:
        try:
            for k, plan in enumerate(plans):
                for n in (counts if k % 2 == 0 else counts[::-1]):
                    done = run_batch(plan, Path(tmp) / f"w{n}" / f"r{k}", pools[n], progress=show)
                    walls[n] += done["wall_time_s"]
                    results[n] += done["results"]
                    if done["interrupted"]:
                        return None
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
    differences: list = []                   # the first few episodes whose outcome changed, and how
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
    return payload, "\n".join(human)

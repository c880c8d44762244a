"""`botlab bench runner`: ticks per wall second of the botlab runner on a 51-node tree against the
same tree in bare py_trees, the same sim stepping in both.

Every bench returns (payload, human text) with `missed` (one sentence per missed target) and
`meets_targets` (behaviors.bench.targets), and takes its targets as overrides (`targets={...}`,
or `--target NAME=VALUE` on the command line, where `botlab bench` exits 1 on a miss).
"""

from __future__ import annotations

import time

from botlab import hal

from .targets import Target, judge, report, resolve, verdict

RUNNER_GROUPS = 10          # the 51-node tree: a parallel over 10 sequences of 4 leaves
TARGET_RUNNER_OVERHEAD = 2.0
RUNNER_TARGETS = (
    Target("overhead", TARGET_RUNNER_OVERHEAD, "<", "x",
           "botlab runner wall time / bare py_trees wall time, same tree, ticks and sim stepping"),
)


def _runner_mission(path, ticks: int) -> None:
    """Write the benchmark mission: 1 parallel + 10 sequences + 40 leaves = 51 nodes, all ticked
    every tick (each sequence: a blackboard check, two successes, one running leaf)."""
    group = ("      - sequence:\n          memory: false\n          children:\n"
             "            - check_blackboard: {key: /time, op: '>=', value: 0.0}\n"
             "            - result: {status: success}\n            - result: {status: success}\n"
             "            - result: {status: running}\n")
    text = ("mission: bench_runner\nrobot: {backend: sim, world: empty, seed: 1}\ntree:\n  parallel:\n"
            "    policy: success_on_all\n    children:\n" + group * RUNNER_GROUPS)
    path.write_text(text)


def _bare_py_trees(ticks: int) -> float:
    """The same tree built from py_trees' own behaviours, ticked with the same sim stepping."""
    import py_trees
    from py_trees.behaviours import Running, Success
    from py_trees.common import ParallelPolicy

    groups = []
    for g in range(RUNNER_GROUPS):
        groups.append(py_trees.composites.Sequence(f"g{g}", memory=False, children=[
            Success(f"c{g}"), Success(f"a{g}"), Success(f"b{g}"), Running(f"r{g}")]))
    root = py_trees.composites.Parallel("root", policy=ParallelPolicy.SuccessOnAll(), children=groups)
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(timeout=5.0)
    with hal.connect("sim", world="empty", seed=1) as robot:
        robot.step()
        t0 = time.perf_counter()
        for _ in range(ticks):
            robot.step()
            tree.tick()
        return time.perf_counter() - t0


def bench_runner(ticks: int = 3000, targets: dict | None = None) -> dict:
    """The runner against bare py_trees over `ticks` ticks; figures, and the judged targets."""
    import tempfile
    from pathlib import Path
    from ..mission import load_mission
    from ..runner import run_mission

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench_runner.yaml"
        wanted = resolve(RUNNER_TARGETS, targets)            # a bad override fails before the work
        _runner_mission(path, ticks)
        mission = load_mission(path)
        nodes = sum(1 for _ in mission.nodes())
        run_mission(mission, Path(tmp) / "warm", timeout=0.2, view=False)          # imports, kernels
        t0 = time.perf_counter()
        summary = run_mission(mission, Path(tmp) / "run", timeout=ticks * 0.02, view=False)
        ours = time.perf_counter() - t0
    bare = _bare_py_trees(summary["ticks"])
    figures = {"overhead": ours / bare}
    missed = judge(wanted, figures)
    return {"nodes": nodes, "ticks": summary["ticks"], "botlab_ticks_per_s": round(summary["ticks"] / ours, 1),
            "bare_py_trees_ticks_per_s": round(summary["ticks"] / bare, 1),
            "botlab_wall_s": round(ours, 3), "bare_py_trees_wall_s": round(bare, 3),
            "overhead": round(ours / bare, 2), **report(wanted, figures, missed)}


def format_bench_runner(r: dict, targets: dict | None = None) -> str:
    """The human text of `bench_runner`'s result `r` (`targets`: the overrides it was run with)."""
    return (f"runner bench: {r['nodes']}-node tree in sim, {r['ticks']} ticks (sim stepping included in both)\n"
            f"  botlab runner  : {r['botlab_ticks_per_s']:8.1f} ticks per wall second "
            "(trace, blackboard, summary, picture)\n"
            f"  bare py_trees  : {r['bare_py_trees_ticks_per_s']:8.1f} ticks per wall second\n"
            f"  overhead       : {r['overhead']:.2f}x   target < {r['targets']['overhead']:g}x\n"
            + verdict(resolve(RUNNER_TARGETS, targets), r["missed"]))

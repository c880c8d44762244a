"""Are two checkouts' episodes the same, field by field? (issue 17: a refactor keeps behaviour.)

Episodes are deterministic to the bit: the same mission, world and seed give the same ticks,
poses, scores and events on any machine. A change that only moves code must leave them so.

    python tools/same_episodes.py run --out /tmp/before                 # the fixed batch, this checkout
    python tools/same_episodes.py run --out /tmp/before --botlab /other/.venv/bin/botlab
    python tools/same_episodes.py compare /tmp/before /tmp/after        # exit 1 on any difference

The batch: 10 maze episodes (3x3, seeds 101-110), 5 stacking (2 crates, 101-105) and 5 speed runs
(drive_maze, 101-105), run with `botlab compete` and every trace kept. `compare` matches the
episodes by event and seed, and compares each results row and summary.json recursively, leaving
out what differs between two runs of one checkout: wall and CPU time, the worker, file paths.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

BATCH = [
    ("maze", "maze:rows=3,cols=3,cell=0.45..0.8,loops=0..0.4", "101-110"),
    ("stack", "crates:crates=2", "101-105"),
    ("speed_run", "drive_maze", "101-105"),
]

#: Keys whose values differ between two runs of the same checkout (time on this machine, the
#: worker's name, where the files went), at any depth.
VOLATILE = {"wall_time_s", "cpu_time_s", "real_time_factor", "node_time_s", "worker", "files",
            "replay", "file", "trace", "picture", "trajectory_picture", "trajectory_csv", "map", "log",
            "video", "recording"}


def run(out: Path, botlab: str, workers: int) -> int:
    for event, world, seeds in BATCH:
        dest = out / event
        if dest.exists():
            shutil.rmtree(dest)
        cmd = [botlab, "compete", event, "--worlds", world, "--seeds", seeds, "--out", str(dest),
               "--traces", "all", "--workers", str(workers), "--json"]
        print("$", " ".join(cmd), flush=True)
        done = subprocess.run(cmd, stdout=subprocess.DEVNULL)
        if done.returncode not in (0, 1):          # 1: some episode failed its event, still a result
            print(f"{event}: botlab compete exited {done.returncode}", file=sys.stderr)
            return 2
    return 0


def _episodes(root: Path) -> dict[tuple, tuple[dict, dict]]:
    """(event, seed, point) -> (results row, summary.json) of every episode under `root`."""
    out = {}
    for results in sorted(root.glob("*/results.jsonl")):
        for line in results.read_text().splitlines():
            row = json.loads(line)
            summary_file = results.parent / row.get("files", {}).get("summary.json", "")
            summary = json.loads(summary_file.read_text()) if summary_file.is_file() else {}
            out[(row["event"], row["seed"], row.get("point_label"))] = (row, summary)
    return out


def differences(a, b, path: str = "") -> list[str]:
    """Where `a` and `b` differ (VOLATILE keys left out), as 'path: a != b' lines."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            if k in VOLATILE:
                continue
            if k not in a or k not in b:
                out.append(f"{path}/{k}: {'missing' if k not in a else 'present'} != "
                           f"{'missing' if k not in b else 'present'}")
            else:
                out += differences(a[k], b[k], f"{path}/{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} items != {len(b)} items"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{path}[{i}]")]
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return []
    return [] if a == b and type(a) is type(b) else [f"{path}: {a!r} != {b!r}"]


def compare(first: Path, second: Path) -> int:
    a, b = _episodes(first), _episodes(second)
    if not a:
        print(f"{first}: no episodes", file=sys.stderr)
        return 2
    problems = [f"{k}: only in {first if k in a else second}" for k in sorted(set(a) ^ set(b), key=str)]
    fields = 0
    for key in sorted(set(a) & set(b), key=str):
        (row_a, sum_a), (row_b, sum_b) = a[key], b[key]
        diff = differences(row_a, row_b, "results") + differences(sum_a, sum_b, "summary")
        fields += _count(a[key])
        problems += [f"{key[0]} seed {key[1]}: {d}" for d in diff]
    for line in problems[:40]:
        print(line)
    same = len(set(a) & set(b))
    print(f"{same} episodes compared ({fields} values): "
          + ("identical" if not problems else f"{len(problems)} differences"))
    return 1 if problems else 0


def _count(value) -> int:
    if isinstance(value, dict):
        return sum(_count(v) for k, v in value.items() if k not in VOLATILE)
    if isinstance(value, (list, tuple)):
        return sum(_count(v) for v in value)
    return 1


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run the fixed batch")
    r.add_argument("--out", required=True)
    r.add_argument("--botlab", default=str(Path(sys.executable).with_name("botlab")),
                   help="the botlab command of the checkout to run (default: this Python's)")
    r.add_argument("--workers", type=int, default=2)
    c = sub.add_parser("compare", help="compare two batches field by field")
    c.add_argument("first")
    c.add_argument("second")
    args = parser.parse_args(argv)
    if args.cmd == "run":
        return run(Path(args.out), args.botlab, args.workers)
    return compare(Path(args.first), Path(args.second))


if __name__ == "__main__":
    sys.exit(main())

"""`botlab bench slam`: particle-filter update times (median wall time) beside report Table IV, and
the mapper's scans per wall second.

Every bench returns (payload, human text) with `missed` (one sentence per missed target) and
`meets_targets` (behaviors.bench.targets), and takes its targets as overrides (`targets={...}`,
or `--target NAME=VALUE` on the command line, where `botlab bench` exits 1 on a miss).
"""

from __future__ import annotations

from .targets import Target, judge, report, resolve, verdict

SLAM_TARGETS = (
    Target("ms_per_update_20k", 100.0, "<", "ms",
           "median wall time of one particle-filter update, 20 000 particles, all 300 beams: 10 Hz"),
    Target("mapper_scans_per_s", 1000.0, ">=", "scans/s", "mapper scans integrated per wall second, 800 x 800 grid"),
)


def bench_slam(targets: dict | None = None, counts=(100, 500, 1000, 10000, 20000, 50000), repeats: int = 7,
               n_scans: int = 3000) -> tuple[dict, str]:
    """Particle-filter update times beside report Table IV, and the mapper's scans per second.
    `counts` must include 20 000 (the target's particle count)."""
    from botlab.plugins.localization import benchmark_filter, format_benchmark
    from botlab.plugins.mapping import benchmark_mapper
    wanted = resolve(SLAM_TARGETS, targets)
    rows = benchmark_filter(counts=counts, beams=300, stride=1, repeats=repeats)
    mapper = benchmark_mapper(n_scans=n_scans)
    at_20k = next((r for r in rows if r["particles"] == 20000), None)
    figures = {"ms_per_update_20k": None if at_20k is None else at_20k["ms"],
               "mapper_scans_per_s": mapper["scans_per_second"]}
    missed = judge(wanted, figures)
    payload = {"bench": "slam", "filter": rows, "mapper": mapper, **report(wanted, figures, missed)}
    update = "not measured" if at_20k is None else f"{at_20k['ms']:.1f} ms (wall, median of {repeats})"
    human = ("slam bench (one core; 300-ray scan; wall time):\n" + format_benchmark(rows) + "\n"
             f"  20 000 particles, all beams: {update} per update "
             f"(target < {wanted['ms_per_update_20k'].value:g} ms: 10 Hz)\n"
             f"  mapper: {mapper['scans_per_second']:.0f} full scans per wall second on a {mapper['grid']} grid at "
             f"{mapper['resolution']} m (target >= {wanted['mapper_scans_per_s'].value:g})\n"
             + verdict(wanted, missed))
    return payload, human

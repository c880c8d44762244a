"""The fuzz suite, small: seeded mutations of the shipped missions, worlds, a .map, a log and of
expect checks give a located error or a result, never a traceback, a hang or runaway memory; the
viewer answers mutated requests below 500, never to a foreign Host or Origin (tests/fuzz.py; the
long run, `python -m tests.fuzz`, is in docs/robustness.md). BOTLAB_FUZZ_SCALE multiplies the counts."""

from __future__ import annotations

import os

from tests.fuzz import fuzz

SCALE = float(os.environ.get("BOTLAB_FUZZ_SCALE", "1"))


def test_mutated_inputs_give_located_errors_or_results_never_tracebacks():
    report = fuzz(missions=int(60 * SCALE), worlds=int(20 * SCALE), logs=max(1, int(3 * SCALE)), seed=21,
                  checks=0, requests=0)
    assert report["ok"], report["failures"][:3]
    assert report["kinds"]["mission"]["rejected"] > 0 and report["kinds"]["world"]["rejected"] > 0


def test_mutated_checks_and_viewer_requests_give_located_errors_or_answers():
    report = fuzz(missions=0, worlds=0, logs=0, seed=19, checks=int(60 * SCALE), requests=int(150 * SCALE))
    assert report["ok"], report["failures"][:3]
    checks, viewer = report["kinds"]["expect"], report["kinds"]["viewer"]
    assert checks["rejected"] > 0 and checks["accepted"] > 0          # refused at validate, and judged
    assert viewer["accepted"] > 0 and viewer["rejected"] > 0           # served, and refused


def test_a_case_is_charged_its_own_memory_not_the_pages_of_a_large_parent(tmp_path):
    from tests.fuzz import _run_case, _seeds
    ballast = bytearray(300 << 20)                  # the session that forks has grown by 300 MB
    ballast[::4096] = b"\1" * len(ballast[::4096])
    case = tmp_path / "m.yaml"
    case.write_bytes(_seeds("mission")[0].read_bytes())
    r = _run_case("mission", case)
    del ballast
    assert r["outcome"] in ("accepted", "rejected")
    assert r["peak_mb"] < 150, r

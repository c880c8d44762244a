"""behaviors/summary.py: RunSummary writes exactly the summary.json the runner wrote, and reads
it back; its fields are the schema's (behaviors/summary_schema.py), in the file's order."""

from __future__ import annotations

import json

from botlab.behaviors.mission import load_mission
from botlab.behaviors.runner import run_mission
from botlab.behaviors.summary import ALWAYS, RunSummary
from botlab.behaviors.summary_schema import SUMMARY

#: Fields the runner adds after judging the expectations (the checks cannot name them).
JUDGED_AFTER = {"expectations", "trace"}


def test_the_summary_fields_are_the_schemas():
    fields = [f for f in RunSummary.__dataclass_fields__ if f != "extra"]
    assert set(fields) == set(SUMMARY) | JUDGED_AFTER
    assert set(ALWAYS) <= set(fields)


def test_a_real_runs_summary_json_reads_back_and_writes_the_same_text(tmp_path):
    m = load_mission("missions/square.yaml", overrides={"loops": 1})
    summary = run_mission(m, tmp_path / "sq", view=False)
    assert isinstance(summary, RunSummary)
    text = (tmp_path / "sq" / "summary.json").read_text()
    assert summary.to_json() == text
    again = RunSummary.from_json(text)
    assert again == summary and again.to_json() == text
    assert RunSummary.read(tmp_path / "sq") == summary
    # read by key as by field, in the file's order
    assert summary["status"] == summary.status == "SUCCESS"
    assert list(summary) == list(json.loads(text))
    assert "map" not in summary and summary.get("map") is None


def test_absent_fields_stay_absent_nulls_stay_null_and_unknown_keys_are_kept():
    data = {"mission": "m", "status": "SUCCESS", "reason": "", "coverage": None, "map_accuracy": {"precision": 1.0},
            "from_a_newer_botlab": [1, 2]}
    s = RunSummary.from_dict(data)
    out = s.to_dict()
    assert out["coverage"] is None and out["map_accuracy"] == {"precision": 1.0}
    assert "waypoints_reached" not in out and "link" not in out
    assert out["expectations"] is None and out["final_pose"] is None      # every run's fields, null
    assert list(out)[-1] == "from_a_newer_botlab" and s.extra == {"from_a_newer_botlab": [1, 2]}

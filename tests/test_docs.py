"""The examples in README.md and docs/*.md run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def python_blocks():
    for doc in DOCS:
        for i, match in enumerate(re.finditer(r"```python\n(.*?)```", doc.read_text(), re.S)):
            yield pytest.param(match.group(1), id=f"{doc.name}#{i + 1}")


@pytest.mark.parametrize("code", list(python_blocks()))
def test_doc_example_runs(code, monkeypatch):
    monkeypatch.chdir(ROOT)           # examples name files of the repository (docs/examples/...)
    exec(compile(code, "<doc example>", "exec"), {"__name__": "__doc_example__"})


def test_the_mission_shown_in_the_docs_is_the_one_the_example_runs():
    shown = re.findall(r"```yaml\n(.*?)```", (ROOT / "docs" / "missions.md").read_text(), re.S)[0]
    assert shown == (ROOT / "docs" / "examples" / "there_and_back.yaml").read_text()


def test_readme_quickstart_is_the_makefile_and_ci():
    readme = (ROOT / "README.md").read_text()
    assert "make demo" in readme and "make test" in readme
    ci = (ROOT / ".ci" / "run").read_text()
    assert "make demo" in ci and "make test" in ci


def test_every_summary_field_a_check_may_name_is_in_the_docs():
    from behaviors.summary_schema import SUMMARY
    text = (ROOT / "docs" / "missions.md").read_text()
    section = text[text.index("## Checks: the language of `expect.checks`"):text.index("## Collisions")]
    table = section[section.index("| field | type | what |"):]
    assert [f for f in SUMMARY if f"`{f}`" not in table] == []

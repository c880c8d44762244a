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


def _table_blocks(text: str):
    """(line number, lines) of each run of lines starting with `|`, outside code fences."""
    block, start, fenced = [], 0, False
    for n, line in enumerate(text.splitlines() + [""], 1):
        if line.startswith("```"):
            fenced = not fenced
        if not fenced and line.lstrip().startswith("|"):
            if not block:
                start = n
            block.append(line)
            continue
        if block:
            yield start, block
            block = []


def _cells(row: str) -> int:
    """Cells of a GFM table row: split at pipes not escaped (a pipe in a code span splits too)."""
    return len(re.split(r"(?<!\\)\|", row.strip().strip("|")))


@pytest.mark.parametrize("doc", DOCS, ids=lambda d: d.name)
def test_every_table_in_the_docs_renders(doc):
    lines = doc.read_text().splitlines()
    for start, block in _table_blocks(doc.read_text()):
        where = f"{doc.name}:{start}"
        assert start == 1 or not lines[start - 2].strip(), f"{where}: a table needs a blank line before it"
        assert len(block) >= 2 and re.fullmatch(r"\|?(\s*:?-{3,}:?\s*\|)*\s*:?-{3,}:?\s*\|?", block[1].strip()), \
            f"{where}: a table's second line is its |---| separator (a row without its header does not render)"
        width = _cells(block[0])
        for i, row in enumerate(block):
            assert _cells(row) == width, f"{doc.name}:{start + i}: {_cells(row)} cells, the header has {width}"


def test_the_sim_options_the_docs_set_on_the_command_line_exist():
    # A mission's robot options are `--set robot.KEY`; the sim's groups one level down
    # (`robot.robot.slip`, `robot.lidar.dropout`): each such key the docs show is a real one.
    from botlab.hal.backends.sim import GROUPS, option_keys
    keys = {m for doc in DOCS for m in re.findall(r"--set '?robot\.([\w.]+)=", doc.read_text())}
    grouped = {k for k in keys if k.split(".")[0] in GROUPS}
    assert {"robot.slip", "lidar.dropout"} <= grouped               # docs/hal.md's, at least
    assert sorted(grouped - set(option_keys())) == []


def test_the_places_table_in_sim2d_md_is_the_worlds_places():
    # docs/sim2d.md lists each built-in world's places (and poses): the ones `botlab worlds` gives.
    from botlab.hal.backends.sim import builtin_worlds, describe_world
    text = (ROOT / "docs" / "sim2d.md").read_text()
    rows = {m[0]: m[1] for m in re.findall(r"^\| `([\w:.]+)` \| (.*?) \|", text, re.M)}
    for world in builtin_worlds():
        places = describe_world(world)["places"]
        assert set(re.findall(r"`(\w+)`", rows[world])) == set(places), world
        for name, x, y in re.findall(r"`(\w+)` \((-?[\d.]+), (-?[\d.]+)\)", rows[world]):
            assert places[name][:2] == pytest.approx((float(x), float(y)), abs=0.005), (world, name)
    for spec, own in (("maze:seed=1", "far"), ("crates:seed=1", "stack")):
        assert set(describe_world(spec)["places"]) == {own, "home", "start"}
        assert set(re.findall(r"`(\w+)`", rows[spec.split(":")[0] + ":..."])) >= {own, "home", "start"}


def test_every_summary_field_a_check_may_name_is_in_the_docs():
    from botlab.behaviors.summary_schema import SUMMARY
    text = (ROOT / "docs" / "missions.md").read_text()
    section = text[text.index("## Checks: the language of `expect.checks`"):text.index("## Collisions")]
    table = section[section.index("| field | type | what |"):]
    assert [f for f in SUMMARY if f"`{f}`" not in table] == []

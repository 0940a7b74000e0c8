"""README.md and docs/ cannot drift from the committed references: every generated block is what
``python -m benchmarks.report --docs`` renders, every result number quoted elsewhere is in a
committed reference, and machine timings stay in docs/cost.md."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from aorbench.errors import AorError
from benchmarks import report
from benchmarks.reporting import docs_blocks, tables

ROOT = Path(__file__).resolve().parents[1]
DOCS = docs_blocks.doc_files(ROOT)


def test_the_front_door_is_short_and_opens_with_the_answer():
    readme = (ROOT / "README.md").read_text().splitlines()
    assert len(readme) <= 200
    first_screen = "\n".join(readme[:60])
    assert "<!-- aorbench:answer" in first_screen and "](paper_tables/" in first_screen  # the figure


@pytest.mark.parametrize("path", DOCS, ids=[path.name for path in DOCS])
def test_every_generated_block_is_what_the_reference_gives(path):
    stale = docs_blocks.stale_blocks(path.read_text(), ROOT)
    assert not stale, f"{path.name}: blocks {stale} differ: run python -m benchmarks.report --docs"


@pytest.mark.parametrize("name", docs_blocks.NUMBER_CHECKED)
def test_every_quoted_result_number_is_in_a_committed_reference(name):
    path = ROOT / name
    known = docs_blocks.reference_numbers(ROOT)
    unknown = sorted(set(docs_blocks.quoted_numbers(path.read_text())) - known)
    assert not unknown, f"{name} quotes {unknown}, found in no committed reference under paper_tables/"


MACHINE_WORDS = re.compile(r"\b(EPYC|Xeon|under load|load average|that evening|late at night)\b", re.I)
DATE_IN_PROSE = re.compile(r"\b20\d\d-\d\d-\d\d\b")


@pytest.mark.parametrize("path", DOCS, ids=[path.name for path in DOCS])
def test_machines_and_dates_appear_only_in_the_cost_table(path):
    if path.name == "cost.md":
        return
    text = path.read_text()
    assert not MACHINE_WORDS.findall(text), f"{path.name}: {MACHINE_WORDS.findall(text)} belong in docs/cost.md"
    assert not DATE_IN_PROSE.findall(text), f"{path.name}: dates {DATE_IN_PROSE.findall(text)} belong in docs/cost.md"


def test_cost_is_dated_tables_with_the_machine_in_every_row():
    text = (ROOT / "docs" / "cost.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ") and not line.startswith("| date ")]
    assert rows
    for row in rows:
        assert DATE_IN_PROSE.search(row), row


# The renderer itself, on a reference made here ----------------------------------------------------------
def _reference(root: Path) -> Path:
    folder = root / "paper_tables" / "reference-x"
    (folder / "tables").mkdir(parents=True)
    (folder / "report.md").write_text("# aorbench report: synth data set, paper profile\n")
    (folder / "tables" / "leaderboard_left.md").write_text(
        "| rank | method | seeds | k=1 | k=2 | mean k=1..T | 95% CI | IQM |\n|---|---|---|---|---|---|---|---|\n"
        "| 1 | Random | 5 | 0.500 ± 0.010 | 0.612 ± 0.020 | 0.556 ± 0.015 | [0.537, 0.575] | 0.556 |\n"
        "| 2 | TD3-VTM | 1 | 0.480 | 0.599 | 0.540 | — | 0.540 |\n"
    )
    (folder / "tables" / "claims_summary.md").write_text("| claim | budget |\n|---|---|\n| a | 100% |\n| b | 100% |\n")
    (folder / "figures").mkdir()
    (folder / "figures" / "x.csv").write_text("x,mean\n1,0.4567891\n")
    (folder / "README.md").write_text("hand-written: 0.999\n")
    return folder


def test_the_answer_block_keeps_the_last_k_and_states_seeds_and_budget(tmp_path):
    _reference(tmp_path)
    body = docs_blocks.render_block("answer", " reference=paper_tables/reference-x", tmp_path)
    lines = body.splitlines()
    assert lines[0] == "| rank | method | seeds | k=2 | mean k=1..T | 95% CI |"
    assert lines[2] == "| 1 | Random | 5 | 0.612 ± 0.020 | 0.556 ± 0.015 | [0.537, 0.575] |"
    assert "1-5 seeds per configuration, as the seeds column says" in body and "`paper_tables/reference-x/`" in body
    assert "100% of the papers' training budgets" in body
    assert "synth data set, paper profile" in body and "descriptive, not a verdict" in body


def test_rewrite_fills_a_block_and_a_stale_one_is_found(tmp_path):
    _reference(tmp_path)
    text = "intro\n<!-- aorbench:answer reference=paper_tables/reference-x -->\nold\n<!-- /aorbench:answer -->\nend\n"
    assert docs_blocks.stale_blocks(text, tmp_path) == ["answer"]
    new = docs_blocks.rewrite(text, tmp_path)
    assert docs_blocks.stale_blocks(new, tmp_path) == [] and new.startswith("intro\n") and new.endswith("end\n")
    assert "| 2 | TD3-VTM | 1 | 0.599 | 0.540 | — |" in new
    with pytest.raises(AorError, match="unknown generated block"):
        docs_blocks.rewrite("<!-- aorbench:nope -->\n<!-- /aorbench:nope -->", tmp_path)


def test_quoted_numbers_skip_blocks_and_references_round_like_the_report(tmp_path):
    _reference(tmp_path)
    known = docs_blocks.reference_numbers(tmp_path)
    assert {"0.612", "0.537", "0.457"} <= known and "0.999" not in known  # a reference's README is not data
    text = "ours 0.612 and -0.457, 0.4567 is not 0.ddd\n<!-- aorbench:answer -->\n0.111\n<!-- /aorbench:answer -->\n"
    assert docs_blocks.quoted_numbers(text) == ["0.612", "0.457"]


def test_the_verdict_rules_block_is_the_reports_own_words(tmp_path):
    body = docs_blocks.render_block("verdict-rules", "", tmp_path)
    assert body == "".join(f"- {rule}\n" for rule in tables.verdict_rules_text())


def test_report_docs_rewrites_only_the_blocks(tmp_path, monkeypatch, capsys):
    _reference(tmp_path)
    (tmp_path / "docs").mkdir()
    doc = tmp_path / "docs" / "x.md"
    doc.write_text("keep\n<!-- aorbench:answer reference=paper_tables/reference-x -->\n<!-- /aorbench:answer -->\n")
    monkeypatch.chdir(tmp_path)
    assert report.main(["--docs"]) == 0
    assert doc.read_text().startswith("keep\n") and docs_blocks.stale_blocks(doc.read_text(), tmp_path) == []
    assert report.main(["--docs"]) == 0 and "rewrote" not in capsys.readouterr().err.split("\n", 1)[-1]


def test_a_tables_escaped_pipe_stays_in_its_cell(tmp_path):
    path = tmp_path / "t.md"
    path.write_text("| claim | statement |\n|---|---|\n| C5 | \\|A - B\\| < 0.1 |\n")
    header, rows = docs_blocks.markdown_table(path)
    assert header == ["claim", "statement"] and rows == [["C5", "\\|A - B\\| < 0.1"]]
    assert docs_blocks.render_table(header, rows).splitlines()[2] == "| C5 | \\|A - B\\| < 0.1 |"


def test_a_block_of_a_folder_inside_a_reference_names_its_whole_path():
    assert docs_blocks._where(ROOT / "paper_tables" / "reference-thesis" / "range-3") == (
        "paper_tables/reference-thesis/range-3/"
    )
    assert docs_blocks._where(ROOT / "paper_tables" / "reference-synth") == "paper_tables/reference-synth/"

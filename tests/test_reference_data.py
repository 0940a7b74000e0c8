"""A committed reference rebuilds from the per-seed data beside it, without its run folders.

``paper_tables/reference-synth/data/`` is what that report was built from (the tidy runs and
curves, every run's config and provenance). Read back, it must give the report's own numbers: the
leaderboard, the why-studies' picks and every claim verdict of the papers, byte for byte as
committed. A reader can therefore recompute any verdict, and ``python -m benchmarks.report
--results paper_tables/reference-synth --out OUT`` rebuilds the report on a machine that never had
the runs."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pandas as pd
import pytest

from aorbench.errors import AorError
from benchmarks.reporting import tables, why
from benchmarks.reporting.builder import leaderboard_tables
from benchmarks.reporting.claims import budget_fractions, evaluate_claims
from benchmarks.store import results

REFERENCE = Path(__file__).resolve().parents[1] / "paper_tables" / "reference-synth"


def committed(name: str) -> str:
    return (REFERENCE / "tables" / f"{name}.csv").read_text()


@pytest.fixture(scope="module")
def stored() -> results.StoredResults:
    assert not (REFERENCE / "runs").exists()  # the run folders are not committed: only the data
    return results.read_results(REFERENCE)


def test_the_data_reads_back_as_the_reports_runs(stored):
    assert (stored.dataset, stored.profile, stored.dataset_hash[:12]) == ("synth", "quick", "52270e8fe7c8")
    runs = stored.tables.runs
    assert len(runs.drop_duplicates(["method", "variant", "arm", "seed"])) == len(stored.configs)
    assert set(runs["seed"]) == {0, 1, 2}
    assert len(stored.provenance) == len(stored.configs)


def test_the_leaderboard_and_the_why_picks_are_the_committed_ones(stored):
    boards, _ = leaderboard_tables(stored)
    for board in boards:
        assert board.csv() == committed(board.name)
    for table in (why.best_per_setting(stored.tables)[0], why.best_overall(stored.tables)[0]):
        assert table.csv() == committed(table.name)


def test_every_paper_claims_verdict_is_the_committed_one(stored):
    claims = evaluate_claims(stored.tables, budgets=budget_fractions(stored.configs))
    rebuilt = pd.read_csv(pd.io.common.StringIO(tables.claims_summary(claims).csv()))
    reference = pd.read_csv(REFERENCE / "tables" / "claims_summary.csv")
    reference = reference[reference["claim"].isin(set(rebuilt["claim"]))]  # the thesis's claims read its own runs
    assert len(rebuilt) == len(reference) > 10
    pd.testing.assert_frame_equal(rebuilt.reset_index(drop=True), reference.reset_index(drop=True))


def test_the_data_is_written_deterministically(stored):
    files = results.reference_data(stored)
    for name in ("runs.csv.gz", "curves.csv.gz", "configs.jsonl.gz", "provenance.jsonl.gz"):
        assert files[f"data/{name}"] == (REFERENCE / "data" / name).read_bytes()


def test_unreadable_data_is_one_error_naming_the_folder(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    for name in ("runs.csv.gz", "curves.csv.gz", "configs.jsonl.gz", "provenance.jsonl.gz"):
        (data / name).write_bytes(gzip.compress(b"not,a\ntable"))
    with pytest.raises(AorError, match=str(data)):
        results.read_results(tmp_path)


def test_the_report_command_rebuilds_the_reference_from_its_data(tmp_path):
    from benchmarks import report

    out = tmp_path / "rebuilt"
    assert report.main(["--results", str(REFERENCE), "--out", str(out)]) == 0
    text = (out / "report.md").read_text()
    assert "## Why blind moves win: protocol, state and budget" in text and "## Leaderboard" in text
    assert (out / "tables" / "leaderboard_left.csv").read_text() == committed("leaderboard_left")
    assert (out / "data" / "runs.csv.gz").read_bytes() == (REFERENCE / "data" / "runs.csv.gz").read_bytes()


THESIS_REFERENCE = REFERENCE.parent / "reference-thesis"
"""The thesis study at the paper profile, with every run it reads in ``data/``."""


def test_the_thesis_reference_rebuilds_from_its_runs():
    from benchmarks.definitions.gymnasium.thesis_definition import TABLES
    from benchmarks.reporting.gymnasium import thesis_report, validation_summary

    # The default protocol's report at the top, the thesis code's -3..3 actions' in range-3/.
    for folder, report in (("paper", THESIS_REFERENCE), ("paper-range-3", THESIS_REFERENCE / "range-3")):
        runs_dir = THESIS_REFERENCE / "data" / "thesis" / folder
        runs = thesis_report.load_runs(runs_dir)
        assert all(len(rows) == 5 for rows in runs.values())
        summary = thesis_report.cell_summary(runs)
        for table in TABLES:
            rebuilt = thesis_report.table_markdown(table, summary, "paper")
            assert rebuilt == (report / "tables" / f"table-{table}.md").read_text()
        assert thesis_report.quality_markdown(summary) == (report / "tables" / "quality.md").read_text()
        claims = thesis_report.claim_results(runs_dir)
        assert tables.claims_details(claims).csv() == (report / "claims.csv").read_text()
    assert len(thesis_report.load_runs(THESIS_REFERENCE / "data" / "thesis" / "paper")) == 9  # 45 runs
    assert len(thesis_report.load_runs(THESIS_REFERENCE / "data" / "thesis" / "paper-range-3")) == 6  # DQN, PPO N x 3
    shown = THESIS_REFERENCE / "tables"
    # The validation's summary is a function of its runs, and the report's table of that summary.
    validation = THESIS_REFERENCE / "data" / "validation"
    rows = [json.loads(path.read_text()) for path in sorted(validation.glob("*-paper-seed*.json"))]
    assert len(rows) == 120  # 6 cases x 2 sides x seeds 0-9
    assert {(r["case"], r["side"], r["seed"]) for r in rows} == {
        (case, side, seed) for case in {r["case"] for r in rows} for side in ("ours", "sb3") for seed in range(10)
    }
    scales = json.loads((validation / "scales.json").read_text())
    stored = json.loads((validation / "summary-paper.json").read_text())
    assert json.loads(json.dumps(validation_summary.summarise(rows, scales))) == stored
    table = thesis_report.validation_table(validation, "paper")
    assert table is not None and table.markdown() == (shown / "validation.md").read_text()

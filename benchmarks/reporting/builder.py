"""The report builder: every table, figure and block of the report from stored results alone
(:func:`build_document`), rendered and written into the report folder (:func:`build_report`, which
replaces only what a build owns, :data:`OUTPUTS`). The command is ``python -m benchmarks.report``
(:class:`ReportOptions` is what it hands over); ``python -m benchmarks.replicate`` and
``python -m benchmarks.ablation`` call :func:`build_report` after a grid.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import torch

from aorbench.config import config_from_dict
from aorbench.dataset import BeliefDataset
from aorbench.errors import AorError, DataError
from aorbench.evaluate import EvalConfig
from aorbench.tracks import TrackSet
from benchmarks.definitions import catalog
from benchmarks.definitions.studies import STUDIES, Study, StudyUnavailable, resolve
from benchmarks.reporting import figures, summary, tables, why
from benchmarks.reporting.claims import budget_fractions, evaluate_claims
from benchmarks.reporting.document import (
    Block,
    Command,
    Contents,
    FigureBlock,
    Heading,
    Items,
    TableBlock,
    Text,
    to_html,
    to_markdown,
)
from benchmarks.reporting.figures import FigureOutput
from benchmarks.reporting.gymnasium import thesis_report
from benchmarks.reporting.tables import Table
from benchmarks.store import results
from benchmarks.store.results import StoredResults
from data.germs import load_germs
from data.rendered_report import contact_sheet
from data.store import cache_root, load
from methods import dql

DEFAULT_OUT = Path("paper_tables")
BENCH_SUBFOLDER = "bench"
OUTPUTS = ("report.html", "report.md", "figures", "tables", results.REFERENCE_DATA)
"""What a build owns inside the output folder (replaced as a whole; anything else is left)."""
PAPER_ORDER = tuple(dict.fromkeys(study.paper for study in STUDIES.values()))


@dataclass(frozen=True)
class ReportOptions:
    """What ``python -m benchmarks.report`` asks for (its flags, typed at the door)."""

    results: Path = Path("results")
    """The results folder (runs in ``results/runs``), or the runs folder itself."""
    out: Path = DEFAULT_OUT
    """The report folder."""
    profile: str | None = None
    """The profile to report; None: the largest stored."""
    germs_dir: Path | None = None
    """The GERMS release folder, for the data set table of germs results."""
    docs: bool = False
    """Instead of a report: rewrite the generated blocks of README.md and docs/*.md."""


def find_dataset(digest: str, germs_dir: Path | None = None) -> tuple[BeliefDataset | None, str]:
    """The data set with content hash ``digest`` from the build cache (or ``germs_dir``), never built
    here; (None, why) if it is not there."""
    if germs_dir is not None:
        dataset = load_germs(Path(germs_dir))
        if dataset.hash == digest:
            return dataset, ""
        return None, f"the GERMS folder {germs_dir} holds data set {dataset.hash[:12]}, the results {digest[:12]}"
    root = cache_root()
    for folder in sorted(root.iterdir()) if root.is_dir() else []:
        try:
            manifest = json.loads((folder / "manifest.json").read_text())
        except (OSError, ValueError):
            continue
        if manifest.get("hash") == digest:
            try:
                return load(folder), ""
            except DataError as error:
                return None, str(error)
    return None, (
        f"data set {digest[:12]} is not in the data cache (build it with python -m data.build, or pass --germs-dir)"
    )


# Building the parts ----------------------------------------------------------------------------------
def replicate_command(stored: StoredResults, study: Study) -> str:
    return f"python -m benchmarks.replicate --only {study.name} --profile {stored.profile} --dataset {stored.dataset}"


def track_study_figure(study: Study, stored: StoredResults, dataset: BeliefDataset | None, why: str) -> FigureOutput:
    """TD3 fig. 7: the stored policy of the lowest seed per arm, rolled on the data set's test tracks."""
    rollouts, seed_of, missing = [], {}, []
    (entry,) = figures.study_entries(study)
    for arm in stored.arms:
        runs = stored.tables.runs_of(entry, arm)
        if runs.empty:
            missing.append(f"{entry.label} ({entry.method}/{entry.variant}, {arm} arm)")
            continue
        if dataset is None:
            return FigureOutput(
                study.name,
                study,
                study.caption,
                None,
                None,
                None,
                tuple(missing),
                f"the data set is not available: {why}",
            )
        key = min(
            (key for key in stored.configs if (key.method, key.variant, key.arm) == (entry.method, entry.variant, arm)),
            key=lambda key: key.seed,
        )
        try:
            policy = results.load_run_policy(stored.runs_root, key)
        except AorError as error:
            return FigureOutput(study.name, study, study.caption, None, None, None, tuple(missing), str(error))
        eval_config = config_from_dict(EvalConfig, stored_eval_config(stored, key))
        rollouts.append(figures.roll_tracks(policy, TrackSet.from_dataset(dataset, arm, "test"), eval_config))
        seed_of[arm] = key.seed
    return figures.track_figure(study, rollouts, seed_of, missing)


def study_figures(stored: StoredResults, dataset: BeliefDataset | None, why: str) -> list[FigureOutput]:
    outputs = []
    for study in STUDIES.values():
        if study.plot == "leaderboard":
            continue
        if study.plot == "track":
            outputs.append(track_study_figure(study, stored, dataset, why))
        else:
            outputs.append(figures.study_figure(study, stored.tables, stored.arms))
    return outputs


def leaderboard_tables(stored: StoredResults) -> tuple[list[Table], list[str]]:
    """Per arm: the leaderboard study's entries, and every stored configuration."""
    study = next(study for study in STUDIES.values() if study.plot == "leaderboard")
    entries = figures.study_entries(study)
    every = figures.configuration_entries(stored)
    made, missing = [], []
    for arm in stored.arms:
        table, absent = tables.leaderboard(
            stored.tables,
            entries,
            arm,
            f"leaderboard_{arm}",
            f"Leaderboard, {arm} arm: every method and baseline under one protocol (accuracy, mean ± std over seeds)",
        )
        made.append(table)
        missing += [f"{name}, {arm} arm" for name in absent]
        made.append(
            tables.leaderboard(
                stored.tables,
                every,
                arm,
                f"configurations_{arm}",
                f"Every stored configuration, {arm} arm (accuracy, mean ± std over seeds)",
            )[0]
        )
    return made, missing


def registered_entries() -> list[catalog.MethodEntry]:
    entries = []
    for name in catalog.learning_method_names():
        try:
            entries.append(catalog.get_entry(name))
        except AorError as error:
            logging.getLogger(__name__).warning("method %s left out of the report: %s", name, error)
    return entries


def stored_eval_config(stored: StoredResults, key: results.RunKey) -> dict[str, Any]:
    """The evaluation config a run stored in its config.json."""
    config = stored.configs[key].get("eval_config")
    if not isinstance(config, dict):
        raise AorError(f"run {key} stores no eval_config in its {results.CONFIG_FILE}")
    return config


def stored_protocol(stored: StoredResults) -> dict[str, dict[str, Any]]:
    """{profile: the evaluation config of its first run} (a profile evaluates every run alike; a run
    under a setting of the why studies, ``VARIANT@SETTING``, is not the common protocol)."""
    first = min(stored.configs, key=lambda key: ("@" in key.variant, key.folder_name))
    return {stored.profile: stored_eval_config(stored, first)}


def dataset_blocks(
    stored: StoredResults, dataset: BeliefDataset | None, why: str
) -> tuple[list[Block], list[Table], dict[str, bytes]]:
    blocks: list[Block] = [Heading(2, "Data set"), Text(f"{stored.dataset}, content hash {stored.dataset_hash}.")]
    if dataset is None:
        blocks.append(Text(f"Table 1 and the contact sheet are not available: {why}."))
        return blocks, [], {}
    made = [tables.dataset_table(dataset.frames, by_arm=False), tables.dataset_table(dataset.frames, by_arm=True)]
    blocks += [TableBlock(table) for table in made]
    accuracy = dataset.manifest.get("single_view_accuracy")
    if isinstance(accuracy, dict):
        blocks.append(
            Text(
                "Classifier single-view accuracy: "
                + ", ".join(f"{split} {value:.3f}" for split, value in sorted(accuracy.items()))
                + "."
            )
        )
    files: dict[str, bytes] = {}
    try:
        sheet = contact_sheet(dataset)
    except DataError:
        blocks.append(Text("No contact sheet: only rendered builds keep example frames."))
    else:
        png, svg = figures.render(sheet)
        files = {"figures/contact_sheet.png": png, "figures/contact_sheet.svg": svg}
        blocks.append(FigureBlock("contact_sheet", "Example tracks of the data set (the papers' GERMS figure)", png))
    return blocks, made, files


def why_blocks(stored: StoredResults, files: dict[str, bytes]) -> list[Block]:
    """The protocol, state and budget section (:mod:`benchmarks.reporting.why`), if any of its runs is
    stored; its figures go into ``files`` (its tables are written as every table block is)."""
    document = why.why_document(stored.tables)
    if document is None:
        return []
    blocks: list[Block] = [Heading(2, "Why blind moves win: protocol, state and budget")]
    blocks += [Items(part) if isinstance(part, tuple) else Text(part) for part in document.paragraphs]
    for table in document.tables:
        if table.display.empty:  # a pick needs validation curves (the why-studies never pick on the test split)
            blocks.append(Text(f"*{table.caption}*: none. {why.NO_PICK}"))
        else:
            blocks.append(TableBlock(table))
    for figure in document.figures:
        files[f"figures/{figure.name}.png"] = figure.png
        files[f"figures/{figure.name}.svg"] = figure.svg
        table = figure.data.to_csv(index=False, lineterminator="\n", float_format="%.6g")
        files[f"figures/{figure.name}.csv"] = table.encode()
        blocks.append(FigureBlock(figure.name, figure.caption, figure.png))
    return blocks


def figure_blocks(outputs: Sequence[FigureOutput], stored: StoredResults) -> list[Block]:
    blocks: list[Block] = [Heading(2, "Figures"), Text(figures.BAND_NOTE)]
    for paper in PAPER_ORDER:
        chosen = [output for output in outputs if output.study.paper == paper]
        if not chosen:
            continue
        blocks.append(Heading(3, paper))
        for output in chosen:
            blocks.append(Heading(4, f"{output.study.figure or 'Extra'}: {output.study.title}"))
            if output.png is None:
                blocks.append(Text(f"Not run ({output.unavailable}). {output.study.caption}. Produce it with:"))
                blocks.append(Command(replicate_command(stored, output.study)))
            else:
                blocks.append(FigureBlock(output.name, output.caption, output.png))
    return blocks


def dql_q_table(stored: StoredResults, dataset: BeliefDataset | None) -> Table | None:
    """DQL's readings: does the stored Q depend on the state? Per stored DQL run whose state is the
    belief alone (:func:`methods.dql.q_diagnostics` on every test frame's belief of its arm): the spread
    of the greedy value over states, the mean gap between the best and second-best move, and how many
    distinct greedy moves occur. A Q that does not depend on the state acts as a blind policy."""
    keys = sorted(
        (
            key
            for key, config in stored.configs.items()
            if key.method == "dql" and config.get("eval_config", {}).get("state", "belief") == "belief"
        ),
        key=lambda key: (key.variant, key.arm, key.seed),
    )
    if not keys or dataset is None:
        return None
    rows = []
    for key in keys:
        try:
            policy = results.load_run_policy(stored.runs_root, key)
        except AorError:  # rebuilt from a report's data: no policy is stored there
            return None
        beliefs = TrackSet.from_dataset(dataset, key.arm, "test").log_beliefs.exp()
        with torch.no_grad():
            found = dql.q_diagnostics(policy.q, beliefs)
        rows.append(
            {
                "variant": key.variant,
                "arm": key.arm,
                "seed": str(key.seed),
                "Q spread (max - min)": f"{found['q_spread']:.3g}",
                "Q std": f"{found['q_std']:.3g}",
                "action gap": f"{found['action_gap']:.3g}",
                "distinct greedy moves": str(found["greedy_moves"]),
            }
        )
    frame = pd.DataFrame(rows)
    return Table(
        "dql_q_diagnostics",
        "DQL: does its Q depend on the state? The greedy value max_a Q(s, a) over every test frame's belief "
        "(spread and std), the mean gap between its best and second-best move, and the number of distinct "
        "greedy moves; one distinct move with a spread near 0 is a blind policy",
        frame,
    )


def capacity_fill_blocks(stored: StoredResults) -> tuple[list[Block], list[Table]]:
    """The capacity study's buffer-fill table and its one-sentence verdict on the largest K."""
    try:
        entries = resolve(STUDIES["capacity"])
    except StudyUnavailable:
        return [], []
    made = tables.buffer_fill_table(stored.tables.curves, entries, stored.arms)
    if made is None:
        return [], []
    table, note = made
    return [Heading(4, "Fig. 8: buffer fill per capacity K"), Text(note), TableBlock(table)], [table]


def not_run_blocks(
    outputs: Sequence[FigureOutput], leaderboard_missing: Sequence[str], stored: StoredResults
) -> list[Block]:
    blocks: list[Block] = [Heading(2, "Not run")]
    partial = [output for output in outputs if output.missing]
    if not partial and not leaderboard_missing:
        return [*blocks, Text("Every study has its runs.")]
    for output in partial:
        state = "not run" if output.png is None else "partly run"
        blocks.append(Text(f"{output.study.caption}: {state}; missing {'; '.join(output.missing)}."))
        blocks.append(Command(replicate_command(stored, output.study)))
    if leaderboard_missing:
        blocks.append(Text("Leaderboard entries without runs: " + "; ".join(leaderboard_missing) + "."))
    return blocks


def gymnasium_blocks(stored: StoredResults, thesis_runs: Path | None) -> list[Block]:
    """Where the thesis's claims above come from, and the validation against Stable-Baselines3."""
    blocks: list[Block] = [Heading(2, "Gymnasium tasks: the thesis study and the SB3 validation")]
    if thesis_runs is None:
        blocks.append(Text("No thesis-reacher run is stored: its claims (C1-C11) are not in the claims tables."))
        blocks.append(Command("python -m benchmarks.ablation thesis-reacher --profile quick"))
    else:
        blocks.append(
            Text(
                f"The claims table's thesis rows (figure Thesis ...) are judged on the thesis-reacher runs of profile "
                f"{thesis_runs.name}; Tables 6.1-6.4 beside the thesis's numbers and Figures 6.1-6.4 are in its own "
                "report, rebuilt by the same command that trains it:"
            )
        )
        blocks.append(Command(f"python -m benchmarks.ablation thesis-reacher --profile {thesis_runs.name}"))
    validation_folder = stored.results_folder / thesis_report.VALIDATION_FOLDER
    shown = None
    for name in [stored.profile, *thesis_report.PROFILE_ORDER]:
        shown = thesis_report.validation_table(validation_folder, name)
        if shown is not None:
            break
    if shown is None:
        blocks.append(Text("No validation against Stable-Baselines3 is stored."))
        blocks.append(Command("python -m benchmarks.ablation validation --profile quick"))
    else:
        blocks.append(TableBlock(shown))
    return blocks


def build_document(stored: StoredResults, germs_dir: Path | None) -> tuple[list[Block], dict[str, bytes]]:
    """Every block of the report and every file it writes (relative path -> bytes)."""
    dataset, why = find_dataset(stored.dataset_hash, germs_dir)
    files: dict[str, bytes] = {}

    results.require_one_protocol(stored.configs, where=str(stored.runs_root))
    failures = summary.relevant_failures(
        results.read_failures(stored.results_folder, stored.runs_root), stored.dataset_hash, stored.profile
    )
    claim_results = evaluate_claims(
        stored.tables, budgets=budget_fractions(stored.configs), failed=summary.failed_configurations(failures)
    )
    # The thesis study's claims join the papers' (same machinery, same tables) when its runs are stored.
    thesis_runs = thesis_report.find_runs(stored.results_folder, stored.profile)
    if thesis_runs is not None:
        claim_results += thesis_report.claim_results(thesis_runs)
    claim_tables = [tables.claims_summary(claim_results), tables.claims_details(claim_results)]
    failure_blocks, _failure_tables = summary.failed_run_blocks(failures)
    board_tables, board_missing = leaderboard_tables(stored)
    outputs = study_figures(stored, dataset, why)
    for output in outputs:
        if output.png is not None:
            files[f"figures/{output.name}.png"] = output.png
            files[f"figures/{output.name}.svg"] = output.svg
            files[f"figures/{output.name}.csv"] = output.data.to_csv(
                index=False, lineterminator="\n", float_format="%.6g"
            ).encode()
    entries = registered_entries()
    data_blocks, _data_tables, data_files = dataset_blocks(stored, dataset, why)
    files.update(data_files)
    bench_files = sorted((stored.results_folder / BENCH_SUBFOLDER).glob("*.json"))
    performance = tables.performance_table(bench_files)

    runs = stored.tables.runs
    n_runs = len(runs.drop_duplicates(["method", "variant", "arm", "seed"]))
    n_configurations = len(runs.drop_duplicates(["method", "variant"]))
    seeds = sorted(set(runs["seed"]))
    blocks: list[Block] = [
        Heading(1, f"aorbench report: {stored.dataset} data set, {stored.profile} profile"),
        Text(
            f"Built from the {n_runs} stored runs of profile {stored.profile} ({n_configurations} configurations, "
            f"seeds {seeds[0]}..{seeds[-1]}, arms {', '.join(stored.arms)}) on data set {stored.dataset} "
            f"({stored.dataset_hash[:12]}), without training. Rebuild with:"
        ),
        Command("python -m benchmarks.report"),
    ]
    if stored.other_profiles:
        blocks.append(
            Text(f"The results also hold profile(s) {', '.join(stored.other_profiles)}: rebuild with --profile NAME.")
        )
    summary_part, _summary_tables, summary_files = summary.summary_blocks(
        stored.tables, stored.arms, stored.dataset, stored.profile, claim_results, len(failures)
    )
    blocks += summary_part
    files.update(summary_files)
    blocks += [Heading(2, "Claims"), Text("Verdict rules (stated once):"), Items(tuple(tables.verdict_rules_text()))]
    blocks += [TableBlock(table) for table in claim_tables]
    blocks += failure_blocks
    blocks += gymnasium_blocks(stored, thesis_runs)

    blocks += [
        Heading(2, "Leaderboard"),
        Text(
            "Every method and baseline under the one evaluation protocol (same classifier, starting views and T): "
            "accuracy after k planned moves, mean ± std over seeds; the mean over k = 1..T with its 95% t-interval "
            "and interquartile mean (IQM) over seeds. A configuration that cheats (the oracle peeks at the true label) "
            "is listed last, unranked."
        ),
    ]
    blocks += [TableBlock(table) for table in board_tables if table.name.startswith("leaderboard_")]
    if board_missing:
        blocks.append(Text("Not run: " + "; ".join(board_missing) + "."))
    blocks += why_blocks(stored, files)
    blocks += figure_blocks(outputs, stored)
    fill_blocks, _fill_tables = capacity_fill_blocks(stored)
    blocks += fill_blocks
    blocks += data_blocks

    method_tables = [
        table for entry in entries for table in (tables.hyperparameter_table(entry), tables.variants_table(entry))
    ]
    blocks += [
        Heading(2, "Methods"),
        Text("Registered methods: " + (", ".join(entry.name for entry in entries) or "none") + "."),
    ]
    blocks += [TableBlock(table) for table in method_tables]
    protocol = [tables.training_env_table(entries), tables.protocol_table(stored_protocol(stored))]
    deviations = tables.deviations_table(entries)
    blocks += [
        Heading(2, "Deviations and interpretations"),
        Text(
            "Where a paper is ambiguous, the choice is a named config field; each method documents why it chose its "
            "default. The training environments follow each paper; every method is scored under the same protocol."
        ),
        TableBlock(deviations),
        *(TableBlock(table) for table in protocol),
    ]
    q_table = dql_q_table(stored, dataset)
    if q_table is not None:
        blocks.append(TableBlock(q_table))

    provenance = tables.provenance_tables(stored.provenance)
    cost = tables.cost_table(runs)
    recorded = results.load_sessions(stored.results_folder)
    scheduling = tables.sessions_table(
        recorded[(recorded["profile"] == stored.profile) & (recorded["dataset_hash"] == stored.dataset_hash)]
    )
    blocks += [Heading(2, "Provenance and cost"), *(TableBlock(table) for table in provenance), TableBlock(cost)]
    blocks.append(
        TableBlock(scheduling)
        if scheduling
        else Text("No grid session of this profile has run to its end in this results folder yet.")
    )
    blocks.append(Heading(2, "Performance"))
    blocks.append(
        TableBlock(performance)
        if performance
        else Text("No performance results: run tox -e bench (writes results/bench/benchmarks.json).")
    )
    blocks += not_run_blocks(outputs, board_missing, stored)
    blocks.append(Heading(2, "Every stored configuration"))
    blocks += [TableBlock(table) for table in board_tables if table.name.startswith("configurations_")]

    headings = [block for block in blocks if isinstance(block, Heading) and 2 <= block.level <= 4]
    contents = Contents(tuple(h.text for h in headings), tuple(h.level for h in headings))
    blocks.insert(  # after the summary: the answer first, then where everything is
        next(
            i
            for i, block in enumerate(blocks)
            if isinstance(block, Heading) and block.level == 2 and block.text != summary.SUMMARY_HEADING
        ),
        contents,
    )
    # Every table shown is written as files, and only those: one list, read off the document.
    for table in (block.table for block in blocks if isinstance(block, TableBlock)):
        files.update({path: content.encode() for path, content in table.files().items()})
    return blocks, files


def write_outputs(out_dir: Path, files: dict[str, bytes]) -> None:
    """Write the build into a staging folder inside ``out_dir``, then move each of :data:`OUTPUTS`
    into place (a build that fails while writing leaves the previous report untouched)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".report-", dir=out_dir))
    try:
        for relative, content in files.items():
            path = staging / relative
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(content)
        for name in OUTPUTS:
            target = out_dir / name
            if target.is_dir():
                shutil.rmtree(target)
            elif target.exists():
                target.unlink()
            if (staging / name).exists():
                os.replace(staging / name, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def build_report(
    results_root: Path, out_dir: Path = DEFAULT_OUT, profile: str | None = None, germs_dir: Path | None = None
) -> Path:
    """Build the report from the runs under ``results_root`` (a results folder with a ``runs``
    subfolder, or the runs folder itself, or a report folder holding the
    :data:`~benchmarks.store.results.REFERENCE_DATA` it was built from) into ``out_dir``, that data
    beside it; return the path of ``report.html``."""
    stored = results.read_results(Path(results_root), profile, figures.report_curve_metrics())
    blocks, files = build_document(stored, germs_dir)
    title = f"aorbench report: {stored.dataset}, {stored.profile}"
    files["report.md"] = to_markdown(blocks).encode()
    files["report.html"] = to_html(blocks, title).encode()
    files.update(results.reference_data(stored))  # the per-seed data, so the report rebuilds without the runs
    out_dir = Path(out_dir)
    write_outputs(out_dir, files)
    return out_dir / "report.html"

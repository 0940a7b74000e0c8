"""Rebuild every table, figure and the report from stored results alone, without training.

    python -m benchmarks.report [--results DIR] [--out DIR] [--profile NAME] [--germs-dir PATH]
    python -m benchmarks.report --docs     # rewrite the generated blocks of README.md and docs/*.md

reads the run folders of ``DIR/runs`` (default ``results/runs``; every folder verified against its
checksums), keeps one profile (default: the largest one stored), and writes into ``--out``
(default ``paper_tables/``):

- ``report.html``: one self-contained page (figures embedded), readable offline;
- ``report.md``: the same report in Markdown, with the figures beside it;
- ``figures/<study>.png|.svg|.csv``: every paper figure and the numbers it plots;
- ``tables/<name>.md|.csv|.tex``: every table (leaderboard, claims, data set, hyper-parameters,
  deviations, provenance, cost, performance).

Studies whose runs are missing are listed as not run, with the command that produces them.
Nothing is written when the input is bad (no results, results of several data sets, a corrupt run
folder, an unknown profile): a one-line error and exit status 2. The same results give the same
bytes: no dates or paths in the output, fixed figure metadata.

``--docs`` trains and reads nothing of a results folder: it rewrites the marked blocks of README.md
and docs/*.md (under the current folder) from the committed reference reports
(:mod:`benchmarks.reporting.docs_blocks`).
"""

from __future__ import annotations

import argparse
import base64
import html
import json
import logging
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import torch

from aorbench.config import config_from_dict
from aorbench.dataset import BeliefDataset
from aorbench.errors import AorError, DataError, OneLineParser, check_output_folder, cli_entry
from aorbench.evaluate import EvalConfig
from aorbench.tracks import TrackSet
from benchmarks.definitions import catalog
from benchmarks.definitions.profiles import PROFILES
from benchmarks.definitions.studies import STUDIES, Study, StudyUnavailable, resolve
from benchmarks.reporting import docs_blocks, figures, tables, why
from benchmarks.reporting.claims import budget_fractions, evaluate_claims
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
OUTPUTS = ("report.html", "report.md", "figures", "tables")
"""What a build owns inside the output folder (replaced as a whole; anything else is left)."""
PAPER_ORDER = tuple(dict.fromkeys(study.paper for study in STUDIES.values()))


# The document: blocks rendered to Markdown and to HTML ---------------------------------------------
@dataclass(frozen=True)
class Heading:
    level: int
    text: str


@dataclass(frozen=True)
class Text:
    text: str


@dataclass(frozen=True)
class Items:
    items: tuple[str, ...]


@dataclass(frozen=True)
class Command:
    text: str


@dataclass(frozen=True)
class TableBlock:
    table: Table


@dataclass(frozen=True)
class FigureBlock:
    name: str
    caption: str
    png: bytes


@dataclass(frozen=True)
class Contents:
    """Links to the report's sections."""

    sections: tuple[str, ...]
    levels: tuple[int, ...] = ()
    """Heading level of each section (2 when empty): deeper ones are indented under theirs."""

    def indents(self) -> tuple[int, ...]:
        return tuple(level - 2 for level in self.levels) if self.levels else (0,) * len(self.sections)


Block = Heading | Text | Items | Command | TableBlock | FigureBlock | Contents


def _anchor(text: str) -> str:
    return "".join(char if char.isalnum() else "-" for char in text.lower()).strip("-")


def to_markdown(blocks: Sequence[Block]) -> str:
    parts = []
    for block in blocks:
        if isinstance(block, Heading):
            parts.append(f"{'#' * block.level} {block.text}\n")
        elif isinstance(block, Text):
            parts.append(block.text + "\n")
        elif isinstance(block, Items):
            parts.append("".join(f"- {item}\n" for item in block.items))
        elif isinstance(block, Command):
            parts.append(f"    {block.text}\n")
        elif isinstance(block, Contents):
            parts.append(
                "".join(
                    f"{'  ' * indent}- [{section}](#{_anchor(section)})\n"
                    for section, indent in zip(block.sections, block.indents(), strict=True)
                )
            )
        elif isinstance(block, TableBlock):
            parts.append(
                f"*{block.table.caption}* (`tables/{block.table.name}.csv`, `.tex`)\n\n{block.table.markdown()}"
            )
        else:
            parts.append(
                f"![{block.name}](figures/{block.name}.png)\n\n*{block.caption}* ([SVG](figures/{block.name}.svg))\n"
            )
    return "\n".join(parts)


HTML_STYLE = """
body { font-family: 'DejaVu Sans', Arial, sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
h1, h2, h3 { color: #123; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 2em; }
.table { overflow-x: auto; margin: .5em 0 1.5em; }
table { border-collapse: collapse; font-size: 0.82em; }
th, td { border-bottom: 1px solid #ddd; padding: .25em .6em; text-align: left; vertical-align: top; }
thead th { border-bottom: 2px solid #444; background: #f4f6f8; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; }
figcaption, .caption { font-size: .9em; color: #444; }
pre { background: #f4f6f8; padding: .6em; overflow-x: auto; }
"""


def to_html(blocks: Sequence[Block], title: str) -> str:
    from benchmarks.reporting import summary  # it builds report blocks: imported here, not at the top

    parts = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        f'<head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{HTML_STYLE}{summary.verdict_style()}</style></head>",
        "<body>",
    ]
    for block in blocks:
        if isinstance(block, Heading):
            parts.append(f'<h{block.level} id="{_anchor(block.text)}">{html.escape(block.text)}</h{block.level}>')
        elif isinstance(block, Text):
            parts.append(f"<p>{html.escape(block.text)}</p>")
        elif isinstance(block, Items):
            parts.append("<ul>" + "".join(f"<li>{html.escape(item)}</li>" for item in block.items) + "</ul>")
        elif isinstance(block, Command):
            parts.append(f"<pre>{html.escape(block.text)}</pre>")
        elif isinstance(block, Contents):
            links = "".join(
                f'<li class="level-{indent}"><a href="#{_anchor(section)}">{html.escape(section)}</a></li>'
                for section, indent in zip(block.sections, block.indents(), strict=True)
            )
            parts.append(f'<nav><ul class="contents">{links}</ul></nav>')
        elif isinstance(block, TableBlock):
            parts.append(summary.table_html(block.table))  # verdicts coloured, long tables folded
        else:
            data = base64.b64encode(block.png).decode("ascii")
            parts.append(
                f'<figure><img alt="{html.escape(block.name)}" src="data:image/png;base64,{data}">'
                f"<figcaption>{html.escape(block.caption)}</figcaption></figure>"
            )
    parts += ["</body>", "</html>"]
    return "\n".join(parts) + "\n"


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
        policy = results.load_run_policy(stored.runs_root, key)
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

    from benchmarks.reporting import summary  # it builds report blocks: imported here, not at the top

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
    subfolder, or the runs folder itself) into ``out_dir``; return the path of ``report.html``."""
    stored = results.read_results(Path(results_root), profile, figures.report_curve_metrics())
    blocks, files = build_document(stored, germs_dir)
    title = f"aorbench report: {stored.dataset}, {stored.profile}"
    files["report.md"] = to_markdown(blocks).encode()
    files["report.html"] = to_html(blocks, title).encode()
    out_dir = Path(out_dir)
    write_outputs(out_dir, files)
    return out_dir / "report.html"


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = OneLineParser(prog="python -m benchmarks.report", description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--results",
        type=Path,
        default=results.DEFAULT_RESULTS,
        help="results folder (runs in RESULTS/runs; default results)",
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="report folder (default paper_tables)")
    parser.add_argument("--profile", help=f"the profile to report ({', '.join(PROFILES)}; default: the largest stored)")
    parser.add_argument("--germs-dir", type=Path, help="GERMS release folder, for the data set table of germs results")
    parser.add_argument(
        "--docs",
        action="store_true",
        help="instead: rewrite the generated blocks of README.md and docs/*.md from the committed references",
    )
    return parser.parse_args(argv)


@cli_entry
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.docs:
        for path in docs_blocks.write_docs(Path.cwd()):
            print(f"rewrote {path}", file=sys.stderr)
        return 0
    check_output_folder(args.out, "--out")  # before the work, not after it
    started = time.perf_counter()
    path = build_report(args.results, args.out, args.profile, args.germs_dir)
    print(f"report in {path} ({time.perf_counter() - started:.1f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    from benchmarks import report  # run as the imported module: one set of block classes (benchmarks.reporting.summary)

    sys.exit(report.main())

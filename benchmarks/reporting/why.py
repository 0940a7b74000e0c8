"""The report's answer to "why do blind moves beat the learned planners here?", from stored runs.

Reads the runs of the protocol, state and budget studies (:data:`benchmarks.studies.WHY_STUDIES`)
and builds, for the report:

- the matrix: each paper claim that these runs can test (rows) against each setting (columns),
  the claim's verdict in each cell, by the same rules as the claims table
  (:func:`benchmarks.reporting.claims.evaluate_claims` on the claim with every configuration read under the
  setting);
- one figure per axis: accuracy at k = T of each learned planner, random and the oracle under
  each setting (mean over seeds, 95% t-interval);
- per setting, the best learned planner against random: the difference at k = T with its 95% Welch t-interval,
  and the fraction of the random-to-oracle gap it closes; and the best over every setting, whose
  CI is widened for having been picked out of N configurations on the test split (Bonferroni:
  level 1 - 0.05 / N), so the pick does not make it look better than it is. Both also stand
  against random full moves (the strongest blind baseline measured), by the same statistic;
- a short "why" text that states the measured effect of each axis and nothing it did not measure.

Nothing here trains or evaluates; :func:`why_document` returns ``None`` when no run of the
studies is stored, and the report leaves the section out.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from benchmarks import catalog
from benchmarks.reporting import stats
from benchmarks.reporting.claims import CLAIMS, Accuracy, Claim, Group, evaluate_claims, resolve_variant
from benchmarks.reporting.figures import render
from benchmarks.reporting.tables import Table, interval, number
from benchmarks.results import ResultTables
from benchmarks.settings import COMMON, SETTINGS, Setting, join_variant
from benchmarks.studies import WHY_BOUNDS, WHY_METHODS, WHY_STUDIES, get_study


@dataclass(frozen=True)
class Config:
    """One configuration read under a setting: what a cell of the figures and tables is."""

    method: str
    variant: str
    """Canonical stored variant (``VARIANT@SETTING``, or the common run it equals)."""
    label: str
    setting: Setting


@dataclass(frozen=True)
class WhyFigure:
    name: str
    caption: str
    png: bytes
    svg: bytes
    data: pd.DataFrame


@dataclass(frozen=True)
class WhyDocument:
    """What the report shows: paragraphs (a tuple of strings is a bulleted list), then tables and figures."""

    paragraphs: tuple[str | tuple[str, ...], ...]
    tables: tuple[Table, ...]
    figures: tuple[WhyFigure, ...]


# Reading runs ------------------------------------------------------------------------------------------
def axis_settings(study_name: str) -> tuple[Setting, ...]:
    """The settings of one study, in its order (the groups of its entries)."""
    labels = list(dict.fromkeys(entry.group for entry in get_study(study_name).entries))
    by_label = {setting.label: setting for setting in SETTINGS.values()}
    return tuple(by_label[label] for label in labels)


def config(method: str, variant: str | None, label: str, setting: Setting) -> Config:
    base = resolve_variant(method, variant)
    return Config(method, resolve_variant(method, join_variant(base.split("@")[0], setting)), label, setting)


def at_horizon(tables: ResultTables, item: Config, arm: str) -> np.ndarray:
    """Accuracy at the last k (T) of each seed of one configuration (empty if not stored)."""
    runs = tables.runs_of(item, arm)
    if runs.empty:
        return np.zeros(0)
    last = runs[runs["k"] == runs["k"].max()].sort_values("seed")
    return last["accuracy"].to_numpy(dtype=np.float64)


def has_runs(tables: ResultTables) -> bool:
    """Whether any setting's own run (``VARIANT@SETTING``) is stored."""
    return bool(tables.runs["variant"].astype(str).str.contains("@", regex=False).any())


# The claims matrix ---------------------------------------------------------------------------------------
def claim_under(claim: Claim, setting: Setting) -> Claim:
    """``claim`` with every configuration read under ``setting``."""

    def moved(group: Group) -> Group:
        base = resolve_variant(group.method, group.variant).split("@")[0]
        return dataclasses.replace(group, variant=join_variant(base, setting))

    comparisons = tuple(
        dataclasses.replace(comparison, terms=tuple((moved(group), weight) for group, weight in comparison.terms))
        for comparison in claim.comparisons
    )
    return dataclasses.replace(claim, comparisons=comparisons)


def testable_claims(tables: ResultTables, arms: Sequence[str]) -> list[Claim]:
    """Accuracy claims whose every configuration has runs under the common protocol."""
    chosen = []
    for claim in CLAIMS:
        if not all(isinstance(statistic, Accuracy) for statistic in claim.statistics):
            continue
        groups = [group.resolved() for group in claim.groups]
        if all(not tables.runs_of(group, arm).empty for group in groups for arm in arms):
            chosen.append(claim)
    return chosen


def all_settings() -> tuple[Setting, ...]:
    seen: dict[str, Setting] = {}
    for name in WHY_STUDIES:
        for setting in axis_settings(name):
            seen.setdefault(setting.name, setting)
    return (COMMON, *(setting for setting in seen.values() if setting is not COMMON))


def claims_matrix(tables: ResultTables) -> Table:
    """Claim x setting -> verdict (per arm when there are several)."""
    arms = tables.arms
    claims = testable_claims(tables, arms)
    settings = all_settings()
    rows, data = [], []
    for claim in claims:
        row = {"claim": claim.id, "statement": claim.statement}
        for setting in settings:
            results = evaluate_claims(tables, [claim_under(claim, setting)], arms)
            verdicts = [str(result.verdict) for result in results]
            row[setting.label] = (
                verdicts[0] if len(arms) == 1 else "; ".join(f"{result.arm}: {result.verdict}" for result in results)
            )
            data += [
                {
                    "claim": claim.id,
                    "setting": setting.name or "common",
                    "arm": result.arm,
                    "verdict": str(result.verdict),
                }
                for result in results
            ]
        rows.append(row)
    display = pd.DataFrame(rows, columns=["claim", "statement", *(setting.label for setting in settings)])
    return Table(
        "why_claims_matrix",
        "Each paper claim these runs can test, judged under each protocol, state and budget setting "
        "(same statistic and verdict rules as the claims table; 'not run': a configuration is missing)",
        display,
        pd.DataFrame(data, columns=["claim", "setting", "arm", "verdict"]),
    )


# Learned planners against random and the oracle ---------------------------------------------------------
def _difference(a: np.ndarray, b: np.ndarray, confidence: float) -> tuple[float, float, float]:
    """mean(a) - mean(b) and its Welch t-interval at ``confidence`` (NaN ends with one seed): the
    statistic of every verdict in the report (:func:`benchmarks.reporting.stats.contrast`), calibrated
    at 3-10 seeds where a percentile bootstrap is not."""
    estimate = stats.contrast([a, b], [1.0, -1.0], confidence=confidence)
    return estimate.value, estimate.ci_low, estimate.ci_high


def _beats(low: float, high: float, rival: str = "random") -> str:
    if math.isnan(low):
        return "inconclusive (one seed)"
    if low > 0:
        return f"beats {rival}"
    if high < 0:
        return f"trails {rival}"
    return "inconclusive"


def _against_full_move(item: dict, values: np.ndarray, full_move: np.ndarray, confidence: float) -> None:
    """Add the comparison with random full moves to ``item`` (NaN and "not run" without its runs)."""
    if full_move.size:
        diff, low, high = _difference(values, full_move, confidence)
        verdict = _beats(low, high, "full moves")
    else:
        diff, low, high, verdict = math.nan, math.nan, math.nan, "not run"
    item.update(
        full_move=full_move.mean() if full_move.size else math.nan,
        full_move_difference=diff,
        full_move_ci_low=low,
        full_move_ci_high=high,
        full_move_verdict=verdict,
    )


def _full_move_cell(item: dict) -> str:
    if item["full_move_verdict"] == "not run":
        return "not run"
    interval_text = interval(item["full_move_ci_low"], item["full_move_ci_high"])
    return f"{number(item['full_move_difference'])} {interval_text}: {item['full_move_verdict']}"


def _gap_closed(best: float, random: float, oracle: float) -> float:
    return (best - random) / (oracle - random) if oracle - random > 1e-12 else math.nan


def planner_rows(tables: ResultTables, arm: str) -> list[dict]:
    """Per setting of every study: each learned planner's accuracy at T against random's and the oracle's."""
    rows = []
    for setting in all_settings():
        bounds = {label: at_horizon(tables, config(m, v, label, setting), arm) for m, v, label in WHY_BOUNDS}
        random, full_move, oracle = bounds["Random"], bounds["Random full move"], bounds["Oracle (cheats)"]
        for method, variant, label in WHY_METHODS:
            if not catalog.is_available(method):
                continue
            item = config(method, variant, label, setting)
            values = at_horizon(tables, item, arm)
            if not values.size or not random.size:
                continue
            rows.append(
                {
                    "arm": arm,
                    "setting": setting,
                    "method": label,
                    "run": (item.method, item.variant),
                    "values": values,
                    "random": random,
                    "full_move": full_move,
                    "oracle": oracle,
                }
            )
    return rows


def best_per_setting(tables: ResultTables) -> tuple[Table, list[dict]]:
    """Per arm and setting, the learned planner with the highest mean accuracy at T, against random."""
    display, data = [], []
    for arm in tables.arms:
        by_setting: dict[str, list[dict]] = {}
        for row in planner_rows(tables, arm):
            by_setting.setdefault(row["setting"].name, []).append(row)
        for rows in by_setting.values():
            best = max(rows, key=lambda row: row["values"].mean())
            diff, low, high = _difference(best["values"], best["random"], stats.CONFIDENCE)
            oracle = best["oracle"].mean() if best["oracle"].size else math.nan
            gap = _gap_closed(best["values"].mean(), best["random"].mean(), oracle)
            item = {
                "arm": arm,
                "setting": best["setting"].label,
                "best learned": best["method"],
                "accuracy": best["values"].mean(),
                "random": best["random"].mean(),
                "oracle": oracle,
                "difference": diff,
                "ci_low": low,
                "ci_high": high,
                "verdict": _beats(low, high),
                "gap_closed": gap,
                "seeds": int(best["values"].size),
            }
            _against_full_move(item, best["values"], best["full_move"], stats.CONFIDENCE)
            data.append(item)
            display.append(
                {
                    "arm": arm,
                    "setting": item["setting"],
                    "best learned planner": item["best learned"],
                    "accuracy at T": number(item["accuracy"]),
                    "random": number(item["random"]),
                    "oracle (cheats)": number(oracle),
                    "best − random [95% CI]": f"{number(diff)} {interval(low, high)}",
                    "verdict": item["verdict"],
                    "random→oracle gap closed": "—" if math.isnan(gap) else f"{gap:.0%}",
                    "best − full moves [95% CI]": _full_move_cell(item),
                }
            )
    table = Table(
        "why_best_per_setting",
        "Per setting, the learned planner with the highest mean test accuracy at k = T against uniform-random "
        "moves under the same setting (difference of means over seeds, 95% Welch t-interval), and the fraction of the "
        "random-to-oracle gap it closes ((best − random) / (oracle − random)); last, the same planner against random "
        "full moves (the strongest blind baseline measured), by the same statistic",
        pd.DataFrame(display),
        pd.DataFrame(data),
    )
    return table, data


def best_overall(tables: ResultTables) -> tuple[Table, list[dict]]:
    """Per arm, the best learned planner over every setting, its CI widened for the pick (Bonferroni)."""
    display, data = [], []
    for arm in tables.arms:
        # A setting that leaves a configuration unchanged reads its common run: count each run once.
        rows = list({row["run"]: row for row in reversed(planner_rows(tables, arm))}.values())[::-1]
        if not rows:
            continue
        best = max(rows, key=lambda row: row["values"].mean())
        confidence = 1.0 - (1.0 - stats.CONFIDENCE) / len(rows)
        diff, low, high = _difference(best["values"], best["random"], confidence)
        oracle = best["oracle"].mean() if best["oracle"].size else math.nan
        gap = _gap_closed(best["values"].mean(), best["random"].mean(), oracle)
        item = {
            "arm": arm,
            "best learned": best["method"],
            "setting": best["setting"].label,
            "candidates": len(rows),
            "confidence": confidence,
            "accuracy": best["values"].mean(),
            "random": best["random"].mean(),
            "oracle": oracle,
            "difference": diff,
            "ci_low": low,
            "ci_high": high,
            "verdict": _beats(low, high),
            "gap_closed": gap,
        }
        _against_full_move(item, best["values"], best["full_move"], confidence)
        data.append(item)
        display.append(
            {
                "arm": arm,
                "best learned planner": f"{item['best learned']} ({item['setting']})",
                "picked from": f"{len(rows)} configurations",
                "accuracy at T": number(item["accuracy"]),
                "random (same setting)": number(item["random"]),
                "oracle (cheats)": number(oracle),
                f"best − random [{confidence:.2%} CI]": f"{number(diff)} {interval(low, high)}",
                "verdict": item["verdict"],
                "random→oracle gap closed": "—" if math.isnan(gap) else f"{gap:.0%}",
                f"best − full moves [{confidence:.2%} CI]": _full_move_cell(item),
            }
        )
    table = Table(
        "why_best_planner",
        "The best learned planner found over every setting of the protocol, state and budget studies. It is picked "
        "on the test split, so its CI against random is widened to the Bonferroni level 1 − 0.05 / N for the N "
        "configurations it was picked from; the same holds for its comparison with random full moves (the strongest "
        "blind baseline measured)",
        pd.DataFrame(display),
        pd.DataFrame(data),
    )
    return table, data


# Figures ----------------------------------------------------------------------------------------------
def axis_figure(tables: ResultTables, study_name: str) -> WhyFigure | None:
    """Accuracy at k = T of each learned planner, random and the oracle, against the study's settings."""
    settings = axis_settings(study_name)
    rows = []
    for arm in tables.arms:
        for setting in settings:
            for method, variant, label in (*WHY_METHODS, *WHY_BOUNDS):
                if not catalog.is_available(method):
                    continue
                values = at_horizon(tables, config(method, variant, label, setting), arm)
                if not values.size:
                    continue
                estimate = stats.contrast([values], [1.0])  # the mean's t-interval, as the verdicts use
                rows.append(
                    {
                        "study": study_name,
                        "arm": arm,
                        "setting": setting.label,
                        "label": label,
                        "n_seeds": values.size,
                        "mean": values.mean(),
                        "ci_low": estimate.ci_low,
                        "ci_high": estimate.ci_high,
                    }
                )
    if not rows:
        return None
    frame = pd.DataFrame(rows)
    arms = list(dict.fromkeys(frame["arm"]))
    figure = Figure(figsize=(1.6 + 1.5 * len(settings), 3.6 * len(arms)), layout="constrained")
    axes = figure.subplots(len(arms), 1, squeeze=False)[:, 0]
    labels = list(dict.fromkeys(frame["label"]))
    x = np.arange(len(settings))
    width = 0.8 / max(len(labels), 1)
    for axis, arm in zip(axes, arms, strict=True):
        for index, label in enumerate(labels):
            part = frame[(frame["arm"] == arm) & (frame["label"] == label)].set_index("setting")
            part = part.reindex([setting.label for setting in settings])
            error = np.vstack([part["mean"] - part["ci_low"], part["ci_high"] - part["mean"]])
            error = np.nan_to_num(error, nan=0.0)
            axis.bar(x + (index - (len(labels) - 1) / 2) * width, part["mean"], width, yerr=error, label=label)
        axis.set_xticks(x, [setting.label for setting in settings], rotation=20, ha="right")
        axis.set_ylabel("accuracy at k = T")
        axis.set_ylim(0.0, 1.0)
        axis.set_title(f"{arm} arm")
        axis.legend(fontsize="small", ncols=3, loc="lower left")
    png, svg = render(figure)
    study = get_study(study_name)
    caption = (
        f"{study.title}: test accuracy at k = T (mean over seeds, 95% t-interval) of each learned planner, "
        "uniform-random moves, random full moves and the (cheating) oracle under each setting"
    )
    return WhyFigure(f"why_{study_name}", caption, png, svg, frame)


# The "why" text ------------------------------------------------------------------------------------------
def _mean_gap(rows: list[dict], setting: Setting) -> float:
    gaps = [row["values"].mean() - row["random"].mean() for row in rows if row["setting"] is setting]
    return float(np.mean(gaps)) if gaps else math.nan


def why_paragraphs(
    tables: ResultTables, per_setting: list[dict], overall: list[dict]
) -> list[str | tuple[str, ...]]:
    """Sentences built from the measured numbers: per arm, the learned planners' mean gap to random
    at k = T under the common protocol, then one item per setting: how it moved random and that gap.
    A tuple is a bulleted list."""
    paragraphs: list[str | tuple[str, ...]] = []
    for arm in tables.arms:
        rows = planner_rows(tables, arm)
        if not any(row["setting"] is COMMON for row in rows):
            continue
        common_gap = _mean_gap(rows, COMMON)
        common_random = next(row["random"].mean() for row in rows if row["setting"] is COMMON)
        common = ", ".join(f"{row['method']} {row['values'].mean():.3f}" for row in rows if row["setting"] is COMMON)
        paragraphs.append(
            f"{arm.capitalize()} arm, accuracy at k = T. Under the common protocol uniform-random moves reach "
            f"{common_random:.3f} and the learned planners {common}: on average {common_gap:+.3f} against random. "
            "Each setting against that (random's change; the planners' mean gap to random and its change):"
        )
        items = []
        for study_name in WHY_STUDIES:
            for setting in axis_settings(study_name):
                if setting is COMMON:
                    continue
                chosen = [row for row in rows if row["setting"] is setting]
                if not chosen:
                    continue
                random = chosen[0]["random"].mean()
                gap = _mean_gap(rows, setting)
                movers = ", ".join(f"{row['method']} {row['values'].mean():.3f}" for row in chosen)
                items.append(
                    f"{setting.label} ({study_name}): random {random:.3f} ({random - common_random:+.3f}); planners "
                    f"{gap:+.3f} against random ({gap - common_gap:+.3f}): {movers}."
                )
        if items:
            paragraphs.append(tuple(items))
    for item in overall:
        paragraphs.append(
            f"{item['arm'].capitalize()} arm: the best learned planner found is {item['best learned']} under "
            f"'{item['setting']}' ({item['accuracy']:.3f} at k = T against random's {item['random']:.3f}: "
            f"{item['difference']:+.3f}, {item['confidence']:.2%} CI {interval(item['ci_low'], item['ci_high'])}, "
            f"{item['verdict']}); it closes "
            + ("an undefined share" if math.isnan(item["gap_closed"]) else f"{item['gap_closed']:.0%}")
            + f" of the gap from random to the oracle ({item['oracle']:.3f})."
            + (
                ""
                if item["full_move_verdict"] == "not run"
                else f" Against random full moves ({item['full_move']:.3f}): {item['full_move_difference']:+.3f}, "
                f"CI {interval(item['full_move_ci_low'], item['full_move_ci_high'])}, {item['full_move_verdict']}."
            )
        )
    paragraphs.append(
        "These are measured effects of each setting on these runs; the report does not assert why a setting moves "
        "a method (a mechanism it did not measure). The oracle's lookahead fuses a candidate frame as the common "
        "protocol does, also under the no-evidence revisit rule."
    )
    return paragraphs


def why_document(tables: ResultTables) -> WhyDocument | None:
    """The section's content, or None when no run of a setting is stored."""
    if not has_runs(tables):
        return None
    matrix = claims_matrix(tables)
    per_setting_table, per_setting = best_per_setting(tables)
    overall_table, overall = best_overall(tables)
    figures = tuple(figure for name in WHY_STUDIES if (figure := axis_figure(tables, name)) is not None)
    paragraphs = why_paragraphs(tables, per_setting, overall)
    return WhyDocument(tuple(paragraphs), (overall_table, per_setting_table, matrix), figures)

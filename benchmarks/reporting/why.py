"""The report's answer to "why do blind moves beat the learned planners here?", from stored runs.

Reads the runs of the protocol, state and budget studies (:data:`benchmarks.definitions.studies.WHY_STUDIES`)
and builds, for the report:

- the matrix: each paper claim that these runs can test (rows) against each setting (columns),
  the claim's verdict in each cell, by the same rules as the claims table
  (:func:`benchmarks.reporting.claims.evaluate_claims` on the claim with every configuration read under the
  setting);
- one figure per axis: accuracy at k = T of each learned planner, the blind baselines (random,
  random full moves, the best blind policy), the label-free ceilings and the oracle under each
  setting (mean over seeds, 95% t-interval);
- per setting, the learned planner picked on the VALIDATION split (the last point of each run's
  validation curve: its final policy's score, which every learned run stores (runs of earlier
  versions only with ``eval.validate_every`` > 0); never the test split), and its test difference at
  k = T to random (the papers' yardstick), to the best blind policy (the member of the blind family
  best on validation under the same setting) and to random full moves, each a Welch t-interval at the
  Bonferroni level 1 - 0.05 / n for the n planners the pick could choose from (those with a
  validation curve: a planner without one can never be picked, so it adds no multiplicity); and the share of the gap
  from random to the better label-free ceiling (every frame fused, or an even sweep of T + 1 views)
  it closes. The oracle reads the label: shown, never the ceiling of a share. The best over every
  setting is picked the same way, at the level 1 - 0.05 / N for its N configurations;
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

from benchmarks.definitions import catalog
from benchmarks.definitions.settings import COMMON, SETTINGS, Setting, join_variant
from benchmarks.definitions.studies import WHY_BOUNDS, WHY_METHODS, WHY_STUDIES, get_study
from benchmarks.reporting import stats
from benchmarks.reporting.claims import CLAIMS, Accuracy, Claim, Group, evaluate_claims, resolve_variant
from benchmarks.reporting.figures import render
from benchmarks.reporting.tables import Table, interval, number
from benchmarks.store.results import ResultTables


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


# Learned planners against the blind baselines and the ceilings ------------------------------------------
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


def bonferroni(n_compared: int) -> float:
    """The confidence of an interval read for the best of ``n_compared`` (level 1 - 0.05 / n)."""
    return 1.0 - (1.0 - stats.CONFIDENCE) / max(n_compared, 1)


def judge(values: np.ndarray, rival: np.ndarray, confidence: float, name: str = "random") -> dict:
    """``values`` against ``rival``: difference of means, its Welch interval at ``confidence`` and
    the verdict ("beats NAME", "trails NAME", "inconclusive"); NaN and "not run" without the rival's runs."""
    if not rival.size or not values.size:
        return {"difference": math.nan, "ci_low": math.nan, "ci_high": math.nan, "verdict": "not run"}
    diff, low, high = _difference(values, rival, confidence)
    return {"difference": diff, "ci_low": low, "ci_high": high, "verdict": _beats(low, high, name)}


def pick_on_validation(rows: Sequence[dict]) -> dict | None:
    """The row whose ``validation`` (per-seed validation accuracy at k = T) has the highest mean;
    a tie goes to the first. Rows without validation scores cannot be picked (None if none has any).
    The test accuracies (``values``) are never read: the pick does not peek at the test split."""
    eligible = [row for row in rows if row["validation"].size]
    return max(eligible, key=lambda row: row["validation"].mean()) if eligible else None


def setting_pick(rows: Sequence[dict]) -> dict | None:
    """Per setting: the planner picked on validation out of the ``len(rows)`` compared, and its
    TEST difference to random (``random``) at the Bonferroni level for the planners it could pick
    (those with a validation curve). A planner without one is never picked whatever its runs
    score, so the selection, and hence the multiplicity, ranges over the others only."""
    best = pick_on_validation(rows)
    if best is None:
        return None
    unpickable = sum(1 for row in rows if not row["validation"].size)
    confidence = bonferroni(len(rows) - unpickable)
    verdict = judge(best["values"], best["random"], confidence)
    return {"best": best, "candidates": len(rows), "unpickable": unpickable, "confidence": confidence, **verdict}


def overall_pick(rows: Sequence[dict]) -> dict | None:
    """Over every distinct run of every setting: the pick on validation, judged on the test split at
    the Bonferroni level for the number of configurations it could pick (:func:`setting_pick`)."""
    return setting_pick(rows)


def _gap_closed(best: float, random: float, ceiling: float) -> float:
    return (best - random) / (ceiling - random) if ceiling - random > 1e-12 else math.nan


def validation_scores(tables: ResultTables, item: Config, arm: str) -> np.ndarray:
    """Per seed, the last ``val_accuracy`` of the run's training curve, its final policy's score
    (empty where a run has none: runs stored before every learned run scored its final policy, with
    ``eval.validate_every`` = 0, cannot be picked). A run of an
    evaluation-only setting (``first-frame``) carries the curve of the run that trained its policy,
    scored under the common protocol: its pick is made on that protocol's validation, not its own."""
    scores = []
    for _, curve in sorted(tables.curves_of(item, arm).items()):
        if "val_accuracy" in curve.columns:
            column = curve.sort_index()["val_accuracy"].dropna()
            if len(column):
                scores.append(float(column.iloc[-1]))
    return np.asarray(scores, dtype=np.float64)


def blind_choices(tables: ResultTables, item: Config, arm: str) -> list[tuple[int, str, float]]:
    """Per seed of a ``best_blind`` run: (seed, the member it chose, that member's validation score)."""
    import baselines

    choices = []
    for seed, curve in sorted(tables.curves_of(item, arm).items()):
        if {"chosen", "member", "val_accuracy"} <= set(curve.columns):
            chosen = curve[curve["chosen"] == 1.0]
            if len(chosen):
                row = chosen.iloc[0]
                choices.append((seed, baselines.member_name(float(row["member"])), float(row["val_accuracy"])))
    return choices


def _members_text(choices: list[tuple[int, str, float]]) -> str:
    if not choices:
        return "—"
    counts: dict[str, int] = {}
    for _, name, _ in choices:
        counts[name] = counts.get(name, 0) + 1
    return ", ".join(f"{name} ({count}/{len(choices)} seeds)" for name, count in counts.items())


def planner_rows(tables: ResultTables, arm: str) -> list[dict]:
    """Per setting of every study: each learned planner's test accuracy at T and validation scores,
    beside random's, the best blind policy's, the label-free ceilings' and the oracle's."""
    rows = []
    for setting in all_settings():
        bounds = {method: at_horizon(tables, config(method, v, label, setting), arm) for method, v, label in WHY_BOUNDS}
        ceilings = {
            label: bounds[method] for method, _, label in WHY_BOUNDS if method in catalog.LABEL_FREE_CEILINGS
        }
        blind = config("best_blind", None, "Best blind", setting)
        for method, variant, label in WHY_METHODS:
            if not catalog.is_available(method):
                continue
            item = config(method, variant, label, setting)
            values = at_horizon(tables, item, arm)
            if not values.size or not bounds["random"].size:
                continue
            rows.append(
                {
                    "arm": arm,
                    "setting": setting,
                    "method": label,
                    "run": (item.method, item.variant),
                    "values": values,
                    "validation": validation_scores(tables, item, arm),
                    "random": bounds["random"],
                    "full_move": bounds["random_full_move"],
                    "best_blind": bounds["best_blind"],
                    "blind_choices": blind_choices(tables, blind, arm),
                    "ceilings": ceilings,
                    "oracle": bounds["oracle"],
                }
            )
    return rows


def _best_ceiling(row: dict) -> tuple[str, float]:
    """The label-free ceiling with the highest mean under the row's setting, and that mean."""
    stored = {label: values.mean() for label, values in row["ceilings"].items() if values.size}
    if not stored:
        return "not run", math.nan
    label = max(stored, key=stored.__getitem__)
    return label, float(stored[label])


def _item(pick: dict, arm: str) -> dict:
    """The numbers of one pick: against random (the papers' yardstick), the best blind policy and
    random full moves, all at the pick's (Bonferroni) level; the gap closed to the best label-free ceiling."""
    best, confidence = pick["best"], pick["confidence"]
    ceiling_label, ceiling = _best_ceiling(best)
    blind = judge(best["values"], best["best_blind"], confidence, "best blind")
    full = judge(best["values"], best["full_move"], confidence, "full moves")
    return {
        "arm": arm,
        "setting": best["setting"].label,
        "best learned": best["method"],
        "candidates": pick["candidates"],
        "unpickable": pick["unpickable"],
        "confidence": confidence,
        "validation": best["validation"].mean(),
        "accuracy": best["values"].mean(),
        "random": best["random"].mean(),
        "oracle": best["oracle"].mean() if best["oracle"].size else math.nan,
        "ceiling": ceiling,
        "ceiling_label": ceiling_label,
        "difference": pick["difference"],
        "ci_low": pick["ci_low"],
        "ci_high": pick["ci_high"],
        "verdict": pick["verdict"],
        "gap_closed": _gap_closed(best["values"].mean(), best["random"].mean(), ceiling),
        "seeds": int(best["values"].size),
        "best_blind": best["best_blind"].mean() if best["best_blind"].size else math.nan,
        "best_blind_members": _members_text(best["blind_choices"]),
        "best_blind_validation": (
            float(np.mean([score for _, _, score in best["blind_choices"]])) if best["blind_choices"] else math.nan
        ),
        **{f"best_blind_{name}": value for name, value in blind.items()},
        "full_move": best["full_move"].mean() if best["full_move"].size else math.nan,
        **{f"full_move_{name}": value for name, value in full.items()},
    }


def _rival_cell(item: dict, prefix: str) -> str:
    if item[f"{prefix}_verdict"] == "not run":
        return "not run"
    interval_text = interval(item[f"{prefix}_ci_low"], item[f"{prefix}_ci_high"])
    return f"{number(item[f'{prefix}_difference'])} {interval_text}: {item[f'{prefix}_verdict']}"


def _display(item: dict) -> dict:
    gap = item["gap_closed"]
    level = f"{item['confidence']:.2%}"
    return {
        "arm": item["arm"],
        "setting": item["setting"],
        "best learned planner (picked on validation)": f"{item['best learned']} ({_of(item)})",
        "validation at T": number(item["validation"]),
        "test accuracy at T": number(item["accuracy"]),
        "random": number(item["random"]),
        "best blind (member: validation)": f"{number(item['best_blind'])} ({item['best_blind_members']}: "
        f"{number(item['best_blind_validation'])})",
        "label-free ceiling": f"{number(item['ceiling'])} ({item['ceiling_label']})",
        "oracle (cheats)": number(item["oracle"]),
        "CI level (Bonferroni)": level,
        "best − random [CI]": f"{number(item['difference'])} {interval(item['ci_low'], item['ci_high'])}",
        "verdict": item["verdict"],
        "best − best blind [CI]": _rival_cell(item, "best_blind"),
        "random→ceiling gap closed": "—" if math.isnan(gap) else f"{gap:.0%}",
        "best − full moves [CI]": _rival_cell(item, "full_move"),
    }


def best_per_setting(tables: ResultTables) -> tuple[Table, list[dict]]:
    """Per arm and setting, the learned planner picked on validation, against the blind baselines."""
    display, data = [], []
    for arm in tables.arms:
        by_setting: dict[str, list[dict]] = {}
        for row in planner_rows(tables, arm):
            by_setting.setdefault(row["setting"].name, []).append(row)
        for rows in by_setting.values():
            pick = setting_pick(rows)
            if pick is None:
                continue
            item = _item(pick, arm)
            data.append(item)
            display.append(_display(item))
    table = Table(
        "why_best_per_setting",
        "Per setting, the learned planner with the highest mean VALIDATION accuracy at k = T (the last point of each "
        "run's validation curve; runs without one cannot be picked; an evaluation-only setting such as first-frame "
        "reads the validation of the policy it evaluates, scored under the common protocol), and its TEST accuracy "
        "against uniform-random "
        "moves (the papers' yardstick), the best blind policy (the member of the blind family best on validation, "
        "under the same setting) and random full moves: difference of means over seeds with a Welch t-interval at the "
        "Bonferroni level 1 − 0.05 / n for the n planners the pick could choose from (those with a validation "
        "curve). The gap closed is (best − random) / (ceiling − "
        "random), the ceiling being the better label-free one (fusing every frame of the track, or an even sweep of "
        "T + 1 views); the oracle reads the label (shown, not used)",
        pd.DataFrame(display),
        pd.DataFrame(data),
    )
    return table, data


def best_overall(tables: ResultTables) -> tuple[Table, list[dict]]:
    """Per arm, the learned planner picked on validation over every setting, its CI at the Bonferroni level."""
    display, data = [], []
    for arm in tables.arms:
        # A setting that leaves a configuration unchanged reads its common run: count each run once.
        rows = list({row["run"]: row for row in reversed(planner_rows(tables, arm))}.values())[::-1]
        pick = overall_pick(rows)
        if pick is None:
            continue
        item = _item(pick, arm)
        data.append(item)
        display.append(_display(item))
    table = Table(
        "why_best_planner",
        "The learned planner with the highest mean validation accuracy at k = T over every setting of the protocol, "
        "state and budget studies, and its test accuracy against random, the best blind policy and random full moves. "
        "The pick never reads the test split; its intervals are at the Bonferroni level 1 − 0.05 / N for the N "
        "configurations it could pick (those with a validation curve). Gap closed: to the better label-free ceiling",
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
        "uniform-random moves, random full moves, the best blind policy (picked on validation), the label-free "
        "ceilings (every frame fused; an even sweep of T + 1 views) and the (cheating) oracle under each setting"
    )
    return WhyFigure(f"why_{study_name}", caption, png, svg, frame)


# The "why" text ------------------------------------------------------------------------------------------
def _mean_gap(rows: list[dict], setting: Setting) -> float:
    gaps = [row["values"].mean() - row["random"].mean() for row in rows if row["setting"] is setting]
    return float(np.mean(gaps)) if gaps else math.nan


def _of(item: dict) -> str:
    """The text "of N", and how many of the N could not be picked: a planner whose runs logged no validation
    curve is shown but never picked (nor counted in the Bonferroni level), so a pick among the
    others is not "the best of N"."""
    unpickable = item["unpickable"]
    if not unpickable:
        return f"of {item['candidates']}"
    return f"of {item['candidates']}; {unpickable} without a validation curve, never picked"


def _pick_sentence(item: dict, what: str) -> str:
    """One pick's numbers in words: against random, the best blind policy and the label-free ceiling."""
    gap = item["gap_closed"]
    text = (
        f"{item['arm'].capitalize()} arm, {what} ({_of(item)}) is {item['best learned']}"
        + f" ({item['accuracy']:.3f} at k = T; random {item['random']:.3f}: {item['difference']:+.3f}, "
        f"{item['confidence']:.2%} CI {interval(item['ci_low'], item['ci_high'])}, {item['verdict']})"
    )
    if what.startswith("over"):
        text += f", under '{item['setting']}'"
    if item["best_blind_verdict"] != "not run":
        text += (
            f"; the best blind policy ({item['best_blind_members']}) {item['best_blind']:.3f}: "
            f"{item['best_blind_difference']:+.3f}, "
            f"CI {interval(item['best_blind_ci_low'], item['best_blind_ci_high'])}, {item['best_blind_verdict']}"
        )
    if not math.isnan(item["ceiling"]):
        share = "an undefined share" if math.isnan(gap) else f"{gap:.0%}"
        text += (
            f"; it closes {share} of the gap from random to the label-free ceiling "
            f"({item['ceiling_label']}, {item['ceiling']:.3f})"
        )
    return text + "."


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
    for item in per_setting:
        paragraphs.append(_pick_sentence(item, f"under '{item['setting']}' the planner picked on validation"))
    for item in overall:
        paragraphs.append(_pick_sentence(item, "over every setting the planner picked on validation"))
    paragraphs.append(
        "These are measured effects of each setting on these runs; the report does not assert why a setting moves "
        "a method (a mechanism it did not measure). The oracle's lookahead fuses a candidate frame as the common "
        "protocol does, also under the no-evidence revisit rule."
    )
    return paragraphs


NO_PICK = (
    "No stored run of these settings logged a validation score, and the pick never reads the test split. "
    "Every learned run scores its final policy on validation, but runs stored by earlier versions of the "
    "suite carry no score unless they were made with `--set eval.validate_every=N`: rerun them in a "
    "results folder of their own."
)
"""What the report says where no planner could be picked."""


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

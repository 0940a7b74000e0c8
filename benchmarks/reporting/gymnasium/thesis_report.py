"""The thesis study's report, from its stored runs alone: Tables 6.1-6.4 beside the thesis's
numbers (its converged value, and the greedy return on held-out targets beside it), what the
policy does per cell (the return split into distance and control, final distance, success rate,
joint speed, the detector's fallback rate over training steps), Figures 6.1-6.4 (mean and a band of
two standard deviations over seeds), the claims C1-C7 and C11 with a verdict each and their
budget shares against the thesis's stated budgets and its code's, wall times, what was not run,
and the validation against Stable-Baselines3 where its summary is stored.

Reads the JSON runs :mod:`benchmarks.thesis` writes; imports nothing that trains (the study's
definition is :mod:`benchmarks.definitions.gymnasium.thesis_definition`). The claims are
:mod:`benchmarks.reporting.gymnasium.thesis_claims`, judged by the papers' claims machinery
(:mod:`benchmarks.reporting.claims`: Welch t-intervals, Holm within a claim, "not run" and
"failed run") and shown with the same tables as the main report's claims.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.definitions.gymnasium.thesis_definition import (
    BINS,
    FAILED_SUBFOLDER,
    INTERPRETATIONS,
    NOT_RUNNABLE,
    OBSERVATIONS,
    PAPER_NOT_RUN,
    STATED_BUDGETS,
    TABLES,
    THESIS_NUMBERS,
)
from benchmarks.reporting import tables
from benchmarks.reporting.claims import ClaimResult
from benchmarks.reporting.gymnasium import thesis_claims, validation_summary
from benchmarks.reporting.gymnasium.thesis_claims import SCALES_FILE, converged

SUCCESS_TOLERANCE = 0.019
"""aorbench.gymnasium.reacher.SUCCESS_TOLERANCE (the report imports nothing that trains): the fingertip
sphere (radius 0.01) touches the target sphere (radius 0.009)."""
THESIS_TOLERANCE = 1e-4

EPISODE = 128
TABLES_FOLDER = "tables"
"""The report folder's subfolder with each table on its own (``tables/NAME.md``)."""
VALIDATION_FOLDER = "validation"
"""The validation's results folder beside the thesis's (``results/validation``)."""
FRANKA_NOT_RUN = (
    "FrankaReacher (Tables 6.5-6.7): the thesis's 7-DOF Panda model was never published, so its cells are not "
    "run. A labelled reconstruction from the Panda MJCF that gymnasium-robotics 1.4.2 ships (its Franka Kitchen "
    "assets) is aorbench.gymnasium.franka_reacher, with the thesis's Alg. 5 reward; the study does not train it, "
    "and its numbers would not be those of the thesis's environment."
)


def load_runs(folder: Path) -> dict[str, list[dict[str, Any]]]:
    runs: dict[str, list[dict[str, Any]]] = {}
    for path in sorted(folder.glob("*-seed*.json")):
        row = json.loads(path.read_text())
        runs.setdefault(row["cell"], []).append(row)
    return runs


def load_failures(folder: Path) -> dict[tuple[str, int], str]:
    """(cell, seed) -> the one-line error of each failed run that has not succeeded since."""
    failed = {}
    for path in sorted((folder / FAILED_SUBFOLDER).glob("*-seed*.json")):
        row = json.loads(path.read_text())
        if not (folder / path.name).exists():
            failed[(row["cell"], int(row["seed"]))] = row["error"]
    return failed


THESIS_FOLDER = "thesis"
"""The thesis study's results folder inside a results folder (``results/thesis/<profile>``)."""
PROFILE_ORDER = ("paper", "quick", "smoke")


def find_runs(results_folder: Path, profile: str) -> Path | None:
    """The thesis runs folder to report beside a main report of ``profile``: that profile's if it
    holds runs, else the largest profile stored; None if no thesis run is stored."""
    root = Path(results_folder) / THESIS_FOLDER
    ordered = [profile, *(p for p in PROFILE_ORDER if p != profile)]
    for name in ordered:
        if any((root / name).glob("*-seed*.json")):
            return root / name
    return None


def load_scales(folder: Path) -> dict[str, float] | None:
    """The runs folder's return scales (the random policy's return per action set), None if not stored."""
    path = Path(folder) / SCALES_FILE
    return json.loads(path.read_text()) if path.exists() else None


def claim_results(folder: Path) -> list[ClaimResult]:
    """The thesis's claims judged on the runs stored in ``folder`` (a profile's runs folder)."""
    return thesis_claims.evaluate(load_runs(folder), load_failures(folder), load_scales(folder))


def validation_table(folder: Path, profile: str) -> tables.Table | None:
    """The validation's summary of ``profile`` (``summary-PROFILE.json`` in ``folder``) as a table;
    None if it is not stored."""
    path = folder / f"summary-{profile}.json"
    if not path.exists():
        return None
    rows = []
    for line in json.loads(path.read_text()):
        row: dict[str, str] = {"case": line["case"]}
        for side, name in (("ours", "ours"), ("sb3", "SB3")):
            s = line.get(side)
            row[f"{name}: mean [95% CI]"] = validation_summary.side_text(s)
            row[f"{name} seeds"] = str(s["seeds"]) if s else "0"
            row[f"{name} wall s"] = f"{s['wall_s']:.0f}" if s else tables.MISSING
        zoo = line.get("zoo")
        if "zoo" not in line:  # a summary stored before the column existed: not read, not "not published"
            row["rl-zoo (published)"] = tables.MISSING
        else:
            row["rl-zoo (published)"] = f"{zoo['mean']:.1f} ({zoo['steps']})" if zoo else "not published"
        difference = line.get("difference")
        row["ours - SB3 [90% CI]"] = validation_summary.difference_text(difference) if difference else tables.MISSING
        row["margin"] = f"{line['margin']:.1f}" if line.get("margin") else tables.MISSING
        # A summary stored before the TOST verdict (no margin) carries the old rule's "ok" / "worse",
        # which said "ok" for a policy one std worse: shown as that, never as an equivalence.
        verdict = line.get("verdict", "not run")
        if verdict != "not run" and not line.get("margin"):
            verdict = f"old rule ({verdict}): rerun"
        row["equivalent (TOST)"] = verdict
        row["non-inferior"] = line.get("non_inferiority", tables.MISSING)
        rows.append(row)
    columns = list(rows[0]) if rows else ["case"]
    return tables.Table(
        f"validation_{profile}",
        f"Validation against Stable-Baselines3 ({profile} profile): the greedy return of the trained policy, ours "
        "against SB3 at the same budget, networks, warm-up and seeds; verdict: TOST equivalence of ours - SB3 within "
        "the margin (a tenth of the random policy's return on the task), non-inferiority beside it; rl-zoo's "
        "published score (its own tuned hyper-parameters and budget, one run) as a yardstick",
        pd.DataFrame(rows, columns=columns),
    )


def cell_name(table: str, observation: str, bins: int) -> str:
    algo = TABLES[table][0]
    return f"{algo}-{observation}-" + (f"N{bins}" if bins else "continuous")


def auc(row: dict[str, Any]) -> float:
    """Area under the learning curve per episode: the mean of every training episode's return."""
    returns = np.asarray(row["episode_returns"])
    return float(returns.mean()) if returns.size else float("nan")


def stats(values: list[float]) -> tuple[float, float, int]:
    array = np.asarray([v for v in values if np.isfinite(v)])
    if array.size == 0:
        return float("nan"), float("nan"), 0
    return float(array.mean()), float(array.std(ddof=1)) if array.size > 1 else 0.0, int(array.size)


QUALITY = ("distance_return", "control_return", "final_distance", "joint_speed")


def quality_means(episodes: list[dict[str, float]]) -> dict[str, float]:
    """Means of the policy-quality records of ``episodes`` and the success rates (the report's form
    of aorbench.gymnasium.reacher.quality_summary)."""
    if not episodes:
        return {}
    out = {name: float(np.mean([e[name] for e in episodes])) for name in QUALITY}
    finals = np.array([e["final_distance"] for e in episodes])
    out["success"] = float(np.mean(finals < SUCCESS_TOLERANCE))
    out["success_thesis"] = float(np.mean(finals < THESIS_TOLERANCE))
    return out


def _mean_of(dicts: list[dict[str, float]]) -> dict[str, float]:
    dicts = [d for d in dicts if d]
    return {key: float(np.mean([d[key] for d in dicts])) for key in dicts[0]} if dicts else {}


def cell_summary(runs: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    out = {}
    for table, (_, kind, k) in TABLES.items():
        for observation in OBSERVATIONS:
            for bins in BINS if kind == "discrete" else (0,):
                name = cell_name(table, observation, bins)
                rows = runs.get(name, [])
                if not rows:
                    continue
                values = [converged(np.asarray(r["episode_returns"], dtype=np.float64), k) for r in rows]
                mean, std, n = stats([v for v, _ in values])
                auc_mean, auc_std, _ = stats([auc(r) for r in rows])
                out[name] = {
                    "table": table,
                    "observation": observation,
                    "bins": bins,
                    "converged": mean,
                    "converged_std": std,
                    "seeds": n,
                    "last_k_used": min(u for _, u in values),
                    "auc": auc_mean,
                    "auc_std": auc_std,
                    "wall_s": float(np.mean([r["wall_s"] for r in rows])),
                    "steps_per_s": float(np.mean([r["steps_per_s"] for r in rows])),
                    "steps": int(np.mean([r["steps"] for r in rows])),
                }
                greedy = [r["greedy"] for r in rows if r.get("greedy")]
                if greedy:
                    g_mean, g_std, g_n = stats([float(np.mean(g["returns"])) for g in greedy])
                    out[name].update(greedy=g_mean, greedy_std=g_std, greedy_seeds=g_n)
                    out[name]["greedy_quality"] = _mean_of([quality_means(g["quality"]) for g in greedy])
                    out[name]["eval_episodes"] = len(greedy[0]["returns"])
                late = [
                    quality_means(r["episode_quality"][-u:])
                    for r, (_, u) in zip(rows, values, strict=True)
                    if r.get("episode_quality")
                ]
                if late:
                    out[name]["training_quality"] = _mean_of(late)
                reach = [
                    thesis_claims.run_reach_improvement(r) for r in rows if r.get("episode_quality") and r.get("greedy")
                ]
                if reach:
                    out[name]["reach_improvement"] = float(np.mean(reach))
                detected = [r["detection"] for r in rows if r.get("detection")]
                if detected:
                    steps = sum(d["steps"] for d in detected)
                    out[name]["fallback_rate"] = sum(d["fallbacks"] for d in detected) / max(steps, 1)
                    out[name]["fallback_rates"] = [d["fallbacks"] / max(d["steps"], 1) for d in detected]
    return out


def fmt(mean: float, std: float, n: int) -> str:
    if n == 0 or not np.isfinite(mean):
        return "not run"
    return f"{mean:.1f} ± {std:.1f}" if n > 1 else f"{mean:.1f}"


def table_markdown(table: str, summary: dict[str, dict[str, Any]], profile: str = "") -> str:
    algo, kind, k = TABLES[table]
    columns = [f"N={b}" for b in BINS] if kind == "discrete" else ["value"]
    lines = [
        f"**Table {table}: {algo.upper()} ({kind}), converged value = mean of the last {k} training episodes** "
        "(ours: mean ± std over seeds; [greedy return on held-out targets, no exploration] / thesis)",
        "",
        "| observation | " + " | ".join(columns) + " |",
        "|---|" + "---|" * len(columns),
    ]
    reasons: list[str] = []  # why a cell was not run, each once, as a lettered note under the table
    for observation in OBSERVATIONS:
        cells = []
        for bins in BINS if kind == "discrete" else (0,):
            entry = summary.get(cell_name(table, observation, bins))
            thesis = THESIS_NUMBERS.get((table, observation, bins))
            thesis_text = "not learned" if thesis is None else f"{thesis:.2f}"
            if entry is None:
                default = (
                    PAPER_NOT_RUN.get(observation, "not in this run") if profile == "paper" else "not in this profile"
                )
                why = NOT_RUNNABLE.get((algo, observation), default)
                if why not in reasons:
                    reasons.append(why)
                ours = f"not run ({_note_mark(reasons.index(why))})"
            else:
                ours = fmt(entry["converged"], entry["converged_std"], entry["seeds"])
                if entry["last_k_used"] < k:
                    ours += f" (last {entry['last_k_used']})"
                if "greedy" in entry:
                    ours += f" [{fmt(entry['greedy'], entry['greedy_std'], entry['greedy_seeds'])}]"
            cells.append(f"{ours} / {thesis_text}")
        lines.append(f"| {observation} | " + " | ".join(cells) + " |")
    if reasons:
        lines += ["", "Not run: " + "; ".join(f"({_note_mark(i)}) {why}" for i, why in enumerate(reasons)) + "."]
    return "\n".join(lines) + "\n"


def _note_mark(index: int) -> str:
    """The letter of a table's ``index``-th note: a, b, c, ..."""
    return "abcdefghijklmnopqrstuvwxyz"[index]


def quality_markdown(summary: dict[str, dict[str, Any]]) -> str:
    """What the policy does, per cell: greedy episodes (and the last K training episodes)."""
    lines = [
        "**What the policy does** (greedy episodes on held-out targets; in brackets the last K training "
        f"episodes, with exploration). Return = distance part + control part; success = final fingertip-target "
        f"distance < {SUCCESS_TOLERANCE} m (the spheres touch; at the thesis's {THESIS_TOLERANCE:g} m in the column "
        "success at 1e-4); joint speed = mean |joint velocity| of both arm joints (rad/s, the 'fast spinning'); reach "
        f"improvement = 1 - greedy final distance / that of the first {thesis_claims.EARLY_LATE_FRACTION:.0%} of "
        "training episodes (0: it ends no closer than the untrained policy; the claims' 'learns nothing' reads it).",
        "",
        "| cell | seeds | distance part | control part | final distance (m) | reach improvement | success | "
        "success at 1e-4 | joint speed | detector fallbacks (training steps) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, entry in summary.items():
        greedy, late = entry.get("greedy_quality", {}), entry.get("training_quality", {})
        if not greedy and not late:
            continue

        def both(key: str, form: str, greedy=greedy, late=late) -> str:
            first = format(greedy[key], form) if key in greedy else "-"
            return f"{first} [{format(late[key], form)}]" if key in late else first

        reach = f"{entry['reach_improvement']:.2f}" if "reach_improvement" in entry else "-"
        fallback = "-"
        if "fallback_rate" in entry:
            rates = entry["fallback_rates"]
            fallback = f"{entry['fallback_rate']:.1%} (seeds {min(rates):.1%}-{max(rates):.1%})"
        lines.append(
            f"| {name} | {entry['seeds']} | {both('distance_return', '.1f')} | {both('control_return', '.1f')} | "
            f"{both('final_distance', '.3f')} | {reach} | {both('success', '.0%')} | {both('success_thesis', '.0%')} | "
            f"{both('joint_speed', '.2f')} | {fallback} |"
        )
    return "\n".join(lines) + "\n"


def budget_markdown(runs: dict[str, list[dict[str, Any]]]) -> str:
    """Each cell's share of the thesis's stated budget and of its code's (the paper profile's)."""
    frame = thesis_claims.ThesisTables(runs)
    stated, code = thesis_claims.budget_fractions(frame), thesis_claims.budget_fractions(frame, "code")
    lines = [
        "**Budgets.** The thesis's tables state DQN 1e4 training epochs (read as 1e4 rollouts of 128 steps, "
        f"{STATED_BUDGETS['dqn']:.3g} steps), DDPG and PPO 1e6 steps; its text (pixels 'within 1e5 steps') and its "
        "code train 1e5 (PPO continuous 5e5), which the paper profile uses. The claims' budget column is the share "
        "of the stated budget; both shares per cell:",
        "",
        "| cell | steps | share of the stated budget | share of the code's budget |",
        "|---|---|---|---|",
    ]
    for (_, name), fraction in stated.items():
        steps = min(r["steps"] for r in runs[name])
        lines.append(
            f"| {name} | {steps} | {tables.budget_text(fraction)} | "
            f"{tables.budget_text(code[(thesis_claims.METHOD, name)])} |"
        )
    return "\n".join(lines) + "\n"


def figure(table: str, runs: dict[str, list[dict[str, Any]]], path: Path) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    algo, kind, _ = TABLES[table]
    fig, ax = plt.subplots(figsize=(6, 4))
    drawn = False
    for observation in OBSERVATIONS:
        for bins in BINS if kind == "discrete" else (0,):
            rows = runs.get(cell_name(table, observation, bins), [])
            if not rows:
                continue
            length = min(len(r["episode_returns"]) for r in rows)
            if length == 0:
                continue
            curves = np.array([r["episode_returns"][:length] for r in rows])
            steps = np.asarray(rows[0]["episode_steps"][:length])
            mean = curves.mean(0)
            band = 2 * curves.std(0, ddof=1) if len(rows) > 1 else np.zeros_like(mean)
            label = observation + (f", N={bins}" if bins else "")
            ax.plot(steps, mean, label=label)
            ax.fill_between(steps, mean - band, mean + band, alpha=0.15)
            drawn = True
    if drawn:
        ax.set_xlabel("environment steps")
        ax.set_ylabel("training episode return")
        ax.set_title(f"{algo.upper()} ({kind}) on Reacher (thesis Fig. {table})")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(path, dpi=100)
    plt.close(fig)
    return drawn


def build(runs_dir: Path, report_dir: Path, validation_dir: Path | None = None) -> Path:
    """Write report.md, summary.json, claims.csv and the figures into ``report_dir``, and each of
    its tables (``table-6.1`` .. ``table-6.4``, ``quality``, ``claims_summary``, ``validation``) on
    its own in ``tables/NAME.md``, which the docs' generated blocks read; return the report's path.

    ``validation_dir``: the validation's results folder (default: ``validation`` beside the thesis's
    results folder); its summary of the same profile is shown when stored."""
    report_dir.mkdir(parents=True, exist_ok=True)
    runs = load_runs(runs_dir)
    summary = cell_summary(runs)
    profile = runs_dir.name.split("-", 1)[0]  # a variant's runs folder is PROFILE-VARIANT (thesis_runner.runs_folder)
    variant = runs_dir.name.split("-", 1)[1] if "-" in runs_dir.name else None
    title = "# The thesis study: DQN, DDPG and PPO on Reacher" + (f" (protocol variant {variant})" if variant else "")
    lines = [title, ""]
    detection = runs_dir / "detection.json"
    if detection.exists():
        d = json.loads(detection.read_text())
        lines += [
            f"Detection over {d['resets']} resets: target found in {d['detection_rate']:.1%} "
            f"({d['fallbacks']} fallbacks to (0, 0)), mean position error {d['mean_error_m'] * 1000:.2f} mm "
            f"(largest {d['max_error_m'] * 1000:.2f} mm).",
            "",
        ]
    standalone: dict[str, str] = {}  # tables/NAME.md: each table on its own, for the docs' generated blocks
    for table in TABLES:
        standalone[f"table-{table}"] = table_markdown(table, summary, profile)
        lines.append(standalone[f"table-{table}"])
        fig_path = report_dir / f"figure-{table}.png"
        if figure(table, runs, fig_path):
            lines.append(f"![Table {table}'s learning curves]({fig_path.name})\n")
    standalone["quality"] = quality_markdown(summary)
    lines += ["## What the policy does", "", standalone["quality"]]
    scales = load_scales(runs_dir)
    found = thesis_claims.evaluate(runs, load_failures(runs_dir), scales)
    lines += ["## Claims", "", budget_markdown(runs)]
    if scales:
        shown = ", ".join(f"{k} {v:.1f}" for k, v in scales.items())
        lines += [f"Return scales (the uniformly random policy's return per action set): {shown}.", ""]
    lines += ["Verdict rules (the papers' claims', with the thesis's margins and declared effects):", ""]
    rules = tables.verdict_rules_text(thesis_claims.MARGINS_RULE, thesis_claims.DECLARED_EFFECTS_RULE)
    lines += [f"- {rule}" for rule in rules]
    lines += [f"- {name}: {rule}." for name, rule in thesis_claims.CLAIM_RULES.items()]
    standalone["claims_summary"] = tables.claims_summary(found).markdown()
    lines += ["", standalone["claims_summary"], tables.claims_details(found).markdown()]
    failures = load_failures(runs_dir)
    if failures:
        lines += ["## Failed runs", ""]
        lines += [f"- {cell} seed {seed}: {error}" for (cell, seed), error in failures.items()]
        lines.append("")
    lines += ["## Cost", "", "| cell | seeds | steps | wall s | steps/s |", "|---|---|---|---|---|"]
    for name, entry in summary.items():
        lines.append(
            f"| {name} | {entry['seeds']} | {entry['steps']} | {entry['wall_s']:.1f} | {entry['steps_per_s']:.0f} |"
        )
    validation_dir = runs_dir.parent.parent / VALIDATION_FOLDER if validation_dir is None else validation_dir
    validation = validation_table(validation_dir, profile)
    lines += ["", "## Validation against Stable-Baselines3", ""]
    if validation is None:
        lines.append(f"Not run for profile {profile}: python -m benchmarks.ablation validation --profile {profile}")
    else:
        standalone["validation"] = validation.markdown()
        lines += [validation.caption + ".", "", standalone["validation"]]
    lines += ["", "## Not run", ""]
    lines += [f"- {algo} on {obs}: {why}" for (algo, obs), why in NOT_RUNNABLE.items()]
    lines += [f"- {FRANKA_NOT_RUN}"]
    lines += ["", "## Interpretations", ""] + [f"- **{k}**: {v}" for k, v in INTERPRETATIONS.items()]
    protocols = {json.dumps(r.get("protocol"), sort_keys=True) for rows in runs.values() for r in rows}
    lines += ["", "Protocol of the runs: " + "; ".join(sorted(protocols))]
    path = report_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    (report_dir / TABLES_FOLDER).mkdir(exist_ok=True)
    for name, text in standalone.items():
        (report_dir / TABLES_FOLDER / f"{name}.md").write_text(text)
    (report_dir / "summary.json").write_text(json.dumps({"cells": summary}, indent=1))
    (report_dir / "claims.csv").write_text(tables.claims_details(found).csv())
    return path

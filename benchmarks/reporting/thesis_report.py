"""The thesis study's report, from its stored runs alone: Tables 6.1-6.4 beside the thesis's
numbers, Figures 6.1-6.4 (mean and a band of two standard deviations over seeds), the detector's
counts, the claims C1-C7 and C11 with a verdict each, wall times, and what was not run.

Reads the JSON runs :mod:`benchmarks.thesis` writes; imports nothing that trains (the study's
definition is :mod:`benchmarks.thesis_study`). Verdict rules
(one per claim, stated beside it in the report): ``holds`` / ``fails`` when the comparison the
claim names comes out one way or the other, ``inconclusive`` with a single seed or when the
difference lies within the seeds' spread, ``not run`` when a cell it needs was not trained.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.thesis_study import BINS, INTERPRETATIONS, NOT_RUNNABLE, OBSERVATIONS, TABLES, THESIS_NUMBERS

EPISODE = 128


def load_runs(folder: Path) -> dict[str, list[dict[str, Any]]]:
    runs: dict[str, list[dict[str, Any]]] = {}
    for path in sorted(folder.glob("*-seed*.json")):
        row = json.loads(path.read_text())
        runs.setdefault(row["cell"], []).append(row)
    return runs


def cell_name(table: str, observation: str, bins: int) -> str:
    algo = TABLES[table][0]
    return f"{algo}-{observation}-" + (f"N{bins}" if bins else "continuous")


def converged(row: dict[str, Any], k: int) -> tuple[float, int]:
    """Mean of the last K episode returns; the last quarter if the run has fewer than 4K."""
    returns = np.asarray(row["episode_returns"])
    if returns.size == 0:
        return float("nan"), 0
    used = k if returns.size >= 4 * k else max(1, returns.size // 4)
    return float(returns[-used:].mean()), used


def auc(row: dict[str, Any], until: int | None = None) -> float:
    """Area under the learning curve per episode: the mean of every training episode's return
    (``until``: of those that ended within the first ``until`` environment steps)."""
    returns = np.asarray(row["episode_returns"])
    if until is not None:
        returns = returns[np.asarray(row["episode_steps"], dtype=np.int64) <= until]
    return float(returns.mean()) if returns.size else float("nan")


def common_auc(runs: dict[str, list[dict[str, Any]]], names: list[str]) -> list[dict[str, Any] | None]:
    """AUC entries of the cells ``names`` over the steps all their runs reached (a profile may give
    pixel cells fewer steps: comparing whole-run means would favour the longer runs)."""
    if any(not runs.get(n) for n in names):
        return [None] * len(names)
    until = min(r["steps"] for n in names for r in runs[n])
    out = []
    for name in names:
        mean, std, seeds = stats([auc(r, until) for r in runs[name]])
        out.append({"auc": mean, "auc_std": std, "seeds": seeds, "until": until})
    return out


def stats(values: list[float]) -> tuple[float, float, int]:
    array = np.asarray([v for v in values if np.isfinite(v)])
    if array.size == 0:
        return float("nan"), float("nan"), 0
    return float(array.mean()), float(array.std(ddof=1)) if array.size > 1 else 0.0, int(array.size)


def cell_summary(runs: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    out = {}
    for table, (_, kind, k) in TABLES.items():
        for observation in OBSERVATIONS:
            for bins in BINS if kind == "discrete" else (0,):
                name = cell_name(table, observation, bins)
                rows = runs.get(name, [])
                if not rows:
                    continue
                values = [converged(r, k) for r in rows]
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
    return out


def fmt(mean: float, std: float, n: int) -> str:
    if n == 0 or not np.isfinite(mean):
        return "not run"
    return f"{mean:.1f} ± {std:.1f}" if n > 1 else f"{mean:.1f}"


def table_markdown(table: str, summary: dict[str, dict[str, Any]]) -> str:
    algo, kind, k = TABLES[table]
    columns = [f"N={b}" for b in BINS] if kind == "discrete" else ["value"]
    lines = [
        f"**Table {table}: {algo.upper()} ({kind}), converged value = mean of the last {k} training episodes** "
        "(ours: mean ± std over seeds / thesis)",
        "",
        "| observation | " + " | ".join(columns) + " |",
        "|---|" + "---|" * len(columns),
    ]
    for observation in OBSERVATIONS:
        cells = []
        for bins in BINS if kind == "discrete" else (0,):
            entry = summary.get(cell_name(table, observation, bins))
            thesis = THESIS_NUMBERS.get((table, observation, bins))
            thesis_text = "not learned" if thesis is None else f"{thesis:.2f}"
            if entry is None:
                why = NOT_RUNNABLE.get((algo, observation), "not in this profile")
                ours = f"not run ({why})"
            else:
                ours = fmt(entry["converged"], entry["converged_std"], entry["seeds"])
                if entry["last_k_used"] < k:
                    ours += f" (last {entry['last_k_used']})"
            cells.append(f"{ours} / {thesis_text}")
        lines.append(f"| {observation} | " + " | ".join(cells) + " |")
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


def _get(summary, table, observation, bins=0):
    return summary.get(cell_name(table, observation, bins))


def _order(values: list[dict[str, Any] | None], key: str) -> str:
    """'holds' if the entries' ``key`` strictly decreases, 'fails' if not; 'inconclusive' if all gaps
    lie within the larger seed std; None entries: 'not run'."""
    if any(v is None for v in values):
        return "not run"
    if min(v["seeds"] for v in values) < 2:
        return "inconclusive"
    means = [v[key] for v in values]
    spread = max(v[f"{key}_std"] if f"{key}_std" in v else v["converged_std"] for v in values)
    if all(a > b for a, b in itertools.pairwise(means)):
        return "holds"
    if all(abs(a - b) <= spread for a, b in itertools.pairwise(means)):
        return "inconclusive"
    return "fails"


def _feature_beats(pair: list[dict[str, Any] | None]) -> str:
    """C7's rule: feature above detection in both AUC and converged value ('holds'), below in
    either by more than the larger seed std ('fails'), otherwise 'inconclusive'."""
    if None in pair:
        return "not run"
    feature, detection = pair
    if min(feature["seeds"], detection["seeds"]) < 2:
        return "inconclusive"
    gaps = []
    for key in ("auc", "converged"):
        spread = max(feature[f"{key}_std"], detection[f"{key}_std"])
        gaps.append((feature[key] - detection[key], spread))
    if all(gap > 0 for gap, _ in gaps):
        return "holds"
    if any(gap < -spread for gap, spread in gaps):
        return "fails"
    return "inconclusive"


def claims(summary: dict[str, dict[str, Any]], runs: dict[str, list[dict[str, Any]]]) -> list[dict[str, str]]:
    out = []

    def add(name: str, text: str, rule: str, verdict: str, evidence: str) -> None:
        out.append({"claim": name, "text": text, "rule": rule, "verdict": verdict, "evidence": evidence})

    dqn = [_get(summary, "6.1", "feature", b) for b in BINS]
    add(
        "C1",
        "For DQN, a finer discretisation learns more slowly (N=5 fastest).",
        "AUC of the feature runs decreases from N=5 to 7 to 11",
        _order(dqn, "auc"),
        ", ".join(f"N={b}: {v['auc']:.1f}" for b, v in zip(BINS, dqn, strict=True) if v) or "-",
    )
    pix, feat, det = common_auc(runs, [cell_name("6.1", o, 5) for o in ("pixels", "feature", "detection")])
    if pix is None:
        c2 = "not run"
        c2_evidence = NOT_RUNNABLE.get(("dqn", "pixels"), "not in this profile")
    else:
        verdicts = [_order([pix, other], "auc") for other in (feat, det) if other is not None]
        c2 = next((v for v in ("not run", "fails", "inconclusive") if v in verdicts), "holds")
        named = zip(("pixels", "feature", "detection"), (pix, feat, det), strict=True)
        c2_evidence = f"over the first {pix['until']} steps: " + ", ".join(f"{o} {v['auc']:.1f}" for o, v in named if v)
    add(
        "C2",
        "DQN on raw pixels is more sample-efficient than on either feature vector.",
        "AUC of pixels above feature and detection (N=5), over the steps all three reached",
        c2,
        c2_evidence,
    )
    # C3: the wall-time ratio of pixel to feature runs: DQN's (the claim's), else PPO's.
    ratios, source = [], "DQN"
    for tables in (("6.1",), ("6.3", "6.4")):
        for table in tables:
            for bins in BINS if TABLES[table][1] == "discrete" else (0,):
                p, f = _get(summary, table, "pixels", bins), _get(summary, table, "feature", bins)
                if p and f:
                    ratios.append(f["steps_per_s"] / p["steps_per_s"])
        if ratios:
            break
        source = "PPO"
    ratio = float(np.mean(ratios)) if ratios else float("nan")
    frame = next((r[0].get("frame_size") for n, r in runs.items() if "pixels" in n and r), None)
    add(
        "C3",
        "Pixel runs take about 18x the wall time of feature runs.",
        "mean ratio of steps/s, feature over pixels (DQN cells, else PPO's): holds within 9x-36x",
        "not run" if not ratios else ("holds" if 9 <= ratio <= 36 else "fails"),
        f"{ratio:.1f}x over {len(ratios)} {source} cell pair(s), frames of {frame}x{frame}" if ratios else "-",
    )
    ddpg = [_get(summary, "6.2", o) for o in OBSERVATIONS]
    if ddpg[2]:  # pixel cells may have run fewer steps: compare over the steps all three reached
        ddpg = common_auc(runs, [cell_name("6.2", o, 0) for o in OBSERVATIONS])
    add(
        "C5",
        "For DDPG, sample efficiency ranks feature > detection > pixels.",
        "AUC decreases feature, detection, pixels over the steps all three reached (feature > detection "
        "alone while pixels are not run)",
        _order(ddpg if ddpg[2] else ddpg[:2], "auc"),
        ", ".join(f"{o}: {v['auc']:.1f}" for o, v in zip(OBSERVATIONS, ddpg, strict=True) if v)
        + ("" if ddpg[2] else f"; pixels: {NOT_RUNNABLE.get(('ddpg', 'pixels'), 'not in this profile')}"),
    )
    ppo_d = [_get(summary, "6.3", "feature", b) for b in BINS]
    if any(v is None for v in ppo_d):
        c6 = "not run"
    elif min(v["seeds"] for v in ppo_d) < 2:
        c6 = "inconclusive"
    else:
        values = [v["converged"] for v in ppo_d]
        spread = max(v["converged_std"] for v in ppo_d)
        c6 = "holds" if max(values) - min(values) <= 2 * spread else "fails"
    add(
        "C6",
        "For discrete PPO, N has no clear effect.",
        "the converged values over N differ by at most twice the largest seed std",
        c6,
        ", ".join(f"N={b}: {v['converged']:.1f}" for b, v in zip(BINS, ppo_d, strict=True) if v) or "-",
    )
    ppo_c = [_get(summary, "6.4", o) for o in ("feature", "detection")]
    add(
        "C7",
        "Continuous PPO: feature converges faster and higher than detection; pixels fail.",
        "feature above detection in AUC and converged value; fails if below by more than the seed std",
        _feature_beats(ppo_c),
        " vs ".join(f"{v['auc']:.1f}/{v['converged']:.1f}" for v in ppo_c if v) or "-",
    )
    best, total = 0, 0
    for table, (_, kind, _) in TABLES.items():
        for bins in BINS if kind == "discrete" else (0,):
            entries = {o: _get(summary, table, o, bins) for o in OBSERVATIONS}
            entries = {o: v for o, v in entries.items() if v}
            if "feature" in entries and len(entries) > 1:
                # Best, or within the larger seed std of the best (a tie under this many seeds).
                top = max(v["converged"] for v in entries.values())
                spread = max(v["converged_std"] for v in entries.values())
                total += 1
                best += entries["feature"]["converged"] >= top - spread
    finer = [
        (_get(summary, t, "feature", 5), _get(summary, t, "feature", 11)) for t in ("6.1", "6.3")
    ]
    finer = [(a, b) for a, b in finer if a and b]
    c11_ok = total > 0 and best > total / 2 and finer and all(a["converged"] > b["converged"] for a, b in finer)
    add(
        "C11",
        "The feature vector gives the best policy; a finer N gives a worse one.",
        "feature best (or within the larger seed std of the best) in most comparable rows, and N=5 above "
        "N=11 (feature) for DQN and discrete PPO",
        "not run" if total == 0 or not finer else ("holds" if c11_ok else "fails"),
        f"feature best in {best} of {total}; N=5 vs N=11: "
        + ", ".join(f"{a['converged']:.1f} vs {b['converged']:.1f}" for a, b in finer),
    )
    return out


def build(runs_dir: Path, report_dir: Path) -> Path:
    """Write report.md, summary.json and the figures into ``report_dir``; return the report's path."""
    report_dir.mkdir(parents=True, exist_ok=True)
    runs = load_runs(runs_dir)
    summary = cell_summary(runs)
    lines = ["# The thesis study: DQN, DDPG and PPO on Reacher", ""]
    detection = runs_dir / "detection.json"
    if detection.exists():
        d = json.loads(detection.read_text())
        lines += [
            f"Detection over {d['resets']} resets: target found in {d['detection_rate']:.1%} "
            f"({d['fallbacks']} fallbacks to (0, 0)), mean position error {d['mean_error_m'] * 1000:.2f} mm "
            f"(largest {d['max_error_m'] * 1000:.2f} mm).",
            "",
        ]
    for table in TABLES:
        lines.append(table_markdown(table, summary))
        fig_path = report_dir / f"figure-{table}.png"
        if figure(table, runs, fig_path):
            lines.append(f"![Table {table}'s learning curves]({fig_path.name})\n")
    lines += ["## Claims", "", "| claim | verdict | rule | evidence |", "|---|---|---|---|"]
    found = claims(summary, runs)
    for c in found:
        lines.append(f"| {c['claim']}: {c['text']} | {c['verdict']} | {c['rule']} | {c['evidence']} |")
    lines += ["", "## Cost", "", "| cell | seeds | steps | wall s | steps/s |", "|---|---|---|---|---|"]
    for name, entry in summary.items():
        lines.append(
            f"| {name} | {entry['seeds']} | {entry['steps']} | {entry['wall_s']:.1f} | {entry['steps_per_s']:.0f} |"
        )
    lines += ["", "## Not run", ""]
    lines += [f"- {algo} on {obs}: {why}" for (algo, obs), why in NOT_RUNNABLE.items()]
    lines += ["- FrankaReacher (Tables 6.5-6.7): the thesis's Panda model was never published."]
    lines += ["", "## Interpretations", ""] + [f"- **{k}**: {v}" for k, v in INTERPRETATIONS.items()]
    path = report_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    (report_dir / "summary.json").write_text(json.dumps({"cells": summary, "claims": found}, indent=1))
    return path

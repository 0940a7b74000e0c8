"""The validation's summary: per case, both sides' mean final return with its 95% t-interval, and
the verdicts of ours - SB3 over seeds (:func:`verdicts`: TOST equivalence within the case's
margin, and non-inferiority), written beside the runs as ``summary-PROFILE.json`` and ``.md``
(:func:`write_summary`). Pure functions of the stored rows; nothing here trains.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.definitions.gymnasium.validation_definition import RELATIVE_MARGIN, ZOO, ZOO_SOURCE
from benchmarks.reporting import stats


def t_interval(values: np.ndarray) -> tuple[float, float, float]:
    """(mean, low, high): the 95% t-interval of the mean (a single value: low = high = mean)."""
    from scipy import stats as scipy_stats

    mean = float(values.mean())
    if values.size < 2:
        return mean, mean, mean
    half = float(scipy_stats.t.ppf(0.975, values.size - 1) * values.std(ddof=1) / math.sqrt(values.size))
    return mean, mean - half, mean + half


def verdicts(ours: np.ndarray, sb3: np.ndarray, margin: float) -> dict[str, Any]:
    """Ours - SB3 over seeds (Welch): the TOST equivalence verdict within +-``margin`` (``equivalent``
    when the 90% t-interval lies inside, ``different`` when it lies wholly outside, ``inconclusive``
    otherwise, and with fewer than two seeds a side) and the non-inferiority verdict (ours >= SB3 -
    margin, one-sided at 5% as each of TOST's two tests: ``non-inferior`` when the 90% t-interval's
    lower end is above -margin, ``inferior`` when its upper end is below it, else ``inconclusive``;
    so equivalent implies non-inferior). Pure: arrays in, verdicts out."""
    estimate = stats.contrast([ours, sb3], [1.0, -1.0])
    low, high = stats.t_interval(estimate.value, estimate.se, estimate.df, confidence=1.0 - 2.0 * stats.ALPHA)
    equivalent = stats.equivalence(estimate, margin)
    inferior = "holds" if low > -margin else "fails" if high < -margin else "inconclusive"
    return {
        "value": estimate.value,
        "ci90": [float(low), float(high)],
        "ci95": [estimate.ci_low, estimate.ci_high],
        "verdict": {"holds": "equivalent", "fails": "different"}.get(str(equivalent), "inconclusive"),
        "non_inferiority": {"holds": "non-inferior", "fails": "inferior"}.get(inferior, "inconclusive"),
    }


def summarise(rows: list[dict[str, Any]], scales: dict[str, float] | None = None) -> list[dict[str, Any]]:
    """One line per case: both sides' mean, 95% CI and wall time, rl-zoo's published score, and the
    verdicts (:func:`verdicts`) with the margin (a tenth of ``scales[case]``, the random return)."""
    out = []
    for name in dict.fromkeys(r["case"] for r in rows):
        line: dict[str, Any] = {"case": name}
        samples = {}
        for side in ("ours", "sb3"):
            picked = [r for r in rows if r["case"] == name and r["side"] == side]
            if not picked:
                continue
            samples[side] = np.array([r["final_return"] for r in picked])
            mean, low, high = t_interval(samples[side])
            line[side] = {
                "seeds": len(picked),
                "mean": mean,
                "ci": [low, high],
                "wall_s": float(np.mean([r["wall_s"] for r in picked])),
                "eval_episodes": sorted({r.get("eval_episodes", 10) for r in picked}),
            }
        if name in ZOO:
            line["zoo"] = {**ZOO[name], "source": ZOO_SOURCE}
        if scales and name in scales:
            line["random_return"] = scales[name]
            line["margin"] = RELATIVE_MARGIN * abs(scales[name])
        if "ours" in samples and "sb3" in samples and "margin" in line:
            judged = verdicts(samples["ours"], samples["sb3"], line["margin"])
            line["difference"] = {key: judged[key] for key in ("value", "ci90", "ci95")}
            line["verdict"], line["non_inferiority"] = judged["verdict"], judged["non_inferiority"]
        out.append(line)
    return out


def side_text(side: dict[str, Any] | None) -> str:
    """A side's mean with its 95% t-interval; one seed has no interval: ``mean (1 seed)``."""
    if not side:
        return "not run"
    if side["seeds"] < 2:
        return f"{side['mean']:.1f} (1 seed)"
    return f"{side['mean']:.1f} [{side['ci'][0]:.1f}, {side['ci'][1]:.1f}]"


def difference_text(difference: dict[str, Any] | None) -> str:
    """Ours - SB3 with its 90% Welch interval (TOST's); without one (a side of one seed) the value alone."""
    if not difference:
        return "-"
    low, high = difference["ci90"]
    if not (math.isfinite(low) and math.isfinite(high)):
        return f"{difference['value']:.1f} (no interval: 1 seed a side)"
    return f"{difference['value']:.1f} [{low:.1f}, {high:.1f}]"


def markdown(summary: list[dict[str, Any]]) -> str:
    lines = [
        "| case | ours: mean [95% CI] | SB3: mean [95% CI] | rl-zoo (published) | seeds | wall s (ours / SB3) | "
        "ours - SB3 [90% CI] | margin | equivalent (TOST) | non-inferior |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for line in summary:
        cells = [side_text(line.get(side)) for side in ("ours", "sb3")]
        zoo = line.get("zoo")
        zoo_text = f"{zoo['mean']:.1f} ({zoo['steps']})" if zoo else "not published"
        seeds = "/".join(str(line[s]["seeds"]) for s in ("ours", "sb3") if s in line)
        walls = " / ".join(f"{line[s]['wall_s']:.0f}" for s in ("ours", "sb3") if s in line)
        diff = difference_text(line.get("difference"))
        margin = f"{line['margin']:.1f}" if "margin" in line else "-"
        lines.append(
            f"| {line['case']} | {cells[0]} | {cells[1]} | {zoo_text} | {seeds} | {walls} | {diff} | {margin} | "
            f"{line.get('verdict', '-')} | {line.get('non_inferiority', '-')} |"
        )
    lines.append("")
    lines.append(f"rl-zoo: {ZOO_SOURCE} (one agent, the zoo's tuned hyper-parameters and budget, 750 episodes).")
    return "\n".join(lines) + "\n"


def write_summary(out: Path, profile: str, rows: list[dict[str, Any]], scales: dict[str, float]) -> str:
    """Summarise ``rows`` (:func:`summarise`, margins from ``scales``) into ``out/summary-PROFILE.json``
    and ``.md``; return the Markdown table."""
    summary = summarise(rows, scales)
    (out / f"summary-{profile}.json").write_text(json.dumps(summary, indent=1))
    table = markdown(summary)
    (out / f"summary-{profile}.md").write_text(table)
    return table
